//! Steadiness from the kinetic-energy time series. SKELETON.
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

/// Is `series` (a window) steady? Compares the halves' means of ke and vx_mean against their
/// block-average uncertainties.
pub fn steadiness(series: &[SeriesSample]) -> SteadyVerdict {
    let _ = series;
    todo!("measure owner")
}
