//! The force loop: contact law L2 of Silbert et al., PRE 64, 051302 (2001), for every listed
//! pair, plus gravity.
//!
//! Normal: F_n = k_n δ − m_eff γ_n v_n along n (from j to i), δ = r_i + r_j − |x_i − x_j|.
//! Tangential: a spring on the accumulated slip ξ with a dashpot, capped by Coulomb friction
//! (`tangential`). Torques −R F_t on both disks. Sign conventions: [`super::contact`]; the law,
//! its parameters and the restitution relation: `docs/physics.md`.
use super::{DemError, Simulation};

/// Constants of the force kernel for one run.
#[derive(Debug, Clone, Copy)]
pub(super) struct Kernel {
    pub(super) l: f64,
    pub(super) hl: f64,
    pub(super) kn: f64,
    pub(super) kt: f64,
    pub(super) gn: f64,
    pub(super) gt: f64,
    pub(super) mu: f64,
    pub(super) dt: f64,
    /// Overlap limit as a fraction of r_i + r_j (= the pair's mean diameter).
    pub(super) lim: f64,
    /// Monodisperse shortcuts: r_i + r_j and m_eff of a pair.
    pub(super) rs_c: f64,
    pub(super) meff_c: f64,
}

impl Simulation {
    /// Initial force evaluation (no history yet to update: ξ stays 0 except for the first increment).
    pub(super) fn compute_forces(&mut self) -> bool {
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
    pub(super) fn forces<const M: bool, const F: bool>(&mut self, stamp: u64) -> bool {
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
                    // (ω × (−R_i n) = −R_i ω t for i's contact point; derivation in
                    // `contact.rs`). Law: `tangential`.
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

    #[inline]
    pub(super) fn min_image(&self, dx: f64, dy: f64) -> (f64, f64) {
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

    /// The largest overlap beyond the limit (slow path, only after the force loop flagged one).
    pub(super) fn overlap_error(&self, t: f64, step: u64) -> DemError {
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
}

/// The tangential law of model L2 (Silbert et al. 2001) in the LAMMPS gran/hooke/history convention.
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
