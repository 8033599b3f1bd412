//! report.md and report.html (self-contained: figures inline as SVG, flow pictures as inline
//! PNG) from one list of [`Block`]s: the claims summary first, then the figures and the pictures
//! of the flow, then the details (collapsible in HTML).
use super::{Invariant, Report, StudyResults};

pub fn verdict(i: &Invariant) -> &'static str {
    if i.pass {
        "PASS"
    } else if i.detail.starts_with("DIAGNOSTIC") {
        "DIAGNOSTIC"
    } else if i.detail.starts_with("not evaluated") || i.threshold.is_nan() {
        // No threshold: nothing to compare with (e.g. no paper factor at this θ).
        "NOT EVALUATED"
    } else {
        "FAIL"
    }
}

/// One block of report content, rendered to Markdown and HTML alike.
pub enum Block {
    H(u8, String),
    P(String),
    Table(Vec<String>, Vec<Vec<String>>),
    /// The claims table: a [`Block::Table`] whose HTML sets the share of the width of each column
    /// ([`CLAIMS_COLUMNS`]), so a long margin cannot squeeze the claims into narrow strips.
    Claims(Vec<String>, Vec<Vec<String>>),
    /// A figure of the report, by name.
    Fig(String),
    /// A flow picture, by index into [`Report::pictures`].
    Picture(usize),
    Pre(String),
    /// A collapsible group: summary line, its CSS class (a verdict), contents.
    Details(String, String, Vec<Block>),
}

/// Under the claims of a study without replicas: what its errors are worth. Within-run errors
/// see only the fluctuations the record sampled; the project's replica calibration
/// (docs/manifest.md, "The floor `average_min`") found them too small by up to ~1.5–2× for runs
/// shorter than ~20 τ_int of the slow kinetic-energy swings (330–690 τ at H = 50).
pub const UNCALIBRATED_NOTE: &str = "These errors are within-run (jackknife) errors, not checked against independent replicas: a run shorter than ~20 integrated autocorrelation times of its slowest mode (the kinetic-energy swings: τ_int ≈ 330–690 τ at H = 50, measured on long runs) underestimates them, by up to ~1.5–2× in this project's replica calibration (docs/manifest.md, \"The floor average_min\"). Read margins in σ as upper bounds, and the same point in two such studies may differ by more than its errors say.";

/// The claims summary: claim | granstudy ± 1σ | paper | verdict and margin.
fn claims_table(rep: &Report) -> Block {
    Block::Claims(
        vec![
            "claim (Mitarai & Nakanishi 2005)".into(),
            super::replicas::error_kind(rep.study).map_or("granstudy (± 1σ)".into(), |k| {
                format!("granstudy (± 1σ, {k})")
            }),
            "paper".into(),
            "verdict".into(),
            "margin".into(),
        ],
        rep.claims
            .iter()
            .map(|c| {
                vec![
                    c.claim.clone(),
                    c.measured.clone(),
                    c.paper.clone(),
                    c.verdict.as_str().to_string(),
                    c.margin.clone(),
                ]
            })
            .collect(),
    )
}

