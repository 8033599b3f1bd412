//! One legend for a whole figure, in a strip under its panels.
//!
//! Why: with many runs, a legend inside every panel repeats the same entries four times and
//! covers the data (the convergence study's 14 runs hid the upper half of fig. 1 (a) and (c)).
//! The strip lists each entry once, in as many columns as the figure's width holds, read down
//! each column.
use super::{font, Kind};
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

/// Most entries a strip lists; the rest are counted in a last entry (the tables name every run).
pub const MAX_STRIP: usize = 120;
/// Height of one strip row [px].
const ROW_H: u32 = 20;
/// Width of an entry's swatch and the gap after it, and the gap after an entry's text [px].
const SWATCH_W: u32 = 34;
const GAP_W: u32 = 18;
/// Margin above, below and left of the entries [px].
const PAD: u32 = 10;
/// Legend font size [px], as in the panels.
const FONT: u32 = 13;

/// One line of a figure's legend: the label and how its series is drawn.
#[derive(Debug, Clone)]
pub struct LegendEntry {
    pub label: String,
    pub color: RGBColor,
    pub kind: Kind,
}

/// Where a strip's entries go: `cols` columns of `col_w` px and `rows` rows.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StripLayout {
    pub cols: usize,
    pub rows: usize,
    pub col_w: u32,
    pub height: u32,
}

/// The entries a strip shows: the first `MAX_STRIP − 1` and one counting the rest, or all.
pub fn shown(entries: &[LegendEntry]) -> Vec<LegendEntry> {
    if entries.len() <= MAX_STRIP {
        return entries.to_vec();
    }
    let mut out = entries[..MAX_STRIP - 1].to_vec();
    out.push(LegendEntry {
        label: format!(
            "… and {} more (the tables name every run)",
            entries.len() - (MAX_STRIP - 1)
        ),
        color: RGBColor(90, 90, 90),
        kind: Kind::Band,
    });
    out
}

/// Text width [px] of a label in the legend font; 8 px per character if the font cannot
/// measure it (DejaVu Sans digits are 0.64 em, 8.3 px at 13 px: an overestimate keeps columns
/// apart).
fn text_width(s: &str) -> u32 {
    super::register_font();
    font(FONT)
        .box_size(s)
        .map(|(w, _)| w)
        .unwrap_or(8 * s.chars().count() as u32)
}

/// The layout of `entries` in a strip `width` px wide; `None` without entries.
pub fn layout(entries: &[LegendEntry], width: u32) -> Option<StripLayout> {
    let entries = shown(entries);
    if entries.is_empty() {
        return None;
    }
    let widest = entries
        .iter()
        .map(|e| text_width(&e.label))
        .max()
        .unwrap_or(0);
    let col_w = SWATCH_W + widest + GAP_W;
    let usable = width.saturating_sub(2 * PAD).max(col_w);
    let cols = ((usable / col_w) as usize).clamp(1, entries.len());
    let rows = entries.len().div_ceil(cols);
    // Spread the columns over the width when they do not fill it.
    let col_w = col_w.max(usable / cols as u32);
    Some(StripLayout {
        cols,
        rows,
        col_w,
        height: 2 * PAD + rows as u32 * ROW_H,
    })
}

/// Draw the strip's entries into `area` (the strip, `lay.height` px high), under a thin rule;
/// `marks`: place combining accents ([`super::text`], PNG output).
pub fn draw<DB: DrawingBackend>(
    area: &DrawingArea<DB, plotters::coord::Shift>,
    entries: &[LegendEntry],
    lay: &StripLayout,
    marks: bool,
) -> Result<(), String> {
    let (w, _) = area.dim_in_pixel();
    area.draw(&PathElement::new(
        vec![(PAD as i32, 1), (w as i32 - PAD as i32, 1)],
        RGBColor(205, 205, 205).stroke_width(1),
    ))
    .map_err(|e| e.to_string())?;
    draw_entries(area, &shown(entries), lay, (PAD as i32, PAD as i32), marks)
}

/// Width and height [px] of a legend box listing `entries` in one column, with its padding.
pub fn box_size(entries: &[LegendEntry]) -> (u32, u32) {
    let widest = entries
        .iter()
        .map(|e| text_width(&e.label))
        .max()
        .unwrap_or(0);
    (
        2 * BOX_PAD + SWATCH_W + widest,
        2 * BOX_PAD + entries.len() as u32 * ROW_H,
    )
}

/// Padding inside a legend box drawn in a panel [px].
const BOX_PAD: u32 = 5;

/// A legend box in a panel: `entries` in one column, its left top at `at` (pixels of `area`),
/// on a translucent white ground with a thin border.
pub fn draw_box<DB: DrawingBackend>(
    area: &DrawingArea<DB, plotters::coord::Shift>,
    entries: &[LegendEntry],
    at: (i32, i32),
    marks: bool,
) -> Result<(), String> {
    let (w, h) = box_size(entries);
    let far = (at.0 + w as i32, at.1 + h as i32);
    area.draw(&Rectangle::new([at, far], WHITE.mix(0.85).filled()))
        .map_err(|e| e.to_string())?;
    area.draw(&Rectangle::new([at, far], RGBColor(180, 180, 180)))
        .map_err(|e| e.to_string())?;
    let lay = StripLayout {
        cols: 1,
        rows: entries.len(),
        col_w: w,
        height: h,
    };
    let origin = (at.0 + BOX_PAD as i32, at.1 + BOX_PAD as i32);
    draw_entries(area, entries, &lay, origin, marks)
}

