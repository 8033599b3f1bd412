//! Engine throughput benchmarks shared by `cargo bench` and `granstudy bench`.
//!
//! Measured state: the steady paper scene (θ = 22°, H = 50, BC1, e = 0.92, k_n = 2×10⁵, μ = 0.5,
//! dt = 10⁻⁴) started from a disordered pack with a Bagnold profile (amplitude 25 σ/τ) and run
//! for `warmup_tau` so the pile has settled into a dense, sheared, flowing state; then
//! `measure_particle_steps`/N steps are timed (all work included: integration, forces, list rebuilds,
//! safety checks). One thread. Each strip length is warmed up on its own by default; with
//! `BenchConfig::tile_from` wider strips are instead copies of the warmed L = 20 state laid side
//! by side, run 0.2 τ, then timed (the same flow at every size: isolates memory effects).
use crate::dem::{
    build_chute, BaseKind, ChuteSpec, CodePath, ContactLaw, Controls, DemError, Particles,
    Simulation, StartState,
};
use std::time::Instant;

#[path = "bench_lammps.rs"]
pub mod lammps;

/// What to benchmark.
#[derive(Debug, Clone, PartialEq)]
pub struct BenchConfig {
    /// Slope lengths L [σ] to run (N = H·L each).
    pub lengths: Vec<f64>,
    pub depth: f64,
    pub theta_deg: f64,
    pub base: BaseKind,
    pub seed: u64,
    /// Bagnold start amplitude [σ/τ].
    pub amplitude: f64,
    /// Time run before timing starts [τ].
    pub warmup_tau: f64,
    /// Particle-steps per timed repeat (steps = this / N, at least 100), so every size is
    /// timed over a similar amount of work.
    pub measure_particle_steps: f64,
    /// Timed repeats (best and median reported).
    pub repeats: usize,
    pub controls: Controls,
    /// Build wider strips by tiling the warmed-up state of this length (each L a multiple of
    /// it) instead of warming each one up: every size then starts from the same flowing state,
    /// so the per-particle-step cost compares like with like (and a 64 000-disk warm-up is
    /// avoided). Tangential history is reset by the tiling; ids are re-sorted by height.
    /// Caution: identical copies repeat the same contact pattern, which the CPU's branch
    /// predictor learns, so tiled numbers overstate the speed of a wide independent flow
    /// (measured at L = 1280: ≈ 105 M particle-steps/s tiled against 66–76 M warmed up on its
    /// own). Use it to isolate memory effects, not as the scaling result.
    pub tile_from: Option<f64>,
    /// Contact law (default [`paper_law`]); e.g. μ = 0 measures the reduced, frictionless model.
    pub law: ContactLaw,
    /// Threads of the timed simulation (the warm-up uses the same count).
    pub threads: usize,
    /// Force-loop and drift code path (default: the fastest this CPU runs). All give the same
    /// bits, which `state_digest` shows.
    pub code_path: Option<CodePath>,
}

impl Default for BenchConfig {
    fn default() -> Self {
        BenchConfig {
            lengths: vec![20.0],
            depth: 50.0,
            theta_deg: 22.0,
            base: BaseKind::BC1,
            seed: 1,
            amplitude: 25.0,
            warmup_tau: 20.0,
            measure_particle_steps: 2e7,
            repeats: 3,
            controls: Controls::default(),
            tile_from: None,
            law: paper_law(),
            threads: 1,
            code_path: None,
        }
    }
}

/// One benchmark line.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct BenchResult {
    pub name: String,
    pub n_particles: usize,
    /// Steps per timed repeat.
    pub steps: u64,
    /// Wall time of the best repeat [s].
    pub seconds: f64,
    /// Best repeat: N·steps/seconds.
    pub particle_steps_per_s: f64,
    /// Median over repeats.
    pub median_particle_steps_per_s: f64,
    pub repeats: usize,
    /// Nanoseconds per particle-step (best repeat).
    pub ns_per_particle_step: f64,
    /// The same from the thread's CPU time (best, median); NaN where unavailable.
    pub cpu_particle_steps_per_s: f64,
    pub cpu_median_particle_steps_per_s: f64,
    /// State diagnostics: steps between neighbour-list rebuilds, listed pairs and contacts per
    /// disk, and the flow state (KE per disk, mean v_x) at the end of the timing.
    pub steps_per_rebuild: f64,
    pub pairs_per_disk: f64,
    pub contacts_per_disk: f64,
    pub ke_per_disk: f64,
    pub vx_mean: f64,
    pub threads: usize,
    pub code_path: String,
    /// First 16 hex digits of the SHA-256 of the complete engine state after timing: equal
    /// digests mean bit-identical states (compare thread counts, code paths, builds).
    pub state_digest: String,
}

