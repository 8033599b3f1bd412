//! χ = T_c/T as a profile column: the collisional temperature of [`crate::measure::correlation`]
//! measured per bin on the stored snapshots of the averaging window.
//!
//! The stored samples hold sums of one-disk quantities and of contact forces; the velocity of a
//! pair about to collide needs both disks at one instant, which only the snapshots keep. The
//! snapshots are sparse in time (every `snapshot_dt`, 10 τ in the paper study), so χ has far
//! fewer pairs than the sampled columns have disks: its error is larger, and it is NaN in a bin
//! that no approaching pair crosses.
use super::RunSummary;
use crate::measure::correlation::{chi_profile, ChiProfile, Frame, MeanFlow};
use crate::measure::MeasureError;
use crate::table::Table;

/// Gap δ (σ) within which two not-yet-touching disks that approach count as about to collide.
/// A convention, the value of the stand-alone measurement (docs/theory.md): at ν ≈ 0.75 it is a
/// few mean free paths (λ ≈ 1/(2√2 n σ g0) ≈ 0.03σ with n = 4ν/π, g0 ≈ 15), wide enough for
/// ≈ 800 pairs per 1σ bin over 100 snapshots (7–9 per bin and snapshot at ν ≈ 0.75, L = 20).
/// Such a pair may meet another disk first, and χ depends on δ: in the 20° BC1 layers of the
/// flow-rule study it rises from 0.53–0.58 at δ = 0.025 to 0.60–0.70 at 0.1 and 0.71–0.82 at
/// 0.4 (docs/theory.md), so χ is always quoted with its δ.
pub const COLLISION_GAP: f64 = 0.1;

/// Add `chi`, `chi_err` and `chi_pairs` (a count, stored as f64 so that a replica mean row holds
/// the mean count) to `prof` (one value per bin, from the snapshots with
/// t ≥ `t_first`) and `chi` (value, error) to `summary.bulk`; with errors by the jackknife over
/// groups of frames as long as the profile's error groups (`summary.block_tau`). The mean flow
/// removed is the profile's own v_x, v_y (linear between bin centres). Returns a note for the
/// profile's notes. Without snapshots (`Ok(None)`), with an unreadable file (`Err`, its
/// message), without one in the window or with bad columns the columns are NaN and the note says
/// why: χ's data never costs the profile. Errors are scaled by the profile's finite-group factor
/// (`profile.err_scale`), as every other column's. Fails only when `prof` is not a profile table.
pub fn add_collisional_temperature(
    prof: &mut Table,
    summary: &mut RunSummary,
    snapshots: Result<Option<&Table>, String>,
    length: f64,
    t_first: f64,
) -> Result<String, MeasureError> {
    let missing = |what: &str| MeasureError::Corrupt(format!("profile column {what} missing"));
    let y = prof.f64("y").ok_or_else(|| missing("y"))?;
    let n_bins = y.len();
    let dy = match y {
        [a, b, ..] => b - a,
        [a] => 2.0 * a,
        [] => 1.0,
    };
    let region = prof.str("region").ok_or_else(|| missing("region"))?;
    let bulk: Vec<usize> = (0..n_bins).filter(|&b| region[b] == "bulk").collect();
    let vx = prof.f64("vx").ok_or_else(|| missing("vx"))?.to_vec();
    let vy = prof.f64("vy").ok_or_else(|| missing("vy"))?.to_vec();
    let flow = MeanFlow {
        dy,
        n: vx
            .iter()
            .zip(&vy)
            .map(|(a, b)| usize::from(a.is_finite() && b.is_finite()))
            .collect(),
        vx,
        vy,
    };
    let window = Window {
        t_first,
        group_tau: summary.block_tau,
        last_group: summary.n_blocks.saturating_sub(1),
    };
    let nan = || vec![f64::NAN; n_bins];
    let err_scale = prof
        .metadata
        .get("profile.err_scale")
        .and_then(|v| v.parse::<f64>().ok())
        .filter(|v| v.is_finite() && *v > 0.0)
        .unwrap_or(1.0);
    let (chi, chi_err, pairs, note) = match snapshots {
        Err(e) => (
            nan(),
            nan(),
            vec![0.0; n_bins],
            format!("χ = T_c/T not measured (columns NaN): snapshots unreadable: {e}"),
        ),
        Ok(None) => (
            nan(),
            nan(),
            vec![0.0; n_bins],
            "χ = T_c/T: the run stored no snapshots (columns NaN)".to_string(),
        ),
        Ok(Some(snaps)) => match measure(snaps, &flow, length, &bulk, &window) {
            Err(e) => (
                nan(),
                nan(),
                vec![0.0; n_bins],
                format!("χ = T_c/T not measured (columns NaN): {e}"),
            ),
            Ok((c, frames)) => {
                if !bulk.is_empty() {
                    summary
                        .bulk
                        .insert("chi".into(), (c.bulk.0, c.bulk.1 * err_scale));
                }
                let note = format!(
                    "χ = T_c/T (collisional temperature over T): {frames} snapshots of the \
                     averaging window in {} groups, approaching pairs with a gap in \
                     (0, {COLLISION_GAP}] σ, {} of them in the bulk; errors: jackknife over the \
                     groups × {err_scale:?} (profile.err_scale)",
                    c.n_groups, c.bulk.2
                );
                let pairs = c.pairs.iter().map(|&p| p as f64).collect();
                let err = c.chi_err.iter().map(|e| e * err_scale).collect();
                (c.chi, err, pairs, note)
            }
        },
    };
    let corrupt = |e: crate::table::TableError| MeasureError::Corrupt(e.to_string());
    prof.push_f64("chi", chi).map_err(corrupt)?;
    prof.push_f64("chi_err", chi_err).map_err(corrupt)?;
    prof.push_f64("chi_pairs", pairs).map_err(corrupt)?;
    Ok(note)
}

