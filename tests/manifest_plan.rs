//! Grid expansion, resolution into RunSpecs, canonical JSON and cache keys.
use granstudy::study::{Coord, Manifest, Plan, RunSpec};
use std::path::Path;

fn plan(text: &str) -> Plan {
    Plan::from_manifest(
        Manifest::parse(Path::new("t.toml"), text.to_string()).expect("valid manifest"),
    )
}

fn coord(p: &granstudy::study::Point, path: &str) -> Coord {
    p.coords
        .iter()
        .find(|(k, _)| k == path)
        .map(|(_, c)| c.clone())
        .expect("coord")
}

#[test]
fn cartesian_product_in_manifest_order_with_exclude_and_include() {
    // bc written first: it must vary slowest although "scene.H" sorts before it.
    let p = plan(
        r#"
[study]
name = "g"
[grid]
"scene.bc" = ["BC2", "BC1"]
"scene.H" = [10, 20, 30]
exclude = [{ "scene.bc" = "BC1", "scene.H" = 20 }]
include = [{ "scene.H" = 40, "scene.theta_deg" = 25.0 }, { "scene.bc" = "BC2", "scene.H" = 10 }]
"#,
    );
    let got: Vec<(String, f64)> = p
        .points
        .iter()
        .map(|pt| {
            let Coord::Str(bc) = coord(pt, "scene.bc") else {
                panic!()
            };
            let Coord::F64(h) = coord(pt, "scene.H") else {
                panic!()
            };
            (bc, h)
        })
        .collect();
    let want: Vec<(String, f64)> = [
        ("BC2", 10.0),
        ("BC2", 20.0),
        ("BC2", 30.0),
        ("BC1", 10.0),
        ("BC1", 30.0),
        ("BC1", 40.0),
    ]
    .iter()
    .map(|(b, h)| (b.to_string(), *h))
    .collect();
    // The second include duplicates point 0 and is dropped; the first takes bc from the base (BC1).
    assert_eq!(got, want);
    assert_eq!(p.points[5].spec.scene.theta_deg, 25.0);
    assert_eq!(
        p.points.iter().map(|x| x.index).collect::<Vec<_>>(),
        (0..6).collect::<Vec<_>>()
    );
    // Contract coordinates come first, then other axes.
    let names: Vec<&str> = p.points[0].coords.iter().map(|(k, _)| k.as_str()).collect();
    assert_eq!(names, ["scene.theta_deg", "scene.H", "scene.bc"]);
    assert_eq!(p.column_name("scene.H"), "H");
}

#[test]
fn restitution_and_gamma_n_are_both_resolved() {
    let p = plan("[study]\nname = \"r\"\n[model]\nrestitution = 0.92\n");
    let m = &p.points[0].spec.model;
    // docs/physics.md, e = exp(−π γ_n/√(4k_n/m_eff − γ_n²)) with m_eff = 1/2: γ_n ≈ 33.56 gives
    // e = 0.92 at k_n = 2e5 (4 digits, hence 0.005).
    assert!((m.gamma_n - 33.56).abs() < 0.005, "gamma_n = {}", m.gamma_n);
    assert_eq!(m.restitution, 0.92);
    let p = plan("[study]\nname = \"r\"\n[model]\ngamma_n = 50.0\n");
    let m = &p.points[0].spec.model;
    // The same closed form: γ_n = 50 gives e = 0.883 (3 digits).
    assert!(
        (m.restitution - 0.883).abs() < 0.0005,
        "e = {}",
        m.restitution
    );
    assert_eq!(m.gamma_n, 50.0);
    // Default: the paper's e_p = 0.92.
    let p = plan("[study]\nname = \"r\"\n");
    assert_eq!(p.points[0].spec.model.restitution, 0.92);
    assert!((p.points[0].spec.model.kt - 2e5 * 2.0 / 7.0).abs() < 1e-9);
}

#[test]
fn canonical_json_is_sorted_and_round_trips() {
    let p = plan("[study]\nname = \"c\"\n[scene]\ntheta_deg = 21.1\n[run]\ndt = 7e-5\nsample_dt = 0.07\nseries_dt = 0.07\nsnapshot_dt = 0.7\nblock = 0.7\naverage = 70.0\n");
    let spec = &p.points[0].spec;
    let j = spec.json();
    let back: RunSpec = serde_json::from_str(&j).unwrap();
    assert_eq!(&back, spec, "exact round trip of every float");
    assert_eq!(back.json(), j, "canonical form is a fixed point");
    // Keys sorted at every level.
    fn check(v: &serde_json::Value) {
        if let serde_json::Value::Object(m) = v {
            let keys: Vec<&String> = m.keys().collect();
            let mut sorted = keys.clone();
            sorted.sort();
            assert_eq!(keys, sorted);
            m.values().for_each(check);
        }
    }
    let v: serde_json::Value = serde_json::from_str(&j).unwrap();
    check(&v);
    // Every default is present.
    assert_eq!(v["run"]["transient"], "auto");
    assert_eq!(v["measure"]["dy_fine"], 0.25);
    assert_eq!(v["scene"]["H"], 50.0);
}