/// The paper's contact law with e = 0.92 for a disk pair (γ_n ≈ 33.56), k_t = 2k_n/7, μ = 0.5.
pub fn paper_law() -> ContactLaw {
    let kn = 2e5;
    ContactLaw {
        kn,
        kt: 2.0 * kn / 7.0,
        gamma_n: ContactLaw::gamma_n_for_restitution(0.92, kn, 0.5),
        gamma_t: 0.0,
        mu: 0.5,
    }
}

/// Build the benchmark scene of length `length` and run it to the flowing state.
pub fn flowing_scene(
    cfg: &BenchConfig,
    length: f64,
    law: ContactLaw,
) -> Result<Simulation, DemError> {
    let (scene, parts) = build_chute(&chute_spec(cfg, cfg.depth, length))?;
    let controls = Controls {
        threads: cfg.threads,
        ..cfg.controls
    };
    let mut sim = Simulation::new(scene, law, parts, controls)?;
    if let Some(p) = cfg.code_path {
        sim.set_code_path(p)?;
    }
    let warm = (cfg.warmup_tau / cfg.controls.dt).round() as u64;
    sim.step(warm)?;
    Ok(sim)
}

/// The bench's chute (Bagnold start of the configured amplitude, monodisperse) at a depth and
/// length.
fn chute_spec(cfg: &BenchConfig, depth: f64, length: f64) -> ChuteSpec {
    ChuteSpec {
        theta_deg: cfg.theta_deg,
        depth,
        length,
        base: cfg.base,
        seed: cfg.seed,
        start: StartState::Bagnold {
            amplitude: cfg.amplitude,
        },
        polydispersity: 0.0,
    }
}

/// The force-loop code paths this CPU runs, as the engine answers `Simulation::set_code_path` on
/// a four-disk scene (cheap: nothing is stepped), in the order reference, scalar, avx2, avx512.
pub fn supported_code_paths(cfg: &BenchConfig) -> Result<Vec<CodePath>, DemError> {
    let (scene, parts) = build_chute(&chute_spec(cfg, 1.0, 4.0))?;
    let controls = Controls {
        threads: 1,
        ..cfg.controls
    };
    let mut sim = Simulation::new(scene, cfg.law, parts, controls)?;
    Ok([
        CodePath::Reference,
        CodePath::Scalar,
        CodePath::Avx2,
        CodePath::Avx512,
    ]
    .into_iter()
    .filter(|p| sim.set_code_path(*p).is_ok())
    .collect())
}

/// CPU time of the calling thread [ns] (Linux `/proc/thread-self/schedstat`), if available.
/// On a loaded machine this is a steadier measure than wall time (time slices lost to other
/// processes do not count; cache and SMT interference still do).
pub fn thread_cpu_ns() -> Option<u64> {
    let s = std::fs::read_to_string("/proc/thread-self/schedstat").ok()?;
    s.split_whitespace().next()?.parse().ok()
}

/// A strip `copies` times as long made of copies of `sim`'s current state (disks, base),
/// ids sorted by height (y, then x) for memory locality.
pub fn tiled(sim: &Simulation, copies: usize) -> Result<Simulation, DemError> {
    let sc = sim.scene();
    let l0 = sc.length;
    let p = sim.particles();
    let n = p.len();
    let mut order: Vec<(usize, usize)> = (0..copies)
        .flat_map(|c| (0..n).map(move |i| (c, i)))
        .collect();
    order.sort_by(|a, b| {
        p.y[a.1]
            .total_cmp(&p.y[b.1])
            .then((p.x[a.1] + a.0 as f64 * l0).total_cmp(&(p.x[b.1] + b.0 as f64 * l0)))
    });
    let mut q = Particles::default();
    for &(c, i) in &order {
        q.x.push(p.x[i] + c as f64 * l0);
        q.y.push(p.y[i]);
        q.vx.push(p.vx[i]);
        q.vy.push(p.vy[i]);
        q.omega.push(p.omega[i]);
        q.radius.push(p.radius[i]);
        q.mass.push(p.mass[i]);
        q.inertia.push(p.inertia[i]);
    }
    let mut scene = sc.clone();
    scene.length = l0 * copies as f64;
    scene.base = (0..copies)
        .flat_map(|c| {
            sc.base.iter().map(move |b| crate::dem::FixedDisk {
                x: b.x + c as f64 * l0,
                ..*b
            })
        })
        .collect();
    Simulation::new(scene, *sim.law(), q, *sim.controls())
}

