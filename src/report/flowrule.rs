//! h_stop(θ) and Pouliquen's flow rule (Phys. Fluids 11, 542 (1999)) from a scan of thin layers:
//!
//! ```text
//! Fr = ū/√(g h cos θ) = β h/h_stop(θ) − γ.
//! ```
//!
//! Selected by the study's axes: the section applies when at least three depths were run at one
//! (θ, base) (a thin-layer scan such as studies/flowrule.toml); the paper grid (two depths) never.
//!
//! Per run: ū = mean of the series' `vx_mean` (mass-weighted mean velocity of the flowing disks,
//! = the depth average for a uniform density) over the averaging window; h = the measured surface
//! height; the state is the run's one steadiness classification ([`super::regime`]), so that the
//! layer table cannot contradict the Runs table:
//! - *stopped*: RMS disk speed over the last tenth of the averaging window below
//!   [`super::regime::V_STOP`] (kinetic energy per disk ≲ 5e-7 m g σ): a layer that comes to
//!   rest inside the window has stopped, whatever its mean over the window;
//! - *crystallised*: the measurement's order flag (a sliding or creeping hexagonal plug, the
//!   solid branch of a 2D monodisperse layer; neither flowing fluid nor at rest);
//! - *creeping*: still moving at the end, below [`super::regime::V_CREEP`] (neither end of a
//!   bracket, not fitted);
//! - *flowing*: every other run; *dense* when its bulk (or, for a thin layer, mean) ν ≥ 0.5.
//!
//! h_stop(θ) per base is bracketed by the thickest stopped layer and the thinnest flowing layer
//! above it: h_stop = midpoint, 1σ = half-width/√3 (uniform in the bracket); open brackets are
//! reported, not fitted. β, γ: weighted line fit of Fr against x = h/h_stop over the dense
//! flowing runs above the bracket at the θ with a closed one (x errors by effective variance), errors scaled
//! by √(χ²/dof) when larger.
//!
//! Consistency with μ(I): a Bagnold layer without slip (u ∝ h^{3/2} − (h − y)^{3/2}, uniform ν,
//! μ(I) = tan θ) has Fr = (2/5) √ν I(θ) h/σ, so μ(I) predicts Fr of each run; the ratio of the
//! measured to that Fr is listed (the flow rule's h/h_stop dependence is the same linear growth
//! in h, with β/h_stop(θ) = (2/5) √ν I(θ)).
use super::data::RunView;
use super::format::{fmt_num, g};
use super::models::Section;
use super::plot::{self as figures, FigSpec, Figure, Kind, Panel, Series, Shape, PALETTE};
use super::regime::{Regime, V_STOP};
use super::{ReportError, StudyResults};
use serde::Serialize;

/// Lowest packing fraction of a "dense" flowing layer (below: a saltating, gas-like layer).
pub const DENSE_NU: f64 = 0.5;

/// State of one layer at the end of its run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum LayerState {
    Stopped,
    Crystallised,
    Creeping,
    Flowing,
}

impl LayerState {
    /// The state a run's regime implies (the only source of it).
    pub fn of(regime: Regime) -> LayerState {
        match regime {
            Regime::Stopped => LayerState::Stopped,
            Regime::Crystallised => LayerState::Crystallised,
            Regime::Creeping => LayerState::Creeping,
            Regime::Steady
            | Regime::SlowlyDrifting
            | Regime::Accelerating
            | Regime::Decelerating
            | Regime::Unsettled
            | Regime::NotJudged => LayerState::Flowing,
        }
    }
}

/// One layer.
#[derive(Debug, Clone, Serialize)]
pub struct Layer {
    pub label: String,
    pub bc: String,
    pub theta: f64,
    pub depth: f64,
    /// Measured thickness (surface height) h [σ].
    pub h: f64,
    pub state: LayerState,
    pub ke: f64,
    pub u_mean: f64,
    pub u_err: f64,
    pub froude: f64,
    pub froude_err: f64,
    pub nu: f64,
    pub regime: String,
}

/// h_stop bracket at one (base, θ).
#[derive(Debug, Clone, Serialize)]
pub struct HStop {
    pub bc: String,
    pub theta: f64,
    /// Thickest stopped layer (NaN: none) and thinnest flowing layer above it (NaN: none).
    pub lo: f64,
    pub hi: f64,
    pub value: f64,
    pub err: f64,
}

