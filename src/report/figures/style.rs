//! How runs look in the paper's figures: colour, marker and legend text per run, and when the
//! run entries go to one strip under the panels ([`super::super::plot::strip`]).
use super::super::data::RunView;
use super::super::invariants::FitSet;
use super::super::plot::{FigSpec, LegendEntry, Panel, Shape, PALETTE};
use super::super::{RunResult, StudyResults};
use plotters::style::RGBColor;

/// Colour per θ and other named grid coordinate (start, k_n, dt, …: every coordinate of the run's
/// label except H, BC and the replica), marker per (H, BC), so that runs are told apart
/// consistently in all figures, also in a study whose θ is fixed.
pub(super) struct Styler {
    colours: Vec<String>,
    shapes: Vec<(i64, String)>,
    /// Every run has the same θ, H and BC (a sweep of one point): legends leave them out.
    one_point: bool,
    /// For a sweep of one point: each named coordinate's most frequent value, where one value is
    /// more frequent than every other, decided per coordinate (the sweep's base setting; a
    /// coordinate without one is always named).
    pub(super) base: Vec<(String, String)>,
    /// Every run legend of the study, and whether there are so many that figures list them once,
    /// in a strip under the panels ([`STRIP_MIN_RUNS`]).
    run_labels: Vec<String>,
    pub(super) strip: bool,
}

/// From this many distinct run entries on, a figure's run legend is one strip under its panels
/// instead of one legend per panel: 14 entries covered half of the convergence study's panels,
/// and 6 (the transient study's 4 runs and a few curves) still leave the data visible.
pub const STRIP_MIN_RUNS: usize = 7;

/// The part of a run's identity its colour shows: θ and the named coordinates beyond θ, H, BC.
fn colour_key(r: &RunResult) -> String {
    let mut k = format!("{}", (r.theta_deg * 1e6).round() as i64);
    // Replicas of one point share its colour: they should lie on each other.
    for (p, v) in RunView::new(r).setting_coords() {
        k += &format!("|{p}={v}");
    }
    k
}

/// Each named coordinate's strictly most frequent value among `views` (none where two values tie).
fn base_values(views: &[RunView]) -> Vec<(String, String)> {
    let mut counts: Vec<(String, Vec<(String, usize)>)> = Vec::new();
    for v in views {
        for (p, part) in v.named_coords() {
            let k = match counts.iter().position(|(q, _)| q == p) {
                Some(k) => k,
                None => {
                    counts.push((p.to_string(), Vec::new()));
                    counts.len() - 1
                }
            };
            let vals = &mut counts[k].1;
            match vals.iter_mut().find(|(x, _)| *x == part) {
                Some(e) => e.1 += 1,
                None => vals.push((part, 1)),
            }
        }
    }
    counts
        .into_iter()
        .filter_map(|(p, mut vals)| {
            vals.sort_by_key(|v| std::cmp::Reverse(v.1));
            let top = vals.first()?;
            let strict = vals.get(1).is_none_or(|second| second.1 < top.1);
            (strict && vals.len() > 1).then(|| (p, top.0.clone()))
        })
        .collect()
}