/// The averaging window and its error groups, for tagging frames.
struct Window {
    t_first: f64,
    group_tau: f64,
    last_group: usize,
}

impl Window {
    /// The error group of a frame at `t`, None before the window (a snapshot at t_first up to
    /// round-off is in it: the window opens on a snapshot time).
    fn group(&self, t: f64) -> Option<usize> {
        if !(t >= self.t_first - 1e-9 * self.t_first.abs().max(1.0)) {
            return None;
        }
        if !(self.group_tau > 0.0 && self.group_tau.is_finite()) {
            return Some(0);
        }
        let g = ((t - self.t_first) / self.group_tau).floor().max(0.0) as usize;
        Some(g.min(self.last_group))
    }
}

/// χ from a snapshot table (columns snapshot, t, x, y, vx, vy, radius); also the frames used.
fn measure(
    snaps: &Table,
    flow: &MeanFlow,
    length: f64,
    bulk: &[usize],
    window: &Window,
) -> Result<(ChiProfile, usize), MeasureError> {
    let missing = |what: &str| MeasureError::Corrupt(format!("snapshot column {what} missing"));
    let col = |n: &str| snaps.f64(n).ok_or_else(|| missing(n));
    let snap = snaps.i64("snapshot").ok_or_else(|| missing("snapshot"))?;
    let (t, x, y, vx, vy, r) = (
        col("t")?,
        col("x")?,
        col("y")?,
        col("vx")?,
        col("vy")?,
        col("radius")?,
    );
    // Frames: runs of equal `snapshot` index inside the window.
    let (mut frames, mut group) = (Vec::new(), Vec::new());
    let mut i = 0;
    while i < snap.len() {
        let j = (i..snap.len())
            .find(|&k| snap[k] != snap[i])
            .unwrap_or(snap.len());
        if let Some(g) = window.group(t[i]) {
            frames.push(Frame {
                x: &x[i..j],
                y: &y[i..j],
                vx: &vx[i..j],
                vy: &vy[i..j],
                radius: &r[i..j],
            });
            group.push(g);
        }
        i = j;
    }
    if frames.is_empty() {
        return Err(MeasureError::NotEnoughData(
            "no snapshot in the averaging window".into(),
        ));
    }
    let c = chi_profile(&frames, &group, flow, length, bulk, COLLISION_GAP)?;
    Ok((c, frames.len()))
}

