//! The paper's central mismatch: dν/dθ of the simulation against the kinetic-theory relation
//! tan θ = √(f2 f3)/f1, the prediction of tan θ itself, and the fitted T̃/T against the paper's
//! factors.
use super::*;

pub(super) fn check_dnu_dtheta_sim(runs: &[RunView], excl: &str, an: &mut Analysis) -> Invariant {
    let name = "dnu_dtheta_simulation";
    let (mut x, mut y, mut s) = (Vec::new(), Vec::new(), Vec::new());
    for v in runs {
        if let Some((n, e)) = bulk_of(v, "nu") {
            x.push(v.run.theta_deg);
            y.push(n);
            s.push(e);
        }
    }
    let mut distinct: Vec<i64> = x.iter().map(|t| theta_key(*t)).collect();
    distinct.sort();
    distinct.dedup();
    if distinct.len() < 2 {
        return na(
            name,
            0.0,
            format!(
                "needs usable runs at ≥ 2 different θ (have {}).{excl}",
                distinct.len()
            ),
        );
    }
    let sig = s
        .iter()
        .all(|e| e.is_finite() && *e > 0.0)
        .then_some(&s[..]);
    let Some(f) = stats::line_fit(&x, &y, sig) else {
        return na(name, 0.0, "fit of bulk ν against θ is degenerate");
    };
    an.nu_theta = Some(f);
    inv(
        name,
        f.b,
        f.sb,
        0.0,
        f.b + 2.0 * f.sb < 0.0,
        format!(
            "linear fit of bulk ν against θ over {} runs: dν/dθ = {} ± {} per degree ({}{}); the paper: ν falls as θ rises (negative at 2σ).{excl}",
            f.n,
            g(f.b),
            g(f.sb),
            f.chi2_text(),
            f.scale_note()
        ),
    )
}

/// dν/dθ along tan θ = √(f2 f3)/f1 at the measured bulk density: (π/180) sec²θ / (d tanθ_KT/dν).
pub(super) fn kt_slope(theta: f64, nu: f64, p: &KineticParams) -> Option<f64> {
    let h = 1e-5;
    let a = kinetic::tan_theta(nu - h, p).ok()?;
    let b = kinetic::tan_theta(nu + h, p).ok()?;
    let d = (b - a) / (2.0 * h);
    let c = theta.to_radians().cos();
    let s = std::f64::consts::PI / 180.0 / (c * c) / d;
    s.is_finite().then_some(s)
}

pub(super) fn check_dnu_dtheta_theory(
    runs: &[RunView],
    tp: &TheoryParams,
    an: &Analysis,
) -> Invariant {
    let name = "dnu_dtheta_theory";
    let Some(p) = &tp.common else {
        return na(
            name,
            0.0,
            format!(
                "the slope is taken at one mean bulk state, and the runs differ in {}",
                tp.describe()
            ),
        );
    };
    let nus: Vec<(f64, f64, f64)> = runs
        .iter()
        .filter_map(|v| bulk_of(v, "nu").map(|(n, e)| (v.run.theta_deg, n, e)))
        .collect();
    if nus.is_empty() {
        return na(name, 0.0, "no usable run with a bulk density");
    }
    let th = stats::mean(&nus.iter().map(|x| x.0).collect::<Vec<_>>()).unwrap_or(f64::NAN);
    // The runs' centroid (θ, ν, t each a plain mean over the runs), the state at which the
    // models section takes its local slope too: one theory slope in the whole report.
    let (nu, nu_e) = stats::centroid(&nus.iter().map(|x| (x.1, x.2)).collect::<Vec<_>>())
        .unwrap_or((f64::NAN, f64::NAN));
    let s1 = kt_slope(th, nu, p);
    let (tm, tm_e) = an.t_measured.unwrap_or((f64::NAN, f64::NAN));
    let sm = kt_slope(th, nu, &p.with_t(tm));
    let (val, t_used, t_err) = match (sm, s1) {
        (Some(s), _) => (s, tm, tm_e),
        (None, Some(s)) => (s, 1.0, 0.0),
        _ => {
            return na(
                name,
                0.0,
                format!("kinetic theory undefined at ν = {} (t = {})", g(nu), g(tm)),
            )
        }
    };
    // Uncertainty: spread of the slope over ν ± σ_ν and t ± σ_t.
    let mut spread: f64 = 0.0;
    for (dn, dt) in [(nu_e, 0.0), (-nu_e, 0.0), (0.0, t_err), (0.0, -t_err)] {
        if let Some(s) = kt_slope(th, nu + dn, &p.with_t(t_used + dt)) {
            spread = spread.max((s - val).abs());
        }
    }
    inv(
        name,
        val,
        spread,
        0.0,
        val - 2.0 * spread > 0.0,
        format!(
            "dν/dθ of the kinetic-theory relation tan θ = √(f2 f3)/f1 at the runs' centroid (plain means over the runs) ν = {} ± {}, θ = {}°: {} per degree at t = {} ({}), {} at t = 1; the paper: theory gives ν rising with θ (positive)",
            g(nu),
            g(nu_e),
            g(th),
            g(val),
            g(t_used),
            if sm.is_some() {
                "the runs' mean bulk T̃/T"
            } else {
                "the theory is undefined at the measured T̃/T: t = 1 instead"
            },
            s1.map_or("n/a".into(), g)
        ),
    )
}

