//! The study report: kinetic theory against measured profiles, the paper's invariants, figures.
//!
//! [`write_report`] writes into `out_dir`: `report.md`, a self-contained `report.html` (figures
//! inline as SVG, flow pictures as inline PNG), every figure as `figures/<name>.svg` and `.png`,
//! `summary.json` (study, claims, invariants, runs plus provenance; schema in docs/pipeline.md,
//! "Study outputs") and `claims.txt` (the claims table as plain text). Layout (docs/report.md):
//! analysis in [`invariants`] (by topic), [`convergence`] and [`claims`], computed once in
//! [`Report::build`]; drawing in [`plot`] (axes, ticks, SVG/PNG) with the figures in [`figures`],
//! [`conv_figures`] and [`snapshot`]; text in [`render`] and [`sections`]; numbers through
//! [`format`]. A failed invariant is a finding, returned, never an error.
use crate::measure::RunSummary;
use crate::study::stops::ChainStop;
use crate::table::Table;
use serde::{Deserialize, Serialize};
use std::path::Path;

pub mod animation;
pub mod claims;
pub mod conv_figures;
pub mod convergence;
pub mod data;
pub mod excluded;
pub mod figures;
pub mod findings;
pub mod flowrule;
pub mod format;
pub mod invariants;
pub mod labels;
pub mod models;
pub mod plot;
pub mod regime;
pub mod relaxation;
pub mod render;
pub mod replicas;
pub mod sections;
pub mod snapshot;
pub mod stats;
pub mod summary_json;
pub mod synthetic;
pub mod theory_params;
pub mod threshold;

/// Manifest `[report]` settings (thresholds of the invariant checks).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ReportSettings {
    /// Density plateau: allowed |Δν| between H/BC at fixed θ (or the combined uncertainty if larger).
    pub density_tol: f64,
    /// Heat-flux divergence: |∂_y q / (S γ̇)| allowed in the bulk.
    pub dq_ratio_max: f64,
    /// Momentum balance: |S/N − tan θ| / tan θ allowed in the bulk.
    pub stress_ratio_tol: f64,
    /// T ∝ γ̇²: relative change of T/γ̇² allowed across the bulk and between H/BC at fixed θ
    /// (the paper: "roughly constant"; 0.15 is about the scatter of its Fig. 1(c) inset).
    pub bagnold_tol: f64,
    /// N/T and S/(√T γ̇) against f1, f2: RMS relative deviation allowed ("collapse").
    pub collapse_tol: f64,
    /// S γ̇/T^{3/2} against f3: RMS relative deviation allowed ("agrees reasonably well").
    pub f3_tol: f64,
    /// Mean spin against −½ dv_x/dy in the bulk: RMS relative deviation allowed.
    pub spin_tol: f64,
    /// Bulk |ψ6| above which the bulk counts as ordered (a second check beside the measurement's
    /// own `crystallized` flag).
    pub psi6_max: f64,
    /// Bagnold velocity profile: RMS residual / velocity range allowed.
    pub bagnold_profile_tol: f64,
    /// Energy balance: |−∂_y q + S γ̇ − Γ|/(S γ̇) allowed in the bulk.
    pub energy_tol: f64,
}

impl Default for ReportSettings {
    fn default() -> Self {
        ReportSettings {
            density_tol: 0.005,
            dq_ratio_max: 0.1,
            stress_ratio_tol: 0.02,
            bagnold_tol: 0.15,
            collapse_tol: 0.1,
            f3_tol: 0.25,
            spin_tol: 0.1,
            psi6_max: crate::dem::order::CRYSTAL_PSI6,
            bagnold_profile_tol: 0.03,
            energy_tol: 0.05,
        }
    }
}

/// One finished run, as the report sees it.
#[derive(Debug, Clone)]
pub struct RunResult {
    pub key: String,
    pub theta_deg: f64,
    /// Nominal depth H [σ].
    pub depth: f64,
    /// "BC1" or "BC2".
    pub bc: String,
    /// Normal restitution e_p of the run's contact law (disk–disk pair).
    pub restitution: f64,
    pub mu: f64,
    /// The grid coordinates of this point: dotted parameter path → value (as text).
    pub coords: Vec<(String, String)>,
    /// Coordinates the labels leave out because they tell no two runs of the study apart
    /// ([`labels::mark_label_coords`]); empty: every coordinate is named.
    pub label_hidden: Vec<String>,
    /// The fully resolved RunSpec as canonical JSON.
    pub spec_json: String,
    /// Profile table (contract columns) and time series table of this run.
    pub profile: Table,
    pub series: Table,
    pub summary: RunSummary,
    /// Wall time of the simulation stage [s] and the particle-steps it took.
    pub wall_s: f64,
    pub particle_steps: f64,
    /// How an error-targeted averaging (`run.average = "auto"`) ended: the simulation entry's
    /// `info.averaging` (targets, reached errors, length, verdict); `None` for a fixed length.
    pub averaging: Option<serde_json::Value>,
    /// What the start's crystallisation watchdog saw and did: the simulation entry's
    /// `info.transient.watchdog` (restarts, discarded τ, events); `None` when not stored.
    pub watchdog: Option<serde_json::Value>,
    /// The last stored snapshot of the disks (None: the run stored none, or it was not loaded).
    pub snapshot: Option<snapshot::Snapshot>,
    /// Up to [`animation::FRAMES`] stored snapshots evenly spaced over the run, for its short
    /// animation (empty: none stored or not loaded).
    pub frames: Vec<snapshot::Snapshot>,
}

