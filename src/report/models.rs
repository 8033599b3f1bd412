//! Corrected kinetic theories against the measured bulk: for every model of
//! [`crate::theory::models`], tan θ(ν) against the runs, the predicted bulk ν(θ) and dν/dθ, and
//! the collapse of the measured dissipation S γ̇/T^{3/2} on the model's F3.
//!
//! Fitted constants (χ law b of the collisional temperature, c of the correlation length) are
//! fitted to the measured dissipation of the *training* runs only: the runs at the 1st, 3rd, …
//! distinct θ (ascending); the predictions are judged on the others (the *test* θ) and, for the
//! goal |ν_pred − ν_meas| ≤ 0.01, over θ = 20–23°. Every prediction uses the measured T̃/T
//! (mean of the runs at that θ), as the paper's Table I comparison does.
use super::data::RunView;
use super::format::{fmt_num, g};
use super::plot::{self as figures, FigSpec, Figure, Kind, Panel, Series, Shape, PALETTE};
use super::{ReportError, StudyResults};
use crate::theory::kinetic::{self, KineticParams};
use crate::theory::models::{ChiLaw, Model};
use serde::Serialize;

/// Largest |ν_pred − ν_meas| the section calls a success (over θ = 20–23°).
pub const NU_GOAL: f64 = 0.01;
/// Roots below this ν are the dilute branch of tan θ(ν), another flow than the measured dense
/// one: a model with only such roots at θ has "no dense solution" there.
pub const DENSE_MIN: f64 = 0.5;
/// θ range of the goal [°].
pub const GOAL_THETA: (f64, f64) = (20.0, 23.0);

/// One run's bulk state, what the models are compared with.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct BulkPoint {
    pub label: String,
    pub theta: f64,
    pub nu: f64,
    pub nu_err: f64,
    /// T̃/T (1 when not measured).
    pub t: f64,
    /// S γ̇/T^{3/2} and its error.
    pub diss: f64,
    pub diss_err: f64,
    /// T/γ̇².
    pub r: f64,
    /// Measured χ = T_c/T in the bulk and its error (profile column `chi`), when measured.
    pub chi: Option<(f64, f64)>,
    /// Fitted on (true) or tested on.
    pub train: bool,
}

/// One model's evaluation.
#[derive(Debug, Clone, Serialize)]
pub struct ModelEval {
    pub model: Model,
    pub label: String,
    /// How its constant was obtained ("" for Table I).
    pub fit: String,
    /// Per distinct θ: (θ, measured mean ν, its error, t used, predicted ν or NaN, all roots).
    pub per_theta: Vec<(f64, f64, f64, f64, f64, Vec<f64>)>,
    /// Slope of the predicted ν(θ) [per degree] (NaN when < 2 θ have a root).
    pub dnu_dtheta: f64,
    /// Local slope along tan θ(ν) at the measured mean ν, mean θ and mean t.
    pub dnu_dtheta_local: f64,
    /// max |ν_pred − ν_meas| over θ in [`GOAL_THETA`] (∞ when a θ has no root), and over test θ.
    pub max_dnu_goal: f64,
    pub max_dnu_test: f64,
    /// RMS of ln(measured S γ̇/T^{3/2} / F3 at the measured state): all runs, test runs.
    pub f3_rms_all: f64,
    pub f3_rms_test: f64,
}

/// The section's analysis.
#[derive(Debug, Clone, Serialize)]
pub struct ModelsAnalysis {
    pub points: Vec<BulkPoint>,
    pub train_thetas: Vec<f64>,
    pub test_thetas: Vec<f64>,
    /// Measured slope dν/dθ (line fit over the runs) and its error.
    pub dnu_dtheta_meas: (f64, f64),
    pub models: Vec<ModelEval>,
    pub e_p: f64,
}

