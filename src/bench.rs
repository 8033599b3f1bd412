//! Engine throughput benchmarks shared by `cargo bench` and `granstudy bench`.
//!
//! Measured state: the steady paper scene (θ = 22°, H = 50, BC1, e = 0.92, k_n = 2×10⁵, μ = 0.5,
//! dt = 10⁻⁴) started from a disordered pack with a Bagnold profile (amplitude 25 σ/τ) and run
//! for `warmup_tau` so the pile has settled into a dense, sheared, flowing state; then
//! `measure_particle_steps`/N steps are timed (all work included: integration, forces, list rebuilds,
//! safety checks). One thread.
use crate::dem::{
    build_chute, BaseKind, ChuteSpec, ContactLaw, Controls, DemError, Simulation, StartState,
};
use std::time::Instant;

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
    let spec = ChuteSpec {
        theta_deg: cfg.theta_deg,
        depth: cfg.depth,
        length,
        base: cfg.base,
        seed: cfg.seed,
        start: StartState::Bagnold {
            amplitude: cfg.amplitude,
        },
        polydispersity: 0.0,
    };
    let (scene, parts) = build_chute(&spec)?;
    let mut sim = Simulation::new(scene, law, parts, cfg.controls)?;
    let warm = (cfg.warmup_tau / cfg.controls.dt).round() as u64;
    sim.step(warm)?;
    Ok(sim)
}

/// CPU time of the calling thread [ns] (Linux `/proc/thread-self/schedstat`), if available.
/// On a loaded machine this is a steadier measure than wall time (time slices lost to other
/// processes do not count; cache and SMT interference still do).
pub fn thread_cpu_ns() -> Option<u64> {
    let s = std::fs::read_to_string("/proc/thread-self/schedstat").ok()?;
    s.split_whitespace().next()?.parse().ok()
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
    for _ in 0..repeats.max(1) {
        let c0 = thread_cpu_ns();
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
    for &l in &cfg.lengths {
        progress(&format!(
            "L = {l}: building and warming up for {} τ",
            cfg.warmup_tau
        ));
        let mut sim = flowing_scene(cfg, l, paper_law())?;
        let n = sim.particles().len();
        let rb0 = sim.rebuilds();
        let steps = ((cfg.measure_particle_steps / n as f64).round() as u64).max(100);
        let rr = throughput(&mut sim, steps, cfg.repeats)?;
        let mut r: Vec<f64> = rr.iter().map(|x| x.0).collect();
        let mut rc: Vec<f64> = rr.iter().map(|x| x.1).collect();
        rc.sort_by(f64::total_cmp);
        let steps_per_rebuild =
            (steps * r.len() as u64) as f64 / (sim.rebuilds() - rb0).max(1) as f64;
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
        };
        progress(&format!(
            "L = {l}, N = {n}: best {:.2} M particle-steps/s, median {:.2} M ({:.2} ns per particle-step); CPU-time best {:.2} M, median {:.2} M; {:.1} steps per rebuild",
            best / 1e6,
            med / 1e6,
            line.ns_per_particle_step,
            line.cpu_particle_steps_per_s / 1e6,
            line.cpu_median_particle_steps_per_s / 1e6,
            line.steps_per_rebuild
        ));
        res.push(line);
    }
    Ok(res)
}
