//! Continuation (`scene.start = "continue"`): a point starts from the stored end state of another
//! point of its study. The parent's key is part of the child's, a child is bit-identical whether
//! its parent was cached or computed in the same run, the runner orders parents first (also with
//! two workers and with a selection that leaves the parent out), a child with its parent's
//! tangential law starts with its parent's contact histories, and bad parents are refused with a
//! message naming both points.
//!
//! CI-sized: N = 200 disks (H = 20, L = 10, BC1), 30 τ of transient and 10 τ of averaging.
mod common;
use common::{meta_of, sim_entry};
use granstudy::dem::{PairHistory, Simulation};
use granstudy::pipeline::run_study;
use granstudy::report::Missing;
use granstudy::study::keys;
use granstudy::study::manifest::Start;
use granstudy::study::plan::Plan;
use granstudy::study::runner::RunOptions;
use granstudy::study::simulate::{self, SimState};
use std::path::Path;
use std::sync::atomic::AtomicBool;

const BASE: &str = r#"
[study]
name = "cont"
description = "CI: continuation"
[model]
kn = 2e5
restitution = 0.92
[scene]
H = 20
L = 10.0
bc = "BC1"
seed = 11
@SCENE@
[run]
dt = 1e-4
transient = 30.0
average = 10.0
block = 5.0
snapshot_dt = 10.0
"#;

/// The manifest with `scene` lines added to [scene] and `rest` (a [grid]) at the end.
fn parse2(scene: &str, rest: &str) -> Result<Plan, String> {
    common::plan_of(
        "cont.toml",
        &format!("{}{rest}", BASE.replace("@SCENE@", scene)),
    )
}

fn plan2(scene: &str, rest: &str) -> Plan {
    parse2(scene, rest).expect("manifest")
}

fn plan(rest: &str) -> Plan {
    plan2("", rest)
}

fn refused2(scene: &str, rest: &str) -> String {
    match parse2(scene, rest) {
        Ok(p) => panic!(
            "expected a refusal, got a plan of {} points",
            p.points.len()
        ),
        Err(e) => e,
    }
}

fn refused(rest: &str) -> String {
    refused2("", rest)
}

/// A grid along θ whose points continue from their neighbour.
const ALONG: &str = "[grid]\n\"scene.theta_deg\" = [22.0, 23.0, 24.0]\n";
const RULE: &str = "start = \"continue\"\ncontinue_along = \"scene.theta_deg\"";

#[test]
fn continue_along_links_each_point_to_its_neighbour() {
    let p = plan2(RULE, ALONG);
    assert_eq!(p.points.len(), 3);
    assert_eq!(p.points[0].parent, None);
    assert_eq!(p.points[1].parent, Some(0));
    assert_eq!(p.points[2].parent, Some(1));
    // The first point is exactly the default ("auto") point: its cache entry is shared.
    let auto = plan(ALONG);
    assert_eq!(p.points[0].spec, auto.points[0].spec);
    assert_eq!(
        keys::sim_key(&p.points[0].spec),
        keys::sim_key(&auto.points[0].spec)
    );
    for i in 1..3 {
        let s = &p.points[i].spec.scene;
        assert_eq!(s.start, Start::Continue);
        assert_eq!(
            s.parent_key.as_deref(),
            Some(keys::sim_key(&p.points[i - 1].spec).as_str())
        );
    }
}

/// `--only` of the last point of a chain adds its ancestors, logged as (child, parent) links in the
/// order they are computed (root first); they were logged child-first, each against the selected
/// point, as if point 2 continued from point 0 (probe of session 16).
#[test]
fn a_selection_adds_its_ancestors_root_first_each_against_its_own_child() {
    let p = plan2(RULE, ALONG);
    let (sel, added) = granstudy::study::continuation::with_ancestors(&p, &[2]);
    assert_eq!(sel, vec![2, 1, 0]);
    assert_eq!(added, vec![(1, 0), (2, 1)]);
    let (sel, added) = granstudy::study::continuation::with_ancestors(&p, &[1, 2]);
    assert_eq!(sel, vec![1, 2, 0]);
    assert_eq!(added, vec![(1, 0)]);
}

