//! The paper's claims as checks over a study's profiles. Each check yields an
//! [`Invariant`] with the measured value, its 1σ uncertainty, the threshold and a verdict. A check
//! that the data cannot decide (too few runs, a missing column) is reported with `pass = false`
//! and a detail that says why; values that do not exist are NaN here and `null` in summary.json.
//!
//! Conventions: "consistent within errors" checks (equalities) pass when |deviation| ≤
//! max(threshold, 2σ) — 2σ so that a true equality fails ~5 % of the time, not 32 %; "bound" checks
//! (∂_y q ≪ Sγ̇, the sign of a slope) pass only when the bound holds at 2σ, so noise never passes them.
//! Runs that crystallised, never became steady or have no bulk are named and kept out of the fits.
use super::data::{fmt_num, g, RunView};
use super::regime::Regime;
use super::stats::{self, LineFit};
use super::{Invariant, ReportSettings, StudyResults};
use crate::theory::kinetic::{self, KineticParams, PAPER_TROT_FACTORS};
use std::collections::BTreeMap;

/// Velocity-profile fit u(y) = u0 + A[(Hs)^{3/2} − (Hs − y)^{3/2}] (Bagnold, Silbert et al. 2001).
#[derive(Debug, Clone, PartialEq)]
pub struct BagnoldFit {
    pub u0: f64,
    pub a: f64,
    pub surface: f64,
    pub y_lo: f64,
    pub y_hi: f64,
    /// RMS residual over the fitted range divided by the velocity range there.
    pub rel_rms: f64,
}

impl BagnoldFit {
    pub fn eval(&self, y: f64) -> f64 {
        self.u0 + self.a * bagnold_basis(y, self.surface)
    }
}

fn bagnold_basis(y: f64, hs: f64) -> f64 {
    hs.powf(1.5) - (hs - y).max(0.0).powf(1.5)
}

/// Everything the figures and text need beyond the invariants themselves.
#[derive(Debug, Clone, Default)]
pub struct Analysis {
    pub invariants: Vec<Invariant>,
    /// Runs kept out of the fits: (name, reason).
    pub excluded: Vec<(String, String)>,
    /// Fitted T̃/T factor per run key (least squares T̃ ≈ f T over the bulk) with its error.
    pub run_trot_factor: BTreeMap<String, (f64, f64)>,
    /// Per θ: (θ, mean fitted factor, error, paper factor if any).
    pub trot_by_theta: Vec<(f64, f64, f64, Option<f64>)>,
    /// Bagnold velocity fits per run key.
    pub bagnold: BTreeMap<String, BagnoldFit>,
    /// f4 estimate of ∂_y q/(S γ̇) per run key, per profile row (NaN where undefined).
    pub dq_f4: BTreeMap<String, Vec<f64>>,
    /// μ(I) line fit over the bulk bins of the usable runs.
    pub mu_i: Option<LineFit>,
    /// Bulk ν against θ fit of the usable runs.
    pub nu_theta: Option<LineFit>,
    /// Mean measured T̃/T over usable runs (bulk), if measured.
    pub t_measured: Option<(f64, f64)>,
    /// Theory branches: (θ, t, roots of tan θ = √(f2 f3)/f1).
    pub branches: Vec<(f64, f64, Vec<f64>)>,
}

/// (θ, bulk ν, its error, bulk T̃/T if measured).
type BulkState = (f64, f64, f64, Option<f64>);

fn inv(name: &str, value: f64, unc: f64, thr: f64, pass: bool, detail: String) -> Invariant {
    Invariant {
        name: name.into(),
        value,
        uncertainty: unc,
        threshold: thr,
        pass,
        detail,
    }
}

fn na(name: &str, thr: f64, why: impl Into<String>) -> Invariant {
    inv(
        name,
        f64::NAN,
        f64::NAN,
        thr,
        false,
        format!("not evaluated: {}", why.into()),
    )
}

fn theta_key(t: f64) -> i64 {
    (t * 1e6).round() as i64
}

/// Paper's T̃/T factor at θ: exact at 20–23°, linear interpolation between, none outside.
pub fn paper_factor(theta: f64) -> Option<f64> {
    let f = &PAPER_TROT_FACTORS;
    if theta < f[0].0 - 1e-9 || theta > f[f.len() - 1].0 + 1e-9 {
        return None;
    }
    for w in f.windows(2) {
        if theta <= w[1].0 + 1e-9 {
            let s = ((theta - w[0].0) / (w[1].0 - w[0].0)).clamp(0.0, 1.0);
            return Some(w[0].1 + s * (w[1].1 - w[0].1));
        }
    }
    None
}

/// Column at rows, or a derived fallback computed from two others.
fn derived(v: &RunView, name: &str, rows: &[usize]) -> Option<(Vec<f64>, Option<Vec<f64>>)> {
    if let Some(c) = v.pick(name, rows) {
        return Some((c, v.pick_err(name, rows)));
    }
    let get = |n: &str| v.pick(n, rows);
    let vals: Vec<f64> = match name {
        "N_over_T" => zip2(&get("N")?, &get("T")?, |n, t| n / t),
        "S_over_sqrtT_gdot" => zip3(&get("S")?, &get("T")?, &get("shear_rate")?, |s, t, g| {
            s / (t.sqrt() * g)
        }),
        "Sgdot_over_T32" => zip3(&get("S")?, &get("shear_rate")?, &get("T")?, |s, g, t| {
            s * g / t.powf(1.5)
        }),
        "T_over_gdot2" => zip2(&get("T")?, &get("shear_rate")?, |t, g| t / (g * g)),
        "T_rot_over_T" => zip2(&get("T_rot")?, &get("T")?, |a, b| a / b),
        "dq_over_Sgdot" => zip3(
            &get("dq_dy")?,
            &get("S")?,
            &get("shear_rate")?,
            |q, s, g| q / (s * g),
        ),
        "half_vorticity" => get("shear_rate")?.iter().map(|g| -0.5 * g).collect(),
        "mu" => zip2(&get("S")?, &get("N")?, |s, n| s / n),
        _ => return None,
    };
    Some((vals, None))
}

