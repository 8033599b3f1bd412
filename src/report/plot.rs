//! The plot layer: panels of marker, line and band series on linear or logarithmic axes, drawn
//! with plotters as SVG (inline in the HTML, and as files) and as PNG from the same spec. Knows
//! nothing of the study; the figures of the report ([`super::figures`], [`super::conv_figures`])
//! fill its [`FigSpec`]s.
use super::format::tick;
use super::ReportError;
use plotters::coord::ranged1d::{Ranged, ValueFormatter};
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use std::path::Path;

pub mod legend;
pub mod log_axis;
pub mod series;
pub mod strip;
pub mod text;

pub use legend::MAX_LEGEND;
use legend::{data_pixels, free_spot, panel_entries};
use log_axis::LogAxis;
pub(crate) use series::marker_outline;
use series::{draw_band, draw_line, draw_markers, draw_point_labels};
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
    /// Size of the whole picture: the panels, the legends moved under them, and the strip [px].
    pub fn total_size(&self) -> (u32, u32) {
        layout(self).total
    }
}

/// Where a figure's panels and legends go: column and row breakpoints of the panel grid, and
/// under each row the height of the legends of its panels that would cover data inside them.
#[derive(Debug, Clone, PartialEq)]
struct Layout {
    /// Left edge of each column and the right edge of the last [px].
    xs: Vec<i32>,
    /// Height of each row's panels, without the legends under them [px].
    row_h: Vec<u32>,
    /// Height of the legends under each row's panels (0: every legend fits in its panel) [px].
    row_strip: Vec<u32>,
    /// Per panel: its legend goes under it.
    below: Vec<bool>,
    total: (u32, u32),
}

/// Decide, panel by panel, whether its legend fits inside its plot area without covering a
/// point or a line (some corner or edge free of data), else it goes under the panel; a row's
/// panels share the height of the tallest such legend, so their axes stay aligned.
fn layout(spec: &FigSpec) -> Layout {
    let (w, h) = spec.size;
    let (rows, cols) = (spec.rows.max(1), spec.cols.max(1));
    let xs: Vec<i32> = (0..=cols)
        .map(|c| (c as u32 * w / cols as u32) as i32)
        .collect();
    let row_h: Vec<u32> = (0..rows)
        .map(|r| (r as u32 + 1) * h / rows as u32 - r as u32 * h / rows as u32)
        .collect();
    let mut row_strip = vec![0u32; rows];
    let mut below = vec![false; spec.panels.len()];
    for (i, p) in spec.panels.iter().enumerate().take(rows * cols) {
        let (r, c) = (i / cols, i % cols);
        let cell = ((xs[c + 1] - xs[c]) as u32, row_h[r]);
        if let Some(strip_h) = legend_below(p, cell) {
            below[i] = true;
            row_strip[r] = row_strip[r].max(strip_h);
        }
    }
    let fig_strip = strip::layout(&spec.legend, w).map_or(0, |l| l.height);
    let total = (w, h + row_strip.iter().sum::<u32>() + fig_strip);
    Layout {
        xs,
        row_h,
        row_strip,
        below,
        total,
    }
}

