//! The command line's grammar (clap derive): subcommands, options, their ranges and help.
use clap::{Parser, Subcommand};
use std::path::PathBuf;

#[derive(Debug, Parser)]
#[command(
    name = "granstudy",
    version,
    about = "Reproducible DEM parameter studies of 2D dense granular flow down a rough incline",
    long_about = "Reproducible DEM parameter studies of 2D dense granular flow down a rough incline \
(Mitarai & Nakanishi, PRL 94, 128001 (2005)), compared with Jenkins–Richman kinetic theory.\n\n\
A study is a TOML manifest (studies/*.toml; keys and defaults: docs/manifest.md, or \
`granstudy run --help`). Results are cached by content: a point is recomputed only when its \
resolved parameters or the code that produces its result change.\n\n\
Typical use:\n  granstudy plan studies/smoke.toml     # what is cached, what must run, estimated cost\n  \
granstudy run studies/smoke.toml      # compute what is missing, write reports/smoke/\n  \
granstudy report studies/smoke.toml   # re-write the report from cached results only"
)]
pub struct Cli {
    /// Cache directory (content-addressed results), used by run, plan, report, cache and
    /// slurm (theory and bench ignore it). Must be a directory; `cache ls`/`verify` need it to
    /// exist.
    #[arg(long, global = true, default_value = "cache", value_name = "DIR")]
    pub cache_dir: PathBuf,
    /// Reports directory, used by run, report and slurm (theory and bench ignore it); a study
    /// writes into <DIR>/<study name>/. Must be a directory.
    #[arg(long, global = true, default_value = "reports", value_name = "DIR")]
    pub reports_dir: PathBuf,
    #[command(subcommand)]
    pub command: Command,
}
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Compute every missing point of a study (in parallel), then write its Parquet files and report.
    #[command(
        long_about = "Plan the study, compute the points whose results are not cached (one \
single-threaded simulation per worker, --jobs workers), then write reports/<study>/profiles.parquet, \
series.parquet and the report. Cached points are reused; an interrupted run (Ctrl-C, SIGTERM) keeps every \
finished point, checkpoints the running ones (also every GRANSTUDY_CHECKPOINT_INTERVAL seconds of \
wall time: 0 to 1e9, default 300, `off` for signals only) and leaves no partial entry; the next run resumes from the checkpoint, bit-identically. Several `granstudy run` processes may share one cache: \
each point is computed once, the others wait and reuse it.",
        after_long_help = include_str!("../../docs/manifest.md")
    )]
    Run(RunArgs),
    /// Show each point: cached, running elsewhere (locked), or why it must run, with its cost.
    /// Lists the first 100 points (--limit, --all), then a summary of all of them: counts by
    /// status, particle-steps, CPU-hours and wall time. Any size up to the 2,000,000-point cap
    /// is planned a block of points at a time, in bounded memory.
    Plan(PlanArgs),
    /// Write the study's Parquet files and report from cached results only (computes nothing).
    Report(ReportArgs),
    /// Inspect and maintain the cache.
    Cache {
        #[command(subcommand)]
        action: CacheAction,
    },
    /// Engine throughput on the steady paper scene (θ = 22°, H = 50, BC1, e = 0.92):
    /// particle-steps per second after a warm-up into the flowing state. Commands for a full
    /// measurement (sizes, threads, instruction counts, LAMMPS): benches/README.md.
    Bench(BenchArgs),
    /// Kinetic-theory functions at one area fraction: g0, f1–f4 and √(f2 f3)/f1 (= tan θ in the bulk);
    /// with --model, any named model (Table I or a dense-flow correction).
    #[command(after_long_help = theory_models_help())]
    Theory(TheoryArgs),
    /// Write (and with --submit, submit) a Slurm job array for the study's missing points.
    #[command(
        long_about = "Write a Slurm job array for the points of the study that are not cached, \
and a report job to run after it (afterok). Each array task runs `granstudy run <manifest> --point \
<index> --jobs 1` into the cache directory, which must be on a file system shared by the compute nodes \
and support flock (NFSv4, Lustre, GPFS): tasks use the same atomic writes and per-entry locks as local \
runs, so a point is never computed twice and a killed task never leaves a result that looks complete. \
Re-run `granstudy slurm` after a failure: it only submits what is still missing. \
`granstudy plan` shows which points are done, running (locked) or missing.\n\n\
Workflow:\n  granstudy slurm studies/paper.toml --cache-dir /shared/gs-cache          # writes slurm/paper/*.sh\n  \
granstudy slurm studies/paper.toml --cache-dir /shared/gs-cache --submit # and submits them\n  \
granstudy plan studies/paper.toml --cache-dir /shared/gs-cache           # progress"
    )]
    Slurm(SlurmArgs),
}

