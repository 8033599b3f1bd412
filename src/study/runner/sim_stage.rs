//! The simulation stage of one point: where it starts (its own checkpoint, a cached run of its
//! family it extends, or its parent's end state), the run with periodic and on-signal checkpoints,
//! what an engine stop leaves (a failure record), and the entry's files and `meta.json` facts.
use super::entry::{file_meta, record, record_engine_stop, Computed, Ctx, VERSION};
use super::RunError;
use crate::cache::{self, Stage};
use crate::measure::SampleStore;
use crate::store;
use crate::study::checkpoint;
use crate::study::continuation;
use crate::study::plan::{Point, RunSpec};
use crate::study::progress::PointProgress;
use crate::study::simulate::{run_sim_until, SimError, SimOutput, SimState};
use crate::study::tables;
use crate::study::targets;
use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

/// Where a simulation starts, and the records of how.
struct Start {
    /// The state to resume from (`None`: t = 0).
    resume: Option<SimState>,
    /// Wall time and resumes of the checkpoint resumed from (0 without one).
    wall_before: f64,
    resumes: u64,
    /// The cached run of the family this one extends (`info.extended_from`).
    extended_from: Option<serde_json::Value>,
    /// The parent whose end state this continuation starts from (`info.continued_from`).
    continued: Option<serde_json::Value>,
}

/// The start of `point`: its own checkpoint when there is a valid one (a corrupt or foreign one
/// is reported, removed and ignored); else, for an "auto" averaging, a cached run of its family to
/// extend; else, for a continuation, its parent's end state.
fn start_of(point: &Point, key: &str, ck_path: &Path, ctx: &Ctx<'_>) -> Result<Start, RunError> {
    let label = point.label();
    let spec = &point.spec;
    let (resume, wall_before, resumes) = match checkpoint::load(ck_path, key, spec) {
        Ok(Some((h, st))) => {
            ctx.rep.log(&format!(
                "{label}: resuming from checkpoint at t = {} τ (step {}, resume {})",
                h.t,
                h.steps,
                h.resumes + 1
            ));
            (Some((st, h.origin)), h.wall_s, h.resumes + 1)
        }
        Ok(None) => (None, 0.0, 0),
        Err(e) => {
            ctx.rep.log(&format!(
                "{label}: ignoring unusable checkpoint ({e}): starting over"
            ));
            checkpoint::remove(ck_path);
            (None, 0.0, 0)
        }
    };
    // A resumed segment keeps the origin its first segment recorded in the checkpoint.
    if let Some((st, origin)) = resume {
        let field = |name: &str| origin.as_ref().and_then(|o| o.get(name)).cloned();
        return Ok(Start {
            extended_from: field("extended_from"),
            continued: field("continued_from"),
            resume: Some(st),
            wall_before,
            resumes,
        });
    }
    // No checkpoint: an "auto" averaging may continue a cached run of its family.
    let (found, log) = targets::resume_from_family(ctx.cache, spec, key, &label);
    for l in log {
        ctx.rep.log(&l);
    }
    let (resume, extended_from) = match found {
        Some((st, info)) => (Some(st), Some(info)),
        None => (None, None),
    };
    // A continuation without a checkpoint or a cached run to extend starts from its parent's end state.
    let (resume, continued) = continuation_start(point, spec, resume, ctx)?;
    Ok(Start {
        resume,
        wall_before,
        resumes,
        extended_from,
        continued,
    })
}

/// The origin a checkpoint carries for the segments that resume from it (`None`: t = 0).
fn origin_record(start: &Start) -> Option<serde_json::Value> {
    let mut o = serde_json::Map::new();
    if let Some(c) = &start.continued {
        o.insert("continued_from".into(), c.clone());
    }
    if let Some(x) = &start.extended_from {
        o.insert("extended_from".into(), x.clone());
    }
    (!o.is_empty()).then_some(serde_json::Value::Object(o))
}

/// Largest periodic checkpoint interval [s] (`GRANSTUDY_CHECKPOINT_INTERVAL`): 10⁹ s, 32 years;
/// beyond about 1.8e19 s a `Duration` cannot hold it.
pub const CHECKPOINT_EVERY_MAX: f64 = 1e9;

