//! Slurm backend: hand the study's missing points to a Slurm job array instead of
//! scheduling them ourselves.
//!
//! `granstudy slurm <manifest>` writes `<dir>/array.sh` (one array task per point that is not
//! cached, throttled with `%`, a per-task time limit from the cost estimate, per-task log files;
//! each task runs `granstudy run <manifest> --point <index>` into the shared cache with the same
//! atomic writes and per-entry locks as a local run) and `<dir>/report.sh` (the report job, to run
//! `afterok` the array). `--submit` calls `sbatch` for both and prints the job ids.
use super::plan::Plan;
use super::status::{plan_status, Status};
use crate::cache::Cache;
use std::path::{Path, PathBuf};

/// Options of `granstudy slurm`.
#[derive(Debug, Clone)]
pub struct SlurmOptions {
    pub cache_dir: PathBuf,
    pub reports_dir: PathBuf,
    /// Where the scripts and logs go.
    pub out_dir: PathBuf,
    /// At most this many array tasks at once (`%N`).
    pub throttle: usize,
    /// Throughput used for the time limit [particle-steps/s per task].
    pub throughput: f64,
    /// Safety factor on the estimated time.
    pub time_factor: f64,
    /// Extra `#SBATCH` lines (e.g. `--partition=short`).
    pub extra: Vec<String>,
}

/// The written scripts.
#[derive(Debug, Clone)]
pub struct SlurmScripts {
    pub array: Option<PathBuf>,
    pub report: PathBuf,
    /// Point indices of the array.
    pub points: Vec<usize>,
    pub time_limit: String,
}

fn abs(p: &Path) -> PathBuf {
    if p.is_absolute() {
        p.to_path_buf()
    } else {
        std::env::current_dir()
            .map(|d| d.join(p))
            .unwrap_or_else(|_| p.to_path_buf())
    }
}

/// Shell-quote a path or argument.
fn q(s: &str) -> String {
    format!("'{}'", s.replace('\'', "'\\''"))
}

/// Allowed range of `--time-factor` (the safety factor on a task's estimated time).
pub const TIME_FACTOR: (f64, f64) = (0.1, 100.0);
/// Allowed range of `--throttle`.
pub const THROTTLE: (usize, usize) = (1, 100_000);

/// A value with a control character (newline, NUL, …) would end the line it is written on and
/// start a command of its own in the job script: refused, whatever the quoting.
fn check_text(what: &str, s: &str) -> Result<(), String> {
    match s.chars().find(|c| c.is_control()) {
        Some(c) => Err(format!(
            "{what} {s:?} contains the control character {c:?}: not allowed in a job script"
        )),
        None => Ok(()),
    }
}

/// An extra `#SBATCH` option: starts with `-`, no control characters.
pub fn check_sbatch_option(s: &str) -> Result<(), String> {
    check_text("--sbatch", s)?;
    if !s.starts_with('-') {
        return Err(format!(
            "--sbatch {s:?}: an sbatch option starts with `-` (e.g. --partition=short)"
        ));
    }
    Ok(())
}

/// An `#SBATCH` value: as is when made of plain characters, shell-quoted otherwise (sbatch
/// reads quotes in `#SBATCH` lines as the shell does).
fn sbatch_word(s: &str) -> String {
    let plain = s
        .chars()
        .all(|c| c.is_ascii_alphanumeric() || "_%/.,:=+@-".contains(c));
    if plain && !s.is_empty() {
        s.to_string()
    } else {
        q(s)
    }
}

/// Write a script, naming it when that fails.
fn write_script(path: &Path, text: &str) -> std::io::Result<()> {
    std::fs::write(path, text).map_err(|e| invalid(format!("cannot write {}: {e}", path.display())))
}

fn invalid(msg: String) -> std::io::Error {
    std::io::Error::new(std::io::ErrorKind::InvalidInput, msg)
}

/// `HH:MM:SS` (Slurm accepts hours > 24 as well: `D-HH:MM:SS` is not needed).
fn hms(secs: f64) -> String {
    let s = secs.ceil().max(60.0) as u64;
    format!("{:02}:{:02}:{:02}", s / 3600, (s / 60) % 60, s % 60)
}

/// Slurm's default MaxArraySize: array indices must be below it unless the cluster raises it.
pub const DEFAULT_MAX_ARRAY_SIZE: usize = 1001;