// Arguments of `granstudy run`.
#[derive(Debug, clap::Args)]
pub struct RunArgs {
    /// Study manifest (TOML).
    pub manifest: PathBuf,
    /// Parallel workers (points computed at once), 1 to 1024; default: the number of CPUs.
    #[arg(long, short, allow_negative_numbers = true, value_parser = parse_jobs)]
    pub jobs: Option<usize>,
    /// Only points matching key=value[,key=value…], e.g. `theta_deg=22,bc=BC1`: every entry must
    /// hold (AND), each key once (keys: a coordinate such as replica, a dotted path such as
    /// scene.H, or its last part). Ancestors of continuing points are added.
    #[arg(long, value_name = "FILTER")]
    pub only: Option<String>,
    /// Only the point with this index (as listed by `granstudy plan`); skips the report
    /// (used by Slurm array tasks).
    #[arg(long, value_name = "INDEX", allow_negative_numbers = true, value_parser = parse_index)]
    pub point: Option<usize>,
    /// Skip the report stage (the Parquet files are still written).
    #[arg(long)]
    pub no_report: bool,
    /// Plain log lines instead of progress bars, even on a terminal (also when stderr is not a
    /// terminal): each point's progress every 10 s, and "study: k of n points done" at most
    /// every 10 s and at the last point.
    #[arg(long)]
    pub plain: bool,
    /// No progress output.
    #[arg(long, short)]
    pub quiet: bool,
    /// Exit with an error when a point has no result, including points the engine stopped
    /// (overlap beyond `run.max_overlap`, a non-finite value, a disk through the base). Without
    /// it such a point is a result: recorded in the cache, named in the report, not re-run.
    #[arg(long)]
    pub strict: bool,
    /// Start even when the missing work exceeds `study.max_cpu_hours` of the manifest
    /// (default 24 CPU-hours; `granstudy plan` shows the estimate).
    #[arg(long)]
    pub yes: bool,
    /// Threads per simulation (force and integration loops of one scene), 1 to 256; total
    /// threads = jobs × threads. Results are bit-identical for every value, so it is not
    /// part of any cache key. Pays off for large scenes only: on 2 cores, 2 threads ran at
    /// 1.6× one thread for N = 16 000 and 64 000 disks, but 0.8× for N = 1000
    /// (benches/README.md); for many small points use --jobs.
    #[arg(long, allow_negative_numbers = true, default_value_t = 1, value_parser = clap::value_parser!(u32).range(1..=256))]
    pub threads: u32,
}

// Arguments of `granstudy plan`.
#[derive(Debug, clap::Args)]
pub struct PlanArgs {
    /// Study manifest (TOML).
    pub manifest: PathBuf,
    /// Workers assumed for the wall-time estimate, 1 to 1024; default: the number of CPUs.
    #[arg(long, short, allow_negative_numbers = true, value_parser = parse_jobs)]
    pub jobs: Option<usize>,
    /// List at most this many points (the summary line counts all of them).
    #[arg(long, default_value_t = 100, value_name = "N", allow_negative_numbers = true, value_parser = parse_index)]
    pub limit: usize,
    /// List every point (overrides --limit).
    #[arg(long)]
    pub all: bool,
}

// Arguments of `granstudy report`.
#[derive(Debug, clap::Args)]
pub struct ReportArgs {
    /// Study manifest (TOML).
    pub manifest: PathBuf,
    /// Fail if any point of the study has no cached result (default: report what exists and
    /// name what is missing).
    #[arg(long)]
    pub strict: bool,
}

