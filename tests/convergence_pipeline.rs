//! The convergence report end to end on real (tiny) simulations: a CI-sized version of
//! `studies/convergence.toml` (H = 10, L = 10, 15 τ runs) through `granstudy run` and the report.
//! The numbers are not physics (the runs are far too short); the test checks that the sweep
//! coordinates, costs and errors of real runs reach the "Speed against error" section and
//! summary.json, and that the shipped manifest parses and plans as one base plus 1-D sweeps.
mod common;
use common::granstudy_ok as run;
use std::path::Path;

const MINI: &str = r#"
[study]
name = "conv-mini"

[model]
kn = 2e5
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
dt = 1e-4
transient = 5.0
average = 10.0
block = 1.0
series_dt = 0.1
snapshot_dt = 5.0

[measure]
bottom = 2.0
bulk_from_base = 3.0
bulk_from_surface = 3.0

[grid]
include = [
    { "model.kn" = 6e5, "run.dt" = 5.773672055427252e-5 },
    { "run.dt" = 5e-5 },
    { "run.dt" = 2.5e-5 },
    { "measure.dy" = 0.5 },
]
"#;

#[test]
fn mini_convergence_study_end_to_end() {
    let tmp = tempfile::tempdir().unwrap();
    std::fs::write(tmp.path().join("study.toml"), MINI).unwrap();
    run(tmp.path(), &["run", "study.toml", "--jobs", "2", "--plain"]);
    let dir = tmp.path().join("reports/conv-mini");
    let md = std::fs::read_to_string(dir.join("report.md")).unwrap();
    assert!(md.contains("## Speed against error"), "{md}");
    assert!(dir.join("figures/conv_cost_error_steps.png").is_file());
    let js: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap();
    let fams = js["convergence"]["families"].as_array().expect("families");
    let axes: Vec<&str> = fams.iter().map(|f| f["axis"].as_str().unwrap()).collect();
    assert_eq!(axes.len(), 3, "{axes:?}");
    for a in ["model.kn", "run.dt", "measure.dy"] {
        assert!(axes.contains(&a), "{axes:?}");
    }
    for f in fams {
        for s in f["settings"].as_array().unwrap() {
            // Real costs: positive CPU time and particle-steps = N·steps (N = 100).
            assert!(s["cpu_s"].as_f64().unwrap() > 0.0, "{s}");
            let ps = s["particle_steps"].as_f64().unwrap();
            assert!(ps >= 100.0 * (15.0 / 1e-4) * 0.99, "{s}");
        }
    }
    let dt = fams.iter().find(|f| f["axis"] == "run.dt").unwrap();
    assert_eq!(dt["settings"].as_array().unwrap().len(), 3);
    assert_eq!(dt["dt_order"].as_array().unwrap().len(), 3);
}

#[test]
fn shipped_convergence_manifest_plans_as_sweeps() {
    let m = Path::new(env!("CARGO_MANIFEST_DIR")).join("studies/convergence.toml");
    let tmp = tempfile::tempdir().unwrap();
    let out = run(tmp.path(), &["plan", m.to_str().unwrap()]);
    // Base + 4 (k_n) + 3 (dt) + 2 (average) + 2 (L) + 2 (Δy) points.
    assert!(out.contains(": 14 point(s)"), "{out}");
    // The manifest's cost estimate: ≤ 5.6e11 particle-steps for the 12 distinct simulations. The
    // two Δy points reuse the base simulation and must be counted once (+ 2 × 2.5e10 otherwise).
    let line = out
        .lines()
        .find(|l| l.contains("simulation(s) to run: ≤"))
        .unwrap_or_else(|| panic!("{out}"));
    assert!(line.contains(" 12 simulation(s) to run"), "{line}");
    let v: f64 = line
        .split("to run: ≤")
        .nth(1)
        .and_then(|r| r.split_whitespace().next())
        .and_then(|x| x.parse().ok())
        .unwrap_or_else(|| panic!("{line}"));
    eprintln!("{line}");
    assert!((5.5e11..=5.7e11).contains(&v), "{line}");
    assert_eq!(
        out.matches("shares the simulation of point 0").count(),
        2,
        "{out}"
    );
}