/// One paragraph on the runs averaged to error targets: each run's verdict ("met: …" or "cap
/// reached: <quantity> reached ± x > target y at cap z τ") and its averaging length; `None` when
/// no run of the study averaged to targets.
pub fn targets_note(study: &StudyResults) -> Option<String> {
    let lines: Vec<String> = study
        .runs
        .iter()
        .filter_map(|r| {
            let a = r.averaging.as_ref()?;
            let length = a.get("length").and_then(|v| v.as_f64()).unwrap_or(f64::NAN);
            let verdict = a.get("verdict").and_then(|v| v.as_str()).unwrap_or("?");
            let met = a.get("met").and_then(|v| v.as_bool()).unwrap_or(false);
            Some(format!(
                "`{}` ({}): {}{verdict} ({length:.0} τ averaged)",
                r.key.chars().take(12).collect::<String>(),
                r.coords
                    .iter()
                    .map(|(k, v)| format!("{}={v}", k.rsplit('.').next().unwrap_or(k)))
                    .collect::<Vec<_>>()
                    .join(" "),
                if met { "" } else { "TARGET NOT MET, " }
            ))
        })
        .collect();
    (!lines.is_empty()).then(|| {
        format!(
            "Error-targeted averaging (`run.average = \"auto\"`; summary.json `runs[].averaging`): {}.",
            lines.join("; ")
        )
    })
}

/// A point of the plan without a result, and why ([`StudyResults::missing`]): the pipeline
/// decides the reason once, and the report, the tables' metadata and the CLI read it (before,
/// each parsed a line of text, and a continuation whose parent the engine stopped counted as
/// "not computed").
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct MissingPoint {
    /// Index in the plan.
    pub index: usize,
    /// Its coordinates (`Point::label`).
    pub label: String,
    pub why: Missing,
}

/// Why a point has no result.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Missing {
    /// Not computed yet: a later `granstudy run` computes it.
    NotComputed,
    /// The engine stopped it (its `<key>.failed.json`): a result of its spec, so re-running
    /// repeats the stop.
    Stopped(String),
    /// It continues (directly or through other continuations) from point `ancestor`, which has
    /// no result and never will (`error`: the engine stopped it, or it was refused its parent's
    /// end state): it has no state to start from, and re-running repeats that.
    AncestorStopped {
        ancestor: usize,
        ancestor_label: String,
        error: String,
    },
    /// Its measurement (the profile stage) failed on its own input (recorded): a re-run repeats it.
    ProfileFailed(String),
    /// It continues from point `parent`, computed, whose end state it may not continue from
    /// (crystallised, at rest, a plug, accelerating): the runner refuses it on every run.
    Refused {
        parent: usize,
        parent_label: String,
        reason: String,
    },
    /// A cache entry of it is corrupt (the next `granstudy run` recomputes it).
    Corrupt(String),
}

impl MissingPoint {
    /// Whether re-running repeats it: the engine stopped it or a point it continues from, its
    /// measurement failed, or its parent's end state cannot be continued.
    pub fn stopped(&self) -> bool {
        !matches!(self.why, Missing::NotComputed | Missing::Corrupt(_))
    }
    /// The reason in words ("not computed" when nothing is known).
    pub fn reason(&self) -> String {
        match &self.why {
            Missing::NotComputed => "not computed".into(),
            Missing::Stopped(e) => format!("the engine stopped it: {e}"),
            Missing::AncestorStopped {
                ancestor,
                ancestor_label,
                error,
            } => ChainStop::Ancestor {
                ancestor: *ancestor,
                error: error.clone(),
            }
            .text(ancestor_label),
            Missing::ProfileFailed(e) => format!("its measurement (profile stage) failed: {e}"),
            Missing::Refused {
                parent,
                parent_label,
                reason,
            } => ChainStop::Refused {
                parent: *parent,
                reason: reason.clone(),
            }
            .text(parent_label),
            Missing::Corrupt(m) => m.clone(),
        }
    }
}

