//! The paper's claims as checks over a study's profiles. Each check yields an
//! [`Invariant`] with the measured value, its 1σ uncertainty, the threshold and a verdict. A check
//! that the data cannot decide (too few runs, a missing column) is reported with `pass = false`
//! and a detail that says why; values that do not exist are NaN here and `null` in summary.json.
//!
//! Conventions: "consistent within errors" checks (equalities) pass when |deviation| ≤
//! max(threshold, 2σ) — 2σ so that a true equality fails ~5 % of the time, not 32 %; "bound" checks
//! (∂_y q ≪ Sγ̇, the sign of a slope) pass only when the bound holds at 2σ, so noise never passes them.
//! Runs that crystallised, never became steady or have no bulk are named and kept out of the fits.
use super::data::RunView;
use super::format::{fmt_num, g};
use super::regime::Regime;
use super::stats::{self, LineFit};
use super::theory_params::TheoryParams;
use super::{CheckRow, Invariant, ReportSettings, StudyResults};
use crate::theory::kinetic::{self, KineticParams, PAPER_TROT_FACTORS};
use std::collections::{BTreeMap, BTreeSet};

mod bagnold;
mod balance;
mod constitutive;
mod mismatch;
mod plateau;
mod state;

pub use bagnold::*;
use balance::*;
use constitutive::*;
use mismatch::*;
use plateau::*;
use state::*;

/// The runs the fits use, one set for the invariants and the figures, so that a figure draws
/// exactly the runs its check fitted: the steady, fluid runs, or, when there is none, every run
/// with a bulk as a diagnostic ([`fit_runs`]).
#[derive(Debug, Clone, Default)]
pub struct FitSet {
    keys: BTreeSet<String>,
    /// No run is steady and fluid: the set is every run with a bulk, and no check can pass.
    pub diagnostic: bool,
}

impl FitSet {
    /// Whether the fits use this run.
    pub fn contains(&self, v: &RunView) -> bool {
        self.keys.contains(&v.run.key)
    }
}