fn blocks(rep: &Report) -> Vec<Block> {
    let study = rep.study;
    let an = &rep.an;
    let mut b = Vec::new();
    b.push(Block::H(1, format!("granstudy report: {}", study.name)));
    // The paper's citation once: a description that already names the paper does not get it
    // again (review of session 17: the paper study's first line cited it twice).
    let cite = if study.description.contains("Mitarai & Nakanishi") {
        ""
    } else {
        "Mitarai & Nakanishi, PRL 94, 128001 (2005): 2D soft-disk flow down a rough incline against the Jenkins–Richman kinetic theory. "
    };
    b.push(Block::P(format!(
        "{}{cite}{} finished runs{}; units σ = m = g = 1, τ = √(σ/g); granstudy {}.",
        if study.description.is_empty() {
            String::new()
        } else {
            // One line of text: newlines would start Markdown headings and lists, and NUL or
            // ESC bytes reached report.md raw (probe of session 16).
            let one_line: String = study
                .description
                .chars()
                .map(|c| if c.is_control() { ' ' } else { c })
                .collect();
            format!("{}. ", one_line.trim().trim_end_matches('.'))
        },
        study.runs.len(),
        if study.missing.is_empty() {
            String::new()
        } else {
            format!(", {} plan points without a result", study.missing.len())
        },
        env!("CARGO_PKG_VERSION"),
    )));
    if study.no_result() {
        b.push(Block::P(no_result_note(study)));
    }
    // A study with its own question (a convergence sweep, a threshold, runs that end in
    // different regimes) answers it first, before the claims (reviews of session 17: the answer
    // sat below the claims and the invariants, or only in an example's output).
    b.extend(super::findings::blocks(rep));
    b.push(Block::H(2, "The paper's claims".into()));
    b.push(claims_table(rep));
    if study.no_result() {
        missing_blocks(&mut b, study);
        b.push(Block::H(2, "Figures".into()));
        b.push(Block::P("None: there is no result to draw.".into()));
        provenance_blocks(&mut b, study);
        return b;
    }
    let n_pass = an.invariants.iter().filter(|i| i.pass).count();
    let n_na = an
        .invariants
        .iter()
        .filter(|i| verdict(i) == "NOT EVALUATED")
        .count();
    let n_diag = an
        .invariants
        .iter()
        .filter(|i| verdict(i) == "DIAGNOSTIC")
        .count();
    b.push(Block::P(format!(
        "{} invariants: {} pass, {} fail, {} could not be evaluated with this study's data (the detail says why){}. A failed invariant is a finding about the physics or the measurement, not a software error.",
        an.invariants.len(),
        n_pass,
        an.invariants.len() - n_pass - n_na - n_diag,
        n_na,
        if n_diag > 0 {
            format!(", {n_diag} computed as a diagnostic only on runs that are not steady or not fluid (these cannot pass)")
        } else {
            String::new()
        }
    )));
    if super::replicas::calibrated_points(&study.runs).0 == 0 && !study.no_result() {
        b.push(Block::P(UNCALIBRATED_NOTE.into()));
    }
    // A table, not a sentence: 57 reasons in one paragraph were unreadable (flowrule).
    b.extend(super::excluded::block(&an.excluded));
    if !study.missing.is_empty() {
        b.push(Block::P(format!(
            "Plan points without a result: {}.",
            super::join_missing(&study.missing, ", ")
        )));
    }
    if let Some(c) = &rep.conv {
        super::sections::convergence_blocks(&mut b, c, rep);
    }
    // The threshold counts every replica as a trial: it reads the study as run, not the merged one.
    let threshold = super::threshold::section(rep.study);
    for s in super::models::sections(&rep.fitted, rep.study)
        .into_iter()
        .chain(threshold)
    {
        b.push(Block::H(2, s.title));
        b.extend(s.paragraphs.into_iter().map(Block::P));
        b.extend(s.tables.into_iter().map(|(h, r)| Block::Table(h, r)));
    }
    b.push(Block::H(2, "Figures".into()));
    for f in rep.figs.iter().filter(|f| !f.name.starts_with("conv_")) {
        b.push(Block::Fig(f.name.clone()));
    }
    if !rep.pictures.is_empty() {
        b.push(Block::H(2, "The flow".into()));
        b.push(Block::P("The last stored snapshot of every run (one per point), ordered by θ, H, BC: a crystallised plug shows as a yellow patch on the left, a sheared layer as a gradient on the right, a slipping base as colour at the bottom.".into()));
        let n = inlined_pictures(&rep.pictures);
        if n < rep.pictures.len() {
            b.push(Block::P(format!(
                "report.html holds the first {n} pictures; the other {} are linked files beside it (figures/flow_*.png), so that the page stays small (at most {} MB of inline pictures).",
                rep.pictures.len() - n,
                PICTURES_INLINE_MAX / 1_000_000
            )));
        }
        for i in 0..rep.pictures.len() {
            b.push(Block::Picture(i));
        }
    }
    b.push(Block::H(2, "Details".into()));
    super::sections::invariant_blocks(&mut b, &an.invariants);
    super::sections::mismatch_blocks(&mut b, rep);
    super::sections::runs_blocks(&mut b, rep);
    super::sections::theory_blocks(&mut b, rep);
    for hook in super::EXTRA_SECTIONS {
        b.extend(hook(rep));
    }
    provenance_blocks(&mut b, study);
    b
}

fn provenance_blocks(b: &mut Vec<Block>, study: &StudyResults) {
    b.push(Block::H(2, "Provenance".into()));
    b.push(Block::P(format!(
        "granstudy {}; manifest:",
        env!("CARGO_PKG_VERSION")
    )));
    b.push(Block::Pre(study.manifest_text.clone()));
}