fn zip2(a: &[f64], b: &[f64], f: impl Fn(f64, f64) -> f64) -> Vec<f64> {
    a.iter().zip(b).map(|(&x, &y)| f(x, y)).collect()
}
fn zip3(a: &[f64], b: &[f64], c: &[f64], f: impl Fn(f64, f64, f64) -> f64) -> Vec<f64> {
    a.iter()
        .zip(b)
        .zip(c)
        .map(|((&x, &y), &z)| f(x, y, z))
        .collect()
}

fn bulk_of(v: &RunView, name: &str) -> Option<(f64, f64)> {
    if let Some(b) = v.bulk(name) {
        return Some(b);
    }
    let rows = v.bulk_rows();
    let (vals, errs) = derived(v, name, &rows)?;
    stats::weighted_mean(&vals, errs.as_deref())
}

/// Compute every invariant (and the fitted quantities the figures show).
pub fn analyse(study: &StudyResults) -> Analysis {
    let set = &study.settings;
    let views: Vec<RunView> = study.runs.iter().map(RunView::new).collect();
    let strictly_usable: Vec<RunView> = views.iter().copied().filter(|v| v.usable()).collect();
    // With no usable run at all (a smoke study, or runs too short to become steady) the checks are
    // still computed on every run with a bulk, as a diagnostic that can never pass.
    let diagnostic = strictly_usable.is_empty() && !views.is_empty();
    let usable: Vec<RunView> = if diagnostic {
        views
            .iter()
            .copied()
            .filter(|v| !v.bulk_rows().is_empty())
            .collect()
    } else {
        strictly_usable
    };
    let mut an = Analysis {
        excluded: views
            .iter()
            .filter_map(|v| v.exclusion().map(|w| (v.name(), w)))
            .collect(),
        ..Default::default()
    };
    let excl_note = if an.excluded.is_empty() {
        String::new()
    } else {
        format!(
            " Excluded from the fits (see runs_steady, bulk_sheared_fluid): {}.",
            an.excluded
                .iter()
                .map(|(n, _)| n.as_str())
                .collect::<Vec<_>>()
                .join(", ")
        )
    };
    let mut out = Vec::new();
    let base = KineticParams {
        e_p: e_p_of(study),
        ..KineticParams::default()
    };

    // --- steadiness and the sheared-fluid state -------------------------------------------
    out.push(check_steady(&views));
    out.push(check_fluid(&views, set));

    // --- density plateau ------------------------------------------------------------------
    out.push(check_pairs(
        "density_plateau_H_BC",
        &usable,
        |v| bulk_of(v, "nu"),
        false,
        set.density_tol,
        "bulk ν",
        &excl_note,
    ));
    out.push(check_flat(
        "density_plateau_flat",
        &usable,
        "nu",
        false,
        set.density_tol,
        "ν",
    ));

    // --- T ∝ γ̇² ---------------------------------------------------------------------------
    out.push(check_flat(
        "bagnold_T_over_gdot2_bulk",
        &usable,
        "T_over_gdot2",
        true,
        set.bagnold_tol,
        "T/γ̇²",
    ));
    out.push(check_pairs(
        "bagnold_T_over_gdot2_H_BC",
        &usable,
        |v| bulk_of(v, "T_over_gdot2"),
        true,
        set.bagnold_tol,
        "bulk T/γ̇²",
        &excl_note,
    ));

    // --- heat flux --------------------------------------------------------------------------
    out.push(check_dq_measured(&usable, set));
    out.push(check_dq_f4(&usable, set, &base, &mut an));

    // --- constitutive relations -------------------------------------------------------------
    out.push(check_collapse(
        "f1_collapse",
        &usable,
        "N_over_T",
        set.collapse_tol,
        |nu, _| kinetic::f1(nu, &base).ok(),
    ));
    out.push(check_collapse(
        "f2_collapse",
        &usable,
        "S_over_sqrtT_gdot",
        set.collapse_tol,
        |nu, _| kinetic::f2(nu, &base).ok(),
    ));
    out.push(check_f3(
        "f3_t1",
        &usable,
        set.f3_tol,
        |nu, _| kinetic::f3(nu, &base).ok(),
        "t = 1",
    ));
    let t_of = |v: &RunView| bulk_of(v, "T_rot_over_T").map(|x| x.0);
    out.push(check_f3(
        "f3_t_measured",
        &usable,
        set.f3_tol,
        |nu, v| kinetic::f3(nu, &base.with_t(t_of(v)?)).ok(),
        "t = measured bulk T̃/T of each run",
    ));
    out.push(check_f3_divergence(&usable, &base));

    // --- the mismatch ---------------------------------------------------------------------
    let ts: Vec<(f64, f64)> = usable
        .iter()
        .filter_map(|v| bulk_of(v, "T_rot_over_T"))
        .collect();
    an.t_measured = stats::weighted_mean(
        &ts.iter().map(|x| x.0).collect::<Vec<_>>(),
        Some(&ts.iter().map(|x| x.1).collect::<Vec<_>>()),
    );
    let sim = check_dnu_dtheta_sim(&usable, &excl_note, &mut an);
    out.push(sim);
    out.push(check_dnu_dtheta_theory(&usable, &base, &an));
    out.push(check_tan_prediction(&usable, &base, set, &mut an));
    out.extend(check_trot(&usable, &mut an));

    // --- the measurement itself and beyond the paper -------------------------------------
    out.push(check_momentum(&views, set, diagnostic));
    out.push(check_energy(&views, set, diagnostic));
    out.push(check_mu_i(&usable, &mut an));
    out.push(check_spin(&usable, set));
    out.push(check_bagnold_profile(&usable, set, &mut an));

    // The figures show every run, excluded ones too: fill the per-run display quantities
    // (f4 estimate, T̃/T factor, Bagnold fit) for the runs the fits left out.
    let mut disp = Analysis::default();
    let _ = check_dq_f4(&views, set, &base, &mut disp);
    let _ = check_trot(&views, &mut disp);
    let _ = check_bagnold_profile(&views, set, &mut disp);
    for (k, v) in disp.dq_f4 {
        an.dq_f4.entry(k).or_insert(v);
    }
    for (k, v) in disp.run_trot_factor {
        an.run_trot_factor.entry(k).or_insert(v);
    }
    for (k, v) in disp.bagnold {
        an.bagnold.entry(k).or_insert(v);
    }
    if diagnostic {
        for i in out
            .iter_mut()
            .filter(|i| i.name != "runs_steady" && i.name != "bulk_sheared_fluid")
        {
            if i.pass || !i.detail.starts_with("not evaluated") {
                i.pass = false;
                i.detail = format!(
                    "DIAGNOSTIC ONLY, cannot pass: no run is steady and fluid, so this was computed on the excluded runs. {}",
                    i.detail
                );
            }
        }
    }
    // A check that could not be evaluated names the runs left out, the usual reason on a small study.
    if !an.excluded.is_empty() {
        let names: Vec<String> = an.excluded.iter().map(|(n, _)| n.clone()).collect();
        for i in out
            .iter_mut()
            .filter(|i| i.detail.starts_with("not evaluated") && !i.detail.contains("Excluded"))
        {
            i.detail += &format!(
                " ({} of {} runs excluded from the fits, see runs_steady and bulk_sheared_fluid: {})",
                names.len(),
                views.len(),
                names.join(", ")
            );
        }
    }
    an.invariants = out;
    an
}

