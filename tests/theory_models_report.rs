//! The report section on corrected kinetic theories (src/report/models.rs) on synthetic studies
//! whose answer is known.
use granstudy::report::models::{
    analyse, analyse_points, analyse_points_split, chi_check, ell_scaling, sections, verdict,
    BulkPoint, Split,
};
use granstudy::report::synthetic::{synthetic_study, SynthOptions};
use granstudy::theory::kinetic::KineticParams;
use granstudy::theory::models::ChiLaw;
use granstudy::theory::models::Model;

#[test]
fn kinetic_theory_world_is_predicted_by_table_one() {
    // ν_b(θ) is the dense root of Table I at t = 0.7 and the dissipation is f3 exactly (0.5 %
    // noise): Table I must predict every ν (to ~0.004, the noise on ν plus the bulk spread:
    // tolerance 0.01) with the positive sign of the synthetic slope, and the fitted corrections
    // must reduce to Table I (b, c at the uncorrected end, F3 collapse as good as Table I's).
    let o = SynthOptions {
        thetas: vec![21.2, 21.4, 21.6, 21.8],
        kt_world_t: Some(0.7),
        ..SynthOptions::default()
    };
    let a = analyse(&synthetic_study(&o)).expect("runs at ≥ 2 θ");
    assert_eq!(a.train_thetas, vec![21.2, 21.6]);
    assert_eq!(a.test_thetas, vec![21.4, 21.8]);
    let t1 = &a.models[0];
    assert_eq!(t1.model, Model::TableI);
    for p in &t1.per_theta {
        assert!(
            (p.4 - p.1).abs() < 0.01,
            "θ = {}: pred {} meas {}",
            p.0,
            p.4,
            p.1
        );
    }
    assert!(a.dnu_dtheta_meas.0 > 0.0);
    assert!(t1.dnu_dtheta > 0.0, "{}", t1.dnu_dtheta);
    assert!(t1.f3_rms_all < 0.03, "{}", t1.f3_rms_all);
    for m in &a.models[1..] {
        assert!(m.f3_rms_all <= t1.f3_rms_all + 0.01, "{:?}", m.model);
        match m.model {
            Model::CollisionalTemperature { chi } => {
                if let granstudy::theory::models::ChiLaw::Rational { b } = chi {
                    assert!(b < 0.005, "b = {b}");
                }
            }
            Model::CorrelationLength { .. } => {
                for p in &m.per_theta {
                    assert!((p.4 - p.1).abs() < 0.01, "{:?} θ = {}", m.model, p.0);
                }
            }
            Model::TableI => unreachable!(),
        }
    }
    let v = verdict(&a);
    assert!(v.contains("Table I"), "{v}");
}

/// Bulk points of a world where `truth` holds exactly: at each θ the dense root of `truth` (t
/// fixed), its own T/γ̇² and dissipation.
fn world(truth: Model, t: f64, thetas: &[f64]) -> Vec<BulkPoint> {
    let p = KineticParams::default().with_t(t);
    let mut pts = Vec::new();
    for &th in thetas {
        let Some(&nu) = truth
            .nu_of_theta(th, &p)
            .unwrap()
            .iter()
            .rev()
            .find(|&&n| n >= 0.5)
        else {
            continue;
        };
        let e = truth.effective(nu, &p).unwrap();
        for k in 0..2 {
            pts.push(BulkPoint {
                label: format!("θ={th} #{k}"),
                theta: th,
                nu,
                nu_err: 1e-3,
                t,
                diss: e.f3,
                diss_err: 1e-3 * e.f3,
                r: e.t_over_gdot2(),
                chi: None,
                train: false,
            });
        }
    }
    pts
}

