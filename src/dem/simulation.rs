//! The engine state and its construction: parameter validation, the steps-per-collision guard,
//! the first list build and force evaluation, and the read-only accessors.
use super::drift::DriftPath;
use super::error::invalid;
use super::force::Kernel;
use super::neighbor::NeighborList;
use super::observe::ContactView;
use super::parallel::Slots;
use super::sweep::ContactPath;
use super::{ContactLaw, Controls, DemError, Particles, Scene};
use std::sync::Arc;

/// Largest thread count a simulation accepts.
pub const MAX_THREADS: usize = 256;

/// Code path of the force loop and the drift pass. Every path gives the same bits (the vector
/// bodies perform the scalar operations in the scalar order); they differ only in speed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CodePath {
    /// One loop over the listed pairs, branching on contact; plain drift pass.
    Reference,
    /// Branch-free contact sweep, then the contacts only; plain drift pass.
    Scalar,
    /// The sweep 4 pairs at a time (AVX2); AVX2 drift pass.
    Avx2,
    /// The sweep 8 pairs at a time (AVX-512F/VL); AVX-512 drift pass.
    Avx512,
}

/// A running simulation.
///
/// State is structure-of-arrays ([`Particles`], indexed by stable particle id) plus the forces of
/// the last evaluation and the neighbour list with its tangential history. Every sum runs in a
/// fixed order whatever the thread count (`parallel.rs`), so a run is bit-reproducible.
#[derive(Debug, Clone)]
pub struct Simulation {
    pub(super) scene: Scene,
    pub(super) law: ContactLaw,
    pub(super) controls: Controls,
    pub(super) p: Particles,
    pub(super) fx: Vec<f64>,
    pub(super) fy: Vec<f64>,
    pub(super) tq: Vec<f64>,
    /// Internal (half-step) velocities and spins u = v_{k−1/2} (v_0 at step 0).
    pub(super) vxh: Vec<f64>,
    pub(super) vyh: Vec<f64>,
    pub(super) wh: Vec<f64>,
    /// ½dt/m, ½dt/I, dt/m, dt/I (kick factors).
    pub(super) hdt_im: Vec<f64>,
    pub(super) hdt_ii: Vec<f64>,
    pub(super) dt_im: Vec<f64>,
    pub(super) dt_ii: Vec<f64>,
    pub(super) gxm: Vec<f64>,
    pub(super) gym: Vec<f64>,
    pub(super) base_x: Vec<f64>,
    pub(super) base_y: Vec<f64>,
    pub(super) base_r: Vec<f64>,
    pub(super) nl: NeighborList,
    pub(super) steps: u64,
    /// Reference state of the list-validity test (`set_reference`): positions at the build,
    /// reference x velocity per disk, Lipschitz constant, largest |u| overall and near the base.
    /// Stored as f32 to halve their memory traffic in the drift pass (memory-bound for large N);
    /// the rounding (≤ 2⁻²⁴ of each value) is added to e_max as `ref_eps`, so the test stays
    /// rigorous.
    pub(super) x0: Vec<f32>,
    pub(super) y0: Vec<f32>,
    pub(super) u0: Vec<f32>,
    pub(super) ref_eps: f64,
    pub(super) ref_g: f64,
    pub(super) ref_umax: f64,
    pub(super) ref_ulow: f64,
    pub(super) prof_sum: Vec<f64>,
    pub(super) prof_cnt: Vec<f64>,
    pub(super) rebuild_every: u64,
    pub(super) since_rebuild: u64,
    pub(super) n_rebuilds: u64,
    pub(super) rmax: f64,
    pub(super) mono: bool,
    /// Tangential forces exist (μ > 0 and k_t > 0 or γ_t > 0); without them nothing exerts a
    /// torque, so neither history nor rotation is integrated (ω stays constant, exactly).
    pub(super) fric: bool,
    /// All disks have the same moment of inertia (one spin kick factor).
    pub(super) i_uniform: bool,
    pub(super) kern: Kernel,
    /// Internal storage (`p` and every per-disk array) is kept in cell order, re-sorted every
    /// `REORDER_EVERY` list rebuilds, so that the force loop walks memory nearly sequentially
    /// even after the flow has mixed the disks (this is what keeps the cost per particle-step
    /// flat for large N). `perm[k]` is the id of internal disk k; observers see `ext`, in id order.
    pub(super) perm: Vec<u32>,
    pub(super) ext: Particles,
    pub(super) rebuilds_since_reorder: u64,
    /// Plain or AVX2 drift pass, chosen from the CPU (results are bit-identical either way).
    pub(super) drift_path: DriftPath,
    /// Body of the contact sweep (from the CPU), and whether the one-loop reference force
    /// evaluation is used instead (tests).
    pub(super) contact_path: ContactPath,
    pub(super) reference: bool,
    /// Contact indices of the one-thread sweep (scratch).
    pub(super) touching: Vec<u32>,
    /// Worker threads of this simulation (`None`: one thread), and the threaded path's scratch.
    pub(super) pool: Option<Arc<rayon::ThreadPool>>,
    pub(super) slots: Slots,
    pub(super) error: Option<DemError>,
    pub(super) contacts: Vec<ContactView>,
    /// Energy the Coulomb cap removed from each pair's tangential spring in the force
    /// evaluation of step `slip_at[k]` (written only when the cap binds; an entry is current
    /// when its stamp equals the step count). Same indexing as the pair / base-pair lists,
    /// resized at every list build (`reset_slip`). Read by `frame` for the dissipated power only.
    pub(super) slip_e: Vec<f64>,
    pub(super) slip_at: Vec<u64>,
    pub(super) bslip_e: Vec<f64>,
    pub(super) bslip_at: Vec<u64>,
}