/// The periodic checkpoint interval from [`checkpoint::INTERVAL_ENV`]: seconds of wall time in
/// 0 to [`CHECKPOINT_EVERY_MAX`] (0: at every time-series sample), `off` (only on a stop signal),
/// or unset or empty (the default, 300 s). Anything else is refused, naming the variable: before, a value
/// such as `abc` or `nan` silently became 300 s and `1e20` panicked.
pub fn checkpoint_every() -> Result<Option<std::time::Duration>, RunError> {
    let v = match std::env::var(checkpoint::INTERVAL_ENV) {
        Err(std::env::VarError::NotPresent) => return Ok(Some(checkpoint::DEFAULT_INTERVAL)),
        Err(std::env::VarError::NotUnicode(_)) => String::from("(not UTF-8)"),
        Ok(v) => v,
    };
    let t = v.trim();
    // Empty (`GRANSTUDY_CHECKPOINT_INTERVAL= granstudy run`): as unset.
    if t.is_empty() {
        return Ok(Some(checkpoint::DEFAULT_INTERVAL));
    }
    if t == "off" {
        return Ok(None);
    }
    match t.parse::<f64>() {
        Ok(s) if (0.0..=CHECKPOINT_EVERY_MAX).contains(&s) => {
            Ok(Some(std::time::Duration::from_secs_f64(s)))
        }
        _ => Err(RunError::Usage(format!(
            "{} = {v:?}: expected seconds of wall time from 0 to {CHECKPOINT_EVERY_MAX:e} (0: at every \
             time-series sample) or `off` (only on SIGTERM/SIGINT); unset means {} s",
            checkpoint::INTERVAL_ENV,
            checkpoint::DEFAULT_INTERVAL.as_secs()
        ))),
    }
}

/// Compute the simulation stage into `dir` (the caller holds the entry's lock), resuming from the
/// entry's checkpoint when there is a valid one. Checkpoints are written every
/// [`Ctx::checkpoint_every`] of wall time and when the stop flag is set (SIGTERM/SIGINT); a corrupt
/// or foreign checkpoint is reported and ignored (the run starts over).
pub(super) fn compute_sim(
    point: &Point,
    key: &str,
    dir: &Path,
    ctx: &Ctx<'_>,
) -> Result<Computed, RunError> {
    let label = point.label();
    let t0 = Instant::now();
    let spec = &point.spec;
    let ck_path = checkpoint::path(ctx.cache, key);
    let start = start_of(point, key, &ck_path, ctx)?;
    let (wall_before, resumes) = (start.wall_before, start.resumes);
    let steps_start = start.resume.as_ref().map_or(0, |st| st.sim.steps());
    let origin = origin_record(&start);
    let mut pp = ctx.rep.start(&label);
    let stop = ctx.stop;
    let every = ctx.checkpoint_every;
    let mut last_ck = Instant::now();
    let mut n_ck = 0u64;
    let rep = ctx.rep;
    let res = run_sim_until(
        spec,
        start.resume,
        &mut |p, st| {
            pp.update(p);
            let stopping = stop.load(Ordering::SeqCst);
            if stopping || every.is_some_and(|d| last_ck.elapsed() >= d) {
                let h = checkpoint::Header {
                    key: key.into(),
                    granstudy_version: VERSION.into(),
                    codec: checkpoint::codec(),
                    wall_s: wall_before + t0.elapsed().as_secs_f64(),
                    resumes,
                    t: p.t,
                    steps: p.steps,
                    created_unix: cache::now_unix(),
                    origin: origin.clone(),
                };
                match checkpoint::save(&ck_path, &h, st) {
                    Ok(bytes) => {
                        n_ck += 1;
                        if stopping {
                            rep.log(&format!(
                                "{label}: checkpoint written at t = {} τ (step {}, {bytes} bytes)",
                                p.t, p.steps
                            ));
                        }
                    }
                    Err(e) => rep.log(&format!("{label}: could not write a checkpoint: {e}")),
                }
                last_ck = Instant::now();
            }
            !stopping
        },
        Some(stop),
        ctx.threads,
    );
    let out = match res {
        Ok(o) => o,
        Err(e) => {
            let wall = wall_before + t0.elapsed().as_secs_f64();
            return Err(sim_failure(e, point, key, &ck_path, pp, ctx, wall));
        }
    };
    let wall = wall_before + t0.elapsed().as_secs_f64();
    write_sim_files(point, key, dir, &out, &ck_path, ctx, wall)?;
    let mut info = tables::sim_info(&out);
    if let Some(c) = start.continued {
        info["continued_from"] = c;
    }

    // Error-targeted averaging: its record, its family, where this computation started (steps
    // simulated before it, by a resumed checkpoint or an extended cached run) and the end state.
    info["steps_start"] = serde_json::json!(steps_start);
    if let Some(a) = &out.averaging {
        info["averaging"] = serde_json::json!(a);
        info["family"] = serde_json::json!(targets::family_key(spec));
        info["siblings"] = serde_json::json!(targets::sibling_key(spec));
    }
    if let Some(x) = start.extended_from {
        info["extended_from"] = x;
    }
    // What this entry's wall time paid for: not the steps of a run it extended or continued.
    let computed = crate::study::cost::computed_particle_steps(&info).unwrap_or(out.particle_steps);
    info["throughput"] = serde_json::json!(computed / wall.max(1e-9));
    if let Some(b) = &out.resume_state {
        let h = checkpoint::Header {
            key: key.into(),
            granstudy_version: VERSION.into(),
            codec: checkpoint::codec(),
            wall_s: wall,
            resumes,
            t: out.steps as f64 * spec.run.dt,
            steps: out.steps,
            created_unix: cache::now_unix(),
            origin,
        };
        let p = dir.join(targets::RESUME_STATE_FILE);
        std::fs::write(&p, checkpoint::file_bytes(&h, b)).map_err(|e| cache::CacheError::Io {
            path: p.display().to_string(),
            source: e,
        })?;
        stop_requested(stop)?;
    }
    // Run control only (meta.json is not result data): how this entry was computed.
    info["resumes"] = serde_json::json!(resumes);
    info["checkpoints_written"] = serde_json::json!(n_ck);
    pp.finish(&done_line(&label, spec, &out, computed, wall));
    Ok((wall, info, crate::study::keys::sim_fingerprint(spec)))
}