// Arguments of `granstudy bench`.
#[derive(Debug, clap::Args)]
pub struct BenchArgs {
    /// Slope lengths L to benchmark (N = 50·L disks each), in [4, 20000], even.
    #[arg(long = "length", default_values_t = vec![20.0], allow_negative_numbers = true, value_parser = parse_bench_length)]
    pub lengths: Vec<f64>,
    /// Particle-steps per timed repeat (steps = max(100, round(this / N))), so every size is
    /// timed over a similar amount of work; in [1e3, 1e12].
    #[arg(long, default_value_t = 2e7, allow_negative_numbers = true, value_parser = parse_bench_work)]
    pub particle_steps: f64,
    /// Timed repeats (best and median reported), 1 to 100.
    #[arg(long, allow_negative_numbers = true, default_value_t = 3, value_parser = clap::value_parser!(u32).range(1..=100))]
    pub repeats: u32,
    /// Warm-up before timing [τ], in [0, 10000].
    #[arg(long, default_value_t = 20.0, allow_negative_numbers = true, value_parser = parse_bench_warmup)]
    pub warmup: f64,
    /// Threads of the one simulation timed, 1 to 256 (results are bit-identical for every
    /// count: compare the printed state digests).
    #[arg(long, allow_negative_numbers = true, default_value_t = 1, value_parser = clap::value_parser!(u32).range(1..=256))]
    pub threads: u32,
    /// Force-loop code path: reference (one loop, plain), scalar (contact sweep), avx2,
    /// avx512; default the fastest this CPU runs. All give the same bits. A path this CPU does
    /// not run is refused before the scene is built, naming the paths it runs.
    #[arg(long, value_parser = parse_code_path)]
    pub code_path: Option<crate::dem::CodePath>,
    /// Also run the same scene from the same warmed state in LAMMPS (the only value:
    /// `lammps`; first --length only) and print both throughputs and their ratio. The deck
    /// it writes is described in benches/README.md.
    #[arg(long, value_parser = ["lammps"])]
    pub compare: Option<String>,
    /// LAMMPS executable for --compare (Debian package `lammps`).
    #[arg(long, default_value = "lmp")]
    pub lammps: String,
    /// Directory for the LAMMPS deck, data file and log [default: a new directory under
    /// the system's temporary directory, kept].
    #[arg(long)]
    pub lammps_dir: Option<PathBuf>,
    /// JSON output.
    #[arg(long)]
    pub json: bool,
}

// Arguments of `granstudy theory`.
#[derive(Debug, clap::Args)]
pub struct TheoryArgs {
    /// Area fraction ν, in (0, 0.82) (ν_c, where g0 diverges); a state whose f2 or f3 is ≤ 0
    /// or not finite (f3 ∝ ν² underflows below ν ≈ 1e-150) is refused.
    #[arg(long, allow_negative_numbers = true)]
    pub nu: f64,
    /// Model: table1, collisional-temperature (needs --chi or --chi-b), correlation-length
    /// (needs --corr-c); list and formulas below and in docs/theory.md. Without it: the Table I
    /// report with f4.
    #[arg(long)]
    pub model: Option<String>,
    /// collisional-temperature: fixed χ = T_c/T in (0, 1].
    #[arg(long, allow_negative_numbers = true)]
    pub chi: Option<f64>,
    /// collisional-temperature: χ = 1/(1 + B ν g0), B ≥ 0.
    #[arg(long, allow_negative_numbers = true)]
    pub chi_b: Option<f64>,
    /// correlation-length: the constant C of L/σ = (C/√2) G^{1/3} √(R_KT/R), C ≥ 0.
    #[arg(long, allow_negative_numbers = true)]
    pub corr_c: Option<f64>,
    /// With --model: also list every ν with tan θ(ν) = tan θ at this θ [°].
    #[arg(long, allow_negative_numbers = true)]
    pub theta: Option<f64>,
    /// Rotational to translational temperature ratio T̃/T ≥ 0 [default: 1], below the value
    /// where f3 (or f2) turns ≤ 0: at β = 1, t < 1 + 8(1−e_p)(1+e_p)(1+κ)²/(16κ) (1.376 at
    /// e_p = 0.92); refused above it, with the reason.
    #[arg(long, allow_negative_numbers = true)]
    pub t: Option<f64>,
    /// Normal restitution e_p [default: 0.92].
    #[arg(long, allow_negative_numbers = true)]
    pub e: Option<f64>,
    /// JSON output.
    #[arg(long)]
    pub json: bool,
}

// Arguments of `granstudy slurm`.
#[derive(Debug, clap::Args)]
pub struct SlurmArgs {
    /// Study manifest (TOML).
    pub manifest: PathBuf,
    /// Submit with sbatch (array, then the report job afterok the array) and print the job ids.
    #[arg(long)]
    pub submit: bool,
    /// Directory for the scripts and the per-task logs [default: slurm/<study>].
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
    /// At most this many array tasks at once, 1 to 100000.
    #[arg(long, default_value_t = 16, allow_negative_numbers = true, value_parser = parse_throttle)]
    pub throttle: usize,
    /// Safety factor on the estimated time of the costliest point, in [0.1, 100]: the time limit
    /// per task is its particle-steps / throughput × this factor + 10 min (start-up, cache
    /// reads and writes). The report task gets 30 min.
    #[arg(long, default_value_t = 2.0, allow_negative_numbers = true, value_parser = parse_time_factor)]
    pub time_factor: f64,
    /// Extra #SBATCH option, repeatable (e.g. --sbatch=--partition=short): must start with
    /// `-`, no control characters (newline, NUL…); written shell-quoted.
    #[arg(long = "sbatch", value_name = "OPTION", allow_hyphen_values = true, value_parser = parse_sbatch)]
    pub sbatch: Vec<String>,
}

