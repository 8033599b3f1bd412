//! The report on synthetic studies built from the kinetic theory (src/report/synthetic.rs), so
//! that what every invariant must say is known: the consistent study passes the claims that hold
//! by construction and fails those that cannot hold (as in the paper), each `break_*` knob makes
//! its own invariant fail, and a one-run study says what cannot be evaluated.
use granstudy::report::synthetic::{synthetic_study, SynthOptions};
use granstudy::report::{compute_invariants, write_report, Invariant};
use std::path::Path;

fn get<'a>(inv: &'a [Invariant], name: &str) -> &'a Invariant {
    inv.iter()
        .find(|i| i.name == name)
        .unwrap_or_else(|| panic!("no invariant {name}"))
}

fn dump(inv: &[Invariant]) -> String {
    inv.iter()
        .map(|i| {
            format!(
                "{:<28} {:>5} value={} ± {} thr={} | {}",
                i.name, i.pass, i.value, i.uncertainty, i.threshold, i.detail
            )
        })
        .collect::<Vec<_>>()
        .join("\n")
}

/// Invariants that hold by construction in the consistent synthetic study.
const HOLD: &[&str] = &[
    "runs_steady",
    "bulk_sheared_fluid",
    "density_plateau_H_BC",
    "density_plateau_flat",
    "bagnold_T_over_gdot2_bulk",
    "bagnold_T_over_gdot2_H_BC",
    "heat_flux_measured",
    "heat_flux_f4_estimate",
    "f1_collapse",
    "f2_collapse",
    "f3_weaker_divergence",
    "dnu_dtheta_simulation",
    "dnu_dtheta_theory",
    "T_rot_over_T_theta_20",
    "T_rot_over_T_theta_21",
    "T_rot_over_T_theta_22",
    "T_rot_over_T_theta_23",
    "momentum_balance",
    "energy_balance",
    "mu_of_I",
    "spin_half_vorticity",
    "bagnold_velocity_profile",
];

#[test]
fn consistent_study_verdicts() {
    let inv = compute_invariants(&synthetic_study(&SynthOptions::paper_like()));
    let d = dump(&inv);
    for name in HOLD {
        assert!(get(&inv, name).pass, "{name} should pass:\n{d}");
    }
    // By construction N/T = f1, S/(√Tγ̇) = f2, S/N = tan θ and ν falls with θ. Then
    // Sγ̇/T^{3/2} = tan²θ f1²/f2 = f3 · tan²θ/(√(f2f3)/f1)², and at t = 1 √(f2f3)/f1 ≤ 0.303 < tan 20°,
    // so the data must lie ≥ (0.364/0.303)² − 1 = 44 % above f3(t = 1): f3_t1 must fail, and the
    // theory has no root at t = 1 for these θ: tan_theta_prediction must fail. This is the paper's
    // own argument: f1, f2 and the measured ν(θ) force the disagreement in f3.
    let f3 = get(&inv, "f3_t1");
    assert!(!f3.pass && f3.value > 0.44, "{d}");
    assert!(f3.detail.contains("data above theory"), "{}", f3.detail);
    assert!(!get(&inv, "tan_theta_prediction").pass, "{d}");
    // The report's claims table: the paper's findings are all confirmed on this study.
    let dir = tempfile::tempdir().unwrap();
    write_report(&synthetic_study(&SynthOptions::paper_like()), dir.path()).unwrap();
    let js: serde_json::Value =
        serde_json::from_str(&read(&dir.path().join("summary.json"))).unwrap();
    let claims = js["claims"].as_array().expect("claims");
    assert_eq!(claims.len(), 11, "{js:#}");
    for c in claims {
        // f3 at the measured t fails by construction (see above), so that claim is not confirmed.
        let names = c["invariants"].to_string();
        let want = if names.contains("f3_t_measured") {
            "NotConfirmed"
        } else {
            "Confirmed"
        };
        assert_eq!(c["verdict"], want, "{c:#}");
        // Every decided claim states numbers and a margin in words.
        assert!(c["measured"].as_str().unwrap().contains('±'), "{c:#}");
        assert!(!c["margin"].as_str().unwrap().is_empty(), "{c:#}");
    }
    // The first table of report.md is the claims summary, with the paper's T̃/T factors.
    let md = read(&dir.path().join("report.md"));
    let first = md.lines().find(|l| l.starts_with("| ")).unwrap();
    assert!(
        first.contains("claim") && first.contains("paper"),
        "{first}"
    );
    assert!(md.contains("0.456 / 0.513 / 0.571 / 0.696"), "{md}");
    let txt = read(&dir.path().join("claims.txt"));
    assert_eq!(txt.lines().count(), 12, "{txt}");
    // Whole cells in the file (probe of session 17: cut at 160 characters with "…").
    assert!(!txt.contains('…'), "{txt}");
    assert!(
        txt.lines().nth(1).unwrap().starts_with("CONFIRMED"),
        "{txt}"
    );
    // The mismatch of signs: simulation dν/dθ = −0.012 per degree (the generator's slope),
    // theory positive. Tolerance: 5σ of the fit.
    let sim = get(&inv, "dnu_dtheta_simulation");
    assert!(
        (sim.value + 0.012).abs() < 5.0 * sim.uncertainty + 1e-4,
        "{d}"
    );
    assert!(get(&inv, "dnu_dtheta_theory").value > 0.0);
}

