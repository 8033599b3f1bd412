//! The force loop: contact law L2 of Silbert et al., PRE 64, 051302 (2001), for every listed
//! pair, plus gravity.
//!
//! Normal: F_n = k_n δ − m_eff γ_n v_n along n (from j to i), δ = r_i + r_j − |x_i − x_j|.
//! Tangential: a spring on the accumulated slip ξ with a dashpot, capped by Coulomb friction
//! (`tangential`). Torques −R F_t on both disks. Sign conventions: [`super::contact`]; the law,
//! its parameters and the restitution relation: `docs/physics.md`.
//!
//! Code paths. Every path evaluates a pair with the same inlined functions (`gap`,
//! `pair_force`, `base_force`) and adds the contributions to each disk in the same order
//! (ascending pair index, disk pairs before base pairs), so all paths give the same bits:
//! - reference: one loop over the pairs, branching on contact (the plain form);
//! - split (default, one thread): a branch-free sweep collects the pairs in contact
//!   (`contacts_in`, AVX-512 when the CPU has it), then only those are evaluated. In a flowing
//!   pile ≈ 90 % of listed pairs are apart, and the contact branch of the plain loop is
//!   mispredicted on most contacts;
//! - threads (`parallel.rs`): pairs evaluated in parallel into per-pair slots, then gathered
//!   per disk in pair order.
use super::drift::DriftArgs;
use super::sweep::ContactPath;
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

/// Raw views of the arrays one force evaluation reads and writes. Built by `Simulation::arrays`
/// after the length checks there; every index the kernels use is in range (see there).
#[derive(Clone, Copy)]
pub(super) struct Arrays {
    pub(super) x: *const f64,
    pub(super) y: *const f64,
    pub(super) vx: *const f64,
    pub(super) vy: *const f64,
    pub(super) w: *const f64,
    pub(super) r: *const f64,
    pub(super) m: *const f64,
    pub(super) pi: *const u32,
    pub(super) pj: *const u32,
    pub(super) hist: *mut f64,
    pub(super) se: *mut f64,
    pub(super) sa: *mut u64,
    pub(super) bx: *const f64,
    pub(super) by: *const f64,
    pub(super) br: *const f64,
    pub(super) bi: *const u32,
    pub(super) bk: *const u32,
    pub(super) bh: *mut f64,
    pub(super) bse: *mut f64,
    pub(super) bsa: *mut u64,
    pub(super) npair: usize,
    pub(super) nbase: usize,
}

// SAFETY: the pointers are only dereferenced inside one force evaluation, while the owning
// `Simulation` is mutably borrowed; the threaded path writes each pair's slots (history, slip
// record) from exactly one task.
unsafe impl Send for Arrays {}
unsafe impl Sync for Arrays {}

/// Minimum-image separation of disks i and j, its square and r_i + r_j.
#[inline(always)]
pub(super) unsafe fn gap<const M: bool>(
    k: &Kernel,
    a: &Arrays,
    i: usize,
    j: usize,
) -> (f64, f64, f64, f64) {
    let mut dx = *a.x.add(i) - *a.x.add(j);
    if dx > k.hl {
        dx -= k.l;
    } else if dx < -k.hl {
        dx += k.l;
    }
    let dy = *a.y.add(i) - *a.y.add(j);
    let r2 = dx * dx + dy * dy;
    let rs = if M { k.rs_c } else { *a.r.add(i) + *a.r.add(j) };
    (dx, dy, r2, rs)
}

/// Force on i from j for a pair in contact (r2 < rs², or NaN): returns (F_x, F_y, F_t, overlap
/// beyond the limit). Updates the pair's history ξ and slip record. F_t's torque is −R F_t on
/// both disks.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
pub(super) unsafe fn pair_force<const M: bool, const F: bool>(
    k: &Kernel,
    a: &Arrays,
    kk: usize,
    i: usize,
    j: usize,
    (dx, dy, r2, rs): (f64, f64, f64, f64),
    stamp: u64,
) -> (f64, f64, f64, bool) {
    let (ri, rj) = if M {
        (0.5 * k.rs_c, 0.5 * k.rs_c)
    } else {
        (*a.r.add(i), *a.r.add(j))
    };
    let rr = r2.sqrt();
    let inv = 1.0 / rr;
    let (nx, ny) = (dx * inv, dy * inv);
    let delta = rs - rr;
    let over = delta > k.lim * rs;
    let meff = if M {
        k.meff_c
    } else {
        let (mi, mj) = (*a.m.add(i), *a.m.add(j));
        mi * mj / (mi + mj)
    };
    let vrx = *a.vx.add(i) - *a.vx.add(j);
    let vry = *a.vy.add(i) - *a.vy.add(j);
    let vn = vrx * nx + vry * ny;
    let fn_ = k.kn * delta - meff * k.gn * vn;
    if F {
        // Contact-point slip along t = ẑ × n: v_t = (v_i − v_j)·t − (R_i ω_i + R_j ω_j)
        // (ω × (−R_i n) = −R_i ω t for i's contact point; derivation in `contact.rs`).
        let vt = vry * nx - vrx * ny - (ri * *a.w.add(i) + rj * *a.w.add(j));
        let (xi_new, ft) = tangential(
            k,
            *a.hist.add(kk),
            vt,
            meff,
            fn_,
            a.se.add(kk),
            a.sa.add(kk),
            stamp,
        );
        *a.hist.add(kk) = xi_new;
        (fn_ * nx - ft * ny, fn_ * ny + ft * nx, ft, over)
    } else {
        (fn_ * nx, fn_ * ny, 0.0, over)
    }
}