/// Everything the figures and text need beyond the invariants themselves.
#[derive(Debug, Clone, Default)]
pub struct Analysis {
    pub invariants: Vec<Invariant>,
    /// The runs the fits use.
    pub fits: FitSet,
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

/// (θ, bulk ν, its error, bulk T̃/T if measured, the run's e_p).
type BulkState = (f64, f64, f64, Option<f64>, f64);

fn inv(name: &str, value: f64, unc: f64, thr: f64, pass: bool, detail: String) -> Invariant {
    Invariant {
        name: name.into(),
        value,
        uncertainty: unc,
        threshold: thr,
        pass,
        detail,
        rows: Vec::new(),
    }
}

/// A detail-table row for one run.
fn row(v: &RunView, value: f64, error: f64, allowed: String, pass: Option<bool>) -> CheckRow {
    CheckRow {
        run: v.label(),
        value,
        error,
        allowed,
        pass,
        order: (v.run.theta_deg, v.run.depth, v.label()),
    }
}

/// A detail-table row for a pair of runs (ordered by the first).
fn pair_row(
    a: &RunView,
    b: &RunView,
    value: f64,
    error: f64,
    allowed: String,
    pass: bool,
) -> CheckRow {
    CheckRow {
        run: format!("{} vs {}", a.label(), b.label()),
        value,
        error,
        allowed,
        pass: Some(pass),
        order: (
            a.run.theta_deg,
            a.run.depth,
            format!("{} {}", a.label(), b.label()),
        ),
    }
}

/// The invariant with its detail rows, ordered by θ, H, then the label (BC and the other axes).
fn with_rows(mut i: Invariant, mut rows: Vec<CheckRow>) -> Invariant {
    rows.sort_by(|a, b| {
        a.order
            .0
            .total_cmp(&b.order.0)
            .then(a.order.1.total_cmp(&b.order.1))
            .then(a.order.2.cmp(&b.order.2))
    });
    i.rows = rows;
    i
}

/// "≤ x" for an allowed bound.
fn le(x: f64) -> String {
    format!("≤ {}", g(x))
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

/// Compute every invariant (and the fitted quantities the figures show) of a study whose runs
/// are both the ones fitted and the ones run (no replicas merged).
pub fn analyse(study: &StudyResults) -> Analysis {
    analyse_runs(study, study)
}

/// [`analyse`] with the fits over `study` (replicas merged, [`super::replicas::aggregate`]) and
/// the state checks and the list of excluded runs over `every` run as run: an unsteady or
/// crystallised replica is named, not hidden behind its point's merged run (probe of session
/// 15: with fewer than 2 usable replicas, replicas 1 and 2 vanished from the report).
pub fn analyse_runs(study: &StudyResults, every: &StudyResults) -> Analysis {
    let set = &study.settings;
    let views: Vec<RunView> = study.runs.iter().map(RunView::new).collect();
    let all: Vec<RunView> = every.runs.iter().map(RunView::new).collect();
    let (usable, diagnostic) = fit_runs(&views);
    let mut an = Analysis {
        fits: FitSet {
            keys: usable.iter().map(|v| v.run.key.clone()).collect(),
            diagnostic,
        },
        excluded: all
            .iter()
            .filter_map(|v| v.exclusion().map(|w| (v.name(), w)))
            .collect(),
        ..Default::default()
    };
    let excl_note = excluded_note(&an.excluded);
    let tp = TheoryParams::of(study);
    let mut out = vec![check_steady(&all), check_fluid(&all, set)];
    out.extend(paper_checks(&usable, set, &tp, &excl_note, &mut an));
    out.push(check_momentum(&views, set, diagnostic));
    out.push(check_energy(&views, set, diagnostic));
    out.push(check_mu_i(&usable, &mut an));
    out.push(check_spin(&usable, set));
    out.push(check_bagnold_profile(&usable, set, &mut an));
    fill_display(&views, set, &tp, &mut an);
    if diagnostic {
        mark_diagnostic(&mut out);
    }
    name_excluded(&mut out, &an.excluded, all.len());
    an.invariants = out;
    an
}

/// The runs the fits use: steady and fluid. With none at all (a smoke study, or runs too short
/// to become steady) every run with a bulk, as a diagnostic that can never pass (`true`).
fn fit_runs<'a>(views: &[RunView<'a>]) -> (Vec<RunView<'a>>, bool) {
    let strictly_usable: Vec<RunView> = views.iter().copied().filter(|v| v.usable()).collect();
    let diagnostic = strictly_usable.is_empty() && !views.is_empty();
    if diagnostic {
        let with_bulk = views
            .iter()
            .copied()
            .filter(|v| !v.bulk_rows().is_empty())
            .collect();
        (with_bulk, true)
    } else {
        (strictly_usable, false)
    }
}

fn excluded_note(excluded: &[(String, String)]) -> String {
    if excluded.is_empty() {
        return String::new();
    }
    format!(
        " Excluded from the fits (see runs_steady, bulk_sheared_fluid): {}.",
        excluded
            .iter()
            .map(|(n, _)| n.as_str())
            .collect::<Vec<_>>()
            .join(", ")
    )
}