/// The log line of a finished simulation: length, wall time, throughput, steadiness, averaging.
/// `computed`: the particle-steps this entry's wall time paid for
/// ([`crate::study::cost::computed_particle_steps`]).
fn done_line(label: &str, spec: &RunSpec, out: &SimOutput, computed: f64, wall: f64) -> String {
    let steady = match out.transient.steady_reached {
        Some(true) => format!(", steady after {:.0} τ", out.transient.length),
        Some(false) => format!(
            ", NOT steady by transient_max = {:.0} τ",
            out.transient.length
        ),
        None => String::new(),
    };
    let target = out.averaging.as_ref().map_or(String::new(), |a| {
        format!("; averaged {:.0} τ: {}", a.length, a.verdict)
    });
    format!(
        "{label}: simulated {:.0} τ in {wall:.1} s ({:.2e} particle-steps/s{steady}{target})",
        out.steps as f64 * spec.run.dt,
        computed / wall.max(1e-9)
    )
}

/// The error of a simulation that did not finish. An interruption keeps the checkpoint; a stop
/// the engine or the simulation stage named (physics, e.g. an accelerating flow, or a numerical
/// failure) is recorded (`<key>.failed.json`) and its checkpoint removed (it would only fail the
/// same way again); any other engine error is returned as it is.
fn sim_failure(
    e: SimError,
    point: &Point,
    key: &str,
    ck_path: &Path,
    pp: PointProgress<'_>,
    ctx: &Ctx<'_>,
    wall: f64,
) -> RunError {
    let label = point.label();
    let spec = &point.spec;
    match e {
        SimError::Interrupted => {
            pp.finish(&format!("{label}: interrupted"));
            RunError::Interrupted {
                done: 0,
                total: 0,
                unreached: 0,
            }
        }
        SimError::Stopped {
            outcome,
            detail,
            source: e,
        } => {
            // A stop the simulation stage named (physics, e.g. an accelerating flow, or a
            // numerical failure): recorded like any engine stop, with the outcome first.
            let message = format!("{outcome}: {detail}; {e}");
            pp.finish(&format!("{label}: stopped: {message}"));
            checkpoint::remove(ck_path);
            record_engine_stop(
                ctx,
                key,
                &label,
                spec,
                &message,
                Some(serde_json::json!(outcome)),
                wall,
            );
            RunError::EngineStopped {
                point: label,
                message,
            }
        }
        SimError::Dem(e) => {
            pp.finish(&format!("{label}: failed: {e}"));
            // The checkpoint would only fail the same way again.
            checkpoint::remove(ck_path);
            let runtime = matches!(
                e,
                crate::dem::DemError::Overlap { .. }
                    | crate::dem::DemError::NonFinite { .. }
                    | crate::dem::DemError::ThroughBase { .. }
            );
            if !runtime {
                return RunError::Sim {
                    point: label,
                    source: e,
                };
            }
            record_engine_stop(ctx, key, &label, spec, &e.to_string(), None, wall);
            RunError::EngineStopped {
                point: label,
                message: e.to_string(),
            }
        }
    }
}

