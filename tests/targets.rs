//! Error-targeted averaging (`run.average = "auto"`) on a CI-sized scene (N = 100 disks, tens of
//! τ): a met target, a target the cap stops (a valid, cached entry whose verdict names the
//! quantity, its reached error and the cap), the extension of a cached run to a tighter target
//! (bit-identical to a run from t = 0, resumed from the cached end), the floor `average_min` (a run
//! that would meet its target early stops at or after it; a higher floor extends a cached run),
//! the plan's estimate, and the refusals of bad input, each naming its key.
mod common;
use common::{checkpoint_bytes, from_checkpoint_bytes, granstudy, meta_of, sim_entry};
use std::path::{Path, PathBuf};

/// The smoke scene (H = 10, L = 10) at θ = 22°, with softer contacts (k_n = 4e4, so dt = 5e-4
/// keeps 20 steps per collision) to make its hundreds of τ cost seconds, with `average` and
/// extra `[run]` lines.
fn manifest(average: &str, extra: &str) -> String {
    format!(
        r#"[study]
name = "targets"

[model]
kn = 4e4
restitution = 0.92

[scene]
theta_deg = 22.0
H = 10
L = 10.0
bc = "BC1"
seed = 1
start = "bagnold"
bagnold_amplitude = 0.07

[run]
dt = 5e-4
transient = 5.0
block = 1.0
series_dt = 0.1
snapshot_dt = 2.0
average = {average}
{extra}

[measure]
bottom = 2.0
bulk_from_base = 3.0
bulk_from_surface = 3.0
"#
    )
}

/// `granstudy run` of `text` in `dir` with cache `cache`; returns the log.
fn run(dir: &Path, cache: &str, text: &str) -> String {
    std::fs::write(dir.join("study.toml"), text).unwrap();
    let (ok, out) = granstudy(
        dir,
        &[
            "run",
            "study.toml",
            "--jobs",
            "1",
            "--plain",
            "--cache-dir",
            cache,
        ],
    );
    assert!(ok, "{out}");
    out
}

fn summary(dir: &Path) -> serde_json::Value {
    serde_json::from_str(
        &std::fs::read_to_string(dir.join("reports/targets/summary.json")).unwrap(),
    )
    .unwrap()
}

fn entry(dir: &Path, cache: &str, key: &str) -> PathBuf {
    sim_entry(&dir.join(cache), key)
}

fn info(dir: &Path, cache: &str, key: &str) -> serde_json::Value {
    meta_of(&entry(dir, cache, key))["info"].clone()
}

/// The one run's key and its entry's `info`.
fn the_run(dir: &Path, cache: &str) -> (String, serde_json::Value) {
    let js = summary(dir);
    let key = js["runs"][0]["key"].as_str().unwrap().to_string();
    let i = info(dir, cache, &key);
    (key, i)
}

#[test]
fn a_met_target_stops_on_the_profile_stages_own_error() {
    let dir = tempfile::tempdir().unwrap();
    let text = manifest(
        "\"auto\"",
        "target = { nu = 0.05 }\naverage_check = 10.0\naverage_max = 600.0",
    );
    let out = run(dir.path(), "cache", &text);
    let (_, i) = the_run(dir.path(), "cache");
    let a = &i["averaging"];
    assert_eq!(a["met"], true, "{a}\n{out}");
    assert!(
        a["verdict"].as_str().unwrap().starts_with("met: nu ± "),
        "{a}"
    );
    assert_eq!(
        a["lower_bound"], false,
        "a met target is a calibrated error: {a}"
    );
    let length = a["length"].as_f64().unwrap();
    // Stopped at a check (a multiple of average_check), before the cap.
    assert!(length < 600.0, "{a}");
    assert!(
        (length / 10.0 - (length / 10.0).round()).abs() < 1e-9,
        "{a}"
    );
    assert_eq!(a["checks"].as_f64().unwrap(), (length / 10.0).round());
    // The reached error is the one the profile stage reports for the run (same estimator, same
    // data: equal to the last bit).
    let js = summary(dir.path());
    let run0 = &js["runs"][0];
    let reported = run0["bulk"]["nu"]["err"].as_f64().unwrap();
    let reached = a["reached"]["nu"]["err"].as_f64().unwrap();
    assert_eq!(reached, reported, "{a}");
    assert!(reached <= 0.05);
    assert_eq!(run0["averaging"]["met"], true);
    // The series' averaging phase has exactly that length (its last sample at the end).
    let steps = i["steps"].as_f64().unwrap();
    assert!((steps * 5e-4 - (5.0 + length)).abs() < 1e-6, "{i}");
}