/// The height of the strip the panel's legend needs under it when it covers data wherever it
/// is put inside (a trial layout of the panel, nothing kept); `None` when it fits inside or the
/// panel has no legend.
fn legend_below(p: &Panel, cell: (u32, u32)) -> Option<u32> {
    let mut scratch = String::new();
    let root = SVGBackend::with_string(&mut scratch, cell).into_drawing_area();
    match draw_panel(&root, None, p, Mode::Trial, false) {
        Ok(Some(entries)) => strip::layout(&entries, cell.0).map(|l| l.height),
        _ => None,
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
    /// Short texts beside data points, (x, y, text, colour): which setting a mark is.
    pub point_labels: Vec<(f64, f64, String, RGBColor)>,
}

impl Panel {
    /// The smallest and largest finite positive y of the panel's series (what a log axis can
    /// show), `None` without any.
    pub fn positive_y_extent(&self) -> Option<(f64, f64)> {
        let ys = self
            .series
            .iter()
            .flat_map(|s| s.pts.iter().map(|q| q.1))
            .filter(|y| y.is_finite() && *y > 0.0);
        ys.fold(None, |acc, y| match acc {
            None => Some((y, y)),
            Some((lo, hi)) => Some((f64::min(lo, y), f64::max(hi, y))),
        })
    }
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
        draw_spec(&root, &spec, false).map_err(|msg| ReportError::Figure {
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
    // The PNG's text is rasterised by plotters, which misplaces combining accents (plot::text).
    draw_spec(&root, &f.spec, true).map_err(err)?;
    root.present()
        .map_err(|e| err(format!("{}: {e}", path.display())))?;
    Ok(())
}

/// Draw the figure; `marks`: place combining accents in the text ([`text`], PNG output).
fn draw_spec<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    spec: &FigSpec,
    marks: bool,
) -> Result<(), String> {
    root.fill(&WHITE).map_err(|e| e.to_string())?;
    let lay = layout(spec);
    let grid_h: u32 = lay.row_h.iter().sum::<u32>() + lay.row_strip.iter().sum::<u32>();
    let (grid, below) = root.split_vertically(grid_h);
    let mut ys = Vec::new();
    let mut y = 0u32;
    for (h, s) in lay.row_h.iter().zip(&lay.row_strip) {
        y += h + s;
        ys.push(y as i32);
    }
    ys.pop();
    let cells = grid.split_by_breakpoints(&lay.xs[1..lay.xs.len() - 1], &ys);
    for (i, (cell, panel)) in cells.iter().zip(&spec.panels).enumerate() {
        let r = i / spec.cols.max(1);
        let (plot, under) = cell.split_vertically(lay.row_h[r]);
        let mode = if lay.below[i] {
            Mode::Below
        } else {
            Mode::Inside
        };
        draw_panel(&plot, Some(&under), panel, mode, marks)?;
    }
    if let Some(sl) = spec.strip() {
        strip::draw(&below, &spec.legend, &sl, marks)?;
    }
    Ok(())
}

/// How [`draw_panel`] treats the panel's legend.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Mode {
    /// Lay the panel out and draw nothing of its series: return the legend's entries when no
    /// place inside is free of data.
    Trial,
    /// Draw the legend at the first place inside free of data.
    Inside,
    /// Draw the legend under the panel.
    Below,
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

/// Outer margin of a panel, and the heights of its x and widths of its y label areas [px].
const MARGIN: u32 = 12;
const X_LABEL_H: u32 = 48;
const Y_LABEL_W: u32 = 78;
const TITLE_FONT: u32 = 19;
const DESC_FONT: u32 = 17;

/// One panel: its title, axes, series and legend (inside, or in `under` with [`Mode::Below`]).
/// The title and axis descriptions are drawn here, not by plotters, so that their accents are
/// placed ([`text`]); the layout is plotters' own (a caption's height and padding).
fn draw_panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    under: Option<&DrawingArea<DB, Shift>>,
    p: &Panel,
    mode: Mode,
    marks: bool,
) -> Result<Option<Vec<LegendEntry>>, String> {
    let ((x0, x1), (y0, y1)) = ranges(p);
    let tf = font(TITLE_FONT);
    let th = tf.box_size(&p.title).map_or(TITLE_FONT, |(_, h)| h);
    let pad = (th / 2).min(5);
    if mode != Mode::Trial {
        let (w, _) = area.dim_in_pixel();
        text::draw_text(
            area,
            &p.title,
            &tf,
            &BLACK,
            ((w / 2) as i32, (MARGIN + pad) as i32),
            Pos::new(HPos::Center, VPos::Top),
            marks,
        )?;
    }
    let mut cb = ChartBuilder::on(area);
    cb.margin(MARGIN)
        .margin_top(MARGIN + th + 2 * pad)
        .x_label_area_size(X_LABEL_H)
        .y_label_area_size(Y_LABEL_W);
    let ctx = PanelCtx {
        area,
        under,
        p,
        yr: (y0, y1),
        mode,
        marks,
    };
    match (p.logx, p.logy) {
        (false, true) => {
            let mut chart = cb
                .build_cartesian_2d(x0..x1, LogAxis::new(y0, y1))
                .map_err(|e| e.to_string())?;
            fill_chart(&mut chart, &ctx)
        }
        (false, false) => {
            let mut chart = cb
                .build_cartesian_2d(x0..x1, y0..y1)
                .map_err(|e| e.to_string())?;
            fill_chart(&mut chart, &ctx)
        }
        (true, true) => {
            let mut chart = cb
                .build_cartesian_2d(LogAxis::new(x0, x1), LogAxis::new(y0, y1))
                .map_err(|e| e.to_string())?;
            fill_chart(&mut chart, &ctx)
        }
        (true, false) => {
            let mut chart = cb
                .build_cartesian_2d(LogAxis::new(x0, x1), y0..y1)
                .map_err(|e| e.to_string())?;
            fill_chart(&mut chart, &ctx)
        }
    }
}

/// What [`fill_chart`] needs besides the chart.
struct PanelCtx<'a, 'b, DB: DrawingBackend> {
    area: &'a DrawingArea<DB, Shift>,
    under: Option<&'a DrawingArea<DB, Shift>>,
    p: &'b Panel,
    yr: (f64, f64),
    mode: Mode,
    marks: bool,
}

/// Everything drawn inside one panel: the mesh, each series, a note when nothing was drawn, the
/// legend where it covers no data (inside, else under the panel). In [`Mode::Trial`] nothing is
/// drawn: the legend entries are returned when no place inside is free.
fn fill_chart<'a, DB, X, Y>(
    chart: &mut ChartContext<'a, DB, Cartesian2d<X, Y>>,
    c: &PanelCtx<'_, '_, DB>,
) -> Result<Option<Vec<LegendEntry>>, String>
where
    DB: DrawingBackend + 'a,
    X: Ranged<ValueType = f64> + ValueFormatter<f64>,
    Y: Ranged<ValueType = f64> + ValueFormatter<f64>,
{
    let (p, yr) = (c.p, c.yr);
    let xr = (chart.x_range().start, chart.x_range().end);
    let entries = panel_entries(p, xr, yr);
    let base = c.area.get_base_pixel();
    let (px, py) = chart.plotting_area().get_pixel_range();
    let plot = (
        px.start - base.0,
        py.start - base.1,
        px.end - base.0,
        py.end - base.1,
    );
    let spot = if entries.is_empty() || c.mode == Mode::Below {
        None
    } else {
        let data = data_pixels(chart, p, base, yr);
        free_spot(plot, strip::box_size(&entries), &data, p.legend_lower_right)
    };
    if c.mode == Mode::Trial {
        return Ok((!entries.is_empty() && spot.is_none()).then_some(entries));
    }
    draw_mesh(chart, p, yr)?;
    draw_descs(c.area, p, plot, c.marks)?;
    let mut any_data = false;
    for s in &p.series {
        any_data |= match s.kind {
            Kind::Band => draw_band(chart, s, p.logy, yr)?,
            Kind::Line { dashed, width } => draw_line(chart, s, dashed, width, yr)?,
            Kind::Marker { shape, filled } => draw_markers(chart, s, shape, filled, yr)?,
        };
    }
    draw_point_labels(chart, p, yr)?;
    if !any_data {
        let note = if p.empty_note.is_empty() {
            "no data"
        } else {
            p.empty_note.as_str()
        };
        let (xa, xb) = xr;
        chart
            .draw_series(std::iter::once(Text::new(
                note.to_string(),
                (xa + 0.05 * (xb - xa), mid_y(yr.0, yr.1, p.logy)),
                font(16).color(&GREY),
            )))
            .map_err(|e| e.to_string())?;
    }
    if entries.is_empty() {
        return Ok(None);
    }
    match (c.mode, c.under) {
        (Mode::Below, Some(under)) => {
            let (w, _) = under.dim_in_pixel();
            if let Some(sl) = strip::layout(&entries, w) {
                strip::draw(under, &entries, &sl, c.marks)?;
            }
        }
        _ => {
            // The trial found a free place; the same layout finds it again.
            let at = spot.unwrap_or((plot.0 + 6, plot.1 + 6));
            strip::draw_box(c.area, &entries, at, c.marks)?;
        }
    }
    Ok(None)
}

