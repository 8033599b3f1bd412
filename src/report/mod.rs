//! The study report: kinetic theory against measured profiles, the paper's invariants, figures.
//! SKELETON: the input types are the contract between the pipeline and the report.
use crate::measure::RunSummary;
use crate::table::Table;
use serde::{Deserialize, Serialize};
use std::path::Path;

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
}

impl Default for ReportSettings {
    fn default() -> Self {
        ReportSettings {
            density_tol: 0.005,
            dq_ratio_max: 0.1,
            stress_ratio_tol: 0.02,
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
    /// The fully resolved RunSpec as canonical JSON.
    pub spec_json: String,
    /// Profile table (contract columns) and time series table of this run.
    pub profile: Table,
    pub series: Table,
    pub summary: RunSummary,
    /// Wall time of the simulation stage [s] and the particle-steps it took.
    pub wall_s: f64,
    pub particle_steps: f64,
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
    pub missing: Vec<String>,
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

/// Write report.md, report.html, figures (SVG + PNG) and summary.json into `out_dir`; returns
/// the invariants (a failed invariant is a finding, not an error).
pub fn write_report(study: &StudyResults, out_dir: &Path) -> Result<Vec<Invariant>, ReportError> {
    let _ = (study, out_dir);
    todo!("report owner")
}
