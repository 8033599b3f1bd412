//! Checkpoint and resume: a run interrupted at any series sample and resumed
//! from its checkpoint ends BIT-IDENTICAL to an uninterrupted run. Compared: the three Parquet
//! tables of the simulation stage (samples, series, snapshots: decoded, every value by bit
//! pattern, metadata included), the profile stage's profile.parquet (decoded) and summary.toml
//! (bytes), and the study's profiles/series.parquet. Not compared: meta.json (wall time, host,
//! creation time, resume count: run control, not results).
mod common;
use common::*;
use granstudy::study::checkpoint;
use granstudy::study::simulate::{run_sim, SimOutput, SimState, StageState};
use granstudy::study::{tables, Plan, RunSpec};
use std::path::Path;
use std::process::Command;
use std::time::{Duration, Instant};

fn spec_of(text: &str) -> RunSpec {
    let d = tempfile::tempdir().unwrap();
    let p = d.path().join("s.toml");
    std::fs::write(&p, text).unwrap();
    Plan::load(&p).unwrap().points[0].spec.clone()
}

fn assert_outputs_bitwise(a: &SimOutput, b: &SimOutput, what: &str) {
    assert_tables_bitwise(
        &a.samples.to_table(),
        &b.samples.to_table(),
        &format!("{what}: samples"),
    );
    let len = a.transient.length;
    assert_tables_bitwise(
        &tables::series_table(&a.series, len),
        &tables::series_table(&b.series, len),
        &format!("{what}: series"),
    );
    assert_tables_bitwise(
        &tables::snapshots_table(&a.snapshots),
        &tables::snapshots_table(&b.snapshots),
        &format!("{what}: snapshots"),
    );
    // TransientRecord holds f64: compare its Debug form (exact for finite values) and the bits.
    assert_eq!(
        format!("{:?}", a.transient),
        format!("{:?}", b.transient),
        "{what}"
    );
    assert_eq!(a.transient.length.to_bits(), b.transient.length.to_bits());
    assert_eq!((a.steps, a.n_flow), (b.steps, b.n_flow), "{what}");
}

/// Run `spec`, stopping at each series-sample index in `stops` (ascending), passing the state
/// through the checkpoint file format (bytes → checksum → decode) and resuming.
fn run_with_stops(spec: &RunSpec, stops: &[usize], kinds: &mut Vec<&'static str>) -> SimOutput {
    let mut state: Option<SimState> = None;
    let mut calls = 0usize;
    for &k in stops {
        let mut saved: Option<Vec<u8>> = None;
        let r = run_sim(spec, state.take(), &mut |_, st| {
            calls += 1;
            if calls == k {
                kinds.push(match &st.stage {
                    StageState::Transient {
                        target: Some(t), ..
                    } if *t == st.sim.steps() => "transient, at a pending steadiness check",
                    StageState::Transient { .. } => "transient",
                    StageState::Average { .. } => "average",
                });
                saved = Some(checkpoint_bytes(st));
                return false;
            }
            true
        });
        assert!(r.is_err(), "stop {k} was after the end of the run");
        let bytes = saved.expect("stopped with a checkpoint");
        state = Some(from_checkpoint_bytes(&bytes, spec));
    }
    run_sim(spec, state, &mut |_, _| true).unwrap()
}

#[test]
fn resumed_runs_are_bit_identical_fixed_and_auto_transient() {
    let t0 = Instant::now();
    // Fixed transient (the smoke point, shortened): 5 τ transient, 6 τ averaging, series every
    // 0.1 τ → 110 series samples; stops in the transient, at its last sample (the switch to
    // averaging), inside averaging and at the very last sample.
    let fixed = smoke_text()
        .replace("average = 10.0", "average = 6.0")
        .replace("[22.0, 24.0]", "[22.0]");
    let spec = spec_of(&fixed);
    let clean = granstudy::study::simulate::simulate(&spec, &mut |_| true).unwrap();
    let n_series = clean.series.len() - 1; // calls of the hook (t = 0 is not one)
    let mut kinds = Vec::new();
    let out = run_with_stops(&spec, &[3, 50, 51, 77, n_series], &mut kinds);
    assert_outputs_bitwise(&clean, &out, "fixed transient");
    assert!(
        kinds.contains(&"transient") && kinds.contains(&"average"),
        "{kinds:?}"
    );

    // Auto transient: checks every 1 τ (every 10th series sample) over a 2 τ window, at most 6 τ.
    let auto = fixed
        .replace(
            "transient = 5.0",
            "transient = \"auto\"\ntransient_max = 6.0\nsteady_window = 2.0\nsteady_check = 1.0",
        )
        .replace("average = 6.0", "average = 3.0");
    let spec = spec_of(&auto);
    let clean = granstudy::study::simulate::simulate(&spec, &mut |_| true).unwrap();
    assert!(
        clean.transient.auto && clean.transient.checks >= 1,
        "{:?}",
        clean.transient
    );
    let mut kinds = Vec::new();
    // 10, 20, 30: exactly at check steps (the check is pending in the saved state).
    let out = run_with_stops(&spec, &[5, 10, 20, 21, 30], &mut kinds);
    assert_outputs_bitwise(&clean, &out, "auto transient");
    assert!(
        kinds.contains(&"transient, at a pending steadiness check"),
        "{kinds:?}"
    );
    eprintln!(
        "in-process resume test: {:.1} s",
        t0.elapsed().as_secs_f64()
    );
}