/// The axis descriptions, where plotters puts them: the x description centred under the x
/// tick labels, the y one rotated, centred left of the y tick labels.
fn draw_descs<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    p: &Panel,
    (x0, y0, x1, y1): (i32, i32, i32, i32),
    marks: bool,
) -> Result<(), String> {
    let f = font(DESC_FONT);
    if !p.xlabel.is_empty() {
        text::draw_text(
            area,
            &p.xlabel,
            &f,
            &BLACK,
            ((x0 + x1) / 2, y1 + X_LABEL_H as i32),
            Pos::new(HPos::Center, VPos::Bottom),
            marks,
        )?;
    }
    if !p.ylabel.is_empty() {
        text::draw_text(
            area,
            &p.ylabel,
            &f.transform(FontTransform::Rotate270),
            &BLACK,
            (x0 - Y_LABEL_W as i32, (y0 + y1) / 2),
            Pos::new(HPos::Center, VPos::Top),
            marks,
        )?;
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
    let (xa, xb) = (chart.x_range().start, chart.x_range().end);
    let xspan = xa.abs().max(xb.abs());
    let yspan = y0.abs().max(y1.abs());
    let (xsci, ysci) = (log_axis::sci_axis(xa, xb), log_axis::sci_axis(y0, y1));
    chart
        .configure_mesh()
        .label_style(font(15))
        .x_label_formatter(&|v| {
            if p.logx {
                log_axis::label(*v, xsci)
            } else {
                tick(*v, xspan)
            }
        })
        .y_label_formatter(&|v| {
            if p.logy {
                log_axis::label(*v, ysci)
            } else {
                tick(*v, yspan)
            }
        })
        .light_line_style(RGBColor(235, 235, 235))
        .bold_line_style(RGBColor(205, 205, 205))
        .draw()
        .map_err(|e| e.to_string())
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

    fn marks(label: &str, pts: Vec<(f64, f64, f64, f64)>) -> Series {
        Series {
            label: label.into(),
            color: PALETTE[0],
            kind: Kind::Marker {
                shape: Shape::Circle,
                filled: true,
            },
            pts,
        }
    }

    /// A panel whose marks fill its plot gets its legend under it, and the figure grows by the
    /// legend's height; marks along the diagonal leave a corner free: the size stays.
    #[test]
    fn a_legend_that_would_cover_data_goes_under_its_panel() {
        let grid: Vec<(f64, f64, f64, f64)> = (0..=40)
            .flat_map(|i| (0..=40).map(move |j| (i as f64, j as f64, 0.0, 0.0)))
            .collect();
        let diag: Vec<(f64, f64, f64, f64)> =
            (0..=40).map(|i| (i as f64, i as f64, 0.0, 0.0)).collect();
        let spec = |pts: Vec<(f64, f64, f64, f64)>| FigSpec {
            rows: 1,
            cols: 2,
            size: (1000, 400),
            panels: vec![
                Panel {
                    series: vec![
                        marks("run a", pts),
                        marks("run b", vec![(1.0, 1.0, 0.0, 0.0)]),
                    ],
                    ..Default::default()
                },
                Panel {
                    series: vec![marks("other", diag.clone())],
                    ..Default::default()
                },
            ],
            ..Default::default()
        };
        let full = layout(&spec(grid));
        assert_eq!(full.below, vec![true, false]);
        assert!(
            full.total.1 > 400 && full.row_strip[0] == full.total.1 - 400,
            "{full:?}"
        );
        let open = layout(&spec(diag.clone()));
        assert_eq!(open.below, vec![false, false]);
        assert_eq!(open.total, (1000, 400));
        // Both draw, as SVG and as PNG text.
        let f = make_figure(
            "t",
            "t",
            "t",
            spec(
                (0..=40)
                    .flat_map(|i| (0..=40).map(move |j| (i as f64, j as f64, 0.0, 0.0)))
                    .collect(),
            ),
        )
        .unwrap();
        assert!(f.svg.contains("run a") && f.svg.contains("other"));
    }
}