/// The usable runs' bulk states (steady, not crystallised, with bulk ν, S γ̇/T^{3/2}, T/γ̇²).
pub fn bulk_points(study: &StudyResults) -> Vec<BulkPoint> {
    let mut pts = Vec::new();
    for r in &study.runs {
        let v = RunView::new(r);
        if !v.usable() {
            continue;
        }
        let (Some(nu), Some(d), Some(rr)) = (
            v.bulk("nu"),
            v.bulk("Sgdot_over_T32"),
            v.bulk("T_over_gdot2"),
        ) else {
            continue;
        };
        let t = v.bulk("T_rot_over_T").map_or(1.0, |x| x.0);
        pts.push(BulkPoint {
            label: v.label(),
            theta: r.theta_deg,
            nu: nu.0,
            nu_err: nu.1,
            t,
            diss: d.0,
            diss_err: d.1,
            r: rr.0,
            chi: v.bulk("chi").filter(|c| c.0.is_finite()),
            train: false,
        });
    }
    pts
}

fn distinct_thetas(pts: &[BulkPoint]) -> Vec<f64> {
    let mut th: Vec<f64> = pts.iter().map(|p| p.theta).collect();
    th.sort_by(f64::total_cmp);
    th.dedup_by(|a, b| (*a - *b).abs() < 1e-9);
    th
}

fn mean(x: &[f64]) -> f64 {
    x.iter().sum::<f64>() / x.len() as f64
}

/// ln(measured/F3) at each point, for a model.
fn log_ratios(m: &Model, pts: &[&BulkPoint], e_p: f64) -> Vec<f64> {
    pts.iter()
        .filter_map(|p| {
            let kp = KineticParams {
                e_p,
                ..Default::default()
            }
            .with_t(p.t);
            let f3 = m.dissipation_at(p.nu, &kp, p.r).ok()?;
            (p.diss > 0.0 && f3 > 0.0).then(|| (p.diss / f3).ln())
        })
        .collect()
}

fn rms(x: &[f64]) -> f64 {
    if x.is_empty() {
        f64::NAN
    } else {
        (x.iter().map(|v| v * v).sum::<f64>() / x.len() as f64).sqrt()
    }
}

/// The constant of a one-parameter family that minimises Σ ln²(measured/F3) on `train`: a scan
/// over 0 and 1e-4…1e3 (log grid, 800 points), refined by golden section around the best node.
fn fit_constant(make: impl Fn(f64) -> Model, train: &[&BulkPoint], e_p: f64) -> Option<f64> {
    let cost = |k: f64| {
        let l = log_ratios(&make(k), train, e_p);
        if l.len() == train.len() {
            l.iter().map(|v| v * v).sum::<f64>()
        } else {
            f64::INFINITY
        }
    };
    let grid: Vec<f64> = std::iter::once(0.0)
        .chain((0..=800).map(|i| 10f64.powf(-4.0 + 7.0 * i as f64 / 800.0)))
        .collect();
    let costs: Vec<f64> = grid.iter().map(|&k| cost(k)).collect();
    let (ib, &cb) = costs.iter().enumerate().min_by(|a, b| a.1.total_cmp(b.1))?;
    if !cb.is_finite() {
        return None;
    }
    // Best at 0: the correction does not reduce the misfit. A golden section between 0 and the
    // first node would only shrink towards 0 and report round-off (9.5e-22) as a fitted value.
    if ib == 0 {
        return Some(0.0);
    }
    let (mut lo, mut hi) = (
        grid[ib.saturating_sub(1)],
        grid[(ib + 1).min(grid.len() - 1)],
    );
    let phi = 0.5 * (5f64.sqrt() - 1.0);
    for _ in 0..80 {
        let a = hi - phi * (hi - lo);
        let b = lo + phi * (hi - lo);
        if cost(a) <= cost(b) {
            hi = b;
        } else {
            lo = a;
        }
    }
    let k = 0.5 * (lo + hi);
    Some(if cost(k) <= cb { k } else { grid[ib] })
}

/// Which distinct θ (ascending rank) the constants are fitted on; the others test them.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub enum Split {
    /// The 1st, 3rd, … θ (the report's choice).
    OddRanks,
    /// The 2nd, 4th, … θ: the same test with the roles swapped, to see whether a conclusion
    /// depends on which half was fitted.
    EvenRanks,
}

/// Evaluate every model on the points (train/test split by θ rank, see the module doc).
pub fn analyse_points(pts: Vec<BulkPoint>, e_p: f64) -> Option<ModelsAnalysis> {
    analyse_points_split(pts, e_p, Split::OddRanks)
}

