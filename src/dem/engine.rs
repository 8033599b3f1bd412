//! Time integration (velocity Verlet, translation and rotation), force loop, observation.
//!
//! Integrator (LAMMPS nve/sphere): v += ½dt F/m, x += dt v, ω += ½dt T/I; forces at the new
//! positions with these half-step velocities; v += ½dt F/m, ω += ½dt T/I.
use super::neighbor::NeighborList;
use super::{ContactLaw, Controls, DemError, Particles, Scene};
use serde::{Deserialize, Serialize};

/// One contact as seen by an observer, at the frame's time.
///
/// Sign conventions: `normal` is the unit vector from the partner j to particle i; `branch` is
/// x_i − x_j (minimum image across the periodic boundary; for a base partner, from the base
/// disk's centre); `force` is the total force (normal + tangential) that j exerts on i.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ContactView {
    pub i: u32,
    /// Partner index: a flowing particle, or a base disk when `base` is true.
    pub j: u32,
    pub base: bool,
    pub normal: [f64; 2],
    pub branch: [f64; 2],
    pub force: [f64; 2],
    /// Overlap δ [σ].
    pub overlap: f64,
    /// Rate at which this contact dissipates mechanical energy in the last step [m g σ / τ]:
    /// dashpots plus Coulomb slip plus the tangential spring energy lost when the contact opens
    /// in the next step. Defined so that Σ_steps power·dt over a collision equals the kinetic
    /// energy the integrator removes, up to O((ω_c dt)²) (see `Simulation::observe`). ≥ 0 up
    /// to O(dt²) terms (the dashpot part is m_eff γ u·v with half- and full-step velocities).
    pub power: f64,
}

/// A read-only view of the state at one time. Building it cannot change the trajectory.
pub struct Frame<'a> {
    pub t: f64,
    pub step: u64,
    pub scene: &'a Scene,
    pub particles: &'a Particles,
    /// Every contact with δ > 0, each pair once.
    pub contacts: &'a [ContactView],
}

/// One row of the run's time series (per-disk energies).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SeriesSample {
    pub t: f64,
    /// Translational kinetic energy per flowing disk, ½ m |c|² (mean flow included).
    pub ke: f64,
    /// Rotational kinetic energy per flowing disk, ½ I w².
    pub ke_rot: f64,
    /// Mean x velocity of the flowing disks.
    pub vx_mean: f64,
    /// Surface height: 99th percentile of the disks' top edges (y + radius) [σ].
    pub surface: f64,
    /// Largest overlap δ/σ at this time.
    pub max_overlap: f64,
}

/// Complete engine state; restoring it continues bit-identically.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Checkpoint {
    pub data: Vec<u8>,
}

/// Constants of the force kernel for one run.
#[derive(Debug, Clone, Copy)]
struct Kernel {
    l: f64,
    hl: f64,
    kn: f64,
    kt: f64,
    gn: f64,
    gt: f64,
    mu: f64,
    dt: f64,
    /// Overlap limit as a fraction of r_i + r_j (= the pair's mean diameter).
    lim: f64,
    /// Monodisperse shortcuts: r_i + r_j and m_eff of a pair.
    rs_c: f64,
    meff_c: f64,
}

/// A running simulation.
///
/// State is structure-of-arrays ([`Particles`], indexed by stable particle id) plus the forces of
/// the last evaluation and the neighbour list with its tangential history. Everything runs on one
/// thread in a fixed order, so a run is bit-reproducible.
#[derive(Debug, Clone)]
pub struct Simulation {
    scene: Scene,
    law: ContactLaw,
    controls: Controls,
    p: Particles,
    fx: Vec<f64>,
    fy: Vec<f64>,
    tq: Vec<f64>,
    /// Internal (half-step) velocities and spins u = v_{k−1/2} (v_0 at step 0).
    vxh: Vec<f64>,
    vyh: Vec<f64>,
    wh: Vec<f64>,
    /// ½dt/m, ½dt/I, dt/m, dt/I (kick factors).
    hdt_im: Vec<f64>,
    hdt_ii: Vec<f64>,
    dt_im: Vec<f64>,
    dt_ii: Vec<f64>,
    gxm: Vec<f64>,
    gym: Vec<f64>,
    base_x: Vec<f64>,
    base_y: Vec<f64>,
    base_r: Vec<f64>,
    nl: NeighborList,
    steps: u64,
    /// Reference state of the list-validity test (`set_reference`): positions at the build,
    /// reference x velocity per disk, Lipschitz constant, largest |u| overall and near the base.
    /// Stored as f32 to halve their memory traffic in the drift pass (memory-bound for large N);
    /// the rounding (≤ 2⁻²⁴ of each value) is added to e_max as `ref_eps`, so the test stays
    /// rigorous.
    x0: Vec<f32>,
    y0: Vec<f32>,
    u0: Vec<f32>,
    ref_eps: f64,
    ref_g: f64,
    ref_umax: f64,
    ref_ulow: f64,
    prof_sum: Vec<f64>,
    prof_cnt: Vec<f64>,
    rebuild_every: u64,
    since_rebuild: u64,
    n_rebuilds: u64,
    rmax: f64,
    mono: bool,
    /// Tangential forces exist (μ > 0 and k_t > 0 or γ_t > 0); without them nothing exerts a
    /// torque, so neither history nor rotation is integrated (ω stays constant, exactly).
    fric: bool,
    kern: Kernel,
    /// Internal storage (`p` and every per-disk array) is kept in cell order, re-sorted every
    /// `REORDER_EVERY` list rebuilds, so that the force loop walks memory nearly sequentially
    /// even after the flow has mixed the disks (this is what keeps the cost per particle-step
    /// flat for large N). `perm[k]` is the id of internal disk k; observers see `ext`, in id order.
    perm: Vec<u32>,
    ext: Particles,
    rebuilds_since_reorder: u64,
    /// The CPU has AVX2 (the drift pass uses it; results are bit-identical either way).
    avx2: bool,
    error: Option<DemError>,
    contacts: Vec<ContactView>,
    /// Energy the Coulomb cap removed from each pair's tangential spring in the force
    /// evaluation of step `slip_at[k]` (written only when the cap binds; an entry is current
    /// when its stamp equals the step count). Same indexing as the pair / base-pair lists,
    /// resized at every list build (`reset_slip`). Read by `frame` for the dissipated power only.
    slip_e: Vec<f64>,
    slip_at: Vec<u64>,
    bslip_e: Vec<f64>,
    bslip_at: Vec<u64>,
}