/// Separation of disk i from base disk b, its square and r_i + R_b.
#[inline(always)]
pub(super) unsafe fn base_gap(k: &Kernel, a: &Arrays, i: usize, b: usize) -> (f64, f64, f64, f64) {
    let mut dx = *a.x.add(i) - *a.bx.add(b);
    if dx > k.hl {
        dx -= k.l;
    } else if dx < -k.hl {
        dx += k.l;
    }
    let dy = *a.y.add(i) - *a.by.add(b);
    let r2 = dx * dx + dy * dy;
    let rs = *a.r.add(i) + *a.br.add(b);
    (dx, dy, r2, rs)
}

/// Force on i from a base disk in contact: the partner is fixed (v = 0, ω = 0), m_eff = m_i.
/// Returns (F_x, F_y, F_t, overlap beyond the limit); torque on i is −R_i F_t.
#[inline(always)]
pub(super) unsafe fn base_force<const F: bool>(
    k: &Kernel,
    a: &Arrays,
    kk: usize,
    i: usize,
    (dx, dy, r2, rs): (f64, f64, f64, f64),
    stamp: u64,
) -> (f64, f64, f64, bool) {
    let ri = *a.r.add(i);
    let rr = r2.sqrt();
    let inv = 1.0 / rr;
    let (nx, ny) = (dx * inv, dy * inv);
    let delta = rs - rr;
    let over = delta > k.lim * rs;
    let meff = *a.m.add(i);
    let (vrx, vry) = (*a.vx.add(i), *a.vy.add(i));
    let vn = vrx * nx + vry * ny;
    let fn_ = k.kn * delta - meff * k.gn * vn;
    if F {
        let vt = vry * nx - vrx * ny - ri * *a.w.add(i);
        let (xi_new, ft) = tangential(
            k,
            *a.bh.add(kk),
            vt,
            meff,
            fn_,
            a.bse.add(kk),
            a.bsa.add(kk),
            stamp,
        );
        *a.bh.add(kk) = xi_new;
        (fn_ * nx - ft * ny, fn_ * ny + ft * nx, ft, over)
    } else {
        (fn_ * nx, fn_ * ny, 0.0, over)
    }
}

impl Simulation {
    /// Initial force evaluation (no history yet to update: ξ stays 0 except for the first increment).
    pub(super) fn compute_forces(&mut self) -> bool {
        let np = self.p.len();
        self.fx[..np].copy_from_slice(&self.gxm[..np]);
        self.fy[..np].copy_from_slice(&self.gym[..np]);
        self.tq[..np].fill(0.0);
        match (self.mono, self.fric) {
            (true, true) => self.forces::<true, true>(0, None).0,
            (true, false) => self.forces::<true, false>(0, None).0,
            (false, true) => self.forces::<false, true>(0, None).0,
            (false, false) => self.forces::<false, false>(0, None).0,
        }
    }

    /// The raw views of the force arrays, after the O(1) checks of the invariants the
    /// unchecked kernels rely on: every index in the lists is < np (`NeighborList::build` only
    /// stores ids < np, `validate` checks restored lists), base indices are < the base arrays'
    /// length, and the per-pair and per-disk arrays have the lengths asserted here.
    pub(super) fn arrays(&mut self) -> Arrays {
        let p = &self.p;
        let nl = &mut self.nl;
        let n = p.len();
        assert!(nl.pi.len() == nl.pj.len() && nl.hist.len() == nl.pj.len());
        assert!(nl.bk.len() == nl.bi.len() && nl.bhist.len() == nl.bi.len());
        assert!(p.y.len() == n && p.radius.len() == n && p.mass.len() == n);
        assert!(self.vxh.len() == n && self.vyh.len() == n && self.wh.len() == n);
        assert!(self.fx.len() == n && self.fy.len() == n && self.tq.len() == n);
        assert!(self.slip_e.len() == nl.pj.len() && self.slip_at.len() == nl.pj.len());
        assert!(self.bslip_e.len() == nl.bi.len() && self.bslip_at.len() == nl.bi.len());
        assert!(self.base_y.len() == self.base_x.len() && self.base_r.len() == self.base_x.len());
        Arrays {
            x: p.x.as_ptr(),
            y: p.y.as_ptr(),
            vx: self.vxh.as_ptr(),
            vy: self.vyh.as_ptr(),
            w: self.wh.as_ptr(),
            r: p.radius.as_ptr(),
            m: p.mass.as_ptr(),
            pi: nl.pi.as_ptr(),
            pj: nl.pj.as_ptr(),
            hist: nl.hist.as_mut_ptr(),
            se: self.slip_e.as_mut_ptr(),
            sa: self.slip_at.as_mut_ptr(),
            bx: self.base_x.as_ptr(),
            by: self.base_y.as_ptr(),
            br: self.base_r.as_ptr(),
            bi: nl.bi.as_ptr(),
            bk: nl.bk.as_ptr(),
            bh: nl.bhist.as_mut_ptr(),
            bse: self.bslip_e.as_mut_ptr(),
            bsa: self.bslip_at.as_mut_ptr(),
            npair: nl.pj.len(),
            nbase: nl.bi.len(),
        }
    }