#[test]
fn an_unreachable_target_ends_at_the_cap_with_a_verdict_and_stays_cached() {
    let dir = tempfile::tempdir().unwrap();
    let text = manifest(
        "\"auto\"",
        "target = { nu = 1e-6, T_over_gdot2 = 0.3 }\naverage_check = 10.0\naverage_max = 25.0",
    );
    let out = run(dir.path(), "cache", &text);
    assert!(out.contains("cap reached"), "{out}");
    let (key, i) = the_run(dir.path(), "cache");
    let a = &i["averaging"];
    assert_eq!(a["met"], false, "{a}");
    assert_eq!(a["length"].as_f64().unwrap(), 25.0, "{a}");
    let v = a["verdict"].as_str().unwrap();
    let err = a["reached"]["nu"]["err"].as_f64().unwrap();
    assert!(
        v.starts_with("cap reached: nu reached ± ")
            && v.contains(&format!("{err:.3e}"))
            && v.contains("> target 1.000e-6")
            && v.ends_with("at cap 25 τ"),
        "{v}"
    );
    // A valid entry: reused by the next run, cached in the plan, in the report with its verdict.
    let out = run(dir.path(), "cache", &text);
    assert!(
        out.contains("0 simulated") || !out.contains("computed sim"),
        "{out}"
    );
    let (ok, plan) = granstudy(dir.path(), &["plan", "study.toml", "--cache-dir", "cache"]);
    assert!(ok && plan.contains("1 cached"), "{plan}");
    let js = summary(dir.path());
    assert_eq!(js["runs"][0]["key"], key.as_str());
    assert_eq!(js["runs"][0]["averaging"]["met"], false);
    let md = std::fs::read_to_string(dir.path().join("reports/targets/report.md")).unwrap();
    assert!(
        md.contains("TARGET NOT MET, cap reached: nu reached"),
        "{md}"
    );
}

fn files_equal(a: &Path, b: &Path, name: &str) {
    let (x, y) = (
        std::fs::read(a.join(name)).unwrap(),
        std::fs::read(b.join(name)).unwrap(),
    );
    assert!(
        x == y,
        "{name} differs between the extended and the from-scratch run"
    );
}

/// An extended run (`key`, `info` in the cache "cache") against the same manifest run from t = 0
/// in a fresh cache: same key, same step count and record, the same stored files byte for byte.
fn assert_same_as_from_rest(d: &Path, text: &str, key: &str, info: &serde_json::Value) {
    let out = run(d, "fresh", text);
    assert!(!out.contains("extending"), "{out}");
    let (key_c, info_c) = the_run(d, "fresh");
    assert_eq!(key, key_c);
    assert_eq!(info_c["steps_start"], 0);
    assert_eq!(info["steps"], info_c["steps"]);
    assert_eq!(info["averaging"], info_c["averaging"]);
    let (eb, ec) = (entry(d, "cache", key), entry(d, "fresh", &key_c));
    for f in ["samples.parquet", "series.parquet", "snapshots.parquet"] {
        files_equal(&eb, &ec, f);
    }
}

