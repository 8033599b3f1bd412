//! Flow regime of a run from its kinetic-energy time series (issue 6 item 4): near θ_stop a pile
//! creeps, stops or flows, above the steady range it keeps accelerating; the report says which
//! instead of averaging a transient.
//!
//! Pure function of the series (t, ke per disk, mean flow included). Judged on the last half
//! (the part a run would average). v = √(2 ke) is the RMS disk speed [√(gσ)].
//! - **stopped**: mean v over the last tenth below [`V_STOP`];
//! - **accelerating** / **decelerating**: the trend of ke over the last half, from a straight-line
//!   fit to 10 block means (error from their scatter), changes ke by more than [`TREND_MIN`]
//!   (relative) and is more than 3σ from zero;
//! - **creeping**: not stopped, no such rise, and mean v over the last tenth below [`V_CREEP`];
//! - **flowing**: otherwise (a steady flow).
use super::stats;
use serde::{Deserialize, Serialize};

/// RMS speed [√(gσ)] below which the pile counts as stopped: elastic vibrations of a static
/// pile at k_n = 2×10⁵ decay (γ_n ≈ 34 τ⁻¹) to far below this within a few τ.
pub const V_STOP: f64 = 1e-3;
/// RMS speed [√(gσ)] below which a moving pile counts as creeping (one diameter per 10 τ; a
/// flowing H = 50 pile at 22° moves at ~15–25 √(gσ)).
pub const V_CREEP: f64 = 0.1;
/// Relative change of ke across the judged half that counts as a trend (5 %, the steadiness
/// rule's largest accepted drift).
pub const TREND_MIN: f64 = 0.05;

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Regime {
    Stopped,
    Creeping,
    Flowing,
    Accelerating,
    Decelerating,
}

impl Regime {
    pub fn as_str(self) -> &'static str {
        match self {
            Regime::Stopped => "stopped",
            Regime::Creeping => "creeping",
            Regime::Flowing => "flowing",
            Regime::Accelerating => "accelerating",
            Regime::Decelerating => "decelerating",
        }
    }
}

/// The verdict with the numbers behind it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RegimeVerdict {
    pub regime: Regime,
    /// Mean RMS speed √(2 ke) over the last tenth of the series.
    pub v_end: f64,
    /// Change of ke across the judged half from the straight-line fit (slope × span), relative to
    /// the half's mean ke, and its 1σ (a decay to rest can exceed −100 % on this scale).
    pub change: f64,
    pub change_err: f64,
    pub detail: String,
}

/// Classify a series; `None` when it has fewer than 20 finite samples.
pub fn classify(t: &[f64], ke: &[f64]) -> Option<RegimeVerdict> {
    let pts: Vec<(f64, f64)> = t
        .iter()
        .zip(ke)
        .filter(|(a, b)| a.is_finite() && b.is_finite())
        .map(|(a, b)| (*a, b.max(0.0)))
        .collect();
    let n = pts.len();
    if n < 20 {
        return None;
    }
    let tail = &pts[n - n / 10..];
    let v_end = tail.iter().map(|p| (2.0 * p.1).sqrt()).sum::<f64>() / tail.len() as f64;
    let half = &pts[n / 2..];
    let nb = 10;
    let bl = half.len() / nb;
    let (mut bt, mut bk) = (Vec::new(), Vec::new());
    for b in 0..nb {
        let s = &half[b * bl..(b + 1) * bl];
        bt.push(s.iter().map(|p| p.0).sum::<f64>() / bl as f64);
        bk.push(s.iter().map(|p| p.1).sum::<f64>() / bl as f64);
    }
    let span = half[half.len() - 1].0 - half[0].0;
    let mean = bk.iter().sum::<f64>() / nb as f64;
    let (change, change_err) = match stats::line_fit(&bt, &bk, None) {
        Some(f) if mean > 0.0 => (f.b * span / mean, f.sb * span / mean),
        _ => (0.0, 0.0),
    };
    let trend = change.abs() > TREND_MIN && change.abs() > 3.0 * change_err;
    let regime = if v_end < V_STOP {
        Regime::Stopped
    } else if trend && change > 0.0 {
        Regime::Accelerating
    } else if v_end < V_CREEP {
        Regime::Creeping
    } else if trend {
        Regime::Decelerating
    } else {
        Regime::Flowing
    };
    let detail = format!(
        "{}: RMS speed at the end {:.3e} √(gσ); trend of ke over the last half ({:.0} τ): {:+.1} % ± {:.1} % of its mean",
        regime.as_str(),
        v_end,
        span,
        100.0 * change,
        100.0 * change_err
    );
    Some(RegimeVerdict {
        regime,
        v_end,
        change,
        change_err,
        detail,
    })
}

/// Classify a run's series table (columns `t`, `ke`).
pub fn classify_run(run: &super::RunResult) -> Option<RegimeVerdict> {
    classify(run.series.f64("t")?, run.series.f64("ke")?)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn series(f: impl Fn(f64) -> f64) -> (Vec<f64>, Vec<f64>) {
        let t: Vec<f64> = (0..400).map(|k| k as f64 * 0.5).collect();
        let ke = t.iter().map(|&t| f(t)).collect();
        (t, ke)
    }

    #[test]
    fn regimes_of_known_series() {
        // Noise: a deterministic ±2 % wiggle, far from a 5 % trend.
        let w = |t: f64| 1.0 + 0.02 * (1.7 * t).sin();
        let (t, k) = series(|t| 300.0 * w(t));
        assert_eq!(classify(&t, &k).unwrap().regime, Regime::Flowing);
        let (t, k) = series(|t| 0.01 * t * t * w(t));
        assert_eq!(classify(&t, &k).unwrap().regime, Regime::Accelerating);
        let (t, k) = series(|t| 300.0 * (-t / 5.0).exp());
        assert_eq!(classify(&t, &k).unwrap().regime, Regime::Stopped);
        // v = √(2·0.0005) ≈ 0.03: creeping.
        let (t, k) = series(|t| 5e-4 * w(t));
        assert_eq!(classify(&t, &k).unwrap().regime, Regime::Creeping);
        let (t, k) = series(|t| 300.0 * (1.0 - t / 400.0));
        assert_eq!(classify(&t, &k).unwrap().regime, Regime::Decelerating);
        assert!(classify(&t[..10], &k[..10]).is_none());
    }
}
