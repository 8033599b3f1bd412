//! The "Speed against error" section of the report on synthetic convergence studies whose
//! answers are known (src/report/synthetic.rs: `convergence_study`): the section, its figures
//! (SVG + PNG), its statements and summary.json's numbers (no NaN: null).
use granstudy::report::synthetic::{convergence_study, synthetic_study, NumSettings, SynthOptions};
use granstudy::report::write_report;

fn read(p: &std::path::Path) -> String {
    std::fs::read_to_string(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

#[test]
fn report_states_limit_order_and_front() {
    // Bulk quantities ∝ 1 + 1 % √(2e5/k_n) + 2 % (dt/1e-4)², 1σ errors 0.05 %.
    let st = convergence_study(
        &|s: &NumSettings| 0.01 * (2e5 / s.kn).sqrt() + 0.02 * (s.dt / 1e-4).powi(2),
        5e-4,
    );
    let out = std::env::var("GRANSTUDY_CONV_OUT").ok();
    let tmp = tempfile::tempdir().unwrap();
    let dir = out
        .as_deref()
        .map_or(tmp.path().to_path_buf(), |p| p.into());
    write_report(&st, &dir).unwrap();
    let md = read(&dir.join("report.md"));
    assert!(md.contains("## Speed against error"), "{md}");
    assert!(md.contains("Measured hard-sphere limit"), "{md}");
    assert!(md.contains("order of convergence in dt"), "{md}");
    for f in ["conv_cost_error_steps", "conv_cost_error_cpu"] {
        assert!(md.contains(&format!("figures/{f}.png")), "{f}");
        for ext in ["svg", "png"] {
            let p = dir.join("figures").join(format!("{f}.{ext}"));
            assert!(
                std::fs::metadata(&p)
                    .map(|m| m.len() > 1000)
                    .unwrap_or(false),
                "{}",
                p.display()
            );
        }
    }
    // The regime column: the synthetic runs are steady (flat series, no drift), so every run is
    // "steady" in both the regime and the steady column (no watchdog record: restarts "n/a").
    assert!(
        md.contains("| yes | no | n/a | n/a | 160.0 | steady |"),
        "{md}"
    );
    let html = read(&dir.join("report.html"));
    assert!(html.contains("<h2>Speed against error</h2>"));
    let js: serde_json::Value = serde_json::from_str(&read(&dir.join("summary.json"))).unwrap();
    let fams = js["convergence"]["families"].as_array().unwrap();
    assert_eq!(fams.len(), 5);
    let dt = fams.iter().find(|f| f["axis"] == "run.dt").unwrap();
    for o in dt["dt_order"].as_array().unwrap() {
        let p = o["order"].as_f64().unwrap();
        assert!((p - 2.0).abs() < 0.05, "{o}");
    }
    let kn = fams.iter().find(|f| f["axis"] == "model.kn").unwrap();
    // kn term: against 2e6, k_n = 6e5 differs by 1 %·(0.577 − 0.316) = 0.26 % plus the dt term
    // 2 %·(1/3 − 1/10) = 0.47 %: 0.73 % ≫ 2·0.05 %·√2, so no cheaper stiffness is inside the noise.
    assert_eq!(kn["recommended_value"].as_f64(), Some(2e6), "{kn}");
    assert!(js["runs"][0]["regime"]["regime"] == "steady");
}

#[test]
fn paper_like_study_has_no_convergence_section() {
    let tmp = tempfile::tempdir().unwrap();
    write_report(&synthetic_study(&SynthOptions::paper_like()), tmp.path()).unwrap();
    let md = read(&tmp.path().join("report.md"));
    assert!(!md.contains("Speed against error"));
    let js: serde_json::Value =
        serde_json::from_str(&read(&tmp.path().join("summary.json"))).unwrap();
    assert!(js["convergence"].is_null());
}
