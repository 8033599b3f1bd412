//! Crash safety: SIGKILL `granstudy run` at seeded random moments, many trials,
//! with frequent checkpoints. After every kill: `granstudy cache verify` passes (a killed run never
//! leaves an entry that looks complete but is not), every complete entry is bitwise equal to the
//! uninterrupted run's, and any checkpoint left is whole (it loads). Runs that follow a kill
//! resume from the checkpoint (counted from their "resuming from checkpoint" log line); every
//! completed study's Parquet files (cache entries and study outputs, decoded, every value by bit
//! pattern) equal the uninterrupted run's. Concurrency (several processes, one cache) is tested
//! in tests/pipeline.rs.
mod common;
use common::*;
use granstudy::cache::Cache;
use granstudy::study::{checkpoint, Plan};
use std::path::Path;
use std::process::Stdio;
use std::time::{Duration, Instant};

/// Trials (kills). Each costs its random delay (≤ 1 s, mean ≈ 0.5 s) plus a `cache verify`.
const TRIALS: usize = 40;

/// The smoke study with 20 τ of averaging (≈ 1 s per cold run on 2 cores), so that most kills
/// land inside a simulation.
fn manifest() -> String {
    smoke_text().replace("average = 10.0", "average = 20.0")
}

const RUN: &[&str] = &["run", "study.toml", "--jobs", "2", "--no-report", "--plain"];

fn compare_outputs(clean: &Path, dir: &Path) -> usize {
    let mut n = assert_caches_bitwise(&clean.join("cache"), &dir.join("cache"));
    for f in ["profiles.parquet", "series.parquet"] {
        let p = Path::new("reports/smoke").join(f);
        n += assert_parquet_bitwise(&clean.join(&p), &dir.join(&p));
    }
    n
}

#[test]
fn sigkill_at_random_moments_then_resume_is_bit_identical() {
    let t_start = Instant::now();
    let clean = tempfile::tempdir().unwrap();
    std::fs::write(clean.path().join("study.toml"), manifest()).unwrap();
    let o = command_with_interval(clean.path(), RUN, "off")
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let clean_sims = entries(&clean.path().join("cache"), "sim");

    let env = tempfile::tempdir().unwrap();
    let dir = env.path();
    std::fs::write(dir.join("study.toml"), manifest()).unwrap();
    let plan = Plan::load(&dir.join("study.toml")).unwrap();
    let cache = Cache::new(dir.join("cache"));
    let mut rng = Rng(0x5eed_2026);
    let (mut resumed, mut completed, mut ck_seen, mut entries_checked) = (0, 0, 0, 0);
    for trial in 0..TRIALS {
        let delay = rng.range(20, 1000);
        // Checkpoint intervals from "every series sample" to 0.3 s.
        let interval = ["0", "0.05", "0.1", "0.3"][rng.range(0, 4) as usize];
        let log = dir.join(format!("trial-{trial}.log"));
        let mut child = command_with_interval(dir, RUN, interval)
            .stdout(Stdio::null())
            .stderr(std::fs::File::create(&log).unwrap())
            .spawn()
            .unwrap();
        std::thread::sleep(Duration::from_millis(delay));
        let finished = matches!(child.try_wait(), Ok(Some(s)) if s.success());
        let _ = child.kill(); // SIGKILL
        let _ = child.wait();
        let text = std::fs::read_to_string(&log).unwrap_or_default();
        if text.contains("resuming from checkpoint at t =") {
            resumed += 1;
        }
        assert!(
            !text.contains("ignoring unusable checkpoint"),
            "trial {trial}: {text}"
        );
        let v = command_with_interval(dir, &["cache", "verify"], "off")
            .output()
            .unwrap();
        assert!(
            v.status.success(),
            "trial {trial} (kill at {delay} ms): {}",
            String::from_utf8_lossy(&v.stdout)
        );
        // Every complete-looking sim entry holds exactly the uninterrupted run's data.
        for e in entries(&dir.join("cache"), "sim") {
            let c = clean_sims
                .iter()
                .find(|c| c.file_name() == e.file_name())
                .expect("a sim entry of the study");
            assert_entry_bitwise(c, &e);
            entries_checked += 1;
        }
        // A checkpoint left by a kill is whole (rename is atomic).
        for ck in checkpoints(&dir.join("cache")) {
            let p = plan
                .points
                .iter()
                .find(|p| checkpoint::path(&cache, &granstudy::study::keys::sim_key(&p.spec)) == ck)
                .expect("a checkpoint of a study point");
            let key = granstudy::study::keys::sim_key(&p.spec);
            let got = checkpoint::load(&ck, &key, &p.spec);
            assert!(matches!(got, Ok(Some(_))), "trial {trial}: {:?}", got.err());
            ck_seen += 1;
        }
        if finished {
            completed += 1;
            compare_outputs(clean.path(), dir);
            assert!(checkpoints(&dir.join("cache")).is_empty());
            // Start the study over so that later kills hit the simulation again.
            std::fs::remove_dir_all(dir.join("cache")).unwrap();
            std::fs::remove_dir_all(dir.join("reports")).unwrap();
        }
    }
    // Finish the study without a kill.
    let o = command_with_interval(dir, RUN, "0.1").output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let n = compare_outputs(clean.path(), dir);
    assert!(checkpoints(&dir.join("cache")).is_empty());
    eprintln!(
        "{TRIALS} SIGKILL trials: {resumed} runs resumed from a checkpoint, {ck_seen} checkpoints \
         found whole after a kill, {entries_checked} complete entries checked bitwise, {completed} \
         studies completed between kills (+1 final), {n} values compared bitwise at the end; {:.1} s",
        t_start.elapsed().as_secs_f64()
    );
    // Resumption from a checkpoint (not a restart) must have been exercised, repeatedly.
    assert!(resumed >= 5, "only {resumed} resumed runs");
}
