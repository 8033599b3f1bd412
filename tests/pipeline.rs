//! End-to-end pipeline tests through the `granstudy` binary on the CI-sized smoke study.
//! Each test works in its own temporary directory (cache + reports).
mod common;
use common::{smoke_text, text_of, Env};
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

/// (simulated, profiled, reused) from the run's summary line.
fn counts(out: &str) -> (usize, usize, usize) {
    let line = out
        .lines()
        .find(|l| l.starts_with("study "))
        .unwrap_or_else(|| panic!("no summary line in:\n{out}"));
    let num = |word: &str| -> usize {
        let i = line
            .find(word)
            .unwrap_or_else(|| panic!("`{word}` not in `{line}`"));
        line[..i]
            .trim_end()
            .rsplit(' ')
            .next()
            .unwrap()
            .parse()
            .unwrap()
    };
    (num(" simulated"), num(" profiled"), num(" reused"))
}

#[test]
fn smoke_incremental_runs() {
    let env = Env::new(&smoke_text());
    // Cold cache: both points are simulated and profiled; the study's Parquet files appear.
    let out = env.ok(&["run", "study.toml", "--jobs", "2", "--no-report", "--plain"]);
    assert_eq!(counts(&out), (2, 2, 0), "{out}");
    assert!(env.path().join("reports/smoke/profiles.parquet").is_file());
    assert!(env.path().join("reports/smoke/series.parquet").is_file());
    assert_eq!(env.sim_entries().len(), 2);
    for e in env.sim_entries() {
        for f in [
            "samples.parquet",
            "series.parquet",
            "snapshots.parquet",
            "meta.json",
        ] {
            assert!(e.join(f).is_file(), "{} lacks {f}", e.display());
        }
    }
    // Second run: nothing computed, fast (< 2 s).
    let t0 = Instant::now();
    let out = env.ok(&["run", "study.toml", "--no-report", "--plain"]);
    let wall = t0.elapsed();
    assert_eq!(counts(&out), (0, 0, 2), "{out}");
    assert!(wall < Duration::from_secs(2), "cached re-run took {wall:?}");
    // `plan` says cached for both.
    let plan = env.ok(&["plan", "study.toml"]);
    assert_eq!(plan.matches("  cached").count(), 2, "{plan}");
    // Study and report settings change no result.
    let edited = smoke_text()
        .replace("description = ", "description = \"edited\" #")
        .replace("[model]", "[report]\ndensity_tol = 0.05\n\n[model]");
    env.write_manifest(&edited);
    let out = env.ok(&["run", "study.toml", "--no-report", "--plain"]);
    assert_eq!(counts(&out), (0, 0, 2), "{out}");
    // A profile setting re-runs only the profile stage.
    env.write_manifest(&smoke_text().replace("[measure]", "[measure]\ndy = 0.5"));
    let out = env.ok(&["run", "study.toml", "--no-report", "--plain"]);
    assert_eq!(counts(&out), (0, 2, 0), "{out}");
    // One more grid value: only the new point is computed; plan says why first.
    let grown = smoke_text().replace("[22.0, 24.0]", "[22.0, 24.0, 26.0]");
    env.write_manifest(&grown);
    let plan = env.ok(&["plan", "study.toml"]);
    assert!(
        plan.contains("must run: changed parameter vs nearest cached run: scene.theta_deg"),
        "{plan}"
    );
    let out = env.ok(&["run", "study.toml", "--no-report", "--plain"]);
    assert_eq!(counts(&out), (1, 1, 2), "{out}");
    // A changed engine fingerprint recomputes everything (the salt stands in for a code change).
    let plan = String::from_utf8_lossy(
        &env.cmd(&["plan", "study.toml"])
            .env("GRANSTUDY_FINGERPRINT_SALT", "x")
            .output()
            .unwrap()
            .stdout,
    )
    .to_string();
    assert_eq!(
        plan.matches("engine fingerprint changed").count(),
        3,
        "{plan}"
    );
    let o = env
        .cmd(&["run", "study.toml", "--no-report", "--plain"])
        .env("GRANSTUDY_FINGERPRINT_SALT", "x")
        .output()
        .unwrap();
    let out = text_of(&o);
    assert!(o.status.success(), "{out}");
    assert_eq!(counts(&out), (3, 3, 0), "{out}");
}

