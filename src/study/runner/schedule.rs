//! Scheduling a study's computation: which points (the selection, with the ancestors of
//! continuing points), in which order (longest first, in waves of parents before children), on
//! how many workers, skipping entries another process is computing and then waiting for them;
//! and the status record of a `--point` task.
use super::entry::{Ctx, Got};
use super::profile_stage::compute_profile;
use super::sim_stage::compute_sim;
use super::{RunError, RunOptions, RunOutcome};
use crate::cache::{self, Cache, Lookup, Stage};
use crate::study::continuation;
use crate::study::plan::{Plan, Point};
use crate::study::progress::Reporter;
use crate::study::status::code_change_reasons;
use std::path::Path;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::Mutex;

/// Per point: whether this call computed the simulation, and the profile outcome (`None`: a
/// lock held by another process stopped us before the profile; retry, blocking, later).
fn do_point(
    point: &Point,
    ctx: &Ctx<'_>,
    blocking: bool,
) -> Result<(bool, Option<bool>), RunError> {
    let label = point.label();
    let sk = crate::study::keys::sim_key(&point.spec);
    // The same rule as the outputs' (`stops::engine_stop`): a record beside a complete
    // entry is stale.
    if let Some(msg) = crate::study::stops::engine_stop(ctx.cache, point) {
        return Err(RunError::EngineStopped {
            point: label,
            message: format!(
                "{msg} (recorded earlier in {}; not re-run: same spec and code fail the same way — delete the record to retry)",
                ctx.cache.failure_path(Stage::Sim, &sk).display()
            ),
        });
    }
    let sim = ctx.get(
        Stage::Sim,
        &sk,
        &label,
        blocking,
        &|dir| compute_sim(point, &sk, dir, ctx),
        &point.spec,
    )?;
    let sim_computed = match sim {
        Got::Busy => return Ok((false, None)),
        Got::Reused => false,
        Got::Computed => true,
    };
    let pk = crate::study::keys::profile_key(&sk, &point.spec);
    if let Some(rec) = ctx.cache.failure(Stage::Profile, &pk) {
        if !matches!(ctx.cache.lookup(Stage::Profile, &pk), Lookup::Complete(_)) {
            let msg = rec.get("error").and_then(|v| v.as_str()).unwrap_or("?");
            return Err(RunError::Recorded {
                point: label,
                message: format!(
                    "{msg} (recorded earlier in {}; not re-run — delete the record to retry)",
                    ctx.cache.failure_path(Stage::Profile, &pk).display()
                ),
            });
        }
    }
    let prof = ctx.get(
        Stage::Profile,
        &pk,
        &label,
        blocking,
        &|dir| compute_profile(point, &sk, &pk, dir, ctx.cache),
        &point.spec,
    )?;
    Ok(match prof {
        Got::Busy => (sim_computed, None),
        Got::Reused => (sim_computed, Some(false)),
        Got::Computed => (sim_computed, Some(true)),
    })
}

/// Per-task status record of a `--point` run (Slurm's accounting may be off):
/// `<cache>/status/<study>/point-<index>.json`, written atomically (temporary file + rename).
fn write_status(plan: &Plan, cache_dir: &Path, index: usize, state: &str, detail: &str) {
    let dir = cache_dir.join("status").join(&plan.manifest.study.name);
    if std::fs::create_dir_all(&dir).is_err() {
        return;
    }
    let p = &plan.points[index];
    let env = |k: &str| std::env::var(k).ok();
    let rec = serde_json::json!({
        "study": plan.manifest.study.name,
        "index": index,
        "point": p.label(),
        "key": crate::study::keys::sim_key(&p.spec),
        "state": state,
        "detail": detail,
        "host": cache::host_name(),
        "pid": std::process::id(),
        "time_unix": cache::now_unix(),
        "slurm_job_id": env("SLURM_JOB_ID"),
        "slurm_array_job_id": env("SLURM_ARRAY_JOB_ID"),
        "slurm_array_task_id": env("SLURM_ARRAY_TASK_ID"),
    });
    let tmp = dir.join(format!(".point-{index}.json.{}", std::process::id()));
    if std::fs::write(&tmp, rec.to_string()).is_ok() {
        let _ = std::fs::rename(&tmp, dir.join(format!("point-{index}.json")));
    }
}