/// Flow-rule fit of one base.
#[derive(Debug, Clone, Serialize)]
pub struct FlowRuleFit {
    pub bc: String,
    pub beta: f64,
    pub beta_err: f64,
    pub gamma: f64,
    pub gamma_err: f64,
    pub n: usize,
    pub chi2_dof: f64,
    /// Regimes of the fitted layers and how many of each: a non-steady layer's ū is the mean
    /// over a window in which it speeds up or slows down.
    pub regimes: std::collections::BTreeMap<String, usize>,
}

/// The section's analysis.
#[derive(Debug, Clone, Serialize)]
pub struct FlowRuleAnalysis {
    pub layers: Vec<Layer>,
    pub hstop: Vec<HStop>,
    pub fits: Vec<FlowRuleFit>,
    /// μ(I) = a + b I used for the consistency check, and where it comes from.
    pub mu_i: Option<(f64, f64, String)>,
    /// Per dense flowing layer: (label, measured Fr, μ(I)-predicted Fr).
    pub mu_check: Vec<(String, f64, f64)>,
}

/// Whether the study scans depths (≥ 3 depths at one θ and base).
pub fn applies(study: &StudyResults) -> bool {
    let mut groups: std::collections::BTreeMap<(String, i64), Vec<i64>> = Default::default();
    for r in &study.runs {
        groups
            .entry((r.bc.clone(), (r.theta_deg * 1e6).round() as i64))
            .or_default()
            .push((r.depth * 1e6).round() as i64);
    }
    groups.values_mut().any(|d| {
        d.sort();
        d.dedup();
        d.len() >= 3
    })
}

/// The series column over the averaging window (the whole series when it has no `phase`).
pub(crate) fn average_window(v: &RunView, name: &str) -> Vec<f64> {
    let Some(x) = v.run.series.f64(name) else {
        return Vec::new();
    };
    let Some(ph) = v.run.series.str("phase") else {
        return x.to_vec();
    };
    x.iter()
        .zip(ph)
        .filter(|(_, p)| p.as_str() == "average")
        .map(|(a, _)| *a)
        .collect()
}

/// Mean and standard error from 10 consecutive blocks (series samples are correlated).
pub(crate) fn block_mean(x: &[f64]) -> (f64, f64) {
    if x.is_empty() {
        return (f64::NAN, f64::NAN);
    }
    let m = x.iter().sum::<f64>() / x.len() as f64;
    let nb = 10.min(x.len());
    let len = x.len() / nb;
    if len == 0 || nb < 2 {
        return (m, f64::NAN);
    }
    let bm: Vec<f64> = (0..nb)
        .map(|k| x[k * len..(k + 1) * len].iter().sum::<f64>() / len as f64)
        .collect();
    let mb = bm.iter().sum::<f64>() / nb as f64;
    let var = bm.iter().map(|b| (b - mb).powi(2)).sum::<f64>() / (nb - 1) as f64;
    (m, (var / nb as f64).sqrt())
}

/// Classify every run and measure ū, Fr.
pub fn layers(study: &StudyResults) -> Vec<Layer> {
    let mut out = Vec::new();
    for r in &study.runs {
        let v = RunView::new(r);
        let ke = average_window(&v, "ke");
        let (ke_m, _) = block_mean(&ke);
        let (u, ue) = block_mean(&average_window(&v, "vx_mean"));
        let h = r.summary.surface;
        let nu = v
            .bulk("nu")
            .map(|x| x.0)
            .or_else(|| {
                // A thin layer has no bulk: the column mean below the surface.
                let (y, n) = (v.col("y")?, v.col("nu")?);
                let sel: Vec<f64> = y
                    .iter()
                    .zip(n)
                    .filter(|(y, n)| **y <= h && n.is_finite())
                    .map(|(_, n)| *n)
                    .collect();
                (!sel.is_empty()).then(|| sel.iter().sum::<f64>() / sel.len() as f64)
            })
            .unwrap_or(f64::NAN);
        let regime = v.regime().regime;
        let state = LayerState::of(regime);
        let scale = (h * r.theta_deg.to_radians().cos()).sqrt();
        out.push(Layer {
            label: v.label(),
            bc: r.bc.clone(),
            theta: r.theta_deg,
            depth: r.depth,
            h,
            state,
            ke: ke_m,
            u_mean: u,
            u_err: ue,
            froude: u / scale,
            froude_err: ue / scale,
            nu,
            regime: regime.as_str().to_string(),
        });
    }
    out.sort_by(|a, b| {
        (a.bc.as_str(), a.theta, a.depth)
            .partial_cmp(&(b.bc.as_str(), b.theta, b.depth))
            .unwrap_or(std::cmp::Ordering::Equal)
    });
    out
}

