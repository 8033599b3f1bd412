//! The plot layer: panels of marker, line and band series on linear or logarithmic axes, drawn
//! with plotters as SVG (inline in the HTML, and as files) and as PNG from the same spec. Knows
//! nothing of the study; the figures of the report ([`super::figures`], [`super::conv_figures`])
//! fill its [`FigSpec`]s.
use super::format::{log_tick, tick};
use super::ReportError;
use plotters::coord::ranged1d::{Ranged, ValueFormatter};
use plotters::prelude::*;
use std::path::Path;

pub mod log_axis;
pub mod strip;

use log_axis::LogAxis;
pub use strip::LegendEntry;

/// A drawn figure: its file stem, caption and SVG text; the spec redraws it as PNG.
#[derive(Debug, Clone)]
pub struct Figure {
    pub name: String,
    pub title: String,
    pub caption: String,
    pub svg: String,
    spec: FigSpec,
}

#[derive(Debug, Clone, Default)]
pub struct FigSpec {
    pub rows: usize,
    pub cols: usize,
    /// Size of the panel grid [px]; a legend strip adds its height below.
    pub size: (u32, u32),
    pub panels: Vec<Panel>,
    /// One legend for the whole figure, drawn in a strip under the panels ([`strip`]); empty:
    /// each panel draws its own.
    pub legend: Vec<LegendEntry>,
}

impl FigSpec {
    /// The strip's layout, if the figure has one.
    fn strip(&self) -> Option<strip::StripLayout> {
        strip::layout(&self.legend, self.size.0)
    }
    /// Size of the whole picture: the panels and the strip under them [px].
    pub fn total_size(&self) -> (u32, u32) {
        let h = self.strip().map_or(0, |l| l.height);
        (self.size.0, self.size.1 + h)
    }
}

#[derive(Debug, Clone, Default)]
pub struct Panel {
    pub title: String,
    pub xlabel: String,
    pub ylabel: String,
    pub logy: bool,
    /// Logarithmic x axis (cost axes span decades).
    pub logx: bool,
    pub xrange: Option<(f64, f64)>,
    pub yrange: Option<(f64, f64)>,
    pub series: Vec<Series>,
    /// Text shown in the panel when it has no data (why).
    pub empty_note: String,
    /// Put the legend at the lower right (where it hides no data).
    pub legend_lower_right: bool,
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Shape {
    Circle,
    Triangle,
    Square,
    Diamond,
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Kind {
    Line {
        dashed: bool,
        width: u32,
    },
    Marker {
        shape: Shape,
        filled: bool,
    },
    /// A translucent band from y = lo to y = hi: `pts` are (x, hi, lo, _), sorted by x; a lo ≤ 0
    /// on a log axis is drawn from the bottom of the panel.
    Band,
}

#[derive(Debug, Clone)]
pub struct Series {
    pub label: String,
    pub color: RGBColor,
    pub kind: Kind,
    /// (x, y, y error, x error); errors ≤ 0 or NaN mean none.
    pub pts: Vec<(f64, f64, f64, f64)>,
}

/// Run colours: the 9 of matplotlib's "tab10" other than its grey, then 7 darker or stronger
/// hues, so that a sweep of up to 16 settings (the convergence study has 14) repeats no colour.
/// Theory is drawn as lines in black, grey and a few dark hues (figures.rs `curve_colors`);
/// runs as marks, so a run and a curve of similar hue are still told apart by kind.
pub const PALETTE: [RGBColor; 16] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(148, 103, 189),
    RGBColor(255, 127, 14),
    RGBColor(23, 190, 207),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(188, 189, 34),
    RGBColor(0, 0, 128),
    RGBColor(128, 0, 0),
    RGBColor(0, 128, 128),
    RGBColor(204, 153, 0),
    RGBColor(0, 100, 0),
    RGBColor(200, 0, 200),
    RGBColor(0, 200, 120),
];
pub const GREY: RGBColor = RGBColor(90, 90, 90);

/// Draw a figure from its panels (used by other report modules, e.g. the convergence section).
pub fn make_figure(
    name: &str,
    title: &str,
    caption: &str,
    spec: FigSpec,
) -> Result<Figure, ReportError> {
    register_font();
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, spec.total_size()).into_drawing_area();
        draw_spec(&root, &spec).map_err(|msg| ReportError::Figure {
            figure: name.into(),
            msg,
        })?;
        root.present().map_err(|e| ReportError::Figure {
            figure: name.into(),
            msg: e.to_string(),
        })?;
    }
    Ok(Figure {
        name: name.into(),
        title: title.into(),
        caption: caption.into(),
        svg,
        spec,
    })
}