#[test]
fn fingerprints_exclude_report_cli_and_docs() {
    // The stage fingerprints (build.rs) hash only engine and measurement sources (+ study/simulate/);
    // so a change under src/report, src/cli.rs or docs cannot change any cache key.
    let b =
        std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("build.rs")).unwrap();
    let stages = &b[b.find("const STAGES").unwrap()..b.find("fn collect").unwrap()];
    for bad in [
        "src/report",
        "src/cli",
        "docs",
        "src/theory",
        "src/cache",
        "src/store",
    ] {
        assert!(
            !stages.contains(bad),
            "{bad} is part of a stage fingerprint"
        );
    }
    assert!(stages.contains("src/dem") && stages.contains("src/measure"));
}

#[test]
fn concurrent_runs_compute_each_point_once() {
    let env = Env::new(&smoke_text());
    let spawn = || {
        env.cmd(&["run", "study.toml", "--jobs", "1", "--no-report", "--plain"])
            .stdout(std::process::Stdio::piped())
            .stderr(std::process::Stdio::piped())
            .spawn()
            .unwrap()
    };
    let (a, b) = (spawn(), spawn());
    let (oa, ob) = (a.wait_with_output().unwrap(), b.wait_with_output().unwrap());
    let ta = text_of(&oa);
    let tb = text_of(&ob);
    assert!(oa.status.success(), "{ta}");
    assert!(ob.status.success(), "{tb}");
    let (sa, pa, _) = counts(&ta);
    let (sb, pb, _) = counts(&tb);
    assert_eq!(sa + sb, 2, "each point simulated exactly once:\n{ta}\n{tb}");
    assert_eq!(pa + pb, 2, "each point profiled exactly once:\n{ta}\n{tb}");
    assert_eq!(env.sim_entries().len(), 2);
}

#[test]
fn corrupt_entry_is_detected_and_recomputed() {
    let env = Env::new(&smoke_text());
    env.ok(&["run", "study.toml", "--no-report", "--plain"]);
    let verify = env.ok(&["cache", "verify"]);
    assert!(verify.contains("0 corrupt"), "{verify}");
    // Flip one byte in the middle of one entry's series.
    let victim = env.sim_entries()[0].join("series.parquet");
    let mut bytes = std::fs::read(&victim).unwrap();
    let mid = bytes.len() / 2;
    bytes[mid] ^= 0xff;
    std::fs::write(&victim, &bytes).unwrap();
    let o = env.run(&["cache", "verify"]);
    let text = text_of(&o);
    assert!(
        !o.status.success(),
        "verify must fail on a corrupt entry:\n{text}"
    );
    assert!(
        text.contains("CORRUPT sim") && text.contains("series.parquet"),
        "{text}"
    );
    let out = env.ok(&["run", "study.toml", "--no-report", "--plain"]);
    assert!(
        out.contains("corrupt"),
        "run must say it found a corrupt entry:\n{out}"
    );
    assert_eq!(
        counts(&out).0,
        1,
        "only the corrupt simulation is recomputed:\n{out}"
    );
    assert!(env.ok(&["cache", "verify"]).contains("0 corrupt"));
    // A truncated meta.json: the entry is incomplete, never used.
    let meta = env.sim_entries()[1].join("meta.json");
    let m = std::fs::read(&meta).unwrap();
    std::fs::write(&meta, &m[..m.len() / 2]).unwrap();
    let out = env.ok(&["run", "study.toml", "--no-report", "--plain"]);
    assert_eq!(counts(&out).0, 1, "{out}");
}