/// The point indices `--point` and `--only` select (all points without them), checked: an index
/// out of range or a filter matching nothing is a usage error.
pub fn selection(plan: &Plan, opts: &RunOptions) -> Result<Vec<usize>, RunError> {
    let selected: Vec<usize> = match (&opts.point, &opts.only) {
        (Some(i), _) if *i >= plan.points.len() => {
            return Err(RunError::Usage(format!(
                "--point {i}: the study has {} points (0..{})",
                plan.points.len(),
                plan.points.len().saturating_sub(1)
            )))
        }
        (Some(i), Some(only)) => plan
            .filter(only)
            .map_err(RunError::Usage)?
            .into_iter()
            .filter(|j| j == i)
            .collect(),
        (Some(i), None) => vec![*i],
        (None, Some(only)) => plan.filter(only).map_err(RunError::Usage)?,
        (None, None) => (0..plan.points.len()).collect(),
    };
    if selected.is_empty() {
        let what = match (&opts.point, &opts.only) {
            (Some(i), Some(only)) => format!("--point {i} with --only {only}"),
            (_, Some(only)) => format!("--only {only}"),
            _ => "the selection".into(),
        };
        return Err(RunError::Usage(format!(
            "no point of the study matches {what}; its coordinates take the values {}",
            plan.coordinate_values()
        )));
    }
    Ok(selected)
}

/// `granstudy run` without its outputs: compute what is missing of the selected points (and of
/// their ancestors). The outputs and the report are `pipeline::run_study`'s. With
/// `--point`, a status record tracks the task (see [`write_status`]).
pub fn compute_study(
    plan: &Plan,
    opts: &RunOptions,
    stop: &AtomicBool,
) -> Result<RunOutcome, RunError> {
    let Some(i) = opts.point.filter(|i| *i < plan.points.len()) else {
        return compute(plan, opts, stop);
    };
    write_status(plan, &opts.cache_dir, i, "running", "");
    let r = compute(plan, opts, stop);
    match &r {
        Ok(o) => write_status(
            plan,
            &opts.cache_dir,
            i,
            "done",
            &format!(
                "{} simulated, {} profiled, {} reused",
                o.sim_computed, o.profile_computed, o.reused
            ),
        ),
        Err(RunError::Interrupted { .. }) => {
            write_status(plan, &opts.cache_dir, i, "interrupted", "")
        }
        Err(e) => write_status(plan, &opts.cache_dir, i, "failed", &e.to_string()),
    }
    r
}

/// What the workers did, counted as they go.
struct Tally {
    sim_n: AtomicUsize,
    prof_n: AtomicUsize,
    reused: AtomicUsize,
    done: AtomicUsize,
    /// Points that failed on an error that is not a result of their spec.
    failures: Mutex<Vec<String>>,
    /// Points stopped by the engine, or recorded as such earlier.
    stopped: Mutex<Vec<String>>,
    interrupted: AtomicBool,
    /// Points not started because the run was interrupted first.
    unreached: AtomicUsize,
    /// Points of which this run computed an entry (the others were reused).
    touched: Vec<AtomicBool>,
}

impl Tally {
    fn new(n_points: usize) -> Self {
        Tally {
            sim_n: AtomicUsize::new(0),
            prof_n: AtomicUsize::new(0),
            reused: AtomicUsize::new(0),
            done: AtomicUsize::new(0),
            failures: Mutex::new(Vec::new()),
            stopped: Mutex::new(Vec::new()),
            interrupted: AtomicBool::new(false),
            unreached: AtomicUsize::new(0),
            touched: (0..n_points).map(|_| AtomicBool::new(false)).collect(),
        }
    }