fn invalid(name: &'static str, value: f64, reason: impl Into<String>) -> DemError {
    DemError::InvalidParameter {
        name,
        value,
        reason: reason.into(),
    }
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
        let over = sim.compute_forces();
        if over {
            return Err(sim.overlap_error(0.0, 0));
        }
        Ok(sim)
    }

    fn assemble(
        scene: Scene,
        law: ContactLaw,
        p: &mut Particles,
        controls: Controls,
    ) -> Result<Self, DemError> {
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
        let l = scene.length;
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
        let fric = law.mu > 0.0 && (law.kt > 0.0 || law.gamma_t > 0.0);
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
            kern,
            perm: (0..n as u32).collect(),
            ext: Particles::default(),
            rebuilds_since_reorder: 0,
            avx2: {
                #[cfg(target_arch = "x86_64")]
                {
                    std::is_x86_feature_detected!("avx2")
                }
                #[cfg(not(target_arch = "x86_64"))]
                {
                    false
                }
            },
            error: None,
            contacts: Vec::new(),
            slip_e: Vec::new(),
            slip_at: Vec::new(),
            bslip_e: Vec::new(),
            bslip_at: Vec::new(),
        })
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

    /// Advance `n` steps, checking safety.
    ///
    /// On error the state is left at the failing step (for inspection: it is the state that
    /// violated the check) and every later call returns the same error; the run cannot continue.
    pub fn step(&mut self, n: u64) -> Result<(), DemError> {
        if let Some(e) = &self.error {
            return Err(e.clone());
        }
        let r = match (self.mono, self.fric) {
            (true, true) => self.run::<true, true>(n),
            (true, false) => self.run::<true, false>(n),
            (false, true) => self.run::<false, true>(n),
            (false, false) => self.run::<false, false>(n),
        };
        if let Err(e) = &r {
            self.error = Some(e.clone());
        }
        r
    }

    fn run<const M: bool, const F: bool>(&mut self, n: u64) -> Result<(), DemError> {
        let dt = self.controls.dt;
        let l = self.scene.length;
        let floor = self.scene.floor.unwrap_or(f64::NEG_INFINITY);
        let np = self.p.len();
        let mut result = Ok(());
        for _ in 0..n {
            // Kick and drift in one pass (leapfrog form of velocity Verlet): the internal
            // velocities u are v_{k−1/2}, so u += (dt/m) F_k gives v_{k+1/2} in one step; the very
            // first step uses ½dt (u_0 = v_0). The full-step velocities v_k = u + (½dt/m) F_k are
            // computed for observers only (`sync_external`), never fed back, so observation
            // cannot change the trajectory. `bad` collects non-finite values and disks below
            // the floor without a branch per disk (a NaN/inf force or velocity makes x or y
            // non-finite in this same pass).
            let first = self.steps == 0;
            let d = DriftArgs {
                dt,
                l,
                floor,
                c_mono: if first { self.hdt_im[0] } else { self.dt_im[0] },
                tau: (self.since_rebuild + 1) as f64 * dt,
            };
            let fac_m = if first {
                &self.hdt_im[..np]
            } else {
                &self.dt_im[..np]
            };
            let (emax2, mut bad) = {
                let rf = RefState {
                    x0: &self.x0,
                    y0: &self.y0,
                    u: &self.u0,
                };
                let p = &mut self.p;
                let (x, y, vx, vy, fx, fy) = (
                    &mut p.x[..np],
                    &mut p.y[..np],
                    &mut self.vxh[..np],
                    &mut self.vyh[..np],
                    &mut self.fx[..np],
                    &mut self.fy[..np],
                );
                let (gx, gy) = (&self.gxm[..np], &self.gym[..np]);
                #[cfg(target_arch = "x86_64")]
                {
                    if self.avx2 {
                        // SAFETY: `avx2` is set only when the CPU reports AVX2 (checked at
                        // construction). Same IEEE operations, so the same bits as the plain path.
                        unsafe { drift_avx2::<M>(&d, x, y, vx, vy, fx, fy, fac_m, gx, gy, &rf) }
                    } else {
                        drift::<M>(&d, x, y, vx, vy, fx, fy, fac_m, gx, gy, &rf)
                    }
                }
                #[cfg(not(target_arch = "x86_64"))]
                {
                    drift::<M>(&d, x, y, vx, vy, fx, fy, fac_m, gx, gy, &rf)
                }
            };
            if F {
                let fac_i = if first {
                    &self.hdt_ii[..np]
                } else {
                    &self.dt_ii[..np]
                };
                for ((w, tq), &c) in self.wh[..np].iter_mut().zip(&mut self.tq[..np]).zip(fac_i) {
                    let u = *w + *tq * c;
                    *w = u;
                    *tq = 0.0;
                    bad |= !u.is_finite();
                }
            }
            if bad {
                result = Err(self.position_error());
                break;
            }
            self.since_rebuild += 1;
            let natural = self.needs_rebuild(emax2.sqrt(), self.since_rebuild as f64 * dt);
            if natural || (self.rebuild_every > 0 && self.since_rebuild >= self.rebuild_every) {
                self.rebuild::<F>(!natural);
            }
            let over = self.forces::<M, F>(self.steps + 1);
            self.steps += 1;
            if over {
                result = Err(self.overlap_error(self.steps as f64 * dt, self.steps));
                break;
            }
        }
        self.sync_external();
        result
    }

    /// Full-step velocities and spins for observers: v_k = u + (½dt/m) F_k (u_0 = v_0 at step 0).
    fn sync_external(&mut self) {
        let np = self.p.len();
        if self.steps == 0 {
            self.p.vx.copy_from_slice(&self.vxh);
            self.p.vy.copy_from_slice(&self.vyh);
            self.p.omega.copy_from_slice(&self.wh);
        } else {
            for i in 0..np {
                self.p.vx[i] = self.vxh[i] + self.fx[i] * self.hdt_im[i];
                self.p.vy[i] = self.vyh[i] + self.fy[i] * self.hdt_im[i];
            }
            if self.fric {
                for i in 0..np {
                    self.p.omega[i] = self.wh[i] + self.tq[i] * self.hdt_ii[i];
                }
            }
        }
        // Scatter into id order for observers.
        let e = &mut self.ext;
        if e.len() != np {
            *e = self.p.clone();
        }
        for k in 0..np {
            let id = self.perm[k] as usize;
            e.x[id] = self.p.x[k];
            e.y[id] = self.p.y[k];
            e.vx[id] = self.p.vx[k];
            e.vy[id] = self.p.vy[k];
            e.omega[id] = self.p.omega[k];
            e.radius[id] = self.p.radius[k];
            e.mass[id] = self.p.mass[k];
            e.inertia[id] = self.p.inertia[k];
        }
    }

    /// Size the slip records to the list just built. No entry is current afterwards without
    /// clearing: a build precedes the step's force evaluation, so every surviving stamp is
    /// older than the step count the next frame compares with (new entries: u64::MAX).
    fn reset_slip(&mut self) {
        let (np, nb) = (self.nl.pj.len(), self.nl.bi.len());
        self.slip_e.resize(np, 0.0);
        self.slip_at.resize(np, u64::MAX);
        self.bslip_e.resize(nb, 0.0);
        self.bslip_at.resize(nb, u64::MAX);
    }

    /// Re-sort internal storage into the cell order of the list just built (see `perm`).
    fn reorder(&mut self) {
        let order: Vec<u32> = self.nl.cell_order().to_vec();
        let n = order.len();
        let mut new_of_old = vec![0u32; n];
        for (a, &old) in order.iter().enumerate() {
            new_of_old[old as usize] = a as u32;
        }
        let permute = |v: &mut Vec<f64>| {
            let t: Vec<f64> = order.iter().map(|&o| v[o as usize]).collect();
            *v = t;
        };
        let p = &mut self.p;
        for v in [
            &mut p.x,
            &mut p.y,
            &mut p.vx,
            &mut p.vy,
            &mut p.omega,
            &mut p.radius,
            &mut p.mass,
            &mut p.inertia,
            &mut self.vxh,
            &mut self.vyh,
            &mut self.wh,
            &mut self.fx,
            &mut self.fy,
            &mut self.tq,
            &mut self.hdt_im,
            &mut self.hdt_ii,
            &mut self.dt_im,
            &mut self.dt_ii,
            &mut self.gxm,
            &mut self.gym,
        ] {
            permute(v);
        }
        self.perm = order.iter().map(|&o| self.perm[o as usize]).collect();
        self.nl.remap(&new_of_old);
    }

    /// Rebuild the neighbour list and record the reference state for the validity test.
    fn rebuild<const F: bool>(&mut self, forced: bool) {
        self.nl
            .build(&self.p, &self.scene, self.controls.skin, self.rmax, F);
        self.reset_slip();
        self.since_rebuild = 0;
        self.n_rebuilds += 1;
        if !forced {
            self.rebuilds_since_reorder += 1;
            if self.rebuilds_since_reorder >= REORDER_EVERY {
                self.rebuilds_since_reorder = 0;
                self.reorder();
            }
        }
        self.set_reference();
    }

    /// Reference for the list-validity test: positions now, and a reference x velocity u(y)
    /// (the mean x velocity in 2σ height bins, piecewise linear between bin centres, constant
    /// beyond) evaluated at each disk's height. Any function u gives a rigorous test (see
    /// `needs_rebuild`); one close to the flow's shear profile lets the list live much longer
    /// than the plain "max displacement < skin/2" rule, because neighbours in a sheared flow
    /// move almost together while every disk moves fast.
    fn set_reference(&mut self) {
        let n = self.p.len();
        self.x0.clear();
        self.x0.extend(self.p.x.iter().map(|&v| v as f32));
        self.y0.clear();
        self.y0.extend(self.p.y.iter().map(|&v| v as f32));
        let h = 2.0;
        let ymin = self.p.y.iter().cloned().fold(f64::INFINITY, f64::min);
        let ymax = self.p.y.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
        let nb = (((ymax - ymin) / h).ceil() as usize).clamp(1, 4096);
        self.prof_sum.clear();
        self.prof_sum.resize(nb, 0.0);
        self.prof_cnt.clear();
        self.prof_cnt.resize(nb, 0.0);
        for i in 0..n {
            let b = (((self.p.y[i] - ymin) / h) as usize).min(nb - 1);
            self.prof_sum[b] += self.vxh[i];
            self.prof_cnt[b] += 1.0;
        }
        let mut last = 0.0;
        for b in 0..nb {
            if self.prof_cnt[b] > 0.0 {
                last = self.prof_sum[b] / self.prof_cnt[b];
            }
            self.prof_sum[b] = last; // now the bin value (empty bins: value below)
        }
        // Lipschitz constant of the piecewise-linear profile through the bin centres.
        let mut g: f64 = 0.0;
        let mut umax: f64 = 0.0;
        for b in 0..nb {
            umax = umax.max(self.prof_sum[b].abs());
            if b + 1 < nb {
                g = g.max((self.prof_sum[b + 1] - self.prof_sum[b]).abs() / h);
            }
        }
        let prof = &self.prof_sum;
        let at = |y: f64| -> f64 {
            let s = (y - ymin) / h - 0.5;
            if s <= 0.0 {
                return prof[0];
            }
            let b = s as usize;
            if b + 1 >= nb {
                return prof[nb - 1];
            }
            let f = s - b as f64;
            prof[b] + f * (prof[b + 1] - prof[b])
        };
        self.u0.clear();
        for i in 0..n {
            self.u0.push(at(self.p.y[i]) as f32);
        }
        // Largest |u| of disks that can reach a base disk (height ≤ base top + r_max + skin).
        let reach = self
            .base_y
            .iter()
            .zip(&self.base_r)
            .map(|(y, r)| y + r)
            .fold(f64::NEG_INFINITY, f64::max)
            + self.rmax
            + self.controls.skin;
        let mut ulow: f64 = 0.0;
        if !self.base_x.is_empty() {
            let ytop = reach + self.controls.skin;
            for b in 0..nb {
                let lo = ymin + b as f64 * h - h;
                if lo <= ytop {
                    ulow = ulow.max(self.prof_sum[b].abs());
                }
            }
        }
        self.ref_g = g;
        self.ref_umax = umax * (1.0 + 1e-6);
        let yabs = ymin.abs().max(ymax.abs());
        // f32 rounding of x₀, y₀ (half an ulp ≤ 2⁻²⁴|v|) plus slack for f64 round-off.
        self.ref_eps = (self.scene.length + yabs) * 2f64.powi(-24) + 1e-9;
        self.ref_ulow = ulow;
    }

    /// Is the Verlet list possibly invalid now? A pair (i, j) that is not listed had
    /// |s₀| ≥ r_i + r_j + skin at the build. With displacements d = e + u(y₀)τ x̂ (e as in the
    /// drift pass, |e| ≤ e_max): touching now needs |s_y| < r_i + r_j, so |Δy₀| < 2r_max + 2e_max,
    /// hence |d_i − d_j| ≤ 2e_max + G(2r_max + 2e_max)τ (G: Lipschitz constant of u); the list is
    /// valid while that stays below the skin. A base disk does not move: a disk that can reach
    /// one has |d| ≤ e_max + u_low τ, which must stay below the skin. Finally the x wrap of e
    /// needs |d_x| < L/2: u_max τ + e_max < L/4. With u ≡ 0 this is the classic
    /// "max displacement < skin/2" rule.
    fn needs_rebuild(&self, e: f64, tau: f64) -> bool {
        let skin = self.controls.skin;
        // Rounding of the f32 reference: x₀, y₀ (ref_eps) and u₀ (2⁻²⁴|u|τ).
        let e = e + self.ref_eps + self.ref_umax * tau * 2f64.powi(-24);
        let pair = 2.0 * e + self.ref_g * (2.0 * self.rmax + 2.0 * e) * tau;
        let base = if self.base_x.is_empty() {
            0.0
        } else {
            e + self.ref_ulow * tau
        };
        let wrap = self.ref_umax * tau + e;
        // Written so that NaN also rebuilds.
        !(pair < skin && base < skin && wrap < 0.25 * self.scene.length)
    }

    fn position_error(&self) -> DemError {
        let (t, step) = ((self.steps + 1) as f64 * self.controls.dt, self.steps + 1);
        let floor = self.scene.floor.unwrap_or(f64::NEG_INFINITY);
        for i in 0..self.p.len() {
            for (q, v) in [
                ("x velocity", self.vxh[i]),
                ("y velocity", self.vyh[i]),
                ("spin", self.wh[i]),
            ] {
                if !v.is_finite() {
                    return DemError::NonFinite {
                        t,
                        step,
                        particle: self.perm[i] as usize,
                        quantity: q,
                    };
                }
            }
            if !self.p.x[i].is_finite() {
                return DemError::NonFinite {
                    t,
                    step,
                    particle: self.perm[i] as usize,
                    quantity: "x position",
                };
            }
            if !self.p.y[i].is_finite() {
                return DemError::NonFinite {
                    t,
                    step,
                    particle: self.perm[i] as usize,
                    quantity: "y position",
                };
            }
            if self.p.y[i] < floor {
                return DemError::ThroughBase {
                    t,
                    step,
                    particle: self.perm[i] as usize,
                    y: self.p.y[i],
                };
            }
        }
        DemError::NonFinite {
            t,
            step,
            particle: 0,
            quantity: "position (sum overflowed)",
        }
    }

    /// The largest overlap beyond the limit (slow path, only after the force loop flagged one).
    fn overlap_error(&self, t: f64, step: u64) -> DemError {
        let mut worst: Option<(f64, usize, String, f64)> = None;
        let lim = self.controls.max_overlap;
        let perm = &self.perm;
        let mut consider = |d: f64, rs: f64, i: usize, who: String| {
            if d > lim * rs && worst.as_ref().is_none_or(|w| d > w.0) {
                worst = Some((d, perm[i] as usize, who, lim * rs));
            }
        };
        let nl = &self.nl;
        for r in 0..nl.rows.len() {
            let i = nl.rows[r] as usize;
            for k in nl.start[r] as usize..nl.start[r + 1] as usize {
                let j = nl.pj[k] as usize;
                let (dx, dy) = self.min_image(self.p.x[i] - self.p.x[j], self.p.y[i] - self.p.y[j]);
                let rs = self.p.radius[i] + self.p.radius[j];
                consider(
                    rs - (dx * dx + dy * dy).sqrt(),
                    rs,
                    i,
                    format!("particle {}", perm[j]),
                );
            }
        }
        for k in 0..nl.bi.len() {
            let (i, b) = (nl.bi[k] as usize, nl.bk[k] as usize);
            let (dx, dy) =
                self.min_image(self.p.x[i] - self.base_x[b], self.p.y[i] - self.base_y[b]);
            let rs = self.p.radius[i] + self.base_r[b];
            consider(
                rs - (dx * dx + dy * dy).sqrt(),
                rs,
                i,
                format!("base disk {b}"),
            );
        }
        match worst {
            Some((overlap, particle, partner, limit)) => DemError::Overlap {
                t,
                step,
                particle,
                partner,
                overlap,
                limit,
            },
            None => DemError::NonFinite {
                t,
                step,
                particle: 0,
                quantity: "overlap (non-finite distance)",
            },
        }
    }

    #[inline]
    fn min_image(&self, dx: f64, dy: f64) -> (f64, f64) {
        let (l, hl) = (self.kern.l, self.kern.hl);
        let dx = if dx > hl {
            dx - l
        } else if dx < -hl {
            dx + l
        } else {
            dx
        };
        (dx, dy)
    }

    /// Initial force evaluation (no history yet to update: ξ stays 0 except for the first increment).
    fn compute_forces(&mut self) -> bool {
        let np = self.p.len();
        self.fx[..np].copy_from_slice(&self.gxm[..np]);
        self.fy[..np].copy_from_slice(&self.gym[..np]);
        self.tq[..np].fill(0.0);
        match (self.mono, self.fric) {
            (true, true) => self.forces::<true, true>(0),
            (true, false) => self.forces::<true, false>(0),
            (false, true) => self.forces::<false, true>(0),
            (false, false) => self.forces::<false, false>(0),
        }
    }

    /// Gravity plus all contact forces at the current positions and (half-step) velocities.
    /// Updates the tangential history. Returns true when an overlap exceeds the safe limit.
    /// Expects fx, fy = m g and tq = 0 on entry (reset fused into the drift pass). `stamp` is
    /// the step count this evaluation belongs to (for the slip records).
    fn forces<const M: bool, const F: bool>(&mut self, stamp: u64) -> bool {
        let k = self.kern;
        let p = &self.p;
        let nl = &mut self.nl;
        // SAFETY: every index read below is < np: the list was built from (or validated against)
        // these particles (`NeighborList::build` only stores ids < np, `validate` checks restored
        // lists), `start` is monotone with last entry = pj.len() = hist.len(), and base indices
        // are < base_x.len() = base_y.len() = base_r.len(). fx/fy/tq/inv arrays have length np.
        let mut over = false;
        // O(1) guards of the invariants the unchecked loop relies on (cheap, once per step).
        assert!(nl.pi.len() == nl.pj.len() && nl.hist.len() == nl.pj.len());
        assert!(nl.bk.len() == nl.bi.len() && nl.bhist.len() == nl.bi.len());
        assert!(self.vxh.len() == p.len() && self.fx.len() == p.len() && self.tq.len() == p.len());
        assert!(self.slip_e.len() == nl.pj.len() && self.slip_at.len() == nl.pj.len());
        assert!(self.bslip_e.len() == nl.bi.len() && self.bslip_at.len() == nl.bi.len());
        unsafe {
            let (x, y, vx, vy, w, r, m) = (
                p.x.as_ptr(),
                p.y.as_ptr(),
                self.vxh.as_ptr(),
                self.vyh.as_ptr(),
                self.wh.as_ptr(),
                p.radius.as_ptr(),
                p.mass.as_ptr(),
            );
            let (fx, fy, tq) = (
                self.fx.as_mut_ptr(),
                self.fy.as_mut_ptr(),
                self.tq.as_mut_ptr(),
            );
            let pi = nl.pi.as_ptr();
            let pj = nl.pj.as_ptr();
            let hist = nl.hist.as_mut_ptr();
            let (se, sa) = (self.slip_e.as_mut_ptr(), self.slip_at.as_mut_ptr());
            // One flat loop over all pairs (no per-row loop exits to mispredict).
            for kk in 0..nl.pj.len() {
                let i = *pi.add(kk) as usize;
                let j = *pj.add(kk) as usize;
                let mut dx = *x.add(i) - *x.add(j);
                if dx > k.hl {
                    dx -= k.l;
                } else if dx < -k.hl {
                    dx += k.l;
                }
                let dy = *y.add(i) - *y.add(j);
                let r2 = dx * dx + dy * dy;
                let (ri, rj) = if M {
                    (0.5 * k.rs_c, 0.5 * k.rs_c)
                } else {
                    (*r.add(i), *r.add(j))
                };
                let rs = if M { k.rs_c } else { ri + rj };
                if r2 >= rs * rs {
                    if F {
                        *hist.add(kk) = 0.0;
                    }
                    continue;
                }
                let rr = r2.sqrt();
                let inv = 1.0 / rr;
                let (nx, ny) = (dx * inv, dy * inv);
                let delta = rs - rr;
                over |= delta > k.lim * rs;
                let meff = if M {
                    k.meff_c
                } else {
                    let (mi, mj) = (*m.add(i), *m.add(j));
                    mi * mj / (mi + mj)
                };
                let vrx = *vx.add(i) - *vx.add(j);
                let vry = *vy.add(i) - *vy.add(j);
                let vn = vrx * nx + vry * ny;
                let fn_ = k.kn * delta - meff * k.gn * vn;
                let (cfx, cfy);
                if F {
                    // Contact-point slip along t = ẑ × n: v_t = (v_i − v_j)·t − (R_i ω_i + R_j ω_j)
                    // (ω × (−R_i n) = −R_i ω t for i's contact point; derivation and the
                    // PHYSICS.md form in `contact.rs`). Law: `tangential`.
                    let vt = vry * nx - vrx * ny - (ri * *w.add(i) + rj * *w.add(j));
                    let (xi_new, ft) = tangential(
                        &k,
                        *hist.add(kk),
                        vt,
                        meff,
                        fn_,
                        se.add(kk),
                        sa.add(kk),
                        stamp,
                    );
                    *hist.add(kk) = xi_new;
                    cfx = fn_ * nx - ft * ny;
                    cfy = fn_ * ny + ft * nx;
                    *tq.add(i) -= ri * ft;
                    *tq.add(j) -= rj * ft;
                } else {
                    cfx = fn_ * nx;
                    cfy = fn_ * ny;
                }
                *fx.add(i) += cfx;
                *fy.add(i) += cfy;
                *fx.add(j) -= cfx;
                *fy.add(j) -= cfy;
            }
            // Base pairs: the partner is fixed (v = 0, ω = 0) and m_eff = m_i.
            let (bx, by, br) = (
                self.base_x.as_ptr(),
                self.base_y.as_ptr(),
                self.base_r.as_ptr(),
            );
            let (bi, bk, bh) = (nl.bi.as_ptr(), nl.bk.as_ptr(), nl.bhist.as_mut_ptr());
            let (bse, bsa) = (self.bslip_e.as_mut_ptr(), self.bslip_at.as_mut_ptr());
            for kk in 0..nl.bi.len() {
                let i = *bi.add(kk) as usize;
                let b = *bk.add(kk) as usize;
                let mut dx = *x.add(i) - *bx.add(b);
                if dx > k.hl {
                    dx -= k.l;
                } else if dx < -k.hl {
                    dx += k.l;
                }
                let dy = *y.add(i) - *by.add(b);
                let r2 = dx * dx + dy * dy;
                let ri = *r.add(i);
                let rs = ri + *br.add(b);
                if r2 >= rs * rs {
                    if F {
                        *bh.add(kk) = 0.0;
                    }
                    continue;
                }
                let rr = r2.sqrt();
                let inv = 1.0 / rr;
                let (nx, ny) = (dx * inv, dy * inv);
                let delta = rs - rr;
                over |= delta > k.lim * rs;
                let meff = *m.add(i);
                let (vrx, vry) = (*vx.add(i), *vy.add(i));
                let vn = vrx * nx + vry * ny;
                let fn_ = k.kn * delta - meff * k.gn * vn;
                if F {
                    let vt = vry * nx - vrx * ny - ri * *w.add(i);
                    let (xi_new, ft) = tangential(
                        &k,
                        *bh.add(kk),
                        vt,
                        meff,
                        fn_,
                        bse.add(kk),
                        bsa.add(kk),
                        stamp,
                    );
                    *bh.add(kk) = xi_new;
                    *fx.add(i) += fn_ * nx - ft * ny;
                    *fy.add(i) += fn_ * ny + ft * nx;
                    *tq.add(i) -= ri * ft;
                } else {
                    *fx.add(i) += fn_ * nx;
                    *fy.add(i) += fn_ * ny;
                }
            }
        }
        over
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

    /// Position of internal disk `i` after the next drift, with the drift pass's own operations
    /// (so the next force evaluation's contact test can be predicted bit for bit).
    #[inline]
    fn next_position(&self, i: usize) -> (f64, f64) {
        let (dt, l) = (self.controls.dt, self.kern.l);
        let c = if self.steps == 0 {
            self.hdt_im[i]
        } else {
            self.dt_im[i]
        };
        let a = self.vxh[i] + self.fx[i] * c;
        let b = self.vyh[i] + self.fy[i] * c;
        let xt = self.p.x[i] + dt * a;
        let xw = if xt >= l { xt - l } else { xt };
        let xn = if xw < 0.0 { xw + l } else { xw };
        (xn, self.p.y[i] + dt * b)
    }

    /// Will the next force evaluation find this pair apart (and so reset its history)?
    /// `xj` is the partner's next position (a base disk's own position).
    #[inline]
    fn opens_next(&self, xi: (f64, f64), xj: (f64, f64), rs: f64) -> bool {
        let mut dx = xi.0 - xj.0;
        if dx > self.kern.hl {
            dx -= self.kern.l;
        } else if dx < -self.kern.hl {
            dx += self.kern.l;
        }
        let dy = xi.1 - xj.1;
        dx * dx + dy * dy >= rs * rs
    }

    /// Evaluate one contact for observation from the current state: positions x_k, full-step
    /// velocities v_k (`o.v*`), the half-step velocities u_{k−1/2} the integrator's force
    /// evaluation used (`o.u*`), the stored history ξ_k and this step's slip record.
    /// Returns (normal, force on i, overlap, dissipated power).
    ///
    /// Power, chosen so that Σ_k P_k dt over a contact is exactly the mechanical energy the
    /// integrator removes (up to the normal spring's O((ω_c dt)²) end terms). Velocity Verlet
    /// changes the kinetic energy (translational + rotational) by F_k·V_k dt per step, V_k the
    /// full-step contact-point velocity, so the loss is −Σ F_k·V_k dt; splitting F_k into its parts:
    /// - normal and tangential dashpots, F = −m_eff γ u (u: half-step velocity): m_eff γ_n u_n v_n
    ///   + m_eff γ_t u_t v_t;
    /// - the tangential spring: its work telescopes except for the Coulomb rescaling, whose loss
    ///   D_k (see `tangential`) is recorded by the force loop, giving D_k/dt;
    /// - when the contact opens at the next step the spring's stored ½k_t ξ² is lost with the
    ///   history reset (exactly ½k_t ξ_k(ξ_k + Δ_{k+1}), Δ_{k+1} = u_t,k+½ dt, u_{k+½} = 2v_k − u_{k−½});
    ///   it is reported in this, the contact's last frame, divided by dt. It is not negligible:
    ///   the undamped tangential spring can still hold up to (μ m_eff γ_n v_n)²/(2k_t) at
    ///   separation, because |F_n| counts the (attractive) dashpot force.
    ///
    /// The mechanism is the LAMMPS gran/hooke/history convention (history rescaled to the
    /// Coulomb cap, reset when the contact opens); the energy bookkeeping is derived here.
    fn observe(&self, o: &Obs) -> Option<([f64; 2], [f64; 2], f64, f64)> {
        let (dx, dy, rs, meff) = (o.dx, o.dy, o.rs, o.meff);
        let r2 = dx * dx + dy * dy;
        if r2 >= rs * rs {
            return None;
        }
        let rr = r2.sqrt();
        let (nx, ny) = (dx / rr, dy / rr);
        let delta = rs - rr;
        let vn = o.vrx * nx + o.vry * ny;
        let un = o.urx * nx + o.ury * ny;
        let fn_ = self.kern.kn * delta - meff * self.kern.gn * vn;
        let mut power = meff * self.kern.gn * un * vn;
        let mut ft = 0.0;
        if self.fric {
            // Contact-point slip along t = ẑ × n (sign: see `forces`).
            let vt = o.vry * nx - o.vrx * ny - o.w;
            let ut = o.ury * nx - o.urx * ny - o.uw;
            ft = -self.kern.kt * o.xi - meff * self.kern.gt * vt;
            power += meff * self.kern.gt * ut * vt + o.slip / self.kern.dt;
            if o.opens {
                let d_next = (2.0 * vt - ut) * self.kern.dt;
                power += 0.5 * self.kern.kt * o.xi * (o.xi + d_next) / self.kern.dt;
            }
        }
        Some((
            [nx, ny],
            [fn_ * nx - ft * ny, fn_ * ny + ft * nx],
            delta,
            power,
        ))
    }

    /// The current state with all contacts and their forces. `&mut self` only to reuse buffers.
    ///
    /// Contact forces are evaluated from the current positions, full-step velocities and spins
    /// and the stored tangential history; the integrator's own force evaluation used half-step
    /// velocities, so the dashpot parts differ by O(dt) (relative ≈ γ_n dt/2). Nothing in the
    /// simulation state is written.
    pub fn frame(&mut self) -> Frame<'_> {
        let mut contacts = std::mem::take(&mut self.contacts);
        contacts.clear();
        let p = &self.p;
        let nl = &self.nl;
        let step = self.steps;
        for row in 0..nl.rows.len() {
            let i = nl.rows[row] as usize;
            for kk in nl.start[row] as usize..nl.start[row + 1] as usize {
                let j = nl.pj[kk] as usize;
                let (dx, dy) = self.min_image(p.x[i] - p.x[j], p.y[i] - p.y[j]);
                let (mi, mj) = (p.mass[i], p.mass[j]);
                let meff = if self.mono {
                    self.kern.meff_c
                } else {
                    mi * mj / (mi + mj)
                };
                let rs = p.radius[i] + p.radius[j];
                if dx * dx + dy * dy >= rs * rs {
                    continue;
                }
                let (ri, rj) = (p.radius[i], p.radius[j]);
                let o = Obs {
                    dx,
                    dy,
                    vrx: p.vx[i] - p.vx[j],
                    vry: p.vy[i] - p.vy[j],
                    w: ri * p.omega[i] + rj * p.omega[j],
                    urx: self.vxh[i] - self.vxh[j],
                    ury: self.vyh[i] - self.vyh[j],
                    uw: ri * self.wh[i] + rj * self.wh[j],
                    rs,
                    meff,
                    xi: if self.fric { nl.hist[kk] } else { 0.0 },
                    slip: if self.fric && self.slip_at[kk] == step {
                        self.slip_e[kk]
                    } else {
                        0.0
                    },
                    opens: self.fric
                        && self.opens_next(self.next_position(i), self.next_position(j), rs),
                };
                if let Some((normal, force, overlap, power)) = self.observe(&o) {
                    contacts.push(ContactView {
                        i: self.perm[i],
                        j: self.perm[j],
                        base: false,
                        normal,
                        branch: [dx, dy],
                        force,
                        overlap,
                        power,
                    });
                }
            }
        }
        for kk in 0..nl.bi.len() {
            let (i, b) = (nl.bi[kk] as usize, nl.bk[kk] as usize);
            let (dx, dy) = self.min_image(p.x[i] - self.base_x[b], p.y[i] - self.base_y[b]);
            let rs = p.radius[i] + self.base_r[b];
            if dx * dx + dy * dy >= rs * rs {
                continue;
            }
            let o = Obs {
                dx,
                dy,
                vrx: p.vx[i],
                vry: p.vy[i],
                w: p.radius[i] * p.omega[i],
                urx: self.vxh[i],
                ury: self.vyh[i],
                uw: p.radius[i] * self.wh[i],
                rs,
                meff: p.mass[i],
                xi: if self.fric { nl.bhist[kk] } else { 0.0 },
                slip: if self.fric && self.bslip_at[kk] == step {
                    self.bslip_e[kk]
                } else {
                    0.0
                },
                opens: self.fric
                    && self.opens_next(self.next_position(i), (self.base_x[b], self.base_y[b]), rs),
            };
            if let Some((normal, force, overlap, power)) = self.observe(&o) {
                contacts.push(ContactView {
                    i: self.perm[i],
                    j: b as u32,
                    base: true,
                    normal,
                    branch: [dx, dy],
                    force,
                    overlap,
                    power,
                });
            }
        }
        self.contacts = contacts;
        Frame {
            t: self.time(),
            step: self.steps,
            scene: &self.scene,
            particles: &self.ext,
            contacts: &self.contacts,
        }
    }

    /// Time-series row at the current state (see [`SeriesSample`]).
    pub fn series_sample(&self) -> SeriesSample {
        let p = &self.p;
        let n = p.len();
        let (mut ke, mut ke_rot, mut vx) = (0.0, 0.0, 0.0);
        let mut tops = Vec::with_capacity(n);
        for i in 0..n {
            ke += 0.5 * p.mass[i] * (p.vx[i] * p.vx[i] + p.vy[i] * p.vy[i]);
            ke_rot += 0.5 * p.inertia[i] * p.omega[i] * p.omega[i];
            vx += p.vx[i];
            tops.push(p.y[i] + p.radius[i]);
        }
        // 99th percentile (nearest rank).
        let rank = ((0.99 * n as f64).ceil() as usize).clamp(1, n) - 1;
        let (_, s, _) = tops.select_nth_unstable_by(rank, f64::total_cmp);
        let surface = *s;
        let mut max_ov: f64 = 0.0;
        let nl = &self.nl;
        for row in 0..nl.rows.len() {
            let i = nl.rows[row] as usize;
            for kk in nl.start[row] as usize..nl.start[row + 1] as usize {
                let j = nl.pj[kk] as usize;
                let (dx, dy) = self.min_image(p.x[i] - p.x[j], p.y[i] - p.y[j]);
                max_ov = max_ov.max(p.radius[i] + p.radius[j] - (dx * dx + dy * dy).sqrt());
            }
        }
        for kk in 0..nl.bi.len() {
            let (i, b) = (nl.bi[kk] as usize, nl.bk[kk] as usize);
            let (dx, dy) = self.min_image(p.x[i] - self.base_x[b], p.y[i] - self.base_y[b]);
            max_ov = max_ov.max(p.radius[i] + self.base_r[b] - (dx * dx + dy * dy).sqrt());
        }
        let nf = n as f64;
        SeriesSample {
            t: self.time(),
            ke: ke / nf,
            ke_rot: ke_rot / nf,
            vx_mean: vx / nf,
            surface,
            max_overlap: max_ov,
        }
    }

    /// Complete state (binary, f64 by bit pattern) so that a restored run continues bit-identically.
    pub fn checkpoint(&self) -> Checkpoint {
        let mut w = Writer(Vec::new());
        w.bytes(CK_MAGIC);
        let s = &self.scene;
        w.f(s.length);
        w.f(s.gravity[0]);
        w.f(s.gravity[1]);
        w.u(s.base.len() as u64);
        for b in &s.base {
            w.f(b.x);
            w.f(b.y);
            w.f(b.radius);
        }
        w.u(s.floor.is_some() as u64);
        w.f(s.floor.unwrap_or(0.0));
        let l = &self.law;
        for v in [l.kn, l.kt, l.gamma_n, l.gamma_t, l.mu] {
            w.f(v);
        }
        let c = &self.controls;
        for v in [c.dt, c.skin, c.min_steps_per_collision, c.max_overlap] {
            w.f(v);
        }
        let p = &self.p;
        for v in [
            &p.x, &p.y, &self.vxh, &self.vyh, &self.wh, &p.radius, &p.mass, &p.inertia, &self.fx,
            &self.fy, &self.tq,
        ] {
            w.fs(v);
        }
        let nl = &self.nl;
        for v in [&nl.rows, &nl.start, &nl.pj, &nl.bi, &nl.bk, &self.perm] {
            w.us(v);
        }
        w.u(self.rebuilds_since_reorder);
        w.fs(&nl.hist);
        w.fs(&nl.bhist);
        // The slip records of the current step (the only ones a frame reads), sparse.
        for (e, at) in [
            (&self.slip_e, &self.slip_at),
            (&self.bslip_e, &self.bslip_at),
        ] {
            let cur: Vec<usize> = (0..at.len()).filter(|&k| at[k] == self.steps).collect();
            w.u(cur.len() as u64);
            for k in cur {
                w.u(k as u64);
                w.f(e[k]);
            }
        }
        w.u(self.steps);
        for v in [&self.x0, &self.y0, &self.u0] {
            w.fs(&v.iter().map(|&a| a as f64).collect::<Vec<f64>>());
        }
        w.f(self.ref_eps);
        w.f(self.ref_g);
        w.f(self.ref_umax);
        w.f(self.ref_ulow);
        w.u(self.rebuild_every);
        w.u(self.since_rebuild);
        w.u(self.n_rebuilds);
        Checkpoint { data: w.0 }
    }

    /// Rebuild a simulation from [`Simulation::checkpoint`]; continuing it is bit-identical.
    pub fn restore(ck: &Checkpoint) -> Result<Self, DemError> {
        let bad = |m: &str| DemError::Checkpoint(m.to_string());
        let mut r = Reader {
            d: &ck.data,
            pos: 0,
        };
        if r.take(CK_MAGIC.len()).ok_or_else(|| bad("truncated"))? != CK_MAGIC {
            return Err(bad(
                "not a granstudy engine checkpoint (wrong magic or version)",
            ));
        }
        let e = || bad("truncated or corrupt data");
        let length = r.f().ok_or_else(e)?;
        let gravity = [r.f().ok_or_else(e)?, r.f().ok_or_else(e)?];
        let nb = r.u().ok_or_else(e)? as usize;
        if nb > ck.data.len() {
            return Err(e());
        }
        let mut base = Vec::with_capacity(nb);
        for _ in 0..nb {
            base.push(super::FixedDisk {
                x: r.f().ok_or_else(e)?,
                y: r.f().ok_or_else(e)?,
                radius: r.f().ok_or_else(e)?,
            });
        }
        let has_floor = r.u().ok_or_else(e)? != 0;
        let fl = r.f().ok_or_else(e)?;
        let scene = Scene {
            length,
            gravity,
            base,
            floor: has_floor.then_some(fl),
        };
        let mut lv = [0.0; 5];
        for v in &mut lv {
            *v = r.f().ok_or_else(e)?;
        }
        let law = ContactLaw {
            kn: lv[0],
            kt: lv[1],
            gamma_n: lv[2],
            gamma_t: lv[3],
            mu: lv[4],
        };
        let mut cv = [0.0; 4];
        for v in &mut cv {
            *v = r.f().ok_or_else(e)?;
        }
        let controls = Controls {
            dt: cv[0],
            skin: cv[1],
            min_steps_per_collision: cv[2],
            max_overlap: cv[3],
        };
        let mut arrs: Vec<Vec<f64>> = Vec::new();
        for _ in 0..11 {
            arrs.push(r.fs().ok_or_else(e)?);
        }
        let mut it = arrs.into_iter();
        let mut nx = || it.next().unwrap();
        let mut p = Particles {
            x: nx(),
            y: nx(),
            vx: nx(),
            vy: nx(),
            omega: nx(),
            radius: nx(),
            mass: nx(),
            inertia: nx(),
        };
        let (fx, fy, tq) = (nx(), nx(), nx());
        let x_saved = p.x.clone();
        let mut sim = Self::assemble(scene, law, &mut p, controls)?;
        // assemble wraps x into [0, L); a checkpoint is always wrapped already.
        if x_saved
            .iter()
            .zip(&p.x)
            .any(|(a, b)| a.to_bits() != b.to_bits())
        {
            return Err(bad("positions outside the periodic strip"));
        }
        let n = p.len();
        if fx.len() != n || fy.len() != n || tq.len() != n {
            return Err(bad("force arrays do not match the particles"));
        }
        sim.p = p;
        sim.fx = fx;
        sim.fy = fy;
        sim.tq = tq;
        let mut nl = NeighborList::default();
        nl.rows = r.us().ok_or_else(e)?;
        nl.start = r.us().ok_or_else(e)?;
        nl.pj = r.us().ok_or_else(e)?;
        nl.bi = r.us().ok_or_else(e)?;
        nl.bk = r.us().ok_or_else(e)?;
        sim.perm = r.us().ok_or_else(e)?;
        sim.rebuilds_since_reorder = r.u().ok_or_else(e)?;
        let mut seen = vec![false; n];
        if sim.perm.len() != n
            || sim
                .perm
                .iter()
                .any(|&i| (i as usize) >= n || std::mem::replace(&mut seen[i as usize], true))
        {
            return Err(bad("particle permutation is not a permutation"));
        }
        nl.hist = r.fs().ok_or_else(e)?;
        nl.bhist = r.fs().ok_or_else(e)?;
        nl.validate(n, sim.base_x.len())
            .map_err(DemError::Checkpoint)?;
        nl.expand_rows();
        sim.nl = nl;
        sim.reset_slip();
        let mut slips: Vec<(usize, f64)> = Vec::new();
        let mut bslips: Vec<(usize, f64)> = Vec::new();
        for (list, len) in [
            (&mut slips, sim.slip_e.len()),
            (&mut bslips, sim.bslip_e.len()),
        ] {
            let c = r.u().ok_or_else(e)? as usize;
            if c > len {
                return Err(bad("slip records do not match the neighbour list"));
            }
            for _ in 0..c {
                let k = r.u().ok_or_else(e)? as usize;
                if k >= len {
                    return Err(bad("slip record refers to a pair that does not exist"));
                }
                list.push((k, r.f().ok_or_else(e)?));
            }
        }
        sim.steps = r.u().ok_or_else(e)?;
        for (k, v) in slips {
            sim.slip_e[k] = v;
            sim.slip_at[k] = sim.steps;
        }
        for (k, v) in bslips {
            sim.bslip_e[k] = v;
            sim.bslip_at[k] = sim.steps;
        }
        // f32 values round-trip exactly through f64.
        sim.x0 = r.fs().ok_or_else(e)?.iter().map(|&a| a as f32).collect();
        sim.y0 = r.fs().ok_or_else(e)?.iter().map(|&a| a as f32).collect();
        sim.u0 = r.fs().ok_or_else(e)?.iter().map(|&a| a as f32).collect();
        sim.ref_eps = r.f().ok_or_else(e)?;
        sim.ref_g = r.f().ok_or_else(e)?;
        sim.ref_umax = r.f().ok_or_else(e)?;
        sim.ref_ulow = r.f().ok_or_else(e)?;
        if sim.x0.len() != n || sim.y0.len() != n || sim.u0.len() != n {
            return Err(bad("reference arrays do not match the particles"));
        }
        sim.rebuild_every = r.u().ok_or_else(e)?;
        sim.since_rebuild = r.u().ok_or_else(e)?;
        sim.n_rebuilds = r.u().ok_or_else(e)?;
        // The arrays read as velocities are the internal u; observers' v follow from them.
        sim.sync_external();
        if r.pos != ck.data.len() {
            return Err(bad("trailing data"));
        }
        Ok(sim)
    }
}