pub fn register_font() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        // DejaVu Sans (Bitstream Vera licence: embedding allowed), needed for text in PNGs.
        let _ = plotters::style::register_font(
            "sans-serif",
            FontStyle::Normal,
            include_bytes!("../../assets/DejaVuSans.ttf"),
        );
    });
}

/// Render a figure as PNG at `path`.
pub fn write_png(f: &Figure, path: &Path) -> Result<(), ReportError> {
    register_font();
    let err = |msg: String| ReportError::Figure {
        figure: f.name.clone(),
        msg,
    };
    let root = BitMapBackend::new(path, f.spec.total_size()).into_drawing_area();
    draw_spec(&root, &f.spec).map_err(err)?;
    root.present()
        .map_err(|e| err(format!("{}: {e}", path.display())))?;
    Ok(())
}

fn draw_spec<DB: DrawingBackend>(
    root: &DrawingArea<DB, plotters::coord::Shift>,
    spec: &FigSpec,
) -> Result<(), String> {
    root.fill(&WHITE).map_err(|e| e.to_string())?;
    let (grid, below) = root.split_vertically(spec.size.1);
    let areas = grid.split_evenly((spec.rows, spec.cols));
    for (area, panel) in areas.iter().zip(&spec.panels) {
        draw_panel(area, panel)?;
    }
    if let Some(lay) = spec.strip() {
        strip::draw(&below, &spec.legend, &lay)?;
    }
    Ok(())
}

fn ranges(p: &Panel) -> ((f64, f64), (f64, f64)) {
    let mut xs = Vec::new();
    let mut ys = Vec::new();
    for s in &p.series {
        for &(x, y, ye, xe) in &s.pts {
            if let Some((a, b)) = p.xrange {
                if x < a || x > b {
                    continue;
                }
            }
            xs.push(x);
            if matches!(s.kind, Kind::Band) {
                ys.push(y);
                if ye > 0.0 || !p.logy {
                    ys.push(ye);
                }
                continue;
            }
            if xe > 0.0 {
                xs.push(x - xe);
                xs.push(x + xe);
            }
            ys.push(y);
            if ye > 0.0 && matches!(s.kind, Kind::Marker { .. }) {
                ys.push(y + ye);
                if !p.logy || y - ye > 0.0 {
                    ys.push(y - ye);
                }
            }
        }
    }
    if p.logy {
        ys.retain(|y| *y > 0.0);
    }
    if p.logx {
        xs.retain(|x| *x > 0.0);
    }
    let span = |v: &[f64], log: bool| -> (f64, f64) {
        let lo = v
            .iter()
            .copied()
            .filter(|x| x.is_finite())
            .fold(f64::INFINITY, f64::min);
        let hi = v
            .iter()
            .copied()
            .filter(|x| x.is_finite())
            .fold(f64::NEG_INFINITY, f64::max);
        if !lo.is_finite() || !hi.is_finite() {
            return if log { (0.1, 10.0) } else { (0.0, 1.0) };
        }
        if log {
            let (l, h) = (lo.log10(), hi.log10());
            let pad = ((h - l) * 0.05).max(0.05);
            (10f64.powf(l - pad), 10f64.powf(h + pad))
        } else if hi - lo < 1e-12 * (1.0 + hi.abs()) {
            (
                lo - 0.5 * (1.0 + lo.abs()) * 0.1,
                hi + 0.5 * (1.0 + hi.abs()) * 0.1,
            )
        } else {
            let pad = (hi - lo) * 0.05;
            (lo - pad, hi + pad)
        }
    };
    (
        p.xrange.unwrap_or_else(|| span(&xs, p.logx)),
        p.yrange.unwrap_or_else(|| span(&ys, p.logy)),
    )
}

fn font(size: u32) -> FontDesc<'static> {
    ("sans-serif", size as f64).into_font()
}