#[derive(Debug, Subcommand)]
pub enum CacheAction {
    /// List entries: stage, key, size, wall time, point.
    Ls,
    /// Recompute every file checksum and open every Parquet file's footer; list corrupt entries
    /// (exit 1 if any). `run` recomputes them.
    Verify,
    /// Remove entries that no given manifest uses (default: every studies/*.toml), at the current
    /// code fingerprints, plus leftovers of crashed runs. Entries locked by a running process are
    /// kept. Do not run while a `granstudy run` is starting on the same cache.
    Gc {
        /// Manifests whose points to keep (default: studies/*.toml).
        manifests: Vec<PathBuf>,
        /// Only list what would be removed.
        #[arg(long)]
        dry_run: bool,
    },
}
/// A whole number ≥ 0 (`--point`, `--limit`): "-1" gets this range, not clap's "unexpected
/// argument '-1'" (probe of session 15).
fn parse_index(s: &str) -> Result<usize, String> {
    s.parse().map_err(|_| {
        format!(
            "`{s}` is not a whole number ≥ 0 (allowed: 0 to {})",
            usize::MAX
        )
    })
}

/// `--jobs`: 1 to 1024 workers (each a thread with a simulation in memory).
fn parse_jobs(s: &str) -> Result<usize, String> {
    let n: usize = s
        .parse()
        .map_err(|_| format!("`{s}` is not a whole number (allowed: 1 to 1024)"))?;
    if (1..=1024).contains(&n) {
        Ok(n)
    } else {
        Err(format!("{n} is out of range: allowed 1 to 1024"))
    }
}

/// A finite number in `[lo, hi]`.
fn parse_in(s: &str, lo: f64, hi: f64) -> Result<f64, String> {
    let x: f64 = s
        .parse()
        .map_err(|_| format!("`{s}` is not a number (allowed: [{lo}, {hi}])"))?;
    if x.is_finite() && (lo..=hi).contains(&x) {
        Ok(x)
    } else {
        Err(format!("{x} is out of range: allowed [{lo}, {hi}]"))
    }
}

fn parse_time_factor(s: &str) -> Result<f64, String> {
    parse_in(
        s,
        crate::study::slurm::TIME_FACTOR.0,
        crate::study::slurm::TIME_FACTOR.1,
    )
}

fn parse_throttle(s: &str) -> Result<usize, String> {
    let n: usize = s
        .parse()
        .map_err(|_| format!("`{s}` is not a whole number (allowed: 1 to 100000)"))?;
    if (1..=100_000).contains(&n) {
        Ok(n)
    } else {
        Err(format!("{n} is out of range: allowed 1 to 100000"))
    }
}

fn parse_sbatch(s: &str) -> Result<String, String> {
    crate::study::slurm::check_sbatch_option(s).map(|()| s.to_string())
}

fn parse_bench_length(s: &str) -> Result<f64, String> {
    let l = parse_in(s, 4.0, 20000.0)?;
    if l % 2.0 == 0.0 {
        Ok(l)
    } else {
        Err(format!("{l}: the BC1 bench scene needs an even length"))
    }
}

fn parse_code_path(s: &str) -> Result<crate::dem::CodePath, String> {
    use crate::dem::CodePath;
    match s {
        "reference" => Ok(CodePath::Reference),
        "scalar" => Ok(CodePath::Scalar),
        "avx2" => Ok(CodePath::Avx2),
        "avx512" => Ok(CodePath::Avx512),
        _ => Err(format!(
            "{s}: expected one of reference, scalar, avx2, avx512"
        )),
    }
}

fn parse_bench_work(s: &str) -> Result<f64, String> {
    parse_in(s, 1e3, 1e12)
}

fn parse_bench_warmup(s: &str) -> Result<f64, String> {
    parse_in(s, 0.0, 1e4)
}

/// `granstudy theory --help`: the models and their parameters.
fn theory_models_help() -> String {
    let mut s = String::from("Models (--model NAME; formulas and sources: docs/theory.md):\n");
    for (name, what) in crate::theory::models::MODEL_HELP {
        s += &format!("  {name:<24} {what}\n");
    }
    s
}
