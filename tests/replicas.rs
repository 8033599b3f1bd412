//! Replicas as part of a study: validation of `run.replicas`, the plan's expansion (replica 0 is
//! exactly the point without replicas), incremental runs when R grows, the aggregated Parquet
//! rows and the report's calibration on the CI-sized smoke scene.
mod common;
use common::{granstudy_ok, smoke_text};
use granstudy::study::Plan;
use std::path::Path;

fn smoke_with(run_extra: &str, thetas: &str) -> String {
    smoke_text()
        .replace("[run]\n", &format!("[run]\n{run_extra}"))
        .replace(
            "\"scene.theta_deg\" = [22.0, 24.0]",
            &format!("\"scene.theta_deg\" = [{thetas}]"),
        )
}

fn plan_of(text: &str) -> Result<Plan, String> {
    common::plan_of("study.toml", text)
}

#[test]
fn replicas_out_of_range_are_refused_naming_the_key() {
    for bad in ["0", "-2", "65", "100000"] {
        let e = plan_of(&smoke_with(&format!("replicas = {bad}\n"), "22.0"))
            .err()
            .unwrap_or_else(|| panic!("replicas = {bad} accepted"));
        assert!(e.contains("run.replicas"), "{bad}: {e}");
        assert!(e.contains("1..=64"), "{bad}: {e}");
    }
    let e = plan_of(&smoke_with("replicas = 2.5\n", "22.0")).unwrap_err();
    assert!(e.contains("replicas"), "{e}");
}

#[test]
fn replica_zero_is_the_point_itself() {
    let one = plan_of(&smoke_with("", "22.0, 24.0")).unwrap();
    let three = plan_of(&smoke_with("replicas = 3\n", "22.0, 24.0")).unwrap();
    assert_eq!(one.points.len(), 2);
    assert_eq!(three.points.len(), 6);
    // Replica-0 points keep their indices and their exact specs (hence cache keys).
    for (a, b) in one.points.iter().zip(&three.points) {
        assert_eq!(b.replica, 0);
        assert_eq!(a.index, b.index);
        assert_eq!(a.spec.json(), b.spec.json());
        assert_eq!(
            granstudy::study::keys::sim_key(&a.spec),
            granstudy::study::keys::sim_key(&b.spec)
        );
    }
    // Replicas r ≥ 1 follow, r-major; they differ from replica 0 only in the seed.
    let mut seeds = std::collections::BTreeSet::new();
    for p in &three.points {
        let base = &three.points[p.index % 2];
        assert_eq!(p.replica, p.index / 2);
        let mut s = p.spec.clone();
        s.scene.seed = base.spec.scene.seed;
        assert_eq!(s.json(), base.spec.json());
        assert!(p
            .coords
            .iter()
            .any(|(k, v)| k == "run.replica" && v.to_string() == p.replica.to_string()));
        seeds.insert((p.spec.scene.theta_deg.to_bits(), p.spec.scene.seed));
    }
    assert_eq!(seeds.len(), 6, "every replica has its own seed");
    // Growing R keeps every existing replica's spec.
    let five = plan_of(&smoke_with("replicas = 5\n", "22.0, 24.0")).unwrap();
    for p in &three.points {
        let q = five
            .points
            .iter()
            .find(|q| q.replica == p.replica && q.spec.scene.theta_deg == p.spec.scene.theta_deg)
            .unwrap();
        assert_eq!(q.spec.json(), p.spec.json());
    }
}

fn run_study(dir: &Path) -> String {
    granstudy_ok(dir, &["run", "study.toml", "--jobs", "2", "--plain"])
}

#[test]
fn growing_replicas_reuses_the_cache_and_writes_aggregates() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(
        dir.path().join("study.toml"),
        smoke_with("replicas = 2\n", "22.0"),
    )
    .unwrap();
    let out = run_study(dir.path());
    assert!(out.contains("2 simulated"), "{out}");
    std::fs::write(
        dir.path().join("study.toml"),
        smoke_with("replicas = 3\n", "22.0"),
    )
    .unwrap();
    let out = run_study(dir.path());
    assert!(
        out.contains("1 simulated") && out.contains("2 reused"),
        "only the new replica runs: {out}"
    );

    let t =
        granstudy::store::read_table(&dir.path().join("reports/smoke/profiles.parquet")).unwrap();
    let kind = t.str("kind").expect("kind column");
    let rep = t.i64("replica").expect("replica column");
    let n_mean = kind.iter().filter(|k| *k == "mean").count();
    assert!(n_mean > 0);
    for (k, r) in kind.iter().zip(rep) {
        assert_eq!(k == "mean", *r == -1, "kind {k} with replica {r}");
    }
    for r in 0..3 {
        assert!(rep.contains(&r), "replica {r} rows");
    }
    // A mean row is the mean of the replicas' rows of the same bin.
    let y = t.f64("y").unwrap();
    let nu = t.f64("nu").unwrap();
    let i = kind.iter().position(|k| k == "mean").unwrap();
    let vals: Vec<f64> = (0..t.n_rows())
        .filter(|&j| kind[j] == "replica" && y[j] == y[i] && nu[j].is_finite())
        .map(|j| nu[j])
        .collect();
    assert!(!vals.is_empty());
    // Its count is the number of replicas holding the bin; a replica's own rows count 1.
    let nrep = t.i64("n_replicas").expect("n_replicas column");
    let holding = (0..t.n_rows())
        .filter(|&j| kind[j] == "replica" && y[j] == y[i])
        .count();
    assert_eq!(nrep[i] as usize, holding);
    assert!((0..t.n_rows()).all(|j| kind[j] == "mean" || nrep[j] == 1));
    let m = vals.iter().sum::<f64>() / vals.len() as f64;
    assert!(
        (nu[i] - m).abs() <= 1e-12 * m.abs().max(1.0),
        "{} vs {m}",
        nu[i]
    );

    // The report: every replica in `runs`, a calibration entry per quantity whose number of
    // pairs is that of the usable replicas, and one steadiness story per run.
    let js: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(dir.path().join("reports/smoke/summary.json")).unwrap(),
    )
    .unwrap();
    let runs = js["runs"].as_array().unwrap();
    assert_eq!(runs.len(), 3);
    let usable = runs
        .iter()
        .filter(|r| r["regime"]["usable"].as_bool().unwrap())
        .count();
    for r in runs {
        assert_eq!(r["steady"], r["regime"]["usable"], "{r}");
        assert_eq!(
            r["excluded"].is_null(),
            r["regime"]["usable"].as_bool().unwrap(),
            "{r}"
        );
    }
    let cal = js["replicas"]["calibration"].as_array().unwrap();
    assert!(cal.iter().any(|c| c["quantity"] == "nu"));
    for c in cal {
        let n = c["n_pairs"].as_u64().unwrap() as usize;
        assert!(n <= usable * (usable.max(1) - 1) / 2, "{c}");
        // R(R − 1)/2 pairs carry R − 1 degrees of freedom: never more than the pairs.
        let dof = c["dof"].as_u64().unwrap() as usize;
        assert!(dof <= n && (n == 0 || dof >= 1), "{c}");
        assert!(c["verdict"].is_string(), "{c}");
    }
    let md = std::fs::read_to_string(dir.path().join("reports/smoke/report.md")).unwrap();
    assert!(md.contains("## Replicas and the calibration of the errors"));
}