#[test]
fn kinetic_theory_world_passes_f3_and_fails_the_paper_sign() {
    // ν_b(θ) = the dense root of tan θ = √(f2f3)/f1 at t = T̃/T = 0.7: the theory holds everywhere,
    // so f3 at the measured t and the ν(θ) prediction must pass, and the paper's findings (negative
    // dν/dθ, weaker divergence of the dissipation) must fail.
    let o = SynthOptions {
        thetas: vec![21.6, 22.0, 22.4],
        kt_world_t: Some(0.7),
        ..SynthOptions::default()
    };
    let inv = compute_invariants(&synthetic_study(&o));
    let d = dump(&inv);
    for name in [
        "f1_collapse",
        "f2_collapse",
        "f3_t_measured",
        "tan_theta_prediction",
        "momentum_balance",
    ] {
        assert!(get(&inv, name).pass, "{name} should pass:\n{d}");
    }
    for name in ["dnu_dtheta_simulation", "f3_weaker_divergence"] {
        assert!(!get(&inv, name).pass, "{name} should fail:\n{d}");
    }
    assert!(get(&inv, "dnu_dtheta_simulation").value > 0.0);
}

#[test]
fn each_broken_claim_fails_its_invariant() {
    let base = SynthOptions::paper_like();
    let cases: Vec<(&str, SynthOptions)> = vec![
        // Δν = 0.02 between H = 50 and 100 at θ = 20°: 4× the 0.005 tolerance.
        (
            "density_plateau_H_BC",
            SynthOptions {
                break_nu_depth: 0.02,
                ..base.clone()
            },
        ),
        // dν/dy = 0.001/σ: a change of ≈ 0.02 across the 19σ bulk.
        (
            "density_plateau_flat",
            SynthOptions {
                break_nu_gradient: 0.001,
                ..base.clone()
            },
        ),
        // γ̇ × (1 ± 0.25) across the bulk: T/γ̇² changes by a factor ≈ 2.
        (
            "bagnold_T_over_gdot2_bulk",
            SynthOptions {
                break_gdot_gradient: 0.5,
                ..base.clone()
            },
        ),
        // γ̇ × 1.3 at H = 100: T/γ̇² lower by 41 % than at H = 50.
        (
            "bagnold_T_over_gdot2_H_BC",
            SynthOptions {
                break_gdot_depth: 1.3,
                ..base.clone()
            },
        ),
        (
            "heat_flux_measured",
            SynthOptions {
                dq_ratio: 0.3,
                ..base.clone()
            },
        ),
        // T wiggle of ±30 % with period 8σ: |∂²T| large, the f4 estimate of ∂_y q is O(1) × Sγ̇.
        (
            "heat_flux_f4_estimate",
            SynthOptions {
                t_wiggle: 0.3,
                ..base.clone()
            },
        ),
        (
            "f1_collapse",
            SynthOptions {
                f1_factor: 1.3,
                ..base.clone()
            },
        ),
        (
            "f2_collapse",
            SynthOptions {
                f2_factor: 1.3,
                ..base.clone()
            },
        ),
        (
            "dnu_dtheta_simulation",
            SynthOptions {
                dnu_dtheta: 0.005,
                nu20: 0.76,
                ..base.clone()
            },
        ),
        (
            "T_rot_over_T_theta_22",
            SynthOptions {
                trot: Some(0.9),
                ..base.clone()
            },
        ),
        (
            "momentum_balance",
            SynthOptions {
                stress_factor: 1.1,
                ..base.clone()
            },
        ),
        (
            "spin_half_vorticity",
            SynthOptions {
                spin_factor: 0.7,
                ..base.clone()
            },
        ),
        (
            "bulk_sheared_fluid",
            SynthOptions {
                crystallize: Some(2),
                ..base.clone()
            },
        ),
        (
            "runs_steady",
            SynthOptions {
                unsteady: Some(1),
                ..base.clone()
            },
        ),
        (
            "bagnold_velocity_profile",
            SynthOptions {
                vx_wiggle: 0.05,
                ..base.clone()
            },
        ),
    ];
    for (name, o) in cases {
        let inv = compute_invariants(&synthetic_study(&o));
        let i = get(&inv, name);
        assert!(!i.pass, "{name} should fail:\n{}", dump(&inv));
        assert!(
            !i.detail.starts_with("not evaluated"),
            "{name}: {}",
            i.detail
        );
    }
}

