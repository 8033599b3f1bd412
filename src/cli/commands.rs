//! One function per subcommand: call the library, print what it returns.
use super::args::{BenchArgs, CacheAction, PlanArgs, ReportArgs, RunArgs, SlurmArgs, TheoryArgs};
use super::{run_err, Failure};
use crate::cache::{self, Cache};
use crate::pipeline;
use crate::report::{Missing, MissingPoint};
use crate::study::cost::{self, todo_cost, TodoCost};
use crate::study::runner::{self, RunError, RunOptions};
use crate::study::{gc, Plan, Status};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

/// The global options every subcommand sees.
pub(super) struct Globals {
    pub cache_dir: PathBuf,
    pub reports_dir: PathBuf,
}

/// Global stop flag set by Ctrl-C / SIGTERM.
fn stop_flag() -> Arc<AtomicBool> {
    let stop = Arc::new(AtomicBool::new(false));
    let s = stop.clone();
    let _ = ctrlc::set_handler(move || {
        if s.swap(true, Ordering::SeqCst) {
            // Second signal: leave now (temporary directories never look complete).
            std::process::exit(130);
        }
        eprintln!("granstudy: stopping after the running steps (press Ctrl-C again to abort now)");
    });
    stop
}

fn jobs_default(j: Option<usize>) -> usize {
    j.unwrap_or_else(|| {
        std::thread::available_parallelism()
            .map(|n| n.get())
            .unwrap_or(1)
    })
}

/// A wall-time bound, rounded up below a second ("≤ 1 s", not "≤ 0 s").
fn fmt_secs(s: f64) -> String {
    if s > 0.0 && s < 1.0 {
        "1 s".into()
    } else if s < 120.0 {
        format!("{s:.0} s")
    } else if s < 7200.0 {
        format!("{:.0} min", s / 60.0)
    } else {
        format!("{:.1} h", s / 3600.0)
    }
}

/// CPU time in the unit that shows it: "2.3 CPU-hours", "12 CPU-minutes", "40 CPU-seconds"
/// (a small study said "0.0 CPU-hours": probe of session 15).
fn fmt_cpu(hours: f64) -> String {
    if hours >= 0.1 {
        format!("{hours:.1} CPU-hours")
    } else if hours * 60.0 >= 1.0 {
        format!("{:.0} CPU-minutes", hours * 60.0)
    } else {
        let s = (hours * 3600.0).max(0.0).ceil();
        format!("{s:.0} CPU-second{}", if s == 1.0 { "" } else { "s" })
    }
}

/// "note: N duplicate(s) of the grid dropped: …" (documented, but silent before: probe of
/// session 15).
fn dropped_note(dropped: &[String]) -> Option<String> {
    (!dropped.is_empty()).then(|| {
        format!(
            "note: {} duplicate(s) of the grid dropped (each point runs once): {}",
            dropped.len(),
            dropped.join("; ")
        )
    })
}