    /// Compute point `i` (`blocking`: wait for another process's lock) and count the outcome.
    /// `false`: a lock held elsewhere deferred it (retried, blocking, after the wave).
    fn handle(&self, i: usize, blocking: bool, plan: &Plan, ctx: &Ctx<'_>) -> bool {
        if ctx.stop.load(Ordering::SeqCst) {
            self.interrupted.store(true, Ordering::SeqCst);
            self.unreached.fetch_add(1, Ordering::SeqCst);
            return true;
        }
        let (rep, touched) = (ctx.rep, &self.touched);
        let p = &plan.points[i];
        match do_point(p, ctx, blocking) {
            Ok((s, pr)) => {
                // A simulation computed before a busy profile stage still counts (once).
                if s {
                    self.sim_n.fetch_add(1, Ordering::SeqCst);
                    touched[i].store(true, Ordering::SeqCst);
                    rep.log(&format!("point {i} ({}): computed sim", p.label()));
                }
                let Some(pr) = pr else { return false };
                if pr {
                    self.prof_n.fetch_add(1, Ordering::SeqCst);
                    touched[i].store(true, Ordering::SeqCst);
                    rep.log(&format!("point {i} ({}): computed profile", p.label()));
                }
                if !touched[i].load(Ordering::SeqCst) {
                    self.reused.fetch_add(1, Ordering::SeqCst);
                }
                self.done.fetch_add(1, Ordering::SeqCst);
            }
            // Interrupted: checkpointed, not done ("1 of 1 points done" before "interrupted: 0
            // of 1 points finished" read as a contradiction; probe of session 17).
            Err(RunError::Interrupted { .. }) => {
                self.interrupted.store(true, Ordering::SeqCst);
                return true;
            }
            // A damaged parent entry is a failure (recomputing the parent mends it), not a stop.
            Err(RunError::Continuation(r)) if r.corrupt => {
                let e = RunError::Continuation(r);
                rep.log(&format!("point {} ({}): FAILED: {e}", i, p.label()));
                self.failures
                    .lock()
                    .unwrap_or_else(|e| e.into_inner())
                    .push(format!("point {i} ({}): {e}", p.label()));
            }
            Err(
                e @ (RunError::EngineStopped { .. }
                | RunError::Recorded { .. }
                | RunError::Continuation(_)),
            ) => {
                rep.log(&format!("point {} ({}): FAILED: {e}", i, p.label()));
                self.stopped
                    .lock()
                    .unwrap_or_else(|e| e.into_inner())
                    .push(format!("point {i} ({})", p.label()));
            }
            Err(e) => {
                rep.log(&format!("point {} ({}): FAILED: {e}", i, p.label()));
                self.failures
                    .lock()
                    .unwrap_or_else(|e| e.into_inner())
                    .push(format!("point {i} ({}): {e}", p.label()));
            }
        }
        rep.point_done();
        true
    }
}

/// Longest first (by the plan's particle-step estimate, ties by index): with a shared queue the
/// last point to start is a short one, so the wall time is close to total/jobs instead of being
/// set by a long point started last. The order changes no output (each point is its own
/// deterministic computation).
fn longest_first(plan: &Plan, selected: &[usize]) -> Vec<usize> {
    let mut order = selected.to_vec();
    order.sort_by(|&a, &b| {
        let (ca, cb) = (
            plan.points[a].spec.particle_steps(),
            plan.points[b].spec.particle_steps(),
        );
        cb.total_cmp(&ca).then(a.cmp(&b))
    });
    order
}