const RUN: &[&str] = &["run", "study.toml", "--jobs", "1", "--no-report", "--plain"];

#[test]
fn sigterm_checkpoints_and_the_next_run_resumes_bit_identically() {
    let t0 = Instant::now();
    // One point, 65 τ (≈ 1–2 s): long enough for a SIGTERM to land inside the simulation.
    let manifest = smoke_text()
        .replace("average = 10.0", "average = 60.0")
        .replace("[22.0, 24.0]", "[22.0]");
    let clean = Env::new(&manifest);
    let o = command_with_interval(clean.path(), RUN, "off")
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", text_of(&o));

    let env = Env::new(&manifest);
    // Periodic checkpoints off: the one we resume from is the SIGTERM's.
    let text = sigterm_once_simulating(env.path(), RUN, "start ");
    assert!(text.contains("checkpoint written at t ="), "{text}");
    let cache = env.path().join("cache");
    assert!(
        entries(&cache, "sim").is_empty(),
        "no sim entry may exist yet"
    );
    assert_eq!(checkpoints(&cache).len(), 1, "{text}");
    // `plan` says the run will resume (probe of session 15: "must run: new point" with the
    // whole cost, while `run` resumed).
    let plan = granstudy_ok(env.path(), &["plan", "study.toml"]);
    assert!(
        plan.contains("resumes from its checkpoint at t =") && plan.contains("resume(s) so far"),
        "{plan}"
    );

    let o = command_with_interval(env.path(), RUN, "off")
        .output()
        .unwrap();
    let text = text_of(&o);
    assert!(o.status.success(), "{text}");
    assert!(text.contains("resuming from checkpoint at t ="), "{text}");
    assert!(
        checkpoints(&cache).is_empty(),
        "the checkpoint is removed once complete"
    );
    let meta: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(entries(&cache, "sim")[0].join("meta.json")).unwrap(),
    )
    .unwrap();
    assert_eq!(meta["info"]["resumes"], 1, "{meta}");

    let n = assert_caches_bitwise(&clean.path().join("cache"), &cache);
    for f in ["profiles.parquet", "series.parquet"] {
        let p = Path::new("reports/smoke").join(f);
        assert_parquet_bitwise(&clean.path().join(&p), &env.path().join(&p));
    }
    assert!(n > 10_000, "compared only {n} values");
    eprintln!(
        "SIGTERM + resume: {n} cached values compared bitwise, {:.1} s",
        t0.elapsed().as_secs_f64()
    );
}