fn draw_panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, plotters::coord::Shift>,
    p: &Panel,
) -> Result<(), String> {
    let ((x0, x1), (y0, y1)) = ranges(p);
    let mut cb = ChartBuilder::on(area);
    cb.caption(&p.title, font(19))
        .margin(12)
        .x_label_area_size(48)
        .y_label_area_size(78);
    match (p.logx, p.logy) {
        (false, true) => {
            let mut chart = cb
                .build_cartesian_2d(x0..x1, LogAxis::new(y0, y1))
                .map_err(|e| e.to_string())?;
            fill_chart(&mut chart, p, (y0, y1))
        }
        (false, false) => {
            let mut chart = cb
                .build_cartesian_2d(x0..x1, y0..y1)
                .map_err(|e| e.to_string())?;
            fill_chart(&mut chart, p, (y0, y1))
        }
        (true, true) => {
            let mut chart = cb
                .build_cartesian_2d(LogAxis::new(x0, x1), LogAxis::new(y0, y1))
                .map_err(|e| e.to_string())?;
            fill_chart(&mut chart, p, (y0, y1))
        }
        (true, false) => {
            let mut chart = cb
                .build_cartesian_2d(LogAxis::new(x0, x1), y0..y1)
                .map_err(|e| e.to_string())?;
            fill_chart(&mut chart, p, (y0, y1))
        }
    }
}

/// Most legend entries a panel shows: more would run out of the panel and over its neighbours
/// (the flow-rule study's 59 runs did); the first `MAX_LEGEND − 1` labels are kept.
pub const MAX_LEGEND: usize = 16;

/// The series with labels beyond the first `MAX_LEGEND − 1` cleared, and how many were cleared
/// (0 when all fit).
fn legend_cut(series: &[Series]) -> (Vec<Series>, usize) {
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

/// Everything drawn inside one panel: the mesh, each series, a note when nothing was drawn, the
/// legend when a drawn series has a label.
fn fill_chart<'a, DB, X, Y>(
    chart: &mut ChartContext<'a, DB, Cartesian2d<X, Y>>,
    p: &Panel,
    yr: (f64, f64),
) -> Result<(), String>
where
    DB: DrawingBackend + 'a,
    X: Ranged<ValueType = f64> + ValueFormatter<f64>,
    Y: Ranged<ValueType = f64> + ValueFormatter<f64>,
{
    draw_mesh(chart, p, yr)?;
    let (mut any_label, mut any_data) = (false, false);
    let (series, cut) = legend_cut(&p.series);
    for s in &series {
        let drawn = match s.kind {
            Kind::Band => draw_band(chart, s, p.logy, yr)?,
            Kind::Line { dashed, width } => draw_line(chart, s, dashed, width, yr)?,
            Kind::Marker { shape, filled } => draw_markers(chart, s, shape, filled, yr)?,
        };
        if drawn {
            any_data = true;
            any_label |= !s.label.is_empty();
        }
    }
    if cut > 0 {
        // A legend-only entry (no points) saying how many labels were left out.
        chart
            .draw_series(std::iter::empty::<Circle<(f64, f64), i32>>())
            .map_err(|e| e.to_string())?
            .label(format!(
                "… and {cut} more (legend cut; the tables name every run)"
            ))
            .legend(|(x, y)| Text::new("", (x, y), font(13)));
    }
    if !any_data {
        let note = if p.empty_note.is_empty() {
            "no data"
        } else {
            p.empty_note.as_str()
        };
        let (xa, xb) = (chart.x_range().start, chart.x_range().end);
        chart
            .draw_series(std::iter::once(Text::new(
                note.to_string(),
                (xa + 0.05 * (xb - xa), mid_y(yr.0, yr.1, p.logy)),
                font(16).color(&GREY),
            )))
            .map_err(|e| e.to_string())?;
    }
    if any_label {
        chart
            .configure_series_labels()
            .label_font(font(13))
            .background_style(WHITE.mix(0.85))
            .border_style(RGBColor(180, 180, 180))
            .position(if p.legend_lower_right {
                SeriesLabelPosition::LowerRight
            } else {
                SeriesLabelPosition::UpperLeft
            })
            .draw()
            .map_err(|e| e.to_string())?;
    }
    Ok(())
}