/// The plain statement at the top of a report without a result: how many points, how many the
/// engine stopped, and what to do (a stop is a result of the spec: re-running repeats it).
fn no_result_note(study: &StudyResults) -> String {
    let n = study.missing.len();
    let stopped = study.missing.iter().filter(|m| m.stopped()).count();
    let why = if n > 0 && stopped == n {
        format!(
            "every one of its {n} point(s) stopped, so re-running gives the same stops: change \
             the spec"
        )
    } else {
        format!("{stopped} of its {n} point(s) stopped")
    };
    format!(
        "NO RESULT: no point of this study produced a result; {why}. The reason for each point is \
         in the table \"Points without a result\" below. Nothing is analysed, no figure is \
         drawn, and no claim is judged."
    )
}

/// The points without a result as a table: point, coordinates, why (the engine's reason).
fn missing_blocks(b: &mut Vec<Block>, study: &StudyResults) {
    b.push(Block::H(2, "Points without a result".into()));
    let rows = study
        .missing
        .iter()
        .map(|m| vec![m.index.to_string(), m.label.clone(), m.reason()])
        .collect();
    b.push(Block::Table(
        vec!["point".into(), "coordinates".into(), "why".into()],
        rows,
    ));
}

fn md_cell(s: &str) -> String {
    s.replace('|', "\\|").replace('\n', " ")
}

/// The Markdown report (figures referenced as PNG files under `figures/`).
pub fn markdown(rep: &Report) -> String {
    let mut s = String::new();
    for bl in blocks(rep) {
        md_block(&mut s, rep, bl);
    }
    s
}

fn md_block(s: &mut String, rep: &Report, bl: Block) {
    match bl {
        Block::H(l, t) => *s += &format!("{} {}\n\n", "#".repeat(l as usize), t),
        Block::P(t) => *s += &format!("{t}\n\n"),
        Block::Pre(t) => *s += &format!("```toml\n{}\n```\n\n", t.trim_end()),
        Block::Table(h, rows) => {
            *s += &format!(
                "| {} |\n",
                h.iter().map(|c| md_cell(c)).collect::<Vec<_>>().join(" | ")
            );
            *s += &format!("|{}\n", "---|".repeat(h.len()));
            for r in rows {
                *s += &format!(
                    "| {} |\n",
                    r.iter().map(|c| md_cell(c)).collect::<Vec<_>>().join(" | ")
                );
            }
            *s += "\n";
        }
        Block::Claims(h, rows) => md_block(s, rep, Block::Table(h, rows)),
        Block::Fig(name) => {
            if let Some(f) = rep.figs.iter().find(|f| f.name == name) {
                *s += &format!(
                    "### {}\n\n![{}](figures/{}.png)\n\n{} ([SVG](figures/{}.svg))\n\n",
                    f.title, f.title, f.name, f.caption, f.name
                );
            }
        }
        Block::Picture(i) => {
            let p = &rep.pictures[i];
            let anim = p.animation.as_ref().map_or(String::new(), |a| {
                format!(" [Animation](figures/{}.png) (APNG).", a.name)
            });
            *s += &format!(
                "![{}](figures/{}.png)\n\n{}{}\n\n",
                p.title, p.name, p.caption, anim
            );
        }
        Block::Details(summary, _, inner) => {
            *s += &format!("<details><summary>{}</summary>\n\n", esc(&summary));
            for b in inner {
                md_block(s, rep, b);
            }
            *s += "</details>\n\n";
        }
    }
}

