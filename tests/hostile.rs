//! What a careless or hostile user tries, as tables: each case must end in a clear refusal (file,
//! line, key, value, allowed range) before anything is computed, a prompt stop, or a correct
//! result — never a panic, a hang, a bad cache entry or a half-written output.
//! Groups: manifest validation, plan scale, stopping, cache integrity, slurm injection, CLI
//! messages, outputs all-or-nothing.
mod common;
use common::*;
use granstudy::cache::{self, Cache, Stage};
use granstudy::pipeline;
use granstudy::study::manifest::caps;
use granstudy::study::simulate::{run_sim, run_sim_until, SimState};
use granstudy::study::{checkpoint, runner, Manifest, ManifestError, Plan, RunSpec};
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

const HEAD: &str = "[study]\nname = \"t\"\n";

fn parse(body: &str) -> Result<Manifest, ManifestError> {
    Manifest::parse(Path::new("studies/bad.toml"), format!("{HEAD}{body}"))
}

fn gs(dir: &Path, args: &[&str]) -> Output {
    command(dir, args).output().unwrap()
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).to_string()
}

fn stdout(o: &Output) -> String {
    String::from_utf8_lossy(&o.stdout).to_string()
}

/// A temporary directory holding `study.toml` with `text`.
fn study(text: &str) -> (tempfile::TempDir, PathBuf) {
    let d = tempfile::tempdir().unwrap();
    let p = d.path().join("study.toml");
    std::fs::write(&p, text).unwrap();
    (d, p)
}

/// Complete entries (with meta.json) of a cache.
/// The names in a directory (read_dir order: compare with one-element lists or sort first).
fn names_in(dir: &Path) -> Vec<String> {
    std::fs::read_dir(dir)
        .unwrap()
        .flatten()
        .map(|e| e.file_name().to_string_lossy().to_string())
        .collect()
}

fn complete_entries(cache_dir: &Path) -> usize {
    Cache::new(cache_dir)
        .entries()
        .iter()
        .filter(|e| e.meta.is_some())
        .count()
}

// ---------------------------------------------------------------------------------------------
// Manifest validation

#[test]
fn manifest_values_out_of_range_or_too_costly_are_refused_with_file_line_key_and_range() {
    let long_name = "x".repeat(caps::NAME_LEN + 1);
    let name_body = format!("[study]\nname = \"{long_name}\"\n");
    // (case, manifest after the [study] header, line, key, words the message must contain)
    let cases: &[(&str, &str, usize, &str, &[&str])] = &[
        (
            "L = 1e9 (N = 1e10)",
            "[scene]\nL = 1e9\n",
            4,
            "scene.L",
            &["1000000000", "[4, 100000]"],
        ),
        (
            "average = 1e30: step cap",
            "[run]\naverage = 1e30\n",
            4,
            "run.average",
            &["1e30", "steps", "1e9"],
        ),
        (
            "dt = 1e-30: step cap names dt",
            "[run]\ndt = 1e-30\n",
            4,
            "run.dt",
            &["1e-30", "steps", "at most 1e9"],
        ),
        (
            "dt = 1: the documented range (0, 1)",
            "[run]\ndt = 1.0\n",
            4,
            "run.dt",
            &["(0, 1)"],
        ),
        (
            "transient_max = 1e12 with auto transient",
            "[run]\ntransient_max = 1e12\n",
            4,
            "run.transient_max",
            &["steps"],
        ),
        (
            "transient = inf",
            "[run]\ntransient = inf\n",
            4,
            "run.transient",
            &["inf"],
        ),
        (
            "H = 1e5 with L = 20: N = 2e6 disks",
            "[scene]\nH = 100000\n",
            4,
            "scene.H",
            &["N = round(H·L)", "1e6"],
        ),
        (
            "particle-step cap",
            "[scene]\nH = 50\nL = 2000\n[run]\ndt = 1e-5\n",
            7,
            "run.dt",
            &["particle-steps", "1e13"],
        ),
        (
            "dy_fine = 1e-9: slab cap",
            "[measure]\ndy_fine = 1e-9\ndy = 1e-9\n",
            4,
            "measure.dy_fine",
            &["slabs", "1e5"],
        ),
        (
            "series_dt = dt over 13000 τ",
            "[run]\nseries_dt = 1e-4\naverage = 10000.0\n",
            4,
            "run.series_dt",
            &["time-series samples", "1e7"],
        ),
        (
            "snapshot_dt = dt",
            "[run]\nsnapshot_dt = 1e-4\n",
            4,
            "run.snapshot_dt",
            &["disk states", "1e8"],
        ),
        (
            "2e6 blocks",
            "[run]\ndt = 1e-3\nblock = 0.05\naverage = 100000.0\n",
            5,
            "run.block",
            &["blocks", "1e6"],
        ),
        (
            "max_cpu_hours = -1",
            "max_cpu_hours = -1.0\n",
            3,
            "study.max_cpu_hours",
            &["-1", "> 0"],
        ),
        (
            "duplicate key",
            "[scene]\nH = 10\nH = 20\n",
            5,
            "scene.H",
            &["duplicate key"],
        ),
        (
            "unquoted dotted grid key",
            "[grid]\nscene.theta_deg = [20.0, 22.0]\n",
            4,
            "scene.theta_deg",
            &["quoted", "\"scene.theta_deg\""],
        ),
        (
            "exclude of the wrong type",
            "[grid]\n\"scene.theta_deg\" = [20.0, 22.0]\nexclude = [{ \"scene.theta_deg\" = \"x\" }]\n",
            5,
            "scene.theta_deg",
            &["string", "float", "match no point"],
        ),
        (
            "exclude matching nothing",
            "[grid]\n\"scene.theta_deg\" = [20.0, 22.0]\nexclude = [{ \"scene.theta_deg\" = 21.0 }]\n",
            5,
            "scene.theta_deg",
            &["21", "20, 22", "match no point"],
        ),
        (
            "grid of 8e6 points",
            &format!(
                "[grid]\n\"scene.seed\" = [{}]\n\"model.mu\" = [{}]\n\"scene.theta_deg\" = [{}]\n",
                (0..200).map(|i| i.to_string()).collect::<Vec<_>>().join(","),
                (0..200).map(|i| format!("0.{i:03}")).collect::<Vec<_>>().join(","),
                (0..200).map(|i| format!("20.{i:03}")).collect::<Vec<_>>().join(","),
            ),
            4,
            "grid",
            &["8000000", "at most 2000000"],
        ),
        (
            "seed = -1: the range, not serde's u64 (probe of session 15)",
            "[scene]\nseed = -1\n",
            4,
            "scene.seed",
            &["-1", "a whole number in 0..="],
        ),
        (
            "a list in a grid list: its place counted from 1, not an index",
            "[grid]\n\"scene.theta_deg\" = [20.0, [1.0]]\n",
            4,
            "scene.theta_deg",
            &["value 2 of the list", "not array"],
        ),
        (
            "a table key swept as a list: where a table may be given",
            "[grid]\n\"scene.theta_deg\" = [20.0]\n\"run.target\" = [\"a\"]\n",
            5,
            "run.target",
            &["is a table", "include entry"],
        ),
        (
            "an include equal to a product point but for run.replicas: its replica 0 counted twice (probe of session 16)",
            "[grid]\n\"scene.theta_deg\" = [22.0]\ninclude = [{ \"scene.theta_deg\" = 22.0, \"run.replicas\" = 2 }]\n",
            5,
            "grid.include",
            &["include #1 equals a product point", "run.replicas (2 against 1)"],
        ),
        (
            "two includes equal but for run.replicas",
            "[grid]\n\"scene.theta_deg\" = [22.0]\ninclude = [{ \"scene.theta_deg\" = 23.0 }, { \"scene.theta_deg\" = 23.0, \"run.replicas\" = 3 }]\n",
            5,
            "grid.include",
            &["include #2 equals include #1", "(3 against 1)"],
        ),
        (
            "a base value refused at one grid point names the point (probe of session 16)",
            "[run]\naverage = \"auto\"\ntarget = { nu = 0.1 }\nblock = 1.0\n[grid]\n\"run.average\" = [100.0, \"auto\"]\n",
            5,
            "run.target",
            &["used only with run.average = \"auto\"", "(at the grid point run.average = 100)"],
        ),
        (
            "NUL byte",
            "[scene]\nH = 1\0\n",
            4,
            "(document)",
            &["NUL"],
        ),
    ];
    for (name, body, line, key, words) in cases {
        let e = match parse(body) {
            Ok(_) => panic!("case `{name}`: accepted"),
            Err(e) => e,
        };
        let msg = e.to_string();
        assert!(
            msg.starts_with("studies/bad.toml:"),
            "case `{name}`: no file: {msg}"
        );
        assert_eq!(e.line(), Some(*line), "case `{name}`: {msg}");
        assert!(msg.contains(&format!("`{key}`")), "case `{name}`: {msg}");
        for w in *words {
            assert!(msg.contains(w), "case `{name}`: `{w}` missing from `{msg}`");
        }
    }
    let e = Manifest::parse(Path::new("m.toml"), name_body).unwrap_err();
    assert!(
        e.to_string().contains("`study.name`") && e.to_string().contains("64"),
        "{e}"
    );
}