/// Stop requests are honoured between files too (the temporary entry is then removed; the last
/// checkpoint stays for the next run).
fn stop_requested(stop: &AtomicBool) -> Result<(), RunError> {
    if stop.load(Ordering::SeqCst) {
        Err(RunError::Interrupted {
            done: 0,
            total: 0,
            unreached: 0,
        })
    } else {
        Ok(())
    }
}

/// The entry's data files: samples and series (then checked readable by the profile stage),
/// snapshots and the end state.
fn write_sim_files(
    point: &Point,
    key: &str,
    dir: &Path,
    out: &SimOutput,
    ck_path: &Path,
    ctx: &Ctx<'_>,
    wall: f64,
) -> Result<(), RunError> {
    let spec = &point.spec;
    let mut samples = out.samples.to_table();
    file_meta(&mut samples, spec, key, "sim");
    samples
        .metadata
        .insert("sample_dt".into(), format!("{}", out.samples.sample_dt));
    store::write_table(&samples, &dir.join("samples.parquet"))?;
    stop_requested(ctx.stop)?;
    let mut series = tables::series_table(&out.series, out.transient.length);
    file_meta(&mut series, spec, key, "sim");
    store::write_table(&series, &dir.join("series.parquet"))?;
    stop_requested(ctx.stop)?;
    // Complete only if the next stage can read it: a simulation whose output the profile stage
    // cannot read would otherwise be a "valid" entry that fails every later run.
    let readable = store::read_table(&dir.join("samples.parquet"))
        .map_err(|e| e.to_string())
        .and_then(|t| SampleStore::from_table(&t).map_err(|e| e.to_string()))
        .and_then(|_| {
            store::read_table(&dir.join("series.parquet"))
                .map_err(|e| e.to_string())
                .and_then(|t| tables::series_from_table(&t))
        });
    if let Err(msg) = readable {
        checkpoint::remove(ck_path);
        return Err(record(
            ctx.cache,
            Stage::Sim,
            key,
            point,
            format!("the simulation output cannot be measured: {msg}"),
            wall,
        ));
    }
    let mut snaps = tables::snapshots_table(&out.snapshots);
    file_meta(&mut snaps, spec, key, "sim");
    store::write_table(&snaps, &dir.join("snapshots.parquet"))?;
    stop_requested(ctx.stop)?;
    write_end_state(dir, out)
}

/// The start of a continuing point that has no checkpoint of its own: its parent's end state,
/// checked (a refusal names both points). Other points: `resume` as it is, no record.
fn continuation_start(
    point: &Point,
    spec: &RunSpec,
    resume: Option<SimState>,
    ctx: &Ctx<'_>,
) -> Result<(Option<SimState>, Option<serde_json::Value>), RunError> {
    let Some(pj) = point.parent.filter(|_| resume.is_none()) else {
        return Ok((resume, None));
    };
    let parent = &ctx.points[pj];
    let (ck, mut rec) = continuation::parent_state(ctx.cache, point, parent)?;
    ctx.rep.log(&format!(
        "{}: continuing from the end state of point {} (t = {} τ)",
        point.label(),
        parent.label(),
        rec["t_end"]
    ));
    let (st, carried) = SimState::from_parent(spec, &ck).map_err(|e| RunError::Sim {
        point: point.label(),
        source: match e {
            SimError::Dem(d) | SimError::Stopped { source: d, .. } => d,
            SimError::Interrupted => crate::dem::DemError::Checkpoint("interrupted".into()),
        },
    })?;
    let (histories, why) = continuation::contact_histories(carried, spec, &parent.spec);
    rec["contact_histories"] = histories.into();
    rec["contact_histories_reason"] = why.into();
    Ok((Some(st), Some(rec)))
}

/// The engine's end state as [`continuation::END_STATE_FILE`] (its sha256 goes into
/// meta.json with every other file's).
fn write_end_state(dir: &Path, out: &SimOutput) -> Result<(), RunError> {
    let p = dir.join(continuation::END_STATE_FILE);
    std::fs::write(&p, continuation::end_state_bytes(out)).map_err(|e| {
        RunError::Cache(cache::CacheError::Io {
            path: p.display().to_string(),
            source: e,
        })
    })
}