/// First 16 hex digits of SHA-256 over the complete engine state (its checkpoint bytes).
pub fn state_digest(sim: &Simulation) -> String {
    use sha2::{Digest, Sha256};
    let h = Sha256::digest(&sim.checkpoint().data);
    h.iter().take(8).map(|b| format!("{b:02x}")).collect()
}

/// A CPU-time rate through `fmt`, or "n/a" with the reason it was not measured (NaN; `null` in
/// JSON): the calling thread's CPU clock says nothing of a run on worker threads, and a repeat
/// shorter than the clock's tick reads no time.
pub fn cpu_rate(x: f64, threads: usize, fmt: impl Fn(f64) -> String) -> String {
    if x.is_finite() {
        fmt(x)
    } else if threads > 1 {
        format!("n/a (not measured with {threads} threads: only one thread's CPU time is read)")
    } else if thread_cpu_ns().is_none() {
        "n/a (no per-thread CPU clock here: /proc/thread-self/schedstat is not readable)".into()
    } else {
        "n/a (the thread's CPU clock did not advance: raise --particle-steps)".into()
    }
}

/// A rate in millions: "12.34 M".
fn mega(x: f64) -> String {
    format!("{:.2} M", x / 1e6)
}

/// Time `repeats` × `steps` steps of `sim`; returns (wall, CPU) particle-steps/s of each repeat
/// (CPU = NaN where the thread's CPU time is not available).
pub fn throughput(
    sim: &mut Simulation,
    steps: u64,
    repeats: usize,
) -> Result<Vec<(f64, f64)>, DemError> {
    let n = sim.particles().len() as f64;
    let mut out = Vec::with_capacity(repeats);
    // The calling thread's CPU time says nothing about a run on worker threads.
    let one = sim.threads() == 1;
    for _ in 0..repeats.max(1) {
        let c0 = thread_cpu_ns().filter(|_| one);
        let t0 = Instant::now();
        sim.step(steps)?;
        let s = t0.elapsed().as_secs_f64();
        let cpu = match (c0, thread_cpu_ns()) {
            (Some(a), Some(b)) if b > a => (b - a) as f64 * 1e-9,
            _ => f64::NAN,
        };
        out.push((n * steps as f64 / s, n * steps as f64 / cpu));
    }
    Ok(out)
}

/// Run the configured benchmarks (one line per slope length), reporting progress as text.
pub fn run_bench(
    cfg: &BenchConfig,
    progress: &mut dyn FnMut(&str),
) -> Result<Vec<BenchResult>, DemError> {
    let mut res = Vec::new();
    let mut seed_state: Option<Simulation> = None;
    for &l in &cfg.lengths {
        let copies = cfg
            .tile_from
            .map(|l0| l / l0)
            .filter(|c| *c >= 1.0 && (c - c.round()).abs() < 1e-9);
        let mut sim = match (copies, cfg.tile_from) {
            (Some(c), Some(l0)) => {
                if seed_state.is_none() {
                    progress(&format!(
                        "L = {l0}: building and warming up for {} τ",
                        crate::numtext::shortest(cfg.warmup_tau)
                    ));
                    seed_state = Some(flowing_scene(cfg, l0, cfg.law)?);
                }
                progress(&format!(
                    "L = {l}: {} copies of the warmed L = {l0} state",
                    c.round()
                ));
                let mut t = tiled(seed_state.as_ref().unwrap(), c.round() as usize)?;
                // Let the tangential springs reload (a contact lasts ≈ 5e-3 τ) before timing.
                t.step((0.2 / cfg.controls.dt).round() as u64)?;
                t
            }
            _ => {
                progress(&format!(
                    "L = {l}: building and warming up for {} τ",
                    crate::numtext::shortest(cfg.warmup_tau)
                ));
                flowing_scene(cfg, l, cfg.law)?
            }
        };
        let n = sim.particles().len();
        let steps = ((cfg.measure_particle_steps / n as f64).round() as u64).max(100);
        let line = time_one(cfg, &mut sim, l, steps, progress)?;
        res.push(line);
    }
    Ok(res)
}

