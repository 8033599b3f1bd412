//! Every code path and thread count gives the same bits.
//!
//! The engine has several force-loop bodies (the one-loop reference, the branch-free contact
//! sweep in scalar, AVX2 and AVX-512 form) and a threaded evaluation that gathers per-pair
//! forces per disk. All are meant to perform the same IEEE operations in the same order, so the
//! complete state after many steps (the checkpoint: positions, half-step velocities, spins,
//! forces, neighbour lists, tangential history, slip records, list reference) must be equal bit
//! for bit. Each case runs through the flowing transient from a disordered start, with many
//! neighbour-list rebuilds and cell re-sorts, sliding and sticking contacts and base contacts.
use granstudy::dem::{
    build_chute, BaseKind, ChuteSpec, CodePath, ContactLaw, Controls, Simulation, StartState,
};

/// Paper-like law: k_n = 2×10⁵, e = 0.92 for a unit pair, k_t = 2k_n/7.
fn law(mu: f64, gamma_t: f64) -> ContactLaw {
    let kn = 2e5;
    ContactLaw {
        kn,
        kt: 2.0 * kn / 7.0,
        gamma_n: ContactLaw::gamma_n_for_restitution(0.92, kn, 0.5),
        gamma_t,
        mu,
    }
}

/// A chute of N = H·L disks from a Bagnold start.
fn chute(length: f64, depth: f64, poly: f64, law: ContactLaw, threads: usize) -> Simulation {
    let (scene, parts) = build_chute(&ChuteSpec {
        theta_deg: 22.0,
        depth,
        length,
        base: BaseKind::BC1,
        seed: 7,
        start: StartState::Bagnold { amplitude: 10.0 },
        polydispersity: poly,
    })
    .expect("chute");
    // A thin skin: the list is rebuilt (and re-sorted) often within a short run.
    let controls = Controls {
        threads,
        skin: 0.05,
        ..Controls::default()
    };
    Simulation::new(scene, law, parts, controls).expect("valid settings")
}

/// The vector paths this CPU can run, plus the portable ones.
fn paths() -> Vec<CodePath> {
    let probe = chute(8.0, 2.0, 0.0, law(0.5, 0.0), 1);
    [
        CodePath::Reference,
        CodePath::Scalar,
        CodePath::Avx2,
        CodePath::Avx512,
    ]
    .into_iter()
    .filter(|&p| probe.clone().set_code_path(p).is_ok())
    .collect()
}

/// Run `steps` with the given path and thread count; the complete state as bytes.
fn state_after(
    make: &dyn Fn(usize) -> Simulation,
    path: CodePath,
    threads: usize,
    steps: u64,
) -> (Vec<u8>, u64) {
    let mut sim = make(threads);
    sim.set_code_path(path).expect("path available");
    assert_eq!(sim.threads(), threads);
    // In two parts, with a frame in between: observing must not change the trajectory either.
    sim.step(steps / 2).expect("run");
    let _ = sim.frame().contacts.len();
    sim.step(steps - steps / 2).expect("run");
    (sim.checkpoint().data, sim.rebuilds())
}

/// Compare every path × thread count against the one-thread reference.
fn all_agree(name: &str, make: &dyn Fn(usize) -> Simulation, steps: u64, min_rebuilds: u64) {
    let (reference, rebuilds) = state_after(make, CodePath::Reference, 1, steps);
    // Enough rebuilds that the cell re-sort (every 8th criterion rebuild) ran several times.
    assert!(
        rebuilds >= min_rebuilds,
        "{name}: only {rebuilds} list rebuilds in {steps} steps; the case is too tame"
    );
    for path in paths() {
        for threads in [1, 2, 4] {
            let (s, _) = state_after(make, path, threads, steps);
            assert_eq!(
                s.len(),
                reference.len(),
                "{name}: {path:?}, {threads} threads"
            );
            if let Some(at) = s.iter().zip(&reference).position(|(a, b)| a != b) {
                panic!(
                    "{name}: {path:?} with {threads} threads differs from the one-thread \
                     reference at checkpoint byte {at} of {}",
                    s.len()
                );
            }
        }
    }
}

#[test]
fn monodisperse_friction_all_paths_and_threads_bit_identical() {
    // N = 3000: several pair chunks (4096 pairs each) and disk chunks (2048 disks each).
    let make = |t| chute(100.0, 30.0, 0.0, law(0.5, 0.0), t);
    all_agree("mono, μ = 0.5", &make, 12000, 24);
}

