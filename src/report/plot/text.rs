//! Text with combining accents (the tilde of T̃, the dot of γ̇) in PNG figures.
//!
//! Why: plotters' font renderer puts each glyph's ink at the pen position and ignores its side
//! bearing, so a combining mark (advance 0, ink left of the pen) lands after its letter, small,
//! over the next character: "T̃/T" read as "T/T" and "γ̇" as "γ" in every PNG. The SVG text is
//! laid out by the browser, which places marks itself, so only PNGs take this path: the text is
//! drawn without its marks, then each mark centred over its letter's ink, a small gap above it
//! (capitals included: the font's own mark height suits lower-case letters and cuts into a T).
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

/// A combining diacritical mark (U+0300–U+036F), drawn over the character before it.
pub fn is_combining(c: char) -> bool {
    ('\u{300}'..='\u{36f}').contains(&c)
}

/// `text` without its combining marks (what the bitmap renderer can place).
pub fn strip_marks(text: &str) -> String {
    text.chars().filter(|c| !is_combining(*c)).collect()
}

/// Ink box (min x, min y, max x, max y) of `s` drawn at the origin; `None` without ink.
fn ink(font: &FontDesc, s: &str) -> Option<(i32, i32, i32, i32)> {
    let mut b: Option<(i32, i32, i32, i32)> = None;
    let _ = font.draw(s, (0, 0), |x, y, a| {
        // Anti-aliased edges count from a third of full coverage, as the eye sees them.
        if a > 0.33 {
            b = Some(match b {
                None => (x, y, x, y),
                Some((x0, y0, x1, y1)) => (x0.min(x), y0.min(y), x1.max(x), y1.max(y)),
            });
        }
        Ok::<(), ()>(())
    });
    b
}

fn advance(font: &FontDesc, s: &str) -> i32 {
    font.layout_box(s).map_or(0, |((x0, _), (x1, _))| x1 - x0)
}

/// Each combining mark of `text` and where to draw it: the offset of its text's origin from the
/// origin of the unmarked text, unrotated, both drawn anchored at the left top.
pub fn mark_offsets(font: &FontDesc, text: &str) -> Vec<(char, (i32, i32))> {
    let gap = (font.get_size() * 0.06).round().max(1.0) as i32;
    let mut prefix = String::new();
    // The letter's ink centre and the top of the ink above it so far.
    let mut last: Option<(i32, i32)> = None;
    let mut out = Vec::new();
    for c in text.chars() {
        let one = c.to_string();
        if !is_combining(c) {
            prefix.push(c);
            let pen = advance(font, &prefix) - advance(font, &one);
            last = ink(font, &one).map(|(x0, y0, x1, _)| (pen + (x0 + x1) / 2, y0));
            continue;
        }
        let (Some((centre, top)), Some((mx0, my0, mx1, my1))) = (last, ink(font, &one)) else {
            continue;
        };
        let off = (centre - (mx0 + mx1) / 2, top - gap - my1);
        out.push((c, off));
        // A second mark on the same letter goes above the first.
        last = Some((centre, my0 + off.1));
    }
    out
}