    /// Gravity plus all contact forces at the current positions and (half-step) velocities.
    /// Updates the tangential history. Returns true when an overlap exceeds the safe limit.
    /// Expects fx, fy = m g and tq = 0 on entry (reset fused into the drift pass). `stamp` is
    /// the step count this evaluation belongs to (for the slip records). With `next`, the
    /// threaded path also runs that step's drift pass and returns its (max |e|², bad) (see
    /// `forces_threads`); one thread always returns `None` and leaves the drift to the caller.
    pub(super) fn forces<const M: bool, const F: bool>(
        &mut self,
        stamp: u64,
        next: Option<&DriftArgs>,
    ) -> (bool, Option<(f64, bool)>) {
        if self.pool.is_some() && self.slots_fit() {
            return self.forces_threads::<M, F>(stamp, next);
        }
        let a = self.arrays();
        let k = self.kern;
        // SAFETY: `arrays` checked the lengths; fx/fy/tq have length np.
        unsafe {
            let (fx, fy, tq) = (
                self.fx.as_mut_ptr(),
                self.fy.as_mut_ptr(),
                self.tq.as_mut_ptr(),
            );
            let mut over = false;
            let add = |i: usize, j: usize, (cfx, cfy, ft, o): (f64, f64, f64, bool)| {
                if F {
                    let (ri, rj) = if M {
                        (0.5 * k.rs_c, 0.5 * k.rs_c)
                    } else {
                        (*a.r.add(i), *a.r.add(j))
                    };
                    *tq.add(i) -= ri * ft;
                    *tq.add(j) -= rj * ft;
                }
                *fx.add(i) += cfx;
                *fy.add(i) += cfy;
                *fx.add(j) -= cfx;
                *fy.add(j) -= cfy;
                o
            };
            if self.reference {
                for kk in 0..a.npair {
                    let (i, j) = (*a.pi.add(kk) as usize, *a.pj.add(kk) as usize);
                    let g = gap::<M>(&k, &a, i, j);
                    if g.2 >= g.3 * g.3 {
                        if F {
                            *a.hist.add(kk) = 0.0;
                        }
                        continue;
                    }
                    over |= add(i, j, pair_force::<M, F>(&k, &a, kk, i, j, g, stamp));
                }
            } else {
                self.touching.resize(a.npair, 0);
                let path = self.contact_path;
                let nc = path.contacts_in::<M, F>(&k, &a, 0..a.npair, &mut self.touching);
                let list = &self.touching[..nc];
                let mut done = 0;
                #[cfg(target_arch = "x86_64")]
                if M && F && path == ContactPath::Avx512 {
                    // SAFETY: the Avx512 path exists only on CPUs with AVX-512F/VL (and AVX2).
                    let (d, o) =
                        super::pair_simd::mono_friction_contacts(&k, &a, list, stamp, fx, fy, tq);
                    done = d;
                    over |= o;
                }
                for &kk in &list[done..] {
                    let kk = kk as usize;
                    let (i, j) = (*a.pi.add(kk) as usize, *a.pj.add(kk) as usize);
                    let g = gap::<M>(&k, &a, i, j);
                    over |= add(i, j, pair_force::<M, F>(&k, &a, kk, i, j, g, stamp));
                }
            }
            for kk in 0..a.nbase {
                let (i, b) = (*a.bi.add(kk) as usize, *a.bk.add(kk) as usize);
                let g = base_gap(&k, &a, i, b);
                if g.2 >= g.3 * g.3 {
                    if F {
                        *a.bh.add(kk) = 0.0;
                    }
                    continue;
                }
                let (cfx, cfy, ft, o) = base_force::<F>(&k, &a, kk, i, g, stamp);
                over |= o;
                *fx.add(i) += cfx;
                *fy.add(i) += cfy;
                if F {
                    *tq.add(i) -= *a.r.add(i) * ft;
                }
            }
            (over, None)
        }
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