#[test]
fn child_key_changes_when_the_parent_changes() {
    let a = plan2(RULE, "[grid]\n\"scene.theta_deg\" = [22.0, 24.0]");
    let b = plan2(RULE, "[grid]\n\"scene.theta_deg\" = [23.0, 24.0]");
    let (ca, cb) = (&a.points[1].spec, &b.points[1].spec);
    // The same child parameters…
    let mut ca2 = ca.clone();
    ca2.scene.parent_key = cb.scene.parent_key.clone();
    assert_eq!(&ca2, cb);
    // …but another parent, so another key.
    assert_ne!(keys::sim_key(ca), keys::sim_key(cb));
    // A parent changed in a parameter the child does not share (its μ, via an include point and
    // an explicit parent) changes the child's key too.
    let inc = |mu: f64| {
        plan(&format!(
            "[grid]\ninclude = [\n  {{ \"scene.theta_deg\" = 22.0, \"model.mu\" = {mu} }},\n  \
             {{ \"scene.theta_deg\" = 23.0, \"scene.start\" = \"continue\", \
             \"scene.parent\" = {{ \"scene.theta_deg\" = 22.0, \"model.mu\" = {mu} }} }},\n]"
        ))
    };
    // (The manifest's base point, θ = 22° and μ = 0.5, is the first point of both plans.)
    let (p1, p2) = (inc(0.5), inc(0.4));
    let (c1, c2) = (p1.points.last().unwrap(), p2.points.last().unwrap());
    assert_eq!(c1.parent, Some(0));
    assert_eq!(c2.parent, Some(1));
    assert_eq!(c1.spec.model.mu, c2.spec.model.mu);
    assert_ne!(keys::sim_key(&c1.spec), keys::sim_key(&c2.spec));
    assert_eq!(
        c1.coords
            .iter()
            .find(|(k, _)| k == "scene.start")
            .map(|(_, v)| v.to_string()),
        Some("continue".into())
    );
}

#[test]
fn refusals_name_both_points_and_the_reason() {
    let explicit = |subs: &str| {
        format!(
            "[grid]\ninclude = [\n  {{ \"scene.theta_deg\" = 22.0 }},\n  \
             {{ \"scene.theta_deg\" = 22.0, \"scene.H\" = 25.0 }},\n  \
             {{ \"scene.theta_deg\" = 22.0, \"scene.L\" = 12.0 }},\n  \
             {{ \"scene.theta_deg\" = 22.0, \"scene.bc\" = \"BC2\" }},\n  \
             {{ \"scene.theta_deg\" = 23.0, \"scene.start\" = \"continue\", \"scene.parent\" = {{ {subs} }} }},\n]"
        )
    };
    let e = refused(&explicit("\"scene.theta_deg\" = 22.0, \"scene.H\" = 25.0"));
    assert!(
        e.contains("theta_deg=23") && e.contains("theta_deg=22 H=25") && e.contains("N = H·L"),
        "{e}"
    );
    let e = refused(&explicit("\"scene.theta_deg\" = 22.0, \"scene.L\" = 12.0"));
    assert!(
        e.contains("theta_deg=23") && e.contains("L=12") && e.contains("strip length"),
        "{e}"
    );
    let e = refused(&explicit(
        "\"scene.theta_deg\" = 22.0, \"scene.bc\" = \"BC2\"",
    ));
    assert!(
        e.contains("theta_deg=23") && e.contains("bc=BC2") && e.contains("different base"),
        "{e}"
    );
    // A parent that is not a point of the study: the nearest point is named with what differs.
    let e = refused(&explicit("\"scene.theta_deg\" = 21.0"));
    assert!(
        e.contains("theta_deg=23") && e.contains("theta_deg=21") && e.contains("not a point"),
        "{e}"
    );
    assert!(
        e.contains("differs in scene.theta_deg (22.0 against 21.0)"),
        "{e}"
    );
    // A parent with other replicas is the nearest point, differing in run.replicas (probe of
    // session 16: the message said only "not a point of the study").
    let e = refused(
        "[grid]\ninclude = [\n  { \"scene.theta_deg\" = 22.0 },\n  \
         { \"scene.theta_deg\" = 23.0, \"run.replicas\" = 2, \"scene.start\" = \"continue\", \
         \"scene.parent\" = { \"scene.theta_deg\" = 22.0 } },\n]",
    );
    assert!(e.contains("differs in run.replicas (1 against 2)"), "{e}");
    // A cycle: two points each naming the other (the manifest's base point at θ = 22° also
    // matches the first substitution but starts otherwise: "scene.start" picks the point).
    let e = refused(
        "[grid]\ninclude = [\n  { \"scene.theta_deg\" = 22.0, \"scene.start\" = \"continue\", \
         \"scene.parent\" = { \"scene.theta_deg\" = 23.0 } },\n  \
         { \"scene.theta_deg\" = 23.0, \"scene.start\" = \"continue\", \
         \"scene.parent\" = { \"scene.theta_deg\" = 22.0, \"scene.start\" = \"continue\" } },\n]",
    );
    assert!(
        e.contains("cycle") && e.contains("theta_deg=22") && e.contains("theta_deg=23"),
        "{e}"
    );
    // Continuing along an axis whose neighbours have other disks.
    let e = refused2(
        "start = \"continue\"\ncontinue_along = \"scene.H\"",
        "[grid]\n\"scene.H\" = [20.0, 25.0]",
    );
    assert!(
        e.contains("scene.continue_along") && e.contains("N = H·L"),
        "{e}"
    );
    // Keys that do not fit together.
    let e = refused2("start = \"continue\"", "");
    assert!(e.contains("needs its parent"), "{e}");
    let e = refused2(
        "continue_along = \"scene.theta_deg\"",
        "[grid]\n\"scene.theta_deg\" = [22.0, 23.0]",
    );
    assert!(e.contains("no effect"), "{e}");
    // A base scene.parent reaches the parent point too, which does not continue: the refusal
    // says where the key belongs (probe of session 16: it said only "no effect").
    let e = refused2(
        "start = \"continue\"\nparent = { \"scene.theta_deg\" = 22.0, \"scene.start\" = \"bagnold\" }",
        "[grid]\n\"scene.theta_deg\" = [24.0]\ninclude = [{ \"scene.theta_deg\" = 22.0, \"scene.start\" = \"bagnold\" }]",
    );
    assert!(
        e.contains("no effect") && e.contains("in their include entries"),
        "{e}"
    );
}

