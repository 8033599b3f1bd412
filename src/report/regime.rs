//! One steadiness story per run: a single classification that the Runs table, its `regime` and
//! `steady` columns, the exclusions from the fits and summary.json all read, so that they cannot
//! disagree.
//!
//! The inputs are the measurement's own verdict on the averaging window (half-to-half drift of
//! the kinetic energy and of the mean velocity against their block errors, with the averaging
//! drift floor, `measure::profile::averaging_verdict`), its crystal/plug detection, and the RMS
//! disk speed v = √(2 ke) over the last tenth of the averaging window. In order of precedence:
//! - **stopped**: v < [`V_STOP`];
//! - **crystallised**: a crystalline or plug layer in or above the bulk (measurement flag);
//! - **creeping**: v < [`V_CREEP`];
//! - **accelerating** / **decelerating**: the averaging window is not steady and its drift (that
//!   of ke or vx_mean, whichever is the more significant) is significant (> 3σ); its sign says
//!   which;
//! - **unsettled**: the window is not steady only by the 5 % floor, its drift not significant
//!   (≤ 3σ): fluctuations too large for the window to tell a trend from noise (thin layers of a
//!   few hundred disks over 80 τ); no trend is claimed, and the run is not used;
//! - **not judged**: too few samples for a verdict;
//! - **slowly drifting**: accepted as steady although the drift is significant (|drift| > 3σ,
//!   below the accepted floor); the half-to-half drift of each bulk quantity is its bound;
//! - **steady**: otherwise.
//!
//! A run whose transient ran to its cap without a steady verdict and that the window calls
//! steady or slowly drifting is judged again over the window and as long a stretch before it
//! (`extended_trend`): accelerating or decelerating when that drift is significant and not
//! steady.
//!
//! Only steady and slowly drifting runs enter the fits.
use super::RunResult;
use crate::measure::profile::SteadyVerdictSummary;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// RMS speed [√(gσ)] below which the pile counts as stopped: elastic vibrations of a static
/// pile at k_n = 2×10⁵ decay (γ_n ≈ 34 τ⁻¹) to far below this within a few τ.
pub const V_STOP: f64 = 1e-3;
/// RMS speed [√(gσ)] below which a moving pile counts as creeping (one diameter per 10 τ; a
/// flowing H = 50 pile at 22° moves at ~15–25 √(gσ)).
pub const V_CREEP: f64 = 0.1;
/// Significance (in σ) above which an accepted drift is reported as a drift.
pub const DRIFT_SIGMAS: f64 = 3.0;

/// The bulk quantities whose drift bound a slowly drifting run states.
pub const BOUND_QUANTITIES: &[&str] = &[
    "nu",
    "T_over_gdot2",
    "S_over_N",
    "T_rot_over_T",
    "dq_over_Sgdot",
    "vx",
];

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Regime {
    Steady,
    SlowlyDrifting,
    Accelerating,
    Decelerating,
    Unsettled,
    Crystallised,
    Creeping,
    Stopped,
    NotJudged,
}

impl Regime {
    /// Every class, in the order of the enum.
    pub const ALL: [Regime; 9] = [
        Regime::Steady,
        Regime::SlowlyDrifting,
        Regime::Accelerating,
        Regime::Decelerating,
        Regime::Unsettled,
        Regime::Crystallised,
        Regime::Creeping,
        Regime::Stopped,
        Regime::NotJudged,
    ];
    /// The class named by [`Regime::as_str`] (summary.json `runs[].regime.regime`), if any.
    pub fn parse(name: &str) -> Option<Regime> {
        Regime::ALL.into_iter().find(|r| r.as_str() == name)
    }
    pub fn as_str(self) -> &'static str {
        match self {
            Regime::Steady => "steady",
            Regime::SlowlyDrifting => "slowly drifting",
            Regime::Accelerating => "accelerating",
            Regime::Decelerating => "decelerating",
            Regime::Unsettled => "unsettled",
            Regime::Crystallised => "crystallised",
            Regime::Creeping => "creeping",
            Regime::Stopped => "stopped",
            Regime::NotJudged => "not judged",
        }
    }
    /// A moving, fluid run whose window is not steady (accelerating, decelerating, unsettled, not
    /// judged): what the runs_steady check and the Runs table's "no" mean.
    pub fn not_steady(self) -> bool {
        matches!(
            self,
            Regime::Accelerating | Regime::Decelerating | Regime::Unsettled | Regime::NotJudged
        )
    }
    /// Whether runs of this class enter the fits.
    pub fn usable(self) -> bool {
        matches!(self, Regime::Steady | Regime::SlowlyDrifting)
    }
}