/// A pool of `threads` workers, or none for one thread.
fn make_pool(threads: usize) -> Result<Option<Arc<rayon::ThreadPool>>, DemError> {
    if threads <= 1 {
        return Ok(None);
    }
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .thread_name(|k| format!("dem-{k}"))
        .build()
        .map(|p| Some(Arc::new(p)))
        .map_err(|e| {
            invalid(
                "threads",
                threads as f64,
                format!("cannot start the threads: {e}"),
            )
        })
}

fn check_finite_pos(name: &'static str, v: f64, positive: bool) -> Result<(), DemError> {
    if !v.is_finite() || (positive && v <= 0.0) || v < 0.0 {
        return Err(invalid(
            name,
            v,
            if positive {
                "must be finite and > 0"
            } else {
                "must be finite and ≥ 0"
            },
        ));
    }
    Ok(())
}

/// Finite, in-range geometry, contact law and controls (the ranges are listed at [`Simulation::new`]).
fn check_setup(scene: &Scene, law: &ContactLaw, controls: &Controls) -> Result<(), DemError> {
    check_finite_pos("length", scene.length, true)?;
    for g in scene.gravity {
        if !g.is_finite() {
            return Err(invalid("gravity", g, "must be finite"));
        }
    }
    for b in &scene.base {
        if !(b.x.is_finite() && b.y.is_finite()) {
            return Err(invalid(
                "base.x/y",
                if b.x.is_finite() { b.y } else { b.x },
                "base disk position must be finite",
            ));
        }
        check_finite_pos("base.radius", b.radius, true)?;
    }
    if let Some(f) = scene.floor {
        if f.is_nan() {
            return Err(invalid("floor", f, "must not be NaN"));
        }
    }
    check_finite_pos("kn", law.kn, true)?;
    check_finite_pos("kt", law.kt, false)?;
    check_finite_pos("gamma_n", law.gamma_n, false)?;
    check_finite_pos("gamma_t", law.gamma_t, false)?;
    check_finite_pos("mu", law.mu, false)?;
    check_finite_pos("dt", controls.dt, true)?;
    if !(1..=MAX_THREADS).contains(&controls.threads) {
        return Err(invalid(
            "threads",
            controls.threads as f64,
            format!("must be in [1, {MAX_THREADS}]"),
        ));
    }
    check_finite_pos("skin", controls.skin, true)?;
    check_finite_pos(
        "min_steps_per_collision",
        controls.min_steps_per_collision,
        true,
    )?;
    if !(controls.max_overlap > 0.0 && controls.max_overlap < 1.0) {
        return Err(invalid(
            "max_overlap",
            controls.max_overlap,
            "must be in (0, 1)",
        ));
    }
    Ok(())
}