/// Does tan θ = √(f2 f3)/f1 predict the measured bulk state? Compared in tan θ (well
/// conditioned: near ν_c the curve is flat, so ν(θ) itself jumps between "a root" and "no root"
/// under a 0.1 % change of t): relative deviation of √(f2f3)/f1 at the measured bulk ν and T̃/T from
/// tan θ, with the uncertainty propagated from ν and t. The ν(θ) branches are listed beside it.
pub(super) fn check_tan_prediction(
    runs: &[RunView],
    tp: &TheoryParams,
    set: &ReportSettings,
    an: &mut Analysis,
) -> Invariant {
    let name = "tan_theta_prediction";
    let mut by_theta: BTreeMap<i64, Vec<BulkState>> = BTreeMap::new();
    let mut worst: Option<(f64, f64, f64)> = None;
    let mut lines = Vec::new();
    let mut trows: Vec<CheckRow> = Vec::new();
    let mut all_ok = true;
    let tol = set.stress_ratio_tol;
    for v in runs {
        let Some((nu, nue)) = bulk_of(v, "nu") else {
            continue;
        };
        let tb = bulk_of(v, "T_rot_over_T");
        let p = &tp.for_run(v.run);
        by_theta
            .entry(theta_key(v.run.theta_deg))
            .or_default()
            .push((v.run.theta_deg, nu, nue, tb.map(|x| x.0), p.e_p));
        let (t, te) = tb.unwrap_or((1.0, 0.0));
        let tan = v.run.theta_deg.to_radians().tan();
        let pt = p.with_t(t);
        let (Ok(kt), Ok(kt1)) = (kinetic::tan_theta(nu, &pt), kinetic::tan_theta(nu, p)) else {
            trows.push(row(
                v,
                f64::NAN,
                f64::NAN,
                "theory undefined at this ν".into(),
                Some(false),
            ));
            lines.push(format!("{}: theory undefined at ν = {}", v.label(), g(nu)));
            all_ok = false;
            continue;
        };
        let dev = kt / tan - 1.0;
        let mut var = 0.0;
        if let (Ok(a), Ok(b)) = (
            kinetic::tan_theta(nu + nue, &pt),
            kinetic::tan_theta(nu - nue, &pt),
        ) {
            var += (0.5 * (a - b) / tan).powi(2);
        }
        if let (Ok(a), Ok(b)) = (
            kinetic::tan_theta(nu, &p.with_t(t + te)),
            kinetic::tan_theta(nu, &p.with_t((t - te).max(0.0))),
        ) {
            var += (0.5 * (a - b) / tan).powi(2);
        }
        let unc = var.sqrt();
        let thr = tol.max(2.0 * unc);
        let ok = dev.abs() <= thr;
        all_ok &= ok;
        trows.push(row(
            v,
            dev,
            unc,
            format!("|√(f2f3)/f1 / tan θ − 1| {}", le(thr)),
            Some(ok),
        ));
        lines.push(format!(
            "{}: tan θ = {}, √(f2f3)/f1 = {} at ν = {}, t = {} ({}{}); at t = 1: {}",
            v.label(),
            g(tan),
            g(kt),
            g(nu),
            g(t),
            g(dev),
            if ok { "" } else { " FAILS" },
            g(kt1)
        ));
        if worst.is_none_or(|w| dev.abs() / thr > w.0.abs() / w.2) {
            worst = Some((dev, unc, thr));
        }
    }
    let mut br = Vec::new();
    for grp in by_theta.values() {
        let th = grp[0].0;
        let p = &KineticParams {
            e_p: grp[0].4,
            ..KineticParams::default()
        };
        let tm = stats::mean(&grp.iter().filter_map(|x| x.3).collect::<Vec<_>>());
        for t in std::iter::once(1.0).chain(tm) {
            let roots = kinetic::nu_of_theta(th, &p.with_t(t)).unwrap_or_default();
            br.push(format!(
                "θ = {}°, t = {}: ν = {}",
                fmt_num(th),
                g(t),
                if roots.is_empty() {
                    "no solution".to_string()
                } else {
                    roots.iter().map(|r| g(*r)).collect::<Vec<_>>().join(", ")
                }
            ));
            an.branches.push((th, t, roots));
        }
    }
    let out = match worst {
        None => na(name, tol, "no usable run with a bulk density"),
        Some((d, u, t)) => inv(
            name,
            d,
            u,
            t,
            all_ok,
            format!(
                "relative deviation of √(f2 f3)/f1 (measured bulk ν and T̃/T) from tan θ, allowed max({}, 2σ): {}. Branches of ν(θ): {}",
                g(tol),
                lines.join("; "),
                br.join("; ")
            ),
        ),
    };
    with_rows(out, trows)
}