/// Inputs of [`Simulation::observe`] for one pair (see there).
struct Obs {
    dx: f64,
    dy: f64,
    vrx: f64,
    vry: f64,
    w: f64,
    urx: f64,
    ury: f64,
    uw: f64,
    rs: f64,
    meff: f64,
    xi: f64,
    slip: f64,
    opens: bool,
}

/// Re-sort internal storage every this many (criterion-triggered) list rebuilds.
///
/// A/B measured (CPU time, median of 7, loaded 2-core machine; callgrind instruction counts
/// for the load-immune part): at L = 20 (steady state after 1000 τ) the f32 reference and the
/// re-sort cost ≤ 0.8 % instructions (92.2 → 92.9 per particle-step) and no measurable time
/// (112 vs 110 M particle-steps/s); at L = 1280 from a fully mixed storage order they raise
/// the throughput from 56 M (neither) to 63 M (f32) to 86 M (both). So both stay on at every N.
const REORDER_EVERY: u64 = 8;

struct DriftArgs {
    dt: f64,
    l: f64,
    floor: f64,
    /// Kick factor dt/m (or ½dt/m on the first step) of a monodisperse system.
    c_mono: f64,
    /// Time since the last list build after this step [τ].
    tau: f64,
}

/// Positions at the last list build and the reference x velocity of each disk there.
struct RefState<'a> {
    x0: &'a [f32],
    y0: &'a [f32],
    u: &'a [f32],
}