/// e_p for the theory: the runs' restitution if they all agree, else the paper's 0.92.
fn e_p_of(study: &StudyResults) -> f64 {
    let e: Vec<f64> = study.runs.iter().map(|r| r.restitution).collect();
    match e.first() {
        Some(&e0) if e0 > 0.0 && e0 <= 1.0 && e.iter().all(|x| (x - e0).abs() < 1e-12) => e0,
        _ => 0.92,
    }
}

fn check_steady(views: &[RunView]) -> Invariant {
    let name = "runs_steady";
    if views.is_empty() {
        return na(name, 0.0, "the study has no finished run");
    }
    let bad: Vec<String> = views
        .iter()
        .filter_map(|v| {
            let c = v.regime();
            let s = &v.run.summary.steady;
            matches!(
                c.regime,
                Regime::Accelerating | Regime::Decelerating | Regime::NotJudged
            )
            .then(|| format!("{} ({}: {})", v.name(), c.detail, s.detail))
        })
        .collect();
    let count = |r: Regime| views.iter().filter(|v| v.regime().regime == r).count();
    let drifting = count(Regime::SlowlyDrifting);
    let other = views.len() - count(Regime::Steady) - drifting - bad.len();
    let detail = if bad.is_empty() {
        format!(
            "no run accelerates or decelerates over its averaging window ({} steady, {drifting} \
             slowly drifting with the bounds stated in the Runs table, {other} excluded as \
             stopped, creeping or crystallised)",
            count(Regime::Steady)
        )
    } else {
        format!(
            "{} of {} runs not steady, excluded: {}",
            bad.len(),
            views.len(),
            bad.join("; ")
        )
    };
    inv(name, bad.len() as f64, 0.0, 0.0, bad.is_empty(), detail)
}

fn check_fluid(views: &[RunView], set: &ReportSettings) -> Invariant {
    let name = "bulk_sheared_fluid";
    if views.is_empty() {
        return na(name, set.psi6_max, "the study has no finished run");
    }
    let mut worst_psi = f64::NAN;
    let mut worst_err = f64::NAN;
    let mut bad = Vec::new();
    let mut notes = Vec::new();
    for v in views {
        let mut why = Vec::new();
        if v.run.summary.crystallized {
            why.push("flagged crystallised by the measurement".to_string());
        }
        if let Some((p, e)) = bulk_of(v, "psi6") {
            if worst_psi.is_nan() || p > worst_psi {
                worst_psi = p;
                worst_err = e;
            }
            if p > set.psi6_max {
                why.push(format!("bulk ψ6 = {} > {}", g(p), g(set.psi6_max)));
            }
        }
        let rows = v.bulk_rows();
        match (bulk_of(v, "shear_rate"), v.pick("shear_rate", &rows)) {
            (Some((gm, ge)), Some(bins)) => {
                // A plug is a stretch of bins with γ̇ ≈ 0 inside a sheared bulk: flag a bin whose
                // γ̇ is below 0.2 × the bulk mean even at +2σ (noise alone never flags it).
                let errs = v.pick_err("shear_rate", &rows);
                let mut slow = None;
                for (i, &x) in bins.iter().enumerate() {
                    let e = errs
                        .as_ref()
                        .map_or(0.0, |e| if e[i].is_finite() { e[i] } else { 0.0 });
                    if x.is_finite() && x + 2.0 * e < 0.2 * gm && slow.is_none_or(|(s, _)| x < s) {
                        slow = Some((x, e));
                    }
                }
                if !(gm > 2.0 * ge && gm > 0.0) {
                    why.push(format!("bulk γ̇ = {} ± {} not > 0 at 2σ", g(gm), g(ge)));
                }
                if let Some((x, e)) = slow {
                    why.push(format!(
                        "a bulk bin shears at {} ± {} < 0.2 × bulk mean {} (plug)",
                        g(x),
                        g(e),
                        g(gm)
                    ));
                }
                notes.push(format!("{}: γ̇ = {} ± {}", v.label(), g(gm), g(ge)));
            }
            _ => why.push("no shear-rate profile".into()),
        }
        if !why.is_empty() {
            bad.push(format!("{}: {}", v.name(), why.join(", ")));
        }
    }
    let detail = if bad.is_empty() {
        format!(
            "every run's bulk is a sheared fluid (max bulk ψ6 = {}; {})",
            g(worst_psi),
            notes.join("; ")
        )
    } else {
        format!("not a sheared fluid: {}", bad.join("; "))
    };
    inv(
        name,
        worst_psi,
        worst_err,
        set.psi6_max,
        bad.is_empty(),
        detail,
    )
}