/// The classification with the numbers behind it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RegimeVerdict {
    pub regime: Regime,
    /// Mean RMS speed √(2 ke) over the last tenth of the averaging window (NaN without series).
    pub v_end: f64,
    /// The averaging window's relative half-to-half drift and its 1σ (measurement verdict).
    pub drift: f64,
    pub drift_err: f64,
    /// For a slowly drifting run: bulk quantity → |half-to-half drift| (the bound on its mean).
    pub bounds: BTreeMap<String, f64>,
    pub detail: String,
}

impl RegimeVerdict {
    /// The Runs table's `steady` cell: "yes" (steady), "drifting" (slowly drifting, used),
    /// "no" (accelerating, decelerating, unsettled, not judged), "—" when another class excludes
    /// it.
    pub fn steady_label(&self) -> &'static str {
        match self.regime {
            Regime::Steady => "yes",
            Regime::SlowlyDrifting => "drifting",
            Regime::Accelerating | Regime::Decelerating | Regime::Unsettled | Regime::NotJudged => {
                "no"
            }
            Regime::Crystallised | Regime::Creeping | Regime::Stopped => "—",
        }
    }
}

/// The measurement's averaging-window verdict on a bare (t, ke) series: the last half (the part
/// a run would average), judged by `measure::profile::averaging_verdict` with the kinetic
/// energy standing in for both of its series. `None` for fewer than 20 finite samples.
pub fn window_verdict(t: &[f64], ke: &[f64]) -> Option<(SteadyVerdictSummary, Vec<f64>)> {
    let pts: Vec<(f64, f64)> = t
        .iter()
        .zip(ke)
        .filter(|(a, b)| a.is_finite() && b.is_finite())
        .map(|(a, b)| (*a, *b))
        .collect();
    if pts.len() < 20 {
        return None;
    }
    let half = &pts[pts.len() / 2..];
    let window: Vec<crate::dem::SeriesSample> = half
        .iter()
        .map(|&(t, k)| crate::dem::SeriesSample {
            t,
            ke: k,
            ke_rot: 0.0,
            vx_mean: k,
            surface: 0.0,
            max_overlap: 0.0,
        })
        .collect();
    Some((
        crate::measure::profile::averaging_verdict(&window),
        half.iter().map(|p| p.1).collect(),
    ))
}

/// Classify a bare (t, ke) series (no profile: not crystallised, no bulk bounds) by the same
/// rules as a run: [`window_verdict`] then [`classify_parts`].
pub fn classify(t: &[f64], ke: &[f64]) -> Option<RegimeVerdict> {
    let (v, window) = window_verdict(t, ke)?;
    Some(classify_parts(&v, false, &window, &BTreeMap::new()))
}