#[test]
fn a_corrected_world_is_recovered_from_its_training_theta() {
    // In a world where a corrected model holds exactly, its constant is recovered from the
    // training θ alone (to the golden-section precision, 1e-6 relative), its predictions on the
    // test θ are the measured ν (to the root finder's precision) and the collapse is exact.
    for (truth, k) in [
        (
            Model::CollisionalTemperature {
                chi: ChiLaw::Rational { b: 0.03 },
            },
            0.03,
        ),
        (Model::CorrelationLength { c: 1.5 }, 1.5),
    ] {
        let thetas: Vec<f64> = (0..=32).map(|i| 14.0 + 0.5 * i as f64).collect();
        let pts = world(truth, 0.5, &thetas);
        let n_theta = pts.len() / 2;
        assert!(
            n_theta >= 4,
            "{truth:?}: only {n_theta} θ with a dense root"
        );
        for split in [Split::OddRanks, Split::EvenRanks] {
            check_recovered(
                truth,
                k,
                analyse_points_split(pts.clone(), 0.92, split).unwrap(),
            );
        }
        // The default split is the odd ranks.
        let a = analyse_points(pts.clone(), 0.92).unwrap();
        let b = analyse_points_split(pts, 0.92, Split::OddRanks).unwrap();
        assert_eq!(a.train_thetas, b.train_thetas);
    }
}

fn check_recovered(truth: Model, k: f64, a: granstudy::report::models::ModelsAnalysis) {
    {
        let m = a
            .models
            .iter()
            .find(|m| m.model.name() == truth.name())
            .unwrap();
        let got = match m.model {
            Model::CollisionalTemperature {
                chi: ChiLaw::Rational { b },
            } => b,
            Model::CorrelationLength { c } => c,
            _ => unreachable!(),
        };
        assert!(((got - k) / k).abs() < 1e-6, "{truth:?}: fitted {got}");
        assert!(m.f3_rms_test < 1e-6, "{}", m.f3_rms_test);
        for p in &m.per_theta {
            assert!(
                (p.4 - p.1).abs() < 1e-6,
                "{truth:?} θ = {}: {} vs {}",
                p.0,
                p.4,
                p.1
            );
        }
        // Table I does not collapse this world's dissipation.
        assert!(a.models[0].f3_rms_test > 0.05);
    }
}

#[test]
fn paper_grid_gets_the_models_section_and_no_flow_rule() {
    let study = synthetic_study(&SynthOptions::paper_like());
    let s = sections(&study, &study);
    assert!(s.iter().any(|s| s.title == "Corrected kinetic theories"));
    assert!(
        !s.iter().any(|s| s.title.contains("flow rule")),
        "paper grid: no flow-rule section"
    );
    let a = analyse(&study).unwrap();
    for m in &a.models[1..] {
        assert!(m.fit.contains("tested on θ = 21, 23°"), "{}", m.fit);
    }
}

/// Without a models analysis the section says why (probe of session 17: it vanished): one θ,
/// or runs at different restitutions (the constants are fitted at one e_p).
#[test]
fn a_study_without_the_models_analysis_says_why() {
    let one = synthetic_study(&SynthOptions {
        thetas: vec![22.0],
        ..SynthOptions::paper_like()
    });
    assert!(analyse(&one).is_none());
    let s = sections(&one, &one);
    let m = s
        .iter()
        .find(|s| s.title == "Corrected kinetic theories")
        .expect("the section, saying why");
    assert!(
        m.paragraphs[0].contains("at ≥ 2 θ; this study has them at 1"),
        "{:?}",
        m.paragraphs
    );
    let mut mixed = synthetic_study(&SynthOptions::paper_like());
    mixed.runs[0].restitution = 0.8;
    assert!(analyse(&mixed).is_none());
    let s = sections(&mixed, &mixed);
    let m = s
        .iter()
        .find(|s| s.title == "Corrected kinetic theories")
        .unwrap();
    assert!(
        m.paragraphs[0].contains("the runs have e_p = 0.8, 0.92"),
        "{:?}",
        m.paragraphs
    );
}

