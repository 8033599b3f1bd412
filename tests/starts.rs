//! Start states: a scene that crystallises from the `random` start reaches the sheared fluid from
//! the default (`auto`) start, and the watchdog records what it saw.
//!
//! CI-sized: N = 200 disks (H = 20, L = 10), 80 τ of transient, no averaging beyond 10 τ.
mod common;
use granstudy::study::simulate::{self, FlowState, SimOutput};

fn run(start: &str, seed: u64) -> SimOutput {
    run_at(22.0, start, seed)
}

fn run_at(theta: f64, start: &str, seed: u64) -> SimOutput {
    let text = format!(
        r#"
[study]
name = "starts"
description = "CI: random against auto start"
[model]
kn = 2e5
restitution = 0.92
[scene]
theta_deg = {theta}
H = 20
L = 10.0
bc = "BC1"
seed = {seed}
{start}
[run]
dt = 1e-4
transient = 80.0
average = 10.0
block = 5.0
snapshot_dt = 10.0
"#
    );
    let plan = common::plan_of("starts.toml", &text).expect("manifest");
    simulate::simulate(&plan.points[0].spec, &mut |_| true).expect("simulation")
}

/// Bulk |ψ6| and shear of the end state, with the watchdog's own measurement.
fn end_state(out: &SimOutput) -> granstudy::dem::start::OrderCheck {
    let last = out.snapshots.last().expect("end snapshot");
    granstudy::dem::start::order_check(last.t, &last.particles, 10.0)
}

#[test]
fn auto_start_reaches_the_fluid_branch_where_random_crystallises() {
    // The watchdog's own threshold (0.75: above sheared, partly layered flows at 0.70–0.74, below
    // the crystals grown from random starts at 0.84–0.94).
    let psi6_crystal = simulate::watchdog::CRYSTAL_PSI6;
    let random = run(r#"start = "random""#, 11);
    let r_end = end_state(&random);
    let r_state = simulate::flow_state(&r_end, psi6_crystal);
    eprintln!(
        "random: {r_end:?} → {r_state:?}; watchdog {:?}",
        random.transient.watchdog
    );
    assert!(
        matches!(r_state, FlowState::Ordered | FlowState::Plug),
        "the scene must crystallise from the random start for this test to mean anything: {r_end:?}"
    );
    // The watchdog only records for a random start, and it saw the crystal.
    let w = &random.transient.watchdog;
    assert!(!w.recovers && w.attempt == 0, "{w:?}");
    assert!(w.events.iter().any(|e| !e.recovered), "{w:?}");

    let auto = run("", 11);
    let a_end = end_state(&auto);
    let a_state = simulate::flow_state(&a_end, psi6_crystal);
    eprintln!(
        "auto: {a_end:?} → {a_state:?}; watchdog {:?}",
        auto.transient.watchdog
    );
    assert_eq!(a_state, FlowState::Fluid, "{a_end:?}");
    assert!(a_end.psi6 < psi6_crystal, "{a_end:?}");
    assert!(auto.transient.watchdog.recovers);
}

#[test]
fn watchdog_restarts_a_crystallising_auto_run_and_records_it() {
    // θ = 15° is below the rheology's θ_stop (tan θ < μ₁ = 0.306): the prediction imposes no
    // flow, the deposition settles into a jammed crystal, and every restart does the same. So the
    // watchdog must restart exactly MAX_RECOVERIES times (each confirmed by two ordered checks,
    // at 20 and 30 τ of its attempt), then only record; the discarded time is the sum of the
    // confirming checks' times.
    use granstudy::study::simulate::watchdog;
    let out = run_at(15.0, "", 3);
    let w = &out.transient.watchdog;
    eprintln!("{w:?}");
    assert!(w.recovers);
    assert_eq!(w.attempt, watchdog::MAX_RECOVERIES, "{w:?}");
    let restarted: Vec<_> = w.events.iter().filter(|e| e.recovered).collect();
    assert_eq!(restarted.len() as u64, watchdog::MAX_RECOVERIES, "{w:?}");
    for (k, e) in restarted.iter().enumerate() {
        assert_eq!(e.attempt, k as u64);
        assert_eq!(e.state, FlowState::Ordered);
        assert!((e.check.t - 30.0).abs() < 1e-9, "{e:?}");
    }
    assert!((w.discarded - 30.0 * watchdog::MAX_RECOVERIES as f64).abs() < 1e-9);
    // The last attempt ran the whole schedule from t = 0: 80 τ transient + 10 τ averaging.
    assert!((out.transient.length - 80.0).abs() < 1e-9);
    assert!((out.snapshots.last().unwrap().t - 90.0).abs() < 1e-9);
    assert_eq!(out.series[0].t, 0.0);
    // Deterministic: the same spec gives the same record and end state, bit for bit.
    let again = run_at(15.0, "", 3);
    assert_eq!(again.transient, out.transient);
    assert_eq!(
        again.snapshots.last().unwrap().particles,
        out.snapshots.last().unwrap().particles
    );
}