#[test]
fn a_tighter_target_extends_the_cached_run_bit_identically() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let loose = manifest(
        "\"auto\"",
        "target = { nu = 0.05 }\naverage_check = 10.0\naverage_max = 30.0",
    );
    let tight = manifest(
        "\"auto\"",
        "target = { nu = 1e-6 }\naverage_check = 10.0\naverage_max = 45.0",
    );
    run(d, "cache", &loose);
    let (key_a, info_a) = the_run(d, "cache");
    let len_a = info_a["averaging"]["length"].as_f64().unwrap();
    let steps_a = info_a["steps"].as_u64().unwrap();
    assert_eq!(info_a["steps_start"], 0);

    // The plan knows it will extend, and estimates the averaging from the cached errors.
    std::fs::write(d.join("study.toml"), &tight).unwrap();
    let (ok, plan) = granstudy(d, &["plan", "study.toml", "--cache-dir", "cache"]);
    assert!(ok, "{plan}");
    assert!(
        plan.contains(&format!("extends cached run {}", &key_a[..12])),
        "{plan}"
    );
    // `cache gc` keeps the run the point will extend (probe of session 15: it removed it, and
    // the averaging would have restarted from t = 0).
    let (ok, gc) = granstudy(
        d,
        &[
            "cache",
            "gc",
            "--dry-run",
            "study.toml",
            "--cache-dir",
            "cache",
        ],
    );
    assert!(ok, "{gc}");
    assert!(
        !gc.contains(&key_a[..12]),
        "gc would remove the extendable run: {gc}"
    );

    let out = run(d, "cache", &tight);
    assert!(
        out.contains(&format!(
            "extending theta_deg=22 H=10 bc=BC1 from t = {} τ",
            steps_a as f64 * 5e-4
        )),
        "{out}"
    );
    assert!(out.contains("cached target nu = 0.05"), "{out}");
    let (key_b, info_b) = the_run(d, "cache");
    assert_ne!(key_a, key_b);
    // Resumed from the cached end: it did not simulate the first steps_a steps again.
    assert_eq!(info_b["steps_start"].as_u64().unwrap(), steps_a, "{info_b}");
    assert_eq!(info_b["extended_from"]["key"], key_a.as_str());
    assert_eq!(info_b["extended_from"]["average"].as_f64().unwrap(), len_a);
    assert_eq!(info_b["averaging"]["length"].as_f64().unwrap(), 45.0);
    // The same point from t = 0 in another cache.
    assert_same_as_from_rest(d, &tight, &key_b, &info_b);
    // A looser target than a cached run's cannot reuse it (it stops earlier): computed anew,
    // and the log says why.
    let looser = manifest(
        "\"auto\"",
        "target = { nu = 0.09 }\naverage_check = 10.0\naverage_max = 45.0",
    );
    std::fs::write(d.join("study.toml"), &looser).unwrap();
    let (ok, out) = granstudy(
        d,
        &[
            "run",
            "study.toml",
            "--jobs",
            "1",
            "--plain",
            "--cache-dir",
            "fresh",
        ],
    );
    assert!(ok, "{out}");
    assert!(
        out.contains("not extended") && out.contains("tighter than 0.09"),
        "{out}"
    );
}

/// The first line of the error `granstudy plan` prints for `text`.
fn refusal(text: &str) -> String {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("study.toml"), text).unwrap();
    let (ok, out) = granstudy(dir.path(), &["plan", "study.toml"]);
    assert!(!ok, "accepted:\n{text}\n{out}");
    out
}