/// Side by side: warm up the first configured length, then time granstudy and LAMMPS (`lmp`,
/// deck and data written to `dir`) for the same steps from the same state.
pub fn compare_lammps(
    cfg: &BenchConfig,
    lmp: &str,
    dir: &std::path::Path,
    progress: &mut dyn FnMut(&str),
) -> Result<(BenchResult, lammps::LammpsResult), String> {
    let l = *cfg.lengths.first().ok_or("no length to compare")?;
    let one = BenchConfig {
        lengths: vec![l],
        ..cfg.clone()
    };
    progress(&format!(
        "L = {l}: building and warming up for {} τ",
        crate::numtext::shortest(cfg.warmup_tau)
    ));
    let warm = flowing_scene(&one, l, one.law).map_err(|e| e.to_string())?;
    let n = warm.particles().len();
    let steps = ((cfg.measure_particle_steps / n as f64).round() as u64).max(100);
    progress(&format!(
        "LAMMPS: {} × {steps} steps from the warmed state (deck in {})",
        cfg.repeats,
        dir.display()
    ));
    let lr = lammps::run_lammps(lmp, dir, &warm, steps, cfg.repeats)?;
    progress(&format!(
        "LAMMPS: best {:.2} M particle-steps/s, median {:.2} M",
        lr.particle_steps_per_s / 1e6,
        lr.median_particle_steps_per_s / 1e6
    ));
    let mut sim = warm;
    let gr = time_one(&one, &mut sim, l, steps, progress).map_err(|e| e.to_string())?;
    Ok((gr, lr))
}

/// Time `steps` steps `cfg.repeats` times on `sim` (threads and code path from `cfg`).
fn time_one(
    cfg: &BenchConfig,
    sim: &mut Simulation,
    l: f64,
    steps: u64,
    progress: &mut dyn FnMut(&str),
) -> Result<BenchResult, DemError> {
    sim.set_threads(cfg.threads)?;
    if let Some(p) = cfg.code_path {
        sim.set_code_path(p)?;
    }
    let n = sim.particles().len();
    let rb0 = sim.rebuilds();
    let rr = throughput(sim, steps, cfg.repeats)?;
    let mut r: Vec<f64> = rr.iter().map(|x| x.0).collect();
    // Only measured CPU rates (a repeat shorter than the CPU clock's tick has none).
    let mut rc: Vec<f64> = rr.iter().map(|x| x.1).filter(|x| x.is_finite()).collect();
    rc.sort_by(f64::total_cmp);
    if rc.is_empty() {
        rc.push(f64::NAN);
    }
    let steps_per_rebuild = (steps * r.len() as u64) as f64 / (sim.rebuilds() - rb0).max(1) as f64;
    let pairs_per_disk = sim.listed_pairs() as f64 / n as f64;
    let contacts_per_disk = sim.frame().contacts.len() as f64 / n as f64;
    let s = sim.series_sample();
    r.sort_by(f64::total_cmp);
    let best = *r.last().unwrap();
    let med = r[r.len() / 2];
    let line = BenchResult {
        name: format!(
            "chute theta={} H={} L={} {:?}",
            cfg.theta_deg, cfg.depth, l, cfg.base
        ),
        n_particles: n,
        steps,
        seconds: n as f64 * steps as f64 / best,
        particle_steps_per_s: best,
        median_particle_steps_per_s: med,
        repeats: r.len(),
        ns_per_particle_step: 1e9 / best,
        cpu_particle_steps_per_s: *rc.last().unwrap(),
        cpu_median_particle_steps_per_s: rc[rc.len() / 2],
        steps_per_rebuild,
        pairs_per_disk,
        contacts_per_disk,
        ke_per_disk: s.ke,
        vx_mean: s.vx_mean,
        threads: sim.threads(),
        // The `--code-path` value ("avx2"), as the user gives it.
        code_path: format!("{:?}", sim.code_path()).to_lowercase(),
        state_digest: state_digest(sim),
    };
    progress(&format!(
        "L = {l}, N = {n}, {} thread(s), {} path: best {:.2} M particle-steps/s, median {:.2} M ({:.2} ns per particle-step); CPU-time best {}, median {}; {:.1} steps per rebuild",
        line.threads,
        line.code_path,
        best / 1e6,
        med / 1e6,
        line.ns_per_particle_step,
        cpu_rate(line.cpu_particle_steps_per_s, line.threads, mega),
        cpu_rate(line.cpu_median_particle_steps_per_s, line.threads, mega),
        line.steps_per_rebuild
    ));
    Ok(line)
}