fn opts(cache: &Path, jobs: usize, point: Option<usize>) -> RunOptions {
    RunOptions {
        cache_dir: cache.join("cache"),
        reports_dir: cache.join("reports"),
        jobs,
        only: None,
        point,
        report: false,
        plain: true,
        quiet: true,
        threads: 1,
    }
}

fn entry(cache: &Path, key: &str) -> std::path::PathBuf {
    sim_entry(&cache.join("cache"), key)
}

fn meta(cache: &Path, key: &str) -> serde_json::Value {
    meta_of(&entry(cache, key))
}

#[test]
fn child_is_bit_identical_whether_its_parent_was_cached_or_computed_with_it() {
    let p = plan2(RULE, "[grid]\n\"scene.theta_deg\" = [22.0, 23.0]");
    let stop = AtomicBool::new(false);
    let keys: Vec<String> = p.points.iter().map(|q| keys::sim_key(&q.spec)).collect();
    // (a) both in one run, two workers: the parent is computed first.
    let a = tempfile::tempdir().unwrap();
    let out = run_study(&p, &opts(a.path(), 2, None), &stop).expect("run");
    assert_eq!(out.run.sim_computed, 2, "{out:?}");
    assert!(out.run.failed.is_empty(), "{:?}", out.run.failed);
    // (b) the parent alone, then the child from the cached parent.
    let b = tempfile::tempdir().unwrap();
    run_study(&p, &opts(b.path(), 1, Some(0)), &stop).expect("parent");
    let o = run_study(&p, &opts(b.path(), 1, Some(1)), &stop).expect("child");
    assert_eq!(o.run.sim_computed, 1, "only the child is computed: {o:?}");
    // (c) a task for the child alone (`--point`, as a Slurm array task): the parent it needs is
    // outside the selection, so the same invocation computes it first; never from scratch.
    let c = tempfile::tempdir().unwrap();
    let o = run_study(&p, &opts(c.path(), 2, Some(1)), &stop).expect("child task");
    assert_eq!(o.run.sim_computed, 2, "{o:?}");
    for d in [a.path(), b.path(), c.path()] {
        let m = meta(d, &keys[1]);
        assert_eq!(m["info"]["continued_from"]["key"], keys[0].as_str(), "{m}");
        assert_eq!(
            m["info"]["continued_from"]["point"],
            "theta_deg=22 H=20 bc=BC1"
        );
        assert!(m["files"]["end_state.bin"]["sha256"].is_string(), "{m}");
        assert_eq!(m["spec"]["scene"]["parent_key"], keys[0].as_str());
    }
    let files = |d: &Path| {
        let m = meta(d, &keys[1]);
        [
            "samples.parquet",
            "series.parquet",
            "snapshots.parquet",
            "end_state.bin",
        ]
        .map(|f| m["files"][f]["sha256"].as_str().unwrap().to_string())
    };
    assert_eq!(files(a.path()), files(b.path()));
    assert_eq!(files(a.path()), files(c.path()));
}

