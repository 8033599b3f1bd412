//! One cache entry's transaction: look it up, take its lock (or skip or wait for another
//! process), compute it into a temporary directory and commit it with its `meta.json`; and the
//! failure records (`<key>.failed.json`) of stages that fail deterministically.
use super::RunError;
use crate::cache::{self, Cache, Lookup, Meta, Stage};
use crate::study::checkpoint;
use crate::study::plan::{Point, RunSpec};
use crate::study::progress::Reporter;
use crate::study::tables;
use crate::table::Table;
use std::collections::BTreeMap;
use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};

pub(super) const VERSION: &str = env!("CARGO_PKG_VERSION");

fn spec_value(spec: &RunSpec) -> serde_json::Value {
    serde_json::from_str(&spec.json()).unwrap_or(serde_json::Value::Null)
}

/// Record an engine stop in the cache (`<key>.failed.json`), so that a later run reports it
/// instead of repeating a deterministic, doomed simulation. `outcome` is the stop's physical name
/// where the simulation stage gave one.
pub(super) fn record_engine_stop(
    ctx: &Ctx<'_>,
    key: &str,
    label: &str,
    spec: &RunSpec,
    message: &str,
    outcome: Option<serde_json::Value>,
    wall_s: f64,
) {
    let mut rec = serde_json::json!({
        "key": key,
        "point": label,
        "error": message,
        "granstudy_version": VERSION,
        "fingerprint": crate::study::keys::sim_fingerprint(spec),
        "host": cache::host_name(),
        "wall_s": wall_s,
        "created_unix": cache::now_unix(),
        "spec": spec_value(spec),
    });
    if let Some(o) = outcome {
        rec["outcome"] = o;
    }
    if let Err(w) = ctx.cache.record_failure(Stage::Sim, key, &rec) {
        ctx.rep
            .log(&format!("{label}: could not record the failure: {w}"));
    }
}

fn base_meta(
    stage: Stage,
    key: &str,
    spec: &RunSpec,
    fingerprint: String,
    wall_s: f64,
    info: serde_json::Value,
    threads: usize,
) -> Meta {
    Meta {
        stage,
        key: key.into(),
        spec: spec_value(spec),
        granstudy_version: VERSION.into(),
        fingerprint,
        host: cache::host_name(),
        wall_s,
        threads,
        created_unix: cache::now_unix(),
        files: BTreeMap::new(),
        info,
        code: Some(cache::fingerprint::record(match stage {
            Stage::Sim => crate::study::keys::sim_code_set(spec),
            Stage::Profile => cache::PROFILE_CODE_SET,
        })),
    }
}

pub(super) fn file_meta(t: &mut Table, spec: &RunSpec, key: &str, stage: &str) {
    t.metadata
        .insert("granstudy_version".into(), VERSION.into());
    t.metadata.insert("key".into(), key.into());
    t.metadata.insert("stage".into(), stage.into());
    t.metadata.insert("spec".into(), spec.json());
    t.metadata.insert("units".into(), tables::units_json(t));
}

/// What a stage computation returns: wall time, stage facts for meta.json, fingerprint used.
pub(super) type Computed = (f64, serde_json::Value, String);

pub(super) enum Got {
    Reused,
    Computed,
    Busy,
}

pub(super) struct Ctx<'a> {
    pub(super) cache: &'a Cache,
    pub(super) rep: &'a Reporter,
    pub(super) stop: &'a AtomicBool,
    /// Engine threads per simulation (`RunOptions::threads`).
    pub(super) threads: usize,
    /// The plan's points (a continuing point's parent is one of them).
    pub(super) points: &'a [Point],
    /// Periodic checkpoint interval ([`super::sim_stage::checkpoint_every`]; `None`: only on a
    /// stop signal).
    pub(super) checkpoint_every: Option<std::time::Duration>,
}

impl Ctx<'_> {
    /// Look up or compute a stage entry. `blocking`: wait for another process's lock.
    pub(super) fn get(
        &self,
        stage: Stage,
        key: &str,
        label: &str,
        blocking: bool,
        compute: &dyn Fn(&Path) -> Result<Computed, RunError>,
        spec: &RunSpec,
    ) -> Result<Got, RunError> {
        match self.cache.lookup(stage, key) {
            Lookup::Complete(_) => {
                if stage == Stage::Sim {
                    // Left by a run killed between its commit and the checkpoint's removal. Nobody
                    // writes a checkpoint of a complete entry, so it goes without the lock.
                    checkpoint::remove(&checkpoint::path(self.cache, key));
                }
                return Ok(Got::Reused);
            }
            Lookup::Corrupt(msg) => self.rep.log(&format!(
                "{label}: {} cache entry {key} is corrupt ({msg}): recomputing",
                stage.dir()
            )),
            Lookup::Missing => {}
        }
        let lock = if blocking {
            match self.cache.try_lock(stage, key)? {
                Some(l) => l,
                None => {
                    self.rep.log(&format!(
                        "{label}: waiting for another process computing {} entry {}",
                        stage.dir(),
                        &key[..12]
                    ));
                    match self.cache.lock_or_stop(stage, key, self.stop)? {
                        Some(l) => l,
                        None => {
                            return Err(RunError::Interrupted {
                                done: 0,
                                total: 0,
                                unreached: 0,
                            })
                        }
                    }
                }
            }
        } else {
            match self.cache.try_lock(stage, key)? {
                Some(l) => l,
                None => return Ok(Got::Busy),
            }
        };
        // Under the lock: another process may have finished it meanwhile.
        match self.cache.lookup(stage, key) {
            Lookup::Complete(_) => {
                if stage == Stage::Sim {
                    // Left by a run killed between its commit and the removal below.
                    checkpoint::remove(&checkpoint::path(self.cache, key));
                }
                return Ok(Got::Reused);
            }
            Lookup::Corrupt(_) => self.cache.remove(&lock)?,
            Lookup::Missing => {}
        }
        if self.stop.load(Ordering::SeqCst) {
            return Err(RunError::Interrupted {
                done: 0,
                total: 0,
                unreached: 0,
            });
        }
        let tmp = self.cache.begin(&lock)?;
        let (wall, info, fp) = compute(tmp.path())?;
        self.cache.commit(tmp, {
            // The engine's thread count for a simulation; the profile stage uses one.
            let threads = if stage == Stage::Sim { self.threads } else { 1 };
            base_meta(stage, key, spec, fp, wall, info, threads)
        })?;
        if stage == Stage::Sim {
            // Only now: a kill before the commit resumes from the checkpoint.
            checkpoint::remove(&checkpoint::path(self.cache, key));
        }
        Ok(Got::Computed)
    }
}

/// Record a stage that failed on its own input (`<key>.failed.json`) and return the error.
pub(super) fn record(
    cache: &Cache,
    stage: Stage,
    key: &str,
    point: &Point,
    message: String,
    wall_s: f64,
) -> RunError {
    let label = point.label();
    let rec = serde_json::json!({
        "key": key,
        "point": label,
        "error": message,
        "granstudy_version": VERSION,
        "host": cache::host_name(),
        "wall_s": wall_s,
        "created_unix": cache::now_unix(),
        "spec": spec_value(&point.spec),
    });
    let note = match cache.record_failure(stage, key, &rec) {
        Ok(()) => format!(
            " (recorded in {}; delete it to retry)",
            cache.failure_path(stage, key).display()
        ),
        Err(w) => format!(" (could not record the failure: {w})"),
    };
    RunError::Recorded {
        point: label,
        message: format!("{message}{note}"),
    }
}