#[test]
fn interrupted_run_leaves_no_partial_entry() {
    // A longer single point so that the signal arrives mid-run.
    let text = smoke_text()
        .replace("average = 10.0", "average = 1000.0")
        .replace("[22.0, 24.0]", "[22.0]");
    let env = Env::new(&text);
    let child = env
        .cmd(&["run", "study.toml", "--no-report", "--plain"])
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    std::thread::sleep(Duration::from_millis(1500));
    // Meanwhile `plan` sees the point as running elsewhere (its lock is held).
    let plan = env.ok(&["plan", "study.toml"]);
    assert!(plan.contains("running elsewhere (locked)"), "{plan}");
    let st = Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(st.success());
    let o = child.wait_with_output().unwrap();
    let text = text_of(&o);
    assert_eq!(o.status.code(), Some(130), "{text}");
    assert!(text.contains("interrupted"), "{text}");
    assert!(env.sim_entries().is_empty(), "no entry may look complete");
    // No temporary directory is left either.
    for sh in std::fs::read_dir(env.path().join("cache/sim"))
        .into_iter()
        .flatten()
        .flatten()
    {
        for e in std::fs::read_dir(sh.path()).unwrap().flatten() {
            assert!(
                !e.file_name().to_string_lossy().starts_with(".tmp-"),
                "left {}",
                e.path().display()
            );
        }
    }
}

#[test]
fn cache_ls_and_gc() {
    let env = Env::new(&smoke_text());
    env.ok(&["run", "study.toml", "--no-report", "--plain"]);
    let ls = env.ok(&["cache", "ls"]);
    assert!(ls.contains("4 entries"), "{ls}");
    // Entries are named by the parameters that tell runs apart, numbers as plan writes them.
    assert!(
        ls.contains("theta_deg=22 H=10 bc=BC1 L=10 seed=1 mu=0.5 e=0.92 start=bagnold average=10"),
        "{ls}"
    );
    // Keep only point 0: a manifest with one grid value.
    std::fs::write(
        env.path().join("one.toml"),
        smoke_text().replace("[22.0, 24.0]", "[22.0]"),
    )
    .unwrap();
    // Checkpoint files beside every sim entry, as a killed run leaves them: `<key>.ckpt` and a
    // half-written `<key>.ckpt.tmp-<pid>`. gc keeps the checkpoint of a kept point only.
    let sim = env.path().join("cache/sim");
    let mut planted = Vec::new();
    for sh in std::fs::read_dir(&sim).unwrap().flatten() {
        for e in std::fs::read_dir(sh.path()).unwrap().flatten() {
            if e.path().is_dir() && !e.file_name().to_string_lossy().starts_with('.') {
                let key = e.file_name().to_string_lossy().to_string();
                for name in [format!("{key}.ckpt"), format!("{key}.ckpt.tmp-999")] {
                    std::fs::write(sh.path().join(&name), b"checkpoint").unwrap();
                    planted.push((sh.path().join(&key), sh.path().join(name)));
                }
            }
        }
    }
    assert_eq!(planted.len(), 4);
    let gc = env.ok(&["cache", "gc", "one.toml"]);
    // Point 1's sim and profile entries, their lock files, and three checkpoint files.
    assert!(gc.contains("removed 7 item(s) (2 entr"), "{gc}");
    for (entry, file) in &planted {
        let is_ckpt = file.extension().is_some_and(|x| x == "ckpt");
        let should_stay = entry.exists() && is_ckpt;
        assert_eq!(file.exists(), should_stay, "{} after gc", file.display());
    }
    let out = env.ok(&["run", "one.toml", "--no-report", "--plain"]);
    assert_eq!(counts(&out), (0, 0, 1), "{out}");
}

#[test]
fn cli_errors_are_one_line_and_nonzero() {
    let env = Env::new("[study]\nname = \"x\"\n[scene]\ntheta_deg = 95.0\n");
    let o = env.run(&["run", "study.toml"]);
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(err.trim().lines().count(), 1, "{err}");
    assert!(
        err.contains("study.toml:4") && err.contains("scene.theta_deg"),
        "{err}"
    );
    let o = env.run(&["report", "nonexistent.toml"]);
    assert!(!o.status.success());
    let o = env.run(&["run", "study.toml", "--point", "7"]);
    assert!(!o.status.success());
    for sub in ["run", "plan", "report", "cache", "bench", "theory", "slurm"] {
        let o = env.run(&[sub, "--help"]);
        assert!(o.status.success(), "{sub} --help");
    }
}