/// Log, before computing, why points are added to the selection (ancestors of continuing points)
/// and which must run because the code changed.
fn log_before(
    plan: &Plan,
    cache: &Cache,
    rep: &Reporter,
    selected: &[usize],
    ancestors: &[(usize, usize)],
) {
    for &(child, a) in ancestors {
        rep.log(&format!(
            "point {child} ({}) continues from point {a} ({}), which is not selected: computing it first (or reusing it)",
            plan.points[child].label(),
            plan.points[a].label()
        ));
    }
    for (i, why) in code_change_reasons(plan, cache, selected) {
        rep.log(&format!(
            "point {i} ({}): must run: {why}",
            plan.points[i].label()
        ));
    }
}

fn compute(plan: &Plan, opts: &RunOptions, stop: &AtomicBool) -> Result<RunOutcome, RunError> {
    // Directories that cannot be used are found before anything is computed.
    for (what, d) in [
        ("--cache-dir", &opts.cache_dir),
        ("--reports-dir", &opts.reports_dir),
    ] {
        if std::fs::metadata(d).is_ok_and(|m| !m.is_dir()) {
            return Err(RunError::Usage(format!(
                "{what} {}: exists and is not a directory",
                d.display()
            )));
        }
    }
    let cache = Cache::new(&opts.cache_dir);
    let selected = selection(plan, opts)?;
    // Parents outside the selection are computed first (or reused): a child never starts
    // without its parent's end state.
    let (selected, ancestors) = continuation::with_ancestors(plan, &selected);
    let rep = Reporter::new(selected.len(), opts.plain, opts.quiet);
    log_before(plan, &cache, &rep, &selected, &ancestors);
    let ctx = Ctx {
        cache: &cache,
        rep: &rep,
        stop,
        threads: opts.threads,
        points: &plan.points,
        checkpoint_every: super::sim_stage::checkpoint_every()?,
    };
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(opts.jobs.max(1))
        .thread_name(|i| format!("granstudy-run-{i}"))
        .build()
        .map_err(|e| RunError::Usage(format!("cannot start {} worker threads: {e}", opts.jobs)))?;
    let tally = Tally::new(plan.points.len());
    // First pass: skip points locked by another process; second pass: wait for them.
    let drain = |list: &[usize], blocking: bool| -> Vec<usize> {
        let next = AtomicUsize::new(0);
        let skipped = Mutex::new(Vec::new());
        pool.scope(|s| {
            for _ in 0..opts.jobs.max(1).min(list.len()) {
                s.spawn(|_| loop {
                    let k = next.fetch_add(1, Ordering::SeqCst);
                    let Some(&i) = list.get(k) else { break };
                    if !tally.handle(i, blocking, plan, &ctx) {
                        skipped.lock().unwrap_or_else(|e| e.into_inner()).push(i);
                    }
                });
            }
        });
        let mut v = skipped.into_inner().unwrap_or_default();
        v.sort_unstable();
        v
    };
    // Parents before children: one wave per depth along the continuation chains (a single wave
    // without continuation), each finished before the next starts.
    for wave in continuation::waves(plan, &longest_first(plan, &selected)) {
        let deferred = drain(&wave, false);
        if !deferred.is_empty() {
            drain(&deferred, true);
        }
    }
    rep.finish();
    let failures = tally.failures.into_inner().unwrap_or_default();
    let mut failed = tally.stopped.into_inner().unwrap_or_default();
    failed.sort();
    let done = tally.done.load(Ordering::SeqCst);
    if tally.interrupted.load(Ordering::SeqCst) {
        return Err(RunError::Interrupted {
            done,
            total: selected.len(),
            unreached: tally.unreached.load(Ordering::SeqCst),
        });
    }
    if let Some(first) = failures.first() {
        return Err(RunError::Failed {
            n: failures.len(),
            first: first.clone(),
        });
    }
    Ok(RunOutcome {
        points: selected.len(),
        sim_computed: tally.sim_n.load(Ordering::SeqCst),
        profile_computed: tally.prof_n.load(Ordering::SeqCst),
        reused: tally.reused.load(Ordering::SeqCst),
        done,
        failed,
    })
}