/// At each θ, compare a bulk quantity between every pair of runs (different H or BC).
fn check_pairs(
    name: &str,
    runs: &[RunView],
    get: impl Fn(&RunView) -> Option<(f64, f64)>,
    relative: bool,
    tol: f64,
    what: &str,
    excl: &str,
) -> Invariant {
    let mut groups: BTreeMap<i64, Vec<(RunView, f64, f64)>> = BTreeMap::new();
    for v in runs {
        if let Some((x, e)) = get(v) {
            groups
                .entry(theta_key(v.run.theta_deg))
                .or_default()
                .push((*v, x, e));
        }
    }
    let mut worst: Option<(f64, f64, f64, String)> = None; // (dev, unc, thr, text)
    let mut all_ok = true;
    let mut lines = Vec::new();
    for grp in groups.values() {
        for i in 0..grp.len() {
            for j in i + 1..grp.len() {
                let (a, b) = (&grp[i], &grp[j]);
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
                lines.push(t.clone());
                if worst.as_ref().is_none_or(|w| dev / thr > w.0 / w.2) {
                    worst = Some((dev, unc, thr, t));
                }
            }
        }
    }
    match worst {
        None => na(
            name,
            tol,
            format!(
                "needs ≥ 2 usable runs (different H or BC) at the same θ; this study has none.{excl}"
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
    }
}

/// Per run: the change of a profile quantity across the bulk from a straight-line fit in y.
fn check_flat(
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
    match worst {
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
    }
}

fn check_dq_measured(runs: &[RunView], set: &ReportSettings) -> Invariant {
    let name = "heat_flux_measured";
    let mut worst: Option<(f64, f64)> = None;
    let mut lines = Vec::new();
    let mut ok = true;
    for v in runs {
        if let Some((m, e)) = bulk_of(v, "dq_over_Sgdot") {
            let pass = m.abs() + 2.0 * e <= set.dq_ratio_max;
            ok &= pass;
            lines.push(format!("{}: {} ± {}", v.label(), g(m), g(e)));
            if worst.is_none_or(|w| m.abs() + 2.0 * e > w.0.abs() + 2.0 * w.1) {
                worst = Some((m, e));
            }
        }
    }
    match worst {
        None => na(
            name,
            set.dq_ratio_max,
            "no usable run has a measured ∂_y q profile",
        ),
        Some((m, e)) => inv(
            name,
            m,
            e,
            set.dq_ratio_max,
            ok,
            format!(
                "bulk mean of the measured ∂_y q/(S γ̇); passes when |mean| + 2σ ≤ {}: {}",
                g(set.dq_ratio_max),
                lines.join("; ")
            ),
        ),
    }
}

/// The paper's estimate: q = −f4(ν) T^½ ∂_y T from the measured ν and T profiles, then ∂_y q by
/// central differences, divided by S γ̇ bin by bin, averaged over the bulk.
fn check_dq_f4(
    runs: &[RunView],
    set: &ReportSettings,
    p: &KineticParams,
    an: &mut Analysis,
) -> Invariant {
    let name = "heat_flux_f4_estimate";
    let mut worst: Option<(f64, f64)> = None;
    let mut lines = Vec::new();
    let mut ok = true;
    for v in runs {
        let all: Vec<usize> = (0..v.n_rows()).collect();
        let (Some(y), Some(nu), Some(t), Some(s), Some(gd)) = (
            v.pick("y", &all),
            v.pick("nu", &all),
            v.pick("T", &all),
            v.pick("S", &all),
            v.pick("shear_rate", &all),
        ) else {
            continue;
        };
        let dtdy = stats::derivative(&y, &t);
        let q: Vec<f64> = (0..y.len())
            .map(|i| match kinetic::f4(nu[i], p) {
                Ok(f4) if t[i] > 0.0 => -f4 * t[i].sqrt() * dtdy[i],
                _ => f64::NAN,
            })
            .collect();
        let dq = stats::derivative(&y, &q);
        let ratio: Vec<f64> = (0..y.len()).map(|i| dq[i] / (s[i] * gd[i])).collect();
        let bulk: Vec<f64> = v.bulk_rows().iter().map(|&i| ratio[i]).collect();
        an.dq_f4.insert(v.run.key.clone(), ratio);
        if let Some((m, e)) = stats::weighted_mean(&bulk, None) {
            let pass = m.abs() + 2.0 * e <= set.dq_ratio_max;
            ok &= pass;
            lines.push(format!("{}: {} ± {}", v.label(), g(m), g(e)));
            if worst.is_none_or(|w| m.abs() + 2.0 * e > w.0.abs() + 2.0 * w.1) {
                worst = Some((m, e));
            }
        }
    }
    match worst {
        None => na(name, set.dq_ratio_max, "no usable run has ν, T, S and γ̇ profiles in the bulk"),
        Some((m, e)) => inv(
            name,
            m,
            e,
            set.dq_ratio_max,
            ok && m.is_finite(),
            format!(
                "∂_y q/(S γ̇) with q = −f4 T^½ ∂_y T (f4: 2D Enskog form, see theory docs), bulk mean ± standard error over bins; passes when |mean| + 2σ ≤ {}: {}",
                g(set.dq_ratio_max),
                lines.join("; ")
            ),
        ),
    }
}

/// Relative deviations r = data/theory − 1 of one run's bins, each with its 1σ: the data's own
/// error and the theory's change over the bin's ν uncertainty (near ν_c, g0 ∝ 1/(ν_c − ν) makes a
/// 0.5 % error in ν a 20 % error in f: it must count as noise, not as disagreement).
fn rel_dev_bins(
    v: &RunView,
    rows: &[usize],
    col: &str,
    theory: &dyn Fn(f64, &RunView) -> Option<f64>,
) -> Vec<(f64, f64)> {
    let (Some(nu), Some((val, err))) = (v.pick("nu", rows), derived(v, col, rows)) else {
        return Vec::new();
    };
    let nu_e = v.pick_err("nu", rows);
    let mut out = Vec::new();
    for i in 0..rows.len() {
        let Some(th) = theory(nu[i], v) else { continue };
        let r = val[i] / th - 1.0;
        if !r.is_finite() {
            continue;
        }
        let ey = err.as_ref().map_or(0.0, |e| e[i] / th);
        let en = nu_e.as_ref().map_or(0.0, |e| e[i]);
        let h = (1e-3 * nu[i]).min(0.5 * (kinetic::NU_C - nu[i]));
        let dth = match (theory(nu[i] + h, v), theory(nu[i] - h, v)) {
            (Some(a), Some(b)) => (a - b) / (2.0 * h),
            _ => 0.0,
        };
        let ex = val[i] / (th * th) * dth * en;
        let s = (ey * ey + ex * ex).sqrt();
        out.push((r, if s.is_finite() { s } else { 0.0 }));
    }
    out
}

/// Systematic relative deviation from pooled (r, σ): the weighted RMS of r with the noise floor
/// (the RMS the errors alone would give) removed in quadrature. Returns (excess, noise floor,
/// weighted mean, χ²/n). Unweighted when any σ is 0.
fn systematic(d: &[(f64, f64)]) -> Option<(f64, f64, f64, f64)> {
    if d.is_empty() {
        return None;
    }
    let weighted = d.iter().all(|x| x.1 > 0.0);
    let w = |x: &(f64, f64)| if weighted { 1.0 / (x.1 * x.1) } else { 1.0 };
    let sw: f64 = d.iter().map(w).sum();
    let rms2 = d.iter().map(|x| w(x) * x.0 * x.0).sum::<f64>() / sw;
    let noise2 = d.iter().map(|x| w(x) * x.1 * x.1).sum::<f64>() / sw;
    let mean = d.iter().map(|x| w(x) * x.0).sum::<f64>() / sw;
    let chi2 = if weighted {
        d.iter().map(|x| (x.0 / x.1).powi(2)).sum::<f64>() / d.len() as f64
    } else {
        f64::NAN
    };
    Some(((rms2 - noise2).max(0.0).sqrt(), noise2.sqrt(), mean, chi2))
}

/// N/T against f1, S/(√T γ̇) against f2, pooled over the usable runs outside the bottom layer.
fn check_collapse(
    name: &str,
    runs: &[RunView],
    col: &str,
    tol: f64,
    theory: impl Fn(f64, &RunView) -> Option<f64>,
) -> Invariant {
    let mut d = Vec::new();
    let mut db = Vec::new();
    for v in runs {
        d.extend(rel_dev_bins(v, &v.outer_rows(), col, &theory));
        db.extend(rel_dev_bins(v, &v.bottom_rows(), col, &theory));
    }
    let Some((ex, noise, mean, chi2)) = systematic(&d) else {
        return na(
            name,
            tol,
            format!("no usable bins outside the bottom layer with `{col}` and ν"),
        );
    };
    let bottom = systematic(&db);
    inv(
        name,
        ex,
        noise,
        tol,
        ex <= tol,
        format!(
            "{col} against theory over {} bins outside the bottom layer (ν ≥ {}): systematic relative deviation {} (weighted RMS with the noise floor {} removed; weighted mean {}, χ²/n {}); bottom layer ({} bins): systematic {}, mean {}",
            d.len(),
            super::data::OUTER_NU_MIN,
            g(ex),
            g(noise),
            g(mean),
            g(chi2),
            db.len(),
            bottom.map_or("n/a".into(), |b| g(b.0)),
            bottom.map_or("n/a".into(), |b| g(b.2)),
        ),
    )
}

fn check_f3(
    name: &str,
    runs: &[RunView],
    tol: f64,
    theory: impl Fn(f64, &RunView) -> Option<f64>,
    what: &str,
) -> Invariant {
    let mut d = Vec::new();
    let mut direct = Vec::new();
    for v in runs {
        let rows = v.bulk_rows();
        d.extend(rel_dev_bins(v, &rows, "Sgdot_over_T32", &theory));
        if let (Some(nu), Some(diss), Some(t)) = (
            v.pick("nu", &rows),
            v.pick("dissipation", &rows),
            v.pick("T", &rows),
        ) {
            for i in 0..rows.len() {
                if let Some(th) = theory(nu[i], v) {
                    direct.push(diss[i] / t[i].powf(1.5) / th - 1.0);
                }
            }
        }
    }
    let Some((ex, noise, mean, chi2)) = systematic(&d) else {
        return na(
            name,
            tol,
            format!("no usable bulk bins with S, γ̇, T, ν ({what})"),
        );
    };
    inv(
        name,
        ex,
        noise,
        tol,
        ex <= tol,
        format!(
            "S γ̇/T^{{3/2}} against f3 ({what}) over {} bulk bins: systematic relative deviation {} (noise floor {}), weighted mean {} (data {} theory), χ²/n {}; measured Γ/T^{{3/2}} against f3: mean {}",
            d.len(),
            g(ex),
            g(noise),
            g(mean),
            if mean < 0.0 { "below" } else { "above" },
            g(chi2),
            stats::mean(&direct).map_or("n/a".into(), g)
        ),
    )
}

/// The paper: "the singularity at ν = ν_c is weaker in the simulation data than in f3". With
/// data ∝ g0^α, the slope b of ln(data/f3) against ln g0 is α − 1 (f3 ∝ g0): b < 0 = weaker.
/// Fitted over the runs' bulk means (ν̄, S γ̇/T^{3/2}), not over bins: within one run the spread
/// of ν is noise, and noise in ν enters both ln g0 and ln f3, which biases a bin-level slope towards
/// −1 (errors in variables). The ν̄ error is carried by effective variance,
/// σ² = σ²(ln data) + ((1 + b) σ(ln g0))², iterated. Uses each run's measured T̃/T in f3.
fn check_f3_divergence(runs: &[RunView], p: &KineticParams) -> Invariant {
    let name = "f3_weaker_divergence";
    let mut pts = Vec::new(); // (ln g0, ln data/f3, σ ln data, σ ln g0)
    for v in runs {
        let (Some((nu, nue)), Some((d, de))) = (bulk_of(v, "nu"), bulk_of(v, "Sgdot_over_T32"))
        else {
            continue;
        };
        let t = bulk_of(v, "T_rot_over_T").map_or(1.0, |x| x.0);
        let (Ok(g0), Ok(f3)) = (kinetic::g0(nu, p.e_p), kinetic::f3(nu, &p.with_t(t))) else {
            continue;
        };
        let h = (0.5 * (kinetic::NU_C - nu)).min(1e-4);
        let dlng = match (kinetic::g0(nu + h, p.e_p), kinetic::g0(nu - h, p.e_p)) {
            (Ok(a), Ok(b)) => (a.ln() - b.ln()) / (2.0 * h),
            _ => f64::NAN,
        };
        if d > 0.0 && dlng.is_finite() {
            pts.push((g0.ln(), (d / f3).ln(), de / d, (dlng * nue).abs()));
        }
    }
    let span = pts.iter().map(|p| p.0).fold(f64::NEG_INFINITY, f64::max)
        - pts.iter().map(|p| p.0).fold(f64::INFINITY, f64::min);
    let sx = pts.iter().map(|p| p.3).fold(0.0, f64::max);
    if pts.len() < 3 || !(span > 0.1 && span > 3.0 * sx) {
        return na(
            name,
            0.0,
            format!(
                "needs ≥ 3 usable runs whose bulk ν differ (ln g0 span ≥ 0.1 and ≥ 3 × its error); have {} runs, span {}",
                pts.len(),
                g(span)
            ),
        );
    }
    let x: Vec<f64> = pts.iter().map(|p| p.0).collect();
    let y: Vec<f64> = pts.iter().map(|p| p.1).collect();
    let mut b = 0.0;
    let mut fit = None;
    for _ in 0..3 {
        let s: Vec<f64> = pts
            .iter()
            .map(|p| (p.2 * p.2 + ((1.0 + b) * p.3).powi(2)).sqrt().max(1e-12))
            .collect();
        fit = stats::line_fit(&x, &y, Some(&s));
        if let Some(f) = fit {
            b = f.b;
        }
    }
    match fit {
        None => na(name, 0.0, "the fit of ln(data/f3) against ln g0 is degenerate"),
        Some(f) => inv(
            name,
            f.b,
            f.sb,
            0.0,
            f.b + 2.0 * f.sb < 0.0,
            format!(
                "slope d ln(Sγ̇T^{{-3/2}}/f3)/d ln g0 = {} ± {} over the bulk means of {} runs (ln g0 span {}, χ²/dof {}): data ∝ g0^{}, theory ∝ g0^1; the paper's claim (weaker divergence) needs slope < 0 at 2σ",
                g(f.b),
                g(f.sb),
                f.n,
                g(span),
                g(f.chi2_dof),
                g(1.0 + f.b)
            ),
        ),
    }
}

fn check_dnu_dtheta_sim(runs: &[RunView], excl: &str, an: &mut Analysis) -> Invariant {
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
            "linear fit of bulk ν against θ over {} runs: dν/dθ = {} ± {} per degree (χ²/dof {}); the paper: ν falls as θ rises (negative at 2σ).{excl}",
            f.n,
            g(f.b),
            g(f.sb),
            g(f.chi2_dof)
        ),
    )
}

