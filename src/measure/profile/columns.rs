//! Raw bin sums → profile columns (the definitions in the module doc), with the finite
//! differences they need.
use super::{col, COLUMNS};
use crate::measure::sample::{
    AREA, COUNT, CXX, CYX, CYX_U, CYY, CYY_U, DISS, INERTIA, IW, IWW, IWWCY, MASS, MASS_AREA,
    MC2CY, MU, MUU, MXU, MXX, MXY, MYY, NCONTACT, NF, PSI6, PX, PY, QC, WDISS,
};

/// Aggregate fine-slab sums (slab-major, NF per slab) into bins of `k` slabs, converting the
/// position moments (Σ m u, Σ m u², Σ m u c_x, Σ ℓ r_y f ū) to the bin centre (exact).
pub(crate) fn rebin(fine: &[f64], n_slabs: usize, k: usize, h: f64) -> Vec<f64> {
    let n_bins = n_slabs.div_ceil(k);
    let mut out = vec![0.0; n_bins * NF];
    for s in 0..n_slabs {
        let b = s / k;
        let d = (s as f64 + 0.5) * h - (b as f64 + 0.5) * k as f64 * h;
        let fs = &fine[s * NF..(s + 1) * NF];
        let o = &mut out[b * NF..(b + 1) * NF];
        for f in 0..NF {
            o[f] += fs[f];
        }
        o[MU] += d * fs[MASS];
        o[MUU] += 2.0 * d * fs[MU] + d * d * fs[MASS];
        o[MXU] += d * fs[PX];
        o[CYX_U] += d * fs[CYX];
        o[CYY_U] += d * fs[CYY];
    }
    out
}

/// Scalars needed by [`columns`].
pub(super) struct Norm {
    pub(super) n_samples: f64,
    pub(super) length: f64,
    pub(super) dy: f64,
    pub(super) cos: f64,
    pub(super) sin: f64,
    pub(super) rho_p: f64,
}

/// Central difference, one-sided at ends / next to non-finite values.
fn derivative(f: &[f64], dy: f64) -> Vec<f64> {
    let n = f.len();
    (0..n)
        .map(|b| {
            let lo = (b > 0 && f[b - 1].is_finite()).then(|| f[b - 1]);
            let hi = (b + 1 < n && f[b + 1].is_finite()).then(|| f[b + 1]);
            match (lo, hi) {
                (Some(l), Some(h)) => (h - l) / (2.0 * dy),
                (None, Some(h)) => (h - f[b]) / dy,
                (Some(l), None) => (f[b] - l) / dy,
                (None, None) => f64::NAN,
            }
        })
        .collect()
}