/// Kick and drift of all disks; resets the forces to gravity. Returns (max |e|², bad): e is a
/// disk's displacement since the last list build minus the reference shear displacement
/// u(y₀)·τ x̂ (see `needs_rebuild`); bad flags a non-finite position (which a non-finite force
/// or velocity also produces) or a disk below the floor. Written branch-free (selects; the max
/// as an integer max over the bit patterns of the non-negative |e|², which orders like the
/// values) so that it vectorises.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn drift_body<const M: bool>(
    d: &DriftArgs,
    x: &mut [f64],
    y: &mut [f64],
    vx: &mut [f64],
    vy: &mut [f64],
    fx: &mut [f64],
    fy: &mut [f64],
    fac: &[f64],
    gx: &[f64],
    gy: &[f64],
    rf: &RefState,
) -> (f64, bool) {
    let n = x.len();
    let (x0, y0, u0) = (&rf.x0[..n], &rf.y0[..n], &rf.u[..n]);
    let hl = 0.5 * d.l;
    let (y, vx, vy, fx, fy, fac, gx, gy) = (
        &mut y[..n],
        &mut vx[..n],
        &mut vy[..n],
        &mut fx[..n],
        &mut fy[..n],
        &fac[..n],
        &gx[..n],
        &gy[..n],
    );
    let (g0x, g0y) = (gx[0], gy[0]);
    let mut vmax: u64 = 0;
    let mut bad = false;
    for i in 0..n {
        let c = if M { d.c_mono } else { fac[i] };
        let a = vx[i] + fx[i] * c;
        let b = vy[i] + fy[i] * c;
        fx[i] = if M { g0x } else { gx[i] };
        fy[i] = if M { g0y } else { gy[i] };
        vx[i] = a;
        vy[i] = b;
        let xt = x[i] + d.dt * a;
        let xw = if xt >= d.l { xt - d.l } else { xt };
        let xn = if xw < 0.0 { xw + d.l } else { xw };
        x[i] = xn;
        let yn = y[i] + d.dt * b;
        y[i] = yn;
        let ex0 = xn - x0[i] as f64;
        let ex1 = if ex0 > hl { ex0 - d.l } else { ex0 };
        let ex = (if ex1 < -hl { ex1 + d.l } else { ex1 }) - u0[i] as f64 * d.tau;
        let ey = yn - y0[i] as f64;
        let e2 = (ex * ex + ey * ey).to_bits();
        vmax = if e2 > vmax { e2 } else { vmax };
        bad |= !(xn + yn).is_finite() | (yn < d.floor);
    }
    (f64::from_bits(vmax), bad)
}