#[test]
fn the_child_starts_from_the_parents_end_state_with_its_own_angle() {
    let p = plan2(RULE, "[grid]\n\"scene.theta_deg\" = [22.0, 23.0]");
    let parent = simulate::simulate(&p.points[0].spec, &mut |_| true).expect("parent");
    let child_spec = &p.points[1].spec;
    // Without its parent's state a continuation does not start (it never starts from scratch).
    assert!(simulate::simulate(child_spec, &mut |_| true).is_err());
    let (st, _) = SimState::from_parent(child_spec, &parent.end_state).expect("start");
    let g = st.sim.scene().gravity;
    let t = 23f64.to_radians();
    assert_eq!(g, [t.sin(), -t.cos()]);
    let child = simulate::run_sim(child_spec, Some(st), &mut |_, _| true).expect("child");
    let (end, start) = (
        &parent.snapshots.last().unwrap().particles,
        &child.snapshots[0].particles,
    );
    assert_eq!(child.snapshots[0].t, 0.0);
    assert_eq!(end.x, start.x);
    assert_eq!(end.y, start.y);
    assert_eq!(end.vx, start.vx);
    assert_eq!(end.omega, start.omega);
    // No watchdog restart for a continuation: it would not be one.
    assert!(!child.transient.watchdog.recovers);
}

/// A continuation whose tangential law (k_t, μ) is its parent's starts with the parent's contact
/// histories: the same contacts, and ξ the parent's wherever the child's Coulomb limit does not
/// bind. With another μ they start as in a fresh start (none is the parent's).
#[test]
fn a_continuation_with_the_parents_law_keeps_its_contact_histories() {
    let p = plan2(RULE, "[grid]\n\"scene.theta_deg\" = [22.0, 23.0]");
    let parent = simulate::simulate(&p.points[0].spec, &mut |_| true).expect("parent");
    let old = Simulation::restore(&parent.end_state)
        .expect("end state")
        .tangential_history();
    // A flowing pile of 200 disks has a few tens of contacts at a time.
    assert!(old.len() >= 10, "{} contacts with history", old.len());
    let child_spec = &p.points[1].spec;
    let (st, carried) = SimState::from_parent(child_spec, &parent.end_state).expect("start");
    assert!(carried);
    assert_eq!(st.sim.time(), 0.0);
    let new = st.sim.tangential_history();
    let pairs = |h: &[PairHistory]| h.iter().map(|x| (x.base, x.i, x.j)).collect::<Vec<_>>();
    assert_eq!(pairs(&new), pairs(&old));
    // With γ_t = 0 the Coulomb cap scales ξ down (to μ|F_n|/k_t) and keeps its sign.
    assert_eq!(child_spec.model.gamma_t, 0.0);
    let mut kept = 0;
    for (a, b) in new.iter().zip(&old) {
        if a.xi == b.xi {
            kept += 1;
        } else {
            assert!(a.xi * b.xi > 0.0 && a.xi.abs() < b.xi.abs(), "{a:?} {b:?}");
        }
    }
    assert!(
        kept * 2 > old.len(),
        "{kept} of {} histories are the parent's",
        old.len()
    );
    // Another μ: not carried.
    let mut other = child_spec.clone();
    other.model.mu = 0.4;
    let (st, carried) = SimState::from_parent(&other, &parent.end_state).expect("start");
    assert!(!carried);
    let fresh = st.sim.tangential_history();
    assert!(!fresh.is_empty());
    assert!(fresh.iter().all(|h| !old.contains(h)), "{fresh:?}");
}