/// dν/dθ along tan θ = √(f2 f3)/f1 at the measured bulk density: (π/180) sec²θ / (d tanθ_KT/dν).
fn kt_slope(theta: f64, nu: f64, p: &KineticParams) -> Option<f64> {
    let h = 1e-5;
    let a = kinetic::tan_theta(nu - h, p).ok()?;
    let b = kinetic::tan_theta(nu + h, p).ok()?;
    let d = (b - a) / (2.0 * h);
    let c = theta.to_radians().cos();
    let s = std::f64::consts::PI / 180.0 / (c * c) / d;
    s.is_finite().then_some(s)
}

fn check_dnu_dtheta_theory(runs: &[RunView], p: &KineticParams, an: &Analysis) -> Invariant {
    let name = "dnu_dtheta_theory";
    let nus: Vec<(f64, f64, f64)> = runs
        .iter()
        .filter_map(|v| bulk_of(v, "nu").map(|(n, e)| (v.run.theta_deg, n, e)))
        .collect();
    if nus.is_empty() {
        return na(name, 0.0, "no usable run with a bulk density");
    }
    let th = stats::mean(&nus.iter().map(|x| x.0).collect::<Vec<_>>()).unwrap_or(f64::NAN);
    let (nu, nu_e) = stats::weighted_mean(
        &nus.iter().map(|x| x.1).collect::<Vec<_>>(),
        Some(&nus.iter().map(|x| x.2).collect::<Vec<_>>()),
    )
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
            "dν/dθ of the kinetic-theory relation tan θ = √(f2 f3)/f1 at the measured bulk ν = {} ± {} and θ = {}°: {} per degree at t = {} (measured T̃/T), {} at t = 1; the paper: theory gives ν rising with θ (positive)",
            g(nu),
            g(nu_e),
            g(th),
            g(val),
            g(t_used),
            s1.map_or("n/a".into(), g)
        ),
    )
}