#[test]
fn outputs_do_not_depend_on_the_number_of_jobs() {
    let a = Env::new(&smoke_text());
    let b = Env::new(&smoke_text());
    a.ok(&["run", "study.toml", "--jobs", "1", "--no-report", "--plain"]);
    b.ok(&["run", "study.toml", "--jobs", "2", "--no-report", "--plain"]);
    for f in [
        "reports/smoke/profiles.parquet",
        "reports/smoke/series.parquet",
    ] {
        assert_eq!(
            std::fs::read(a.path().join(f)).unwrap(),
            std::fs::read(b.path().join(f)).unwrap(),
            "{f} differs"
        );
    }
    let (ea, eb) = (a.sim_entries(), b.sim_entries());
    assert_eq!(
        ea.iter().map(|p| p.file_name()).collect::<Vec<_>>(),
        eb.iter().map(|p| p.file_name()).collect::<Vec<_>>()
    );
    for (x, y) in ea.iter().zip(&eb) {
        for f in ["samples.parquet", "series.parquet", "snapshots.parquet"] {
            assert_eq!(
                std::fs::read(x.join(f)).unwrap(),
                std::fs::read(y.join(f)).unwrap(),
                "{f} differs"
            );
        }
    }
}

#[test]
fn smoke_study_end_to_end_with_report() {
    // The whole pipeline as a user runs it: `granstudy run studies/smoke.toml`, report included.
    let env = Env::new(&smoke_text());
    let t0 = Instant::now();
    let out = env.ok(&["run", "study.toml", "--plain"]);
    let cold = t0.elapsed();
    assert_eq!(counts(&out), (2, 2, 0), "{out}");
    let dir = env.path().join("reports/smoke");
    for f in [
        "profiles.parquet",
        "series.parquet",
        "summary.json",
        "report.md",
        "report.html",
    ] {
        assert!(dir.join(f).is_file(), "missing {f}");
    }
    // Issue 3: the smoke study runs in < 1 min (here ~1 s in release on 2 cores).
    assert!(
        cold < Duration::from_secs(60),
        "cold smoke run took {cold:?}"
    );
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["study"], "smoke");
    assert_eq!(summary["runs"].as_array().unwrap().len(), 2);
    // Second run, report included: nothing computed, < 2 s.
    let t0 = Instant::now();
    let out = env.ok(&["run", "study.toml", "--plain"]);
    let warm = t0.elapsed();
    assert_eq!(counts(&out), (0, 0, 2), "{out}");
    assert!(
        warm < Duration::from_secs(2),
        "cached re-run with report took {warm:?}"
    );
    // The plain log says where the study stands (throttled, and always at the last point).
    let o = env.run(&["run", "study.toml", "--plain", "--no-report"]);
    assert!(o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(
        err.matches("study: 2 of 2 points done (").count(),
        1,
        "{err}"
    );
    // `report` from the cache alone, strict: everything is there.
    std::fs::remove_dir_all(&dir).unwrap();
    env.ok(&["report", "study.toml", "--strict"]);
    assert!(dir.join("report.md").is_file());
    // A new grid value not computed: strict report fails and names it; plain report names it too.
    env.write_manifest(&smoke_text().replace("[22.0, 24.0]", "[22.0, 24.0, 26.0]"));
    let o = env.run(&["report", "study.toml", "--strict"]);
    assert!(!o.status.success());
    assert!(
        String::from_utf8_lossy(&o.stderr).contains("theta_deg=26"),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let out = env.ok(&["report", "study.toml"]);
    assert!(
        out.contains("missing") && out.contains("theta_deg=26"),
        "{out}"
    );
}

#[test]
fn theory_subcommand_prints_the_kinetic_functions() {
    let env = Env::new(&smoke_text());
    let out = env.ok(&["theory", "--nu", "0.8", "--json"]);
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert!(v["g0"].as_f64().unwrap() > 1.0);
    let o = env.run(&["theory", "--nu", "1.5"]);
    assert!(!o.status.success());
}

#[test]
fn sigkill_at_any_moment_never_leaves_a_complete_looking_partial_entry() {
    // Kill -9 the run at spread-out moments (simulation, Parquet writing, commit, report), 6 trials;
    // after each, every entry that exists verifies, and the study finally completes with outputs
    // byte-identical to an uninterrupted run's.
    let clean = Env::new(&smoke_text());
    clean.ok(&["run", "study.toml", "--no-report", "--plain"]);
    let env = Env::new(&smoke_text());
    for delay_ms in [30u64, 120, 220, 300, 380, 450] {
        let mut child = env
            .cmd(&["run", "study.toml", "--jobs", "2", "--no-report", "--plain"])
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::null())
            .spawn()
            .unwrap();
        std::thread::sleep(Duration::from_millis(delay_ms));
        let _ = child.kill(); // SIGKILL
        let _ = child.wait();
        let verify = env.run(&["cache", "verify"]);
        assert!(
            verify.status.success(),
            "after a kill at {delay_ms} ms: {}",
            String::from_utf8_lossy(&verify.stdout)
        );
        // Wipe the finished entries now and then so later kills hit the simulation again.
        if delay_ms % 200 == 120 {
            let _ = std::fs::remove_dir_all(env.path().join("cache"));
        }
    }
    env.ok(&["run", "study.toml", "--no-report", "--plain"]);
    for f in [
        "reports/smoke/profiles.parquet",
        "reports/smoke/series.parquet",
    ] {
        assert_eq!(
            std::fs::read(env.path().join(f)).unwrap(),
            std::fs::read(clean.path().join(f)).unwrap(),
            "{f} differs"
        );
    }
}