/// Runs of consecutive indices of an ascending list, as (first, last): [0, 1, 2, 5] → (0, 2),
/// (5, 5). One folding for the `--array` line (0-2,5) and for messages.
pub fn index_runs(idx: &[usize]) -> Vec<(usize, usize)> {
    let mut out: Vec<(usize, usize)> = Vec::new();
    for &i in idx {
        match out.last_mut() {
            Some(r) if i == r.1 + 1 => r.1 = i,
            _ => out.push((i, i)),
        }
    }
    out
}

/// The runs of [`index_runs`] as text: "a{dash}b" for a run, "a" alone, joined by `sep`.
pub fn fold_indices(idx: &[usize], dash: &str, sep: &str) -> String {
    index_runs(idx)
        .iter()
        .map(|&(a, b)| {
            if a == b {
                a.to_string()
            } else {
                format!("{a}{dash}{b}")
            }
        })
        .collect::<Vec<_>>()
        .join(sep)
}

/// The `--array` list in Slurm's syntax: ranges "a-b" joined by ",", so 19 000 consecutive points
/// are "0-18999", not a 100 kB line.
fn array_spec(idx: &[usize]) -> String {
    fold_indices(idx, "-", ",")
}

/// Write the scripts for the points that are not cached (running-elsewhere points are skipped).
/// Array tasks pass `--yes`: writing and submitting the array is the confirmation of its cost.
pub fn write_scripts(
    plan: &Plan,
    manifest: &Path,
    opts: &SlurmOptions,
) -> std::io::Result<SlurmScripts> {
    let (lo, hi) = TIME_FACTOR;
    if !(opts.time_factor.is_finite() && (lo..=hi).contains(&opts.time_factor)) {
        return Err(invalid(format!(
            "--time-factor {}: allowed [{lo}, {hi}]",
            opts.time_factor
        )));
    }
    if !(THROTTLE.0..=THROTTLE.1).contains(&opts.throttle) {
        return Err(invalid(format!(
            "--throttle {}: allowed {} to {}",
            opts.throttle, THROTTLE.0, THROTTLE.1
        )));
    }
    if !(opts.throughput.is_finite() && opts.throughput > 0.0) {
        return Err(invalid(format!(
            "throughput {} particle-steps/s: must be finite and > 0",
            opts.throughput
        )));
    }
    for e in &opts.extra {
        check_sbatch_option(e).map_err(invalid)?;
    }
    let exe = std::env::current_exe()?;
    let cwd = std::env::current_dir()?;
    for (what, p) in [
        ("--cache-dir", abs(&opts.cache_dir)),
        ("--reports-dir", abs(&opts.reports_dir)),
        ("--out", abs(&opts.out_dir)),
        ("manifest path", abs(manifest)),
        ("working directory", cwd.clone()),
        ("granstudy executable", exe.clone()),
    ] {
        check_text(what, &p.to_string_lossy()).map_err(invalid)?;
    }
    let cache = Cache::new(&opts.cache_dir);
    let st = plan_status(plan, &cache);
    let points: Vec<usize> = st
        .iter()
        .filter(|s| matches!(s.status, Status::MustRun(_) | Status::ProfileOnly(_)))
        .map(|s| s.index)
        .collect();
    // A task of a point that continues from others computes the ancestors that must run first.
    let chains = super::cost::chain_particle_steps(plan, &st);
    let max_ps = points
        .iter()
        .map(|&i| chains.get(i).copied().unwrap_or(0.0))
        .fold(0.0, f64::max);
    // Time limit: the costliest task (a point and the ancestors it computes first) at the given
    // throughput, times the safety factor, + 10 min for start-up, reading the cache and writing
    // the entry (documented in `slurm --help`).
    let time_limit = hms(max_ps / opts.throughput * opts.time_factor + 600.0);
    let dir = abs(&opts.out_dir);
    // Name the option and the path: a bare "Not a directory (os error 20)" did not.
    std::fs::create_dir_all(dir.join("logs")).map_err(|e| {
        invalid(format!(
            "--out {}: cannot create the script directory and its logs/ there: {e}",
            opts.out_dir.display()
        ))
    })?;
    let common = format!(
        "--cache-dir {} --reports-dir {}",
        q(&abs(&opts.cache_dir).to_string_lossy()),
        q(&abs(&opts.reports_dir).to_string_lossy())
    );
    let name = &plan.manifest.study.name;
    let extra: String = opts
        .extra
        .iter()
        .map(|e| format!("#SBATCH {}\n", sbatch_word(e)))
        .collect();
    let man = q(&abs(manifest).to_string_lossy());
    let array = if points.is_empty() {
        None
    } else {
        let biggest = points.iter().copied().max().unwrap_or(0);
        let size_note = if biggest >= DEFAULT_MAX_ARRAY_SIZE {
            format!(
                "# The largest array index is {biggest}: Slurm refuses it unless the cluster's MaxArraySize\n\
                 # exceeds it (default {DEFAULT_MAX_ARRAY_SIZE}; `scontrol show config | grep MaxArraySize`).\n"
            )
        } else {
            String::new()
        };
        let text = format!(
            "#!/bin/bash\n\
             # granstudy study `{name}`: one array task per point not yet cached ({n} points).\n\
             {size_note}\
             # Each task computes its point into the shared cache (atomic writes, per-entry locks),\n\
             # so re-submitting, or running `granstudy run` meanwhile, never computes a point twice.\n\
             #SBATCH --job-name=gs-{name}\n\
             #SBATCH --array={arr}%{thr}\n\
             #SBATCH --ntasks=1\n\
             #SBATCH --cpus-per-task=1\n\
             #SBATCH --time={time_limit}\n\
             #SBATCH --output={out_log}\n\
             #SBATCH --error={err_log}\n\
             {extra}\
             set -euo pipefail\n\
             cd {cwd}\n\
             exec {exe} {common} run {man} --point \"$SLURM_ARRAY_TASK_ID\" --jobs 1 --plain --yes\n",
            n = points.len(),
            arr = array_spec(&points),
            thr = opts.throttle,
            out_log = sbatch_word(&dir.join("logs/point-%a.out").to_string_lossy()),
            err_log = sbatch_word(&dir.join("logs/point-%a.err").to_string_lossy()),
            cwd = q(&cwd.to_string_lossy()),
            exe = q(&exe.to_string_lossy()),
        );
        let p = dir.join("array.sh");
        write_script(&p, &text)?;
        Some(p)
    };
    let report = format!(
        "#!/bin/bash\n\
         # granstudy study `{name}`: the report, from the cache only (submit afterok the array).\n\
         #SBATCH --job-name=gs-{name}-report\n\
         #SBATCH --ntasks=1\n\
         #SBATCH --cpus-per-task=1\n\
         #SBATCH --time=00:30:00\n\
         #SBATCH --output={out_log}\n\
         #SBATCH --error={err_log}\n\
         {extra}\
         set -euo pipefail\n\
         cd {cwd}\n\
         exec {exe} {common} report {man} --strict\n",
        out_log = sbatch_word(&dir.join("logs/report.out").to_string_lossy()),
        err_log = sbatch_word(&dir.join("logs/report.err").to_string_lossy()),
        cwd = q(&cwd.to_string_lossy()),
        exe = q(&exe.to_string_lossy()),
    );
    let rp = dir.join("report.sh");
    write_script(&rp, &report)?;
    Ok(SlurmScripts {
        array,
        report: rp,
        points,
        time_limit,
    })
}