/// [`analyse_points`] with a chosen split.
pub fn analyse_points_split(
    mut pts: Vec<BulkPoint>,
    e_p: f64,
    split: Split,
) -> Option<ModelsAnalysis> {
    let th = distinct_thetas(&pts);
    if th.len() < 2 {
        return None;
    }
    let (first, second) = match split {
        Split::OddRanks => (0, 1),
        Split::EvenRanks => (1, 0),
    };
    let train_thetas: Vec<f64> = th.iter().copied().skip(first).step_by(2).collect();
    let test_thetas: Vec<f64> = th.iter().copied().skip(second).step_by(2).collect();
    for p in &mut pts {
        p.train = train_thetas.iter().any(|t| (t - p.theta).abs() < 1e-9);
    }
    let train: Vec<&BulkPoint> = pts.iter().filter(|p| p.train).collect();
    let test: Vec<&BulkPoint> = pts.iter().filter(|p| !p.train).collect();
    let all: Vec<&BulkPoint> = pts.iter().collect();
    let split = format!(
        "fitted to S γ̇/T^{{3/2}} of the {} runs at θ = {}°; tested on θ = {}°",
        train.len(),
        train_thetas
            .iter()
            .map(|t| fmt_num(*t))
            .collect::<Vec<_>>()
            .join(", "),
        test_thetas
            .iter()
            .map(|t| fmt_num(*t))
            .collect::<Vec<_>>()
            .join(", ")
    );
    let mk_ct = |b: f64| Model::CollisionalTemperature {
        chi: ChiLaw::Rational { b },
    };
    let mk_cl = |c: f64| Model::CorrelationLength { c };
    let mut models = vec![(Model::TableI, String::new())];
    // A constant fitted at its bound 0 is the uncorrected theory: said, not printed as a value.
    let fitted = |k: f64| {
        if k == 0.0 {
            "0 (at the bound: the correction does not reduce the misfit, the model is Table I)"
                .to_string()
        } else {
            g(k)
        }
    };
    if let Some(b) = fit_constant(mk_ct, &train, e_p) {
        models.push((
            mk_ct(b),
            format!("χ = 1/(1 + b ν g0), b = {} ({split})", fitted(b)),
        ));
    }
    if let Some(c) = fit_constant(mk_cl, &train, e_p) {
        models.push((mk_cl(c), format!("c = {} ({split})", fitted(c))));
    }
    let meas = {
        let x: Vec<f64> = pts.iter().map(|p| p.theta).collect();
        let y: Vec<f64> = pts.iter().map(|p| p.nu).collect();
        let s: Vec<f64> = pts.iter().map(|p| p.nu_err).collect();
        let ok = s.iter().all(|e| e.is_finite() && *e > 0.0);
        super::stats::line_fit(&x, &y, ok.then_some(&s[..]))
            .map_or((f64::NAN, f64::NAN), |f| (f.b, f.sb))
    };
    let evals = models
        .into_iter()
        .map(|(m, fit)| evaluate(m, fit, &pts, &test, &all, &th, &test_thetas, e_p))
        .collect();
    Some(ModelsAnalysis {
        points: pts.clone(),
        train_thetas,
        test_thetas,
        dnu_dtheta_meas: meas,
        models: evals,
        e_p,
    })
}