/// The flowing disks: at least one, arrays of equal length, a finite state, and positive radius,
/// mass and inertia. Wraps x into [0, L).
fn check_particles(p: &mut Particles, l: f64) -> Result<(), DemError> {
    let n = p.len();
    if n == 0 {
        return Err(invalid(
            "particles",
            0.0,
            "at least one flowing disk is needed",
        ));
    }
    if n >= u32::MAX as usize / 2 {
        return Err(invalid("particles", n as f64, "too many disks"));
    }
    let lens = [
        p.y.len(),
        p.vx.len(),
        p.vy.len(),
        p.omega.len(),
        p.radius.len(),
        p.mass.len(),
        p.inertia.len(),
    ];
    if lens.iter().any(|&k| k != n) {
        return Err(invalid(
            "particles",
            n as f64,
            format!("arrays have different lengths {lens:?} (x has {n})"),
        ));
    }
    for i in 0..n {
        for (name, v) in [
            ("x", p.x[i]),
            ("y", p.y[i]),
            ("vx", p.vx[i]),
            ("vy", p.vy[i]),
            ("omega", p.omega[i]),
        ] {
            if !v.is_finite() {
                return Err(invalid(name, v, format!("particle {i}: must be finite")));
            }
        }
        for (name, v) in [
            ("radius", p.radius[i]),
            ("mass", p.mass[i]),
            ("inertia", p.inertia[i]),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(invalid(
                    name,
                    v,
                    format!("particle {i}: must be finite and > 0"),
                ));
            }
        }
        p.x[i] = p.x[i].rem_euclid(l);
        if p.x[i] >= l {
            p.x[i] = 0.0;
        }
    }
    Ok(())
}

/// No overdamped pair, and the shortest contact time (normal; tangential with rotation when
/// `fric`) resolved by at least `min_steps_per_collision` steps (formulas at [`Simulation::new`]).
fn check_resolution(
    scene: &Scene,
    law: &ContactLaw,
    p: &Particles,
    controls: &Controls,
    fric: bool,
) -> Result<(), DemError> {
    let n = p.len();
    // Shortest contact time over all pair kinds.
    let mut ms: Vec<f64> = p.mass.clone();
    ms.sort_by(f64::total_cmp);
    let mut meff_min = f64::INFINITY;
    if n >= 2 {
        meff_min = ms[0] * ms[1] / (ms[0] + ms[1]);
    }
    if !scene.base.is_empty() {
        meff_min = meff_min.min(ms[0]);
    }
    if meff_min.is_finite() {
        let w2 = law.kn / meff_min;
        if law.gamma_n * law.gamma_n >= 4.0 * w2 {
            return Err(invalid(
                "gamma_n",
                law.gamma_n,
                format!("overdamped contact: γ_n must be < 2√(k_n/m_eff) = {:.6e} for the lightest pair", 2.0 * w2.sqrt()),
            ));
        }
        let mut t_c = law.collision_time(meff_min);
        if fric && law.kt > 0.0 {
            let s = (0..n)
                .map(|i| 1.0 / p.mass[i] + p.radius[i].powi(2) / p.inertia[i])
                .fold(0.0, f64::max);
            let s_pair = if n >= 2 { 2.0 * s } else { 0.0 };
            let s_base = if scene.base.is_empty() { 0.0 } else { s };
            let t_t = std::f64::consts::PI / (law.kt * s_pair.max(s_base)).sqrt();
            t_c = t_c.min(t_t);
        }
        let steps = t_c / controls.dt;
        if steps < controls.min_steps_per_collision {
            return Err(DemError::UnresolvedCollision {
                dt: controls.dt,
                t_c,
                steps,
                min_steps: controls.min_steps_per_collision,
                dt_max: t_c / controls.min_steps_per_collision,
            });
        }
    }
    Ok(())
}