/// Classify from the measurement's verdict, its crystal flag, the averaging-window kinetic
/// energy series and the bulk drifts (see the module documentation for the rules).
pub fn classify_parts(
    steady: &SteadyVerdictSummary,
    crystallized: bool,
    ke_window: &[f64],
    bulk_drift: &BTreeMap<String, (f64, f64)>,
) -> RegimeVerdict {
    let ke: Vec<f64> = ke_window
        .iter()
        .copied()
        .filter(|k| k.is_finite())
        .collect();
    let v_end = if ke.is_empty() {
        f64::NAN
    } else {
        let tail = &ke[ke.len() - (ke.len() / 10).max(1)..];
        tail.iter().map(|k| (2.0 * k.max(0.0)).sqrt()).sum::<f64>() / tail.len() as f64
    };
    let (d, e) = (steady.drift, steady.drift_err);
    // Significant: more than DRIFT_SIGMAS from zero; with no (or no finite) error any drift is.
    let err_known = e.is_finite() && e > 0.0;
    let significant = d.is_finite()
        && if err_known {
            d.abs() > DRIFT_SIGMAS * e
        } else {
            d != 0.0
        };
    let regime = if v_end < V_STOP {
        Regime::Stopped
    } else if crystallized {
        Regime::Crystallised
    } else if v_end < V_CREEP {
        Regime::Creeping
    } else if !d.is_finite() {
        Regime::NotJudged
    } else if !steady.steady {
        if !significant {
            Regime::Unsettled
        } else if d > 0.0 {
            Regime::Accelerating
        } else {
            Regime::Decelerating
        }
    } else if significant {
        Regime::SlowlyDrifting
    } else {
        Regime::Steady
    };
    let mut bounds = BTreeMap::new();
    if regime == Regime::SlowlyDrifting {
        for q in BOUND_QUANTITIES {
            if let Some(&(dq, _)) = bulk_drift.get(*q) {
                if dq.is_finite() {
                    bounds.insert(q.to_string(), dq.abs());
                }
            }
        }
    }
    // A layer at rest has a kinetic energy of rounding noise: its relative drift is noise over
    // noise ("-4771 % ± 2053 %" in flowrule), so the speed alone says it stopped.
    let mut detail = if regime == Regime::Stopped {
        format!(
            "{}: at rest (RMS speed at the end {:.3e} √(gσ), below {} √(gσ))",
            regime.as_str(),
            v_end,
            V_STOP
        )
    } else {
        format!(
            "{}: averaging-window drift {:+.2} % ± {:.2} %, RMS speed at the end {:.3e} √(gσ)",
            regime.as_str(),
            100.0 * d,
            100.0 * e,
            v_end
        )
    };
    if !bounds.is_empty() {
        let b: Vec<String> = bounds
            .iter()
            .map(|(q, v)| format!("{q} {}", super::format::g(*v)))
            .collect();
        detail.push_str(&format!(
            "; bound on the bulk means (|half-to-half drift|): {}",
            b.join(", ")
        ));
    }
    RegimeVerdict {
        regime,
        v_end,
        drift: d,
        drift_err: e,
        bounds,
        detail,
    }
}

/// Classify a run: its summary and the averaging phase of its series table (columns `t`, `ke`,
/// `phase`; without a `phase` column the whole series).
pub fn classify_run(run: &RunResult) -> RegimeVerdict {
    let ke = run.series.f64("ke").unwrap_or(&[]);
    let window: Vec<f64> = match run.series.str("phase") {
        Some(ph) => ke
            .iter()
            .zip(ph)
            .filter(|(_, p)| p.as_str() == "average")
            .map(|(k, _)| *k)
            .collect(),
        None => ke.to_vec(),
    };
    let v = classify_parts(
        &run.summary.steady,
        run.summary.crystallized,
        &window,
        &run.summary.bulk_drift,
    );
    if v.regime.usable()
        && super::data::RunView::new(run)
            .transient()
            .is_some_and(|t| t.at_max)
    {
        if let Some(w) = extended_trend(run) {
            return w;
        }
    }
    v
}