/// `granstudy run`: the cost check, the run, what it did.
pub(super) fn run(cli: &Globals, cache: &Cache, a: RunArgs) -> Result<(), Failure> {
    let RunArgs {
        manifest,
        jobs,
        only,
        point,
        no_report,
        plain,
        quiet,
        strict,
        yes,
        threads,
    } = a;
    let plan = Plan::load(&manifest)?;
    if let Some(d) = dropped_note(plan.manifest.grid.dropped()) {
        if !quiet {
            eprintln!("{d}");
        }
    }
    let opts = RunOptions {
        cache_dir: cli.cache_dir.clone(),
        reports_dir: cli.reports_dir.clone(),
        jobs: jobs_default(jobs),
        only,
        point,
        report: !no_report,
        plain,
        quiet,
        threads: threads as usize,
    };
    let selected = runner::selection(&plan, &opts).map_err(run_err)?;
    // The run computes the parents a selection continues from too: their cost counts.
    let (with_parents, _) = crate::study::continuation::with_ancestors(&plan, &selected);
    let cost = todo_cost(&plan, cache, Some(&with_parents));
    let limit = plan.manifest.study.max_cpu_hours;
    if cost.cpu_hours > limit && !yes {
        return Err(Failure {
                code: 2,
                msg: format!(
                    "{}: the missing work is ≤ {:.3e} particle-steps in {} simulation(s), about {} at {:.2e} particle-steps/s ({}), above study.max_cpu_hours = {limit}: pass --yes to start anyway (or raise study.max_cpu_hours)",
                    manifest.display(),
                    cost.particle_steps,
                    cost.n_todo,
                    fmt_cpu(cost.cpu_hours),
                    cost.throughput,
                    cost.source
                ),
            });
    }
    let stop = stop_flag();
    let t0 = std::time::Instant::now();
    let out = pipeline::run_study(&plan, &opts, &stop).map_err(run_err)?;
    // A stopped point (by the engine, in its measurement, or a continuation of a stopped or
    // refused parent) is named with its reason on the FAILED line, not again as "not computed".
    let mut failed: Vec<String> = out
        .missing
        .iter()
        .filter(|m| m.stopped())
        .map(ToString::to_string)
        .collect();
    for f in &out.run.failed {
        if !failed.iter().any(|m| m.starts_with(&format!("{f}: "))) {
            failed.push(f.clone());
        }
    }
    // The stopped points (the FAILED line below names each) have no result: counted apart from
    // the simulated and reused ones.
    let stopped = match failed.len() {
        0 => String::new(),
        n => format!(", {n} stopped (no result; named below)"),
    };
    println!(
        "study {}: {} point(s): {} simulated, {} profiled, {} reused from the cache{stopped} ({:.1} s)",
        plan.manifest.study.name,
        out.run.points,
        out.run.sim_computed,
        out.run.profile_computed,
        out.run.reused,
        t0.elapsed().as_secs_f64()
    );
    if let Some(d) = &out.report_dir {
        println!("wrote {}", d.display());
        print_claims(d);
    }
    if !failed.is_empty() {
        println!(
                "FAILED: {} point(s) stopped, and re-running repeats each stop (a result of its spec, named in the report): {}",
                failed.len(),
                failed.join(", ")
            );
    }
    let not_computed = missing_lines(&plan, &manifest, &out.missing);
    for l in &not_computed {
        println!("{l}");
    }
    if let Some(e) = out
        .report_dir
        .as_deref()
        .and_then(|d| pipeline::all_stopped_error(&plan, d, &out.missing))
    {
        return Err(run_err(e));
    }
    if strict && !(failed.is_empty() && not_computed.is_empty()) {
        return Err(Failure {
            code: 1,
            msg: format!(
                "--strict: {} point(s) stopped (by the engine, or unable to start), {} not computed",
                failed.len(),
                not_computed.len()
            ),
        });
    }
    Ok(())
}