#[allow(clippy::too_many_arguments)]
fn evaluate(
    m: Model,
    fit: String,
    pts: &[BulkPoint],
    test: &[&BulkPoint],
    all: &[&BulkPoint],
    th: &[f64],
    test_thetas: &[f64],
    e_p: f64,
) -> ModelEval {
    let base = KineticParams {
        e_p,
        ..Default::default()
    };
    let mut per = Vec::new();
    for &t in th {
        let at: Vec<&BulkPoint> = pts.iter().filter(|p| (p.theta - t).abs() < 1e-9).collect();
        let nu_m = mean(&at.iter().map(|p| p.nu).collect::<Vec<_>>());
        let nu_e = (at.iter().map(|p| p.nu_err.powi(2)).sum::<f64>()).sqrt() / at.len() as f64;
        let tt = mean(&at.iter().map(|p| p.t).collect::<Vec<_>>());
        let roots = m.nu_of_theta(t, &base.with_t(tt)).unwrap_or_default();
        // The branch compared: the dense root (ν ≥ DENSE_MIN) nearest the measured ν.
        let pred = roots
            .iter()
            .copied()
            .filter(|&r| r >= DENSE_MIN)
            .min_by(|a, b| (a - nu_m).abs().total_cmp(&(b - nu_m).abs()))
            .unwrap_or(f64::NAN);
        per.push((t, nu_m, nu_e, tt, pred, roots));
    }
    let (x, y): (Vec<f64>, Vec<f64>) = per
        .iter()
        .filter(|p| p.4.is_finite())
        .map(|p| (p.0, p.4))
        .unzip();
    let slope = super::stats::line_fit(&x, &y, None).map_or(f64::NAN, |f| f.b);
    let (tm, num, ttm) = (
        mean(&pts.iter().map(|p| p.theta).collect::<Vec<_>>()),
        mean(&pts.iter().map(|p| p.nu).collect::<Vec<_>>()),
        mean(&pts.iter().map(|p| p.t).collect::<Vec<_>>()),
    );
    let local = m.dnu_dtheta(tm, num, &base.with_t(ttm)).unwrap_or(f64::NAN);
    let max_over = |keep: &dyn Fn(f64) -> bool| {
        let sel: Vec<f64> = per
            .iter()
            .filter(|p| keep(p.0))
            .map(|p| {
                if p.4.is_finite() {
                    (p.4 - p.1).abs()
                } else {
                    f64::INFINITY
                }
            })
            .collect();
        if sel.is_empty() {
            f64::NAN
        } else {
            sel.into_iter().fold(0.0, f64::max)
        }
    };
    let goal = max_over(&|t| t >= GOAL_THETA.0 - 1e-9 && t <= GOAL_THETA.1 + 1e-9);
    let test_max = max_over(&|t| test_thetas.iter().any(|x| (x - t).abs() < 1e-9));
    ModelEval {
        model: m,
        label: label(&m),
        fit,
        per_theta: per,
        dnu_dtheta: slope,
        dnu_dtheta_local: local,
        max_dnu_goal: goal,
        max_dnu_test: test_max,
        f3_rms_all: rms(&log_ratios(&m, all, e_p)),
        f3_rms_test: rms(&log_ratios(&m, test, e_p)),
    }
}

fn label(m: &Model) -> String {
    match m {
        Model::TableI => "Table I (Jenkins–Richman)".into(),
        Model::CollisionalTemperature { .. } => "collisional temperature (MN 2007)".into(),
        Model::CorrelationLength { .. } => "correlation length (Jenkins 2006)".into(),
    }
}

/// How the measured dissipation deficit scales, the data's own test of the correlation-length
/// law (whose G exponent for disks is not verified, docs/theory.md). Per run: the measured
/// ℓ_m = f3/(S γ̇/T^{3/2}) (Table I f3 at its ν, T̃/T), G = ν g0, the shear factor
/// s = √(R_KT/R) = σγ̇/T^{½} · √(f2/f3). The law is ℓ = (c/√2) G^{1/3} s.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct EllScaling {
    /// Runs used (ℓ_m > 1, where the law is not cut off by max(1, ·)).
    pub n: usize,
    /// Slope of ln ℓ_m against ln(G^{1/3} s/√2) and its 1σ error: 1 if the law holds.
    pub p: (f64, f64),
    /// Slope of ln(ℓ_m/s) against ln G and its error: the G exponent with the shear factor
    /// taken as the law has it (1/3 in the sphere form).
    pub g_exp: (f64, f64),
}