/// The child's meta.json says whether its contact histories were carried from its parent (the
/// parent's k_t and μ) or reset to zero (another μ), and why; a point that continues nothing has
/// no such record.
#[test]
fn meta_json_records_whether_the_contact_histories_were_carried() {
    let p = plan(
        "[grid]\ninclude = [\n  \
         { \"scene.theta_deg\" = 23.0, \"scene.start\" = \"continue\", \
         \"scene.parent\" = { \"scene.theta_deg\" = 22.0 } },\n  \
         { \"scene.theta_deg\" = 23.0, \"model.mu\" = 0.4, \"scene.start\" = \"continue\", \
         \"scene.parent\" = { \"scene.theta_deg\" = 22.0, \"model.mu\" = 0.5 } },\n]",
    );
    assert_eq!(p.points.len(), 3);
    let child = |mu: f64| {
        p.points
            .iter()
            .find(|q| q.parent.is_some() && q.spec.model.mu == mu)
            .expect("child")
    };
    let (same, other) = (child(0.5), child(0.4));
    assert_eq!(same.parent, other.parent);
    let d = tempfile::tempdir().unwrap();
    let stop = AtomicBool::new(false);
    let o = run_study(&p, &opts(d.path(), 2, None), &stop).expect("run");
    assert_eq!(o.run.sim_computed, 3, "{o:?}");
    let rec = |q: &granstudy::study::plan::Point| {
        meta(d.path(), &keys::sim_key(&q.spec))["info"]["continued_from"].clone()
    };
    let r = rec(same);
    assert_eq!(r["contact_histories"], "carried", "{r}");
    assert_eq!(r["contact_histories_reason"], "k_t and μ are the parent's");
    let r = rec(other);
    assert_eq!(r["contact_histories"], "reset", "{r}");
    assert_eq!(
        r["contact_histories_reason"],
        "another tangential law: μ = 0.4 (the parent's 0.5)"
    );
    let parent = &p.points[same.parent.unwrap()];
    assert!(rec(parent).is_null(), "{}", rec(parent));
    // A continuation's step counter starts at 0: every step it records is its own, so its
    // throughput is that of a run from scratch (it was 0 when the parent's steps were
    // subtracted: probe of session 16).
    for q in [same, other] {
        let info = meta(d.path(), &keys::sim_key(&q.spec))["info"].clone();
        let own = q.spec.max_time() / q.spec.run.dt;
        let steps = info["steps"].as_u64().unwrap() as f64;
        assert!((steps - own).abs() <= 1.0, "steps {steps}, own {own}");
        assert_eq!(
            granstudy::study::cost::computed_particle_steps(&info),
            info["particle_steps"].as_f64()
        );
        assert!(info["throughput"].as_f64().unwrap() > 0.0, "{info}");
    }
}

/// The study's outputs from the cache under `dir` (with the report if `report`): the points
/// without a result.
fn outputs(p: &Plan, dir: &Path, report: bool) -> Vec<granstudy::report::MissingPoint> {
    granstudy::pipeline::report_study(
        p,
        &granstudy::cache::Cache::new(dir.join("cache")),
        &dir.join("reports"),
        false,
        report,
    )
    .expect("the outputs (an all-stopped study gets them too)")
    .1
}