/// The checks of the paper's claims, in the paper's order: density plateau, T ∝ γ̇², heat flux,
/// constitutive relations, the tan θ(ν) mismatch.
fn paper_checks(
    usable: &[RunView],
    set: &ReportSettings,
    tp: &TheoryParams,
    excl_note: &str,
    an: &mut Analysis,
) -> Vec<Invariant> {
    let mut out = vec![
        check_pairs(
            "density_plateau_H_BC",
            usable,
            |v| bulk_of(v, "nu"),
            false,
            set.density_tol,
            "bulk ν",
            excl_note,
        ),
        check_flat(
            "density_plateau_flat",
            usable,
            "nu",
            false,
            set.density_tol,
            "ν",
        ),
        check_flat(
            "bagnold_T_over_gdot2_bulk",
            usable,
            "T_over_gdot2",
            true,
            set.bagnold_tol,
            "T/γ̇²",
        ),
        check_pairs(
            "bagnold_T_over_gdot2_H_BC",
            usable,
            |v| bulk_of(v, "T_over_gdot2"),
            true,
            set.bagnold_tol,
            "bulk T/γ̇²",
            excl_note,
        ),
        check_dq_measured(usable, set),
        check_dq_f4(usable, set, tp, an),
        check_collapse(
            "f1_collapse",
            usable,
            "N_over_T",
            set.collapse_tol,
            |nu, v| kinetic::f1(nu, &tp.for_run(v.run)).ok(),
        ),
        check_collapse(
            "f2_collapse",
            usable,
            "S_over_sqrtT_gdot",
            set.collapse_tol,
            |nu, v| kinetic::f2(nu, &tp.for_run(v.run)).ok(),
        ),
        check_f3(
            "f3_t1",
            usable,
            set.f3_tol,
            |nu, v| kinetic::f3(nu, &tp.for_run(v.run)).ok(),
            "t = 1",
        ),
    ];
    let t_of = |v: &RunView| bulk_of(v, "T_rot_over_T").map(|x| x.0);
    out.push(check_f3(
        "f3_t_measured",
        usable,
        set.f3_tol,
        |nu, v| kinetic::f3(nu, &tp.for_run(v.run).with_t(t_of(v)?)).ok(),
        "t = measured bulk T̃/T of each run",
    ));
    out.push(check_f3_divergence(usable, tp));
    let ts: Vec<(f64, f64)> = usable
        .iter()
        .filter_map(|v| bulk_of(v, "T_rot_over_T"))
        .collect();
    an.t_measured = stats::centroid(&ts);
    out.push(check_dnu_dtheta_sim(usable, excl_note, an));
    out.push(check_dnu_dtheta_theory(usable, tp, an));
    out.push(check_tan_prediction(usable, tp, set, an));
    out.extend(check_trot(usable, an));
    out
}

/// The figures show every run, excluded ones too: the per-run display quantities (f4 estimate,
/// T̃/T factor, Bagnold fit) of the runs the fits left out.
fn fill_display(views: &[RunView], set: &ReportSettings, tp: &TheoryParams, an: &mut Analysis) {
    let mut disp = Analysis::default();
    let _ = check_dq_f4(views, set, tp, &mut disp);
    let _ = check_trot(views, &mut disp);
    let _ = check_bagnold_profile(views, set, &mut disp);
    for (k, v) in disp.dq_f4 {
        an.dq_f4.entry(k).or_insert(v);
    }
    for (k, v) in disp.run_trot_factor {
        an.run_trot_factor.entry(k).or_insert(v);
    }
    for (k, v) in disp.bagnold {
        an.bagnold.entry(k).or_insert(v);
    }
}

/// No run is steady and fluid: every check but the state checks is a diagnostic that fails.
fn mark_diagnostic(out: &mut [Invariant]) {
    for i in out
        .iter_mut()
        .filter(|i| i.name != "runs_steady" && i.name != "bulk_sheared_fluid")
    {
        if i.pass || !i.detail.starts_with("not evaluated") {
            i.pass = false;
            // Its rows are shown, not judged: a PASS under "cannot pass" read as a contradiction.
            for r in &mut i.rows {
                r.pass = None;
            }
            i.detail = format!(
                "DIAGNOSTIC ONLY, cannot pass: no run is steady and fluid, so this was computed on the excluded runs. {}",
                i.detail
            );
        }
    }
}

/// A check that could not be evaluated names the runs left out, the usual reason on a small study.
fn name_excluded(out: &mut [Invariant], excluded: &[(String, String)], n_runs: usize) {
    if excluded.is_empty() {
        return;
    }
    let names: Vec<String> = excluded.iter().map(|(n, _)| n.clone()).collect();
    for i in out
        .iter_mut()
        // Not where the reason is the paper's missing value, whatever the exclusions.
        .filter(|i| {
            i.detail.starts_with("not evaluated")
                && !i.detail.contains("Excluded")
                && !i.detail.contains("no paper factor")
        })
    {
        i.detail += &format!(
            " ({} of {} runs excluded from the fits, see runs_steady and bulk_sheared_fluid: {})",
            names.len(),
            n_runs,
            names.join(", ")
        );
    }
}