/// [`EllScaling`] of the points (unweighted line fits; `None` with < 3 usable runs).
pub fn ell_scaling(pts: &[BulkPoint], e_p: f64) -> Option<EllScaling> {
    let (mut lx, mut ll, mut lg, mut lls) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    for p in pts {
        let kp = KineticParams {
            e_p,
            ..Default::default()
        }
        .with_t(p.t);
        let Ok(k) = kinetic::coefficients(p.nu, &kp) else {
            continue;
        };
        let ell = k.f3 / p.diss;
        let s = (k.f2 / k.f3 / p.r).sqrt();
        let big_g = p.nu * k.g0;
        if !(ell.is_finite() && ell > 1.0 && s.is_finite() && s > 0.0) {
            continue;
        }
        lx.push((big_g.cbrt() * s / std::f64::consts::SQRT_2).ln());
        ll.push(ell.ln());
        lg.push(big_g.ln());
        lls.push((ell / s).ln());
    }
    if ll.len() < 3 {
        return None;
    }
    let f1 = super::stats::line_fit(&lx, &ll, None)?;
    let f2 = super::stats::line_fit(&lg, &lls, None)?;
    Some(EllScaling {
        n: ll.len(),
        p: (f1.b, f1.sb),
        g_exp: (f2.b, f2.sb),
    })
}

/// The section's analysis for a study, if it has usable runs at ≥ 2 θ.
pub fn analyse(study: &StudyResults) -> Option<ModelsAnalysis> {
    // One e_p for the fitted constants and the predicted ν(θ): the study's common one
    // (theory_params, the source the invariants and figures use), never the first run's.
    let e_p = super::theory_params::TheoryParams::of(study).common?.e_p;
    analyse_points(bulk_points(study), e_p)
}

/// Why a study with results has no models section: [`analyse`] needs one e_p and usable runs at
/// ≥ 2 θ (the constants are fitted on some θ and tested on the others).
fn why_no_models(study: &StudyResults) -> Option<String> {
    if study.runs.is_empty() {
        return None;
    }
    let tp = super::theory_params::TheoryParams::of(study);
    if tp.common.is_none() {
        return Some(format!(
            "Not evaluated: the runs have e_p = {}, and a model's constant is fitted to, and ν(θ) predicted at, one restitution.",
            tp.e_ps.iter().map(|e| fmt_num(*e)).collect::<Vec<_>>().join(", ")
        ));
    }
    let n = distinct_thetas(&bulk_points(study)).len();
    Some(format!(
        "Not evaluated: the models' constants are fitted at some θ and tested at others, which needs usable runs (steady, fluid, with bulk ν, S γ̇/T^{{3/2}} and T/γ̇²) at ≥ 2 θ; this study has them at {n}."
    ))
}

fn num(x: f64) -> String {
    if x.is_infinite() {
        "no solution".into()
    } else {
        g(x)
    }
}

/// The plain verdict: which model gets the sign of dν/dθ and how close it gets ν.
pub fn verdict(a: &ModelsAnalysis) -> String {
    let (s, se) = a.dnu_dtheta_meas;
    let mut right = Vec::new();
    let mut close = Vec::new();
    for m in &a.models {
        if m.dnu_dtheta.is_finite() && m.dnu_dtheta.signum() == s.signum() {
            right.push(m.label.clone());
        }
        if m.max_dnu_goal <= NU_GOAL {
            close.push(m.label.clone());
        }
    }
    let best = a
        .models
        .iter()
        .filter(|m| m.max_dnu_goal.is_finite())
        .min_by(|x, y| x.max_dnu_goal.total_cmp(&y.max_dnu_goal));
    format!(
        "Measured dν/dθ = {} ± {} per degree. Sign of dν/dθ right: {}. Within {} of the measured ν over θ = {}–{}°: {}.{}",
        g(s),
        g(se),
        if right.is_empty() { "no model".to_string() } else { right.join(", ") },
        NU_GOAL,
        fmt_num(GOAL_THETA.0),
        fmt_num(GOAL_THETA.1),
        if close.is_empty() { "no model".to_string() } else { close.join(", ") },
        best.map_or(String::new(), |b| format!(
            " Closest: {} (max |Δν| = {}).",
            b.label,
            g(b.max_dnu_goal)
        ))
    )
}

/// A report section from the modules outside render.rs (rendered by it as heading, paragraphs,
/// tables).
#[derive(Debug, Clone, PartialEq)]
pub struct Section {
    pub title: String,
    pub paragraphs: Vec<String>,
    pub tables: Vec<(Vec<String>, Vec<Vec<String>>)>,
}