/// All profile columns from bin sums `bins` (n_bins × NF) over `norm.n_samples` samples.
pub(super) fn columns(bins: &[f64], norm: &Norm) -> Vec<Vec<f64>> {
    let nb = bins.len() / NF;
    let a = norm.length * norm.dy * norm.n_samples;
    let mut c: Vec<Vec<f64>> = vec![vec![f64::NAN; nb]; COLUMNS.len()];
    let div = |x: f64, y: f64| if y > 0.0 { x / y } else { f64::NAN };
    // Mean-flow line per bin: (v0 at yref, slope), from the bin's own mass or the nearest bin
    // with mass (above first, then below) for bins crossed only by branches.
    let mut line: Vec<Option<(f64, f64, f64)>> = vec![None; nb];
    for (b, l) in line.iter_mut().enumerate() {
        let s = &bins[b * NF..(b + 1) * NF];
        let m = s[MASS];
        if m > 0.0 {
            let yb = (b as f64 + 0.5) * norm.dy;
            let (vx, ubar) = (s[PX] / m, s[MU] / m);
            let suu = s[MUU] - s[MU] * s[MU] / m;
            let sux = s[MXU] - s[MU] * s[PX] / m;
            let g = if suu > 1e-12 * m * norm.dy * norm.dy {
                sux / suu
            } else {
                0.0
            };
            *l = Some((vx, g, yb + ubar));
        }
    }
    let load_above: Vec<f64> = {
        let mut acc = 0.0;
        let mut v = vec![0.0; nb];
        for b in (0..nb).rev() {
            v[b] = acc;
            acc += bins[b * NF + MASS];
        }
        v
    };
    for b in 0..nb {
        let s = &bins[b * NF..(b + 1) * NF];
        let yb = (b as f64 + 0.5) * norm.dy;
        let m = s[MASS];
        let cnt = s[COUNT];
        c[col("nu")][b] = s[AREA] / a;
        c[col("rho")][b] = s[MASS_AREA] / a;
        c[col("coordination")][b] = div(s[NCONTACT], cnt);
        c[col("psi6")][b] = div(s[PSI6], cnt);
        c[col("dissipation")][b] = s[DISS] / a;
        c[col("dissipation_work")][b] = s[WDISS] / a;
        c[col("load")][b] = (load_above[b] + (s[MU] + 0.5 * norm.dy * m) / norm.dy)
            / (norm.length * norm.n_samples);
        let (vx, vy) = (div(s[PX], m), div(s[PY], m));
        c[col("vx")][b] = vx;
        c[col("vy")][b] = vy;
        c[col("spin")][b] = div(s[IW], s[INERTIA]);
        let mut pk_xy = 0.0;
        let mut pk_yy = 0.0;
        let mut pk_xx = 0.0;
        let mut qk = 0.0;
        if m > 0.0 && cnt > 0.0 {
            let ssx = s[MXX] - s[PX] * s[PX] / m;
            let ssy = s[MYY] - s[PY] * s[PY] / m;
            let suu = s[MUU] - s[MU] * s[MU] / m;
            let sux = s[MXU] - s[MU] * s[PX] / m;
            let resid_x = if suu > 1e-12 * m * norm.dy * norm.dy {
                ssx - sux * sux / suu
            } else {
                ssx
            };
            c[col("T")][b] = (resid_x + ssy) / (2.0 * cnt);
            let om = div(s[IW], s[INERTIA]);
            c[col("T_rot")][b] = if s[INERTIA] > 0.0 {
                (s[IWW] - s[IW] * om) / cnt
            } else {
                f64::NAN
            };
            pk_xy = s[MXY] - s[PX] * s[PY] / m;
            pk_yy = ssy;
            pk_xx = ssx;
            // ½ Σ m |c − v|² (c_y − v_y), expanded in raw moments.
            let v2 = vx * vx + vy * vy;
            let mc2 = s[MXX] + s[MYY];
            let trans = s[MC2CY] - vy * mc2 - 2.0 * (vx * s[MXY] + vy * s[MYY])
                + 2.0 * vy * (vx * s[PX] + vy * s[PY])
                + v2 * s[PY]
                - v2 * vy * m;
            let rot = s[IWWCY] - vy * s[IWW];
            qk = 0.5 * (trans + rot);
        }
        c[col("S")][b] = -(pk_xy + s[CYX]) / a;
        c[col("N")][b] = (pk_yy + s[CYY]) / a;
        c[col("N_xx")][b] = (pk_xx + s[CXX]) / a;
        // Contact energy flux minus mean-flow work along the branch parts in this bin.
        let own = line[b];
        let nearest = own.or_else(|| {
            (b + 1..nb)
                .find_map(|k| line[k])
                .or_else(|| (0..b).rev().find_map(|k| line[k]))
        });
        let work = match nearest {
            Some((v0, g, yref)) => {
                s[CYX] * (v0 + g * (yb - yref))
                    + g * s[CYX_U]
                    + s[CYY] * if vy.is_finite() { vy } else { 0.0 }
            }
            None => f64::NAN,
        };
        c[col("q_y")][b] = (qk + s[QC] - work) / a;
    }
    let gdot = derivative(&c[col("vx")], norm.dy);
    let dq = derivative(&c[col("q_y")], norm.dy);
    for b in 0..nb {
        let g = gdot[b];
        let (s_, n_, t) = (c[col("S")][b], c[col("N")][b], c[col("T")][b]);
        let load = c[col("load")][b];
        c[col("shear_rate")][b] = g;
        c[col("half_vorticity")][b] = -0.5 * g;
        c[col("dq_dy")][b] = dq[b];
        c[col("N_balance")][b] = n_ / (load * norm.cos);
        c[col("S_balance")][b] = s_ / (load * norm.sin);
        c[col("energy_residual")][b] = -dq[b] + s_ * g - c[col("dissipation")][b];
        c[col("energy_residual_work")][b] = -dq[b] + s_ * g - c[col("dissipation_work")][b];
        c[col("N_over_T")][b] = n_ / t;
        c[col("S_over_sqrtT_gdot")][b] = s_ / (t.sqrt() * g);
        c[col("Sgdot_over_T32")][b] = s_ * g / t.powf(1.5);
        c[col("T_over_gdot2")][b] = t / (g * g);
        c[col("dq_over_Sgdot")][b] = dq[b] / (s_ * g);
        c[col("T_rot_over_T")][b] = c[col("T_rot")][b] / t;
        c[col("inertial_number")][b] = g.abs() / (n_ / norm.rho_p).sqrt();
        c[col("mu")][b] = s_ / n_;
    }
    // Non-finite where undefined (e.g. empty bins, γ̇ = 0): keep NaN, never ±inf.
    for v in c.iter_mut().flatten() {
        if !v.is_finite() {
            *v = f64::NAN;
        }
    }
    c
}