impl Simulation {
    /// Validate parameters (physical ranges, steps per collision) and set up lists.
    ///
    /// Refuses: non-finite or non-positive geometry, masses, radii, inertia; k_n ≤ 0, k_t, γ_n,
    /// γ_t, μ < 0; an overdamped normal dashpot (γ_n ≥ 2√(k_n/m_eff), no rebound); a strip too
    /// short for the cell list (L ≥ 3(2 r_max + skin)); and a dt resolving the shortest contact
    /// (normal: t_c = π/√(k_n/m_eff − γ_n²/4) at the smallest m_eff of any disk–disk or disk–base
    /// pair; tangential with rotation: π/√(k_t/m_t), 1/m_t = Σ(1/m + R²/I)) with fewer than
    /// `min_steps_per_collision` steps.
    pub fn new(
        scene: Scene,
        law: ContactLaw,
        mut particles: Particles,
        controls: Controls,
    ) -> Result<Self, DemError> {
        let mut sim = Self::assemble(scene, law, &mut particles, controls)?;
        sim.ext = particles.clone();
        sim.p = particles;
        sim.nl
            .build(&sim.p, &sim.scene, sim.controls.skin, sim.rmax, false);
        sim.reset_slip();
        sim.set_reference();
        sim.build_incidence();
        let over = sim.compute_forces();
        if over {
            return Err(sim.overlap_error(0.0, 0));
        }
        Ok(sim)
    }

    pub(super) fn assemble(
        scene: Scene,
        law: ContactLaw,
        p: &mut Particles,
        controls: Controls,
    ) -> Result<Self, DemError> {
        check_setup(&scene, &law, &controls)?;
        let l = scene.length;
        check_particles(p, l)?;
        let n = p.len();
        let rmax = p.radius.iter().cloned().fold(0.0, f64::max);
        let rbmax = scene.base.iter().map(|b| b.radius).fold(0.0, f64::max);
        let cell = NeighborList::cell_size(rmax, controls.skin);
        if l < 3.0 * cell || l <= 2.0 * (rmax + rbmax + controls.skin) {
            return Err(invalid(
                "length",
                l,
                format!(
                    "the periodic strip must be at least 3 neighbour cells long, L ≥ 3(2 r_max + skin) = {:.4} σ, and longer than 2(r_max + R_base + skin) = {:.4} σ",
                    3.0 * cell,
                    2.0 * (rmax + rbmax + controls.skin)
                ),
            ));
        }
        let fric = law.mu > 0.0 && (law.kt > 0.0 || law.gamma_t > 0.0);
        check_resolution(&scene, &law, p, &controls, fric)?;
        let mono =
            p.radius.iter().all(|&r| r == p.radius[0]) && p.mass.iter().all(|&m| m == p.mass[0]);
        let kern = Kernel {
            l,
            hl: 0.5 * l,
            kn: law.kn,
            kt: law.kt,
            gn: law.gamma_n,
            gt: law.gamma_t,
            mu: law.mu,
            dt: controls.dt,
            lim: controls.max_overlap,
            rs_c: 2.0 * p.radius[0],
            meff_c: 0.5 * p.mass[0],
        };
        let [gx, gy] = scene.gravity;
        Ok(Simulation {
            vxh: p.vx.clone(),
            vyh: p.vy.clone(),
            wh: p.omega.clone(),
            dt_im: p.mass.iter().map(|m| controls.dt / m).collect(),
            dt_ii: p.inertia.iter().map(|m| controls.dt / m).collect(),
            hdt_im: p.mass.iter().map(|m| 0.5 * controls.dt / m).collect(),
            hdt_ii: p.inertia.iter().map(|m| 0.5 * controls.dt / m).collect(),
            gxm: p.mass.iter().map(|m| m * gx).collect(),
            gym: p.mass.iter().map(|m| m * gy).collect(),
            fx: vec![0.0; n],
            fy: vec![0.0; n],
            tq: vec![0.0; n],
            base_x: scene.base.iter().map(|b| b.x).collect(),
            base_y: scene.base.iter().map(|b| b.y).collect(),
            base_r: scene.base.iter().map(|b| b.radius).collect(),
            scene,
            law,
            controls,
            p: Particles::default(),
            nl: NeighborList::default(),
            steps: 0,
            x0: Vec::new(),
            y0: Vec::new(),
            u0: Vec::new(),
            ref_eps: 0.0,
            ref_g: 0.0,
            ref_umax: 0.0,
            ref_ulow: 0.0,
            prof_sum: Vec::new(),
            prof_cnt: Vec::new(),
            rebuild_every: 0,
            since_rebuild: 0,
            n_rebuilds: 0,
            rmax,
            mono,
            fric,
            i_uniform: p.inertia.iter().all(|&v| v == p.inertia[0]),
            kern,
            perm: (0..n as u32).collect(),
            ext: Particles::default(),
            rebuilds_since_reorder: 0,
            drift_path: DriftPath::detect(),
            contact_path: ContactPath::detect(),
            reference: false,
            touching: Vec::new(),
            pool: make_pool(controls.threads)?,
            slots: Slots::default(),
            error: None,
            contacts: Vec::new(),
            slip_e: Vec::new(),
            slip_at: Vec::new(),
            bslip_e: Vec::new(),
            bslip_at: Vec::new(),
        })
    }