/// `granstudy plan`: one line per listed point (cached, running elsewhere, why it must run), then
/// the counts and cost of all of them; the points are classified a block at a time, so any size
/// up to the manifest's point cap is planned in bounded memory.
pub(super) fn plan(cache: &Cache, a: PlanArgs) -> Result<(), Failure> {
    let PlanArgs {
        manifest,
        jobs,
        limit,
        all,
    } = a;
    let m = crate::study::Manifest::load(&manifest)?;
    let (name, max_cpu_hours) = (m.study.name.clone(), m.study.max_cpu_hours);
    let dropped = m.grid.dropped().to_vec();
    let shown = if all { usize::MAX } else { limit };
    let tp = TodoCost::new(0, 0.0, 0.0, cache).throughput;
    // Lines are written as the points are classified; a closed pipe (`| head`) ends the
    // listing quietly.
    use std::io::Write;
    let mut out = std::io::stdout().lock();
    let mut open = true;
    let header = |out: &mut std::io::StdoutLock, n: usize| {
        writeln!(out, "study {name} ({}): {n} point(s)", manifest.display()).is_ok()
            && dropped_note(&dropped).is_none_or(|d| writeln!(out, "{d}").is_ok())
    };
    let mut headed = false;
    let sum = crate::study::plan_summary::summarize_with(
        m,
        cache,
        shown,
        crate::study::plan_summary::BLOCK,
        &mut |n, s, shares| {
            if !headed {
                headed = true;
                open = header(&mut out, n);
            }
            if !open {
                return;
            }
            let (txt, cost) = match (&s.status, shares) {
                (Status::MustRun(_), Some(k)) => (
                    format!("must run: shares the simulation of point {k}"),
                    String::new(),
                ),
                (Status::Cached, _) => ("cached".to_string(), String::new()),
                (Status::Running, _) => ("running elsewhere (locked)".to_string(), String::new()),
                (Status::Stopped(e), _) => (format!("stopped, not re-run: {e}"), String::new()),
                (Status::ProfileOnly(why), _) => {
                    (format!("profile stage only: {why}"), " (seconds)".into())
                }
                (Status::MustRun(why), None) => (
                    format!("must run: {why}"),
                    format!(
                        " (≤ {:.2e} particle-steps, ≤ {})",
                        s.particle_steps,
                        fmt_secs(s.particle_steps / tp)
                    ),
                ),
            };
            open = writeln!(
                out,
                "  {:>3}  {:<32} {:.12}  {txt}{cost}",
                s.index, s.label, s.sim_key
            )
            .is_ok();
        },
    );
    if !headed {
        open = header(&mut out, sum.n_points);
    }
    let cost = TodoCost::new(sum.n_todo, sum.particle_steps, sum.longest, cache)
        .with_waves(sum.waves.clone());
    let jobs = jobs_default(jobs);
    let mut lines = Vec::new();
    if sum.n_listed < sum.n_points {
        lines.push(format!(
            "  … {} more point(s) not listed (--all lists every point, --limit N the first N)",
            sum.n_points - sum.n_listed
        ));
    }
    let wall = cost.wall_s(jobs);
    lines.push(format!(
        "{} cached, {} running elsewhere, {} stopped earlier, {} profile-only, {} simulation(s) to run: ≤ {:.2e} particle-steps, ≤ {}, ≤ {} wall time with {jobs} job(s) at {tp:.2e} particle-steps/s per job ({})",
        sum.n_cached,
        sum.n_running,
        sum.n_stopped,
        sum.n_profile,
        cost.n_todo,
        cost.particle_steps,
        fmt_cpu(cost.cpu_hours),
        fmt_secs(wall),
        cost.source
    ));
    if cost.cpu_hours > max_cpu_hours {
        lines.push(format!(
            "above study.max_cpu_hours = {max_cpu_hours}: `granstudy run` will ask for --yes"
        ));
    }
    for l in lines {
        if !open || writeln!(out, "{l}").is_err() {
            break;
        }
    }
    Ok(())
}

/// `granstudy report`: the outputs and the report from the cache only.
pub(super) fn report(cli: &Globals, cache: &Cache, a: ReportArgs) -> Result<(), Failure> {
    let ReportArgs { manifest, strict } = a;
    let plan = Plan::load(&manifest)?;
    // A signal while the report is written: the new set is discarded, the old one kept, and the
    // user told so (a SIGTERM'd report used to exit silently; probe of session 17).
    let stop = stop_flag();
    let (dir, missing) =
        pipeline::report_study_until(&plan, cache, &cli.reports_dir, strict, true, &stop)
            .map_err(|e| match e {
                RunError::Interrupted { .. } => Failure {
                    code: 130,
                    msg: format!(
                        "interrupted: the report of study {} was not written; its previous outputs in {} are unchanged",
                        plan.manifest.study.name,
                        cli.reports_dir.join(&plan.manifest.study.name).display()
                    ),
                },
                e => run_err(e),
            })?;
    println!("wrote {}", dir.display());
    print_claims(&dir);
    if let Some(e) = pipeline::all_stopped_error(&plan, &dir, &missing) {
        println!(
            "FAILED: every point stopped, and re-running repeats each stop (a result of its spec, named in the report): {}",
            crate::report::join_missing(&missing, ", ")
        );
        return Err(run_err(e));
    }
    // Stops repeat on a re-run (a result of the spec): named apart from what a run computes.
    let (stopped, todo): (Vec<_>, Vec<_>) = missing.into_iter().partition(|m| m.stopped());
    if !stopped.is_empty() {
        println!(
            "FAILED: {} point(s) stopped, and re-running repeats each stop (a result of its spec, named in the report): {}",
            stopped.len(),
            crate::report::join_missing(&stopped, ", ")
        );
    }
    for l in missing_lines(&plan, &manifest, &todo) {
        println!("{l}");
    }
    Ok(())
}

