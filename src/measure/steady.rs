//! Steadiness from the kinetic-energy time series.
//!
//! A window is steady when the means of its two halves agree, for both the kinetic energy per disk
//! `ke` and the mean velocity `vx_mean`, within the noise: |Δ| ≤ 3 σ_Δ, where σ_Δ combines the
//! block-average standard errors of the two half-means (blocks of ≥ 2 integrated correlation
//! times, at least 5 per half). A drift below [`DRIFT_FLOOR`] (relative) is accepted even when the
//! noise is smaller still: far below the precision of every profile check downstream. A drift
//! above [`DRIFT_MAX`] is never steady, however noisy the series (a noisy window must not pass a
//! 10 % change of the kinetic energy as "within the noise").
use super::blocks::{block_error, integrated_autocorr};
use crate::dem::SeriesSample;

/// Verdict on whether a window of the time series is steady.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct SteadyVerdict {
    pub steady: bool,
    /// Relative drift between the window's halves, and its uncertainty.
    pub drift: f64,
    pub drift_err: f64,
    pub detail: String,
}

/// Relative drift between halves always accepted as steady (0.5 %).
pub const DRIFT_FLOOR: f64 = 0.005;

/// Relative drift between halves never accepted as steady (5 %).
pub const DRIFT_MAX: f64 = 0.05;

/// Samples needed for a verdict (fewer: not steady, "not enough samples").
const MIN_SAMPLES: usize = 20;

/// Relative half-to-half drift of one quantity: ((m2 − m1)/|m|, σ/|m|), and the block length used.
fn half_drift(x: &[f64]) -> (f64, f64, usize) {
    let n = x.len();
    let tau = integrated_autocorr(x);
    let half = n / 2;
    // Blocks of ≥ 2 τ_int samples, but at least 5 blocks per half.
    let want = if tau.is_finite() {
        (2.0 * tau).ceil() as usize
    } else {
        1
    };
    let len = want.clamp(1, (half / 5).max(1));
    let (m1, e1, _) = block_error(&x[..half], len);
    let (m2, e2, _) = block_error(&x[half..2 * half], len);
    let m = 0.5 * (m1 + m2);
    let scale = m.abs().max(1e-300);
    ((m2 - m1) / scale, (e1 * e1 + e2 * e2).sqrt() / scale, len)
}

/// Is `series` (a window) steady? Compares the halves' means of ke and vx_mean against their
/// block-average uncertainties. `drift`/`drift_err` are those of the quantity with the larger
/// |drift|/σ (ke or vx_mean).
pub fn steadiness(series: &[SeriesSample]) -> SteadyVerdict {
    if series.len() < MIN_SAMPLES {
        return SteadyVerdict {
            steady: false,
            drift: f64::NAN,
            drift_err: f64::NAN,
            detail: format!("not enough samples ({} < {MIN_SAMPLES})", series.len()),
        };
    }
    let ke: Vec<f64> = series.iter().map(|s| s.ke).collect();
    let vx: Vec<f64> = series.iter().map(|s| s.vx_mean).collect();
    let (dk, ek, lk) = half_drift(&ke);
    let (dv, ev, lv) = half_drift(&vx);
    let ok = |d: f64, e: f64| {
        d.is_finite() && (d.abs() <= 3.0 * e || d.abs() <= DRIFT_FLOOR) && d.abs() <= DRIFT_MAX
    };
    let steady = ok(dk, ek) && ok(dv, ev);
    let z = |d: f64, e: f64| {
        if e > 0.0 {
            d.abs() / e
        } else if d == 0.0 {
            0.0
        } else {
            f64::INFINITY
        }
    };
    let (drift, drift_err) = if z(dk, ek) >= z(dv, ev) {
        (dk, ek)
    } else {
        (dv, ev)
    };
    let (t0, t1) = (series[0].t, series[series.len() - 1].t);
    SteadyVerdict {
        steady,
        drift,
        drift_err,
        detail: format!(
            "window {t0:.3}–{t1:.3} τ, {} samples: second-minus-first-half relative drift \
             ke {dk:+.4} ± {ek:.4} (blocks of {lk} samples), vx_mean {dv:+.4} ± {ev:.4} (blocks of {lv}); \
             steady when |drift| ≤ max(3σ, {DRIFT_FLOOR}) and ≤ {DRIFT_MAX}",
            series.len()
        ),
    }
}

/// For use during the transient: if the last `window_tau` of `series` is steady (by
/// [`steadiness`]), the time at which that window starts; `None` while the series is shorter than
/// the window or the window still drifts. Call it periodically and start averaging at the returned
/// time (or at the current time).
pub fn steady_since(series: &[SeriesSample], window_tau: f64) -> Option<f64> {
    let last = series.last()?.t;
    let first = series.first()?.t;
    if window_tau.is_nan() || window_tau <= 0.0 || last - first < window_tau {
        return None;
    }
    let start = last - window_tau;
    let k = series.partition_point(|s| s.t < start);
    let v = steadiness(&series[k..]);
    v.steady.then_some(series[k].t)
}