/// Axes, grid and tick labels (ticks with the digits the span needs; log axes: [`LogAxis`]).
fn draw_mesh<'a, DB, X, Y>(
    chart: &mut ChartContext<'a, DB, Cartesian2d<X, Y>>,
    p: &Panel,
    (y0, y1): (f64, f64),
) -> Result<(), String>
where
    DB: DrawingBackend + 'a,
    X: Ranged<ValueType = f64> + ValueFormatter<f64>,
    Y: Ranged<ValueType = f64> + ValueFormatter<f64>,
{
    let xspan = chart.x_range().start.abs().max(chart.x_range().end.abs());
    let yspan = y0.abs().max(y1.abs());
    chart
        .configure_mesh()
        .x_desc(p.xlabel.as_str())
        .y_desc(p.ylabel.as_str())
        .label_style(font(15))
        .axis_desc_style(font(17))
        .x_label_formatter(&|v| {
            if p.logx {
                log_tick(*v)
            } else {
                tick(*v, xspan)
            }
        })
        .y_label_formatter(&|v| {
            if p.logy {
                log_tick(*v)
            } else {
                tick(*v, yspan)
            }
        })
        .light_line_style(RGBColor(235, 235, 235))
        .bold_line_style(RGBColor(205, 205, 205))
        .draw()
        .map_err(|e| e.to_string())
}

/// A translucent band; false when no point of it lies in the x range.
fn draw_band<'a, DB, X, Y>(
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
    let anno = chart
        .draw_series(std::iter::once(Polygon::new(
            poly,
            color.mix(0.18).filled(),
        )))
        .map_err(|e| e.to_string())?;
    if !s.label.is_empty() {
        anno.label(s.label.as_str()).legend(move |(x, y)| {
            Rectangle::new([(x, y - 5), (x + 22, y + 5)], color.mix(0.18).filled())
        });
    }
    Ok(true)
}

/// A solid or dashed line through the points inside the panel; false with fewer than two.
fn draw_line<'a, DB, X, Y>(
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
    let anno = if dashed {
        chart
            .draw_series(DashedLineSeries::new(pts, 8, 5, style))
            .map_err(|e| e.to_string())?
    } else {
        chart
            .draw_series(LineSeries::new(pts, style))
            .map_err(|e| e.to_string())?
    };
    if !s.label.is_empty() {
        anno.label(s.label.as_str()).legend(move |(x, y)| {
            PathElement::new(vec![(x, y), (x + 22, y)], color.stroke_width(2))
        });
    }
    Ok(true)
}

/// Markers with their error bars (points inside the panel); false when none is inside.
fn draw_markers<'a, DB, X, Y>(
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
    let color = s.color;
    let style = if filled {
        color.filled()
    } else {
        color.stroke_width(1)
    };
    let sz: i32 = 3;
    let lab = s.label.as_str();
    let err = |e: DrawingAreaErrorKind<DB::ErrorType>| e.to_string();
    match shape {
        Shape::Circle => {
            let a = chart
                .draw_series(pts.iter().map(|q| Circle::new((q.0, q.1), sz, style)))
                .map_err(err)?;
            if !lab.is_empty() {
                a.label(lab)
                    .legend(move |(x, y)| Circle::new((x + 10, y), sz, style));
            }
        }
        Shape::Triangle => {
            let a = chart
                .draw_series(
                    pts.iter()
                        .map(|q| TriangleMarker::new((q.0, q.1), sz + 1, style)),
                )
                .map_err(err)?;
            if !lab.is_empty() {
                a.label(lab)
                    .legend(move |(x, y)| TriangleMarker::new((x + 10, y), sz + 1, style));
            }
        }
        Shape::Square => {
            let a = chart
                .draw_series(pts.iter().map(|q| {
                    EmptyElement::at((q.0, q.1)) + Rectangle::new([(-sz, -sz), (sz, sz)], style)
                }))
                .map_err(err)?;
            if !lab.is_empty() {
                a.label(lab)
                    .legend(move |(x, y)| Rectangle::new([(x + 6, y - 4), (x + 14, y + 4)], style));
            }
        }
        Shape::Diamond => {
            let d = sz + 1;
            let a = chart
                .draw_series(pts.iter().map(|q| {
                    EmptyElement::at((q.0, q.1))
                        + Polygon::new(vec![(0, -d), (d, 0), (0, d), (-d, 0)], style)
                }))
                .map_err(err)?;
            if !lab.is_empty() {
                a.label(lab).legend(move |(x, y)| {
                    Polygon::new(
                        vec![
                            (x + 10, y - d),
                            (x + 10 + d, y),
                            (x + 10, y + d),
                            (x + 10 - d, y),
                        ],
                        style,
                    )
                });
            }
        }
    }
    Ok(true)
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

fn mid_y(y0: f64, y1: f64, log: bool) -> f64 {
    if log {
        (y0 * y1).sqrt()
    } else {
        0.5 * (y0 + y1)
    }
}

#[cfg(test)]
mod tests {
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
}