/// Run `granstudy args` in `dir` with periodic checkpoints off, send SIGTERM 400 ms after the
/// first log line starting with `started`, and return its output once it has exited with 130.
fn sigterm_once_simulating(dir: &Path, args: &[&str], started: &str) -> String {
    let mut child = command_with_interval(dir, args, "off")
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let mut err = std::io::BufReader::new(child.stderr.take().unwrap());
    let mut text = String::new();
    loop {
        let mut line = String::new();
        use std::io::BufRead;
        if err.read_line(&mut line).unwrap() == 0 {
            panic!("the run ended before it started simulating: {text}");
        }
        text.push_str(&line);
        if line.starts_with(started) {
            break;
        }
    }
    std::thread::sleep(Duration::from_millis(400));
    let st = Command::new("kill")
        .args(["-TERM", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(st.success());
    std::io::Read::read_to_string(&mut err, &mut text).unwrap();
    let status = child.wait().unwrap();
    assert_eq!(status.code(), Some(130), "{text}");
    text
}

#[test]
fn a_continuation_resumed_from_its_checkpoint_keeps_its_origin() {
    // Two points, the second continuing from the first's end state; the child (65 τ) is
    // interrupted by SIGTERM and resumed. Its meta.json must still name the parent: the resumed
    // segment starts from the checkpoint, and only the checkpoint's header remembers where the
    // first segment started.
    let manifest = smoke_text()
        .replace("average = 10.0", "average = 60.0")
        .replace(
            "start = \"bagnold\"\nbagnold_amplitude = 0.07",
            "start = \"continue\"\ncontinue_along = \"scene.theta_deg\"",
        );
    assert!(manifest.contains("continue_along"), "smoke.toml changed");
    let env = Env::new(&manifest);
    let parent = command_with_interval(env.path(), &[RUN, &["--point", "0"]].concat(), "off")
        .output()
        .unwrap();
    assert!(parent.status.success(), "{}", text_of(&parent));
    let child_run = [RUN, &["--point", "1"]].concat();
    let text = sigterm_once_simulating(env.path(), &child_run, "start theta_deg=24");
    assert!(text.contains("continuing from the end state"), "{text}");
    assert!(text.contains("checkpoint written at t ="), "{text}");
    let o = command_with_interval(env.path(), &child_run, "off")
        .output()
        .unwrap();
    let text = text_of(&o);
    assert!(o.status.success(), "{text}");
    assert!(text.contains("resuming from checkpoint at t ="), "{text}");
    let cache = env.path().join("cache");
    let metas: Vec<serde_json::Value> = entries(&cache, "sim").iter().map(|e| meta_of(e)).collect();
    let child = metas
        .iter()
        .find(|m| m["info"]["resumes"] == 1)
        .unwrap_or_else(|| panic!("no resumed entry: {metas:?}"));
    let from = &child["info"]["continued_from"];
    assert_eq!(
        from["point"], "theta_deg=22 H=10 bc=BC1",
        "info of the resumed child: {}",
        child["info"]
    );
    assert!(from["contact_histories"].is_string(), "{from}");
}

/// The smoke study at one angle in a fresh environment, its cache and its simulation key.
fn one_point_smoke() -> (Env, granstudy::cache::Cache, String) {
    let manifest = smoke_text().replace("[22.0, 24.0]", "[22.0]");
    let env = Env::new(&manifest);
    let d = tempfile::tempdir().unwrap();
    let p = d.path().join("s.toml");
    std::fs::write(&p, &manifest).unwrap();
    let plan = Plan::load(&p).unwrap();
    let key = granstudy::study::keys::sim_key(&plan.points[0].spec);
    let cache = granstudy::cache::Cache::new(env.path().join("cache"));
    (env, cache, key)
}

#[test]
fn a_corrupt_checkpoint_is_ignored_and_the_run_starts_over() {
    let (env, cache, key) = one_point_smoke();
    let ck = checkpoint::path(&cache, &key);
    std::fs::create_dir_all(ck.parent().unwrap()).unwrap();
    std::fs::write(&ck, b"granstudy-sim-checkpoint-v1\0 garbage").unwrap();
    let plan = granstudy_ok(env.path(), &["plan", "study.toml"]);
    assert!(
        plan.contains("its checkpoint is unusable") && plan.contains("starts from t = 0"),
        "{plan}"
    );
    let o = command_with_interval(env.path(), RUN, "off")
        .output()
        .unwrap();
    let text = text_of(&o);
    assert!(o.status.success(), "{text}");
    assert!(text.contains("ignoring unusable checkpoint"), "{text}");
    assert!(!ck.exists());
    let meta: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(
            cache
                .entry_dir(granstudy::cache::Stage::Sim, &key)
                .join("meta.json"),
        )
        .unwrap(),
    )
    .unwrap();
    assert_eq!(meta["info"]["resumes"], 0, "{meta}");
}

#[test]
fn a_checkpoint_left_beside_a_complete_entry_is_removed_by_the_next_run() {
    // A kill between a simulation's commit and the removal of its checkpoint leaves both; the
    // next run reuses the entry and must not keep the checkpoint (tests/crash.rs met this window
    // in CI: a finished study with a checkpoint left in its cache).
    let (env, cache, key) = one_point_smoke();
    let first = command_with_interval(env.path(), RUN, "off")
        .output()
        .unwrap();
    assert!(first.status.success(), "{}", text_of(&first));
    let ck = checkpoint::path(&cache, &key);
    assert!(!ck.exists());
    std::fs::write(&ck, b"granstudy-sim-checkpoint-v1\0 stale").unwrap();
    let o = command_with_interval(env.path(), RUN, "off")
        .output()
        .unwrap();
    let text = text_of(&o);
    assert!(o.status.success(), "{text}");
    assert!(
        !text.contains("computed sim"),
        "the entry is reused: {text}"
    );
    assert!(!ck.exists(), "stale checkpoint kept: {text}");
}