#[test]
fn bad_averaging_keys_are_refused_naming_the_key_and_range() {
    let cases: &[(&str, &str, &str, &str)] = &[
        ("\"auto\"", "", "`run.average`", "needs error targets"),
        (
            "\"auto\"",
            "target = {}",
            "`run.target`",
            "at least one target",
        ),
        (
            "\"auto\"",
            "target = { nu = 0.0 }",
            "`run.target.nu`",
            "[1e-6, 0.1]",
        ),
        (
            "\"auto\"",
            "target = { nu = -0.001 }",
            "`run.target.nu`",
            "[1e-6, 0.1]",
        ),
        (
            "\"auto\"",
            "target = { nu = nan }",
            "`run.target.nu`",
            "[1e-6, 0.1]",
        ),
        (
            "\"auto\"",
            "target = { nu = 5.0 }",
            "`run.target.nu`",
            "absolute",
        ),
        (
            "\"auto\"",
            "target = { T_over_gdot2 = 0.0 }",
            "`run.target.T_over_gdot2`",
            "[1e-5, 0.5]",
        ),
        (
            "\"auto\"",
            "target = { viscosity = 0.1 }",
            "`run.target.viscosity`",
            "is not a quantity",
        ),
        (
            "10.0",
            "target = { nu = 0.001 }",
            "`run.target`",
            "only with run.average = \"auto\"",
        ),
        (
            "10.0",
            "average_max = 100.0",
            "`run.average_max`",
            "only with",
        ),
        (
            "10.0",
            "average_check = 10.0",
            "`run.average_check`",
            "only with",
        ),
        (
            "\"auto\"",
            "target = { nu = 0.001 }\naverage_check = 20.0\naverage_max = 10.0",
            "`run.average_max`",
            "≥ run.average_check = 20",
        ),
        (
            "\"auto\"",
            "target = { nu = 0.001 }\naverage_check = 2.5",
            "`run.average_check`",
            "multiple of run.block",
        ),
        (
            "\"auto\"",
            "target = { nu = 0.001 }\naverage_check = 1.0",
            "`run.average_check`",
            "≥ 2 blocks",
        ),
        (
            "\"auto\"",
            "target = { nu = 0.001 }\naverage_check = 0.0",
            "`run.average_check`",
            "multiple of run.block",
        ),
        (
            "\"auto\"",
            "target = { nu = 0.001 }\naverage_max = -5.0",
            "`run.average_max`",
            "≥ run.average_check",
        ),
        (
            "\"auto\"",
            "target = { nu = 0.001 }\naverage_max = 1e12",
            "`run.average_max`",
            "at most 1e9 steps",
        ),
        ("\"sometimes\"", "", "run.average", "\"auto\""),
        (
            "10.0",
            "average_min = 100.0",
            "`run.average_min`",
            "only with",
        ),
        (
            "\"auto\"",
            "target = { nu = 0.001 }\naverage_min = -10.0",
            "`run.average_min`",
            "in (0, run.average_max = 3000]",
        ),
        (
            "\"auto\"",
            "target = { nu = 0.001 }\naverage_min = nan",
            "`run.average_min`",
            "multiple of run.block = 1",
        ),
        (
            "\"auto\"",
            "target = { nu = 0.001 }\naverage_min = inf",
            "`run.average_min`",
            "multiple of run.block = 1",
        ),
        (
            "\"auto\"",
            "target = { nu = 0.001 }\naverage_min = 10.5",
            "`run.average_min`",
            "multiple of run.block = 1",
        ),
        (
            "\"auto\"",
            "target = { nu = 0.001 }\naverage_min = 3010.0",
            "`run.average_min`",
            "in (0, run.average_max = 3000]",
        ),
        (
            "\"auto\"",
            "target = { nu = 0.001 }\naverage_max = 100.0\naverage_min = 110.0",
            "`run.average_min`",
            "run.average_max = 100]",
        ),
    ];
    for (average, extra, key, range) in cases {
        let e = refusal(&manifest(average, extra));
        assert!(
            e.contains(key) && e.contains(range),
            "average = {average}, {extra:?}: expected {key} and {range:?} in\n{e}"
        );
    }
    // Valid: the defaults of the cap (3000 τ) and the check (50 τ) with run.block = 1.
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(
        dir.path().join("study.toml"),
        manifest("\"auto\"", "target = { nu = 0.001, T_over_gdot2 = 0.02 }"),
    )
    .unwrap();
    let (ok, out) = granstudy(dir.path(), &["plan", "study.toml"]);
    assert!(ok, "{out}");
    assert!(
        out.contains("averaging to T_over_gdot2 = 2 %, nu = 0.001: ≈ 3000 τ")
            && out.contains("upper bound, the cap 3000 τ"),
        "{out}"
    );
}