/// `point <i> (<label>)`, then `: <reason>` unless it is merely not computed.
impl std::fmt::Display for MissingPoint {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "point {} ({})", self.index, self.label)?;
        if self.why != Missing::NotComputed {
            write!(f, ": {}", self.reason())?;
        }
        Ok(())
    }
}

/// The points joined for a one-line message.
pub fn join_missing(m: &[MissingPoint], sep: &str) -> String {
    m.iter()
        .map(ToString::to_string)
        .collect::<Vec<_>>()
        .join(sep)
}

/// A whole study, ready to report.
#[derive(Debug, Clone)]
pub struct StudyResults {
    pub name: String,
    pub description: String,
    pub manifest_text: String,
    pub settings: ReportSettings,
    pub runs: Vec<RunResult>,
    /// Points of the plan that have no result (named in the report).
    pub missing: Vec<MissingPoint>,
}

/// One invariant check (summary.json `invariants[]`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Invariant {
    pub name: String,
    pub value: f64,
    pub uncertainty: f64,
    pub threshold: f64,
    pub pass: bool,
    pub detail: String,
    /// The check per run (or per pair of runs, per θ), ordered by θ, H, BC: what the report's
    /// detail tables show.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub rows: Vec<CheckRow>,
}

/// One line of an invariant's detail table: a run (or a pair of runs, or a θ) with its value,
/// 1σ error, the allowed bound and whether it holds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CheckRow {
    /// The run's label (its varying grid coordinates), or "A vs B" for a pair.
    pub run: String,
    #[serde(with = "nan_as_null")]
    pub value: f64,
    #[serde(with = "nan_as_null")]
    pub error: f64,
    /// The bound the value is held to, as text ("≤ 0.005", "< 0 at 2σ", "0.571 ± 0.05").
    pub allowed: String,
    /// None: shown, not judged.
    pub pass: Option<bool>,
    /// Sort key: θ, H, then the rest of the label.
    #[serde(skip)]
    pub order: (f64, f64, String),
}

/// NaN written as null and read back as NaN (JSON has no NaN).
mod nan_as_null {
    use serde::{Deserialize, Deserializer, Serializer};
    pub fn serialize<S: Serializer>(x: &f64, s: S) -> Result<S::Ok, S::Error> {
        if x.is_finite() {
            s.serialize_f64(*x)
        } else {
            s.serialize_none()
        }
    }
    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
        Ok(Option::<f64>::deserialize(d)?.unwrap_or(f64::NAN))
    }
}

/// Report errors (I/O, figure drawing).
#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    #[error("writing {path}: {source}")]
    Io {
        path: String,
        source: std::io::Error,
    },
    #[error("drawing {figure}: {msg}")]
    Figure { figure: String, msg: String },
}

/// Everything the outputs are rendered from, computed once per report.
pub struct Report<'a> {
    /// The study as run (every replica): the Runs table, the calibration, summary.json.
    pub study: &'a StudyResults,
    /// One run per point (replicas merged, calibrated errors): the fits and the figures.
    pub fitted: StudyResults,
    pub an: invariants::Analysis,
    pub theory: theory_params::TheoryParams,
    /// The speed-against-error analysis, when the grid sweeps a numerical setting.
    pub conv: Option<convergence::Convergence>,
    pub claims: Vec<claims::Claim>,
    pub figs: Vec<plot::Figure>,
    /// Per-run pictures of the disks (fitted runs with a stored snapshot).
    pub pictures: Vec<snapshot::Picture>,
}

/// Figures added by other report modules (drawn after the paper's and the convergence figures).
pub type FigureHook = fn(&Report) -> Result<Vec<plot::Figure>, ReportError>;
/// Sections added by other report modules, rendered after the built-in detail sections; a
/// section may show figures of a [`FigureHook`] by name (`render::Block::Fig`).
pub type SectionHook = fn(&Report) -> Vec<render::Block>;
pub const EXTRA_FIGURES: &[FigureHook] = &[models_figures, timeseries_figure];

/// The time series of every run (every replica: each has its own record).
fn timeseries_figure(rep: &Report) -> Result<Vec<plot::Figure>, ReportError> {
    Ok(figures::timeseries::figure(rep.study)?
        .into_iter()
        .collect())
}

/// The corrected-theory figures (one run per point) and the flow-rule ones (every replica).
fn models_figures(rep: &Report) -> Result<Vec<plot::Figure>, ReportError> {
    models::extra_figures(&rep.fitted, rep.study)
}
pub const EXTRA_SECTIONS: &[SectionHook] = &[];

