//! Where a panel's legend goes: its entries (cut at [`MAX_LEGEND`]), the pixels its data covers,
//! and the first corner or edge of the plot free of them ([`free_spot`]); the plot layer puts the
//! legend under the panel when no place inside is free.
use super::strip::LegendEntry;
use super::{Kind, Panel, Series, GREY};
use plotters::coord::ranged1d::{Ranged, ValueFormatter};
use plotters::prelude::*;

/// Most legend entries a panel shows: more would run out of the panel and over its neighbours
/// (the flow-rule study's 59 runs did); the first `MAX_LEGEND − 1` labels are kept.
pub const MAX_LEGEND: usize = 16;

/// The series with labels beyond the first `MAX_LEGEND − 1` cleared, and how many were cleared
/// (0 when all fit).
pub(super) fn legend_cut(series: &[Series]) -> (Vec<Series>, usize) {
    let labelled = series.iter().filter(|s| !s.label.is_empty()).count();
    if labelled <= MAX_LEGEND {
        return (series.to_vec(), 0);
    }
    let mut kept = 0;
    let out = series
        .iter()
        .map(|s| {
            let mut s = s.clone();
            if !s.label.is_empty() {
                kept += 1;
                if kept >= MAX_LEGEND {
                    s.label.clear();
                }
            }
            s
        })
        .collect();
    (out, labelled - (MAX_LEGEND - 1))
}

/// Whether any point of `s` is drawn in the ranges (as the draw functions decide).
pub(super) fn visible(s: &Series, (xa, xb): (f64, f64), (y0, y1): (f64, f64)) -> bool {
    let inx = |q: &&(f64, f64, f64, f64)| q.0 >= xa && q.0 <= xb;
    let iny = |q: &&(f64, f64, f64, f64)| q.1 >= y0 && q.1 <= y1;
    match s.kind {
        Kind::Band => s.pts.iter().filter(inx).any(|q| q.1.is_finite()),
        Kind::Line { .. } => s.pts.iter().filter(inx).filter(iny).count() >= 2,
        Kind::Marker { .. } => s.pts.iter().filter(inx).any(|q| iny(&q)),
    }
}

/// The panel's legend entries: its labelled series that draw something, cut at [`MAX_LEGEND`]
/// with a last entry counting the rest.
pub(super) fn panel_entries(p: &Panel, xr: (f64, f64), yr: (f64, f64)) -> Vec<LegendEntry> {
    let (series, cut) = legend_cut(&p.series);
    let mut out: Vec<LegendEntry> = series
        .iter()
        .filter(|s| !s.label.is_empty() && visible(s, xr, yr))
        .map(|s| LegendEntry {
            label: s.label.clone(),
            color: s.color,
            kind: s.kind,
        })
        .collect();
    if cut > 0 {
        out.push(LegendEntry {
            label: format!("… and {cut} more (legend cut; the tables name every run)"),
            color: GREY,
            kind: Kind::Band,
        });
    }
    out
}

/// Pixels (relative to the panel's area) the panel's marks and lines cover: each mark, and
/// each line every few pixels along it. Bands are left out: a legend over a translucent band
/// still lets it be read, and the bulk band spans the whole height.
pub(super) fn data_pixels<'a, DB, X, Y>(
    chart: &ChartContext<'a, DB, Cartesian2d<X, Y>>,
    p: &Panel,
    base: (i32, i32),
    (y0, y1): (f64, f64),
) -> Vec<(i32, i32)>
where
    DB: DrawingBackend + 'a,
    X: Ranged<ValueType = f64> + ValueFormatter<f64>,
    Y: Ranged<ValueType = f64> + ValueFormatter<f64>,
{
    let (xa, xb) = (chart.x_range().start, chart.x_range().end);
    let px = |x: f64, y: f64| {
        let (a, b) = chart.backend_coord(&(x, y));
        (a - base.0, b - base.1)
    };
    let mut out = Vec::new();
    for s in &p.series {
        let pts: Vec<(i32, i32)> = s
            .pts
            .iter()
            .filter(|q| q.0 >= xa && q.0 <= xb && q.1 >= y0 && q.1 <= y1)
            .map(|q| px(q.0, q.1))
            .collect();
        match s.kind {
            Kind::Band => {}
            Kind::Marker { .. } => out.extend(pts),
            Kind::Line { .. } => {
                for w in pts.windows(2) {
                    let (a, b) = (w[0], w[1]);
                    let n = ((b.0 - a.0).abs().max((b.1 - a.1).abs()) / 3).max(1);
                    out.extend(
                        (0..=n).map(|k| (a.0 + (b.0 - a.0) * k / n, a.1 + (b.1 - a.1) * k / n)),
                    );
                }
            }
        }
    }
    out
}