#[test]
fn a_fixed_average_keeps_its_key() {
    // The new optional fields are absent from a fixed-average spec: its JSON, hence its cache
    // key, is what it was before error targets existed.
    let plan = common::plan_of("s.toml", &manifest("10.0", "")).unwrap();
    let j = plan.points[0].spec.sim_json();
    assert!(j.contains("\"average\":10.0"), "{j}");
    assert!(!j.contains("target") && !j.contains("average_max") && !j.contains("average_check"));
    assert!(!j.contains("average_min"), "{j}");
    // Nor is an absent floor in an auto spec's JSON.
    let plan = common::plan_of("s.toml", &manifest("\"auto\"", "target = { nu = 0.01 }")).unwrap();
    let j = plan.points[0].spec.sim_json();
    assert!(
        j.contains("average_max") && !j.contains("average_min"),
        "{j}"
    );
}

#[test]
fn the_grid_varies_the_floor_and_the_floor_is_part_of_the_key() {
    let text = format!(
        "{}\n[grid]\n\"run.average_min\" = [100.0, 200.0]\n",
        manifest("\"auto\"", "target = { nu = 0.01 }")
    );
    let plan = common::plan_of("s.toml", &text).unwrap();
    assert_eq!(plan.points.len(), 2);
    let (a, b) = (&plan.points[0].spec, &plan.points[1].spec);
    assert_eq!(a.run.average_min, Some(100.0));
    assert_eq!(b.run.average_min, Some(200.0));
    assert_ne!(a.sim_json(), b.sim_json());
    // One family: the higher floor can extend the lower one's run.
    use granstudy::study::targets;
    assert_eq!(targets::family_key(a), targets::family_key(b));
}

fn spec_of(extra: &str) -> granstudy::study::RunSpec {
    let plan = common::plan_of("s.toml", &manifest("\"auto\"", extra)).unwrap();
    plan.points[0].spec.clone()
}

/// A cached entry of `spec`'s family that averaged `length` τ and reached ν ± `err`.
fn cached(
    spec: &granstudy::study::RunSpec,
    length: f64,
    err: f64,
    lower: bool,
) -> (String, granstudy::cache::Meta) {
    use granstudy::study::targets;
    let key = "ab".repeat(32);
    let meta = serde_json::json!({
        "stage": "sim", "key": key, "spec": {}, "granstudy_version": "x", "fingerprint": "f",
        "host": "h", "wall_s": 1.0, "threads": 1, "created_unix": 0, "files": {},
        "info": {
            "family": targets::family_key(spec),
            "siblings": targets::sibling_key(spec),
            "averaging": {
                "mode": "auto", "targets": {"nu": 0.01}, "relative": {"nu": false}, "check": 10.0,
                "cap": 1000.0, "length": length, "checks": 10, "met": true, "verdict": "met",
                "lower_bound": lower, "basis": "",
                "reached": {"nu": {"value": 0.78, "err": err, "measure": err, "relative": false}},
            },
        },
    });
    (key, serde_json::from_value(meta).unwrap())
}

#[test]
fn the_plan_estimates_the_averaging_from_a_cached_run_as_t_over_err_squared() {
    use granstudy::study::targets;
    let spec = spec_of("target = { nu = 0.001 }\naverage_check = 10.0\naverage_max = 3000.0");
    // Halving the error takes four times the averaging: 100 τ at ± 0.002 → 400 τ for ± 0.001.
    let e = targets::estimate(&spec, "other", &[cached(&spec, 100.0, 0.002, false)]).unwrap();
    assert!((e.average - 400.0).abs() < 1e-9, "{e:?}");
    assert!(
        e.basis.contains("estimated from cached run abababababab"),
        "{e:?}"
    );
    // Beyond the cap: the cap, and the plan says the target will not be met.
    let e = targets::estimate(&spec, "other", &[cached(&spec, 100.0, 0.01, false)]).unwrap();
    assert_eq!(e.average, 3000.0);
    assert!(e.basis.contains("exceeds the cap"), "{e:?}");
    // A lower-bound error says nothing about the cost: the cap.
    let e = targets::estimate(&spec, "other", &[cached(&spec, 100.0, 0.002, true)]).unwrap();
    assert_eq!(e.average, 3000.0);
    assert!(e.basis.contains("upper bound, the cap"), "{e:?}");
    // A replica (another seed) of the point: used when the family has no calibrated run.
    let mut replica = spec.clone();
    replica.scene.seed = 77;
    let e = targets::estimate(&spec, "other", &[cached(&replica, 100.0, 0.002, false)]).unwrap();
    assert!((e.average - 400.0).abs() < 1e-9, "{e:?}");
    assert!(e.basis.contains("cached replica (other seed)"), "{e:?}");
    // Another family (other measurement settings) is not used.
    let mut other = spec.clone();
    other.measure.bulk_from_base += 1.0;
    let e = targets::estimate(&spec, "other", &[cached(&other, 100.0, 0.002, false)]).unwrap();
    assert_eq!(e.average, 3000.0, "{e:?}");
    // Never below the floor: 400 τ needed, but no check before 1000 τ counts.
    let floored = spec_of(
        "target = { nu = 0.001 }\naverage_check = 10.0\naverage_max = 3000.0\naverage_min = 1000.0",
    );
    let e = targets::estimate(&floored, "other", &[cached(&floored, 100.0, 0.002, false)]).unwrap();
    assert_eq!(e.average, 1000.0, "{e:?}");
    assert!(e.basis.contains("at least the floor"), "{e:?}");
}