fn esc(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

/// [`esc`], with the plain-text exponents `^{…}` of the claims and captions ("H^{3/2}") as
/// superscripts; an unclosed `^{` stays as it is.
fn esc_text(s: &str) -> String {
    sup_braced(&esc(s))
}

/// `^{…}` → `<sup>…</sup>`, to any depth (`e^{x^{2}}`); a `^{` without its closing brace stays
/// as text.
fn sup_braced(e: &str) -> String {
    let mut out = String::with_capacity(e.len());
    let mut rest = e;
    while let Some(i) = rest.find("^{") {
        let inner = &rest[i + 2..];
        let mut depth = 1usize;
        let close = inner.char_indices().find_map(|(k, c)| {
            match c {
                '{' => depth += 1,
                '}' => depth -= 1,
                _ => {}
            }
            (depth == 0).then_some(k)
        });
        let Some(j) = close else {
            // Unclosed: kept as text; exponents inside it are still set.
            out.push_str(&rest[..i + 2]);
            rest = inner;
            continue;
        };
        out.push_str(&rest[..i]);
        out.push_str("<sup>");
        out.push_str(&sup_braced(&inner[..j]));
        out.push_str("</sup>");
        rest = &inner[j + 1..];
    }
    out.push_str(rest);
    out
}

/// Percent of the claims table's width per column (claim, granstudy, paper, verdict, margin):
/// the measured numbers and the margin get the most room, the verdict its longest word.
pub const CLAIMS_COLUMNS: [u32; 5] = [17, 29, 13, 10, 31];

/// A table; `sized`: its CSS class and the percent of its width per column.
fn html_table(s: &mut String, h: &[String], rows: &[Vec<String>], sized: Option<(&str, &[u32])>) {
    *s += "<div class=\"wide\">";
    match sized {
        None => *s += "<table>",
        Some((class, cols)) => {
            *s += &format!("<table class=\"{class}\"><colgroup>");
            for w in cols {
                *s += &format!("<col style=\"width:{w}%\">");
            }
            *s += "</colgroup>";
        }
    }
    *s += "<tr>";
    for c in h {
        *s += &format!("<th>{}</th>", esc_text(c));
    }
    *s += "</tr>\n";
    for r in rows {
        *s += "<tr>";
        for c in r {
            *s += &format!("<td{}>{}</td>", class_of(c), esc_text(c));
        }
        *s += "</tr>\n";
    }
    *s += "</table></div>\n";
}

fn class_of(c: &str) -> &'static str {
    match c {
        "PASS" | "CONFIRMED" => " class=\"PASS\"",
        "FAIL" | "NOT CONFIRMED" => " class=\"FAIL\"",
        "NOT EVALUATED" | "DIAGNOSTIC" | "PARTLY EVALUATED" => " class=\"NOT\"",
        _ => "",
    }
}

/// Base64 bytes of flow pictures report.html inlines; the pictures after them are linked (their
/// PNG files are written beside the page anyway). About 70 pictures of the paper's scenes fit
/// in 6 MB, but a study of hundreds of runs would make a page of tens of MB otherwise.
pub const PICTURES_INLINE_MAX: usize = 4_000_000;

/// Bytes of SVG figures report.html inlines, in the order the report draws them; the figures
/// after them are linked to their files (`figures/<name>.svg`, written anyway). A study of a few
/// dozen runs draws SVGs of 1–2.5 MB each (every bin of every run with its error bars).
pub const FIGURES_INLINE_MAX: usize = 5_000_000;

/// How many of the leading `figs` fit in [`FIGURES_INLINE_MAX`] inline.
fn inlined_figures(figs: &[super::plot::Figure]) -> usize {
    leading_within(figs.iter().map(|f| f.svg.len()), FIGURES_INLINE_MAX)
}

/// How many of the leading `sizes` sum to at most `max`.
fn leading_within(sizes: impl Iterator<Item = usize>, max: usize) -> usize {
    let mut used = 0;
    sizes
        .take_while(|n| {
            used += n;
            used <= max
        })
        .count()
}

/// How many of the leading `pics` fit in [`PICTURES_INLINE_MAX`] inline (base64 is 4/3 of the
/// PNG).
fn inlined_pictures(pics: &[super::snapshot::Picture]) -> usize {
    leading_within(
        pics.iter().map(|p| p.png.len().div_ceil(3) * 4),
        PICTURES_INLINE_MAX,
    )
}

/// The HTML report: figures inline as SVG up to [`FIGURES_INLINE_MAX`] and flow pictures as PNG
/// up to [`PICTURES_INLINE_MAX`], then linked; animations linked.
pub fn html(rep: &Report) -> String {
    let mut s = String::from("<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">\n<meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">\n");
    s += &format!(
        "<title>granstudy report: {}</title>\n",
        esc(&rep.study.name)
    );
    s += "<style>body{font-family:sans-serif;max-width:1450px;margin:1em auto;padding:0 1em;color:#222}\
table{border-collapse:collapse;margin:0.5em 0 1.2em;font-size:0.9em}td,th{border:1px solid #ccc;padding:3px 6px;vertical-align:top;overflow-wrap:anywhere}\
th{background:#f2f2f2}td.PASS,td.FAIL,td.NOT{white-space:nowrap}table.claims td.NOT{white-space:normal}td.PASS{background:#dff0d8}td.FAIL{background:#f2dede}td.NOT{background:#fcf8e3}\
table.claims{table-layout:fixed;width:100%;min-width:960px}\
.wide{max-width:100%;overflow-x:auto}details{margin:0.3em 0}summary{cursor:pointer}summary.PASS{color:#2b6a2b}summary.FAIL{color:#a02020}summary.NOT{color:#7a6a10}\
figure{margin:1em 0}figure svg,figure img{max-width:100%;height:auto}figcaption{font-size:0.9em;color:#444}pre{background:#f7f7f7;padding:0.6em;overflow:auto;white-space:pre-wrap}</style>\n</head><body>\n";
    for bl in blocks(rep) {
        html_block(&mut s, rep, bl);
    }
    s += "</body></html>\n";
    s
}

