//! The pipeline end to end, as `granstudy run` and `granstudy report` drive it: compute what is
//! missing ([`crate::study::runner`]), then write the study's outputs from the cache
//! ([`outputs`]) and the report ([`crate::report`]) into `reports/<study>/`, all or nothing
//! ([`staging`]). It sits above `study` and `report`, so neither imports the other's stages: the
//! runner writes cache entries only, the report reads loaded results only. Layers:
//! docs/architecture.md.
pub mod outputs;
pub mod staging;

pub use staging::replace_dir;

/// The top-level names granstudy writes in `reports/<study>/`: replaced whole by each write (or
/// dropped when the new set has none, e.g. the report after `--no-report`). Anything else found
/// there is carried over untouched ([`replace_dir`]).
pub const OUTPUT_NAMES: &[&str] = &[
    "profiles.parquet",
    "series.parquet",
    "report.md",
    "report.html",
    "summary.json",
    "claims.txt",
    "figures",
];

use crate::cache::Cache;
use crate::report::{join_missing, MissingPoint, StudyResults};
use crate::study::runner::{self, RunError, RunOptions, RunOutcome};
use crate::study::Plan;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};

/// What `granstudy run` did: the computation, and the outputs it wrote from the cache.
#[derive(Debug, Clone)]
pub struct StudyOutcome {
    pub run: RunOutcome,
    /// Where the outputs went (`None` with `--point`: a task of a job array writes none).
    pub report_dir: Option<PathBuf>,
    /// The plan's points without a result, each with its reason (empty with `--point`).
    pub missing: Vec<MissingPoint>,
}

/// `granstudy run`: compute what is missing, then (unless `--point`) write the outputs and,
/// unless `opts.report` is false, the report. [`StudyOutcome::report_dir`] says where.
pub fn run_study(
    plan: &Plan,
    opts: &RunOptions,
    stop: &AtomicBool,
) -> Result<StudyOutcome, RunError> {
    let outcome = runner::compute_study(plan, opts, stop)?;
    if opts.point.is_some() {
        return Ok(StudyOutcome {
            run: outcome,
            report_dir: None,
            missing: Vec::new(),
        });
    }
    let interrupted = || RunError::Interrupted {
        done: outcome.done,
        total: outcome.points,
        unreached: 0,
    };
    if stop.load(Ordering::SeqCst) {
        return Err(interrupted());
    }
    let cache = Cache::new(&opts.cache_dir);
    let (dir, missing) =
        report_study_until(plan, &cache, &opts.reports_dir, false, opts.report, stop).map_err(
            |e| match e {
                RunError::Interrupted { .. } => interrupted(),
                e => e,
            },
        )?;
    Ok(StudyOutcome {
        run: outcome,
        report_dir: Some(dir),
        missing,
    })
}

/// Write `reports/<study>/{profiles,series}.parquet` from the cache and (if `report`) the report.
/// Returns the directory and the points without results, each with its reason. `strict`: missing is an error.
/// With no result at all: an error, unless every point stopped; then the outputs are
/// written (tables without rows, a report that names every stop) and [`all_stopped_error`] says the
/// study failed.
pub fn report_study(
    plan: &Plan,
    cache: &Cache,
    reports_dir: &Path,
    strict: bool,
    report: bool,
) -> Result<(PathBuf, Vec<MissingPoint>), RunError> {
    report_study_until(
        plan,
        cache,
        reports_dir,
        strict,
        report,
        &AtomicBool::new(false),
    )
}