/// The points without a result that a run computes: those merely not computed are counted, and
/// beyond 5 named as index ranges (a partial study listed 25 labels on one line); a corrupt
/// entry keeps its reason.
fn missing_lines(plan: &Plan, manifest: &Path, todo: &[MissingPoint]) -> Vec<String> {
    let (corrupt, later): (Vec<&MissingPoint>, Vec<&MissingPoint>) = todo
        .iter()
        .filter(|m| !m.stopped())
        .partition(|m| m.why != Missing::NotComputed);
    let join = |v: &[&MissingPoint]| {
        v.iter()
            .map(|m| m.to_string())
            .collect::<Vec<_>>()
            .join(", ")
    };
    let mut lines = Vec::new();
    if !later.is_empty() {
        // Up to 5 by their labels, more as index ranges.
        let which = if later.len() <= 5 {
            join(&later)
        } else {
            let idx: Vec<usize> = later.iter().map(|m| m.index).collect();
            format!("{}; `granstudy plan` lists them", index_ranges(&idx))
        };
        lines.push(format!(
            "missing: {} of {} point(s) not computed yet: {which} (run `granstudy run {}`)",
            later.len(),
            plan.points.len(),
            manifest.display()
        ));
    }
    if !corrupt.is_empty() {
        lines.push(format!(
            "missing, recomputed by the next run (`granstudy run {}`): {}",
            manifest.display(),
            join(&corrupt)
        ));
    }
    lines
}

/// "points 3, 5–9, 12" from ascending point indices.
fn index_ranges(idx: &[usize]) -> String {
    let word = if idx.len() == 1 { "point" } else { "points" };
    format!(
        "{word} {}",
        crate::study::slurm::fold_indices(idx, "–", ", ")
    )
}

/// `granstudy bench`: engine throughput, optionally against LAMMPS.
pub(super) fn bench(a: BenchArgs) -> Result<(), Failure> {
    let BenchArgs {
        lengths,
        particle_steps,
        repeats,
        warmup,
        threads,
        code_path,
        compare,
        lammps,
        lammps_dir,
        json,
    } = a;
    let cfg = crate::bench::BenchConfig {
        lengths,
        measure_particle_steps: particle_steps,
        repeats: repeats as usize,
        warmup_tau: warmup,
        threads: threads as usize,
        code_path,
        ..Default::default()
    };
    // An unsupported --code-path is refused before the scene is built and warmed up.
    if let Some(p) = code_path {
        let ok = crate::bench::supported_code_paths(&cfg)?;
        if !ok.contains(&p) {
            let names: Vec<&str> = ok.iter().map(|&q| code_path_name(q)).collect();
            return Err(Failure {
                code: 2,
                msg: format!(
                    "--code-path {}: not supported by this CPU; it supports: {}",
                    code_path_name(p),
                    names.join(", ")
                ),
            });
        }
    }
    if compare.is_some() {
        let dir = lammps_dir.unwrap_or_else(|| {
            std::env::temp_dir().join(format!("granstudy-lammps-{}", std::process::id()))
        });
        let (g, l) =
            crate::bench::compare_lammps(&cfg, &lammps, &dir, &mut |line| eprintln!("{line}"))
                .map_err(|msg| Failure { code: 1, msg })?;
        let ratio = g.median_particle_steps_per_s / l.median_particle_steps_per_s;
        if json {
            let v = serde_json::json!({"granstudy": g, "lammps": l, "ratio_median": ratio,
                    "deck": dir.join("in.granstudy")});
            println!("{}", serde_json::to_string_pretty(&v)?);
        } else {
            println!(
                    "N = {}, {} steps × {} repeats from the same state ({} thread(s) for granstudy, LAMMPS serial):",
                    g.n_particles, g.steps, g.repeats, g.threads
                );
            println!(
                    "  granstudy: best {:.2} M particle-steps/s, median {:.2} M (mean v_x at the end {:.3})",
                    g.particle_steps_per_s / 1e6,
                    g.median_particle_steps_per_s / 1e6,
                    g.vx_mean
                );
            println!(
                    "  LAMMPS:    best {:.2} M particle-steps/s, median {:.2} M (mean v_x at the end {:.3}; {})",
                    l.particle_steps_per_s / 1e6,
                    l.median_particle_steps_per_s / 1e6,
                    l.vx_mean,
                    l.version
                );
            println!(
                "  ratio granstudy/LAMMPS: {ratio:.2} (median), {:.2} (best); deck: {}",
                g.particle_steps_per_s / l.particle_steps_per_s,
                dir.join("in.granstudy").display()
            );
        }
        return Ok(());
    }
    let res = crate::bench::run_bench(&cfg, &mut |line| eprintln!("{line}"))?;
    if json {
        println!("{}", serde_json::to_string_pretty(&res)?);
    } else {
        let e3 =
            |x: f64, threads: usize| crate::bench::cpu_rate(x, threads, |x| format!("{x:.3e}"));
        for r in &res {
            println!(
                    "{}: N = {}, {} thread(s), {} path: wall {:.3e} particle-steps/s (median {:.3e}), CPU {} (median {}), {:.1} ns per particle-step, state {}",
                    r.name,
                    r.n_particles,
                    r.threads,
                    r.code_path,
                    r.particle_steps_per_s,
                    r.median_particle_steps_per_s,
                    e3(r.cpu_particle_steps_per_s, r.threads),
                    e3(r.cpu_median_particle_steps_per_s, r.threads),
                    r.ns_per_particle_step,
                    r.state_digest
                );
        }
    }
    Ok(())
}