/// A run whose transient ended at its cap without a steady verdict has only its averaging
/// window for evidence of steadiness, and a slow trend (a thin layer speeding up from 12 to 43
/// √(gσ) over 1000 τ) can pass a short window's half-to-half test at 2.96σ (review of session
/// 18). Such a run is judged again over the window and as long a stretch before it: its
/// accelerating or decelerating verdict when that drift is significant and not steady, else
/// `None` (the window's verdict stands).
fn extended_trend(run: &RunResult) -> Option<RegimeVerdict> {
    let t = run.series.f64("t")?;
    let ke = run.series.f64("ke")?;
    let ph = run.series.str("phase")?;
    let avg: Vec<f64> = t
        .iter()
        .zip(ph)
        .filter(|(_, p)| p.as_str() == "average")
        .map(|(t, _)| *t)
        .collect();
    let (t0, t1) = (*avg.first()?, *avg.last()?);
    let w = t1 - t0;
    let vx = run.series.f64("vx_mean")?;
    let from = t0 - w;
    // The record must reach back a whole window before the averaging began.
    if t.first().is_none_or(|&a| a > from + 0.05 * w) {
        return None;
    }
    let window: Vec<crate::dem::SeriesSample> = (0..t.len())
        .filter(|&i| t[i] >= from && t[i].is_finite() && ke[i].is_finite() && vx[i].is_finite())
        .map(|i| crate::dem::SeriesSample {
            t: t[i],
            ke: ke[i],
            ke_rot: 0.0,
            vx_mean: vx[i],
            surface: 0.0,
            max_overlap: 0.0,
        })
        .collect();
    if window.len() < 20 {
        return None;
    }
    let kk: Vec<f64> = window.iter().map(|s| s.ke).collect();
    let ev = crate::measure::profile::averaging_verdict(&window);
    let significant = ev.drift.is_finite()
        && ev.drift_err.is_finite()
        && ev.drift.abs() > DRIFT_SIGMAS * ev.drift_err;
    if ev.steady || !significant {
        return None;
    }
    let regime = if ev.drift > 0.0 {
        Regime::Accelerating
    } else {
        Regime::Decelerating
    };
    let v_end = {
        let tail = &kk[kk.len() - (kk.len() / 20).max(1)..];
        tail.iter().map(|k| (2.0 * k.max(0.0)).sqrt()).sum::<f64>() / tail.len() as f64
    };
    Some(RegimeVerdict {
        regime,
        v_end,
        drift: ev.drift,
        drift_err: ev.drift_err,
        bounds: BTreeMap::new(),
        detail: format!(
            "{}: the transient ran to its cap without a steady verdict, and over the averaging window with as long a stretch before it ({}–{} τ) the half-to-half drift is {:+.2} % ± {:.2} % (kinetic energy or mean v_x, the more significant); RMS speed at the end {:.3e} √(gσ)",
            regime.as_str(),
            super::format::fmt_num(t0 - w),
            super::format::fmt_num(t1),
            100.0 * ev.drift,
            100.0 * ev.drift_err,
            v_end
        ),
    })
}

#[cfg(test)]
mod tests {

    /// A synthetic run whose record is 2000 τ, sampled every 0.5 τ, averaged over its last 200 τ
    /// after a transient of `transient_max` (capped: no steady verdict), with ke(t) and v_x(t)
    /// from `f`; its summary says steady, as a short window can.
    fn capped_run(f: &dyn Fn(f64) -> f64) -> RunResult {
        use crate::report::synthetic::{synthetic_study, SynthOptions};
        use crate::table::{Column, Table};
        let mut r = synthetic_study(&SynthOptions::paper_like()).runs.remove(0);
        let t: Vec<f64> = (0..4000).map(|i| 0.5 * i as f64).collect();
        let mut tb = Table::new();
        tb.push("t", Column::F64(t.clone())).unwrap();
        tb.push("ke", Column::F64(t.iter().map(|&x| f(x)).collect()))
            .unwrap();
        tb.push(
            "vx_mean",
            Column::F64(t.iter().map(|&x| f(x).sqrt()).collect()),
        )
        .unwrap();
        tb.push(
            "phase",
            Column::Str(
                t.iter()
                    .map(|&x| if x < 1800.0 { "transient" } else { "average" }.to_string())
                    .collect(),
            ),
        )
        .unwrap();
        r.series = tb;
        r.spec_json = r#"{"run":{"transient":"auto","transient_max":1800.0}}"#.to_string();
        r.summary.steady = verdict(true, 0.001, 0.01);
        r
    }

    #[test]
    fn a_capped_transient_with_a_trend_is_not_steady_on_its_window_alone() {
        // ke rising 3 % per 100 τ: over the 400 τ judged (1600–2000 τ), half to half ≈ 3.9 %
        // (ke) and 1.9 % (v_x ∝ √ke), beyond the 2 % drift floor the averaging accepts and
        // far beyond 3σ of a noiseless series.
        let rising = capped_run(&|t| 10.0 * (1.0 + 3e-4 * t));
        let v = classify_run(&rising);
        assert_eq!(v.regime, Regime::Accelerating, "{}", v.detail);
        assert!(v.detail.contains("ran to its cap"), "{}", v.detail);
        let falling = capped_run(&|t| 10.0 * (1.0 - 3e-4 * t));
        assert_eq!(classify_run(&falling).regime, Regime::Decelerating);
        // A flat record keeps the window's verdict.
        let flat = capped_run(&|_| 10.0);
        assert_eq!(classify_run(&flat).regime, Regime::Steady);
    }
    use super::*;