#[test]
fn crystallised_and_unsteady_runs_are_named_and_excluded() {
    let o = SynthOptions {
        crystallize: Some(2),
        unsteady: Some(1),
        ..SynthOptions::paper_like()
    };
    let st = synthetic_study(&o);
    let inv = compute_invariants(&st);
    let fluid = get(&inv, "bulk_sheared_fluid");
    assert!(
        fluid.detail.contains("θ=22°") && fluid.detail.contains("crystallised"),
        "{}",
        fluid.detail
    );
    let sim = get(&inv, "dnu_dtheta_simulation");
    assert!(
        sim.detail.contains("Excluded")
            && sim.detail.contains("θ=21°")
            && sim.detail.contains("θ=22°"),
        "{}",
        sim.detail
    );
    // 6 runs − 2 excluded = 4 in the fit.
    assert!(sim.detail.contains("over 4 runs"), "{}", sim.detail);
}

fn read(p: &Path) -> String {
    std::fs::read_to_string(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

#[test]
fn outputs_exist_parse_and_are_deterministic() {
    let st = synthetic_study(&SynthOptions::paper_like());
    let dir = tempfile::tempdir().unwrap();
    let inv = write_report(&st, dir.path()).unwrap();
    assert_eq!(format!("{inv:?}"), format!("{:?}", compute_invariants(&st)));
    let names = [
        "fig1_profiles",
        "fig2_f1_f2",
        "fig3_f3_tan",
        "fig4_velocity",
        "fig5_mu_I",
        "fig6_spin",
    ];
    for n in names {
        let png = std::fs::read(dir.path().join(format!("figures/{n}.png"))).unwrap();
        assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n", "{n}.png is not a PNG");
        assert!(read(&dir.path().join(format!("figures/{n}.svg"))).contains("<svg"));
    }
    let md = read(&dir.path().join("report.md"));
    let html = read(&dir.path().join("report.html"));
    let js_text = read(&dir.path().join("summary.json"));
    for n in names {
        assert!(md.contains(&format!("figures/{n}.png")));
        assert!(html.contains(&format!("id=\"{n}\"")));
    }
    // Self-contained: inline SVG, no external resource.
    assert!(html.matches("<svg").count() >= names.len());
    for bad in ["src=\"http", "href=\"http", "<script src", "<link "] {
        assert!(
            !html.contains(bad),
            "html references an external resource ({bad})"
        );
    }
    assert!(!js_text.contains("NaN") && !js_text.contains("Infinity"));
    let js: serde_json::Value = serde_json::from_str(&js_text).unwrap();
    assert_eq!(js["study"], "synthetic");
    let invs = js["invariants"].as_array().unwrap();
    assert_eq!(invs.len(), inv.len());
    for i in invs {
        for k in [
            "name",
            "value",
            "uncertainty",
            "threshold",
            "pass",
            "detail",
        ] {
            assert!(i.get(k).is_some(), "invariant lacks {k}: {i}");
        }
    }
    let runs = js["runs"].as_array().unwrap();
    assert_eq!(runs.len(), 6);
    for r in runs {
        for k in ["key", "theta_deg", "H", "bc", "wall_s"] {
            assert!(r.get(k).is_some_and(|v| !v.is_null()), "run lacks {k}: {r}");
        }
    }
    assert_eq!(js["granstudy_version"], env!("CARGO_PKG_VERSION"));
    assert!(js["manifest"].as_str().unwrap().contains("[study]"));
    // Same inputs, same bytes.
    let dir2 = tempfile::tempdir().unwrap();
    write_report(&st, dir2.path()).unwrap();
    for f in [
        "summary.json",
        "report.md",
        "report.html",
        "figures/fig2_f1_f2.svg",
    ] {
        assert_eq!(
            read(&dir.path().join(f)),
            read(&dir2.path().join(f)),
            "{f} differs between two runs"
        );
    }
    if let Ok(d) = std::env::var("REPORT_PREVIEW_DIR") {
        write_report(&st, Path::new(&d)).unwrap();
    }
}

#[test]
fn one_run_study_says_what_cannot_be_evaluated() {
    let o = SynthOptions {
        thetas: vec![22.0],
        ..SynthOptions::default()
    };
    let st = synthetic_study(&o);
    let dir = tempfile::tempdir().unwrap();
    let inv = write_report(&st, dir.path()).unwrap();
    for name in [
        "density_plateau_H_BC",
        "bagnold_T_over_gdot2_H_BC",
        "dnu_dtheta_simulation",
        "f3_weaker_divergence",
        "mu_of_I",
    ] {
        let i = get(&inv, name);
        assert!(
            !i.pass && i.detail.starts_with("not evaluated"),
            "{name}: {}",
            i.detail
        );
        assert!(i.value.is_nan());
    }
    // Evaluable from one run: the per-run checks still say something.
    assert!(get(&inv, "density_plateau_flat").pass && get(&inv, "momentum_balance").pass);
    let md = read(&dir.path().join("report.md"));
    assert!(md.contains("NOT EVALUATED") && md.contains("needs"));
    let js: serde_json::Value =
        serde_json::from_str(&read(&dir.path().join("summary.json"))).unwrap();
    let plateau = js["invariants"]
        .as_array()
        .unwrap()
        .iter()
        .find(|i| i["name"] == "density_plateau_H_BC")
        .unwrap();
    // Not judged: `pass` null (a script counting `pass == false` counts failures only).
    assert!(plateau["value"].is_null() && plateau["pass"].is_null());
    assert_eq!(plateau["verdict"], "NOT EVALUATED");
}

#[test]
fn empty_study_does_not_panic() {
    let mut st = synthetic_study(&SynthOptions {
        thetas: vec![22.0],
        ..SynthOptions::default()
    });
    st.runs.clear();
    st.missing = vec![granstudy::report::MissingPoint {
        index: 0,
        label: "theta_deg=22 H=50 BC1".into(),
        why: granstudy::report::Missing::NotComputed,
    }];
    let dir = tempfile::tempdir().unwrap();
    let inv = write_report(&st, dir.path()).unwrap();
    assert!(inv.iter().all(|i| !i.pass));
    assert!(read(&dir.path().join("report.md")).contains("theta_deg=22 H=50 BC1"));
}

#[test]
fn all_runs_unsteady_gives_diagnostics_that_cannot_pass() {
    // A smoke study: every run excluded. The checks are still computed (numbers for the reader)
    // but marked as diagnostics and never pass.
    let mut st = synthetic_study(&SynthOptions::default());
    for r in &mut st.runs {
        r.summary.steady.steady = false;
    }
    let inv = compute_invariants(&st);
    let f1 = get(&inv, "f1_collapse");
    assert!(
        !f1.pass && f1.value.is_finite() && f1.detail.starts_with("DIAGNOSTIC"),
        "{}",
        f1.detail
    );
    assert!(
        inv.iter()
            .all(|i| !i.pass || i.name == "bulk_sheared_fluid"),
        "{}",
        dump(&inv)
    );
    let dir = tempfile::tempdir().unwrap();
    write_report(&st, dir.path()).unwrap();
    assert!(read(&dir.path().join("report.md")).contains("DIAGNOSTIC"));
}

/// A study mixing restitutions (each run's data built from the theory at its own e_p): every
/// run is compared with the theory at its own e_p, in the invariants and in the figures alike
/// (one curve per e_p); the pooled dν/dθ of the theory needs one e_p and says so.
#[test]
fn mixed_restitution_one_source_of_theory() {
    use granstudy::theory::kinetic::{self, KineticParams};
    let o = SynthOptions {
        restitutions: vec![0.8, 0.92],
        ..SynthOptions::paper_like()
    };
    let st = synthetic_study(&o);
    let inv = compute_invariants(&st);
    let d = dump(&inv);
    for name in ["f1_collapse", "f2_collapse"] {
        assert!(get(&inv, name).pass, "{name}: {d}");
    }
    let th = get(&inv, "dnu_dtheta_theory");
    assert!(
        th.detail.starts_with("not evaluated") && th.detail.contains("0.8, 0.92"),
        "{d}"
    );
    // tan_theta_prediction per run: √(f2f3)/f1 at the run's bulk ν, T̃/T and its own e_p, against
    // tan θ. Recomputed here; at the other e_p it differs by more than the 2 % the check allows,
    // so a single e_p for all runs would give other verdicts.
    let tp = get(&inv, "tan_theta_prediction");
    assert_eq!(tp.rows.len(), st.runs.len(), "{d}");
    let mut checked = 0;
    for r in &st.runs {
        let label = granstudy::report::data::RunView::new(r).label();
        let row = tp
            .rows
            .iter()
            .find(|x| x.run == label)
            .expect("a row per run");
        let (nu, t) = (r.summary.bulk["nu"].0, r.summary.bulk["T_rot_over_T"].0);
        let at = |e: f64| {
            let p = KineticParams {
                e_p: e,
                t,
                ..KineticParams::default()
            };
            kinetic::tan_theta(nu, &p).unwrap() / r.theta_deg.to_radians().tan() - 1.0
        };
        let other = if r.restitution == 0.8 { 0.92 } else { 0.8 };
        assert!(
            (row.value - at(r.restitution)).abs() < 1e-9,
            "{label}: {row:?}"
        );
        assert!((at(other) - at(r.restitution)).abs() > 0.02, "{label}");
        checked += 1;
    }
    assert_eq!(checked, 6);
    let dir = tempfile::tempdir().unwrap();
    write_report(&st, dir.path()).unwrap();
    let js: serde_json::Value =
        serde_json::from_str(&read(&dir.path().join("summary.json"))).unwrap();
    assert_eq!(js["theory"]["e_p"], serde_json::json!([0.8, 0.92]));
    let svg = read(&dir.path().join("figures/fig3_f3_tan.svg"));
    assert!(
        svg.contains("e_p = 0.8") && svg.contains("e_p = 0.92"),
        "one curve per e_p"
    );
}
