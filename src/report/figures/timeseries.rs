//! The time series of every run (every replica): kinetic energy per disk and mean v_x against t,
//! the transient dashed and the averaging window solid. It shows when and into what each run
//! settled (the transient study's question: a plug that orders, a layer that stops) and whether
//! its window still drifts, which the profiles cannot show.
use super::style::Styler;
use super::{line, make_figure, FigSpec, Figure, Kind, Panel};
use crate::report::data::RunView;
use crate::report::plot::PALETTE;
use crate::report::{ReportError, StudyResults};

/// Points per phase of a run after block-averaging (a 10000 τ record sampled every 0.5 τ has
/// 20000): enough for the swings of τ_int ≈ 300 τ, small enough for the page.
const MAX_POINTS: usize = 300;
/// Lower end of the kinetic-energy axis relative to its largest value: a layer at rest reaches
/// 1e-24 (rounding), and 6 decades show its decay without flattening the flowing runs.
const KE_DECADES: f64 = 1e-6;

/// The figure, or `None` when no run stored a series.
pub fn figure(study: &StudyResults) -> Result<Option<Figure>, ReportError> {
    let st = Styler::new(study);
    let mut ke = Panel {
        title: "(a) kinetic energy per disk".into(),
        xlabel: "t [τ]".into(),
        ylabel: "KE per disk [m g σ]".into(),
        logy: true,
        ..Default::default()
    };
    let mut vx = Panel {
        title: "(b) mean v_x of the disks".into(),
        xlabel: "t [τ]".into(),
        ylabel: "⟨v_x⟩ [√(gσ)]".into(),
        ..Default::default()
    };
    // Lines carry no marks, so the shapes that tell H and BC apart elsewhere are lost: when two
    // runs share the figures' colour, every run gets its own.
    let styled: Vec<_> = study
        .runs
        .iter()
        .map(|r| st.color(&RunView::new(r)))
        .collect();
    let shared = styled
        .iter()
        .enumerate()
        .any(|(i, c)| styled[..i].contains(c));
    let mut any = false;
    for (ri, r) in study.runs.iter().enumerate() {
        let v = RunView::new(r);
        let (Some(t), Some(k), Some(u)) = (
            r.series.f64("t"),
            r.series.f64("ke"),
            r.series.f64("vx_mean"),
        ) else {
            continue;
        };
        let phase = r.series.str("phase");
        let col = if shared {
            PALETTE[ri % PALETTE.len()]
        } else {
            styled[ri]
        };
        let lab = st.legend(&v);
        for averaging in [false, true] {
            let rows: Vec<usize> = (0..t.len())
                .filter(|&i| phase.is_none_or(|p| (p[i] == "average") == averaging))
                .collect();
            // Without a phase column the whole record is drawn solid.
            if rows.is_empty() || (phase.is_none() && !averaging) {
                continue;
            }
            any = true;
            let label = if averaging {
                lab.clone()
            } else {
                String::new()
            };
            // The transient thin and dashed, the averaging window thick: at this scale short
            // dashes alone looked solid (review of session 18).
            let width = if averaging { 3 } else { 1 };
            for (panel, y) in [(&mut ke, k), (&mut vx, u)] {
                let mut sr = line(label.clone(), col, !averaging, block_means(&rows, t, y));
                sr.kind = Kind::Line {
                    dashed: !averaging,
                    width,
                };
                panel.series.push(sr);
            }
        }
    }
    if !any {
        return Ok(None);
    }
    // Down to 10⁻⁶ of the largest value only when a run comes to rest; else the data's own range
    // (a study where every run flows showed 4–5 empty decades).
    if let Some((ke_min, ke_max)) = ke.positive_y_extent() {
        ke.yrange = Some(((0.5 * ke_min).max(KE_DECADES * ke_max), 2.0 * ke_max));
    }
    let spec = FigSpec {
        rows: 1,
        cols: 2,
        size: (1400, 560),
        panels: vec![ke, vx],
        ..Default::default()
    };
    make_figure(
        "timeseries",
        "Time series: kinetic energy and mean velocity",
        &format!("Every run (every replica) from its start: (a) kinetic energy per disk, log axis over the data, at most 6 decades (a layer at rest falls below it); (b) mean v_x. Thin dashed: the transient, discarded; thick solid: the averaging window. Block means of at most {MAX_POINTS} points per phase. A run that a start watchdog restarted shows the record it kept."),
        st.to_strip(spec),
    )
    .map(Some)
}

/// (t, x) block means over `rows` in order, at most [`MAX_POINTS`] blocks.
fn block_means(rows: &[usize], t: &[f64], x: &[f64]) -> Vec<(f64, f64)> {
    let per = rows.len().div_ceil(MAX_POINTS).max(1);
    rows.chunks(per)
        .filter_map(|c| {
            let pts: Vec<(f64, f64)> = c
                .iter()
                .map(|&i| (t[i], x[i]))
                .filter(|(a, b)| a.is_finite() && b.is_finite())
                .collect();
            if pts.is_empty() {
                return None;
            }
            let n = pts.len() as f64;
            Some((
                pts.iter().map(|p| p.0).sum::<f64>() / n,
                pts.iter().map(|p| p.1).sum::<f64>() / n,
            ))
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn block_means_keep_the_order_and_average_each_block() {
        let t: Vec<f64> = (0..1000).map(|i| i as f64).collect();
        let x: Vec<f64> = t.iter().map(|v| 2.0 * v).collect();
        let rows: Vec<usize> = (0..1000).collect();
        let b = block_means(&rows, &t, &x);
        // 1000 rows in blocks of ⌈1000/300⌉ = 4: 250 blocks; the first is the mean of 0..4.
        assert_eq!(b.len(), 250);
        assert_eq!(b[0], (1.5, 3.0));
        assert!(b.windows(2).all(|w| w[0].0 < w[1].0));
        // Fewer rows than MAX_POINTS: every row is its own block.
        assert_eq!(block_means(&rows[..10], &t, &x).len(), 10);
    }

    #[test]
    fn the_synthetic_study_draws_its_series() {
        use crate::report::synthetic::{synthetic_study, SynthOptions};
        let st = synthetic_study(&SynthOptions::paper_like());
        let f = figure(&st)
            .unwrap()
            .expect("the synthetic runs store a series");
        assert_eq!(f.name, "timeseries");
        assert!(f.svg.contains("<svg"), "an SVG was drawn");
    }
}