fn html_block(s: &mut String, rep: &Report, bl: Block) {
    match bl {
        Block::H(l, t) => *s += &format!("<h{l}>{}</h{l}>\n", esc(&t)),
        Block::P(t) => *s += &format!("<p>{}</p>\n", esc_text(&t)),
        Block::Pre(t) => *s += &format!("<pre>{}</pre>\n", esc(&t)),
        Block::Table(h, rows) => html_table(s, &h, &rows, None),
        Block::Claims(h, rows) => html_table(s, &h, &rows, Some(("claims", &CLAIMS_COLUMNS))),
        Block::Fig(name) => {
            let inline = inlined_figures(&rep.figs);
            if let Some((k, f)) = rep.figs.iter().enumerate().find(|(_, f)| f.name == name) {
                // Strip the XML prolog so the SVG can sit inline; past the budget, link its file.
                let body = if k < inline {
                    f.svg
                        .find("<svg")
                        .map_or(f.svg.as_str(), |k| &f.svg[k..])
                        .to_string()
                } else {
                    format!(
                        "<img alt=\"{}\" style=\"max-width:100%\" src=\"figures/{}.svg\"> (linked: the page inlines the first {MB} MB of figures)",
                        esc(&f.title),
                        f.name,
                        MB = FIGURES_INLINE_MAX / 1_000_000
                    )
                };
                *s += &format!(
                    "<figure id=\"{}\"><h3>{}</h3>{}<figcaption>{}</figcaption></figure>\n",
                    f.name,
                    esc(&f.title),
                    body,
                    esc_text(&f.caption)
                );
            }
        }
        Block::Picture(i) => {
            let p = &rep.pictures[i];
            let anim = p.animation.as_ref().map_or(String::new(), |a| {
                format!(
                    " <a href=\"figures/{}.png\">Animation</a> (APNG, not inlined).",
                    a.name
                )
            });
            // Linked pictures load with the page (no lazy loading): the browser test's check
            // at `load` then sees every image.
            let src = if i < inlined_pictures(&rep.pictures) {
                let b64 = super::snapshot::base64(&p.png);
                format!("data:image/png;base64,{b64}")
            } else {
                format!("figures/{}.png", p.name)
            };
            *s += &format!(
                "<figure id=\"{}\"><img alt=\"{}\" width=\"{}\" height=\"{}\" src=\"{src}\"><figcaption>{}{}</figcaption></figure>\n",
                p.name,
                esc(&p.title),
                p.width,
                p.height,
                esc_text(&p.caption),
                anim
            );
        }
        Block::Details(summary, class, inner) => {
            *s += &format!(
                "<details><summary{}>{}</summary>\n",
                class_of(&class),
                esc(&summary)
            );
            for b in inner {
                html_block(s, rep, b);
            }
            *s += "</details>\n";
        }
    }
}

#[cfg(test)]
mod tests {
    use super::super::synthetic::{synthetic_study, SynthOptions};
    use super::super::{claims, summary_json, write_report, Missing, MissingPoint, Report};
    use super::*;

    /// A study the engine stopped at every point: no runs, each point missing with its reason.
    fn all_stopped() -> StudyResults {
        let mut st = synthetic_study(&SynthOptions::paper_like());
        st.runs.clear();
        let stop = |index: usize, label: &str, e: &str| MissingPoint {
            index,
            label: label.into(),
            why: Missing::Stopped(e.into()),
        };
        st.missing = vec![
            stop(
                0,
                "theta_deg=22 H=10",
                "dt = 0.5 τ is above the stability limit",
            ),
            stop(
                1,
                "theta_deg=24 H=10",
                "overlap 0.3 σ beyond the safe limit",
            ),
        ];
        st
    }

