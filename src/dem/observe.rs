//! Observation: read-only views of the state (frames with every contact's force and dissipated
//! power, time-series rows). Nothing here writes the integrator's state, so observing a run
//! cannot change its trajectory.
use super::{Particles, Scene, Simulation};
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

impl Simulation {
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
