//! The averaging window: the part of the series inside it, and whether it is steady enough to
//! average over.
use super::SteadyVerdictSummary;
use crate::dem::SeriesSample;
use crate::measure::steady::steadiness_calibrated;
use crate::measure::SampleStore;

/// Relative half-to-half drift of the averaging window's kinetic energy or mean velocity accepted
/// as steady even when it exceeds 3σ of a quiet series (2 %). Why 2 %: across θ = 22–23° the
/// kinetic energy per disk rises by 75 % while the bulk ν falls by 0.035 (H = 50, BC1), so
/// dν/d ln KE ≈ −0.06 and a 2 % drift moves ν by ≈ 0.001, a fifth of the density-plateau
/// tolerance 0.005; T/γ̇², f1–f3 and S/N move by ≲ 2 %, against their 10–25 % tolerances. The
/// transient's own floor (measure::steady, 0.5 %) is stricter and stays: it decides when to stop
/// discarding, and a quiet, precise run would otherwise be discarded for a drift that cannot bias
/// any of its averages while a noisy one with the same drift passes.
pub const AVERAGE_DRIFT_FLOOR: f64 = 0.02;

/// Steadiness of an averaging window: the transient's rule with calibrated errors
/// ([`steadiness_calibrated`]: blocks of 5 τ_int, finite-block correction), plus the drift floor
/// [`AVERAGE_DRIFT_FLOOR`] set by what the averages are used for.
pub fn averaging_verdict(window: &[SeriesSample]) -> SteadyVerdictSummary {
    let sv = steadiness_calibrated(window);
    let mut steady = SteadyVerdictSummary {
        steady: sv.steady,
        drift: sv.drift,
        drift_err: sv.drift_err,
        detail: sv.detail,
    };
    if !steady.steady {
        let (dk, dv) = (
            quantity_drift(window, |s| s.ke),
            quantity_drift(window, |s| s.vx_mean),
        );
        if dk.abs() <= AVERAGE_DRIFT_FLOOR && dv.abs() <= AVERAGE_DRIFT_FLOOR {
            steady.steady = true;
            steady.detail = format!(
                "{}; accepted for averaging: half-to-half drifts ke {dk:+.4}, vx_mean {dv:+.4} are \
                 within {AVERAGE_DRIFT_FLOOR} (bias far below the profile checks)",
                steady.detail
            );
        }
    }
    steady
}

/// Relative drift (second-half mean − first-half mean)/mean of one series quantity, judged by
/// the same rule as `steadiness_calibrated` (both fields of the probe set to the quantity).
fn quantity_drift(window: &[SeriesSample], f: impl Fn(&SeriesSample) -> f64) -> f64 {
    let probe: Vec<SeriesSample> = window
        .iter()
        .map(|s| SeriesSample {
            ke: f(s),
            vx_mean: f(s),
            ..*s
        })
        .collect();
    steadiness_calibrated(&probe).drift
}

/// The series samples inside the store's averaging window (from `t_first` over its blocks); the
/// whole series, with a note, when fewer than 8 fall inside but the series has more.
pub(super) fn window_series(
    store: &SampleStore,
    series: &[SeriesSample],
    notes: &mut Vec<String>,
) -> Vec<SeriesSample> {
    let block_tau = store.block_tau();
    let (w0, w1) = (
        store.t_first,
        store.t_first + store.n_blocks as f64 * block_tau,
    );
    let eps = 0.5 * store.sample_dt;
    let mut window: Vec<SeriesSample> = series
        .iter()
        .filter(|s| s.t >= w0 - eps && s.t < w1 - eps)
        .copied()
        .collect();
    if window.len() < 8 && series.len() >= 8 {
        notes.push(format!(
            "series has {} samples inside the averaging window {w0}–{w1} τ; using all {}",
            window.len(),
            series.len()
        ));
        window = series.to_vec();
    }
    window
}