fn dense_flowing(l: &Layer) -> bool {
    l.state == LayerState::Flowing && l.nu >= DENSE_NU && l.froude.is_finite()
}

/// Brackets of h_stop per (base, θ).
pub fn hstop(layers: &[Layer]) -> Vec<HStop> {
    let mut keys: Vec<(String, f64)> = layers.iter().map(|l| (l.bc.clone(), l.theta)).collect();
    keys.sort_by(|a, b| a.partial_cmp(b).unwrap_or(std::cmp::Ordering::Equal));
    keys.dedup();
    keys.into_iter()
        .map(|(bc, th)| {
            let at: Vec<&Layer> = layers
                .iter()
                .filter(|l| l.bc == bc && (l.theta - th).abs() < 1e-9)
                .collect();
            let lo = at
                .iter()
                .filter(|l| l.state == LayerState::Stopped)
                .map(|l| l.h)
                .fold(f64::NAN, f64::max);
            let hi = at
                .iter()
                .filter(|l| l.state == LayerState::Flowing && (lo.is_nan() || l.h > lo))
                .map(|l| l.h)
                .fold(f64::NAN, f64::min);
            let (value, err) = if lo.is_finite() && hi.is_finite() {
                (0.5 * (lo + hi), 0.5 * (hi - lo) / 3f64.sqrt())
            } else {
                (f64::NAN, f64::NAN)
            };
            HStop {
                bc,
                theta: th,
                lo,
                hi,
                value,
                err,
            }
        })
        .collect()
}

/// The points of Pouliquen's rule on base `bc`: (x = h/h_stop, Fr, its error, error of x) of the
/// dense flowing layers at a θ with a closed h_stop bracket, thicker than every stopped layer at
/// that θ. The rule describes flows above h_stop; a layer that flows although a thicker one
/// stopped at the same θ (a thin, fast, sliding layer, seen on BC2) is another state and is left
/// out, as the bracket leaves it out.
fn rule_points(layers: &[Layer], hs: &[HStop], bc: &str) -> Vec<(f64, f64, f64, f64)> {
    rule_layers(layers, hs, bc)
        .into_iter()
        .map(|(l, s)| rule_point(l, s))
        .collect()
}

/// One layer's point of the rule: (x = h/h_stop, Fr, its error, error of x).
fn rule_point(l: &Layer, s: &HStop) -> (f64, f64, f64, f64) {
    let x = l.h / s.value;
    (x, l.froude, l.froude_err, x * s.err / s.value)
}

/// The layers behind [`rule_points`], each with its θ's bracket.
fn rule_layers<'a>(layers: &'a [Layer], hs: &'a [HStop], bc: &str) -> Vec<(&'a Layer, &'a HStop)> {
    layers
        .iter()
        .filter(|l| l.bc == bc && dense_flowing(l))
        .filter_map(|l| {
            let s = hs
                .iter()
                .find(|s| s.bc == bc && (s.theta - l.theta).abs() < 1e-9)?;
            (s.value.is_finite() && l.h > s.lo).then_some((l, s))
        })
        .collect()
}

/// How many of `used` layers are in each regime.
fn regime_counts(used: &[(&Layer, &HStop)]) -> std::collections::BTreeMap<String, usize> {
    let mut m = std::collections::BTreeMap::new();
    for (l, _) in used {
        *m.entry(l.regime.clone()).or_insert(0) += 1;
    }
    m
}

/// Weighted line fit y = a + b x with errors in y and in x (effective variance, 3 iterations).
fn fit_xy(pts: &[(f64, f64, f64, f64)]) -> Option<super::stats::LineFit> {
    super::stats::line_fit_xy(pts, |b| b, 1e-9)
}

