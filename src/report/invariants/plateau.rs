//! Plateaus: a bulk quantity equal between runs at one θ (different H or BC), and flat across
//! the bulk of each run (the density plateau; T/γ̇², the Bagnold temperature scaling).
use super::*;

/// The settings a run shares with the runs it is compared with: every named grid coordinate but
/// θ, H, BC, the replica number and the coordinates that θ, H and BC determine (hidden from the
/// labels: the paper study's `run.average_max` per H). Runs that differ in k_n or L (a
/// convergence sweep) at one H and BC say nothing about the independence of H and BC, and a pair
/// differing in H and in a swept k_n at once would mix the two; a k_n set per H is part of "H".
fn settings_key(v: &RunView) -> String {
    v.setting_coords()
        .map(|(p, x)| format!("{p}={x};"))
        .collect()
}

/// At each θ and setting of the other grid coordinates, compare a bulk quantity between every
/// pair of runs that differ in H or BC (the paper's claim: the plateau does not depend on them).
pub(super) fn check_pairs(
    name: &str,
    runs: &[RunView],
    get: impl Fn(&RunView) -> Option<(f64, f64)>,
    relative: bool,
    tol: f64,
    what: &str,
    excl: &str,
) -> Invariant {
    // (θ, other settings) → (run, value, error).
    type Groups<'a> = BTreeMap<(i64, String), Vec<(RunView<'a>, f64, f64)>>;
    let mut groups: Groups = BTreeMap::new();
    for v in runs {
        if let Some((x, e)) = get(v) {
            groups
                .entry((theta_key(v.run.theta_deg), settings_key(v)))
                .or_default()
                .push((*v, x, e));
        }
    }
    let mut worst: Option<(f64, f64, f64, String)> = None; // (dev, unc, thr, text)
    let mut all_ok = true;
    let mut lines = Vec::new();
    let mut trows: Vec<CheckRow> = Vec::new();
    for grp in groups.values() {
        for i in 0..grp.len() {
            for j in i + 1..grp.len() {
                let (a, b) = (&grp[i], &grp[j]);
                if (a.0.run.depth, &a.0.run.bc) == (b.0.run.depth, &b.0.run.bc) {
                    continue;
                }
                let scale = if relative {
                    0.5 * (a.1 + b.1).abs()
                } else {
                    1.0
                };
                let dev = (a.1 - b.1).abs() / scale;
                let unc = (a.2 * a.2 + b.2 * b.2).sqrt() / scale;
                let thr = tol.max(2.0 * unc);
                let ok = dev <= thr;
                all_ok &= ok;
                let t = format!(
                    "{} vs {}: {} {} vs {} (|Δ|{} = {} ± {}, allowed {}){}",
                    a.0.label(),
                    b.0.label(),
                    what,
                    g(a.1),
                    g(b.1),
                    if relative { "/mean" } else { "" },
                    g(dev),
                    g(unc),
                    g(thr),
                    if ok { "" } else { " FAILS" }
                );
                trows.push(pair_row(&a.0, &b.0, dev, unc, le(thr), ok));
                lines.push(t.clone());
                if worst.as_ref().is_none_or(|w| dev / thr > w.0 / w.2) {
                    worst = Some((dev, unc, thr, t));
                }
            }
        }
    }
    let out = match worst {
        None => na(
            name,
            tol,
            format!(
                "needs ≥ 2 usable runs at the same θ and other settings that differ in H or BC; this study has none.{excl}"
            ),
        ),
        Some((dev, unc, thr, _)) => inv(
            name,
            dev,
            unc,
            thr,
            all_ok,
            format!("{} (allowed: max({}, 2σ)).{excl}", lines.join("; "), g(tol)),
        ),
    };
    with_rows(out, trows)
}