impl Styler {
    pub(super) fn new(study: &StudyResults) -> Self {
        // First-seen order (the runs come in grid order), so that colours follow the sweep.
        let mut colours: Vec<String> = Vec::new();
        for r in &study.runs {
            let k = colour_key(r);
            if !colours.contains(&k) {
                colours.push(k);
            }
        }
        let mut shapes: Vec<(i64, String)> = study
            .runs
            .iter()
            .map(|r| ((r.depth * 1e6).round() as i64, r.bc.clone()))
            .collect();
        shapes.sort();
        shapes.dedup();
        let one_point = study.runs.windows(2).all(|w| {
            (w[0].theta_deg, w[0].depth, &w[0].bc) == (w[1].theta_deg, w[1].depth, &w[1].bc)
        });
        let views: Vec<RunView> = study.runs.iter().map(RunView::new).collect();
        let base = if one_point {
            base_values(&views)
        } else {
            Vec::new()
        };
        let mut st = Styler {
            colours,
            shapes,
            one_point,
            base,
            run_labels: Vec::new(),
            strip: false,
        };
        for v in &views {
            let l = st.legend(v);
            if !st.run_labels.contains(&l) {
                st.run_labels.push(l);
            }
        }
        st.strip = st.run_labels.len() >= STRIP_MIN_RUNS;
        st
    }
    /// A run's legend entry: its label, without θ, H and BC when no run differs in them. In such
    /// a sweep of one point, a run is named by the coordinates in which it differs from the
    /// sweep's base ("kn=20000 dt=3.165e-4", "L=100"); the base run itself by all of them,
    /// marked "base:". So a long legend names only what tells the runs apart.
    pub(super) fn legend(&self, v: &RunView) -> String {
        let full = v.label();
        if !self.one_point {
            return full;
        }
        let named = v.named_coords();
        if named.is_empty() {
            return full;
        }
        let differs: Vec<&str> = named
            .iter()
            .filter(|(p, part)| !self.base.iter().any(|(q, b)| q == p && b == part))
            .map(|(_, part)| part.as_str())
            .collect();
        let all: Vec<&str> = named.iter().map(|(_, part)| part.as_str()).collect();
        if differs.is_empty() {
            format!("base: {}", all.join(" "))
        } else {
            differs.join(" ")
        }
    }
    /// [`Self::legend`], marked "(excluded)" for a run the fits leave out (crystallised,
    /// unsteady, accelerating), and "(diagnostic)" for a run they use only because no run is
    /// steady and fluid, so that every figure drawing it says so.
    pub(super) fn legend_marked(&self, v: &RunView, fits: &FitSet) -> String {
        let lab = self.legend(v);
        if !fits.contains(v) {
            format!("{lab} (excluded)")
        } else if fits.diagnostic {
            format!("{lab} (diagnostic)")
        } else {
            lab
        }
    }
    pub(super) fn color(&self, v: &RunView) -> RGBColor {
        let k = colour_key(v.run);
        let i = self.colours.iter().position(|c| *c == k).unwrap_or(0);
        PALETTE[i % PALETTE.len()]
    }
    pub(super) fn shape(&self, v: &RunView) -> Shape {
        let k = ((v.run.depth * 1e6).round() as i64, v.run.bc.clone());
        match self.shapes.iter().position(|s| *s == k).unwrap_or(0) % 4 {
            0 => Shape::Circle,
            1 => Shape::Triangle,
            2 => Shape::Square,
            _ => Shape::Diamond,
        }
    }
    /// The run legend this series label belongs to: the longest run legend it equals or starts
    /// with (followed by a space: "… (excluded)").
    pub(super) fn run_of(&self, label: &str) -> Option<&str> {
        self.run_labels
            .iter()
            .filter(|l| {
                label == l.as_str()
                    || label
                        .strip_prefix(l.as_str())
                        .is_some_and(|rest| rest.starts_with(' '))
            })
            .max_by_key(|l| l.len())
            .map(|l| l.as_str())
    }
    /// Legend entries a panel keeps for itself when run entries go to the strip.
    pub(super) fn panel_entries(&self, p: &Panel) -> usize {
        p.series
            .iter()
            .filter(|s| {
                let to_strip = self.strip && self.run_of(&s.label).is_some();
                !s.label.is_empty() && !to_strip
            })
            .count()
    }
    /// In strip mode: move every run entry of the figure's panels into one strip under them,
    /// once per run (legend text and colour: two runs whose labels print alike keep both
    /// colours), with the text and mark of its first appearance that has a point to draw.
    pub(super) fn to_strip(&self, mut spec: FigSpec) -> FigSpec {
        if !self.strip {
            return spec;
        }
        let mut seen: Vec<(String, RGBColor)> = Vec::new();
        for p in &mut spec.panels {
            for s in &mut p.series {
                let Some(run) = self.run_of(&s.label) else {
                    continue;
                };
                let drawn = s.pts.iter().any(|q| q.0.is_finite() && q.1.is_finite());
                if drawn && !seen.iter().any(|(r, c)| r == run && *c == s.color) {
                    seen.push((run.to_string(), s.color));
                    spec.legend.push(LegendEntry {
                        label: s.label.clone(),
                        color: s.color,
                        kind: s.kind,
                    });
                }
                s.label.clear();
            }
        }
        spec
    }
}