#[allow(clippy::too_many_arguments)]
fn drift<const M: bool>(
    d: &DriftArgs,
    x: &mut [f64],
    y: &mut [f64],
    vx: &mut [f64],
    vy: &mut [f64],
    fx: &mut [f64],
    fy: &mut [f64],
    fac: &[f64],
    gx: &[f64],
    gy: &[f64],
    rf: &RefState,
) -> (f64, bool) {
    drift_body::<M>(d, x, y, vx, vy, fx, fy, fac, gx, gy, rf)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[allow(clippy::too_many_arguments)]
unsafe fn drift_avx2<const M: bool>(
    d: &DriftArgs,
    x: &mut [f64],
    y: &mut [f64],
    vx: &mut [f64],
    vy: &mut [f64],
    fx: &mut [f64],
    fy: &mut [f64],
    fac: &[f64],
    gx: &[f64],
    gy: &[f64],
    rf: &RefState,
) -> (f64, bool) {
    drift_body::<M>(d, x, y, vx, vy, fx, fy, fac, gx, gy, rf)
}

/// The tangential law (PHYSICS.md L2, LAMMPS gran/hooke/history convention).
///
/// ξ += v_t dt; F_t = −k_t ξ − m_eff γ_t v_t; if |F_t| > μ|F_n| (|F_n| = |k_n δ − m_eff γ_n v_n|, the
/// total normal force, not clamped at 0, as LAMMPS does) then F_t is scaled to ±μ|F_n| and ξ is
/// rescaled so that spring plus dashpot give exactly the capped force:
/// ξ ← s(ξ + m_eff γ_t v_t/k_t) − m_eff γ_t v_t/k_t, s = μ|F_n|/|F_t| (with γ_t = 0: the spring
/// alone carries μ|F_n|). Returns (new ξ, F_t along t = ẑ × n).
///
/// When the cap binds it also records, at `rec_e`/`rec_at` (stamped with `stamp`), the spring
/// energy this step's slip dissipates, D = ½k_t (ξ_trial − ξ_new)(ξ_old + ξ_new). This is the
/// exact discrete loss of the integrator: the work of the spring force −k_t ξ_k on the
/// full-step velocities, Σ_k k_t ξ_k V_k dt with V_k dt = ½(Δ_k + Δ_{k+1}) and
/// Δ_k = ξ_trial,k − ξ_{k−1}, equals a telescoping sum (zero over a contact that starts and ends
/// relaxed) minus Σ_k D_k. It differs from the removed spring energy ½k_t(ξ_trial² − ξ_new²)
/// (LAMMPS gran/hooke/history's rescaling read as an energy) by ½k_t(ξ_trial − ξ_new)Δ_k = O(dt²).
/// # Safety
/// `rec_e` and `rec_at` must be valid for writes.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
unsafe fn tangential(
    k: &Kernel,
    xi_old: f64,
    vt: f64,
    meff: f64,
    fn_: f64,
    rec_e: *mut f64,
    rec_at: *mut u64,
    stamp: u64,
) -> (f64, f64) {
    let mut xi = xi_old + vt * k.dt;
    let damp = meff * k.gt * vt;
    let mut ft = -k.kt * xi - damp;
    let cap = k.mu * fn_.abs();
    if ft.abs() > cap {
        let s = cap / ft.abs();
        ft *= s;
        let trial = xi;
        xi = if k.kt > 0.0 {
            s * (xi + damp / k.kt) - damp / k.kt
        } else {
            0.0
        };
        *rec_e = 0.5 * k.kt * (trial - xi) * (xi_old + xi);
        *rec_at = stamp;
    }
    (xi, ft)
}

const CK_MAGIC: &[u8] = b"granstudy-dem-ck-v4\0";

struct Writer(Vec<u8>);
impl Writer {
    fn bytes(&mut self, b: &[u8]) {
        self.0.extend_from_slice(b);
    }
    fn u(&mut self, v: u64) {
        self.0.extend_from_slice(&v.to_le_bytes());
    }
    fn f(&mut self, v: f64) {
        self.u(v.to_bits());
    }
    fn fs(&mut self, v: &[f64]) {
        self.u(v.len() as u64);
        for &x in v {
            self.f(x);
        }
    }
    fn us(&mut self, v: &[u32]) {
        self.u(v.len() as u64);
        for &x in v {
            self.0.extend_from_slice(&x.to_le_bytes());
        }
    }
}

struct Reader<'a> {
    d: &'a [u8],
    pos: usize,
}
impl Reader<'_> {
    fn take(&mut self, n: usize) -> Option<&[u8]> {
        let s = self.d.get(self.pos..self.pos.checked_add(n)?)?;
        self.pos += n;
        Some(s)
    }
    fn u(&mut self) -> Option<u64> {
        Some(u64::from_le_bytes(self.take(8)?.try_into().ok()?))
    }
    fn f(&mut self) -> Option<f64> {
        self.u().map(f64::from_bits)
    }
    fn fs(&mut self) -> Option<Vec<f64>> {
        let n = self.u()? as usize;
        let b = self.take(n.checked_mul(8)?)?;
        Some(
            b.chunks_exact(8)
                .map(|c| f64::from_bits(u64::from_le_bytes(c.try_into().unwrap())))
                .collect(),
        )
    }
    fn us(&mut self) -> Option<Vec<u32>> {
        let n = self.u()? as usize;
        let b = self.take(n.checked_mul(4)?)?;
        Some(
            b.chunks_exact(4)
                .map(|c| u32::from_le_bytes(c.try_into().unwrap()))
                .collect(),
        )
    }
}