#[test]
fn the_swapped_split_trains_on_the_other_theta() {
    let thetas: Vec<f64> = (0..=32).map(|i| 14.0 + 0.5 * i as f64).collect();
    let pts = world(Model::CorrelationLength { c: 1.5 }, 0.5, &thetas);
    let a = analyse_points_split(pts.clone(), 0.92, Split::OddRanks).unwrap();
    let b = analyse_points_split(pts, 0.92, Split::EvenRanks).unwrap();
    let mut all: Vec<f64> = a.points.iter().map(|p| p.theta).collect();
    all.dedup();
    assert!(all.len() >= 4, "{all:?}");
    let odd: Vec<f64> = all.iter().copied().step_by(2).collect();
    let even: Vec<f64> = all.iter().copied().skip(1).step_by(2).collect();
    assert_eq!(a.train_thetas, odd);
    assert_eq!(a.test_thetas, even);
    assert_eq!(b.train_thetas, even);
    assert_eq!(b.test_thetas, odd);
    assert!(b.points.iter().all(|p| p.train == even.contains(&p.theta)));
}

#[test]
fn dissipation_deficit_scaling_recovers_the_law_of_its_world() {
    // In a world where the correlation-length law holds (bulk: R = R_KT ℓ, measured
    // dissipation f3/ℓ), ℓ_m = ℓ = (c/√2) G^{1/3} √(R_KT/R) exactly, so the ln–ln slope against
    // the law's argument is 1 and the G exponent of ℓ_m/√(R_KT/R) = ℓ^{3/2} is 1/3; both fits
    // are exact up to rounding (1e-9 absolute; the ln values are O(1) and there are ~30 points).
    let thetas: Vec<f64> = (0..=32).map(|i| 14.0 + 0.5 * i as f64).collect();
    let pts = world(Model::CorrelationLength { c: 1.5 }, 0.5, &thetas);
    let s = ell_scaling(&pts, 0.92).unwrap();
    assert!(s.n >= 6, "{s:?}");
    assert!((s.p.0 - 1.0).abs() < 1e-9, "{s:?}");
    assert!((s.g_exp.0 - 1.0 / 3.0).abs() < 1e-9, "{s:?}");
    // A Table I world has no deficit: ℓ_m = 1 everywhere, no run is used.
    let pts = world(Model::TableI, 0.5, &thetas);
    assert!(ell_scaling(&pts, 0.92).is_none());
}

#[test]
fn the_chi_law_is_checked_against_the_measured_chi() {
    // A world where the collisional temperature holds with b = 0.03: b is recovered from the
    // dissipation (1e-6 relative, above), so a measured χ equal to the law's at each ν gives
    // z ≈ 0 (to 1e-6/err); χ measured 10 % above the law gives z = 0.1 χ_law/err and
    // RMS ln(ratio) = ln 1.1 = 0.0953 (printed to 4 decimals).
    let truth = Model::CollisionalTemperature {
        chi: ChiLaw::Rational { b: 0.03 },
    };
    let thetas: Vec<f64> = (0..=32).map(|i| 14.0 + 0.5 * i as f64).collect();
    let law = ChiLaw::Rational { b: 0.03 };
    for factor in [1.0, 1.1] {
        let mut pts = world(truth, 0.5, &thetas);
        for p in &mut pts {
            let g0 = granstudy::theory::kinetic::g0(p.nu, 0.92).unwrap();
            p.chi = Some((factor * law.chi(p.nu, g0), 0.01));
        }
        let a = analyse_points(pts.clone(), 0.92).unwrap();
        let (para, head, rows) = chi_check(&a).expect("χ measured and b fitted");
        assert_eq!(head.len(), rows[0].len());
        assert_eq!(rows.len(), pts.len());
        for (r, p) in rows.iter().zip(&pts) {
            let g0 = granstudy::theory::kinetic::g0(p.nu, 0.92).unwrap();
            let want = (factor - 1.0) * law.chi(p.nu, g0) / 0.01;
            let z: f64 = r[4].parse().unwrap();
            assert!((z - want).abs() < 0.051, "z {z} vs {want:.2} ({para})");
        }
        if factor > 1.0 {
            assert!(para.contains("RMS ln(χ_meas/χ_law) = 0.0953"), "{para}");
        }
        // Without a measured χ there is no table.
        let bare: Vec<BulkPoint> = pts
            .into_iter()
            .map(|p| BulkPoint { chi: None, ..p })
            .collect();
        assert!(chi_check(&analyse_points(bare, 0.92).unwrap()).is_none());
    }
}
