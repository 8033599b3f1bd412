//! How fast a run's mean velocity relaxes to its final value, and what is left of the relaxation
//! when averaging begins. The steadiness rule accepts a window when its drift is within its
//! noise, which a slow relaxation can pass while still biasing the window's mean; a fitted
//! e-folding time says by how many of them the averaging started after the start.
//!
//! Model: ⟨v_x⟩(t) = v∞ + Δ e^{−t/τ_r} over the whole stored record, t from its first sample,
//! least squares on block means. For each τ_r the model is linear in (v∞, Δ); τ_r is found by a
//! log-spaced scan and a golden-section refinement of the residual sum of squares (RSS). Its 1σ
//! interval is where RSS ≤ RSS_min + s² (Δχ² = 1 with the other two parameters profiled out),
//! s² = RSS_min/(n − 3) inflated by (1 + ρ)/(1 − ρ) for the lag-1 autocorrelation ρ of the
//! residuals (an AR(1) effective sample size, e.g. Bayley & Hammersley 1946): a rough error,
//! since block means of a flow with swings of τ_int ≈ 300 τ are not independent.
use super::data::RunView;
use super::format::{fmt_num, sig};
use super::{RunResult, StudyResults};

/// Block means the fit uses at most: 10 000 τ in blocks of 25 τ, finer than any relaxation the
/// steadiness rule (checks every 50 τ) could miss.
const MAX_BLOCKS: usize = 400;
/// Points of the log-spaced scan of τ_r.
const SCAN: usize = 160;
/// Relaxation is resolved when the exponential lowers the RSS of a constant by more than this
/// many s² (a 3σ improvement).
const MIN_GAIN: f64 = 9.0;

/// The fitted relaxation of one record.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Relaxation {
    /// τ_r within the record, with its 1σ interval (`hi` infinite: not bounded above).
    Fitted {
        tau: f64,
        lo: f64,
        hi: f64,
        v_inf: f64,
        delta: f64,
    },
    /// No relaxation resolved: a constant fits as well within the noise, or τ_r runs to the
    /// scan's ends (faster than a block, or slower than the record).
    Unresolved,
}

impl Relaxation {
    /// |Δ| e^{−t/τ_r}: what is left of the relaxation at time `t` after the record's start.
    pub fn gap_at(&self, t: f64) -> Option<f64> {
        match *self {
            Relaxation::Fitted { tau, delta, .. } => Some(delta.abs() * (-t / tau).exp()),
            Relaxation::Unresolved => None,
        }
    }
}

/// (RSS, v∞, Δ) of the fit v = v∞ + Δ e^{−t/τ}.
fn linear(t: &[f64], v: &[f64], tau: f64) -> (f64, f64, f64) {
    let n = t.len() as f64;
    let e: Vec<f64> = t.iter().map(|t| (-t / tau).exp()).collect();
    let me = e.iter().sum::<f64>() / n;
    let mv = v.iter().sum::<f64>() / n;
    let (mut see, mut sev) = (0.0, 0.0);
    for (ei, vi) in e.iter().zip(v) {
        see += (ei - me) * (ei - me);
        sev += (ei - me) * (vi - mv);
    }
    let b = if see > 0.0 { sev / see } else { 0.0 };
    let a = mv - b * me;
    let rss = e
        .iter()
        .zip(v)
        .map(|(ei, vi)| (vi - a - b * ei).powi(2))
        .sum();
    (rss, a, b)
}

/// Means of at most [`MAX_BLOCKS`] consecutive blocks of equal sample count: (t, v).
fn blocks(t: &[f64], v: &[f64]) -> (Vec<f64>, Vec<f64>) {
    let len = t.len().div_ceil(MAX_BLOCKS).max(1);
    let mean = |x: &[f64]| x.iter().sum::<f64>() / x.len() as f64;
    t.chunks(len)
        .zip(v.chunks(len))
        .filter(|(a, _)| a.len() == len)
        .map(|(a, b)| (mean(a), mean(b)))
        .unzip()
}

