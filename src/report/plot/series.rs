//! Drawing one series into a panel's chart: a translucent band, a line (solid or dashed, with
//! the gaps a non-finite point makes), marks with their error bars, and the short texts beside
//! points. Each draws only what falls inside the ranges and says whether it drew anything.
use super::{font, Panel, Series, Shape};
use plotters::coord::ranged1d::{Ranged, ValueFormatter};
use plotters::prelude::*;

/// A translucent band; false when no point of it lies in the x range.
pub(super) fn draw_band<'a, DB, X, Y>(
    chart: &mut ChartContext<'a, DB, Cartesian2d<X, Y>>,
    s: &Series,
    logy: bool,
    (y0, y1): (f64, f64),
) -> Result<bool, String>
where
    DB: DrawingBackend + 'a,
    X: Ranged<ValueType = f64> + ValueFormatter<f64>,
    Y: Ranged<ValueType = f64> + ValueFormatter<f64>,
{
    let (xa, xb) = (chart.x_range().start, chart.x_range().end);
    let pts: Vec<(f64, f64, f64)> = s
        .pts
        .iter()
        .filter(|q| q.0 >= xa && q.0 <= xb && q.1.is_finite())
        .map(|q| {
            let lo = if q.2.is_finite() && (q.2 > 0.0 || !logy) {
                q.2.max(y0)
            } else {
                y0
            };
            (q.0, q.1.clamp(y0, y1), lo.min(y1))
        })
        .collect();
    if pts.is_empty() {
        return Ok(false);
    }
    // A single x gets a narrow sliver of ±1 % of the x span so it stays visible.
    let mut poly: Vec<(f64, f64)> = Vec::new();
    if pts.len() == 1 {
        let w = 0.01 * (xb - xa);
        let (x, hi, lo) = pts[0];
        poly = vec![(x - w, hi), (x + w, hi), (x + w, lo), (x - w, lo)];
    } else {
        poly.extend(pts.iter().map(|q| (q.0, q.1)));
        poly.extend(pts.iter().rev().map(|q| (q.0, q.2)));
    }
    let color = s.color;
    chart
        .draw_series(std::iter::once(Polygon::new(
            poly,
            color.mix(0.18).filled(),
        )))
        .map_err(|e| e.to_string())?;
    Ok(true)
}

/// A solid or dashed line through the points inside the panel; false with fewer than two.
pub(super) fn draw_line<'a, DB, X, Y>(
    chart: &mut ChartContext<'a, DB, Cartesian2d<X, Y>>,
    s: &Series,
    dashed: bool,
    width: u32,
    (y0, y1): (f64, f64),
) -> Result<bool, String>
where
    DB: DrawingBackend + 'a,
    X: Ranged<ValueType = f64> + ValueFormatter<f64>,
    Y: Ranged<ValueType = f64> + ValueFormatter<f64>,
{
    let (xa, xb) = (chart.x_range().start, chart.x_range().end);
    let pts: Vec<(f64, f64)> = s
        .pts
        .iter()
        .filter(|q| q.0 >= xa && q.0 <= xb && q.1 >= y0 && q.1 <= y1)
        .map(|q| (q.0, q.1))
        .collect();
    if pts.len() < 2 {
        return Ok(false);
    }
    let color = s.color;
    let style = color.stroke_width(width);
    if dashed {
        chart
            .draw_series(DashedLineSeries::new(pts, 8, 5, style))
            .map_err(|e| e.to_string())?;
    } else {
        chart
            .draw_series(LineSeries::new(pts, style))
            .map_err(|e| e.to_string())?;
    }
    Ok(true)
}

