//! Crystal / plug detection between the bottom layer and `bulk_from_surface` below the surface,
//! and the widest crystalline band (stored so that the report need not re-scan the profile).
use super::estimate::Estimate;
use super::regions::Regions;
use super::{col, CrystalBand, ProfileSettings};

/// A span of at least this many σ of adjacent bins with |γ̇| < PLUG_GDOT_FRAC × the column-mean
/// shear rate, or with ψ6 above threshold, between the bottom layer and `bulk_from_surface` below
/// the surface, counts as a plug / crystalline layer.
const PLUG_MIN_SPAN: f64 = 5.0;
const PLUG_GDOT_FRAC: f64 = 0.1;

/// What the order detection found.
pub(super) struct Order {
    pub(super) crystallized: bool,
    pub(super) crystal_band: Option<CrystalBand>,
    /// One line for the profile notes.
    pub(super) note: String,
}

/// Crystallised when the bulk ⟨|ψ6|⟩ exceeds the threshold, or a span of ≥ [`PLUG_MIN_SPAN`] has
/// ψ6 above it or |γ̇| below [`PLUG_GDOT_FRAC`] × the column-mean shear rate.
pub(super) fn detect_order(
    full: &Estimate,
    regions: &Regions,
    surface: f64,
    bulk_psi: f64,
    settings: &ProfileSettings,
) -> Order {
    let y = &regions.y;
    let n_bins = y.len();
    let span_idx: Vec<usize> = (0..n_bins)
        .filter(|&b| y[b] > settings.bottom && y[b] <= regions.bulk_hi)
        .collect();
    let gcol = &full.cols[col("shear_rate")];
    let vxc = &full.cols[col("vx")];
    let vfin: Vec<f64> = vxc.iter().cloned().filter(|v| v.is_finite()).collect();
    let gref = if vfin.is_empty() || surface.is_nan() || surface <= 0.0 {
        f64::NAN
    } else {
        (vfin.iter().cloned().fold(f64::NEG_INFINITY, f64::max)
            - vfin.iter().cloned().fold(f64::INFINITY, f64::min))
            / surface
    };
    let longest = |pred: &dyn Fn(usize) -> bool| -> f64 {
        let (mut best, mut run) = (0usize, 0usize);
        let mut prev: Option<usize> = None;
        for &b in &span_idx {
            if pred(b) {
                run = if prev == Some(b.wrapping_sub(1)) {
                    run + 1
                } else {
                    1
                };
                prev = Some(b);
                best = best.max(run);
            } else {
                run = 0;
                prev = None;
            }
        }
        best as f64 * settings.dy
    };
    let psi = &full.cols[col("psi6")];
    let crystal_span = longest(&|b| psi[b] > settings.psi6_crystal);
    let plug_span = longest(&|b| gcol[b].abs() < PLUG_GDOT_FRAC * gref);
    let crystallized = bulk_psi > settings.psi6_crystal
        || crystal_span >= PLUG_MIN_SPAN
        || plug_span >= PLUG_MIN_SPAN;
    let note = format!(
        "order: bulk ⟨|ψ6|⟩ = {bulk_psi:.3} (threshold {}), longest span with ψ6 above it {crystal_span} σ, \
         longest span with |γ̇| < {PLUG_GDOT_FRAC} × column mean {gref:.4} τ⁻¹: {plug_span} σ \
         (plug/crystal when ≥ {PLUG_MIN_SPAN} σ)",
        settings.psi6_crystal
    );
    let crystal_band = widest_band(y, psi, &span_idx, settings.dy, settings.psi6_crystal);
    Order {
        crystallized,
        crystal_band,
        note,
    }
}

/// The widest run of adjacent bins among `idx` (ascending) with `psi` > `threshold`, the first
/// when tied; edges are bin edges, centre ∓ dy/2. None when no bin is above the threshold.
fn widest_band(
    y: &[f64],
    psi: &[f64],
    idx: &[usize],
    dy: f64,
    threshold: f64,
) -> Option<CrystalBand> {
    // (first bin, last bin) of the best run and of the current one.
    let mut best: Option<(usize, usize)> = None;
    let mut cur: Option<(usize, usize)> = None;
    for &b in idx {
        if psi[b] > threshold {
            cur = match cur {
                Some((a, last)) if last + 1 == b => Some((a, b)),
                _ => Some((b, b)),
            };
            let (a, e) = cur.expect("just set");
            if best.is_none_or(|(b0, b1)| e - a > b1 - b0) {
                best = Some((a, e));
            }
        } else {
            cur = None;
        }
    }
    best.map(|(a, e)| CrystalBand {
        y_lo: y[a] - 0.5 * dy,
        y_hi: y[e] + 0.5 * dy,
        width: (e - a + 1) as f64 * dy,
        peak: psi[a..=e].iter().copied().fold(f64::NAN, f64::max),
        threshold,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn centres(n: usize, dy: f64) -> Vec<f64> {
        (0..n).map(|b| (b as f64 + 0.5) * dy).collect()
    }

    #[test]
    fn widest_band_is_found_with_bin_edges_and_peak() {
        let dy = 0.5;
        let y = centres(40, dy);
        let mut psi = vec![0.6; 40];
        // Bins 0–9 lie outside the scanned span: a wider band there must be ignored.
        for p in &mut psi[0..10] {
            *p = 0.9;
        }
        // A 3-bin band, then the widest (6 bins, 20–25, peak 0.88), then a 6-bin tie later.
        for p in &mut psi[12..15] {
            *p = 0.8;
        }
        for (i, p) in psi[20..26].iter_mut().enumerate() {
            *p = 0.76 + 0.02 * i as f64;
        }
        psi[23] = 0.88;
        for p in &mut psi[30..36] {
            *p = 0.95;
        }
        let idx: Vec<usize> = (10..38).collect();
        let band = widest_band(&y, &psi, &idx, dy, 0.75).expect("band");
        assert_eq!(band.y_lo, 10.0);
        assert_eq!(band.y_hi, 13.0);
        assert_eq!(band.width, 3.0);
        assert_eq!(band.peak, 0.88);
        assert_eq!(band.threshold, 0.75);
        // A band reaching the end of the span is closed there.
        let idx: Vec<usize> = (28..34).collect();
        let band = widest_band(&y, &psi, &idx, dy, 0.75).expect("band");
        assert_eq!((band.y_lo, band.y_hi, band.width), (15.0, 17.0, 2.0));
    }

    #[test]
    fn no_bin_above_threshold_gives_no_band() {
        let y = centres(20, 1.0);
        let mut psi = vec![0.6; 20];
        psi[7] = 0.75; // equal is not above
        psi[3] = f64::NAN;
        let idx: Vec<usize> = (0..20).collect();
        assert!(widest_band(&y, &psi, &idx, 1.0, 0.75).is_none());
        assert!(widest_band(&y, &psi, &[], 1.0, 0.75).is_none());
    }
}
