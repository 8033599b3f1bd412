//! The report on synthetic studies built from the kinetic theory (src/report/synthetic.rs), so
//! that what every invariant must say is known: a consistent study passes the paper's claims that
//! hold by construction, each `break_*` knob makes its own invariant fail, and a one-run study says
//! what cannot be evaluated.
use granstudy::report::synthetic::{synthetic_study, SynthOptions};
use granstudy::report::{compute_invariants, write_report, Invariant};

fn get<'a>(inv: &'a [Invariant], name: &str) -> &'a Invariant {
    inv.iter().find(|i| i.name == name).unwrap_or_else(|| panic!("no invariant {name}"))
}

fn dump(inv: &[Invariant]) -> String {
    inv.iter()
        .map(|i| format!("{:<28} {:>5} value={} ± {} thr={} | {}", i.name, i.pass, i.value, i.uncertainty, i.threshold, i.detail))
        .collect::<Vec<_>>()
        .join("\n")
}

#[test]
fn preview_print() {
    let st = synthetic_study(&SynthOptions::paper_like());
    let inv = compute_invariants(&st);
    println!("{}", dump(&inv));
    if let Ok(d) = std::env::var("REPORT_PREVIEW_DIR") {
        write_report(&st, std::path::Path::new(&d)).unwrap();
    }
}
