//! Time integration: velocity Verlet for translation and rotation, with the safety checks of
//! every step.
//!
//! Integrator (LAMMPS fix nve/sphere): v += ½dt F/m, x += dt v, ω += ½dt T/I; forces at the new
//! positions with these half-step velocities; v += ½dt F/m, ω += ½dt T/I. It is run in its
//! leapfrog form (one kick of dt per step on the half-step velocities, see `run`), which gives
//! the same trajectory with one pass over the disks.
use super::drift::{DriftArgs, DriftSlices};
use super::parallel::DISK_CHUNK;
use super::{DemError, Simulation};
use rayon::prelude::*;

impl Simulation {
    /// Advance `n` steps, checking safety.
    ///
    /// On error the state is left at the failing step (for inspection: it is the state that
    /// violated the check) and every later call returns the same error; the run cannot continue.
    pub fn step(&mut self, n: u64) -> Result<(), DemError> {
        if let Some(e) = &self.error {
            return Err(e.clone());
        }
        let go = |s: &mut Self| match (s.mono, s.fric) {
            (true, true) => s.run::<true, true>(n),
            (true, false) => s.run::<true, false>(n),
            (false, true) => s.run::<false, true>(n),
            (false, false) => s.run::<false, false>(n),
        };
        // With worker threads the whole loop runs inside the pool, so each parallel pass is
        // handed to workers of the same pool (cheaper than injecting it from outside).
        let r = match self.pool.clone() {
            Some(pool) => pool.install(|| go(self)),
            None => go(self),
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
        let mut result = Ok(());
        // The kick–drift result of a pass already run by the threaded force evaluation of the
        // step before (`forces_threads` with `next`): the same pass, run by the gather tasks.
        let mut drifted: Option<(f64, bool)> = None;
        for s in 0..n {
            // Kick and drift in one pass (leapfrog form of velocity Verlet): the internal
            // velocities u are v_{k−1/2}, so u += (dt/m) F_k gives v_{k+1/2} in one step; the very
            // first step uses ½dt (u_0 = v_0). The full-step velocities v_k = u + (½dt/m) F_k are
            // computed for observers only (`sync_external`), never fed back, so observation
            // cannot change the trajectory. `bad` collects non-finite values and disks below
            // the floor without a branch per disk (a NaN/inf force or velocity makes x or y
            // non-finite in this same pass).
            let first = self.steps == 0;
            let d = self.drift_args(first, l, floor);
            let (emax2, bad) = match drifted.take() {
                Some(r) => r,
                None => self.kick_drift::<M, F>(first, &d),
            };
            if bad {
                result = Err(self.position_error());
                break;
            }
            self.since_rebuild += 1;
            let natural = self.needs_rebuild(emax2.sqrt(), self.since_rebuild as f64 * dt);
            if natural || (self.rebuild_every > 0 && self.since_rebuild >= self.rebuild_every) {
                self.rebuild::<F>(!natural);
            }
            // The next step's drift, if this call makes one (never the first step's): the
            // threaded evaluation runs it in its gather; one thread leaves it to the loop.
            let next = (s + 1 < n).then(|| self.drift_args(false, l, floor));
            let (over, r) = self.forces::<M, F>(self.steps + 1, next.as_ref());
            drifted = r;
            self.steps += 1;
            if over {
                result = Err(self.overlap_error(self.steps as f64 * dt, self.steps));
                break;
            }
        }
        self.sync_external();
        result
    }

    /// The drift pass's constants for the coming step (`first`: the very first step, ½dt kicks).
    fn drift_args(&self, first: bool, l: f64, floor: f64) -> DriftArgs {
        let dt = self.controls.dt;
        DriftArgs {
            dt,
            l,
            floor,
            c_mono: if first { self.hdt_im[0] } else { self.dt_im[0] },
            ci_mono: if first { self.hdt_ii[0] } else { self.dt_ii[0] },
            i_uniform: self.i_uniform,
            tau: (self.since_rebuild + 1) as f64 * dt,
        }
    }

    /// Kick and drift of every disk (and the spin kick with friction), on the worker threads
    /// when there are any; returns (max |e|², bad) as `drift_body` defines them. The per-disk
    /// work is the same whatever the split, and the reductions are exact (see `parallel.rs`).
    fn kick_drift<const M: bool, const F: bool>(
        &mut self,
        first: bool,
        d: &DriftArgs,
    ) -> (f64, bool) {
        let np = self.p.len();
        let fac = if first {
            &self.hdt_im[..np]
        } else {
            &self.dt_im[..np]
        };
        let faci = if first {
            &self.hdt_ii[..np]
        } else {
            &self.dt_ii[..np]
        };
        let path = self.drift_path;
        let p = &mut self.p;
        let (x0, y0, u0) = (&self.x0[..np], &self.y0[..np], &self.u0[..np]);
        let (gx, gy) = (&self.gxm[..np], &self.gym[..np]);
        let (x, y, vx, vy, fx, fy, w, tq) = (
            &mut p.x[..np],
            &mut p.y[..np],
            &mut self.vxh[..np],
            &mut self.vyh[..np],
            &mut self.fx[..np],
            &mut self.fy[..np],
            &mut self.wh[..np],
            &mut self.tq[..np],
        );
        if self.pool.is_none() {
            let s = DriftSlices {
                x,
                y,
                vx,
                vy,
                fx,
                fy,
                w,
                tq,
                fac,
                faci,
                gx,
                gy,
                x0,
                y0,
                u0,
            };
            return path.run::<M, F>(d, s);
        }
        let c = DISK_CHUNK;
        let (m2, bad) = x
            .par_chunks_mut(c)
            .zip(y.par_chunks_mut(c))
            .zip(vx.par_chunks_mut(c))
            .zip(vy.par_chunks_mut(c))
            .zip(fx.par_chunks_mut(c))
            .zip(fy.par_chunks_mut(c))
            .zip(w.par_chunks_mut(c).zip(tq.par_chunks_mut(c)))
            .enumerate()
            .map(|(k, ((((((x, y), vx), vy), fx), fy), (w, tq)))| {
                let r = k * c..k * c + x.len();
                let s = DriftSlices {
                    x,
                    y,
                    vx,
                    vy,
                    fx,
                    fy,
                    w,
                    tq,
                    fac: &fac[r.clone()],
                    faci: &faci[r.clone()],
                    gx: &gx[r.clone()],
                    gy: &gy[r.clone()],
                    x0: &x0[r.clone()],
                    y0: &y0[r.clone()],
                    u0: &u0[r],
                };
                let (m2, bad) = path.run::<M, F>(d, s);
                (m2.to_bits(), bad)
            })
            .reduce(|| (0, false), |a, b| (a.0.max(b.0), a.1 | b.1));
        (f64::from_bits(m2), bad)
    }

    /// Full-step velocities and spins for observers: v_k = u + (½dt/m) F_k (u_0 = v_0 at step 0).
    pub(super) fn sync_external(&mut self) {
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
}