#[test]
fn a_failed_or_stopped_parent_is_refused_naming_both_points() {
    // The parent's overlap limit is far below the impact overlaps of the settling pile
    // (v·√(m_eff/k_n) ≈ 1 σ/τ · 0.0016 τ), so the engine stops it within the first τ.
    let p = plan(
        "[grid]\n\"scene.theta_deg\" = [22.0]\n\"run.max_overlap\" = [0.0001]\ninclude = [\n  \
         { \"scene.theta_deg\" = 23.0, \"scene.start\" = \"continue\", \
         \"scene.parent\" = { \"scene.theta_deg\" = 22.0, \"run.max_overlap\" = 0.0001 } },\n]",
    );
    assert_eq!(p.points.len(), 2);
    assert_eq!(p.points[1].parent, Some(0));
    let d = tempfile::tempdir().unwrap();
    let stop = AtomicBool::new(false);
    // The child's task alone (`--point 1`): its parent is computed first and fails.
    let o = run_study(&p, &opts(d.path(), 2, Some(1)), &stop).expect("run");
    assert_eq!(o.run.sim_computed, 0, "{o:?}");
    assert_eq!(o.run.failed.len(), 2, "{o:?}");
    // The child is refused, not started from scratch, and no entry of it exists.
    let ck = keys::sim_key(&p.points[1].spec);
    assert!(!entry(d.path(), &ck).exists());
    let err = granstudy::study::continuation::parent_state(
        &granstudy::cache::Cache::new(d.path().join("cache")),
        &p.points[1],
        &p.points[0],
    )
    .unwrap_err()
    .to_string();
    assert!(
        err.contains("theta_deg=23") && err.contains("theta_deg=22") && err.contains("failed"),
        "{err}"
    );
    // The study's outputs: both points are stops (a re-run repeats them), the child's reason
    // names the parent, so the outputs are written. Before, the child counted as "not computed":
    // the CLI listed it as FAILED and as not computed, and the report refused ("run first").
    let missing = outputs(&p, d.path(), true);
    assert_eq!(missing.len(), 2, "{missing:?}");
    assert!(matches!(missing[0].why, Missing::Stopped(_)), "{missing:?}");
    assert!(
        matches!(missing[1].why, Missing::AncestorStopped { ancestor: 0, .. }),
        "{missing:?}"
    );
    assert!(missing.iter().all(|m| m.stopped()));
    assert!(
        missing[1]
            .to_string()
            .contains("continues from point 0 (theta_deg=22"),
        "{}",
        missing[1]
    );
    // `granstudy plan` says the same: the child is a stop too, not a point to run (and cost).
    let st = granstudy::study::status::plan_status(
        &p,
        &granstudy::cache::Cache::new(d.path().join("cache")),
    );
    assert!(
        matches!(&st[1].status, granstudy::study::status::Status::Stopped(e) if e.contains("continues from point 0")),
        "{:?}",
        st[1].status
    );

    // A parent from the random start at θ = 8°, far below θ_stop ≈ 17°: the pile settles,
    // orders and stops (a crystal at rest: the solid branch).
    // Point 2 continues from the refused point 1 (probe of session 15: it was "not computed" in
    // the outputs and "must run" with a cost in `plan`, and `slurm` submitted it on every run).
    let p = plan(
        "[grid]\n\"scene.theta_deg\" = [8.0]\n\"scene.start\" = [\"random\"]\ninclude = [\n  \
         { \"scene.theta_deg\" = 23.0, \"scene.start\" = \"continue\", \
         \"scene.parent\" = { \"scene.theta_deg\" = 8.0, \"scene.start\" = \"random\" } },\n  \
         { \"scene.theta_deg\" = 24.0, \"scene.start\" = \"continue\", \
         \"scene.parent\" = { \"scene.theta_deg\" = 23.0, \"scene.start\" = \"continue\" } },\n]",
    );
    assert_eq!(p.points.len(), 3);
    assert_eq!(p.points[1].parent, Some(0));
    assert_eq!(p.points[2].parent, Some(1));
    let d = tempfile::tempdir().unwrap();
    let o = run_study(&p, &opts(d.path(), 1, Some(1)), &stop).expect("run");
    assert_eq!(o.run.sim_computed, 1, "{o:?}");
    assert_eq!(o.run.failed.len(), 1, "{o:?}");
    let err = granstudy::study::continuation::parent_state(
        &granstudy::cache::Cache::new(d.path().join("cache")),
        &p.points[1],
        &p.points[0],
    )
    .unwrap_err()
    .to_string();
    assert!(
        err.contains("theta_deg=23")
            && err.contains("theta_deg=8")
            && err.contains("crystallised")
            && err.contains("slab v_x 0.000/0.000"),
        "{err}"
    );
    // The outputs name the child as refused, a stop (the runner refuses it on every run), not
    // as "not computed"; the parent has its result.
    let missing = outputs(&p, d.path(), false);
    assert_eq!(missing.len(), 2, "{missing:?}");
    assert!(
        matches!(&missing[0].why, Missing::Refused { parent: 0, reason, .. } if reason.contains("crystallised")),
        "{missing:?}"
    );
    // The grandchild: a stop through its refused parent, naming both reasons.
    assert!(
        matches!(&missing[1].why, Missing::AncestorStopped { ancestor: 1, error, .. }
            if error.contains("cannot continue from point 0") && error.contains("crystallised")),
        "{missing:?}"
    );
    assert!(missing.iter().all(|m| m.stopped()));
    // `plan` says the same of both, with no cost.
    let st = granstudy::study::status::plan_status(
        &p,
        &granstudy::cache::Cache::new(d.path().join("cache")),
    );
    use granstudy::study::status::Status;
    assert!(
        matches!(&st[1].status, Status::Stopped(e) if e.contains("cannot continue from point 0") && e.contains("crystallised")),
        "{:?}",
        st[1].status
    );
    assert!(
        matches!(&st[2].status, Status::Stopped(e) if e.contains("continues from point 1") && e.contains("which has no result")),
        "{:?}",
        st[2].status
    );
}