/// Fit of a record sampled at times `t` (any origin; shifted to its first sample).
pub fn fit(t: &[f64], v: &[f64]) -> Relaxation {
    let ok: Vec<(f64, f64)> = t
        .iter()
        .zip(v)
        .filter(|(a, b)| a.is_finite() && b.is_finite())
        .map(|(a, b)| (*a, *b))
        .collect();
    if ok.len() < 20 {
        return Relaxation::Unresolved;
    }
    let t0 = ok[0].0;
    let (ts, vs): (Vec<f64>, Vec<f64>) = ok.iter().map(|(a, b)| (a - t0, *b)).unzip();
    let (t, v) = blocks(&ts, &vs);
    let n = t.len();
    if n < 10 {
        return Relaxation::Unresolved;
    }
    let span = t[n - 1] - t[0];
    let step = (t[n - 1] - t[0]) / (n - 1) as f64;
    if !(span > 0.0 && step > 0.0) {
        return Relaxation::Unresolved;
    }
    // From one block to three record lengths: beyond, e^{−t/τ} is a straight line over the record.
    let (l0, l1) = (step.ln(), (3.0 * span).ln());
    let grid: Vec<f64> = (0..SCAN)
        .map(|i| (l0 + (l1 - l0) * i as f64 / (SCAN - 1) as f64).exp())
        .collect();
    let rss: Vec<f64> = grid.iter().map(|&tau| linear(&t, &v, tau).0).collect();
    let imin = (0..SCAN)
        .min_by(|&a, &b| rss[a].total_cmp(&rss[b]))
        .expect("non-empty scan");
    if imin == 0 || imin == SCAN - 1 {
        return Relaxation::Unresolved;
    }
    // Golden section on ln τ between the neighbours of the scan's minimum.
    let f = |l: f64| linear(&t, &v, l.exp()).0;
    let (mut a, mut b) = (grid[imin - 1].ln(), grid[imin + 1].ln());
    let g = (5f64.sqrt() - 1.0) / 2.0;
    for _ in 0..60 {
        let (c, d) = (b - g * (b - a), a + g * (b - a));
        if f(c) < f(d) {
            b = d;
        } else {
            a = c;
        }
    }
    let tau = ((a + b) / 2.0).exp();
    let (rss_min, v_inf, delta) = linear(&t, &v, tau);
    let mv = v.iter().sum::<f64>() / n as f64;
    let rss_const: f64 = v.iter().map(|x| (x - mv).powi(2)).sum();
    // Noise per block mean, inflated for correlated residuals.
    let res: Vec<f64> = t
        .iter()
        .zip(&v)
        .map(|(ti, vi)| vi - v_inf - delta * (-ti / tau).exp())
        .collect();
    let r0: f64 = res.iter().map(|r| r * r).sum();
    let r1: f64 = res.windows(2).map(|w| w[0] * w[1]).sum();
    let rho = if r0 > 0.0 {
        (r1 / r0).clamp(0.0, 0.99)
    } else {
        0.0
    };
    let s2 = rss_min / (n - 3) as f64 * (1.0 + rho) / (1.0 - rho);
    if !(s2 > 0.0) || rss_const - rss_min < MIN_GAIN * s2 {
        return Relaxation::Unresolved;
    }
    let level = rss_min + s2;
    // The interval's ends: first scan point outside it on each side, then bisection on ln τ.
    let edge = |inner: f64, outer: Option<f64>| -> f64 {
        let Some(outer) = outer else {
            return f64::NAN;
        };
        let (mut i, mut o) = (inner.ln(), outer.ln());
        for _ in 0..50 {
            let m = (i + o) / 2.0;
            if f(m) <= level {
                i = m;
            } else {
                o = m;
            }
        }
        ((i + o) / 2.0).exp()
    };
    let below = grid
        .iter()
        .rev()
        .copied()
        .find(|&g| g < tau && f(g.ln()) > level);
    let above = grid.iter().copied().find(|&g| g > tau && f(g.ln()) > level);
    let lo = edge(tau, below);
    let hi = edge(tau, above);
    Relaxation::Fitted {
        tau,
        lo: if lo.is_nan() { 0.0 } else { lo },
        hi: if hi.is_nan() { f64::INFINITY } else { hi },
        v_inf,
        delta,
    }
}