    #[test]
    fn a_study_without_a_result_renders_every_stop_and_judges_no_claim() {
        let st = all_stopped();
        let rep = Report::build(&st).unwrap();
        assert!(rep.figs.is_empty() && rep.pictures.is_empty() && rep.an.invariants.is_empty());
        let md = markdown(&rep);
        let page = html(&rep);
        for text in [&md, &page] {
            assert!(text.contains("NO RESULT: no point of this study produced a result"));
            assert!(text.contains("re-running gives the same stops: change the spec"));
            assert!(text.contains("Points without a result"));
            for w in [
                "theta_deg=22 H=10",
                "dt = 0.5 τ is above the stability limit",
                "theta_deg=24 H=10",
                "overlap 0.3 σ beyond the safe limit",
            ] {
                assert!(text.contains(w), "`{w}` missing");
            }
            assert!(!text.contains("NaN") && !text.contains("Runs kept out"));
        }
        assert!(md.contains("| 1 | theta_deg=24 H=10 | the engine stopped it: overlap"));
        assert_eq!(rep.claims.len(), claims::claims(&[]).len());
        assert!(rep.claims.iter().all(
            |c| c.measured == claims::NOT_JUDGED && c.verdict == claims::Verdict::NotEvaluated
        ));
        let txt = claims::text_table(&rep.claims, 160, None);
        assert_eq!(
            txt.matches("not judged: no result").count(),
            rep.claims.len()
        );
        let js = summary_json::summary_json(&rep);
        assert_eq!(js["no_result"], true);
        assert_eq!(js["runs"].as_array().map(Vec::len), Some(0));
        assert_eq!(js["missing_points"][1]["point"], 1);
        assert_eq!(js["missing_points"][0]["coords"], "theta_deg=22 H=10");
        let dir = tempfile::tempdir().unwrap();
        write_report(&st, dir.path()).unwrap();
        for f in ["report.md", "report.html", "summary.json", "claims.txt"] {
            assert!(dir.path().join(f).is_file(), "{f}");
        }
        assert!(!dir.path().join("figures").exists(), "no empty figures/");
    }

    /// Flow pictures beyond the inline budget are linked (their files are written beside the
    /// page), so a study of many runs keeps a page of bounded size; the page says so.
    #[test]
    fn pictures_beyond_the_inline_budget_are_linked() {
        let st = synthetic_study(&SynthOptions::default());
        let mut rep = Report::build(&st).unwrap();
        let pic = |k: usize| super::super::snapshot::Picture {
            name: format!("flow_{k:012}"),
            title: format!("run {k}"),
            caption: String::new(),
            png: vec![7u8; 300_000],
            width: 480,
            height: 360,
            animation: None,
        };
        rep.pictures = (0..40).map(pic).collect();
        let n = inlined_pictures(&rep.pictures);
        // 300 kB of PNG is 400 kB of base64: 10 fit in 4 MB.
        assert_eq!(n, 10);
        let page = html(&rep);
        assert_eq!(page.matches("src=\"data:image/png;base64,").count(), 10);
        assert_eq!(page.matches("src=\"figures/flow_").count(), 30);
        assert!(page.contains("src=\"figures/flow_000000000039.png\""));
        assert!(page.contains("report.html holds the first 10 pictures; the other 30 are linked"));
        assert!(
            page.len() < PICTURES_INLINE_MAX + 2_000_000,
            "{} bytes",
            page.len()
        );
        rep.pictures.truncate(3);
        let page = html(&rep);
        assert!(!page.contains("src=\"figures/flow_") && !page.contains("holds the first"));
    }

    /// Figures past the inline budget are linked to their SVG files; the others stay inline.
    #[test]
    fn figures_beyond_the_inline_budget_are_linked() {
        let st = synthetic_study(&SynthOptions::default());
        let mut rep = Report::build(&st).unwrap();
        let n = rep.figs.len();
        assert!(n >= 3);
        assert_eq!(inlined_figures(&rep.figs), n, "small figures: all inline");
        let page = html(&rep);
        assert!(!page.contains(".svg\"> (linked"));
        let pad = format!("<!--{}-->", "x".repeat(FIGURES_INLINE_MAX / 2));
        for f in rep.figs.iter_mut().take(3) {
            f.svg.push_str(&pad);
        }
        assert_eq!(inlined_figures(&rep.figs), 1);
        let page = html(&rep);
        let last = &rep.figs[n - 1].name;
        assert!(
            page.contains(&format!("src=\"figures/{last}.svg\"> (linked")),
            "{last}"
        );
        assert_eq!(page.matches(".svg\"> (linked").count(), n - 1);
        assert!(page.len() < FIGURES_INLINE_MAX, "{} bytes", page.len());
    }