/// A parent whose entry is complete by its checksums but whose end state does not restore (here
/// truncated and re-sealed) is damage, not a stop of the spec: the child's run fails (non-zero
/// exit) and names what to remove, and the outputs list the child as corrupt, not as a stop that
/// re-running repeats (probe of session 15: a "stop", exit 0, repeated on every run).
#[test]
fn a_damaged_parent_end_state_is_a_failure_naming_the_entry_not_a_stop() {
    let p = plan2(RULE, "[grid]\n\"scene.theta_deg\" = [22.0, 23.0]");
    let stop = AtomicBool::new(false);
    let d = tempfile::tempdir().unwrap();
    run_study(&p, &opts(d.path(), 1, Some(0)), &stop).expect("parent");
    let pk = keys::sim_key(&p.points[0].spec);
    let dir = entry(d.path(), &pk);
    let f = dir.join("end_state.bin");
    let mut bytes = std::fs::read(&f).unwrap();
    bytes.truncate(bytes.len() / 2);
    std::fs::write(&f, &bytes).unwrap();
    let mut m = meta(d.path(), &pk);
    let sum = {
        use sha2::Digest;
        sha2::Sha256::digest(&bytes)
            .iter()
            .map(|b| format!("{b:02x}"))
            .collect::<String>()
    };
    m["files"]["end_state.bin"]["sha256"] = sum.into();
    m["files"]["end_state.bin"]["bytes"] = (bytes.len() as u64).into();
    let text = serde_json::to_string_pretty(&m).unwrap();
    std::fs::write(dir.join("meta.json"), &text).unwrap();
    std::fs::write(
        dir.join(granstudy::cache::META_SUM),
        granstudy::cache::meta_sum(text.as_bytes()),
    )
    .unwrap();
    assert!(matches!(
        granstudy::cache::Cache::new(d.path().join("cache"))
            .lookup(granstudy::cache::Stage::Sim, &pk),
        granstudy::cache::Lookup::Complete(_)
    ));
    let err = run_study(&p, &opts(d.path(), 1, Some(1)), &stop)
        .expect_err("the child cannot start")
        .to_string();
    assert!(
        err.contains("1 point(s) failed") && err.contains("damaged") && err.contains(&pk),
        "{err}"
    );
    let missing = outputs(&p, d.path(), false);
    assert_eq!(missing.len(), 1, "{missing:?}");
    assert!(
        matches!(&missing[0].why, Missing::Corrupt(e) if e.contains("cannot continue from point 0") && e.contains("damaged")),
        "{missing:?}"
    );
    assert!(!missing[0].stopped());
}

/// A chain's points run one after the other: `plan`'s wall time adds its waves, and a task of
/// the chain's last point (`--point`, a Slurm array task) is charged for the ancestors it
/// computes first (probe of session 15: a 3-point chain was planned as 1 run time, and Slurm's
/// limit covered the costliest single point).
#[test]
fn a_chain_is_costed_as_its_points_one_after_the_other() {
    let p = plan2(RULE, ALONG);
    assert_eq!(p.points.len(), 3);
    let d = tempfile::tempdir().unwrap();
    let cache = granstudy::cache::Cache::new(d.path().join("cache"));
    let st = granstudy::study::status::plan_status(&p, &cache);
    let one = st[0].particle_steps;
    assert!(one > 0.0 && st.iter().all(|s| s.particle_steps == one));
    let chains = granstudy::study::cost::chain_particle_steps(&p, &st);
    assert_eq!(chains, vec![one, 2.0 * one, 3.0 * one]);
    let m = granstudy::study::Manifest::parse(
        Path::new("c.toml"),
        format!("{}{ALONG}", BASE.replace("@SCENE@", RULE)),
    )
    .unwrap();
    let sum = granstudy::study::plan_summary::summarize(m, &cache, 0, 64);
    assert_eq!(sum.waves.len(), 3, "{:?}", sum.waves);
    let cost =
        granstudy::study::cost::TodoCost::new(sum.n_todo, sum.particle_steps, sum.longest, &cache)
            .with_waves(sum.waves.clone());
    // Three waves of one run each: three run times on any number of workers.
    let run_time = one / cost.throughput;
    assert!(
        (cost.wall_s(8) - 3.0 * run_time).abs() < 1e-6 * run_time,
        "{}",
        cost.wall_s(8)
    );
}