/// The section's analysis, when the study scans depths.
pub fn analyse(study: &StudyResults) -> Option<FlowRuleAnalysis> {
    if !applies(study) {
        return None;
    }
    let ls = layers(study);
    let hs = hstop(&ls);
    let mut fits = Vec::new();
    let mut bcs: Vec<String> = ls.iter().map(|l| l.bc.clone()).collect();
    bcs.sort();
    bcs.dedup();
    for bc in &bcs {
        let used = rule_layers(&ls, &hs, bc);
        let pts: Vec<(f64, f64, f64, f64)> = used.iter().map(|(l, s)| rule_point(l, s)).collect();
        let distinct = pts.iter().any(|p| (p.0 - pts[0].0).abs() > 1e-9);
        if pts.len() >= 2 && distinct {
            if let Some(f) = fit_xy(&pts) {
                fits.push(FlowRuleFit {
                    bc: bc.clone(),
                    beta: f.b,
                    beta_err: f.sb,
                    gamma: -f.a,
                    gamma_err: f.sa,
                    n: f.n,
                    chi2_dof: f.chi2_dof,
                    regimes: regime_counts(&used),
                });
            }
        }
    }
    let an = super::invariants::analyse(study);
    let mu_i = an
        .mu_i
        .map(|f| {
            (
                f.a,
                f.b,
                "this study's bulk bins (invariant mu_of_I)".to_string(),
            )
        })
        .or(Some((
            0.3064,
            0.4695,
            "reports/paper (μ = 0.3064 + 0.4695 I, docs/starts.md)".to_string(),
        )));
    let mut mu_check = Vec::new();
    if let Some((a, b, _)) = &mu_i {
        for l in ls.iter().filter(|l| dense_flowing(l)) {
            let i = (l.theta.to_radians().tan() - a) / b;
            if i > 0.0 {
                mu_check.push((l.label.clone(), l.froude, 0.4 * l.nu.sqrt() * i * l.h));
            }
        }
    }
    Some(FlowRuleAnalysis {
        layers: ls,
        hstop: hs,
        fits,
        mu_i,
        mu_check,
    })
}

fn bracket(s: &HStop) -> String {
    match (s.lo.is_finite(), s.hi.is_finite()) {
        (true, true) => format!(
            "{} ± {} (between {} and {})",
            g(s.value),
            g(s.err),
            g(s.lo),
            g(s.hi)
        ),
        (false, true) => format!("< {} (no layer stopped)", g(s.hi)),
        (true, false) => format!("> {} (no fluid layer above it)", g(s.lo)),
        _ => "n/a (neither stopped nor fluid layers)".into(),
    }
}