    #[test]
    fn every_class_parses_back_from_its_name() {
        for r in Regime::ALL {
            assert_eq!(Regime::parse(r.as_str()), Some(r));
        }
        assert_eq!(Regime::parse("flowing"), None);
    }

    fn verdict(steady: bool, drift: f64, err: f64) -> SteadyVerdictSummary {
        SteadyVerdictSummary {
            steady,
            drift,
            drift_err: err,
            detail: String::new(),
        }
    }

    #[test]
    fn classes_of_known_cases() {
        let flowing = vec![300.0; 100];
        let none = BTreeMap::new();
        let c = |s: &SteadyVerdictSummary, cr: bool, ke: &[f64]| {
            classify_parts(s, cr, ke, &none).regime
        };
        assert_eq!(
            c(&verdict(true, 0.001, 0.002), false, &flowing),
            Regime::Steady
        );
        assert_eq!(
            c(&verdict(true, 0.015, 0.003), false, &flowing),
            Regime::SlowlyDrifting
        );
        assert_eq!(
            c(&verdict(false, 0.08, 0.01), false, &flowing),
            Regime::Accelerating
        );
        assert_eq!(
            c(&verdict(false, -0.08, 0.01), false, &flowing),
            Regime::Decelerating
        );
        // Not steady by the 5 % floor alone, the drift within 3σ (a thin flow-rule layer:
        // +12.4 % ± 9.8 %): no trend is claimed either way.
        assert_eq!(
            c(&verdict(false, 0.124, 0.098), false, &flowing),
            Regime::Unsettled
        );
        assert_eq!(
            c(&verdict(false, -0.15, 0.05), false, &flowing),
            Regime::Unsettled
        );
        assert_eq!(
            c(&verdict(false, -0.16, 0.05), false, &flowing),
            Regime::Decelerating
        );
        assert_eq!(
            c(&verdict(true, 0.0, 0.0), true, &flowing),
            Regime::Crystallised
        );
        // v = √(2·5e-4) ≈ 0.03: creeping; v = √(2·1e-8): stopped, even when "steady".
        assert_eq!(
            c(&verdict(true, 0.0, 0.01), false, &[5e-4; 50]),
            Regime::Creeping
        );
        assert_eq!(
            c(&verdict(true, 0.0, 0.0), false, &[1e-8; 50]),
            Regime::Stopped
        );
        assert_eq!(
            c(&verdict(false, f64::NAN, f64::NAN), false, &flowing),
            Regime::NotJudged
        );
    }

    #[test]
    fn bare_series() {
        let t: Vec<f64> = (0..400).map(|k| k as f64 * 0.5).collect();
        let w = |t: f64| 1.0 + 0.02 * (1.7 * t).sin();
        let ke: Vec<f64> = t.iter().map(|&t| 300.0 * w(t)).collect();
        assert_eq!(classify(&t, &ke).unwrap().regime, Regime::Steady);
        let ke: Vec<f64> = t.iter().map(|&t| 0.01 * t * t * w(t)).collect();
        assert_eq!(classify(&t, &ke).unwrap().regime, Regime::Accelerating);
        let ke: Vec<f64> = t.iter().map(|&t| 300.0 * (1.0 - t / 400.0)).collect();
        assert_eq!(classify(&t, &ke).unwrap().regime, Regime::Decelerating);
        let ke: Vec<f64> = t.iter().map(|&t| 300.0 * (-t / 5.0).exp()).collect();
        assert_eq!(classify(&t, &ke).unwrap().regime, Regime::Stopped);
        assert!(classify(&t[..10], &ke[..10]).is_none());
    }

    #[test]
    fn drifting_run_states_bounds() {
        let mut bd = BTreeMap::new();
        bd.insert("nu".to_string(), (-0.0012, 0.0008));
        bd.insert("T_over_gdot2".to_string(), (0.03, 0.02));
        let v = classify_parts(&verdict(true, 0.015, 0.003), false, &[300.0; 40], &bd);
        assert_eq!(v.regime, Regime::SlowlyDrifting);
        assert_eq!(v.bounds["nu"], 0.0012);
        assert_eq!(v.bounds["T_over_gdot2"], 0.03);
        assert!(v.detail.contains("bound"), "{}", v.detail);
    }
}