/// `sbatch --parsable` a script (with an optional `afterok` dependency); returns the job id.
pub fn sbatch(script: &Path, after: Option<&str>) -> Result<String, String> {
    let mut c = std::process::Command::new("sbatch");
    c.arg("--parsable");
    if let Some(id) = after {
        c.arg(format!("--dependency=afterok:{id}"));
    }
    c.arg(script);
    let o = c.output().map_err(|e| format!("cannot run sbatch: {e}"))?;
    if !o.status.success() {
        return Err(format!(
            "sbatch {} failed: {}",
            script.display(),
            String::from_utf8_lossy(&o.stderr).trim()
        ));
    }
    let out = String::from_utf8_lossy(&o.stdout);
    // --parsable prints "jobid" or "jobid;cluster".
    Ok(out.trim().split(';').next().unwrap_or("").to_string())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Consecutive points fold into ranges (probe of session 17: 19 000 points gave a 102 909
    /// character `--array` line of single indices).
    #[test]
    fn the_array_line_folds_consecutive_points_into_ranges() {
        assert_eq!(array_spec(&[0, 1, 2, 5, 7, 8]), "0-2,5,7-8");
        assert_eq!(array_spec(&[3]), "3");
        let all: Vec<usize> = (0..19000).collect();
        assert_eq!(array_spec(&all), "0-18999");
        assert_eq!(index_runs(&[]), Vec::<(usize, usize)>::new());
    }
}
