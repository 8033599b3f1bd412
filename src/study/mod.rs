//! Studies: manifest → plan (grid of fully resolved RunSpecs) → simulate → profile, each stage's
//! result a cache entry. The study outputs and the report are written from the cache by
//! `pipeline`. File map and layer rules: docs/architecture.md.
pub mod averaging;
pub mod checkpoint;
pub mod continuation;
pub mod cost;
pub mod gc;
pub mod keys;
pub mod manifest;
pub mod plan;
pub mod plan_summary;
pub mod progress;
pub mod runner;
pub mod simulate;
pub mod slurm;
pub mod status;
pub mod stops;
pub mod tables;
pub mod targets;

pub use manifest::{Manifest, ManifestError};
pub use plan::{canonical_json, Coord, Plan, Point, RunSpec};
pub use runner::{compute_study, RunError, RunOptions, RunOutcome};
pub use status::{plan_status, PointStatus, Status};
