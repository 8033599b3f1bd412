//! Command line: parse (clap derive, [`args`]), call the library ([`commands`], one function per
//! subcommand), print. `main.rs` only calls [`main`]; errors are printed as one line and mapped to
//! exit codes: 0 success, 1 failure, 2 usage error, 130 interrupted (Ctrl-C / SIGTERM).
mod args;
mod commands;

pub use args::{
    BenchArgs, CacheAction, Cli, Command, PlanArgs, ReportArgs, RunArgs, SlurmArgs, TheoryArgs,
};

use crate::cache::Cache;
use crate::study::runner::RunError;
use clap::Parser;
use commands::Globals;

/// Exit status and one-line error.
pub struct Failure {
    pub code: i32,
    pub msg: String,
}

impl<E: std::fmt::Display> From<E> for Failure {
    fn from(e: E) -> Self {
        Failure {
            code: 1,
            msg: e.to_string(),
        }
    }
}

fn run_err(e: RunError) -> Failure {
    let code = match e {
        RunError::Interrupted { .. } => 130,
        RunError::Usage(_) => 2,
        _ => 1,
    };
    Failure {
        code,
        msg: e.to_string(),
    }
}

/// Parse the command line and run it; returns the exit code.
pub fn main() -> i32 {
    let cli = Cli::parse();
    match dispatch(cli) {
        Ok(()) => 0,
        Err(f) => {
            let one_line = f.msg.replace('\n', " ");
            eprintln!("granstudy: error: {one_line}");
            f.code
        }
    }
}
/// `--cache-dir` / `--reports-dir` that cannot be used, refused before anything is read or
/// written: anything but a directory; for `cache ls`/`verify`, also a cache that does not exist
/// (`plan`, `run`, `report` and `gc` take a missing one as empty).
fn check_dirs(cli: &Cli) -> Result<(), Failure> {
    let (cache_used, cache_must_exist, reports_used) = match &cli.command {
        Command::Run(_) | Command::Report(_) => (true, false, true),
        Command::Plan(_) | Command::Slurm(_) => (true, false, false),
        Command::Cache { action } => (
            true,
            // gc too: on a mistyped --cache-dir it "removed 0 items" and exited 0 (probe of
            // session 16).
            matches!(
                action,
                CacheAction::Ls | CacheAction::Verify | CacheAction::Gc { .. }
            ),
            false,
        ),
        Command::Bench(_) | Command::Theory(_) => (false, false, false),
    };
    let usage = |msg: String| Failure { code: 2, msg };
    for (what, d, used, must_exist) in [
        ("--cache-dir", &cli.cache_dir, cache_used, cache_must_exist),
        ("--reports-dir", &cli.reports_dir, reports_used, false),
    ] {
        if !used {
            continue;
        }
        match std::fs::metadata(d) {
            Ok(m) if !m.is_dir() => {
                return Err(usage(format!("{what} {} is not a directory", d.display())))
            }
            Err(e) if e.kind() == std::io::ErrorKind::NotFound && must_exist => {
                return Err(usage(format!("{what} {} does not exist", d.display())))
            }
            _ => {}
        }
    }
    Ok(())
}

fn dispatch(cli: Cli) -> Result<(), Failure> {
    check_dirs(&cli)?;
    let cache = Cache::new(&cli.cache_dir);
    let g = Globals {
        cache_dir: cli.cache_dir,
        reports_dir: cli.reports_dir,
    };
    match cli.command {
        Command::Run(a) => commands::run(&g, &cache, a),
        Command::Plan(a) => commands::plan(&cache, a),
        Command::Report(a) => commands::report(&g, &cache, a),
        Command::Cache { action } => commands::cache_cmd(&cache, action),
        Command::Bench(a) => commands::bench(a),
        Command::Theory(a) => commands::theory(a),
        Command::Slurm(a) => commands::slurm(&g, &cache, a),
    }
}
