//! Evaluate the corrected kinetic theories (report section `models`) on a committed report's
//! summary.json, without the cache: `cargo run --release --example models_on_summary --
//! reports/paper/summary.json`. Uses the runs the report did not exclude, their bulk ν, T̃/T,
//! S γ̇/T^{3/2} and T/γ̇², and prints the section as Markdown (committed as reports/paper/models.md),
//! then two checks the section does not carry: the same evaluation with the train/test roles of
//! the θ swapped, and how the measured dissipation deficit scales (the correlation-length law).
use granstudy::report::models::{
    analyse_points_split, ell_scaling, section, BulkPoint, ModelsAnalysis, Split,
};

fn main() {
    let path = std::env::args()
        .nth(1)
        .unwrap_or_else(|| "reports/paper/summary.json".into());
    let text = std::fs::read_to_string(&path).expect("read summary.json");
    let v: serde_json::Value = serde_json::from_str(&text).expect("parse summary.json");
    let mut pts = Vec::new();
    let mut e_p = 0.92;
    for r in v["runs"].as_array().expect("runs") {
        if !r["excluded"].is_null() {
            continue;
        }
        let b = &r["bulk"];
        let val = |k: &str| b[k]["value"].as_f64().unwrap_or(f64::NAN);
        let err = |k: &str| b[k]["err"].as_f64().unwrap_or(f64::NAN);
        e_p = r["restitution"].as_f64().unwrap_or(0.92);
        pts.push(BulkPoint {
            label: format!("θ={} H={} {}", r["theta_deg"], r["H"], r["bc"]),
            theta: r["theta_deg"].as_f64().unwrap(),
            nu: val("nu"),
            nu_err: err("nu"),
            t: val("T_rot_over_T"),
            diss: val("Sgdot_over_T32"),
            diss_err: err("Sgdot_over_T32"),
            r: val("T_over_gdot2"),
            chi: Some((val("chi"), err("chi"))).filter(|c| c.0.is_finite()),
            train: false,
        });
    }
    let a = analyse_points_split(pts.clone(), e_p, Split::OddRanks).expect("runs at ≥ 2 θ");
    // Markdown, the report section's layout (the figure needs the cached profiles).
    println!("## Corrected kinetic theories\n");
    println!(
        "Generated from `{path}` by `cargo run --release --example models_on_summary -- {path}` (the report section `models` on the runs' bulk values; its figure needs the cached profiles).\n"
    );
    print_section(&a);
    if let Some(b) = analyse_points_split(pts.clone(), e_p, Split::EvenRanks) {
        println!("\n### Cross-check: train and test θ swapped\n");
        print_section(&b);
    }
    if let Some(s) = ell_scaling(&pts, e_p) {
        println!("\n### Scaling of the measured dissipation deficit\n");
        println!(
            "ℓ_m = f3/(S γ̇/T^{{3/2}}) over the {} runs with ℓ_m > 1 (unweighted ln–ln line fits, 1σ): slope of ln ℓ_m against ln(G^{{1/3}} σγ̇/T^{{1/2}} √(f2/f3)/√2) = {:.3} ± {:.3} (the correlation-length law: 1); G exponent of ℓ_m/(σγ̇/T^{{1/2}} √(f2/f3)) = {:.3} ± {:.3} (the sphere form: 1/3).",
            s.n, s.p.0, s.p.1, s.g_exp.0, s.g_exp.1
        );
    }
}

fn print_section(a: &ModelsAnalysis) {
    let (paras, head, rows) = section(a);
    for p in &paras {
        println!("{p}\n");
    }
    let cell = |c: &String| c.replace('|', "\\|");
    let row = |r: &[String]| r.iter().map(cell).collect::<Vec<_>>().join(" | ");
    println!("| {} |", row(&head));
    println!("|{}", "---|".repeat(head.len()));
    for r in rows {
        println!("| {} |", row(&r));
    }
}