/// Entries in `lay`'s columns from `origin` (left top of the first row), read down each column.
fn draw_entries<DB: DrawingBackend>(
    area: &DrawingArea<DB, plotters::coord::Shift>,
    entries: &[LegendEntry],
    lay: &StripLayout,
    origin: (i32, i32),
    marks: bool,
) -> Result<(), String> {
    let err = |e: DrawingAreaErrorKind<DB::ErrorType>| e.to_string();
    for (i, e) in entries.iter().enumerate() {
        let (col, row) = (i / lay.rows.max(1), i % lay.rows.max(1));
        let x = origin.0 + (col as u32 * lay.col_w) as i32;
        let y = origin.1 + (row as u32 * ROW_H + ROW_H / 2) as i32;
        swatch(area, e, (x, y)).map_err(err)?;
        super::text::draw_text(
            area,
            &e.label,
            &font(FONT),
            &BLACK,
            (x + SWATCH_W as i32, y - FONT as i32 / 2 - 1),
            Pos::new(HPos::Left, VPos::Top),
            marks,
        )?;
    }
    Ok(())
}

/// An entry's mark at (x, y): a short line, a marker or a filled box, as its series is drawn.
fn swatch<DB: DrawingBackend>(
    area: &DrawingArea<DB, plotters::coord::Shift>,
    e: &LegendEntry,
    (x, y): (i32, i32),
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    let c = e.color;
    match e.kind {
        Kind::Line { dashed, .. } => {
            if dashed {
                for k in 0..2 {
                    let a = x + 1 + 13 * k;
                    area.draw(&PathElement::new(
                        vec![(a, y), (a + 8, y)],
                        c.stroke_width(2),
                    ))?;
                }
                Ok(())
            } else {
                area.draw(&PathElement::new(
                    vec![(x, y), (x + 24, y)],
                    c.stroke_width(2),
                ))
            }
        }
        Kind::Marker { shape, filled } => {
            // The mark as the panel draws it (plot::marker_outline).
            let outline: Vec<(i32, i32)> = super::marker_outline(shape)
                .into_iter()
                .map(|(dx, dy)| (x + 12 + dx, y + dy))
                .collect();
            let mut closed = outline.clone();
            closed.push(outline[0]);
            let fill = if filled { c.filled() } else { WHITE.filled() };
            area.draw(&Polygon::new(outline, fill))?;
            area.draw(&PathElement::new(
                closed,
                c.stroke_width(if filled { 1 } else { 2 }),
            ))
        }
        Kind::Band => area.draw(&Rectangle::new(
            [(x, y - 5), (x + 24, y + 5)],
            c.mix(0.18).filled(),
        )),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn entries(n: usize, label: &str) -> Vec<LegendEntry> {
        (0..n)
            .map(|k| LegendEntry {
                label: format!("{label} {k}"),
                color: RGBColor(0, 0, 0),
                kind: Kind::Line {
                    dashed: false,
                    width: 2,
                },
            })
            .collect()
    }

    /// The convergence study's 14 entries fit a 1400 px strip in several columns, each wide
    /// enough for the widest label, and every entry has a place.
    #[test]
    fn entries_fill_columns_as_wide_as_the_widest_label() {
        let e = entries(14, "kn=2000000 dt=3.163e-5");
        let lay = layout(&e, 1400).expect("a layout");
        assert!(lay.cols >= 3, "{lay:?}");
        assert!(lay.cols * lay.rows >= 14, "{lay:?}");
        assert!(
            lay.col_w >= text_width("kn=2000000 dt=3.163e-5 13") + SWATCH_W,
            "{lay:?}"
        );
        assert!(lay.cols as u32 * lay.col_w <= 1400, "{lay:?}");
        assert_eq!(lay.height, 2 * PAD + lay.rows as u32 * ROW_H);
        assert_eq!(layout(&[], 1400), None);
    }

    /// A label wider than the figure still gets one column (it runs over, nothing is dropped).
    #[test]
    fn a_label_wider_than_the_figure_gets_one_column() {
        let lay = layout(&entries(3, &"x".repeat(400)), 600).expect("a layout");
        assert_eq!((lay.cols, lay.rows), (1, 3));
    }

    #[test]
    fn a_long_list_is_cut_with_a_count() {
        let s = shown(&entries(MAX_STRIP + 30, "run"));
        assert_eq!(s.len(), MAX_STRIP);
        assert!(
            s[MAX_STRIP - 1].label.contains("31 more"),
            "{}",
            s[MAX_STRIP - 1].label
        );
        assert_eq!(shown(&entries(5, "run")).len(), 5);
    }
}