/// Fitted T̃/T per θ beside the paper's factors 0.456, 0.513, 0.571, 0.696 (θ = 20–23°).
pub(super) fn check_trot(runs: &[RunView], an: &mut Analysis) -> Vec<Invariant> {
    let mut by_theta: BTreeMap<i64, Vec<(f64, f64)>> = BTreeMap::new();
    let mut theta_of: BTreeMap<i64, f64> = BTreeMap::new();
    for v in runs {
        let rows = v.bulk_rows();
        // Least squares T̃ ≈ f T over the bulk (the paper's "best fit" scale factor).
        let fit = match (v.pick("T_rot", &rows), v.pick("T", &rows)) {
            (Some(tr), Some(t)) => {
                let num: f64 = tr
                    .iter()
                    .zip(&t)
                    .filter(|(a, b)| a.is_finite() && b.is_finite())
                    .map(|(a, b)| a * b)
                    .sum();
                let den: f64 = t
                    .iter()
                    .zip(&tr)
                    .filter(|(a, b)| a.is_finite() && b.is_finite())
                    .map(|(b, _)| b * b)
                    .sum();
                (den > 0.0).then(|| num / den)
            }
            _ => None,
        };
        let b = bulk_of(v, "T_rot_over_T");
        let f = fit.or(b.map(|x| x.0));
        if let Some(f) = f {
            let e = b.map_or(f64::NAN, |x| x.1);
            an.run_trot_factor.insert(v.run.key.clone(), (f, e));
            let k = theta_key(v.run.theta_deg);
            by_theta.entry(k).or_default().push((f, e));
            theta_of.insert(k, v.run.theta_deg);
        }
    }
    let mut out = Vec::new();
    let mut trot_rows = Vec::new();
    for (k, fs) in &by_theta {
        let th = theta_of[k];
        let m = stats::mean(&fs.iter().map(|x| x.0).collect::<Vec<_>>()).unwrap_or(f64::NAN);
        let e = {
            let es: Vec<f64> = fs.iter().map(|x| x.1).collect();
            (es.iter().map(|x| x * x).sum::<f64>()).sqrt() / es.len() as f64
        };
        let paper = paper_factor(th);
        an.trot_by_theta.push((th, m, e, paper));
        trot_rows.push(CheckRow {
            run: format!("θ={}° ({} runs)", fmt_num(th), fs.len()),
            value: m,
            error: e,
            allowed: paper.map_or("no paper factor".into(), |pf| {
                format!("{} ± {}", g(pf), g(0.05f64.max(2.0 * e)))
            }),
            pass: paper.map(|pf| (m - pf).abs() <= 0.05f64.max(2.0 * e)),
            order: (th, 0.0, String::new()),
        });
        let name = format!("T_rot_over_T_theta_{}", fmt_num(th));
        let tol: f64 = 0.05;
        match paper {
            None => out.push(inv(
                &name,
                m,
                e,
                f64::NAN,
                false,
                format!("not evaluated: no paper factor at θ = {}° (the paper gives 20–23°); fitted bulk T̃/T = {} ± {}", fmt_num(th), g(m), g(e)),
            )),
            Some(pf) => {
                let thr = tol.max(2.0 * e);
                out.push(inv(
                    &name,
                    m,
                    e,
                    pf,
                    (m - pf).abs() <= thr,
                    format!(
                        "fitted bulk T̃/T (least squares T̃ ≈ f T over the bulk, mean over {} runs) = {} ± {} against the paper's factor {} at θ = {}° (|Δ| = {}, allowed max(0.05, 2σ) = {}); kinetic theory with β = 1 predicts 1",
                        fs.len(),
                        g(m),
                        g(e),
                        g(pf),
                        fmt_num(th),
                        g((m - pf).abs()),
                        g(thr)
                    ),
                ))
            }
        }
    }
    for (i, r) in out.iter_mut().zip(trot_rows) {
        i.rows = vec![r];
    }
    if out.is_empty() {
        out.push(na(
            "T_rot_over_T",
            f64::NAN,
            "no usable run with T and T_rot profiles",
        ));
    }
    out
}