    /// Exponents in braces become superscripts in HTML, escaped first; an unclosed one stays.
    #[test]
    fn html_text_sets_braced_exponents_as_superscripts() {
        assert_eq!(
            esc_text("u ∝ H^{3/2} − (H − y)^{3/2} <b>"),
            "u ∝ H<sup>3/2</sup> − (H − y)<sup>3/2</sup> &lt;b&gt;"
        );
        assert_eq!(esc_text("a^{2 and b"), "a^{2 and b");
        assert_eq!(esc_text("T^½"), "T^½");
        // Nested exponents: before, the first "}" closed the outer one ("e<sup>x^{2</sup>}").
        assert_eq!(esc_text("e^{x^{2}} + 1"), "e<sup>x<sup>2</sup></sup> + 1");
        assert_eq!(
            esc_text("a^{b^{c} d}^{2}"),
            "a<sup>b<sup>c</sup> d</sup><sup>2</sup>"
        );
        assert_eq!(esc_text("a^{b^{c}"), "a^{b<sup>c</sup>");
    }

    /// `single` with every run repeated as replicas 0..n (keys made distinct).
    fn with_replicas(single: &StudyResults, n: usize) -> StudyResults {
        let mut st = single.clone();
        st.runs = single
            .runs
            .iter()
            .flat_map(|r| {
                (0..n).map(move |k| {
                    let mut q = r.clone();
                    q.key = format!("{}{k}", q.key);
                    q.coords
                        .push((super::super::replicas::REPLICA_COORD.into(), k.to_string()));
                    q
                })
            })
            .collect();
        st
    }

    /// The claims table names the errors it shows: "calibrated" only where replicas calibrate
    /// them (before, a study of single runs read "calibrated" too).
    #[test]
    fn the_claims_header_says_whether_replicas_calibrate_the_errors() {
        let single = synthetic_study(&SynthOptions::default());
        use super::super::replicas::error_kind;
        assert_eq!(
            error_kind(&single).as_deref(),
            Some("within-run errors, not calibrated by replicas")
        );
        let mut st = with_replicas(&single, 2);
        assert_eq!(
            error_kind(&st).as_deref(),
            Some("calibrated by 2 replicas per point")
        );
        st.runs.pop();
        let n = single.runs.len();
        assert_eq!(
            error_kind(&st),
            Some(format!(
                "calibrated by 2 replicas at {} of {n} points, within-run elsewhere",
                n - 1
            ))
        );
        let rep = Report::build(&st).unwrap();
        assert!(html(&rep).contains("granstudy (± 1σ, calibrated by 2 replicas at"));
        // Some points are calibrated: no caveat of uncalibrated errors; without replicas, it is
        // under the claims.
        assert!(!html(&rep).contains("not checked against independent replicas"));
        let one = Report::build(&single).unwrap();
        assert!(html(&one).contains("not checked against independent replicas"));
        let txt = claims::text_table(&rep.claims, 160, error_kind(&st).as_deref());
        assert!(
            txt.contains("granstudy (± 1σ, calibrated by 2 replicas at"),
            "{txt}"
        );
        // A point whose every run is excluded uses no error: it is not counted.
        let mut st = single.clone();
        st.runs[0].summary.crystallized = true;
        assert!(!super::super::data::RunView::new(&st.runs[0]).usable());
        assert_eq!(
            super::super::replicas::calibrated_points(&st.runs),
            (0, n - 1)
        );
        st.runs.clear();
        assert_eq!(error_kind(&st), None, "no result: no error is shown");
    }