#[test]
fn include_then_exclude_removes_the_point_and_values_compare_numerically() {
    let m = parse(
        "[grid]\n\"scene.H\" = [10, 20]\n\"scene.theta_deg\" = [20.0, 22.0]\n\
         include = [{ \"scene.H\" = 30, \"scene.theta_deg\" = 22.0 }, { \"scene.H\" = 40 }]\n\
         exclude = [{ \"scene.theta_deg\" = 22.0, \"scene.H\" = 30 }, { \"scene.H\" = 20.0 }]\n",
    )
    .unwrap();
    let got: Vec<(f64, f64)> = m
        .points()
        .map(|p| (p.sections.scene.h, p.sections.scene.theta_deg))
        .collect();
    // The first include is excluded (after include, as documented); H = 20.0 excludes the H = 20
    // points; the second include (θ from the base, 22) stays.
    assert_eq!(got, [(10.0, 20.0), (10.0, 22.0), (40.0, 22.0)]);
}

#[test]
fn oversized_deep_and_binary_manifest_files_are_refused_without_a_crash() {
    let d = tempfile::tempdir().unwrap();
    // 2 MB of comments: refused by size before parsing.
    let big = d.path().join("big.toml");
    let mut text = String::from(HEAD);
    while text.len() < 2 << 20 {
        text.push_str("# padding padding padding padding padding padding padding padding\n");
    }
    std::fs::write(&big, &text).unwrap();
    let e = Manifest::load(&big).unwrap_err().to_string();
    assert!(e.contains("big.toml") && e.contains("1 MiB"), "{e}");
    // Deeply nested arrays inside the size cap: an error, not a stack overflow.
    let deep = format!(
        "{HEAD}[grid]\n\"scene.H\" = {}10{}\n",
        "[".repeat(200_000),
        "]".repeat(200_000)
    );
    assert!(Manifest::parse(Path::new("deep.toml"), deep).is_err());
    // Not text at all.
    let bin = d.path().join("bin.toml");
    std::fs::write(&bin, [0xff, 0xfe, 0x00, 0x41]).unwrap();
    assert!(Manifest::load(&bin).is_err());
}

// ---------------------------------------------------------------------------------------------
// Plan scale

