//! The regions of the column: surface height, bottom layer, bulk and the label of each bin.
use super::ProfileSettings;
use crate::measure::blocks::mean;

/// Surface height: where ν falls to half its bulk value, linearly interpolated between bin
/// centres, scanning down from the top (the top-most crossing). The bulk value is the mean ν over
/// the bulk region [bulk_from_base, h − bulk_from_surface] (or, for a shallow column,
/// [bottom, h]; or all bins below h), iterated three times from the first guess
/// h = (Σ ν Δy)/max ν.
pub(super) fn surface_height(nu: &[f64], dy: f64, st: &ProfileSettings) -> f64 {
    let y = |b: usize| (b as f64 + 0.5) * dy;
    let max = nu
        .iter()
        .cloned()
        .filter(|v| v.is_finite())
        .fold(0.0, f64::max);
    if max <= 0.0 {
        return f64::NAN;
    }
    let total: f64 = nu.iter().filter(|v| v.is_finite()).sum::<f64>() * dy;
    let mut h = total / max;
    for _ in 0..3 {
        let pick = |lo: f64, hi: f64| -> Vec<f64> {
            (0..nu.len())
                .filter(|&b| y(b) >= lo && y(b) <= hi)
                .map(|b| nu[b])
                .collect()
        };
        let mut sel = pick(st.bulk_from_base, h - st.bulk_from_surface);
        if sel.is_empty() {
            sel = pick(st.bottom, h);
        }
        if sel.is_empty() {
            sel = pick(f64::NEG_INFINITY, h);
        }
        let half = 0.5 * mean(&sel);
        if !half.is_finite() || half <= 0.0 {
            return f64::NAN;
        }
        let Some(b) = (0..nu.len()).rev().find(|&b| nu[b] >= half) else {
            return f64::NAN;
        };
        h = if b + 1 < nu.len() {
            y(b) + (nu[b] - half) / (nu[b] - nu[b + 1]) * dy
        } else {
            y(b) + 0.5 * dy
        };
    }
    h
}

/// Bin centres, the bulk region and each bin's region label.
pub(super) struct Regions {
    /// Bin centres (σ).
    pub(super) y: Vec<f64>,
    pub(super) bulk_lo: f64,
    pub(super) bulk_hi: f64,
    /// "bottom", "bulk", "surface" or "other", per bin.
    pub(super) region: Vec<String>,
    /// Indices of the bulk bins.
    pub(super) bulk_idx: Vec<usize>,
}

impl Regions {
    /// Bottom layer y ≤ `bottom`; bulk from `bulk_from_base` to `bulk_from_surface` below the
    /// measured surface; "surface" above it.
    pub(super) fn new(n_bins: usize, surface: f64, settings: &ProfileSettings) -> Self {
        let y: Vec<f64> = (0..n_bins)
            .map(|b| (b as f64 + 0.5) * settings.dy)
            .collect();
        let bulk_lo = settings.bulk_from_base;
        let bulk_hi = surface - settings.bulk_from_surface;
        let region: Vec<String> = y
            .iter()
            .map(|&yy| {
                if yy <= settings.bottom {
                    "bottom"
                } else if yy >= bulk_lo && yy <= bulk_hi {
                    "bulk"
                } else if yy > surface {
                    "surface"
                } else {
                    "other"
                }
                .to_string()
            })
            .collect();
        let bulk_idx: Vec<usize> = (0..n_bins).filter(|&b| region[b] == "bulk").collect();
        Regions {
            y,
            bulk_lo,
            bulk_hi,
            region,
            bulk_idx,
        }
    }
}