/// The sections of this module (on `study`, one run per point) and of [`super::flowrule`] (on
/// `raw`, every replica a layer of its own) that apply to the study.
pub fn sections(study: &StudyResults, raw: &StudyResults) -> Vec<Section> {
    let mut out = Vec::new();
    let analysis = analyse(study);
    if analysis.is_none() {
        if let Some(why) = why_no_models(study) {
            out.push(Section {
                title: "Corrected kinetic theories".into(),
                paragraphs: vec![why],
                tables: Vec::new(),
            });
        }
    }
    if let Some(a) = analysis {
        let (mut paragraphs, h, rows) = section(&a);
        let mut tables = vec![(h, rows)];
        if let Some((para, h, rows)) = chi_check(&a) {
            paragraphs.push(para);
            tables.push((h, rows));
        }
        paragraphs.push("Figure: \"Corrected kinetic theories\", in the figures below.".into());
        out.push(Section {
            title: "Corrected kinetic theories".into(),
            paragraphs,
            tables,
        });
    }
    out.extend(super::flowrule::section(raw));
    out
}

/// The figures of this module (one run per point) and of [`super::flowrule`] (every replica:
/// a point's replicas are independent layers, and the merged run hid 36 of bistability's 48).
pub fn extra_figures(study: &StudyResults, raw: &StudyResults) -> Result<Vec<Figure>, ReportError> {
    let mut f = figures(study)?;
    f.extend(super::flowrule::figures(raw)?);
    Ok(f)
}