/// Draw `text` at `pos` with `anchor` (and the font's rotation); with `marks` (bitmap output)
/// its combining marks are placed by [`mark_offsets`], else the backend draws the text as is.
pub fn draw_text<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    text: &str,
    font: &FontDesc,
    color: &RGBColor,
    pos: (i32, i32),
    anchor: Pos,
    marks: bool,
) -> Result<(), String> {
    let err = |e: DrawingAreaErrorKind<DB::ErrorType>| e.to_string();
    if !marks || !text.chars().any(is_combining) {
        return area
            .draw(&Text::new(
                text.to_string(),
                pos,
                font.color(color).pos(anchor),
            ))
            .map_err(err);
    }
    let base = strip_marks(text);
    area.draw(&Text::new(base.clone(), pos, font.color(color).pos(anchor)))
        .map_err(err)?;
    // Where plotters puts the unmarked text's left top relative to `pos` (unrotated).
    let ((x0, y0), (x1, y1)) = font.layout_box(&base).map_err(|e| e.to_string())?;
    let (w, h) = (x1 - x0, y1 - y0);
    let dx = match anchor.h_pos {
        HPos::Left => 0,
        HPos::Right => -w,
        HPos::Center => -w / 2,
    };
    let dy = match anchor.v_pos {
        VPos::Top => 0,
        VPos::Center => -h / 2,
        VPos::Bottom => -h,
    };
    let tr = font.get_transform();
    for (m, (ox, oy)) in mark_offsets(font, text) {
        let (sx, sy) = tr.transform(ox + dx, oy + dy);
        area.draw(&Text::new(
            m.to_string(),
            (pos.0 + sx, pos.1 + sy),
            font.color(color).pos(Pos::new(HPos::Left, VPos::Top)),
        ))
        .map_err(err)?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use plotters::style::FontTransform;

    /// Dark pixels of `text` drawn at 40 px, marks placed or left to the backend.
    fn render(text: &str, marks: bool, tr: FontTransform) -> Vec<(usize, usize)> {
        super::super::register_font();
        let (w, h) = (140usize, 140usize);
        let mut buf = vec![255u8; w * h * 3];
        {
            let root =
                BitMapBackend::with_buffer(&mut buf, (w as u32, h as u32)).into_drawing_area();
            let font = ("sans-serif", 40.0).into_font().transform(tr);
            let anchor = Pos::new(HPos::Center, VPos::Center);
            draw_text(&root, text, &font, &BLACK, (70, 70), anchor, marks).unwrap();
        }
        (0..w * h)
            .filter(|i| buf[3 * i] < 128)
            .map(|i| (i % w, i / w))
            .collect()
    }

    /// The tilde of T̃ lies above the T, inside its width and centred on it; rotated (as a y axis
    /// label is) it lies left of the T, along it. Without `marks` the backend draws the mark
    /// elsewhere (right of the T's centre, plotters' placement), so the test can tell.
    #[test]
    fn a_tilde_sits_over_its_capital_also_rotated() {
        let t = render("T", true, FontTransform::None);
        let tt = render("T\u{303}", true, FontTransform::None);
        let xs = |v: &[(usize, usize)]| {
            (
                v.iter().map(|p| p.0).min().unwrap(),
                v.iter().map(|p| p.0).max().unwrap(),
            )
        };
        let (x0, x1) = xs(&t);
        let top = t.iter().map(|p| p.1).min().unwrap();
        let added: Vec<_> = tt.iter().filter(|p| !t.contains(p)).copied().collect();
        assert!(added.len() > 10, "no tilde drawn: {added:?}");
        assert!(added.iter().all(|p| p.1 < top), "tilde cuts into the T");
        let (a0, a1) = xs(&added);
        assert!(
            a0 >= x0 && a1 <= x1,
            "tilde {a0}..{a1} outside the T {x0}..{x1}"
        );
        assert!(
            ((a0 + a1) / 2).abs_diff((x0 + x1) / 2) <= 2,
            "tilde {a0}..{a1}, T {x0}..{x1}"
        );
        let raw = render("T\u{303}", false, FontTransform::None);
        let raw_added: Vec<_> = raw.iter().filter(|p| !t.contains(p)).copied().collect();
        assert_ne!(raw_added, added);

        let t = render("T", true, FontTransform::Rotate270);
        let tt = render("T\u{303}", true, FontTransform::Rotate270);
        let left = t.iter().map(|p| p.0).min().unwrap();
        let (y0, y1) = (
            t.iter().map(|p| p.1).min().unwrap(),
            t.iter().map(|p| p.1).max().unwrap(),
        );
        let added: Vec<_> = tt.iter().filter(|p| !t.contains(p)).collect();
        assert!(added.len() > 10);
        assert!(
            added.iter().all(|p| p.0 < left && p.1 >= y0 && p.1 <= y1),
            "{added:?}"
        );
    }

    /// The dot of γ̇ lies above the γ; the mark takes no width (the letters after it keep their
    /// places); text without marks is drawn as the backend draws it.
    #[test]
    fn a_dot_sits_over_gamma_and_takes_no_width() {
        let n = || FontTransform::None;
        let g = render("γx", true, n());
        let gd = render("γ\u{307}x", true, n());
        let top = g.iter().map(|p| p.1).min().unwrap();
        let added: Vec<_> = gd.iter().filter(|p| !g.contains(p)).collect();
        assert!(
            !added.is_empty() && added.iter().all(|p| p.1 < top),
            "{added:?}"
        );
        let below: Vec<_> = gd.iter().filter(|p| p.1 >= top).copied().collect();
        assert_eq!(below, g);
        assert_eq!(render("T/T", true, n()), render("T/T", false, n()));
        assert_eq!(strip_marks("T\u{303}/γ\u{307}²"), "T/γ²");
    }
}