/// A run's relaxation of mean v_x, and what it left when averaging began.
pub struct RunRelaxation {
    /// Over the whole record: how long the flow took to settle.
    pub fit: Relaxation,
    /// Over the window and as long a stretch before it: what is left near the window, from
    /// which the gap and the bias below are computed.
    pub local: Relaxation,
    /// Start of the averaging after the record's start [τ].
    pub start: f64,
    /// The locally fitted gap at the start relative to |v∞|.
    pub rel_gap: Option<f64>,
    /// The same gap in standard errors of the window's mean v_x (10 blocks).
    pub sigma_gap: Option<f64>,
    /// What the fitted relaxation adds to the window's mean, Δ τ_r (e^{−t_a/τ_r} − e^{−t_e/τ_r})
    /// / (t_e − t_a) over the window [t_a, t_e], in standard errors of that mean.
    pub sigma_bias: Option<f64>,
    /// The same relative to |v∞|.
    pub rel_bias: Option<f64>,
}

/// [`RunRelaxation`] of a run; None without a stored series or an averaging phase.
pub fn of_run(run: &RunResult) -> Option<RunRelaxation> {
    let v = RunView::new(run);
    let (t, u) = (run.series.f64("t")?, run.series.f64("vx_mean")?);
    let ta = v.transient()?.length;
    let t0 = t.iter().copied().find(|x| x.is_finite())?;
    let te = t.iter().copied().rfind(|x| x.is_finite())?;
    let whole = fit(t, u);
    // The bias near the window from the window and as long a stretch before it: a single
    // exponential over the whole record is set by the transient's large early part and can
    // miss a tail that settles faster (paper 20° H = 100 BC2: 86 → 57 √(gσ), flat in its window).
    let from = ta - (te - ta);
    let (tl, ul): (Vec<f64>, Vec<f64>) = t
        .iter()
        .zip(u)
        .filter(|(x, _)| **x >= from)
        .map(|(x, y)| (*x, *y))
        .unzip();
    let local = fit(&tl, &ul);
    let tl0 = tl.first().copied().unwrap_or(t0);
    let (start, end) = (ta - tl0, te - tl0);
    let gap = local.gap_at(start);
    let (v_inf, bias) = match local {
        Relaxation::Fitted {
            v_inf, delta, tau, ..
        } if end > start => (
            v_inf,
            delta.abs() * tau * ((-start / tau).exp() - (-end / tau).exp()) / (end - start),
        ),
        _ => (f64::NAN, f64::NAN),
    };
    let (_, se) = super::flowrule::block_mean(&super::flowrule::average_window(&v, "vx_mean"));
    let finite = |x: f64| Some(x).filter(|x| x.is_finite());
    Some(RunRelaxation {
        fit: whole,
        local,
        start: ta - t0,
        rel_gap: gap.and_then(|g| finite(g / v_inf.abs())),
        sigma_gap: gap.and_then(|g| finite(g / se)),
        sigma_bias: finite(bias / se),
        rel_bias: finite(bias / v_inf.abs()),
    })
}

/// A fit as JSON: `{"tau", "lo", "hi", "v_inf", "delta"}` [τ, √(gσ)] (`hi` null: unbounded), or
/// null when not resolved.
fn fit_json(r: &Relaxation) -> serde_json::Value {
    use super::format::num;
    match *r {
        Relaxation::Fitted {
            tau,
            lo,
            hi,
            v_inf,
            delta,
        } => {
            serde_json::json!({"tau": num(tau), "lo": num(lo), "hi": num(hi), "v_inf": num(v_inf), "delta": num(delta)})
        }
        Relaxation::Unresolved => serde_json::Value::Null,
    }
}

/// summary.json `runs[].relaxation`: both fits, the start of averaging after the record's start,
/// and the local fit's gap at that start and bias of the window's mean (relative to |v∞|, and in
/// standard errors of the window's mean).
pub fn to_json(x: &RunRelaxation) -> serde_json::Value {
    use super::format::num;
    let opt = |v: Option<f64>| v.map_or(serde_json::Value::Null, num);
    serde_json::json!({
        "whole_record": fit_json(&x.fit),
        "near_window": fit_json(&x.local),
        "average_start": num(x.start),
        "gap_rel": opt(x.rel_gap),
        "gap_sigma": opt(x.sigma_gap),
        "bias_rel": opt(x.rel_bias),
        "bias_sigma": opt(x.sigma_bias),
        "biased": is_biased(x),
        "unchecked": is_unchecked(x),
    })
}