/// [`report_study`] that gives up (→ [`RunError::Interrupted`], the previous outputs untouched)
/// when `stop` is set before the new set is in place.
pub fn report_study_until(
    plan: &Plan,
    cache: &Cache,
    reports_dir: &Path,
    strict: bool,
    report: bool,
    stop: &AtomicBool,
) -> Result<(PathBuf, Vec<MissingPoint>), RunError> {
    let (mut runs, missing) = outputs::load_results(plan, cache)?;
    if strict && !missing.is_empty() {
        return Err(RunError::Missing {
            n: missing.len(),
            list: join_missing(&missing, ", "),
        });
    }
    if runs.is_empty() && !all_stopped(&missing) {
        // Nothing to report yet: a later run can still compute the points.
        return Err(RunError::Missing {
            n: missing.len(),
            list: format!(
                "{} (run `granstudy run` first)",
                join_missing(&missing, ", ")
            ),
        });
    }
    crate::report::labels::mark_label_coords(&mut runs);
    let final_dir = reports_dir.join(&plan.manifest.study.name);
    let ((), kept) = replace_dir(&final_dir, OUTPUT_NAMES, stop, |dir| {
        outputs::write_tables(plan, &runs, &missing, dir)?;
        if report {
            let study = StudyResults {
                name: plan.manifest.study.name.clone(),
                description: plan.manifest.study.description.clone(),
                manifest_text: plan.manifest.text.clone(),
                settings: report_settings(&plan.manifest.report),
                runs,
                missing: missing.clone(),
            };
            write_report(&study, dir)?;
        }
        Ok(())
    })?;
    if !kept.is_empty() {
        let s = if kept.len() == 1 { "" } else { "s" };
        eprintln!(
            "{}: kept {} item{s} granstudy does not write (files or directories of yours): {}",
            final_dir.display(),
            kept.len(),
            kept.join(", ")
        );
    }
    Ok((final_dir, missing))
}

/// Every point the plan has is missing because the engine stopped it: a result of the spec
/// (re-running repeats the stops), so the outputs are written, saying so.
fn all_stopped(missing: &[MissingPoint]) -> bool {
    !missing.is_empty() && missing.iter().all(MissingPoint::stopped)
}

/// The failure of a study whose outputs hold no result at all (`missing`, as [`report_study`]
/// returned it, names every point): the outputs were written and say why, but there is nothing to
/// use, so the command fails. `None` when at least one point has a result.
pub fn all_stopped_error(plan: &Plan, dir: &Path, missing: &[MissingPoint]) -> Option<RunError> {
    (!plan.points.is_empty() && missing.len() >= plan.points.len()).then(|| RunError::Missing {
        n: missing.len(),
        list: format!(
            "{} (every point stopped: by the engine, in its measurement, or from a parent it cannot \
             continue; the outputs in {} name every stop; re-running gives the same stops: \
             change the spec)",
            join_missing(missing, ", "),
            dir.display()
        ),
    })
}

/// The report into `dir`. A bug in the report must not lose the study's data (written before it):
/// a panic is caught and returned as an error, so the staged set is discarded and the previous
/// outputs stay.
fn write_report(study: &StudyResults, dir: &Path) -> Result<(), RunError> {
    let res = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        crate::report::write_report(study, dir)
    }));
    match res {
        Ok(Ok(_)) => Ok(()),
        Ok(Err(e)) => Err(RunError::Report(e.to_string())),
        Err(p) => {
            let msg = p
                .downcast_ref::<&str>()
                .map(|s| s.to_string())
                .or_else(|| p.downcast_ref::<String>().cloned())
                .unwrap_or_default();
            Err(RunError::Report(format!(
                "the report stage panicked: {msg}"
            )))
        }
    }
}

/// The report's settings: the manifest's `[report]` values over the report's defaults (every
/// field named, so a new threshold must be mapped here).
fn report_settings(s: &crate::study::manifest::ReportSection) -> crate::report::ReportSettings {
    let d = crate::report::ReportSettings::default();
    let crate::study::manifest::ReportSection {
        density_tol,
        dq_ratio_max,
        stress_ratio_tol,
        bagnold_tol,
        collapse_tol,
        f3_tol,
        spin_tol,
        psi6_max,
        bagnold_profile_tol,
        energy_tol,
    } = *s;
    crate::report::ReportSettings {
        density_tol: density_tol.unwrap_or(d.density_tol),
        dq_ratio_max: dq_ratio_max.unwrap_or(d.dq_ratio_max),
        stress_ratio_tol: stress_ratio_tol.unwrap_or(d.stress_ratio_tol),
        bagnold_tol: bagnold_tol.unwrap_or(d.bagnold_tol),
        collapse_tol: collapse_tol.unwrap_or(d.collapse_tol),
        f3_tol: f3_tol.unwrap_or(d.f3_tol),
        spin_tol: spin_tol.unwrap_or(d.spin_tol),
        psi6_max: psi6_max.unwrap_or(d.psi6_max),
        bagnold_profile_tol: bagnold_profile_tol.unwrap_or(d.bagnold_profile_tol),
        energy_tol: energy_tol.unwrap_or(d.energy_tol),
    }
}
