//! Steadiness from the kinetic-energy time series.
//!
//! A window is steady when the means of its two halves agree, for both the kinetic energy per disk
//! `ke` and the mean velocity `vx_mean`, within the noise: |Δ| ≤ 3 σ_Δ, where σ_Δ combines the
//! block-average standard errors of the two half-means (blocks of ≥ 2 integrated correlation
//! times, at least 5 per half). A drift below [`DRIFT_FLOOR`] (relative) is accepted even when the
//! noise is smaller still: far below the precision of every profile check downstream. A drift
//! above [`DRIFT_MAX`] is never steady, however noisy the series (a noisy window must not pass a
//! 10 % change of the kinetic energy as "within the noise").
//!
//! Two error models: [`steadiness`] (blocks of 2 τ_int, uncorrected) decides when the transient
//! ends inside the simulation stage and stays as it is, so cached simulations remain valid;
//! [`steadiness_calibrated`] (blocks of 5 τ_int with the finite-block correction, see
//! `blocks::BLOCK_TAUS`) judges the averaging window in the profile stage. Blocks of 2 τ_int see
//! only ≈ ½ of the variance of a mean (tests/error_estimator.rs), so the transient's rule calls
//! a stationary window unsteady too often: harmless there (it only waits longer), wrong for the
//! verdict on a finished run.
use super::blocks::{block_error, block_len, integrated_autocorr, Autocorr};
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

/// Half-to-half drift with calibrated errors: τ_int measured on the whole window (a drift
/// only lengthens it: conservative), blocks of ⌈`blocks::BLOCK_TAUS` τ_int⌉ samples (at least 5 per
/// half), block errors divided by √efficiency ([`Autocorr::block_efficiency`]).
fn half_drift_calibrated(x: &[f64]) -> (f64, f64, usize) {
    let n = x.len();
    let half = n / 2;
    let ac = Autocorr::measure(x);
    let len = ac
        .as_ref()
        .map_or(1, |a| block_len(a.tau_int))
        .clamp(1, (half / 5).max(1));
    let scale = ac
        .as_ref()
        .map_or(1.0, |a| 1.0 / a.block_efficiency(len as f64).sqrt());
    let (m1, e1, _) = block_error(&x[..half], len);
    let (m2, e2, _) = block_error(&x[half..2 * half], len);
    let m = 0.5 * (m1 + m2);
    let s = m.abs().max(1e-300);
    ((m2 - m1) / s, scale * (e1 * e1 + e2 * e2).sqrt() / s, len)
}

/// Like [`steadiness`], with the calibrated errors of [`half_drift_calibrated`] (blocks of 5
/// τ_int, finite-block correction) instead of blocks of 2 τ_int. For the averaging window,
/// judged in the profile stage; [`steadiness`] itself stays the transient's rule (the
/// simulation stage uses it, so changing it would change simulations).
pub fn steadiness_calibrated(series: &[SeriesSample]) -> SteadyVerdict {
    judge(
        series,
        half_drift_calibrated,
        "calibrated blocks of ≥ 5 τ_int",
    )
}

/// Is `series` (a window) steady? Compares the halves' means of ke and vx_mean against their
/// block-average uncertainties. `drift`/`drift_err` are those of the quantity with the larger
/// |drift|/σ (ke or vx_mean).
pub fn steadiness(series: &[SeriesSample]) -> SteadyVerdict {
    judge(series, half_drift, "blocks")
}

fn judge(
    series: &[SeriesSample],
    half_drift: fn(&[f64]) -> (f64, f64, usize),
    blocks: &str,
) -> SteadyVerdict {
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
             ke {dk:+.4} ± {ek:.4} ({blocks} of {lk} samples), vx_mean {dv:+.4} ± {ev:.4} ({blocks} of {lv}); \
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
