//! The Bagnold velocity profile u(y) = u0 + A[H_s^{3/2} − (H_s − y)^{3/2}] (Silbert et al. 2001).
use super::*;

/// Velocity-profile fit u(y) = u0 + A[(Hs)^{3/2} − (Hs − y)^{3/2}] (Bagnold, Silbert et al. 2001).
#[derive(Debug, Clone, PartialEq)]
pub struct BagnoldFit {
    pub u0: f64,
    pub a: f64,
    pub surface: f64,
    pub y_lo: f64,
    pub y_hi: f64,
    /// RMS residual over the fitted range divided by the velocity range there.
    pub rel_rms: f64,
}

impl BagnoldFit {
    pub fn eval(&self, y: f64) -> f64 {
        self.u0 + self.a * bagnold_basis(y, self.surface)
    }
}

pub(super) fn bagnold_basis(y: f64, hs: f64) -> f64 {
    hs.powf(1.5) - (hs - y).max(0.0).powf(1.5)
}

pub(super) fn check_bagnold_profile(
    runs: &[RunView],
    set: &ReportSettings,
    an: &mut Analysis,
) -> Invariant {
    let name = "bagnold_velocity_profile";
    let mut worst: Option<f64> = None;
    let mut lines = Vec::new();
    let mut trows: Vec<CheckRow> = Vec::new();
    for v in runs {
        let rows = v.outer_rows();
        let hs = v.run.summary.surface;
        let (Some(y), Some(u)) = (v.pick("y", &rows), v.pick("vx", &rows)) else {
            continue;
        };
        if !(hs.is_finite() && hs > 0.0) {
            continue;
        }
        let phi: Vec<f64> = y.iter().map(|&y| bagnold_basis(y, hs)).collect();
        let Some(f) = stats::line_fit(&phi, &u, None) else {
            continue;
        };
        let res: Vec<f64> = phi.iter().zip(&u).map(|(p, u)| u - f.a - f.b * p).collect();
        let range = u.iter().copied().fold(f64::NEG_INFINITY, f64::max)
            - u.iter().copied().fold(f64::INFINITY, f64::min);
        let rel = stats::rms(&res).unwrap_or(f64::NAN) / range;
        let fit = BagnoldFit {
            u0: f.a,
            a: f.b,
            surface: hs,
            y_lo: y.iter().copied().fold(f64::INFINITY, f64::min),
            y_hi: y.iter().copied().fold(f64::NEG_INFINITY, f64::max),
            rel_rms: rel,
        };
        trows.push(row(
            v,
            rel,
            f64::NAN,
            le(set.bagnold_profile_tol),
            Some(rel <= set.bagnold_profile_tol),
        ));
        lines.push(format!(
            "{}: u ≈ {} + {}·[Hs^{{3/2}} − (Hs − y)^{{3/2}}], Hs = {}, RMS residual/range {}",
            v.label(),
            g(f.a),
            g(f.b),
            g(hs),
            g(rel)
        ));
        an.bagnold.insert(v.run.key.clone(), fit);
        if worst.is_none_or(|w| rel > w) {
            worst = Some(rel);
        }
    }
    let out = match worst {
        None => na(
            name,
            set.bagnold_profile_tol,
            "no usable run with vx(y) and a surface height",
        ),
        Some(w) => inv(
            name,
            w,
            f64::NAN,
            set.bagnold_profile_tol,
            w <= set.bagnold_profile_tol,
            format!(
                "fit between the bottom layer and the surface layer (the RMS residual/range is a goodness of fit and has no statistical error): {}",
                lines.join("; ")
            ),
        ),
    };
    with_rows(out, trows)
}