#[test]
fn extension_needs_every_cached_target_kept_no_larger_and_the_cap_past_the_cached_length() {
    use granstudy::study::targets;
    let (_, m) = cached(&spec_of("target = { nu = 0.01 }"), 100.0, 0.002, false);
    let rec: granstudy::study::averaging::AveragingRecord =
        serde_json::from_value(m.info["averaging"].clone()).unwrap();
    let ok = |extra: &str| targets::extension_refusal(&spec_of(extra), &rec);
    assert_eq!(
        ok("target = { nu = 0.01 }"),
        None,
        "same target, larger cap"
    );
    assert_eq!(ok("target = { nu = 0.001 }"), None);
    assert_eq!(
        ok("target = { nu = 0.001, S_over_N = 0.01 }"),
        None,
        "more quantities"
    );
    assert!(ok("target = { nu = 0.02 }").unwrap().contains("tighter"));
    assert!(ok("target = { S_over_N = 0.01 }")
        .unwrap()
        .contains("also targets nu"));
    assert!(
        ok("target = { nu = 0.001 }\naverage_check = 10.0\naverage_max = 50.0")
            .unwrap()
            .contains("exceeds the cap")
    );
    // A floor on a cached run without one (the runs made before the floor existed) extends it.
    assert_eq!(ok("target = { nu = 0.01 }\naverage_min = 500.0"), None);
}

#[test]
fn extension_needs_the_floor_kept_no_lower() {
    use granstudy::study::targets;
    let (_, m) = cached(&spec_of("target = { nu = 0.01 }"), 100.0, 0.002, false);
    let mut rec: granstudy::study::averaging::AveragingRecord =
        serde_json::from_value(m.info["averaging"].clone()).unwrap();
    rec.average_min = Some(100.0);
    let ok = |extra: &str| targets::extension_refusal(&spec_of(extra), &rec);
    assert_eq!(
        ok("target = { nu = 0.01 }\naverage_min = 100.0"),
        None,
        "same floor"
    );
    assert_eq!(
        ok("target = { nu = 0.01 }\naverage_min = 700.0"),
        None,
        "higher floor"
    );
    assert_eq!(
        ok("target = { nu = 0.001 }\naverage_min = 700.0"),
        None,
        "higher floor and tighter target"
    );
    // A lower floor (or none) might have counted a check the cached floor held back.
    assert!(ok("target = { nu = 0.01 }\naverage_min = 50.0")
        .unwrap()
        .contains("floor average_min = 100 τ is higher"));
    assert!(ok("target = { nu = 0.01 }")
        .unwrap()
        .contains("floor average_min = 100 τ is higher"));
}