/// The `--code-path` value of a code path.
fn code_path_name(p: crate::dem::CodePath) -> &'static str {
    use crate::dem::CodePath;
    match p {
        CodePath::Reference => "reference",
        CodePath::Scalar => "scalar",
        CodePath::Avx2 => "avx2",
        CodePath::Avx512 => "avx512",
    }
}

/// `granstudy theory`: kinetic-theory functions or a named model at one area fraction.
pub(super) fn theory(a: TheoryArgs) -> Result<(), Failure> {
    let TheoryArgs {
        nu,
        model,
        chi,
        chi_b,
        corr_c,
        theta,
        t,
        e,
        json,
    } = a;
    // Every refusal but a failed JSON write is about the arguments: exit 2, as other commands
    // refuse theirs (it was 1: probe of session 16).
    let out = theory_command(nu, model, chi, chi_b, corr_c, theta, t, e, json).map_err(|e| {
        let code = match e {
            crate::theory::kinetic::TheoryError::Json(_) => 1,
            _ => 2,
        };
        Failure {
            code,
            msg: e.to_string(),
        }
    })?;
    print!("{out}");
    Ok(())
}

/// `granstudy slurm`: the job array scripts, optionally submitted.
pub(super) fn slurm(cli: &Globals, cache: &Cache, a: SlurmArgs) -> Result<(), Failure> {
    let SlurmArgs {
        manifest,
        submit,
        out,
        throttle,
        time_factor,
        sbatch,
    } = a;
    let plan = Plan::load(&manifest)?;
    let tp = cost::throughput(cache);
    let opts = crate::study::slurm::SlurmOptions {
        cache_dir: cli.cache_dir.clone(),
        reports_dir: cli.reports_dir.clone(),
        out_dir: out.unwrap_or_else(|| PathBuf::from("slurm").join(&plan.manifest.study.name)),
        throttle,
        throughput: tp,
        time_factor,
        extra: sbatch,
    };
    let s = crate::study::slurm::write_scripts(&plan, &manifest, &opts)?;
    match &s.array {
        Some(a) => {
            println!(
                "wrote {} ({} point(s): {}, time limit {} per task) and {}",
                a.display(),
                s.points.len(),
                index_ranges(&s.points),
                s.time_limit,
                s.report.display()
            );
            let biggest = s.points.iter().copied().max().unwrap_or(0);
            if biggest >= crate::study::slurm::DEFAULT_MAX_ARRAY_SIZE {
                eprintln!(
                    "note: the largest array index is {biggest}; Slurm refuses indices ≥ its MaxArraySize (default {}): check `scontrol show config | grep MaxArraySize`",
                    crate::study::slurm::DEFAULT_MAX_ARRAY_SIZE
                );
            }
        }
        None => println!(
            "every point is cached or running; wrote only {}",
            s.report.display()
        ),
    }
    if submit {
        let dep = match &s.array {
            Some(a) => {
                let id = crate::study::slurm::sbatch(a, None)?;
                println!("submitted array job {id}");
                Some(id)
            }
            None => None,
        };
        let rid = crate::study::slurm::sbatch(&s.report, dep.as_deref())?;
        println!("submitted report job {rid}");
    }
    Ok(())
}