/// Markers with their error bars (points inside the panel); false when none is inside.
pub(super) fn draw_markers<'a, DB, X, Y>(
    chart: &mut ChartContext<'a, DB, Cartesian2d<X, Y>>,
    s: &Series,
    shape: Shape,
    filled: bool,
    (y0, y1): (f64, f64),
) -> Result<bool, String>
where
    DB: DrawingBackend + 'a,
    X: Ranged<ValueType = f64> + ValueFormatter<f64>,
    Y: Ranged<ValueType = f64> + ValueFormatter<f64>,
{
    let (xa, xb) = (chart.x_range().start, chart.x_range().end);
    let pts: Vec<(f64, f64, f64, f64)> = s
        .pts
        .iter()
        .copied()
        .filter(|q| q.0 >= xa && q.0 <= xb && q.1 >= y0 && q.1 <= y1)
        .collect();
    if pts.is_empty() {
        return Ok(false);
    }
    draw_error_bars(chart, &pts, s.color, (y0, y1))?;
    let err = |e: DrawingAreaErrorKind<DB::ErrorType>| e.to_string();
    let outline = marker_outline(shape);
    let color = s.color;
    chart
        .draw_series(pts.iter().map(|q| {
            // An open mark is a white shape with a coloured closed outline, so that it reads as
            // open also where marks overlap and at the few pixels a mark has (plotters' open
            // triangle is an unclosed path of 1 px, which looked filled).
            let fill = if filled {
                color.filled()
            } else {
                WHITE.filled()
            };
            let mut closed = outline.clone();
            closed.push(outline[0]);
            EmptyElement::at((q.0, q.1))
                + Polygon::new(outline.clone(), fill)
                + PathElement::new(closed, color.stroke_width(if filled { 1 } else { 2 }))
        }))
        .map_err(err)?;
    Ok(true)
}

/// [`Panel::point_labels`] up and to the right of their points, in their colours (inside the
/// ranges only), moved up or down by a line where they would overlap a label already placed
/// ([`place_labels`]: the convergence base point carries one label per sweep).
pub(super) fn draw_point_labels<'a, DB, X, Y>(
    chart: &mut ChartContext<'a, DB, Cartesian2d<X, Y>>,
    p: &Panel,
    (y0, y1): (f64, f64),
) -> Result<(), String>
where
    DB: DrawingBackend + 'a,
    X: Ranged<ValueType = f64> + ValueFormatter<f64>,
    Y: Ranged<ValueType = f64> + ValueFormatter<f64>,
{
    let (xa, xb) = (chart.x_range().start, chart.x_range().end);
    let err = |e: DrawingAreaErrorKind<DB::ErrorType>| e.to_string();
    let shown: Vec<&(f64, f64, String, RGBColor)> = p
        .point_labels
        .iter()
        .filter(|(x, y, _, _)| *x >= xa && *x <= xb && *y >= y0 && *y <= y1)
        .collect();
    let anchors: Vec<((i32, i32), usize)> = shown
        .iter()
        .map(|(x, y, t, _)| (chart.backend_coord(&(*x, *y)), t.chars().count()))
        .collect();
    for ((x, y, t, color), off) in shown.iter().zip(place_labels(&anchors)) {
        chart
            .draw_series(std::iter::once(
                EmptyElement::at((*x, *y)) + Text::new(t.clone(), off, font(12).color(color)),
            ))
            .map_err(err)?;
    }
    Ok(())
}

/// Width of a character and height of a line of the 12 px label font [px] (a conservative
/// average: labels are short ASCII names and numbers).
const LABEL_CHAR_W: i32 = 7;
const LABEL_LINE_H: i32 = 14;

/// Offsets of labels from their anchors (pixel points, label lengths in characters), in order:
/// the first free of (6, −16), one line lower, one higher, two lower, … (at most 6 lines away),
/// free meaning its box overlaps no box placed before; a label with no free place keeps the
/// first offset.
pub(crate) fn place_labels(anchors: &[((i32, i32), usize)]) -> Vec<(i32, i32)> {
    let mut boxes: Vec<(i32, i32, i32, i32)> = Vec::new();
    let mut out = Vec::new();
    let tries: Vec<i32> = std::iter::once(0)
        .chain((1..=6).flat_map(|k| [k, -k]))
        .map(|k| -16 + k * LABEL_LINE_H)
        .collect();
    for &((px, py), n) in anchors {
        let w = LABEL_CHAR_W * n as i32;
        let boxed = |dy: i32| (px + 6, py + dy, px + 6 + w, py + dy + LABEL_LINE_H);
        let free = |b: &(i32, i32, i32, i32)| {
            boxes
                .iter()
                .all(|o| b.2 <= o.0 || o.2 <= b.0 || b.3 <= o.1 || o.3 <= b.1)
        };
        let dy = tries
            .iter()
            .copied()
            .find(|&dy| free(&boxed(dy)))
            .unwrap_or(-16);
        boxes.push(boxed(dy));
        out.push((6, dy));
    }
    out
}

