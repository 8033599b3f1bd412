//! Running a study: compute the missing cache entries of the selected points (a dedicated rayon
//! pool, one single-threaded simulation per worker), nothing else. The study outputs and the report
//! are written afterwards from the cache, by `pipeline`. Files:
//! - [`entry`]: one cache entry's transaction (look up, lock, compute, commit) and failure records;
//! - [`sim_stage`]: the simulation stage (checkpoint resume, extension of a cached run, the start
//!   from a parent's end state) and its files;
//! - [`profile_stage`]: the profile stage;
//! - [`schedule`]: the selection, the queue (longest first, in waves of parents), the per-point
//!   status records of `--point` tasks.
//!
//! Layers and file map: docs/architecture.md.
mod entry;
mod profile_stage;
mod schedule;
mod sim_stage;

pub use profile_stage::read_series;
pub use schedule::{compute_study, selection};

use crate::cache;
use crate::measure;
use crate::store;
use std::path::PathBuf;

/// Errors of the pipeline, each naming the point or file.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    #[error(transparent)]
    Cache(#[from] cache::CacheError),
    #[error(transparent)]
    Store(#[from] store::StoreError),
    #[error("{point}: simulation failed: {source}")]
    Sim {
        point: String,
        source: crate::dem::DemError,
    },
    /// The engine stopped a running simulation (overlap beyond the limit, a non-finite value, a
    /// disk through the base): a deterministic outcome of this spec and code, recorded in the cache
    /// (`Cache::failure_path`) and reported, not retried.
    #[error("{point}: the engine stopped the simulation: {message}")]
    EngineStopped { point: String, message: String },
    /// A stage failed on its own (valid) input: deterministic for this spec and code, so
    /// recorded in the cache like an engine stop and reported, not retried.
    #[error("{point}: {message}")]
    Recorded { point: String, message: String },
    #[error("{point}: measurement failed: {source}")]
    Measure {
        point: String,
        source: measure::MeasureError,
    },
    #[error("{0}")]
    Data(String),
    /// `unreached`: points the workers had not come to (cached ones among them stay cached;
    /// counting them as unfinished read "7 of 30 finished" of a study with 13 cached).
    #[error("interrupted: {done} of {total} points finished in this run, {unreached} not reached (those already cached stay cached: `granstudy plan` shows every point); a running simulation keeps its checkpoint; no partial cache entry was kept")]
    Interrupted {
        done: usize,
        total: usize,
        unreached: usize,
    },
    #[error("{n} point(s) failed; first: {first}")]
    Failed { n: usize, first: String },
    #[error("report: {0}")]
    Report(String),
    #[error("missing results for {n} point(s): {list}")]
    Missing { n: usize, list: String },
    #[error("{0}")]
    Usage(String),
    /// A continuing point whose parent cannot be continued from (failed, on the wrong branch…).
    #[error(transparent)]
    Continuation(#[from] super::continuation::Refused),
}

/// Options of `granstudy run`.
#[derive(Debug, Clone)]
pub struct RunOptions {
    pub cache_dir: PathBuf,
    /// Where `pipeline::run_study` writes the outputs (checked before computing).
    pub reports_dir: PathBuf,
    pub jobs: usize,
    pub only: Option<String>,
    pub point: Option<usize>,
    /// Run the report stage after computing (false: Parquet outputs only).
    pub report: bool,
    /// Plain log lines even on a terminal.
    pub plain: bool,
    pub quiet: bool,
    /// Engine threads per simulation (`run --threads`, 1 to `dem::MAX_THREADS`); in no key:
    /// every count gives the same bits.
    pub threads: usize,
}

/// What a run did.
#[derive(Debug, Clone, Default)]
pub struct RunOutcome {
    pub points: usize,
    pub sim_computed: usize,
    pub profile_computed: usize,
    pub reused: usize,
    /// Points finished (computed or reused), for the count of an interruption after computing.
    pub done: usize,
    /// Points the engine stopped (this run or recorded earlier), with the reason.
    pub failed: Vec<String>,
}