impl StudyResults {
    /// No point has a result (e.g. the engine stopped every one): the report then analyses and
    /// draws nothing, judges no claim, and lists the points with their reasons instead.
    pub fn no_result(&self) -> bool {
        self.runs.is_empty()
    }
}

impl<'a> Report<'a> {
    /// Analyse a study (invariants, convergence, claims) and draw its figures and pictures.
    pub fn build(study: &'a StudyResults) -> Result<Report<'a>, ReportError> {
        // The fits and figures see one run per point (replicas merged, calibrated errors); the Runs
        // table, the calibration and summary.json list every replica.
        let fitted = replicas::aggregate(study);
        let theory = theory_params::TheoryParams::of(&fitted);
        if study.no_result() {
            // Checks of nothing would only be "not evaluated" noise, and figures empty axes.
            return Ok(Report {
                study,
                fitted,
                an: invariants::Analysis::default(),
                theory,
                conv: None,
                claims: claims::not_judged(),
                figs: Vec::new(),
                pictures: Vec::new(),
            });
        }
        let an = invariants::analyse_runs(&fitted, study);
        let conv = convergence::analyse(study);
        let claims = claims::claims(&an.invariants);
        let mut rep = Report {
            study,
            fitted,
            an,
            theory,
            conv,
            claims,
            figs: Vec::new(),
            pictures: Vec::new(),
        };
        let mut figs = figures::draw_all(&rep.fitted, &rep.an, &rep.theory)?;
        if let Some(c) = &rep.conv {
            figs.extend(conv_figures::figures(c)?);
        }
        rep.figs = figs;
        for hook in EXTRA_FIGURES {
            let more = hook(&rep)?;
            rep.figs.extend(more);
        }
        rep.pictures = snapshot::pictures(&rep.fitted)?;
        Ok(rep)
    }
}

/// Write report.md, report.html, figures (SVG + PNG), the flow pictures (PNG), summary.json and
/// claims.txt into `out_dir`; returns the invariants (a failed invariant is a finding, not an
/// error).
pub fn write_report(study: &StudyResults, out_dir: &Path) -> Result<Vec<Invariant>, ReportError> {
    let rep = Report::build(study)?;
    let fig_dir = out_dir.join("figures");
    // No empty `figures/` beside a report without figures (a study without a result).
    if !(rep.figs.is_empty() && rep.pictures.is_empty()) {
        std::fs::create_dir_all(&fig_dir).map_err(|e| io_err(&fig_dir, e))?;
    }
    for f in &rep.figs {
        let svg = fig_dir.join(format!("{}.svg", f.name));
        std::fs::write(&svg, &f.svg).map_err(|e| io_err(&svg, e))?;
        let png = fig_dir.join(format!("{}.png", f.name));
        plot::write_png(f, &png)?;
    }
    for p in &rep.pictures {
        let path = fig_dir.join(format!("{}.png", p.name));
        std::fs::write(&path, &p.png).map_err(|e| io_err(&path, e))?;
        if let Some(a) = &p.animation {
            let path = fig_dir.join(format!("{}.png", a.name));
            std::fs::write(&path, &a.apng).map_err(|e| io_err(&path, e))?;
        }
    }
    let md = out_dir.join("report.md");
    std::fs::write(&md, render::markdown(&rep)).map_err(|e| io_err(&md, e))?;
    let html = out_dir.join("report.html");
    std::fs::write(&html, render::html(&rep)).map_err(|e| io_err(&html, e))?;
    let js = out_dir.join("summary.json");
    let text = serde_json::to_string_pretty(&summary_json::summary_json(&rep)).map_err(|e| {
        ReportError::Io {
            path: js.display().to_string(),
            source: e.into(),
        }
    })?;
    std::fs::write(&js, text + "\n").map_err(|e| io_err(&js, e))?;
    let txt = out_dir.join("claims.txt");
    std::fs::write(
        &txt,
        // The file holds every cell whole; the terminal copy (`run`, `report`) is cut to 160.
        claims::text_table(
            &rep.claims,
            usize::MAX,
            replicas::error_kind(rep.study).as_deref(),
        ),
    )
    .map_err(|e| io_err(&txt, e))?;
    Ok(rep.an.invariants)
}

/// Compute the invariants only (no files), e.g. for `--strict` checks or tests.
pub fn compute_invariants(study: &StudyResults) -> Vec<Invariant> {
    invariants::analyse_runs(&replicas::aggregate(study), study).invariants
}

fn io_err(path: &Path, source: std::io::Error) -> ReportError {
    ReportError::Io {
        path: path.display().to_string(),
        source,
    }
}