#[test]
fn polydisperse_tangential_damping_bit_identical() {
    let make = |t| chute(60.0, 40.0, 0.2, law(0.3, 20.0), t);
    all_agree("poly 0.2, μ = 0.3, γ_t = 20", &make, 9000, 16);
}

#[test]
fn frictionless_bit_identical() {
    let make = |t| chute(60.0, 40.0, 0.0, law(0.0, 0.0), t);
    all_agree("mono, μ = 0", &make, 9000, 16);
    let make = |t| chute(60.0, 40.0, 0.1, law(0.0, 0.0), t);
    all_agree("poly 0.1, μ = 0", &make, 9000, 16);
}

#[test]
fn thread_count_changes_mid_run_and_after_restore() {
    let make = |t| chute(100.0, 30.0, 0.0, law(0.5, 0.0), t);
    let (reference, _) = state_after(&make, CodePath::Reference, 1, 3000);
    let mut sim = make(1);
    sim.step(1000).unwrap();
    sim.set_threads(4).unwrap();
    sim.step(1000).unwrap();
    let mut back = Simulation::restore(&sim.checkpoint()).unwrap();
    assert_eq!(
        back.threads(),
        1,
        "a restored simulation starts on one thread"
    );
    back.set_threads(2).unwrap();
    back.step(1000).unwrap();
    assert!(
        back.checkpoint().data == reference,
        "switching threads changed the trajectory"
    );
}

#[test]
fn thread_count_out_of_range_is_refused() {
    let mut sim = chute(8.0, 2.0, 0.0, law(0.5, 0.0), 1);
    for bad in [0, granstudy::dem::MAX_THREADS + 1] {
        let e = sim.set_threads(bad).expect_err("out of range");
        assert!(e.to_string().contains("threads"), "{e}");
    }
    assert_eq!(sim.threads(), 1);
}

/// A run that fails stops in the same state, with the same error, on every thread count. The
/// threaded step runs the next step's drift inside its force gather, so these two cases check
/// that it drifts nothing after an overlap over the limit, and that a drift which puts a disk
/// through the floor is reported at the same step with the same disk.
#[test]
fn failing_steps_leave_the_same_state_on_every_thread_count() {
    // A chute as in `chute`, with its overlap limit and (if given) a floor `below` σ under the
    // lowest flowing disk's centre.
    let failing = |threads, max_overlap, below: Option<f64>| {
        let (mut scene, parts) = build_chute(&ChuteSpec {
            theta_deg: 22.0,
            depth: 30.0,
            length: 100.0,
            base: BaseKind::BC1,
            seed: 7,
            start: StartState::Bagnold { amplitude: 10.0 },
            polydispersity: 0.0,
        })
        .expect("chute");
        if let Some(d) = below {
            let lowest = parts.y.iter().cloned().fold(f64::INFINITY, f64::min);
            scene.floor = Some(lowest - d);
        }
        let controls = Controls {
            threads,
            skin: 0.05,
            max_overlap,
            ..Controls::default()
        };
        Simulation::new(scene, law(0.5, 0.0), parts, controls).expect("valid settings")
    };
    let max_overlap = Controls::default().max_overlap;
    // (a) Overlap limit: 0.5 % of a diameter, which the Bagnold start's first hard collisions
    // exceed (the default 10 % is far from them).
    let overlap = |threads| failing(threads, 0.005, None);
    // (b) Floor 0.02 σ below the lowest flowing disk's centre: the first disk to sink that far
    // is reported as through the base.
    let floor = |threads| failing(threads, max_overlap, Some(0.02));
    for (name, make) in [
        ("overlap", &overlap as &dyn Fn(usize) -> Simulation),
        ("floor", &floor),
    ] {
        let run = |threads| {
            let mut sim = make(threads);
            let e = sim.step(20_000).expect_err("the case must fail");
            (e.to_string(), sim.steps(), sim.checkpoint().data)
        };
        let (e1, steps1, s1) = run(1);
        assert!(
            steps1 > 1,
            "{name}: fails at step {steps1}; too early to test the threaded step"
        );
        for threads in [2, 4] {
            let (e, steps, s) = run(threads);
            assert_eq!(e, e1, "{name}: {threads} threads");
            assert_eq!(steps, steps1, "{name}: {threads} threads");
            assert!(s == s1, "{name}: {threads} threads leave a different state");
        }
    }
}