/// A mark's outline in pixels around its point: circle (as a 12-gon), triangle, square, diamond,
/// about 8 px across.
pub(crate) fn marker_outline(shape: Shape) -> Vec<(i32, i32)> {
    match shape {
        Shape::Circle => (0..12)
            .map(|k| {
                let a = k as f64 * std::f64::consts::PI / 6.0;
                (
                    (4.0 * a.cos()).round() as i32,
                    (4.0 * a.sin()).round() as i32,
                )
            })
            .collect(),
        Shape::Triangle => vec![(0, -5), (5, 4), (-5, 4)],
        Shape::Square => vec![(-4, -4), (4, -4), (4, 4), (-4, 4)],
        Shape::Diamond => vec![(0, -5), (5, 0), (0, 5), (-5, 0)],
    }
}

/// Vertical (y error, `q.2`) and horizontal (x error, `q.3`) bars with pixel caps, clipped to the
/// panel (drawn as paths: the crate's `errorbar` feature is off).
fn draw_error_bars<'a, DB, X, Y>(
    chart: &mut ChartContext<'a, DB, Cartesian2d<X, Y>>,
    pts: &[(f64, f64, f64, f64)],
    color: RGBColor,
    (y0, y1): (f64, f64),
) -> Result<(), String>
where
    DB: DrawingBackend + 'a,
    X: Ranged<ValueType = f64> + ValueFormatter<f64>,
    Y: Ranged<ValueType = f64> + ValueFormatter<f64>,
{
    let (xa, xb) = (chart.x_range().start, chart.x_range().end);
    let err = |e: DrawingAreaErrorKind<DB::ErrorType>| e.to_string();
    let bar = color.mix(0.6).stroke_width(1);
    let vb: Vec<(f64, f64, f64)> = pts
        .iter()
        .filter(|q| q.2 > 0.0)
        .map(|q| (q.0, (q.1 - q.2).max(y0), (q.1 + q.2).min(y1)))
        .collect();
    chart
        .draw_series(
            vb.iter()
                .map(|&(x, lo, hi)| PathElement::new(vec![(x, lo), (x, hi)], bar)),
        )
        .map_err(err)?;
    for k in 0..2 {
        chart
            .draw_series(vb.iter().map(|&(x, lo, hi)| {
                EmptyElement::at((x, if k == 0 { lo } else { hi }))
                    + PathElement::new(vec![(-3, 0), (3, 0)], bar)
            }))
            .map_err(err)?;
    }
    let hb: Vec<(f64, f64, f64)> = pts
        .iter()
        .filter(|q| q.3 > 0.0)
        .map(|q| (q.1, (q.0 - q.3).max(xa), (q.0 + q.3).min(xb)))
        .collect();
    chart
        .draw_series(
            hb.iter()
                .map(|&(y, lo, hi)| PathElement::new(vec![(lo, y), (hi, y)], bar)),
        )
        .map_err(err)?;
    for k in 0..2 {
        chart
            .draw_series(hb.iter().map(|&(y, lo, hi)| {
                EmptyElement::at((if k == 0 { lo } else { hi }, y))
                    + PathElement::new(vec![(0, -3), (0, 3)], bar)
            }))
            .map_err(err)?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn overlap(a: (i32, i32, i32, i32), b: (i32, i32, i32, i32)) -> bool {
        !(a.2 <= b.0 || b.2 <= a.0 || a.3 <= b.1 || b.3 <= a.1)
    }

    #[test]
    fn labels_at_one_point_are_stacked_without_overlap() {
        // Five sweeps share the convergence base point, a sixth label sits far away.
        let mut anchors = vec![((100, 200), 8); 5];
        anchors.push(((400, 50), 6));
        let off = place_labels(&anchors);
        assert_eq!(off[0], (6, -16), "the first keeps the usual place");
        assert_eq!(off[5], (6, -16), "a label far from the others keeps it too");
        let boxes: Vec<_> = anchors
            .iter()
            .zip(&off)
            .map(|(((x, y), n), (dx, dy))| {
                (
                    x + dx,
                    y + dy,
                    x + dx + LABEL_CHAR_W * *n as i32,
                    y + dy + LABEL_LINE_H,
                )
            })
            .collect();
        for i in 0..boxes.len() {
            for j in 0..i {
                assert!(!overlap(boxes[i], boxes[j]), "{i} and {j}: {off:?}");
            }
        }
    }
}