    /// No run is steady and fluid: every check but the state checks is a diagnostic. In
    /// summary.json its `pass` is null (not false) and its rows are not judged, so a script
    /// counting `pass == false` counts real failures only (probe of session 17: 16 "failures"
    /// where report.md said 1).
    #[test]
    fn a_diagnostic_is_not_a_failure_in_summary_json() {
        let mut st = synthetic_study(&SynthOptions::default());
        for r in &mut st.runs {
            r.summary.crystallized = true;
        }
        let rep = Report::build(&st).unwrap();
        let js = summary_json::summary_json(&rep);
        let inv = js["invariants"].as_array().unwrap();
        let diag: Vec<&serde_json::Value> = inv
            .iter()
            .filter(|i| i["verdict"] == "DIAGNOSTIC")
            .collect();
        assert!(!diag.is_empty(), "{inv:?}");
        for i in &diag {
            assert!(i["pass"].is_null(), "{i}");
            for r in i["rows"].as_array().into_iter().flatten() {
                assert!(r["pass"].is_null(), "{r}");
            }
        }
        // The state check that fails is a real failure, with pass false.
        let fluid = inv
            .iter()
            .find(|i| i["name"] == "bulk_sheared_fluid")
            .unwrap();
        assert_eq!(fluid["verdict"], "FAIL");
        assert_eq!(fluid["pass"], false);
    }

    /// Every replica counts in the state checks and the list of excluded runs: with fewer than 2
    /// usable replicas a point's fits use one of them, but the others must not vanish (probe of
    /// session 15: "3 finished runs", yet "1 of 1 runs not steady").
    #[test]
    fn every_unusable_replica_is_counted_and_named() {
        let single = synthetic_study(&SynthOptions {
            unsteady: Some(0),
            ..Default::default()
        });
        let st = with_replicas(&single, 3);
        let rep = Report::build(&st).unwrap();
        let steady = rep
            .an
            .invariants
            .iter()
            .find(|i| i.name == "runs_steady")
            .unwrap();
        assert_eq!(steady.value, 3.0, "{}", steady.detail);
        assert_eq!(rep.an.excluded.len(), 3, "{:?}", rep.an.excluded);
        assert!((0..3).all(|k| rep
            .an
            .excluded
            .iter()
            .any(|(n, _)| n.contains(&format!("replica={k}")))));
        // The fits still see one run per point.
        assert_eq!(rep.fitted.runs.len(), single.runs.len());
    }

    /// The claims table alone sets its column widths, one per header cell, summing to the
    /// page's width: before, the browser gave a long margin column most of the width and set
    /// the claims in strips of two words (reports/flowrule).
    #[test]
    fn the_claims_table_sets_one_width_per_column() {
        let st = synthetic_study(&SynthOptions::default());
        let rep = Report::build(&st).unwrap();
        let page = html(&rep);
        assert_eq!(
            page.matches("<table class=\"claims\"><colgroup>").count(),
            1
        );
        let Block::Claims(head, _) = claims_table(&rep) else {
            panic!("the claims table is a Block::Claims")
        };
        assert_eq!(CLAIMS_COLUMNS.len(), head.len());
        assert_eq!(CLAIMS_COLUMNS.iter().sum::<u32>(), 100);
        let start = page.find("<table class=\"claims\">").unwrap();
        let table = &page[start..start + page[start..].find("</table>").unwrap()];
        assert_eq!(table.matches("<col style=").count(), head.len());
        assert_eq!(
            page.matches("<colgroup>").count(),
            1,
            "other tables keep the browser's widths"
        );
        // The Markdown is an ordinary table.
        assert!(markdown(&rep).contains("| claim (Mitarai & Nakanishi 2005) |"));
    }

    /// Each reason reads as the CLI and the tables print it, and only the engine's stops (of the
    /// point or of a point it continues from) count as repeated by a re-run.
    #[test]
    fn a_missing_point_names_its_reason_and_whether_a_rerun_repeats_it() {
        let m = |why| MissingPoint {
            index: 3,
            label: "theta_deg=22 H=50".into(),
            why,
        };
        let stopped = m(Missing::Stopped("x): y".into()));
        assert_eq!(
            stopped.to_string(),
            "point 3 (theta_deg=22 H=50): the engine stopped it: x): y"
        );
        assert!(stopped.stopped());
        let child = m(Missing::AncestorStopped {
            ancestor: 1,
            ancestor_label: "theta_deg=20 H=50".into(),
            error: "overlap".into(),
        });
        assert!(child.stopped());
        assert_eq!(
            child.reason(),
            "it continues from point 1 (theta_deg=20 H=50), which has no result: overlap"
        );
        let todo = m(Missing::NotComputed);
        assert!(!todo.stopped());
        assert_eq!(todo.to_string(), "point 3 (theta_deg=22 H=50)");
        assert_eq!(todo.reason(), "not computed");
        assert!(!m(Missing::Corrupt("sim cache entry ab is corrupt (z)".into())).stopped());
    }
}