#[test]
fn keys_depend_on_what_changes_each_stage() {
    let base = "[study]\nname = \"k\"\n";
    let a = plan(base).points[0].spec.clone();
    let same = plan(&format!("{base}[scene]\nH = 50.0\n")).points[0]
        .spec
        .clone();
    let other_study =
        plan("[study]\nname = \"other\"\ndescription = \"x\"\n[report]\ndensity_tol = 0.1\n")
            .points[0]
            .spec
            .clone();
    let dy = plan(&format!("{base}[measure]\ndy = 0.5\n")).points[0]
        .spec
        .clone();
    let h = plan(&format!("{base}[scene]\nH = 51\n")).points[0]
        .spec
        .clone();
    let ka = granstudy::study::keys::sim_key(&a);
    assert_eq!(ka.len(), 64);
    assert_eq!(
        ka,
        granstudy::study::keys::sim_key(&same),
        "H = 50 and 50.0 are one run"
    );
    assert_eq!(
        ka,
        granstudy::study::keys::sim_key(&other_study),
        "study and report settings do not enter the key"
    );
    assert_eq!(
        ka,
        granstudy::study::keys::sim_key(&dy),
        "profile settings do not change the simulation"
    );
    assert_ne!(
        granstudy::study::keys::profile_key(&ka, &a),
        granstudy::study::keys::profile_key(&ka, &dy)
    );
    assert_ne!(ka, granstudy::study::keys::sim_key(&h));
}

#[test]
fn only_filter_selects_points() {
    let p = plan("[study]\nname = \"f\"\n[grid]\n\"scene.theta_deg\" = [20.0, 22.0]\n\"scene.bc\" = [\"BC1\", \"BC2\"]\n");
    assert_eq!(p.filter("theta_deg=22,bc=BC1").unwrap(), vec![2]);
    assert_eq!(p.filter("scene.bc=BC2").unwrap(), vec![1, 3]);
    assert!(p.filter("nonsense=1").is_err());
    assert!(p.filter("theta_deg").is_err());
}

/// The shipped studies parse, and the paper's grid is the paper's: θ 20–23° × H 50/100 ×
/// BC1/BC2, every point started from the predicted Bagnold profile (a random start can
/// crystallise, studies/transient.toml), with one A per (θ, BC1) at both depths, plus replicas.
#[test]
fn shipped_studies_plan_as_documented() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("studies");
    for name in [
        "paper.toml",
        "paper_quick.toml",
        "quick.toml",
        "smoke.toml",
        "convergence.toml",
        "transient.toml",
    ] {
        Plan::load(&dir.join(name)).unwrap_or_else(|e| panic!("{name}: {e}"));
    }
    let p = Plan::load(&dir.join("paper.toml")).unwrap();
    // 4 θ × 2 BC at H = 50 with 3 replicas each but 23° BC2 (no steady state: one run), and at
    // H = 100 with one (the include entries).
    assert_eq!(p.points.len(), 7 * 3 + 1 + 8);
    let mut seen = std::collections::BTreeMap::new();
    let mut keys = std::collections::BTreeSet::new();
    for pt in &p.points {
        let s = &pt.spec;
        assert!(
            keys.insert(granstudy::study::keys::sim_key(s)),
            "duplicate sim key"
        );
        assert!(pt.replica < if s.scene.h == 50.0 { 3 } else { 1 });
        if pt.replica > 0 {
            continue;
        }
        assert_eq!(format!("{:?}", s.scene.start), "Auto");
        let th = (s.scene.theta_deg * 10.0).round() as i64;
        let bc = format!("{:?}", s.scene.bc);
        let a = s.scene.bagnold_amplitude;
        assert!(a > 0.0);
        if let Some(prev) = seen.insert((th, bc.clone(), s.scene.h as i64), a) {
            panic!("point ({th}, {bc}, H) twice (A {prev} and {a})");
        }
    }
    let thetas: std::collections::BTreeSet<i64> = seen.keys().map(|k| k.0).collect();
    assert_eq!(
        thetas.into_iter().collect::<Vec<_>>(),
        vec![200, 210, 220, 230]
    );
    // Every (θ, BC) at both depths; one predicted Bagnold coefficient for both (Bagnold scaling).
    for ((th, bc, h), a) in &seen {
        assert!([50, 100].contains(h));
        let other = seen[&(*th, bc.clone(), if *h == 50 { 100 } else { 50 })];
        if bc == "BC1" {
            assert_eq!(
                *a, other,
                "θ = {th}/10, BC1: A differs between H = 50 and 100"
            );
        }
    }
}

/// A grid axis whose last path part is the name of a data column (`model.mu` against the
/// profile's μ = S/N, `run.max_overlap` against the series column) keeps its full path as column
/// name: the study tables would otherwise hold two columns of one name (found when a study varied
/// run.max_overlap).
#[test]
fn axis_named_like_a_data_column_keeps_its_full_path() {
    let p = plan(
        r#"
[study]
name = "c"
[grid]
"model.mu" = [0.3, 0.5]
"run.max_overlap" = [0.05, 0.1]
"scene.H" = [10]
"#,
    );
    assert_eq!(p.column_name("model.mu"), "model.mu");
    assert_eq!(p.column_name("run.max_overlap"), "run.max_overlap");
    assert_eq!(p.column_name("scene.H"), "H");
}