/// τ_r as text: "420 τ (370–480 τ)", the interval's open end as "> …" or "< …".
pub fn tau_text(r: &Relaxation) -> String {
    match *r {
        Relaxation::Fitted { tau, lo, hi, .. } => {
            let range = match (lo > 0.0, hi.is_finite()) {
                (true, true) => format!("{}–{} τ", sig(lo), sig(hi)),
                (true, false) => format!("> {} τ", sig(lo)),
                (false, true) => format!("< {} τ", sig(hi)),
                (false, false) => "unbounded".into(),
            };
            format!("{} τ (1σ: {range})", sig(tau))
        }
        Relaxation::Unresolved => "not resolved".into(),
    }
}

/// The fitted gap at the start of averaging and what it adds to the window's mean, as text:
/// "gap at the start 1.3 % of v∞, in the window's mean 0.1 % (0.9σ)".
pub fn gap_text(r: &RunRelaxation) -> String {
    let Some(p) = r.rel_gap else {
        return "no relaxation fitted".into();
    };
    let mut s = format!("gap at the start {} % of v∞", sig(100.0 * p));
    if let Some(b) = r.rel_bias {
        s += &format!(", in the window's mean {} %", sig(100.0 * b));
        if let Some(z) = r.sigma_bias {
            s += &format!(" ({}σ)", sig(z));
        }
    }
    s
}

/// What the fitted relaxation adds to a window's mean, above this many standard errors of that
/// mean, biases it beyond its error bar.
pub const BIASED_SIGMA: f64 = 2.0;

/// The relaxation of each run the fits use (steady or slowly drifting) that stored a series,
/// with its label.
fn usable(study: &StudyResults) -> Vec<(String, RunRelaxation)> {
    study
        .runs
        .iter()
        .filter(|r| super::regime::classify_run(r).regime.usable())
        .filter_map(|r| Some((RunView::new(r).label(), of_run(r)?)))
        .collect()
}

fn tau_of(x: &Relaxation) -> f64 {
    match *x {
        Relaxation::Fitted { tau, .. } => tau,
        Relaxation::Unresolved => f64::NAN,
    }
}

fn is_biased(x: &RunRelaxation) -> bool {
    x.sigma_bias.is_some_and(|g| g > BIASED_SIGMA)
}

/// Averaging that began within this many whole-record τ_r leaves e^{−2} ≈ 14 % of the initial
/// gap, which a near-window stretch too short to resolve it would not show.
const EARLY_TAUS: f64 = 2.0;

/// Averaging began within [`EARLY_TAUS`] of the whole-record relaxation, and the stretch near the
/// window is too short (or too noisy) to resolve what is left: the bias is unknown, not zero
/// (flowrule 24° H = 5 BC2: τ_r = 1000 τ, a 200 τ window from 800 τ).
fn is_unchecked(x: &RunRelaxation) -> bool {
    matches!(x.local, Relaxation::Unresolved)
        && matches!(x.fit, Relaxation::Fitted { tau, .. } if x.start < EARLY_TAUS * tau)
}

/// "0.36–2.1", or one value when both ends print alike.
fn range_text(v: impl Iterator<Item = f64>) -> String {
    let v: Vec<f64> = v.filter(|x| x.is_finite()).collect();
    let lo = v.iter().cloned().fold(f64::INFINITY, f64::min);
    let hi = v.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
    if sig(lo) == sig(hi) {
        sig(lo)
    } else {
        format!("{}–{}", sig(lo), sig(hi))
    }
}

/// For the findings box: the usable runs whose window mean v_x the local fit finds biased by
/// more than [`BIASED_SIGMA`], with the range of that bias. None when there are none.
pub fn biased_line(study: &StudyResults) -> Option<String> {
    let all = usable(study);
    let biased: Vec<&(String, RunRelaxation)> = all.iter().filter(|(_, x)| is_biased(x)).collect();
    let unchecked = all.iter().filter(|(_, x)| is_unchecked(x)).count();
    let mut s = String::new();
    if let Some(worst) = biased.iter().max_by(|a, b| {
        a.1.rel_bias
            .unwrap_or(0.0)
            .total_cmp(&b.1.rel_bias.unwrap_or(0.0))
    }) {
        s += &format!(
            "⟨v_x⟩ was still relaxing when averaging began in {} of {} usable runs: fitted near the window (the window and as long a stretch before it), the relaxation adds {} % of v∞ to their window means, {}σ of those means' within-run errors (most: {}). Their mean velocities, and the profiles averaged over the same windows, carry that bias.",
            biased.len(),
            all.len(),
            range_text(biased.iter().map(|(_, x)| 100.0 * x.rel_bias.unwrap_or(f64::NAN))),
            range_text(biased.iter().map(|(_, x)| x.sigma_bias.unwrap_or(f64::NAN))),
            worst.0
        );
    }
    if unchecked > 0 {
        if !s.is_empty() {
            s += " ";
        }
        s += &format!(
            "{unchecked} usable run(s) began averaging within {} τ_r of their relaxation, with too short a stretch near the window to say what is left: their bias is not known.",
            fmt_num(EARLY_TAUS)
        );
    }
    (!s.is_empty()).then(|| s + " The paragraph on relaxation under \"Runs\" has every run.")
}