/// The report section.
pub fn section(study: &StudyResults) -> Option<Section> {
    let a = analyse(study)?;
    let mut paras = vec![format!(
        "Thin layers scanned in depth H and θ on each base. State at the end of each run, the run's regime (one classification with the Runs table): stopped (RMS disk speed over the last tenth of the averaging window < {V_STOP} √(gσ), i.e. kinetic energy per disk ≲ 5e-7 m g σ; KE/disk below is the mean over the whole window), crystallised (ordered plug: the solid branch of a 2D monodisperse layer), creeping (still moving at the end, slower than 0.1 √(gσ)) or flowing (dense when ν ≥ {DENSE_NU}). h = measured surface height, ū = mean v_x of the disks over the averaging window, Fr = ū/√(g h cos θ). h_stop(θ) lies between the thickest stopped layer and the thinnest flowing one; fitted: Pouliquen's Fr = β h/h_stop(θ) − γ over the dense flowing layers above the thickest stopped one at θ with a closed bracket (a thinner layer that flows is another state, left out like the bracket leaves it out; errors of h_stop enter x by effective variance)."
    )];
    for f in &a.fits {
        paras.push(format!(
            "{}: β = {} ± {}, γ = {} ± {} ({} layers{}, χ²/dof {}; regimes of the fitted layers: {}{}).",
            f.bc,
            g(f.beta),
            g(f.beta_err),
            g(f.gamma),
            g(f.gamma_err),
            f.n,
            if f.n == 2 {
                ": exactly determined, errors from the points' errors only"
            } else {
                ""
            },
            // FlowRuleFit keeps χ²/dof only: the fit is weighted (effective variance).
            if f.n <= 2 { "none".to_string() } else { g(f.chi2_dof) },
            f.regimes
                .iter()
                .map(|(r, n)| format!("{n} {r}"))
                .collect::<Vec<_>>()
                .join(", "),
            if f.regimes.keys().any(|r| r != "steady" && r != "slowly drifting") {
                ": a layer that is not steady has its ū averaged over a window in which it speeds up or slows down (accelerating, decelerating) or fluctuates by more than 5 % without a significant trend (unsettled), and the fit carries that"
            } else {
                ""
            }
        ));
    }
    let mut bcs: Vec<&str> = a.layers.iter().map(|l| l.bc.as_str()).collect();
    bcs.dedup();
    for bc in bcs {
        if !a.fits.iter().any(|f| f.bc == bc) {
            paras.push(format!(
                "{bc}: flow rule not fitted (fewer than 2 dense flowing layers of different h/h_stop above a closed h_stop bracket)."
            ));
        }
    }
    if let Some((ma, mb, src)) = &a.mu_i {
        let ratios: Vec<f64> = a
            .mu_check
            .iter()
            .map(|c| c.1 / c.2)
            .filter(|x| x.is_finite())
            .collect();
        let (lo, hi) = ratios
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), &x| {
                (l.min(x), h.max(x))
            });
        paras.push(format!(
            "Consistency with μ(I) = {} + {} I ({src}): a Bagnold layer without slip has Fr = (2/5) √ν I(θ) h, i.e. β/h_stop(θ) = (2/5) √ν I(θ). Measured Fr over that prediction, dense flowing layers: {} (from {} to {}; 1 = consistent).",
            g(*ma),
            g(*mb),
            a.mu_check
                .iter()
                .map(|c| format!("{}: {}", c.0, g(c.1 / c.2)))
                .collect::<Vec<_>>()
                .join("; "),
            g(lo),
            g(hi)
        ));
    }
    // The thick-layer rheology of the paper grid, for comparison (docs/starts.md).
    let (pa, pb) = (0.3064, 0.4695);
    let paper: Vec<String> = a
        .layers
        .iter()
        .filter(|l| dense_flowing(l))
        .filter_map(|l| {
            let i = (l.theta.to_radians().tan() - pa) / pb;
            let pred = 0.4 * l.nu.sqrt() * i * l.h;
            (i > 0.0).then(|| format!("{}: {}", l.label, g(l.froude / pred)))
        })
        .collect();
    paras.push(format!(
        "The same ratio with the paper grid's μ(I) = {pa} + {pb} I (thick layers, reports/paper): {}.",
        paper.join("; ")
    ));
    paras.push("Figure: \"h_stop(θ) and the flow rule\", in the figures below.".into());
    let h1: Vec<String> = ["base", "θ [°]", "h_stop [σ]"]
        .iter()
        .map(|s| s.to_string())
        .collect();
    let r1 = a
        .hstop
        .iter()
        .map(|s| vec![s.bc.clone(), fmt_num(s.theta), bracket(s)])
        .collect();
    let h2: Vec<String> = [
        "layer", "h [σ]", "state", "regime", "KE/disk", "ū", "Fr", "ν",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    // A layer at rest keeps round-off motion (KE ~1e-24, ū ~1e-14 σ/τ): print it as zero below
    // a floor far under any flow (ū ~ 1 σ/τ), not as digits without meaning.
    let zero = |x: f64, floor: f64, text: String| {
        if x.abs() < floor {
            format!("≈ 0 (< {})", super::format::fmt_sci(floor))
        } else {
            text
        }
    };
    let r2 = a
        .layers
        .iter()
        .map(|l| {
            vec![
                l.label.clone(),
                g(l.h),
                format!("{:?}", l.state).to_lowercase(),
                l.regime.clone(),
                zero(l.ke, 1e-18, g(l.ke)),
                zero(
                    l.u_mean.abs() + l.u_err.abs(),
                    1e-9,
                    format!("{} ± {}", g(l.u_mean), g(l.u_err)),
                ),
                zero(l.froude, 1e-9, g(l.froude)),
                g(l.nu),
            ]
        })
        .collect();
    Some(Section {
        title: "h_stop(θ) and the flow rule".into(),
        paragraphs: paras,
        tables: vec![(h1, r1), (h2, r2)],
    })
}