#[cfg(test)]
mod tests {
    use super::super::SteadyVerdictSummary;
    use super::*;

    fn profile() -> (Table, RunSummary) {
        let mut t = Table::new();
        t.push_f64("y", vec![0.5, 1.5, 2.5]).unwrap();
        t.push_str(
            "region",
            vec!["bottom".into(), "bulk".into(), "surface".into()],
        )
        .unwrap();
        t.push_f64("vx", vec![0.0; 3]).unwrap();
        t.push_f64("vy", vec![0.0; 3]).unwrap();
        t.metadata.insert("profile.err_scale".into(), "2.0".into());
        let s = RunSummary {
            surface: 3.0,
            surface_err: 0.0,
            bulk_lo: 1.0,
            bulk_hi: 2.0,
            bottom_hi: 1.0,
            steady: SteadyVerdictSummary {
                steady: true,
                drift: 0.0,
                drift_err: 0.0,
                detail: String::new(),
            },
            crystallized: false,
            crystal_band: None,
            block_tau: 10.0,
            corr_tau: 1.0,
            n_blocks: 2,
            bulk: Default::default(),
            mass_ratio: 1.0,
            bulk_drift: Default::default(),
            error_basis: Default::default(),
        };
        (t, s)
    }

    #[test]
    fn unreadable_or_missing_snapshots_cost_only_the_chi_columns() {
        for (input, says) in [
            (
                Err("bad parquet".to_string()),
                "snapshots unreadable: bad parquet",
            ),
            (Ok(None), "stored no snapshots"),
        ] {
            let (mut t, mut s) = profile();
            let note = add_collisional_temperature(&mut t, &mut s, input, 20.0, 0.0).unwrap();
            assert!(note.contains(says), "{note}");
            for c in ["chi", "chi_err"] {
                assert!(t.f64(c).unwrap().iter().all(|v| v.is_nan()), "{c}");
            }
            assert!(!s.bulk.contains_key("chi"));
        }
        // A snapshot table without its columns: NaN columns and the reason, not an error.
        let (mut t, mut s) = profile();
        let note = add_collisional_temperature(&mut t, &mut s, Ok(Some(&Table::new())), 20.0, 0.0)
            .unwrap();
        assert!(note.contains("snapshot column snapshot missing"), "{note}");
    }

    #[test]
    fn errors_carry_the_profiles_finite_group_factor() {
        // Two frames 10 τ apart (one group each, block_tau = 10): one approaching pair per frame
        // in the bulk bin, as in tests/theory_correlation.rs (jackknife error (2 − 0.25/0.17)/2);
        // the column and the bulk error are that × profile.err_scale = 2.
        let mut snaps = Table::new();
        snaps.push_i64("snapshot", vec![0, 0, 1, 1]).unwrap();
        snaps.push_f64("t", vec![0.0, 0.0, 10.0, 10.0]).unwrap();
        snaps.push_f64("x", vec![10.0, 11.05, 10.0, 11.05]).unwrap();
        snaps.push_f64("y", vec![1.2; 4]).unwrap();
        snaps.push_f64("vx", vec![1.0, -1.0, 0.5, -0.5]).unwrap();
        snaps.push_f64("vy", vec![0.0, 0.0, 0.3, 0.3]).unwrap();
        snaps.push_f64("radius", vec![0.5; 4]).unwrap();
        let (mut t, mut s) = profile();
        let note =
            add_collisional_temperature(&mut t, &mut s, Ok(Some(&snaps)), 100.0, 0.0).unwrap();
        let err = 2.0 * (2.0 - 0.25 / 0.17) / 2.0;
        assert!((t.f64("chi_err").unwrap()[1] - err).abs() < 1e-14, "{note}");
        assert!((s.bulk["chi"].1 - err).abs() < 1e-14);
        assert!((s.bulk["chi"].0 - 0.75 / 0.335).abs() < 1e-14);
        assert_eq!(t.f64("chi_pairs").unwrap()[1], 2.0);
        assert!(
            note.contains("2 snapshots") && note.contains("in 2 groups"),
            "{note}"
        );
    }
}