/// Does tan θ = √(f2 f3)/f1 predict the measured bulk state? Compared in tan θ (well
/// conditioned: near ν_c the curve is flat, so ν(θ) itself jumps between "a root" and "no root"
/// under a 0.1 % change of t): relative deviation of √(f2f3)/f1 at the measured bulk ν and T̃/T from
/// tan θ, with the uncertainty propagated from ν and t. The ν(θ) branches are listed beside it.
fn check_tan_prediction(
    runs: &[RunView],
    p: &KineticParams,
    set: &ReportSettings,
    an: &mut Analysis,
) -> Invariant {
    let name = "tan_theta_prediction";
    let mut by_theta: BTreeMap<i64, Vec<BulkState>> = BTreeMap::new();
    let mut worst: Option<(f64, f64, f64)> = None;
    let mut lines = Vec::new();
    let mut all_ok = true;
    let tol = set.stress_ratio_tol;
    for v in runs {
        let Some((nu, nue)) = bulk_of(v, "nu") else {
            continue;
        };
        let tb = bulk_of(v, "T_rot_over_T");
        by_theta
            .entry(theta_key(v.run.theta_deg))
            .or_default()
            .push((v.run.theta_deg, nu, nue, tb.map(|x| x.0)));
        let (t, te) = tb.unwrap_or((1.0, 0.0));
        let tan = v.run.theta_deg.to_radians().tan();
        let pt = p.with_t(t);
        let (Ok(kt), Ok(kt1)) = (kinetic::tan_theta(nu, &pt), kinetic::tan_theta(nu, p)) else {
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
    match worst {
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
    }
}

/// Fitted T̃/T per θ beside the paper's factors 0.456, 0.513, 0.571, 0.696 (θ = 20–23°).
fn check_trot(runs: &[RunView], an: &mut Analysis) -> Vec<Invariant> {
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
    for (k, fs) in &by_theta {
        let th = theta_of[k];
        let m = stats::mean(&fs.iter().map(|x| x.0).collect::<Vec<_>>()).unwrap_or(f64::NAN);
        let e = {
            let es: Vec<f64> = fs.iter().map(|x| x.1).collect();
            (es.iter().map(|x| x * x).sum::<f64>()).sqrt() / es.len() as f64
        };
        let paper = paper_factor(th);
        an.trot_by_theta.push((th, m, e, paper));
        let name = format!("T_rot_over_T_theta_{}", fmt_num(th));
        let tol: f64 = 0.05;
        match paper {
            None => out.push(inv(
                &name,
                m,
                e,
                f64::NAN,
                false,
                format!("fitted bulk T̃/T = {} ± {} at θ = {}°; no paper factor outside 20–23° (nothing to compare)", g(m), g(e), fmt_num(th)),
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
    if out.is_empty() {
        out.push(na(
            "T_rot_over_T",
            f64::NAN,
            "no usable run with T and T_rot profiles",
        ));
    }
    out
}

fn check_momentum(views: &[RunView], set: &ReportSettings, all: bool) -> Invariant {
    let name = "momentum_balance";
    let mut worst: Option<(f64, f64, f64)> = None;
    let mut ok = true;
    let mut lines = Vec::new();
    for v in views.iter().filter(|v| all || v.regime().regime.usable()) {
        let Some((r, e)) = bulk_of(v, "S_over_N").or_else(|| bulk_of(v, "mu")) else {
            continue;
        };
        let tan = v.run.theta_deg.to_radians().tan();
        let dev = r / tan - 1.0;
        let unc = e / tan;
        let thr = set.stress_ratio_tol.max(2.0 * unc);
        let pass = dev.abs() <= thr;
        ok &= pass;
        lines.push(format!(
            "{}: S/N = {} ± {} vs tan θ = {} ({}{})",
            v.label(),
            g(r),
            g(e),
            g(tan),
            g(dev),
            if pass { "" } else { " FAILS" }
        ));
        if worst.is_none_or(|w| dev.abs() / thr > w.0.abs() / w.2) {
            worst = Some((dev, unc, thr));
        }
    }
    match worst {
        None => na(
            name,
            set.stress_ratio_tol,
            "no steady run with bulk S and N",
        ),
        Some((d, u, t)) => inv(
            name,
            d,
            u,
            t,
            ok,
            format!(
                "relative deviation S/N / tan θ − 1 in the bulk (allowed max({}, 2σ)): {}",
                g(set.stress_ratio_tol),
                lines.join("; ")
            ),
        ),
    }
}

/// Steady energy balance −∂_y q + S γ̇ − Γ = 0 in the bulk, relative to S γ̇: a check of the
/// measurement (q, S, γ̇ and Γ are measured independently).
fn check_energy(views: &[RunView], set: &ReportSettings, all: bool) -> Invariant {
    let name = "energy_balance";
    let mut worst: Option<(f64, f64, f64)> = None;
    let mut ok = true;
    let mut lines = Vec::new();
    for v in views.iter().filter(|v| all || v.regime().regime.usable()) {
        let r = v.bulk("energy_residual_over_Sgdot").or_else(|| {
            let rows = v.bulk_rows();
            let (dq, s, gd, d) = (
                v.pick("dq_dy", &rows)?,
                v.pick("S", &rows)?,
                v.pick("shear_rate", &rows)?,
                v.pick("dissipation", &rows)?,
            );
            let prod: Vec<f64> = s.iter().zip(&gd).map(|(a, b)| a * b).collect();
            let res: Vec<f64> = (0..rows.len()).map(|i| -dq[i] + prod[i] - d[i]).collect();
            let (m, e) = stats::weighted_mean(&res, None)?;
            let p = stats::mean(&prod)?;
            Some((m / p, e / p.abs()))
        });
        let Some((r, e)) = r else { continue };
        let thr = set.energy_tol.max(2.0 * e);
        let pass = r.abs() <= thr;
        ok &= pass;
        lines.push(format!(
            "{}: {} ± {}{}",
            v.label(),
            g(r),
            g(e),
            if pass { "" } else { " FAILS" }
        ));
        if worst.is_none_or(|w| r.abs() / thr > w.0.abs() / w.2) {
            worst = Some((r, e, thr));
        }
    }
    match worst {
        None => na(
            name,
            set.energy_tol,
            "no steady run with q, S, γ̇ and Γ profiles",
        ),
        Some((r, e, t)) => inv(
            name,
            r,
            e,
            t,
            ok,
            format!(
                "bulk (−∂_y q + S γ̇ − Γ)/(S γ̇), allowed max({}, 2σ): {}",
                g(set.energy_tol),
                lines.join("; ")
            ),
        ),
    }
}

fn check_mu_i(runs: &[RunView], an: &mut Analysis) -> Invariant {
    let name = "mu_of_I";
    // On an incline S/N = tan θ at every depth and I is uniform in the Bagnold bulk, so μ(I) only
    // emerges across inclinations: a fit needs runs at ≥ 2 different θ.
    let mut th: Vec<i64> = runs.iter().map(|v| theta_key(v.run.theta_deg)).collect();
    th.sort();
    th.dedup();
    if th.len() < 2 {
        return na(name, 0.0, format!("needs usable runs at ≥ 2 different θ (have {}): within one run μ = tan θ and I is uniform in the bulk", th.len()));
    }
    let (mut x, mut y, mut s) = (Vec::new(), Vec::new(), Vec::new());
    for v in runs {
        let rows = v.bulk_rows();
        let (Some(i), Some((mu, mue))) =
            (v.pick("inertial_number", &rows), derived(v, "mu", &rows))
        else {
            continue;
        };
        for k in 0..rows.len() {
            x.push(i[k]);
            y.push(mu[k]);
            s.push(mue.as_ref().map_or(f64::NAN, |e| e[k]));
        }
    }
    let span = x
        .iter()
        .copied()
        .filter(|v| v.is_finite())
        .fold(f64::NEG_INFINITY, f64::max)
        - x.iter()
            .copied()
            .filter(|v| v.is_finite())
            .fold(f64::INFINITY, f64::min);
    let sig = s
        .iter()
        .all(|e| e.is_finite() && *e > 0.0)
        .then_some(&s[..]);
    match stats::line_fit(&x, &y, sig) {
        Some(f) if span > 0.0 => {
            an.mu_i = Some(f);
            inv(
                name,
                f.b,
                f.sb,
                0.0,
                f.b - 2.0 * f.sb > 0.0,
                format!(
                    "μ = S/N against I = γ̇ d/√(N/ρ_s) over {} bulk bins (I from {} to {}): μ ≈ {} + {} I (slope ± {}); μ(I) rheology (GDR MiDi 2004) expects μ rising with I (slope > 0 at 2σ)",
                    f.n,
                    g(x.iter().copied().fold(f64::INFINITY, f64::min)),
                    g(x.iter().copied().fold(f64::NEG_INFINITY, f64::max)),
                    g(f.a),
                    g(f.b),
                    g(f.sb)
                ),
            )
        }
        _ => na(
            name,
            0.0,
            format!(
                "needs bulk bins with `inertial_number` and μ spanning a range of I (have {})",
                x.len()
            ),
        ),
    }
}

fn check_spin(runs: &[RunView], set: &ReportSettings) -> Invariant {
    let name = "spin_half_vorticity";
    let collect = |bottom: bool| {
        let mut d = Vec::new();
        for v in runs {
            let rows = if bottom {
                v.bottom_rows()
            } else {
                v.bulk_rows()
            };
            let (Some(sp), Some((hv, hve))) =
                (v.pick("spin", &rows), derived(v, "half_vorticity", &rows))
            else {
                continue;
            };
            let spe = v.pick_err("spin", &rows);
            for i in 0..rows.len() {
                let r = sp[i] / hv[i] - 1.0;
                let a = spe.as_ref().map_or(0.0, |e| e[i] / hv[i]);
                let b = hve.as_ref().map_or(0.0, |e| sp[i] * e[i] / (hv[i] * hv[i]));
                let s = (a * a + b * b).sqrt();
                if r.is_finite() {
                    d.push((r, if s.is_finite() { s } else { 0.0 }));
                }
            }
        }
        d
    };
    let d = collect(false);
    let db = collect(true);
    match systematic(&d) {
        None => na(name, set.spin_tol, "no usable bulk bins with `spin` and the shear rate"),
        Some((ex, noise, mean, _)) => inv(
            name,
            ex,
            noise,
            set.spin_tol,
            ex <= set.spin_tol,
            format!(
                "mean spin against −½ dv_x/dy over {} bulk bins: systematic relative deviation {} (noise floor {}), weighted mean {}; bottom layer ({} bins): weighted mean {} (kinetic theory assumes ω = −½ dv_x/dy)",
                d.len(),
                g(ex),
                g(noise),
                g(mean),
                db.len(),
                systematic(&db).map_or("n/a".into(), |b| g(b.2)),
            ),
        ),
    }
}

fn check_bagnold_profile(runs: &[RunView], set: &ReportSettings, an: &mut Analysis) -> Invariant {
    let name = "bagnold_velocity_profile";
    let mut worst: Option<f64> = None;
    let mut lines = Vec::new();
    for v in runs {
        let rows = v.outer_rows();
        let hs = v.run.summary.surface;
        let (Some(y), Some(u)) = (v.pick("y", &rows), v.pick("vx", &rows)) else {
            continue;
        };
        if !(hs.is_finite() && hs > 0.0) {
            continue;
        }
        let phi: Vec<f64> = y.iter().map(|&y| bagnold_basis(y, hs)).collect();
        let Some(f) = stats::line_fit(&phi, &u, None) else {
            continue;
        };
        let res: Vec<f64> = phi.iter().zip(&u).map(|(p, u)| u - f.a - f.b * p).collect();
        let range = u.iter().copied().fold(f64::NEG_INFINITY, f64::max)
            - u.iter().copied().fold(f64::INFINITY, f64::min);
        let rel = stats::rms(&res).unwrap_or(f64::NAN) / range;
        let fit = BagnoldFit {
            u0: f.a,
            a: f.b,
            surface: hs,
            y_lo: y.iter().copied().fold(f64::INFINITY, f64::min),
            y_hi: y.iter().copied().fold(f64::NEG_INFINITY, f64::max),
            rel_rms: rel,
        };
        lines.push(format!(
            "{}: u ≈ {} + {}·[Hs^{{3/2}} − (Hs − y)^{{3/2}}], Hs = {}, RMS residual/range {}",
            v.label(),
            g(f.a),
            g(f.b),
            g(hs),
            g(rel)
        ));
        an.bagnold.insert(v.run.key.clone(), fit);
        if worst.is_none_or(|w| rel > w) {
            worst = Some(rel);
        }
    }
    match worst {
        None => na(
            name,
            set.bagnold_profile_tol,
            "no usable run with vx(y) and a surface height",
        ),
        Some(w) => inv(
            name,
            w,
            f64::NAN,
            set.bagnold_profile_tol,
            w <= set.bagnold_profile_tol,
            format!(
                "fit between the bottom layer and the surface layer: {}",
                lines.join("; ")
            ),
        ),
    }
}