/// An entry's parameters for `cache ls`: the contract's θ, H, bc, then what tells runs of one
/// study apart (seed, L, μ, e_p, start, averaging), numbers as `plan` writes them (22, not 22.0;
/// θ/H/bc alone made replicas and μ sweeps look identical: probe of session 16).
fn spec_label(m: &cache::Meta) -> String {
    let s = &m.spec;
    let fields = [
        ("theta_deg", "scene", "theta_deg"),
        ("H", "scene", "H"),
        ("bc", "scene", "bc"),
        ("L", "scene", "L"),
        ("seed", "scene", "seed"),
        ("mu", "model", "mu"),
        ("e", "model", "restitution"),
        ("start", "scene", "start"),
        ("average", "run", "average"),
    ];
    fields
        .iter()
        .filter_map(|(name, sec, key)| {
            let c = crate::study::plan::coord_in(s, &format!("{sec}.{key}"))?;
            Some(format!("{name}={c}"))
        })
        .collect::<Vec<_>>()
        .join(" ")
}

pub(super) fn cache_cmd(cache: &Cache, action: CacheAction) -> Result<(), Failure> {
    match action {
        CacheAction::Ls => {
            let es = cache.entries();
            let mut total = 0;
            for e in &es {
                total += e.bytes;
                match &e.meta {
                    Some(m) => println!(
                        "{:<8} {:.16}  {:>8.2} MB  {:>8.1} s  {}",
                        e.stage.dir(),
                        e.key,
                        e.bytes as f64 / 1e6,
                        m.wall_s,
                        spec_label(m)
                    ),
                    None => println!(
                        "{:<8} {:.16}  {:>8.2} MB  (no meta.json: incomplete or corrupt)",
                        e.stage.dir(),
                        e.key,
                        e.bytes as f64 / 1e6
                    ),
                }
            }
            println!(
                "{} entries, {:.1} MB in {}",
                es.len(),
                total as f64 / 1e6,
                cache.root.display()
            );
            Ok(())
        }
        CacheAction::Verify => {
            let n = cache.entries().len();
            let bad = cache.verify_all();
            for (e, msg) in &bad {
                println!("CORRUPT {} {}: {msg}", e.stage.dir(), e.key);
            }
            let records = cache.unreadable_failures();
            for (p, why) in &records {
                println!(
                    "UNREADABLE failure record {}: {why} (read as absent: `granstudy run` runs the point again)",
                    p.display()
                );
            }
            println!(
                "{n} entries verified, {} corrupt; {} unreadable failure record(s)",
                bad.len(),
                records.len()
            );
            if bad.is_empty() && records.is_empty() {
                Ok(())
            } else {
                Err(Failure {
                    code: 1,
                    msg: format!(
                        "{} corrupt cache entr(y/ies) and {} unreadable failure record(s); `granstudy run` recomputes them",
                        bad.len(),
                        records.len()
                    ),
                })
            }
        }
        CacheAction::Gc { manifests, dry_run } => {
            let out = gc::collect(cache, &manifests, dry_run).map_err(|e| Failure {
                code: if matches!(e, gc::GcError::NoManifest) {
                    2
                } else {
                    1
                },
                msg: e.to_string(),
            })?;
            if dry_run {
                for it in &out.items {
                    println!(
                        "would remove {} ({:.2} MB)",
                        it.path.display(),
                        it.bytes as f64 / 1e6
                    );
                }
                println!(
                    "would remove {} item(s), {:.1} MB; keeping the points of {}",
                    out.items.len(),
                    out.bytes as f64 / 1e6,
                    manifest_list(&out.manifests)
                );
                return Ok(());
            }
            for it in &out.items {
                println!("removed {}", it.path.display());
            }
            println!(
                "removed {} item(s) ({} entr(y/ies)), {:.1} MB; kept the points of {}",
                out.items.len(),
                out.items.iter().filter(|i| i.entry.is_some()).count(),
                out.bytes as f64 / 1e6,
                manifest_list(&out.manifests)
            );
            Ok(())
        }
    }
}