    /// Use `threads` worker threads for this simulation's force and integration loops (1: the
    /// calling thread only). The trajectory is bit-identical for every thread count.
    pub fn set_threads(&mut self, threads: usize) -> Result<(), DemError> {
        let mut c = self.controls;
        c.threads = threads;
        check_setup(&self.scene, &self.law, &c)?;
        self.pool = make_pool(threads)?;
        self.controls.threads = threads;
        self.build_incidence();
        Ok(())
    }
    pub fn threads(&self) -> usize {
        self.controls.threads
    }

    /// Choose the code path (for tests and benchmarks: all paths give the same bits). Refuses a
    /// vector path the CPU cannot run.
    pub fn set_code_path(&mut self, path: CodePath) -> Result<(), DemError> {
        let (reference, contact, drift) = match path {
            CodePath::Reference => (true, ContactPath::Scalar, DriftPath::plain()),
            CodePath::Scalar => (false, ContactPath::Scalar, DriftPath::plain()),
            #[cfg(target_arch = "x86_64")]
            CodePath::Avx2 => (
                false,
                ContactPath::Avx2,
                DriftPath::avx2().unwrap_or(DriftPath::Plain),
            ),
            #[cfg(target_arch = "x86_64")]
            CodePath::Avx512 => (false, ContactPath::Avx512, DriftPath::detect()),
            #[cfg(not(target_arch = "x86_64"))]
            _ => (false, ContactPath::Avx512, DriftPath::plain()),
        };
        if !contact.available()
            || (path != CodePath::Reference
                && path != CodePath::Scalar
                && drift == DriftPath::Plain)
        {
            return Err(invalid(
                "code_path",
                0.0,
                format!("{path:?} is not supported by this CPU"),
            ));
        }
        self.reference = reference;
        self.contact_path = contact;
        self.drift_path = drift;
        Ok(())
    }
    /// The code path in use.
    pub fn code_path(&self) -> CodePath {
        if self.reference {
            return CodePath::Reference;
        }
        match self.contact_path {
            ContactPath::Scalar => CodePath::Scalar,
            #[cfg(target_arch = "x86_64")]
            ContactPath::Avx2 => CodePath::Avx2,
            #[cfg(target_arch = "x86_64")]
            ContactPath::Avx512 => CodePath::Avx512,
        }
    }

    /// For tests: additionally rebuild the neighbour list every `n` steps (0 = only when needed).
    /// The trajectory must not depend on it beyond round-off in the force summation order.
    pub fn force_rebuild_every(&mut self, n: u64) {
        self.rebuild_every = n;
    }
    /// Number of neighbour-list rebuilds so far (diagnostics).
    pub fn rebuilds(&self) -> u64 {
        self.n_rebuilds
    }
    pub fn law(&self) -> &ContactLaw {
        &self.law
    }
    pub fn controls(&self) -> &Controls {
        &self.controls
    }
    /// Number of disk–disk pairs in the Verlet list (diagnostics).
    pub fn listed_pairs(&self) -> usize {
        self.nl.pj.len()
    }

    pub fn time(&self) -> f64 {
        self.steps as f64 * self.controls.dt
    }
    pub fn steps(&self) -> u64 {
        self.steps
    }
    pub fn dt(&self) -> f64 {
        self.controls.dt
    }
    /// The disks in id order (the order they were given in), full-step velocities.
    pub fn particles(&self) -> &Particles {
        &self.ext
    }
    pub fn scene(&self) -> &Scene {
        &self.scene
    }
}