#[test]
fn plan_of_a_large_grid_prints_a_summary_not_every_line() {
    let vals = |n: usize, f: &dyn Fn(usize) -> String| (0..n).map(f).collect::<Vec<_>>().join(", ");
    let text = format!(
        "[study]\nname = \"big\"\n[scene]\nL = 10.0\n[run]\ntransient = 5.0\naverage = 10.0\nblock = 1.0\n\
         [grid]\n\"scene.theta_deg\" = [{}]\n\"scene.H\" = [{}]\n\"scene.seed\" = [{}]\n",
        vals(40, &|i| format!("{:.2}", 20.0 + i as f64 * 0.01)),
        vals(25, &|i| (10 + i).to_string()),
        vals(20, &|i| i.to_string()),
    );
    let (d, p) = study(&text);
    let plan = Plan::load(&p).unwrap();
    assert_eq!(plan.points.len(), 20_000);
    let o = gs(d.path(), &["plan", p.to_str().unwrap(), "--limit", "5"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let out = stdout(&o);
    assert!(out.lines().count() <= 10, "{out}");
    assert!(out.contains("20000 point(s)"), "{out}");
    assert!(out.contains("19995 more point(s) not listed"), "{out}");
    assert!(out.contains("20000 simulation(s) to run"), "{out}");
    assert!(out.contains("CPU-hours"), "{out}");
}

// ---------------------------------------------------------------------------------------------
// Stopping

/// The smoke point with events far apart: a stop between two series samples must still be seen
/// within a bounded chunk of steps.
fn sparse_events_text(dt: &str, transient: &str, every: &str) -> String {
    smoke_text()
        .replace("dt = 1e-4", &format!("dt = {dt}"))
        .replace("transient = 5.0", &format!("transient = {transient}"))
        .replace("series_dt = 0.1", &format!("series_dt = {every}"))
        .replace("snapshot_dt = 2.0", &format!("snapshot_dt = {every}"))
        .replace("[22.0, 24.0]", "[22.0]")
}

#[test]
fn a_stop_between_series_samples_checkpoints_there_and_resumes_bit_identically() {
    let (_d, p) = study(&sparse_events_text("1e-4", "5.0", "5.0"));
    let spec: RunSpec = Plan::load(&p).unwrap().points[0].spec.clone();
    let clean = run_sim(&spec, None, &mut |_, _| true).unwrap();
    // Flag set from the start: the run stops after its first chunk, before the first series
    // sample (5 τ = 50000 steps), and hands that state to the hook.
    let stop = AtomicBool::new(true);
    let mut saved: Option<(u64, Vec<u8>)> = None;
    let r = run_sim_until(
        &spec,
        None,
        &mut |p, st: &SimState| {
            saved = Some((p.steps, checkpoint::encode_state(st)));
            false
        },
        Some(&stop),
        1,
    );
    assert!(r.is_err());
    let (steps, bytes) = saved.expect("the hook saw the stop");
    assert!(steps > 0 && steps < 50_000, "stopped at step {steps}");
    let state = checkpoint::decode_state(&bytes, &spec).unwrap();
    stop.store(false, Ordering::SeqCst);
    // Resumed on two engine threads: the same bits as the clean one-thread run.
    let resumed = run_sim_until(&spec, Some(state), &mut |_, _| true, Some(&stop), 2).unwrap();
    assert_tables_bitwise(
        &clean.samples.to_table(),
        &resumed.samples.to_table(),
        "samples",
    );
    assert_eq!(clean.series.len(), resumed.series.len());
    for (a, b) in clean.series.iter().zip(&resumed.series) {
        assert_eq!(format!("{a:?}"), format!("{b:?}"));
    }
    assert_eq!(clean.steps, resumed.steps);
    assert_eq!(
        format!("{:?}", clean.snapshots.last().unwrap().particles),
        format!("{:?}", resumed.snapshots.last().unwrap().particles)
    );
}

fn signal(pid: u32, sig: &str) {
    let ok = Command::new("kill")
        .args([&format!("-{sig}"), &pid.to_string()])
        .status()
        .unwrap()
        .success();
    assert!(ok, "kill -{sig} {pid}");
}

/// Wait for a child at most `limit`; kill it (and fail) past that.
fn wait_at_most(child: &mut std::process::Child, limit: Duration, what: &str) -> (i32, Duration) {
    let t0 = Instant::now();
    loop {
        if let Some(s) = child.try_wait().unwrap() {
            return (s.code().unwrap_or(-1), t0.elapsed());
        }
        if t0.elapsed() > limit {
            let _ = child.kill();
            let _ = child.wait();
            panic!("{what}: still running {limit:?} after the signal");
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// Start `granstudy run` on `manifest` and return once its first point has started simulating
/// (the "start <point>" progress line), so a signal sent next lands inside the simulation however
/// fast the engine is. stderr goes on being drained by a thread.
fn spawn_running(dir: &Path, cache_dir: &Path, manifest: &Path) -> std::process::Child {
    use std::io::BufRead;
    let mut child = Command::new(BIN)
        .current_dir(dir)
        .args(["--cache-dir", cache_dir.to_str().unwrap()])
        .args(["run", manifest.to_str().unwrap(), "--plain", "--jobs", "1"])
        .env_remove("GRANSTUDY_FINGERPRINT_SALT")
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let err = child.stderr.take().unwrap();
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        for line in std::io::BufReader::new(err).lines().map_while(Result::ok) {
            if line.starts_with("start ") {
                let _ = tx.send(());
            }
        }
    });
    rx.recv_timeout(Duration::from_secs(30))
        .expect("the run started a simulation");
    std::thread::sleep(Duration::from_millis(200));
    child
}

#[test]
fn sigterm_stops_a_run_between_distant_series_samples_promptly_with_exit_130() {
    // dt = 2e-5, samples every 50 τ: 2.5e6 steps of 100 disks (2.5e8 particle-steps, several
    // seconds) before the first one; the signal comes before it.
    let (d, p) = study(&sparse_events_text("2e-5", "100.0", "50.0"));
    let cache_dir = d.path().join("cache");
    let mut child = spawn_running(d.path(), &cache_dir, &p);
    signal(child.id(), "TERM");
    // Within a bounded chunk (≈ 0.1 s of work) plus the checkpoint; before, it ran on to the
    // next series sample, several seconds away.
    let (code, took) = wait_at_most(&mut child, Duration::from_secs(20), "run");
    assert_eq!(code, 130);
    assert!(took < Duration::from_secs(3), "took {took:?} to stop");
    assert_eq!(
        complete_entries(&cache_dir),
        0,
        "no entry may look complete"
    );
    let key = granstudy::study::keys::sim_key(&Plan::load(&p).unwrap().points[0].spec);
    assert!(
        checkpoint::path(&Cache::new(&cache_dir), &key).exists(),
        "the stop writes a checkpoint where it stopped"
    );
}

#[test]
fn two_signals_end_the_run_with_130_and_the_next_run_ends_as_an_uninterrupted_one() {
    // Two TERMs 20 ms apart, while the run is inside a chunk of steps: the first asks for a polite
    // stop (finish the chunk, write a checkpoint), the second ends the process at once
    // (`std::process::exit(130)`) wherever the first had got to, possibly in the middle of the
    // checkpoint write. Since the polite stop is itself prompt, what this checks is that an abort
    // at any such moment leaves a cache the next run can use: exit 130, no entry that looks
    // complete, and a re-run equal bit for bit to a run never interrupted.
    let (d, p) = study(&sparse_events_text("2e-5", "100.0", "50.0"));
    let cache_dir = d.path().join("cache");
    let mut child = spawn_running(d.path(), &cache_dir, &p);
    signal(child.id(), "TERM");
    std::thread::sleep(Duration::from_millis(20));
    signal(child.id(), "TERM");
    let (code, took) = wait_at_most(&mut child, Duration::from_secs(20), "run");
    assert_eq!(code, 130);
    assert!(took < Duration::from_secs(3), "took {took:?} to end");
    assert_eq!(
        complete_entries(&cache_dir),
        0,
        "no entry may look complete"
    );
    // Whatever the abort left (a checkpoint, a temporary directory, nothing), the next run must
    // complete and give exactly the result of a run that was never interrupted.
    let spec = Plan::load(&p).unwrap().points[0].spec.clone();
    let key = granstudy::study::keys::sim_key(&spec);
    let again = gs(
        d.path(),
        &[
            "--cache-dir",
            cache_dir.to_str().unwrap(),
            "run",
            p.to_str().unwrap(),
            "--plain",
            "--no-report",
        ],
    );
    assert!(again.status.success(), "re-run failed: {}", stderr(&again));
    let clean_dir = d.path().join("clean");
    let clean = gs(
        d.path(),
        &[
            "--cache-dir",
            clean_dir.to_str().unwrap(),
            "run",
            p.to_str().unwrap(),
            "--plain",
            "--no-report",
        ],
    );
    assert!(
        clean.status.success(),
        "clean run failed: {}",
        stderr(&clean)
    );
    let samples = |dir: &Path| {
        granstudy::store::read_table(
            &Cache::new(dir)
                .entry_dir(Stage::Sim, &key)
                .join("samples.parquet"),
        )
        .unwrap()
    };
    assert_tables_bitwise(
        &samples(&clean_dir),
        &samples(&cache_dir),
        "samples after abort",
    );
}

#[test]
fn sigint_ends_the_wait_for_another_process_lock_with_exit_130() {
    let text = smoke_text().replace("[22.0, 24.0]", "[22.0]");
    let (d, p) = study(&text);
    let cache_dir = d.path().join("cache");
    let c = Cache::new(&cache_dir);
    let key = granstudy::study::keys::sim_key(&Plan::load(&p).unwrap().points[0].spec);
    // This test process plays the other runner: it holds the entry's lock throughout.
    let _held = c.try_lock(Stage::Sim, &key).unwrap().expect("free");
    let mut child = Command::new(BIN)
        .current_dir(d.path())
        .args(["--cache-dir", cache_dir.to_str().unwrap()])
        .args(["run", p.to_str().unwrap(), "--plain"])
        .env_remove("GRANSTUDY_FINGERPRINT_SALT")
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    std::thread::sleep(Duration::from_millis(1500));
    signal(child.id(), "INT");
    let (code, took) = wait_at_most(&mut child, Duration::from_secs(10), "waiting run");
    assert_eq!(code, 130);
    assert!(took < Duration::from_secs(3), "took {took:?}");
    assert_eq!(complete_entries(&cache_dir), 0);
    assert!(!d.path().join("reports").join("smoke").exists());
}

// ---------------------------------------------------------------------------------------------
// Cache integrity

#[test]
fn unmeasurable_studies_are_refused_before_any_entry_is_written() {
    for (what, from, to) in [
        ("average 1e30", "average = 10.0", "average = 1e30"),
        ("dt 1e-30", "dt = 1e-4", "dt = 1e-30"),
        ("L 1e9", "L = 10.0", "L = 1e9"),
    ] {
        let (d, p) = study(&smoke_text().replace(from, to));
        for cmd in ["plan", "run"] {
            let o = gs(d.path(), &["--cache-dir", "c", cmd, p.to_str().unwrap()]);
            assert!(!o.status.success(), "{what}: {cmd} accepted it");
            let e = stderr(&o);
            assert!(
                e.contains("study.toml:") && e.contains("at most") || e.contains("100000"),
                "{what}: {e}"
            );
        }
        assert!(
            !d.path().join("c").join("sim").exists(),
            "{what}: a cache entry was started"
        );
    }
}

// ---------------------------------------------------------------------------------------------
// Slurm injection

#[test]
fn slurm_options_out_of_range_or_with_control_characters_are_refused() {
    let (d, p) = study(&smoke_text());
    let m = p.to_str().unwrap();
    let cases: &[(&str, &[&str], &str)] = &[
        ("throttle 0", &["--throttle", "0"], "throttle"),
        ("time-factor 0", &["--time-factor", "0"], "time-factor"),
        ("time-factor -3", &["--time-factor", "-3"], "time-factor"),
        ("time-factor nan", &["--time-factor", "nan"], "time-factor"),
        ("time-factor inf", &["--time-factor", "inf"], "time-factor"),
        (
            "time-factor 1e300",
            &["--time-factor", "1e300"],
            "time-factor",
        ),
        (
            "sbatch with a newline",
            &["--sbatch=--comment=x\ntouch pwned"],
            "control character",
        ),
        (
            "sbatch with NUL-like control",
            &["--sbatch=--comment=\u{1b}[2J"],
            "control character",
        ),
        ("sbatch not an option", &["--sbatch=touch pwned"], "start"),
    ];
    for (name, args, word) in cases {
        let out = d.path().join("slurm-out");
        let mut a = vec!["slurm", m, "--out", out.to_str().unwrap()];
        a.extend_from_slice(args);
        let o = gs(d.path(), &a);
        assert_eq!(o.status.code(), Some(2), "case `{name}`: {}", stderr(&o));
        assert!(stderr(&o).contains(word), "case `{name}`: {}", stderr(&o));
        assert!(
            !out.join("array.sh").exists(),
            "case `{name}`: a script was written"
        );
    }
    // An output directory whose name holds a newline would break the #SBATCH --output line.
    let bad = d.path().join("a\nb");
    let o = gs(d.path(), &["slurm", m, "--out", bad.to_str().unwrap()]);
    assert!(!o.status.success());
    assert!(stderr(&o).contains("control character"), "{}", stderr(&o));
    assert!(!d.path().join("pwned").exists());
}

#[test]
fn slurm_scripts_quote_what_they_are_given() {
    let (d, p) = study(&smoke_text());
    let out = d.path().join("dir with 'quote' and $HOME");
    let o = gs(
        d.path(),
        &[
            "slurm",
            p.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
            "--sbatch=--comment=a b';touch pwned;'",
        ],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    for script in ["array.sh", "report.sh"] {
        let text = std::fs::read_to_string(out.join(script)).unwrap();
        // Only comments/#SBATCH lines, `set`, `cd` and `exec`: nothing else can run.
        for line in text.lines() {
            assert!(
                line.starts_with('#')
                    || line.starts_with("set -euo pipefail")
                    || line.starts_with("cd '")
                    || line.starts_with("exec '"),
                "{script}: unexpected line {line:?}"
            );
        }
        assert!(
            text.contains("#SBATCH '--comment=a b'\\'';touch pwned;'\\'''\n"),
            "{script}: {text}"
        );
        // The shell parses it.
        let ok = Command::new("bash")
            .arg("-n")
            .arg(out.join(script))
            .status()
            .unwrap()
            .success();
        assert!(ok, "{script} is not valid shell");
    }
    // Submitting the array is the confirmation of its cost: tasks do not stop at the prompt.
    let array = std::fs::read_to_string(out.join("array.sh")).unwrap();
    assert!(array.contains("--plain --yes\n"), "{array}");
    // Library callers are checked too.
    let plan = Plan::load(&p).unwrap();
    for tf in [0.0, -3.0, f64::NAN, f64::INFINITY, 1e300] {
        let opts = granstudy::study::slurm::SlurmOptions {
            cache_dir: d.path().join("c"),
            reports_dir: d.path().join("r"),
            out_dir: d.path().join("lib-out"),
            throttle: 4,
            throughput: 3e7,
            time_factor: tf,
            extra: vec![],
        };
        assert!(
            granstudy::study::slurm::write_scripts(&plan, &p, &opts).is_err(),
            "{tf}"
        );
    }
}

// ---------------------------------------------------------------------------------------------
// CLI messages

#[test]
fn cli_options_give_range_errors_not_parser_confusion() {
    let (d, p) = study(&smoke_text());
    let m = p.to_str().unwrap();
    std::fs::write(d.path().join("a-file"), "").unwrap();
    // (case, args, exit code, words in stderr, words that must not appear)
    type Case<'a> = (&'a str, &'a [&'a str], i32, &'a [&'a str], &'a [&'a str]);
    let cases: &[Case] = &[
        (
            "run --cache-dir <a file>",
            &["--cache-dir", "a-file", "run", m],
            2,
            &["--cache-dir a-file", "not a directory"],
            &[],
        ),
        (
            "run --reports-dir <a file>",
            &["--reports-dir", "a-file", "run", m],
            2,
            &["--reports-dir a-file", "not a directory"],
            &[],
        ),
        (
            "cache ls --cache-dir <a file>",
            &["--cache-dir", "a-file", "cache", "ls"],
            2,
            &["--cache-dir a-file is not a directory"],
            &[],
        ),
        (
            "cache verify --cache-dir <a file>",
            &["cache", "verify", "--cache-dir", "a-file"],
            2,
            &["--cache-dir a-file is not a directory"],
            &[],
        ),
        (
            "plan --cache-dir <a file>",
            &["plan", m, "--cache-dir", "a-file"],
            2,
            &["--cache-dir a-file is not a directory"],
            &[],
        ),
        (
            "cache ls --cache-dir <nothing>",
            &["cache", "ls", "--cache-dir", "no-such-dir"],
            2,
            &["--cache-dir no-such-dir does not exist"],
            &[],
        ),
        (
            "cache verify --cache-dir <nothing>",
            &["cache", "verify", "--cache-dir", "no-such-dir"],
            2,
            &["--cache-dir no-such-dir does not exist"],
            &[],
        ),
        (
            "report --reports-dir <a file>",
            &["report", m, "--reports-dir", "a-file"],
            2,
            &["--reports-dir a-file is not a directory"],
            &["os error"],
        ),
        (
            "run --only matching nothing",
            &["run", m, "--only", "theta_deg=99"],
            2,
            &["no point"],
            &[],
        ),
        (
            "theory --nu -0.1",
            &["theory", "--nu", "-0.1"],
            2,
            &["-0.1"],
            &["unexpected argument"],
        ),
        (
            "theory --e -2",
            &["theory", "--nu", "0.7", "--e", "-2"],
            2,
            &["-2"],
            &["unexpected argument"],
        ),
        (
            "run --jobs 0",
            &["run", m, "--jobs", "0"],
            2,
            &["1 to 1024"],
            &[],
        ),
        (
            "run --jobs 1e9",
            &["run", m, "--jobs", "1000000000"],
            2,
            &["1 to 1024"],
            &[],
        ),
        (
            "plan --jobs 0",
            &["plan", m, "--jobs", "0"],
            2,
            &["1 to 1024"],
            &[],
        ),
        (
            "run --point 7 of 2",
            &["run", m, "--point", "7"],
            2,
            &["--point 7", "2 points"],
            &[],
        ),
        (
            "bench --length -5",
            &["bench", "--length", "-5"],
            2,
            &["[4, 20000]"],
            &["unexpected argument"],
        ),
        (
            "bench --particle-steps 0",
            &["bench", "--particle-steps", "0"],
            2,
            &["[1000, 1000000000000]"],
            &[],
        ),
        (
            "bench --repeats 0",
            &["bench", "--repeats", "0"],
            2,
            &["repeats"],
            &[],
        ),
    ];
    for (name, args, code, words, not) in cases {
        let o = gs(d.path(), args);
        let e = stderr(&o);
        assert_eq!(o.status.code(), Some(*code), "case `{name}`: {e}");
        for w in *words {
            assert!(e.contains(w), "case `{name}`: `{w}` missing from {e}");
        }
        for w in *not {
            assert!(!e.contains(w), "case `{name}`: {e}");
        }
    }
    assert!(!d.path().join("cache").join("sim").exists());
}