/// Markdown-free content of the section: paragraphs and one table (rendered by render.rs).
pub fn section(a: &ModelsAnalysis) -> (Vec<String>, Vec<String>, Vec<Vec<String>>) {
    let mut paras = vec![
        "Kinetic theories proposed after the paper, each a named model of `granstudy theory --model` (formulas and sources: docs/theory.md), evaluated on the same bulk data: the collisional temperature of Mitarai & Nakanishi (PRE 75, 031305, 2007: T_c = χT in the collisional N and in Γ) and the correlation length of Jenkins (Phys. Fluids 18, 103307, 2006: Γ reduced by σ/L; here in the sphere form of Jenkins & Berzi transcribed to Table I, the disk paper's own form not having been retrieved). Predicted ν(θ): the dense root (ν ≥ 0.5) of tan θ = √(F2F3)/F1 nearest the measured ν, at the measured T̃/T of that θ (t: the plain mean of its runs' bulk T̃/T; the claims table's T̃/T per θ is the paper's estimate, a least-squares fit T̃ ≈ f T over the bulk, and differs from t by up to ~0.01) (\"none\": only dilute roots or none). Predicted dν/dθ: slope of a line through the predicted ν(θ) (local: along tan θ(ν) at the mean ν, θ and T̃/T). f3 collapse: RMS of ln(measured S γ̇/T^{3/2} / F3), F3 at each run's measured ν, T̃/T and T/γ̇².".to_string(),
        verdict(a),
    ];
    for m in &a.models {
        if !m.fit.is_empty() {
            paras.push(format!("{}: {}.", m.label, m.fit));
        }
    }
    let head: Vec<String> = [
        "model",
        "dν/dθ predicted",
        "local dν/dθ",
        "max |Δν| θ 20–23°",
        "max |Δν| test θ",
        "f3 collapse RMS (all / test)",
        "ν_pred by θ",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    let rows = a
        .models
        .iter()
        .map(|m| {
            vec![
                m.label.clone(),
                if m.dnu_dtheta.is_nan() {
                    "none (a dense root at fewer than 2 angles)".into()
                } else {
                    num(m.dnu_dtheta)
                },
                num(m.dnu_dtheta_local),
                num(m.max_dnu_goal),
                num(m.max_dnu_test),
                format!("{} / {}", num(m.f3_rms_all), num(m.f3_rms_test)),
                m.per_theta
                    .iter()
                    .map(|p| {
                        format!(
                            "{}°: {} (meas {}, t {})",
                            fmt_num(p.0),
                            if p.4.is_finite() {
                                g(p.4)
                            } else {
                                "none".into()
                            },
                            g(p.1),
                            g(p.3)
                        )
                    })
                    .collect::<Vec<_>>()
                    .join("; "),
            ]
        })
        .collect();
    (paras, head, rows)
}

/// The collisional-temperature model's χ law against χ measured directly (profile column `chi`,
/// pre-collisional velocities in the snapshots): per run with a measured χ, the law's χ at the
/// run's ν with the b fitted to the dissipation, and z = (χ_meas − χ_law)/err. The two are
/// independent: one from S γ̇/T^{3/2}, the other from pairs about to collide. None without a
/// fitted b or a run with χ.
pub fn chi_check(a: &ModelsAnalysis) -> Option<(String, Vec<String>, Vec<Vec<String>>)> {
    let b = a.models.iter().find_map(|m| match m.model {
        Model::CollisionalTemperature {
            chi: ChiLaw::Rational { b },
        } => Some(b),
        _ => None,
    })?;
    let law = ChiLaw::Rational { b };
    let mut rows = Vec::new();
    let mut z = Vec::new();
    let mut ln_ratio = Vec::new();
    for p in &a.points {
        let (Some((chi, err)), Ok(g0)) = (p.chi, kinetic::g0(p.nu, a.e_p)) else {
            continue;
        };
        let want = law.chi(p.nu, g0);
        let zi = (chi - want) / err;
        if zi.is_finite() {
            z.push(zi);
        }
        if chi > 0.0 && want > 0.0 {
            ln_ratio.push((chi / want).ln());
        }
        rows.push(vec![
            p.label.clone(),
            g(p.nu),
            format!("{} ± {}", g(chi), g(err)),
            g(want),
            if zi.is_finite() {
                format!("{zi:+.1}")
            } else {
                "–".into()
            },
            if p.train { "fit" } else { "test" }.into(),
        ]);
    }
    if rows.is_empty() {
        return None;
    }
    let rms = |x: &[f64]| (x.iter().map(|v| v * v).sum::<f64>() / x.len() as f64).sqrt();
    let para = format!(
        "The collisional temperature's χ law against χ measured directly: χ = T_c/T from the \
         normal relative velocities of approaching near-contact pairs in the snapshots (profile \
         column `chi`, bulk mean; docs/theory.md), at each run's bulk ν, with b = {} fitted to \
         the dissipation of the training θ. The two are independent measurements of the same \
         correlation. {} runs, {} with an error: RMS z = {} ({} of |z| > 2), RMS \
         ln(χ_meas/χ_law) = {} (the law's χ is off by about that fraction).",
        g(b),
        rows.len(),
        z.len(),
        if z.is_empty() {
            "–".into()
        } else {
            g(rms(&z))
        },
        z.iter().filter(|v| v.abs() > 2.0).count(),
        if ln_ratio.is_empty() {
            "–".into()
        } else {
            g(rms(&ln_ratio))
        },
    );
    let head = ["run", "bulk ν", "χ measured", "χ law", "z", "θ used for"]
        .iter()
        .map(|s| s.to_string())
        .collect();
    Some((para, head, rows))
}

/// The section's figure: (a) tan θ(ν), (b) ν(θ), (c) measured dissipation / F3.
pub fn figures(study: &StudyResults) -> Result<Vec<Figure>, ReportError> {
    let Some(a) = analyse(study) else {
        return Ok(Vec::new());
    };
    let tm = mean(&a.points.iter().map(|p| p.t).collect::<Vec<_>>());
    let base = KineticParams {
        e_p: a.e_p,
        ..Default::default()
    }
    .with_t(tm);
    let meas = |f: &dyn Fn(&BulkPoint) -> (f64, f64, f64, f64)| Series {
        label: "measured (runs)".into(),
        color: RGBColorish::BLACK,
        kind: Kind::Marker {
            shape: Shape::Circle,
            filled: true,
        },
        pts: a.points.iter().map(f).collect(),
    };
    let nu_lo = a.points.iter().map(|p| p.nu).fold(f64::INFINITY, f64::min) - 0.05;
    let nu_hi = (a.points.iter().map(|p| p.nu).fold(0.0, f64::max) + 0.02).min(0.819);
    let mut pa = Panel {
        title: format!("(a) tan θ(ν) at t = T̃/T = {}", g(tm)),
        xlabel: "bulk ν".into(),
        ylabel: "tan θ".into(),
        ..Default::default()
    };
    pa.series
        .push(meas(&|p| (p.nu, p.theta.to_radians().tan(), 0.0, p.nu_err)));
    let mut pb = Panel {
        title: "(b) bulk ν(θ): measured and predicted".into(),
        xlabel: "θ [°]".into(),
        ylabel: "bulk ν".into(),
        ..Default::default()
    };
    pb.series.push(meas(&|p| (p.theta, p.nu, p.nu_err, 0.0)));
    let mut pc = Panel {
        title: "(c) measured S γ̇/T^(3/2) over F3".into(),
        xlabel: "bulk ν".into(),
        ylabel: "ratio".into(),
        logy: true,
        ..Default::default()
    };
    for (k, m) in a.models.iter().enumerate() {
        let color = PALETTE[k % PALETTE.len()];
        let curve: Vec<(f64, f64, f64, f64)> = (0..=200)
            .filter_map(|i| {
                let nu = nu_lo + (nu_hi - nu_lo) * i as f64 / 200.0;
                m.model
                    .tan_theta(nu, &base)
                    .ok()
                    .map(|t| (nu, t, f64::NAN, f64::NAN))
            })
            .collect();
        pa.series.push(Series {
            label: m.label.clone(),
            color,
            kind: Kind::Line {
                dashed: k > 0,
                width: 2,
            },
            pts: curve,
        });
        pb.series.push(Series {
            label: m.label.clone(),
            color,
            kind: Kind::Marker {
                shape: Shape::Triangle,
                filled: false,
            },
            pts: m
                .per_theta
                .iter()
                .filter(|p| p.4.is_finite())
                .map(|p| (p.0, p.4, f64::NAN, f64::NAN))
                .collect(),
        });
        let ratio: Vec<(f64, f64, f64, f64)> = a
            .points
            .iter()
            .filter_map(|p| {
                let f3 = m.model.dissipation_at(p.nu, &base.with_t(p.t), p.r).ok()?;
                Some((p.nu, p.diss / f3, p.diss_err / f3, f64::NAN))
            })
            .collect();
        pc.series.push(Series {
            label: m.label.clone(),
            color,
            kind: Kind::Marker {
                shape: [Shape::Square, Shape::Diamond, Shape::Triangle][k % 3],
                filled: true,
            },
            pts: ratio,
        });
    }
    pc.series.push(Series {
        label: "ratio 1".into(),
        color: RGBColorish::GREY,
        kind: Kind::Line {
            dashed: true,
            width: 1,
        },
        pts: vec![
            (nu_lo, 1.0, f64::NAN, f64::NAN),
            (nu_hi, 1.0, f64::NAN, f64::NAN),
        ],
    });
    pa.legend_lower_right = true;
    let spec = FigSpec {
        rows: 1,
        cols: 3,
        size: (1500, 480),
        panels: vec![pa, pb, pc],
        ..Default::default()
    };
    Ok(vec![figures::make_figure(
        "models_theories",
        "Corrected kinetic theories",
        &format!(
            "(a) tan θ against the bulk ν of each run, with tan θ = √(F2F3)/F1 of every model at the mean measured T̃/T ({}); (b) bulk ν against θ: runs (filled) and each model's prediction at the measured T̃/T of each θ (open); (c) measured S γ̇/T^(3/2) divided by each model's F3 at the run's ν, T̃/T and T/γ̇² (1 = collapse). Constants fitted on θ = {}° and tested on θ = {}°.",
            g(tm),
            a.train_thetas.iter().map(|t| fmt_num(*t)).collect::<Vec<_>>().join(", "),
            a.test_thetas.iter().map(|t| fmt_num(*t)).collect::<Vec<_>>().join(", ")
        ),
        spec,
    )?])
}

/// Colours not in the palette.
struct RGBColorish;
impl RGBColorish {
    const BLACK: plotters::style::RGBColor = plotters::style::RGBColor(0, 0, 0);
    const GREY: plotters::style::RGBColor = plotters::style::RGBColor(110, 110, 110);
}