/// Per run: the change of a profile quantity across the bulk from a straight-line fit in y.
pub(super) fn check_flat(
    name: &str,
    runs: &[RunView],
    col: &str,
    relative: bool,
    tol: f64,
    what: &str,
) -> Invariant {
    let mut worst: Option<(f64, f64, f64)> = None;
    let mut all_ok = true;
    let mut lines = Vec::new();
    let mut trows: Vec<CheckRow> = Vec::new();
    let mut skipped = Vec::new();
    for v in runs {
        let rows = v.bulk_rows();
        let (Some(y), Some((val, err))) = (v.pick("y", &rows), derived(v, col, &rows)) else {
            skipped.push(format!("{}: no `{col}` column", v.name()));
            continue;
        };
        let Some(f) = stats::line_fit(&y, &val, err.as_deref()) else {
            skipped.push(format!("{}: fewer than 2 bulk bins", v.name()));
            continue;
        };
        let ymin = y.iter().copied().fold(f64::INFINITY, f64::min);
        let ymax = y.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        let width = ymax - ymin;
        let scale = if relative {
            stats::mean(&val).unwrap_or(f64::NAN).abs()
        } else {
            1.0
        };
        let dev = (f.b * width / scale).abs();
        let unc = f.sb * width / scale;
        let thr = tol.max(2.0 * unc);
        let ok = dev <= thr;
        all_ok &= ok;
        trows.push(row(v, dev, unc, le(thr), Some(ok)));
        lines.push(format!(
            "{}: change of {what} across the bulk (y = {}–{}) {} ± {}{} (allowed {}){}",
            v.label(),
            g(ymin),
            g(ymax),
            g(dev),
            g(unc),
            if relative { " relative" } else { "" },
            g(thr),
            if ok { "" } else { " FAILS" }
        ));
        if worst.is_none_or(|w| dev / thr > w.0 / w.2) {
            worst = Some((dev, unc, thr));
        }
    }
    let out = match worst {
        None => na(
            name,
            tol,
            format!("no usable run with a bulk profile. {}", skipped.join("; ")),
        ),
        Some((dev, unc, thr)) => inv(
            name,
            dev,
            unc,
            thr,
            all_ok && dev.is_finite(),
            format!(
                "straight-line fit in y over the bulk bins. {}",
                lines.join("; ")
            ),
        ),
    };
    with_rows(out, trows)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::report::synthetic::{synthetic_study, SynthOptions};

    fn with(mut r: crate::report::RunResult, depth: f64, kn: &str) -> crate::report::RunResult {
        r.depth = depth;
        r.coords.push(("model.kn".into(), kn.into()));
        r
    }

    /// Run k gets key "k", which [`nu_of`] reads.
    fn keyed(runs: &mut [crate::report::RunResult]) {
        for (k, r) in runs.iter_mut().enumerate() {
            r.key = k.to_string();
        }
    }

    fn nu_of(values: &[f64]) -> impl Fn(&RunView) -> Option<(f64, f64)> + '_ {
        // The k-th run's bulk ν is values[k] (runs are told apart by their key).
        move |v: &RunView| {
            let k: usize = v.run.key.parse().ok()?;
            Some((values[k], 0.0005))
        }
    }

    /// A k_n sweep at one H and BC (the convergence study) compares nothing: the claim is about
    /// H and BC. Runs at two H and the same k_n are compared; a pair that differs in H and in k_n
    /// is not.
    #[test]
    fn only_runs_differing_in_h_or_bc_at_equal_other_settings_are_compared() {
        let base = synthetic_study(&SynthOptions::default()).runs[0].clone();
        let mut runs = vec![
            with(base.clone(), 50.0, "20000"),
            with(base.clone(), 50.0, "200000"),
        ];
        keyed(&mut runs);
        let views: Vec<RunView> = runs.iter().map(RunView::new).collect();
        let values = [0.74, 0.75];
        let sweep = check_pairs("p", &views, nu_of(&values), false, 0.005, "bulk ν", "");
        assert!(sweep.value.is_nan(), "not evaluated: {}", sweep.detail);
        assert!(
            sweep.detail.contains("differ in H or BC"),
            "{}",
            sweep.detail
        );

        runs.push(with(base.clone(), 100.0, "200000"));
        runs.push(with(base, 100.0, "60000"));
        keyed(&mut runs);
        let views: Vec<RunView> = runs.iter().map(RunView::new).collect();
        let values = [0.74, 0.75, 0.752, 0.70];
        let inv = check_pairs("p", &views, nu_of(&values), false, 0.005, "bulk ν", "");
        // Only runs 1 and 2 (k_n = 2e5, H = 50 and 100) are compared: |Δν| = 0.002.
        assert!(
            (inv.value - 0.002).abs() < 1e-12,
            "{} {}",
            inv.value,
            inv.detail
        );
        assert!(inv.pass, "{}", inv.detail);
    }

    /// A coordinate set per H (the paper study's `run.average_max` for H = 100) does not keep the
    /// two depths apart: it is hidden from the labels and part of "H".
    #[test]
    fn a_coordinate_set_per_depth_does_not_split_the_comparison() {
        let base = synthetic_study(&SynthOptions::default()).runs[0].clone();
        let mut runs = vec![base.clone(), base];
        runs[1].depth = 100.0;
        runs[0]
            .coords
            .push(("run.average_max".into(), "10000".into()));
        runs[1]
            .coords
            .push(("run.average_max".into(), "1000".into()));
        keyed(&mut runs);
        crate::report::labels::mark_label_coords(&mut runs);
        assert_eq!(runs[0].label_hidden, vec!["run.average_max".to_string()]);
        let views: Vec<RunView> = runs.iter().map(RunView::new).collect();
        let values = [0.745, 0.748];
        let inv = check_pairs("p", &views, nu_of(&values), false, 0.005, "bulk ν", "");
        assert!(
            (inv.value - 0.003).abs() < 1e-12,
            "{} {}",
            inv.value,
            inv.detail
        );
    }
}