/// Horizontal offset [°] of layer `l` among the layers of its base, θ and set depth (replicas,
/// which lie on each other): 0.02° apart, centred on θ, so that every layer is seen; 0 alone.
fn spread(layers: &[Layer], l: &Layer) -> f64 {
    let same = |o: &&Layer| o.bc == l.bc && o.theta == l.theta && o.depth == l.depth;
    let group: Vec<&Layer> = layers.iter().filter(same).collect();
    let i = group.iter().position(|o| std::ptr::eq(*o, l)).unwrap_or(0);
    0.02 * (i as f64 - (group.len() as f64 - 1.0) / 2.0)
}

/// (a) Fr against h/h_stop with the fits; (b) the layers in the (θ, h) plane with the brackets;
/// (c) measured Fr against the μ(I) prediction.
pub fn figures(study: &StudyResults) -> Result<Vec<Figure>, ReportError> {
    let Some(a) = analyse(study) else {
        return Ok(Vec::new());
    };
    let mut pa = Panel {
        title: "(a) Fr = ū/√(g h cos θ) against h/h_stop(θ)".into(),
        xlabel: "h / h_stop".into(),
        ylabel: "Fr".into(),
        ..Default::default()
    };
    let mut pb = Panel {
        title: "(b) layers: stopped, crystallised, creeping, flowing".into(),
        xlabel: "θ [°]".into(),
        ylabel: "h [σ]".into(),
        ..Default::default()
    };
    let mut pc = Panel {
        title: "(c) Fr measured against μ(I) prediction".into(),
        xlabel: "Fr from μ(I): (2/5)√ν I h".into(),
        ylabel: "Fr measured".into(),
        ..Default::default()
    };
    let mut bcs: Vec<String> = a.layers.iter().map(|l| l.bc.clone()).collect();
    bcs.dedup();
    for (k, bc) in bcs.iter().enumerate() {
        let color = PALETTE[k % PALETTE.len()];
        let pts: Vec<(f64, f64, f64, f64)> = rule_points(&a.layers, &a.hstop, bc)
            .into_iter()
            .map(|(x, y, ye, _)| (x, y, ye, f64::NAN))
            .collect();
        let xmax = pts.iter().map(|p| p.0).fold(1.0, f64::max);
        pa.series.push(Series {
            label: format!("{bc} dense flowing"),
            color,
            kind: Kind::Marker {
                shape: Shape::Circle,
                filled: true,
            },
            pts,
        });
        // A line through two points is no fit (χ² = 0 whatever the rule): drawn from three on.
        let n_pts = pa.series.last().map_or(0, |s| s.pts.len());
        if let Some(f) = a.fits.iter().find(|f| &f.bc == bc && n_pts >= 3) {
            pa.series.push(Series {
                label: format!("{bc}: β = {}, γ = {}", g(f.beta), g(f.gamma)),
                color,
                kind: Kind::Line {
                    dashed: true,
                    width: 2,
                },
                pts: vec![
                    (0.0, -f.gamma, f64::NAN, f64::NAN),
                    (xmax, f.beta * xmax - f.gamma, f64::NAN, f64::NAN),
                ],
            });
        }
        for (state, shape, filled) in [
            (LayerState::Stopped, Shape::Square, true),
            (LayerState::Crystallised, Shape::Diamond, false),
            (LayerState::Creeping, Shape::Triangle, false),
            (LayerState::Flowing, Shape::Circle, false),
        ] {
            // Small against the finest θ step of the scans (0.25°), so a base's markers stay
            // nearer their own θ than the other base's markers at the next θ; none with one base.
            let off = match (bcs.len(), k) {
                (1, _) => 0.0,
                (_, 0) => -0.05,
                _ => 0.05,
            };
            let pts: Vec<(f64, f64, f64, f64)> = a
                .layers
                .iter()
                .filter(|l| &l.bc == bc && l.state == state)
                .map(|l| {
                    (
                        l.theta + off + spread(&a.layers, l),
                        l.h,
                        f64::NAN,
                        f64::NAN,
                    )
                })
                .collect();
            if !pts.is_empty() {
                pb.series.push(Series {
                    label: format!("{bc} {}", format!("{state:?}").to_lowercase()),
                    color,
                    kind: Kind::Marker { shape, filled },
                    pts,
                });
            }
        }
        let cpts: Vec<(f64, f64, f64, f64)> = a
            .mu_check
            .iter()
            .filter(|c| c.0.ends_with(bc.as_str()))
            .map(|c| (c.2, c.1, f64::NAN, f64::NAN))
            .collect();
        pc.series.push(Series {
            label: bc.clone(),
            color,
            kind: Kind::Marker {
                shape: Shape::Triangle,
                filled: true,
            },
            pts: cpts,
        });
    }
    let measured = pc.series.iter().any(|s| !s.pts.is_empty());
    pc.empty_note = "no data: no dense flowing layer with a μ(I) prediction".into();
    let m = a
        .mu_check
        .iter()
        .flat_map(|c| [c.1, c.2])
        .filter(|x| x.is_finite())
        .fold(1.0, f64::max);
    // Without a measured point the line alone would read as a result: the panel says "no data".
    pc.series.retain(|s| !s.pts.is_empty());
    pc.series.push(Series {
        label: if measured { "equal" } else { "" }.into(),
        color: plotters::style::RGBColor(110, 110, 110),
        kind: Kind::Line {
            dashed: true,
            width: 1,
        },
        pts: if measured {
            vec![(0.0, 0.0, f64::NAN, f64::NAN), (m, m, f64::NAN, f64::NAN)]
        } else {
            Vec::new()
        },
    });
    let spec = FigSpec {
        rows: 1,
        cols: 3,
        size: (1500, 480),
        panels: vec![pa, pb, pc],
        ..Default::default()
    };
    Ok(vec![figures::make_figure(
        "flowrule",
        "h_stop(θ) and the flow rule",
        "(a) Froude number of the dense flowing layers against h/h_stop(θ) (θ with a closed h_stop bracket), with Pouliquen's line β h/h_stop − γ fitted per base; (b) every layer in the (θ, h) plane: stopped (filled squares), crystallised (open diamonds), creeping (open triangles), flowing (open circles), with two bases BC1 shifted 0.05° left and BC2 0.05° right, the layers of one θ and height (replicas) side by side 0.02° apart; Pouliquen's line is drawn only through three or more points; (c) measured Fr against (2/5)√ν I(θ) h from μ(I).",
        spec,
    )?])
}