/// One paragraph on the relaxation of the runs the fits use (steady or slowly drifting): the
/// median and largest τ_r of the whole record, after how many τ_r averaging began, and the runs
/// whose local fit leaves more than [`BIASED_SIGMA`] in the window's mean. None when no usable
/// run has a series.
pub fn note(study: &StudyResults) -> Option<String> {
    let all = usable(study);
    if all.is_empty() {
        return None;
    }
    let fitted: Vec<&(String, RunRelaxation)> = all
        .iter()
        .filter(|(_, x)| matches!(x.fit, Relaxation::Fitted { .. }))
        .collect();
    let unresolved = all.len() - fitted.len();
    let mut s = "Relaxation of ⟨v_x⟩(t), fitted by v∞ + Δ e^{−t/τ_r} (block means; 1σ from Δχ² = 1, widened for correlated residuals; docs/report.md)".to_string();
    if fitted.is_empty() {
        s += &format!(": over the whole record no run shows a resolved relaxation ({unresolved} flat within the noise, or faster than a block).");
    } else {
        let mut taus: Vec<f64> = fitted.iter().map(|(_, x)| tau_of(&x.fit)).collect();
        taus.sort_by(f64::total_cmp);
        let (slow_l, slow) = fitted
            .iter()
            .max_by(|a, b| tau_of(&a.1.fit).total_cmp(&tau_of(&b.1.fit)))
            .expect("non-empty");
        let ratio = |x: &RunRelaxation| x.start / tau_of(&x.fit);
        let mut ratios: Vec<f64> = fitted.iter().map(|(_, x)| ratio(x)).collect();
        ratios.sort_by(f64::total_cmp);
        let (early_l, early) = fitted
            .iter()
            .min_by(|a, b| ratio(&a.1).total_cmp(&ratio(&b.1)))
            .expect("non-empty");
        s += &format!(
            ". Over the whole record: τ_r median {} τ over {} run(s), largest {} ({slow_l}); averaging began after a median {} τ_r, the fewest {} τ_r ({early_l})",
            sig(super::replicas::median_sorted(&taus)),
            fitted.len(),
            tau_text(&slow.fit),
            sig(super::replicas::median_sorted(&ratios)),
            sig(ratio(early)),
        );
        if unresolved > 0 {
            s += &format!("; {unresolved} run(s) without a resolved relaxation (flat within the noise, or faster than a block)");
        }
        s += ".";
    }
    let biased: Vec<String> = all
        .iter()
        .filter(|(_, x)| is_biased(x))
        .map(|(l, x)| format!("{l} ({})", gap_text(x)))
        .collect();
    let unchecked: Vec<String> = all
        .iter()
        .filter(|(_, x)| is_unchecked(x))
        .map(|(l, x)| {
            format!(
                "{l} (τ_r = {}, averaging from {} τ_r)",
                tau_text(&x.fit),
                sig(x.start / tau_of(&x.fit))
            )
        })
        .collect();
    if !unchecked.is_empty() {
        s += &format!(
            " {} run(s) began averaging within {} τ_r of their whole-record relaxation, and the stretch near the window is too short to resolve what is left: their bias is not known, rather than zero: {}.",
            unchecked.len(),
            fmt_num(EARLY_TAUS),
            unchecked.join("; ")
        );
    }
    if biased.is_empty() {
        s += &format!(" Fitted near each window (the window and as long a stretch before it), what the relaxation adds to the window's mean v_x is within {}σ of that mean's error in every run.", fmt_num(BIASED_SIGMA));
    } else {
        s += &format!(
            " Fitted near each window (the window and as long a stretch before it), the relaxation adds more than {}σ of its error to the window's mean v_x in {} run(s), whose windows start too early for that error bar: {}.",
            fmt_num(BIASED_SIGMA),
            biased.len(),
            biased.join("; ")
        );
    }
    Some(s)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A deterministic noise of unit variance (a fixed LCG), so the test needs no seed crate.
    fn noise(n: usize, seed: u64) -> Vec<f64> {
        let mut s = seed;
        (0..n)
            .map(|_| {
                // Sum of 12 uniforms − 6: near-Gaussian with unit variance.
                (0..12)
                    .map(|_| {
                        s = s
                            .wrapping_mul(6364136223846793005)
                            .wrapping_add(1442695040888963407);
                        (s >> 11) as f64 / (1u64 << 53) as f64
                    })
                    .sum::<f64>()
                    - 6.0
            })
            .collect()
    }

    #[test]
    fn an_exponential_approach_gives_back_its_time_within_its_error() {
        // v = 40 − 30 e^{−t/400} sampled every 0.5 τ over 6000 τ, white noise 2 per sample:
        // each of the 400 block means (30 samples) has noise 2/√30 ≈ 0.37, against a gap of 30.
        let t: Vec<f64> = (0..12000).map(|i| i as f64 * 0.5).collect();
        let z = noise(t.len(), 1);
        let v: Vec<f64> = t
            .iter()
            .zip(&z)
            .map(|(t, z)| 40.0 - 30.0 * (-t / 400.0).exp() + 2.0 * z)
            .collect();
        let Relaxation::Fitted {
            tau,
            lo,
            hi,
            v_inf,
            delta,
        } = fit(&t, &v)
        else {
            panic!("not resolved");
        };
        // Within 3σ of the truth (the interval is ±1σ), and the interval is not empty.
        assert!(lo < tau && tau < hi, "{lo} {tau} {hi}");
        assert!(
            (tau - 400.0).abs() < 3.0 * (hi - lo) / 2.0,
            "{tau} [{lo}, {hi}]"
        );
        assert!((hi - lo) / tau < 0.1, "{lo} {hi}");
        assert!((v_inf - 40.0).abs() < 0.2 && (delta + 30.0).abs() < 1.0);
        // What is left after 3 τ_r: 30 e^{−3} ≈ 1.49.
        let Some(g) = fit(&t, &v).gap_at(1200.0) else {
            panic!()
        };
        assert!((g - 1.494).abs() < 0.15, "{g}");
    }

    #[test]
    fn correlated_noise_widens_the_interval_to_its_scatter() {
        // AR(1) noise of unit variance and correlation time 50 τ: neighbouring block means
        // (15 τ) correlate with ρ ≈ 0.74, so the uncorrected s² would be ~6.7× too small and the
        // RMS of (τ − τ_true)/σ over seeds ≈ 2.6. Corrected it should be ≈ 1; 20 seeds give it to
        // ±16 %, and [0.6, 1.6] leaves room for the AR(1) model's own approximation.
        let t: Vec<f64> = (0..12000).map(|i| i as f64 * 0.5).collect();
        let a = (-1.0f64 / 100.0).exp();
        let mut z2 = Vec::new();
        for seed in 1..=20u64 {
            let w = noise(t.len(), seed);
            let mut z = vec![0.0; w.len()];
            for i in 1..w.len() {
                z[i] = a * z[i - 1] + (1.0 - a * a).sqrt() * w[i];
            }
            let v: Vec<f64> = t
                .iter()
                .zip(&z)
                .map(|(t, z)| 40.0 - 30.0 * (-t / 400.0).exp() + 2.0 * z)
                .collect();
            let Relaxation::Fitted { tau, lo, hi, .. } = fit(&t, &v) else {
                panic!("seed {seed}: not resolved");
            };
            z2.push(((tau - 400.0) / ((hi - lo) / 2.0)).powi(2));
        }
        let rms = (z2.iter().sum::<f64>() / z2.len() as f64).sqrt();
        assert!((0.6..1.6).contains(&rms), "RMS z = {rms}");
    }

    #[test]
    fn a_run_that_starts_averaging_at_two_relaxation_times_carries_the_analytic_bias() {
        use crate::report::synthetic::{synthetic_study, SynthOptions};
        use crate::table::Table;
        // v = 10 − 2 e^{−t/300}, transient 0–600 τ (2 τ_r), window 600–1600 τ, noise 0.05 per
        // 0.5 τ sample. The window mean's bias is 2·300·(e^{−2} − e^{−16/3})/1000 = 0.0783,
        // 0.78 % of v∞; the fitted one should agree within the fit's error on τ_r and Δ (~10 %).
        let mut st = synthetic_study(&SynthOptions::default());
        let r = &mut st.runs[0];
        let t: Vec<f64> = (0..3200).map(|i| i as f64 * 0.5).collect();
        let z = noise(t.len(), 2);
        let v: Vec<f64> = t
            .iter()
            .zip(&z)
            .map(|(t, z)| 10.0 - 2.0 * (-t / 300.0).exp() + 0.05 * z)
            .collect();
        let mut series = Table::new();
        series
            .push_str(
                "phase",
                t.iter()
                    .map(|&t| if t < 600.0 { "transient" } else { "average" }.to_string())
                    .collect(),
            )
            .unwrap();
        series.push_f64("t", t).unwrap();
        series.push_f64("vx_mean", v).unwrap();
        r.series = series;
        r.spec_json = r#"{"run":{"transient":"auto","transient_max":3000}}"#.into();
        let x = of_run(r).expect("a series with an averaging phase");
        assert!((x.start - 600.0).abs() < 1e-9);
        let rel = x.rel_bias.unwrap();
        assert!((rel - 0.00783).abs() < 0.1 * 0.00783, "{rel}");
        // The window mean's 10-block error is set by the trend itself (block means from 0.27 to
        // 0.01 below v∞: scatter ≈ 0.08, error ≈ 0.08/√10), so the bias is ≈ 3σ, flagged (> 2σ).
        let z = x.sigma_bias.unwrap();
        assert!(z > BIASED_SIGMA && z < 5.0, "{z}");
        assert!(
            gap_text(&x).starts_with("gap at the start 2.7 % of v∞"),
            "{}",
            gap_text(&x)
        );
        // summary.json carries the same numbers.
        let j = to_json(&x);
        assert_eq!(j["biased"], serde_json::json!(true));
        assert!((j["bias_rel"].as_f64().unwrap() - rel).abs() < 1e-12);
        assert!(
            (j["whole_record"]["tau"].as_f64().unwrap() - 300.0).abs() < 30.0,
            "{j}"
        );
    }

    #[test]
    fn an_early_start_on_a_short_window_is_unchecked_not_unbiased() {
        // Whole record resolved (τ_r = 1000 τ, averaging from 0.8 τ_r); near the window the
        // fit is not resolved: the run must be named as unchecked.
        let x = RunRelaxation {
            fit: Relaxation::Fitted {
                tau: 1000.0,
                lo: 900.0,
                hi: 1100.0,
                v_inf: 44.0,
                delta: -37.0,
            },
            local: Relaxation::Unresolved,
            start: 800.0,
            rel_gap: None,
            sigma_gap: None,
            sigma_bias: None,
            rel_bias: None,
        };
        assert!(is_unchecked(&x) && !is_biased(&x));
        // Averaging from 3 τ_r: the unresolved local fit is then read as nothing left.
        let late = RunRelaxation { start: 3000.0, ..x };
        assert!(!is_unchecked(&late));
        assert_eq!(to_json(&x)["unchecked"], serde_json::json!(true));
    }

    #[test]
    fn a_flat_record_has_no_relaxation() {
        let t: Vec<f64> = (0..8000).map(|i| i as f64 * 0.5).collect();
        let v: Vec<f64> = noise(t.len(), 9).iter().map(|z| 40.0 + z).collect();
        assert_eq!(fit(&t, &v), Relaxation::Unresolved);
    }

    #[test]
    fn a_relaxation_slower_than_the_record_is_not_a_time() {
        // A straight drift over the record: τ_r would run past the scan.
        let t: Vec<f64> = (0..8000).map(|i| i as f64 * 0.5).collect();
        let z = noise(t.len(), 5);
        let v: Vec<f64> = t
            .iter()
            .zip(&z)
            .map(|(t, z)| 40.0 + 0.002 * t + z)
            .collect();
        assert_eq!(fit(&t, &v), Relaxation::Unresolved);
    }
}