// ---------------------------------------------------------------------------------------------
// Outputs all-or-nothing (and the cost prompt, the symlinked cache, gc --dry-run)

#[test]
fn costly_studies_need_yes_and_outputs_are_replaced_as_a_whole() {
    let text = smoke_text().replace(
        "description = \"CI smoke test of the pipeline: tiny scene, short run\"",
        "description = \"x\"\nmax_cpu_hours = 1e-9",
    );
    let (d, p) = study(&text);
    let m = p.to_str().unwrap();
    // A symlinked cache directory is just a directory.
    std::fs::create_dir(d.path().join("real-cache")).unwrap();
    std::os::unix::fs::symlink(d.path().join("real-cache"), d.path().join("cache")).unwrap();
    let o = gs(d.path(), &["plan", m]);
    assert!(stdout(&o).contains("will ask for --yes"), "{}", stdout(&o));
    let o = gs(d.path(), &["run", m, "--plain"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("--yes") && stderr(&o).contains("study.max_cpu_hours"));
    assert_eq!(complete_entries(&d.path().join("cache")), 0);
    let o = gs(d.path(), &["run", m, "--plain", "--yes"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let rep = d.path().join("reports").join("smoke");
    for f in [
        "report.md",
        "report.html",
        "summary.json",
        "profiles.parquet",
        "series.parquet",
    ] {
        assert!(rep.join(f).is_file(), "{f}");
    }
    // `figures` occupied by a file: the new set is written aside and replaces the old one.
    std::fs::remove_dir_all(rep.join("figures")).unwrap();
    std::fs::write(rep.join("figures"), "in the way").unwrap();
    let o = gs(d.path(), &["run", m, "--plain"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(rep.join("figures").is_dir() && rep.join("report.md").is_file());
    let leftovers = names_in(&d.path().join("reports"));
    assert_eq!(leftovers, ["smoke"], "staging directories left behind");

    // gc --dry-run lists exactly what gc removes: stale temporaries, checkpoint temps, records.
    let c = Cache::new(d.path().join("cache"));
    let other = cache::sha256_parts(&["not in any manifest"]);
    let shard = c
        .entry_dir(Stage::Sim, &other)
        .parent()
        .unwrap()
        .to_path_buf();
    std::fs::create_dir_all(shard.join(format!(".tmp-{other}-999999-0"))).unwrap();
    std::fs::write(shard.join(format!("{other}.ckpt.tmp-999999")), "x").unwrap();
    std::fs::write(shard.join(format!("{other}.failed.json")), "{}").unwrap();
    let lines = |o: &Output, prefix: &str| -> Vec<String> {
        let mut v: Vec<String> = stdout(o)
            .lines()
            .filter_map(|l| l.strip_prefix(prefix))
            .filter(|l| l.starts_with('/') || l.starts_with('c'))
            .map(|l| l.split(" (").next().unwrap().to_string())
            .collect();
        v.sort();
        v
    };
    let dry = gs(d.path(), &["cache", "gc", "--dry-run", m]);
    assert!(dry.status.success(), "{}", stderr(&dry));
    let would = lines(&dry, "would remove ");
    assert_eq!(would.len(), 3, "{}", stdout(&dry));
    let real = gs(d.path(), &["cache", "gc", m]);
    assert!(real.status.success(), "{}", stderr(&real));
    assert_eq!(lines(&real, "removed "), would);
    assert_eq!(
        complete_entries(&d.path().join("cache")),
        4,
        "kept the study's entries"
    );
}

#[test]
fn two_writers_of_one_output_directory_take_turns() {
    // CI of 2026-12-20: two `granstudy run`s of one study (tests/pipeline.rs,
    // concurrent_runs_compute_each_point_once) both found reports/smoke absent, wrote aside, and the
    // second rename met the first's new directory: "Directory not empty (os error 39)". Here the
    // race is forced: each writer sleeps inside `write`, so without mutual exclusion both see no
    // old set and one swap fails. With it, the second starts after the first's swap and keeps its
    // file.
    let d = tempfile::tempdir().unwrap();
    let dir = d.path().join("reports").join("s");
    let no = AtomicBool::new(false);
    let results: Vec<_> = std::thread::scope(|sc| {
        let hs: Vec<_> = ["a", "b"]
            .into_iter()
            .map(|who| {
                let (dir, no) = (&dir, &no);
                sc.spawn(move || {
                    pipeline::replace_dir(dir, &["report.md"], no, |tmp| {
                        std::thread::sleep(Duration::from_millis(300));
                        std::fs::write(tmp.join(format!("{who}.txt")), who).unwrap();
                        std::fs::write(tmp.join("report.md"), who).unwrap();
                        Ok(())
                    })
                    .map(|((), kept)| kept)
                    .map_err(|e| e.to_string())
                })
            })
            .collect();
        hs.into_iter().map(|h| h.join().unwrap()).collect()
    });
    for r in &results {
        assert!(r.is_ok(), "{results:?}");
    }
    // The later writer carried the earlier one's own file over: both files are there.
    for f in ["a.txt", "b.txt", "report.md"] {
        assert!(dir.join(f).is_file(), "{f}: {results:?}");
    }
    let names = names_in(&d.path().join("reports"));
    assert_eq!(names, ["s"], "nothing left beside it");
}

#[test]
fn a_failed_or_stopped_output_write_leaves_the_previous_complete_set() {
    let d = tempfile::tempdir().unwrap();
    let dir = d.path().join("reports").join("s");
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(dir.join("report.md"), "old").unwrap();
    std::fs::write(dir.join("profiles.parquet"), "old").unwrap();
    let no = AtomicBool::new(false);
    let r = pipeline::replace_dir(&dir, pipeline::OUTPUT_NAMES, &no, |tmp| {
        std::fs::write(tmp.join("profiles.parquet"), "new").unwrap();
        Err::<(), _>(runner::RunError::Report("figure failed".into()))
    });
    assert!(r.is_err());
    let yes = AtomicBool::new(true);
    let r = pipeline::replace_dir(&dir, pipeline::OUTPUT_NAMES, &yes, |tmp| {
        std::fs::write(tmp.join("profiles.parquet"), "new").unwrap();
        Ok(())
    });
    assert!(matches!(r, Err(runner::RunError::Interrupted { .. })));
    for f in ["report.md", "profiles.parquet"] {
        assert_eq!(std::fs::read_to_string(dir.join(f)).unwrap(), "old", "{f}");
    }
    let names = names_in(&d.path().join("reports"));
    assert_eq!(names, ["s"]);
    pipeline::replace_dir(&dir, pipeline::OUTPUT_NAMES, &no, |tmp| {
        std::fs::write(tmp.join("profiles.parquet"), "new").unwrap();
        Ok(())
    })
    .unwrap();
    assert_eq!(
        std::fs::read_to_string(dir.join("profiles.parquet")).unwrap(),
        "new"
    );
    assert!(
        !dir.join("report.md").exists(),
        "no stale file from the old set"
    );
}

#[test]
fn an_output_write_keeps_what_granstudy_does_not_write_and_refuses_a_file_in_the_way() {
    let d = tempfile::tempdir().unwrap();
    let no = AtomicBool::new(false);
    // A regular file where the report directory goes: refused, untouched, nothing staged.
    let file = d.path().join("reports").join("f");
    std::fs::create_dir_all(file.parent().unwrap()).unwrap();
    std::fs::write(&file, "mine").unwrap();
    let r = pipeline::replace_dir(&file, pipeline::OUTPUT_NAMES, &no, |tmp| {
        std::fs::write(tmp.join("report.md"), "new").unwrap();
        Ok(())
    });
    let e = r.unwrap_err().to_string();
    assert!(
        e.contains("is not a directory") && e.contains("regular file"),
        "{e}"
    );
    assert_eq!(std::fs::read_to_string(&file).unwrap(), "mine");
    let names = names_in(&d.path().join("reports"));
    assert_eq!(names, ["f"], "nothing staged beside it");
    // Files and directories granstudy does not write are carried over; `figures/` is replaced.
    let dir = d.path().join("reports").join("s");
    std::fs::create_dir_all(dir.join("figures")).unwrap();
    std::fs::create_dir_all(dir.join("mine").join("deep")).unwrap();
    std::fs::write(dir.join("figures").join("stale.png"), "old").unwrap();
    std::fs::write(dir.join("mine").join("deep").join("keep"), "k").unwrap();
    std::fs::write(dir.join("models.md"), "models").unwrap();
    std::fs::write(dir.join("report.md"), "old").unwrap();
    std::fs::write(dir.join("summary.json"), "old").unwrap();
    let ((), kept) = pipeline::replace_dir(&dir, pipeline::OUTPUT_NAMES, &no, |tmp| {
        std::fs::create_dir(tmp.join("figures")).unwrap();
        std::fs::write(tmp.join("figures").join("new.png"), "new").unwrap();
        std::fs::write(tmp.join("report.md"), "new").unwrap();
        Ok(())
    })
    .unwrap();
    assert_eq!(kept, ["mine", "models.md"]);
    assert_eq!(
        std::fs::read_to_string(dir.join("models.md")).unwrap(),
        "models"
    );
    assert_eq!(
        std::fs::read_to_string(dir.join("mine").join("deep").join("keep")).unwrap(),
        "k"
    );
    assert_eq!(
        std::fs::read_to_string(dir.join("report.md")).unwrap(),
        "new"
    );
    assert!(
        !dir.join("figures").join("stale.png").exists(),
        "figures/ replaced whole"
    );
    assert!(dir.join("figures").join("new.png").is_file());
    assert!(
        !dir.join("summary.json").exists(),
        "granstudy's stale file dropped"
    );
}

/// Cut `file` of a cache entry to half its length and re-seal the entry (meta.json's checksum
/// of the file and meta.json's own seal): the checksums pass, the Parquet file is unreadable.
fn truncate_and_reseal(entry: &Path, file: &str) {
    use sha2::Digest;
    let p = entry.join(file);
    let bytes = std::fs::read(&p).unwrap();
    let cut = &bytes[..bytes.len() / 2];
    std::fs::write(&p, cut).unwrap();
    let mp = entry.join("meta.json");
    let mut meta: cache::Meta =
        serde_json::from_str(&std::fs::read_to_string(&mp).unwrap()).unwrap();
    meta.files.insert(
        file.into(),
        cache::FileSum {
            sha256: cache::hex(&sha2::Sha256::digest(cut)),
            bytes: cut.len() as u64,
        },
    );
    let text = serde_json::to_string_pretty(&meta).unwrap();
    std::fs::write(&mp, &text).unwrap();
    std::fs::write(
        entry.join(cache::META_SUM),
        cache::meta_sum(text.as_bytes()),
    )
    .unwrap();
}

#[test]
fn a_sealed_entry_with_an_unreadable_parquet_file_is_corrupt_for_verify_report_and_run() {
    let (d, p) = study(&smoke_text().replace("[22.0, 24.0]", "[22.0]"));
    let m = p.to_str().unwrap();
    let o = gs(d.path(), &["run", m, "--no-report", "--plain"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let sim = common::entries(&d.path().join("cache"), "sim");
    let prof = common::entries(&d.path().join("cache"), "profile");
    assert_eq!((sim.len(), prof.len()), (1, 1));
    truncate_and_reseal(&sim[0], "series.parquet");
    truncate_and_reseal(&prof[0], "profile.parquet");
    let o = gs(d.path(), &["cache", "verify"]);
    assert_eq!(o.status.code(), Some(1), "{}", stdout(&o));
    for w in [
        "series.parquet: unreadable Parquet",
        "profile.parquet: unreadable Parquet",
        "2 corrupt",
    ] {
        assert!(stdout(&o).contains(w), "`{w}` missing from {}", stdout(&o));
    }
    let o = gs(d.path(), &["report", m]);
    assert_eq!(o.status.code(), Some(1));
    assert!(
        stderr(&o).contains("cache entry") && stderr(&o).contains("is corrupt"),
        "report must name the corrupt entry: {}",
        stderr(&o)
    );
    let o = gs(d.path(), &["run", m, "--plain"]);
    assert!(o.status.success(), "run must recompute: {}", stderr(&o));
    assert!(stderr(&o).contains("is corrupt"), "{}", stderr(&o));
    assert!(
        stdout(&o).contains("1 simulated, 1 profiled"),
        "{}",
        stdout(&o)
    );
    let o = gs(d.path(), &["cache", "verify"]);
    assert!(o.status.success(), "{}", stdout(&o));
}

/// An unmeasured CPU rate is "n/a" with the reason (probe of session 16: a bare "n/a").
#[test]
fn bench_prints_n_a_with_its_reason_for_an_unmeasured_rate() {
    let m = |x: f64| format!("{:.2} M", x / 1e6);
    assert_eq!(granstudy::bench::cpu_rate(1.234e7, 1, m), "12.34 M");
    let one = granstudy::bench::cpu_rate(f64::NAN, 1, m);
    assert!(
        one.starts_with("n/a (") && one.contains("--particle-steps"),
        "{one}"
    );
    let two = granstudy::bench::cpu_rate(f64::NAN, 2, m);
    assert!(
        two.starts_with("n/a (") && two.contains("2 threads"),
        "{two}"
    );
}

/// The engine stops every point (`run.max_overlap` far below the first contact's overlap): `run`
/// and `report` still write the outputs — a report that says no point produced a result, names
/// each point with the engine's reason and judges no claim, and tables without rows — and fail
/// (exit 1) naming the stops, not "run `granstudy run` first". Points merely not computed keep
/// the error and write nothing.
#[test]
fn a_study_whose_every_point_the_engine_stopped_gets_a_report_that_says_so_and_fails() {
    let text = smoke_text().replace("block = 1.0", "block = 1.0\nmax_overlap = 1e-9");
    let (d, p) = study(&text);
    let m = p.to_str().unwrap();
    let dir = d.path().join("reports/smoke");
    // Before any run: nothing computed, no stop recorded: no report, the old error.
    let o = gs(d.path(), &["report", m]);
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("run `granstudy run` first"),
        "{}",
        stderr(&o)
    );
    assert!(!dir.exists(), "no outputs without any result or stop");
    for cmd in [&["run", m, "--plain"][..], &["report", m][..]] {
        let _ = std::fs::remove_dir_all(&dir);
        let o = gs(d.path(), cmd);
        let (out, e) = (stdout(&o), stderr(&o));
        assert_eq!(o.status.code(), Some(1), "{cmd:?}: {out}{e}");
        assert!(
            e.contains("every point stopped: by the engine")
                && e.contains("change the spec")
                && !e.contains("run `granstudy run` first"),
            "{cmd:?}: {e}"
        );
        assert!(
            out.contains("FAILED: ") && out.contains("stopped, and re-running repeats each stop"),
            "{cmd:?}: {out}"
        );
        assert!(
            out.contains("theta_deg=22")
                && out.contains("theta_deg=24")
                && out.contains("safe limit"),
            "{cmd:?}: stdout must name each stop and its reason: {out}"
        );
        assert!(!out.contains("not computed"), "{cmd:?}: {out}");
        for f in [
            "report.md",
            "report.html",
            "summary.json",
            "claims.txt",
            "profiles.parquet",
            "series.parquet",
        ] {
            assert!(dir.join(f).is_file(), "{cmd:?}: {f} not written");
        }
        assert!(!dir.join("figures").exists(), "{cmd:?}: an empty figures/");
        let md = std::fs::read_to_string(dir.join("report.md")).unwrap();
        assert!(
            md.contains("NO RESULT: no point of this study produced a result"),
            "{md}"
        );
        for (i, th) in [(0, "theta_deg=22"), (1, "theta_deg=24")] {
            let row = md
                .lines()
                .find(|l| l.starts_with(&format!("| {i} | {th}")))
                .unwrap_or_else(|| panic!("no row for point {i} in\n{md}"));
            assert!(
                row.contains("the engine stopped it:") && row.contains("safe limit"),
                "{row}"
            );
        }
        let html = std::fs::read_to_string(dir.join("report.html")).unwrap();
        assert!(html.contains("NO RESULT") && html.contains("safe limit"));
        let claims = std::fs::read_to_string(dir.join("claims.txt")).unwrap();
        let rows: Vec<&str> = claims.lines().skip(1).collect();
        assert!(!rows.is_empty());
        for l in rows {
            assert!(
                l.starts_with("NOT EVALUATED") && l.contains("not judged: no result"),
                "{l}"
            );
        }
        let js: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap())
                .unwrap();
        assert_eq!(js["no_result"], true);
        assert_eq!(js["runs"].as_array().unwrap().len(), 0);
        let pts = js["missing_points"].as_array().unwrap();
        assert_eq!(pts.len(), 2);
        assert!(pts.iter().all(|p| p["why"]
            .as_str()
            .unwrap()
            .starts_with("the engine stopped it:")));
        assert!(js["claims"]
            .as_array()
            .unwrap()
            .iter()
            .all(|c| c["verdict"] == "NotEvaluated" && c["measured"] == "not judged: no result"));
        for t in ["profiles.parquet", "series.parquet"] {
            let t = granstudy::store::read_table(&dir.join(t)).unwrap();
            assert_eq!(t.n_rows(), 0);
            let missing = &t.metadata["missing"];
            assert!(
                missing.contains("theta_deg=22") && missing.contains("theta_deg=24"),
                "{missing}"
            );
        }
    }
}

#[test]
fn bench_refuses_a_code_path_this_cpu_does_not_run_before_building_the_scene() {
    use granstudy::dem::CodePath;
    let cfg = granstudy::bench::BenchConfig::default();
    let ok = granstudy::bench::supported_code_paths(&cfg).unwrap();
    assert!(ok.contains(&CodePath::Reference) && ok.contains(&CodePath::Scalar));
    let d = tempfile::tempdir().unwrap();
    for (p, name) in [(CodePath::Avx2, "avx2"), (CodePath::Avx512, "avx512")] {
        if ok.contains(&p) {
            continue;
        }
        let o = gs(
            d.path(),
            &[
                "bench",
                "--length",
                "4",
                "--warmup",
                "0",
                "--particle-steps",
                "1000",
                "--repeats",
                "1",
                "--code-path",
                name,
            ],
        );
        let e = stderr(&o);
        assert_eq!(o.status.code(), Some(2), "{e}");
        assert!(
            e.contains(&format!(
                "--code-path {name}: not supported by this CPU; it supports: reference, scalar"
            )),
            "{e}"
        );
        assert!(
            !e.contains("building and warming up"),
            "checked after building: {e}"
        );
    }
}

/// `GRANSTUDY_CHECKPOINT_INTERVAL` outside 0–1e9 s (or `off`) is refused before anything runs,
/// naming the variable and its range (probe of session 15: `1e20` panicked, "cannot convert
/// float seconds to Duration"; `abc`, `nan`, `-1` silently became 300 s). Valid values run.
#[test]
fn a_bad_checkpoint_interval_is_refused_naming_the_variable() {
    let env = Env::new(&smoke_text());
    for bad in ["1e20", "18446744073709551616", "abc", "nan", "inf", "-1"] {
        let o = command_with_interval(env.path(), &["run", "study.toml", "--plain"], bad)
            .output()
            .unwrap();
        let e = stderr(&o);
        assert_eq!(o.status.code(), Some(2), "{bad:?}: {e}");
        assert!(
            e.contains(checkpoint::INTERVAL_ENV)
                && e.contains("from 0 to 1e9")
                && e.contains("`off`"),
            "{bad:?}: {e}"
        );
        assert!(!e.contains("panicked"), "{bad:?}: {e}");
        assert!(env.sim_entries().is_empty(), "{bad:?}: nothing may run");
    }
    for good in ["off", "0.5", " 300 ", ""] {
        let o = command_with_interval(
            env.path(),
            &["run", "study.toml", "--plain", "--no-report"],
            good,
        )
        .output()
        .unwrap();
        assert!(o.status.success(), "{good:?}: {}", stderr(&o));
    }
}

/// Every `[report]` threshold is refused when NaN, infinite or negative, and `psi6_max` above 1,
/// naming the key and its range (probe of session 15: seven of the ten were accepted, and the
/// report then showed "ψ6 ≤ n/a … PASS"). In-range values parse.
#[test]
fn every_report_threshold_is_range_checked() {
    let keys = [
        "density_tol",
        "dq_ratio_max",
        "stress_ratio_tol",
        "bagnold_tol",
        "collapse_tol",
        "f3_tol",
        "spin_tol",
        "psi6_max",
        "bagnold_profile_tol",
        "energy_tol",
    ];
    for k in keys {
        for bad in ["nan", "inf", "-1.0", "-5"] {
            let e = parse(&format!("[report]\n{k} = {bad}\n"))
                .expect_err(&format!("{k} = {bad} accepted"))
                .to_string();
            assert!(e.contains(&format!("report.{k}")), "{k} = {bad}: {e}");
            assert!(e.contains("must be"), "{k} = {bad}: {e}");
        }
        parse(&format!("[report]\n{k} = 0.5\n")).unwrap_or_else(|e| panic!("{k} = 0.5: {e}"));
    }
    let e = parse("[report]\npsi6_max = 5.0\n").unwrap_err().to_string();
    assert!(e.contains("report.psi6_max") && e.contains("[0, 1]"), "{e}");
}

/// A negative number for a counting option is refused with the option's range, not clap's
/// "unexpected argument '-1' found" (probe of session 15).
#[test]
fn a_negative_count_names_the_option_and_its_range() {
    let (d, _) = study(&smoke_text());
    for (cmd, flag) in [
        (&["plan", "study.toml", "--jobs", "-1"][..], "--jobs"),
        (&["run", "study.toml", "--point", "-1"][..], "--point"),
        (&["run", "study.toml", "--threads", "-1"][..], "--threads"),
        (
            &["slurm", "study.toml", "--throttle", "-1"][..],
            "--throttle",
        ),
        (&["plan", "study.toml", "--limit", "-1"][..], "--limit"),
        (&["bench", "--repeats", "-1"][..], "--repeats"),
    ] {
        let o = gs(d.path(), cmd);
        let e = stderr(&o);
        assert_eq!(o.status.code(), Some(2), "{cmd:?}: {e}");
        assert!(
            e.contains(&format!("invalid value '-1' for '{flag}"))
                && !e.contains("unexpected argument"),
            "{cmd:?}: {e}"
        );
        assert!(
            e.contains("allowed") || e.contains("is not in"),
            "{cmd:?}: {e}"
        );
    }
}

/// A FIFO given as the manifest is refused at once instead of blocking until a writer appears
/// (probe of session 15: `plan fifo` hung until its timeout); so is a directory.
#[test]
fn a_fifo_or_directory_as_manifest_is_refused_without_blocking() {
    let d = tempfile::tempdir().unwrap();
    let fifo = d.path().join("fifo.toml");
    let ok = Command::new("mkfifo")
        .arg(&fifo)
        .status()
        .unwrap()
        .success();
    assert!(ok, "mkfifo");
    std::fs::create_dir(d.path().join("dir.toml")).unwrap();
    for name in ["fifo.toml", "dir.toml"] {
        let mut child = command(d.path(), &["plan", name])
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        let t0 = Instant::now();
        let status = loop {
            if let Some(s) = child.try_wait().unwrap() {
                break Some(s);
            }
            if t0.elapsed() > Duration::from_secs(30) {
                let _ = child.kill();
                break None;
            }
            std::thread::sleep(Duration::from_millis(20));
        };
        let o = child.wait_with_output().unwrap();
        assert!(status.is_some(), "{name}: still blocked after 30 s");
        let e = stderr(&o);
        assert_eq!(o.status.code(), Some(1), "{name}: {e}");
        assert!(
            e.contains(name) && e.contains("not a regular file"),
            "{name}: {e}"
        );
    }
}

/// The `study.max_cpu_hours` check counts the parents a selection continues from, since the run
/// computes them too (probe of session 15: `--point 4` of a chain 0 → 3 → 4 started 3
/// simulations without `--yes` under a limit one of them fits in).
#[test]
fn the_cost_check_counts_the_parents_a_selection_pulls_in() {
    let text = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("studies/continuation.toml"),
    )
    .unwrap()
    .replace("[study]\n", "[study]\nmax_cpu_hours = 0.2\n");
    let (d, _) = study(&text);
    let o = gs(d.path(), &["run", "study.toml", "--point", "4", "--plain"]);
    let e = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{e}");
    assert!(
        e.contains("in 3 simulation(s)") && e.contains("above study.max_cpu_hours = 0.2"),
        "{e}"
    );
}

/// `theory` names the parameter that makes a state meaningless and prints numbers in a short
/// form (probe of session 15: `--nu 0.5 --e 1` blamed ν for an underflow; ν = 1e-300 was
/// printed with 300 digits).
#[test]
fn theory_blames_the_right_parameter_in_short_numbers() {
    let d = tempfile::tempdir().unwrap();
    let o = gs(d.path(), &["theory", "--nu", "0.5", "--e", "1"]);
    let e = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{e}");
    assert!(
        e.contains("parameter e = 1 is invalid") && e.contains("e_p < 1"),
        "{e}"
    );
    let o = gs(d.path(), &["theory", "--nu", "1e-300"]);
    let e = stderr(&o);
    assert!(e.contains("nu = 1e-300 is invalid") && e.len() < 200, "{e}");
    // A model whose own factor leaves F3 = 0 is refused like Table I's f3 ≤ 0, naming the
    // model's parameter (probe of session 16: printed F3 = 0, θ = 0 and exited 0).
    let chi_b = |b: &str| {
        let args = [
            "theory",
            "--nu",
            "0.5",
            "--model",
            "collisional-temperature",
            "--chi-b",
            b,
        ];
        gs(d.path(), &args)
    };
    let o = chi_b("1e308");
    let e = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{e}");
    assert!(e.contains("--chi-b 1e308") && e.contains("F3 = 0"), "{e}");
    // The model line names the parameter as given, not Rust's debug form.
    let o = chi_b("2");
    let out = stdout(&o);
    assert!(
        out.contains("model: collisional-temperature (--chi-b 2)"),
        "{out}"
    );
}

/// Duplicates of the grid are dropped as documented, and `plan` and `run` say so, naming each
/// (probe of session 15: dropped in silence).
#[test]
fn dropped_grid_duplicates_are_named() {
    let text = smoke_text().replace(
        "\"scene.theta_deg\" = [22.0, 24.0]",
        "\"scene.theta_deg\" = [22.0, 24.0, 22]\n\"scene.bc\" = [\"BC1\", \"BC1\"]\ninclude = [{ \"scene.theta_deg\" = 24.0 }]",
    );
    let (d, _) = study(&text);
    let o = gs(d.path(), &["plan", "study.toml"]);
    let out = stdout(&o);
    assert!(o.status.success(), "{out}{}", stderr(&o));
    assert!(out.contains("2 point(s)"), "{out}");
    assert!(
        out.contains("note: 3 duplicate(s) of the grid dropped")
            && out.contains("\"scene.theta_deg\" value 22 (line")
            && out.contains("\"scene.bc\" value BC1")
            && out.contains("include #1"),
        "{out}"
    );
    // Without duplicates, no note.
    let (d, _) = study(&smoke_text());
    assert!(!stdout(&gs(d.path(), &["plan", "study.toml"])).contains("duplicate"));
}

/// The probe's small messages of session 15: a plan of a second's work says "≤ 1 s" and
/// CPU-seconds, not "≤ 0 s" and "0.0 CPU-hours"; `--only` with an empty value, or matching no
/// point, says so and lists the study's values, and it knows the replica coordinate; `slurm
/// --out` at a file names the option.
#[test]
fn small_plans_selections_and_slurm_paths_are_worded_for_what_they_are() {
    let text = smoke_text().replace("dt = 1e-4\n", "dt = 1e-4\nreplicas = 2\n");
    let (d, _) = study(&text);
    let o = gs(d.path(), &["plan", "study.toml"]);
    let out = stdout(&o);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(
        out.contains("≤ 1 s)") && out.contains("CPU-seconds") && !out.contains("0.0 CPU-hours"),
        "{out}"
    );
    assert!(!out.contains("≤ 0 s"), "{out}");
    let cases: &[(&str, &[&str])] = &[
        ("replica=", &["`replica=` needs a key and a value"]),
        (
            "theta_deg=30",
            &[
                "matches --only theta_deg=30",
                "theta_deg 22, 24",
                "replica 0, 1",
            ],
        ),
    ];
    for (only, words) in cases {
        let o = gs(d.path(), &["run", "study.toml", "--only", only]);
        let e = stderr(&o);
        assert_eq!(o.status.code(), Some(2), "{only}: {e}");
        for w in *words {
            assert!(e.contains(w), "{only}: `{w}` missing from {e}");
        }
    }
    // The replica coordinate selects: replica 1 of both θ, 2 of the 4 points.
    let plan = Plan::load(&d.path().join("study.toml")).unwrap();
    assert_eq!(plan.filter("replica=1").unwrap().len(), 2);
    assert_eq!(plan.filter("replica=1,theta_deg=24").unwrap().len(), 1);
    std::fs::write(d.path().join("afile"), "").unwrap();
    let o = gs(d.path(), &["slurm", "study.toml", "--out", "afile"]);
    let e = stderr(&o);
    assert!(!o.status.success(), "{e}");
    assert!(e.contains("--out afile"), "{e}");
}

/// Keys without effect do not split the cache (probe of session 15): `run.transient_max` under
/// a fixed transient, `scene.bagnold_amplitude` under `start = "auto"`; and a coordinate the
/// resolved spec does not hold is shown as given (`run.target` as "nu:0.01"), never empty.
#[test]
fn keys_without_effect_share_one_key_and_every_label_has_a_value() {
    let base = smoke_text()
        .replace("start = \"bagnold\"", "start = \"auto\"")
        .replace(
            "\"scene.theta_deg\" = [22.0, 24.0]",
            "\"scene.theta_deg\" = [22.0]\ninclude = [ { \"scene.theta_deg\" = 22.0, \"run.transient_max\" = 100.0 }, { \"scene.theta_deg\" = 22.0, \"scene.bagnold_amplitude\" = 0.05 } ]",
        );
    let plan = Plan::from_manifest(Manifest::parse(Path::new("t.toml"), base).unwrap());
    assert_eq!(plan.points.len(), 3);
    let keys: Vec<String> = plan.points.iter().map(|p| p.spec.json()).collect();
    assert!(keys.iter().all(|k| *k == keys[0]), "{keys:#?}");
    let auto = smoke_text().replace(
        "\"scene.theta_deg\" = [22.0, 24.0]",
        "\"scene.theta_deg\" = [22.0]\ninclude = [ { \"scene.theta_deg\" = 24.0, \"run.average\" = \"auto\", \"run.target\" = { nu = 0.01 } } ]",
    );
    let plan = Plan::from_manifest(Manifest::parse(Path::new("t.toml"), auto).unwrap());
    let labels: Vec<String> = plan.points.iter().map(|p| p.label()).collect();
    assert!(labels[0].contains("target=none"), "{labels:?}");
    assert!(labels[1].contains("target=nu:0.01"), "{labels:?}");
    assert!(
        labels
            .iter()
            .all(|l| !l.contains("= ") && !l.ends_with('=')),
        "{labels:?}"
    );
}

/// `run` of a study `text` in a fresh directory, cache in `c/`, reports in `r/`; it must succeed.
fn run_to_reports(text: &str) -> tempfile::TempDir {
    let (d, _) = study(text);
    let o = gs(
        d.path(),
        &[
            "run",
            "study.toml",
            "--cache-dir",
            "c",
            "--reports-dir",
            "r",
            "--plain",
        ],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    d
}

/// A coordinate that is a number on one point and text on another (`run.average` = 10 or
/// "auto") is one text column of the study tables, and one set on some points only
/// (`run.average_min`) a float column with NaN: the outputs failed with "column types differ"
/// and wrote nothing (found in session 16).
#[test]
fn a_coordinate_both_number_and_text_is_one_text_column() {
    let text = smoke_text().replace(
        "\"scene.theta_deg\" = [22.0, 24.0]",
        "\"scene.theta_deg\" = [22.0]\ninclude = [ { \"scene.theta_deg\" = 24.0, \"run.average\" = \"auto\", \"run.target\" = { nu = 0.05 }, \"run.average_min\" = 10.0, \"run.average_max\" = 20.0, \"run.average_check\" = 5.0 } ]",
    );
    let d = run_to_reports(&text);
    let t = granstudy::store::read_table(&d.path().join("r/smoke/profiles.parquet")).unwrap();
    for (col, values) in [("average", ["10", "auto"]), ("target", ["none", "nu:0.05"])] {
        let v = t
            .str(col)
            .unwrap_or_else(|| panic!("{col} is not a text column"));
        for want in values {
            assert!(
                v.iter().any(|x| x == want),
                "{col}: {want} not in its values"
            );
        }
    }
    // θ, a number on every point, stays a number; an option one point does not set is a
    // number with NaN there, as pandas reads a missing value.
    assert!(t.f64("theta_deg").is_some());
    let amin = t.f64("average_min").expect("average_min is a float column");
    assert!(amin.iter().any(|x| x.is_nan()) && amin.contains(&10.0));
    // Every column of both tables has its unit in the `units` metadata (about 20 profile
    // columns and the coordinates other than θ, H, bc had none: probe of session 16).
    for file in ["profiles.parquet", "series.parquet"] {
        let t = granstudy::store::read_table(&d.path().join("r/smoke").join(file)).unwrap();
        let units: serde_json::Value = serde_json::from_str(&t.metadata["units"]).unwrap();
        let missing: Vec<&String> = t
            .names()
            .iter()
            .filter(|n| units.get(n.as_str()).is_none())
            .collect();
        assert!(missing.is_empty(), "{file}: no unit for {missing:?}");
    }
}

/// `cache gc` (probe of session 16): a missing `--cache-dir` is a usage error like `ls` and
/// `verify` (it "removed 0 items", exit 0); its default manifests are the visible `*.toml` files
/// of studies/ in any case (`BASE.TOML` was skipped, `.x.toml` read), and it names them.
#[test]
fn gc_refuses_a_missing_cache_and_names_the_manifests_it_keeps() {
    let d = tempfile::tempdir().unwrap();
    let o = gs(
        d.path(),
        &["--cache-dir", "nowhere", "cache", "gc", "x.toml"],
    );
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("nowhere"), "{}", stderr(&o));
    let studies = d.path().join("studies");
    std::fs::create_dir_all(&studies).unwrap();
    std::fs::write(studies.join("BASE.TOML"), smoke_text()).unwrap();
    std::fs::write(studies.join(".hidden.toml"), "not a manifest").unwrap();
    std::fs::create_dir_all(studies.join("dir.toml")).unwrap();
    let m = granstudy::study::gc::default_manifests(&studies);
    assert_eq!(m, vec![studies.join("BASE.TOML")]);
    std::fs::create_dir_all(d.path().join("c")).unwrap();
    let o = gs(d.path(), &["--cache-dir", "c", "cache", "gc", "--dry-run"]);
    let out = stdout(&o);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(out.contains("1 manifest(s): studies/BASE.TOML"), "{out}");
}

/// `cache verify` names a failure record that does not parse (read as absent, so the point runs
/// again) and fails (probe of session 16: ignored).
#[test]
fn verify_names_an_unreadable_failure_record() {
    let d = tempfile::tempdir().unwrap();
    let cache = Cache::new(d.path().join("c"));
    let key = "ab".repeat(32);
    cache
        .record_failure(Stage::Sim, &key, &serde_json::json!({"error": "x"}))
        .unwrap();
    let o = gs(d.path(), &["--cache-dir", "c", "cache", "verify"]);
    assert!(o.status.success(), "{}", stderr(&o));
    std::fs::write(cache.failure_path(Stage::Sim, &key), "{ trunc").unwrap();
    let o = gs(d.path(), &["--cache-dir", "c", "cache", "verify"]);
    let out = stdout(&o);
    assert_eq!(o.status.code(), Some(1), "{out}");
    assert!(
        out.contains("UNREADABLE failure record") && out.contains(&key),
        "{out}"
    );
    assert!(
        stderr(&o).contains("1 unreadable failure record"),
        "{}",
        stderr(&o)
    );
}

/// A description is one line of text in report.md: its newlines started Markdown headings and
/// its control bytes reached the file raw; and `theory --json` names the parts of ν(θ) (probe of
/// session 16).
#[test]
fn a_description_is_one_line_of_report_text_and_theory_json_names_its_fields() {
    let text = smoke_text().replace(
        "description = \"CI smoke test of the pipeline: tiny scene, short run\"",
        "description = \"line one\\n# not a heading\\u001b[31m red\"",
    );
    let d = run_to_reports(&text);
    let md = std::fs::read_to_string(d.path().join("r/smoke/report.md")).unwrap();
    assert!(
        md.contains("line one # not a heading [31m red."),
        "{}",
        &md[..400.min(md.len())]
    );
    assert!(!md.contains('\u{1b}') && !md.contains("\n# not a heading"));
    let o = gs(
        d.path(),
        &[
            "theory",
            "--nu",
            "0.7",
            "--model",
            "collisional-temperature",
            "--chi",
            "0.5",
            "--theta",
            "20",
            "--json",
        ],
    );
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["nu_of_theta"]["theta_deg"], 20.0, "{v}");
    assert!(v["nu_of_theta"]["nu"].is_array(), "{v}");
}