#[cfg(test)]
mod tests {
    use super::*;

    fn layer(bc: &str, theta: f64, h: f64, state: LayerState, nu: f64, fr: f64) -> Layer {
        Layer {
            label: format!("{bc} {theta} {h}"),
            bc: bc.into(),
            theta,
            depth: h,
            h,
            state,
            ke: if state == LayerState::Stopped {
                0.0
            } else {
                1.0
            },
            u_mean: fr,
            u_err: 0.01,
            froude: fr,
            froude_err: 0.01,
            nu,
            regime: "steady".into(),
        }
    }

    #[test]
    fn a_thin_layer_flowing_below_a_stopped_one_is_not_a_point_of_the_rule() {
        use LayerState::*;
        // The shape of BC2 at 18.5° in reports/flowrule: a fast thin layer (h 4.4, ν 0.52), two
        // thicker stopped ones, a thick flowing one; at 24° nothing stopped (open bracket).
        let ls = vec![
            layer("BC2", 18.5, 4.4, Flowing, 0.52, 0.49),
            layer("BC2", 18.5, 4.9, Stopped, 0.78, 0.0),
            layer("BC2", 18.5, 7.3, Stopped, 0.90, 0.0),
            layer("BC2", 18.5, 13.0, Flowing, 0.75, 0.98),
            layer("BC2", 24.0, 18.0, Flowing, 0.70, 1.5),
        ];
        let hs = hstop(&ls);
        let at = |th: f64| hs.iter().find(|s| s.theta == th).unwrap();
        // Bracket: thickest stopped 7.3, thinnest flowing above it 13.0 (not 4.4);
        // h_stop = midpoint, 1σ = half-width/√3.
        let s = at(18.5);
        assert_eq!((s.lo, s.hi), (7.3, 13.0));
        assert!((s.value - 10.15).abs() < 1e-12);
        assert!((s.err - 2.85 / 3f64.sqrt()).abs() < 1e-12);
        assert!(at(24.0).value.is_nan(), "open bracket: no h_stop");
        // The rule's points: only the layer above the bracket.
        let rl = rule_layers(&ls, &hs, "BC2");
        assert_eq!(rl.len(), 1);
        assert_eq!((rl[0].0.h, rl[0].1.theta), (13.0, 18.5));
        let pts = rule_points(&ls, &hs, "BC2");
        assert_eq!(pts.len(), 1, "{pts:?}");
        let x = 13.0 / 10.15;
        assert!((pts[0].0 - x).abs() < 1e-12 && pts[0].1 == 0.98);
        assert!((pts[0].3 - x * s.err / s.value).abs() < 1e-12);
        assert!(rule_points(&ls, &hs, "BC1").is_empty());
    }