/// The left top of the first place for a `size` legend inside `plot` (x0, y0, x1, y1) that no
/// data pixel comes within a mark's size of: the corners (lower right first when the panel asks
/// for it), then the middles of the edges; `None` when every place covers data or the legend
/// is larger than the plot.
pub(super) fn free_spot(
    plot: (i32, i32, i32, i32),
    size: (u32, u32),
    data: &[(i32, i32)],
    lower_right_first: bool,
) -> Option<(i32, i32)> {
    const INSET: i32 = 6;
    const CLEAR: i32 = 5;
    let (x0, y0, x1, y1) = plot;
    let (w, h) = (size.0 as i32, size.1 as i32);
    if w + 2 * INSET > x1 - x0 || h + 2 * INSET > y1 - y0 {
        return None;
    }
    let (l, r) = (x0 + INSET, x1 - INSET - w);
    let (t, b) = (y0 + INSET, y1 - INSET - h);
    let (cx, cy) = ((x0 + x1 - w) / 2, (y0 + y1 - h) / 2);
    let mut spots = vec![
        (l, t),
        (r, t),
        (r, b),
        (l, b),
        (cx, t),
        (cx, b),
        (l, cy),
        (r, cy),
    ];
    if lower_right_first {
        spots.insert(0, (r, b));
    }
    spots.into_iter().find(|&(sx, sy)| {
        !data.iter().any(|&(x, y)| {
            x >= sx - CLEAR && x <= sx + w + CLEAR && y >= sy - CLEAR && y <= sy + h + CLEAR
        })
    })
}

#[cfg(test)]
mod tests {
    use super::super::{Shape, PALETTE};
    use super::*;

    fn labelled(n: usize) -> Vec<Series> {
        (0..n)
            .flat_map(|k| {
                // A run's line (no label) and its marks (labelled), as fig. 1 draws them.
                let kind = Kind::Marker {
                    shape: Shape::Circle,
                    filled: false,
                };
                [
                    Series {
                        label: String::new(),
                        color: PALETTE[0],
                        kind,
                        pts: vec![],
                    },
                    Series {
                        label: format!("run {k}"),
                        color: PALETTE[0],
                        kind,
                        pts: vec![],
                    },
                ]
            })
            .collect()
    }

    #[test]
    fn a_long_legend_keeps_its_first_labels_and_counts_the_rest() {
        let (s, cut) = legend_cut(&labelled(MAX_LEGEND));
        assert_eq!(cut, 0);
        assert_eq!(s.iter().filter(|s| !s.label.is_empty()).count(), MAX_LEGEND);
        let (s, cut) = legend_cut(&labelled(59));
        // 15 labels kept and one "… and 44 more" entry: 16 lines of legend.
        assert_eq!(cut, 59 - (MAX_LEGEND - 1));
        let kept: Vec<&str> = s
            .iter()
            .filter(|s| !s.label.is_empty())
            .map(|s| s.label.as_str())
            .collect();
        assert_eq!(kept.len(), MAX_LEGEND - 1);
        assert_eq!(kept[0], "run 0");
        assert_eq!(kept[MAX_LEGEND - 2], format!("run {}", MAX_LEGEND - 2));
        assert_eq!(s.len(), 2 * 59, "every series is still drawn");
    }

    /// A legend goes to the first corner free of data; with data everywhere, nowhere inside.
    #[test]
    fn a_legend_takes_the_first_place_free_of_data() {
        let plot = (0, 0, 400, 300);
        let ul: Vec<(i32, i32)> = (0..50).map(|k| (k, k)).collect();
        assert_eq!(free_spot(plot, (100, 40), &ul, false), Some((294, 6)));
        assert_eq!(free_spot(plot, (100, 40), &[], true), Some((294, 254)));
        let all: Vec<(i32, i32)> = (0..400)
            .step_by(10)
            .flat_map(|x| (0..300).step_by(10).map(move |y| (x, y)))
            .collect();
        assert_eq!(free_spot(plot, (100, 40), &all, false), None);
        assert_eq!(free_spot(plot, (500, 40), &[], false), None);
    }
}