#[test]
fn a_floor_holds_a_run_whose_target_is_met_early_and_a_higher_one_extends_it() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let auto = |floor: &str| {
        manifest(
            "\"auto\"",
            &format!("target = {{ nu = 0.05 }}\naverage_check = 10.0\naverage_max = 600.0{floor}"),
        )
    };
    // Without a floor the loose target is met early.
    run(d, "cache", &auto(""));
    let (key_a, info_a) = the_run(d, "cache");
    let len_a = info_a["averaging"]["length"].as_f64().unwrap();
    let steps_a = info_a["steps"].as_u64().unwrap();
    assert_eq!(info_a["averaging"]["met"], true, "{info_a}");
    assert!(info_a["averaging"].get("average_min").is_none(), "{info_a}");
    // A floor past that, off the check schedule: the run continues to the first check at or
    // after it, and it extends the cached run from its end (the same family).
    let floor = (len_a + 25.0).floor();
    let first = (floor / 10.0).ceil() * 10.0;
    let floored = auto(&format!("\naverage_min = {floor:.1}"));
    let out = run(d, "cache", &floored);
    assert!(
        out.contains(&format!("from t = {} τ", steps_a as f64 * 5e-4))
            && out.contains(&format!("floor average_min = {floor} τ")),
        "{out}"
    );
    let (key_b, info_b) = the_run(d, "cache");
    assert_ne!(key_a, key_b);
    let a = &info_b["averaging"];
    assert_eq!(a["met"], true, "{a}");
    let len_b = a["length"].as_f64().unwrap();
    assert!(len_b >= first - 1e-9 && len_b >= floor, "{a}");
    assert_eq!(a["average_min"].as_f64().unwrap(), floor, "{a}");
    assert!(
        a["basis"].as_str().unwrap().contains(&format!(
            "targets count from max(average_min, 20 τ_int) = max({floor}, "
        )),
        "{a}"
    );
    assert_eq!(info_b["steps_start"].as_u64().unwrap(), steps_a, "{info_b}");
    assert_eq!(info_b["extended_from"]["key"], key_a.as_str());
    let js = summary(d);
    assert_eq!(js["runs"][0]["averaging"], *a);
    // Bit-identical to the floored run from t = 0.
    assert_same_as_from_rest(d, &floored, &key_b, &info_b);
}

#[test]
fn an_interrupted_auto_averaging_resumes_bit_identically_also_at_a_check() {
    use granstudy::study::simulate::{run_sim, SimState, StageState};
    // Checks at 10, 20 τ of averaging and the cap at 25 τ; series every 0.1 τ from t = 0, so the
    // series sample at t = 5 + 10 τ stands exactly on the first check.
    let spec = spec_of("target = { nu = 1e-6 }\naverage_check = 10.0\naverage_max = 25.0");
    let clean = run_sim(&spec, None, &mut |_, _| true).unwrap();
    let at_check = (15.0f64 / 0.1).round() as usize; // series samples are numbered from t = 0
    let mut state: Option<SimState> = None;
    let mut seen = Vec::new();
    for k in [40usize, at_check, at_check + 1, 230] {
        let mut saved = None;
        let r = run_sim(&spec, state.take(), &mut |_, st| {
            if st.sim.steps() as f64 * 5e-4 >= k as f64 * 0.1 - 1e-9 && saved.is_none() {
                seen.push(matches!(st.stage, StageState::Average { .. }));
                saved = Some(checkpoint_bytes(st));
                return false;
            }
            true
        });
        assert!(r.is_err(), "stop at sample {k} came after the end");
        state = Some(from_checkpoint_bytes(&saved.unwrap(), &spec));
    }
    assert_eq!(
        seen,
        [false, true, true, true],
        "stops in the transient and while averaging"
    );
    let resumed = run_sim(&spec, state, &mut |_, _| true).unwrap();
    // The end state encodes everything by bit pattern: engine, series, snapshots, sampler sums.
    assert!(clean.resume_state.is_some());
    assert!(
        clean.resume_state == resumed.resume_state,
        "resume states differ"
    );
    assert_eq!(clean.averaging, resumed.averaging);
    assert_eq!(clean.averaging.as_ref().unwrap().checks, 3);
    assert_eq!(clean.steps, resumed.steps);
    assert_eq!(clean.snapshots.len(), resumed.snapshots.len());
}