    /// `t` with its `ke` column replaced by `f(i, n)` (sample i of n; the synthetic series is
    /// all averaging window).
    fn with_ke(t: &crate::table::Table, f: &dyn Fn(usize, usize) -> f64) -> crate::table::Table {
        use crate::table::{Column, Table};
        assert!(
            t.get("phase").is_none(),
            "the synthetic series changed: add a phase filter"
        );
        let n = t.n_rows();
        let mut out = Table::new();
        for (name, c) in t.columns() {
            let c = if name == "ke" {
                Column::F64((0..n).map(|i| f(i, n)).collect())
            } else {
                c.clone()
            };
            out.push(name, c).unwrap();
        }
        out
    }

    #[test]
    fn a_layer_that_comes_to_rest_inside_the_window_is_stopped_as_its_regime_says() {
        use crate::report::synthetic::{synthetic_study, SynthOptions};
        let mut st = synthetic_study(&SynthOptions::paper_like());
        assert!(st.runs.len() >= 3);
        // Run 0: flowing in the first half of the averaging window (ke = 0.05 m g σ per disk),
        // at rest in the second: its window mean (0.025) is far above any "mean KE" threshold,
        // but it has stopped. Run 1: still moving at the end at √(2·1e-3) ≈ 0.045 √(gσ),
        // creeping. Run 2: as synthesised (a steady flow).
        st.runs[0].series = with_ke(&st.runs[0].series, &|i, n| {
            if i < n / 2 {
                0.05
            } else {
                0.0
            }
        });
        st.runs[1].series = with_ke(&st.runs[1].series, &|_, _| 1e-3);
        let ls = layers(&st);
        let state_of = |key: &str| {
            let r = st.runs.iter().find(|r| r.key == key).unwrap();
            let l = ls
                .iter()
                .find(|l| l.label == RunView::new(r).label())
                .unwrap();
            (l.state, l.regime.clone(), l.ke)
        };
        let (s0, g0, ke0) = state_of(&st.runs[0].key);
        assert_eq!((s0, g0.as_str()), (LayerState::Stopped, "stopped"));
        assert!(
            ke0 > 0.02,
            "window-mean KE {ke0}: the old mean-KE rule would say flowing"
        );
        let (s1, g1, _) = state_of(&st.runs[1].key);
        assert_eq!((s1, g1.as_str()), (LayerState::Creeping, "creeping"));
        let (s2, g2, _) = state_of(&st.runs[2].key);
        assert_eq!(s2, LayerState::Flowing, "regime {g2}");
        // Every layer's state is the one its regime implies.
        for r in &st.runs {
            let l = ls
                .iter()
                .find(|l| l.label == RunView::new(r).label())
                .unwrap();
            assert_eq!(l.state, LayerState::of(RunView::new(r).regime().regime));
        }
    }

    #[test]
    fn the_fit_recovers_an_exact_flow_rule() {
        // Fr = 0.4 x − 0.2 exactly at five x with equal errors: the fit's slope is β = 0.4 and
        // its intercept −γ = −0.2 (to round-off), with or without errors in x.
        for ex in [0.0, 0.05] {
            let pts: Vec<(f64, f64, f64, f64)> = [1.2, 1.6, 2.0, 2.8, 4.0]
                .iter()
                .map(|&x| (x, 0.4 * x - 0.2, 0.01, ex))
                .collect();
            let f = fit_xy(&pts).unwrap();
            assert!(
                (f.b - 0.4).abs() < 1e-12 && (f.a + 0.2).abs() < 1e-12,
                "{f:?}"
            );
        }
    }
}