/// "3 manifest(s): studies/a.toml, studies/b.toml, …" (at most 8 named).
fn manifest_list(m: &[PathBuf]) -> String {
    let mut names: Vec<String> = m.iter().take(8).map(|p| p.display().to_string()).collect();
    if m.len() > 8 {
        names.push(format!("… {} more", m.len() - 8));
    }
    format!("{} manifest(s): {}", m.len(), names.join(", "))
}

/// The report's claims table (claims.txt) on stdout, the verdicts coloured on a terminal and
/// plain otherwise; nothing when the report has none.
fn print_claims(report_dir: &std::path::Path) {
    use std::io::IsTerminal;
    let Ok(text) = std::fs::read_to_string(report_dir.join("claims.txt")) else {
        return;
    };
    let tty = std::io::stdout().is_terminal();
    // claims.txt keeps every cell whole; on stdout a line is cut at 160 characters with "…".
    for line in text.lines() {
        let cut;
        let line = if line.chars().count() > 160 {
            cut = line.chars().take(159).collect::<String>() + "…";
            cut.as_str()
        } else {
            line
        };
        let colour = if !tty {
            None
        } else if line.starts_with("NOT CONFIRMED") {
            Some("31")
        } else if line.starts_with("CONFIRMED") {
            Some("32")
        } else if line.starts_with("NOT EVALUATED") || line.starts_with("PARTLY") {
            Some("33")
        } else {
            None
        };
        match colour {
            Some(c) => {
                let (v, rest) = line.split_at(line.find("  ").unwrap_or(line.len()));
                println!("\x1b[{c}m{v}\x1b[0m{rest}");
            }
            None => println!("{line}"),
        }
    }
}

/// The `theory` subcommand: the Table I report, or a named model with `--model`.
#[allow(clippy::too_many_arguments)]
fn theory_command(
    nu: f64,
    model: Option<String>,
    chi: Option<f64>,
    chi_b: Option<f64>,
    corr_c: Option<f64>,
    theta: Option<f64>,
    t: Option<f64>,
    e: Option<f64>,
    json: bool,
) -> Result<String, crate::theory::kinetic::TheoryError> {
    use crate::theory::{kinetic, models};
    let Some(name) = model else {
        if chi.or(chi_b).or(corr_c).or(theta).is_some() {
            return Err(kinetic::TheoryError::Model(
                "--chi, --chi-b, --corr-c and --theta need --model".into(),
            ));
        }
        return kinetic::cli_report(nu, t, e, json);
    };
    let m = models::Model::parse(&name, chi, chi_b, corr_c)?;
    let mut p = kinetic::KineticParams::default();
    if let Some(t) = t {
        p.t = t;
    }
    if let Some(e) = e {
        p.e_p = e;
    }
    p.validate()?;
    kinetic::usable(&kinetic::coefficients(nu, &p)?, &p)?;
    models::cli_report(&m, nu, theta, &p, json)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn point_indices_are_shown_as_ranges() {
        assert_eq!(index_ranges(&[4]), "point 4");
        assert_eq!(index_ranges(&[5, 7, 8, 9, 29]), "points 5, 7–9, 29");
        assert_eq!(index_ranges(&[0, 1, 3, 4]), "points 0–1, 3–4");
    }

    #[test]
    fn sub_second_bounds_and_small_cpu_times_keep_a_digit() {
        assert_eq!(fmt_secs(0.0), "0 s");
        assert_eq!(fmt_secs(0.3), "1 s");
        assert_eq!(fmt_secs(90.0), "90 s");
        assert_eq!(fmt_cpu(2.34), "2.3 CPU-hours");
        assert_eq!(fmt_cpu(0.05), "3 CPU-minutes");
        assert_eq!(fmt_cpu(0.1 / 3600.0), "1 CPU-second");
        assert_eq!(fmt_cpu(40.0 / 3600.0), "40 CPU-seconds");
    }
}