/// A point the engine stops (here: `run.max_overlap` far below the overlaps a flowing pile
/// reaches) is a result, not a crash: the run exits 0, says FAILED and why, the other point is
/// computed and reported, the report names the stopped point with the engine's reason, and the
/// failure is recorded so a re-run does not repeat the doomed simulation. `--strict` turns it
/// into exit code 1; `plan` shows it; `cache gc` keeps the record while a manifest keeps the point.
#[test]
fn engine_stopped_point_is_recorded_reported_and_not_rerun() {
    let text = smoke_text().replace(
        "\"scene.theta_deg\" = [22.0, 24.0]",
        "\"scene.theta_deg\" = [22.0]\ninclude = [{ \"scene.theta_deg\" = 24.0, \"run.max_overlap\" = 1e-4 }]",
    );
    let env = Env::new(&text);
    let out = env.ok(&["run", "study.toml", "--plain", "--jobs", "2"]);
    assert!(
        out.contains("FAILED: 1 point(s) stopped, and re-running repeats each stop"),
        "{out}"
    );
    assert!(out.contains("overlaps"), "{out}");
    assert_eq!(counts(&out).0, 1, "{out}");
    let report = std::fs::read_to_string(env.path().join("reports/smoke/report.md")).unwrap();
    assert!(
        report.contains("the engine stopped it:") && report.contains("safe limit"),
        "the report must name the stopped point and the reason"
    );
    let rec: Vec<PathBuf> = std::fs::read_dir(env.path().join("cache/sim"))
        .unwrap()
        .flatten()
        .flat_map(|sh| std::fs::read_dir(sh.path()).unwrap().flatten())
        .map(|e| e.path())
        .filter(|p| p.to_string_lossy().ends_with(".failed.json"))
        .collect();
    assert_eq!(rec.len(), 1, "one failure record");
    // Re-run: nothing simulated, the record is reported instead.
    let again = env.ok(&["run", "study.toml", "--plain"]);
    assert_eq!(counts(&again).0, 0, "{again}");
    assert!(again.contains("recorded earlier"), "{again}");
    let plan = env.ok(&["plan", "study.toml"]);
    assert!(
        plan.contains("stopped, not re-run: the engine stopped it in an earlier run"),
        "{plan}"
    );
    let o = env.run(&["run", "study.toml", "--plain", "--strict"]);
    assert_eq!(o.status.code(), Some(1), "--strict must fail");
    env.ok(&["cache", "gc", "study.toml"]);
    assert!(rec[0].exists(), "gc must keep the record of a kept point");
}
