//! What an engine stop was, physically: a flow without a steady state, or a numerical failure.
use super::{SimError, SimState};
use crate::dem::{DemError, SeriesSample};
use crate::study::plan::RunSpec;

/// What a run the engine stopped was, physically.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum StopOutcome {
    /// The flow kept accelerating until a contact overlap passed the limit: at the impact speed v
    /// a Hookean contact overlaps by δ ≈ v·√(m_eff/k_n), so a flow without a steady state leaves
    /// the hard-disk regime. A result about the physics (θ above the steady range for this H and
    /// base), not a failure of the integration.
    Accelerating,
    /// An overlap stop in a flow no longer seen to accelerate but whose rms speed is above the
    /// impact speed δ_max·√(k_n/m_eff) at which a contact reaches the overlap limit: the flow is
    /// faster than the hard-disk regime of this k_n (a stiffer contact would describe it; the
    /// integration itself did not fail).
    BeyondHardDisk,
    /// Anything else: a non-finite value, a disk through the base, or an overlap in a flow that
    /// neither accelerates nor is that fast (a collision the time step does not resolve).
    NumericalFailure,
}

impl std::fmt::Display for StopOutcome {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            StopOutcome::Accelerating => "accelerating, no steady state",
            StopOutcome::BeyondHardDisk => "faster than the hard-disk regime of this k_n",
            StopOutcome::NumericalFailure => "numerical failure",
        })
    }
}

/// Relative rise of the mean velocity over the last [`ACCEL_WINDOW`] τ above which a run stopped
/// by the overlap limit counts as accelerating (2 %: above the ±1 % swings of a steady flow's
/// v_x over 100 τ in the paper runs, well below the 5–25 % per 100 τ of the runaway flows).
const ACCEL_RISE: f64 = 0.02;
const ACCEL_WINDOW: f64 = 100.0;
/// The same over the last [`LONG_WINDOW`] τ (at most half the run): 5 %, above the 2–3 % slow
/// swings of steady paper flows over 1000 τ; a runaway flow that gains 1 % per 100 τ (23° BC2,
/// H = 50 and 100) is missed by the 100 τ test and gains ≈ 10 % here.
const LONG_RISE: f64 = 0.05;
const LONG_WINDOW: f64 = 1000.0;

/// The first sample at or after `l.t − w` (and before `l`), and the relative rise of the mean
/// velocity and of the kinetic energy from it to `l`.
fn rise_over(series: &[SeriesSample], w: f64) -> Option<(&SeriesSample, f64, bool)> {
    let l = series.last()?;
    let t0 = (l.t - w).max(0.0);
    let a = series
        .iter()
        .find(|s| s.t >= t0 - 1e-9)
        .filter(|s| s.t < l.t)?;
    let rise = (l.vx_mean - a.vx_mean) / a.vx_mean.abs().max(1e-12);
    Some((a, rise, l.ke > a.ke))
}

/// Name the physics of an engine stop from the recorded series (see [`StopOutcome`]).
pub fn classify_stop(e: DemError, series: &[SeriesSample], spec: &RunSpec) -> SimError {
    let runtime = matches!(
        e,
        DemError::Overlap { .. } | DemError::NonFinite { .. } | DemError::ThroughBase { .. }
    );
    if !runtime {
        return SimError::Dem(e);
    }
    // Only an overlap stop after a series long enough to judge can be named by its physics.
    let overlap = matches!(e, DemError::Overlap { .. });
    let (true, Some(l), Some(short)) = (overlap, series.last(), rise_over(series, ACCEL_WINDOW))
    else {
        return SimError::Stopped {
            outcome: StopOutcome::NumericalFailure,
            detail: "the integration broke down".into(),
            source: e,
        };
    };
    let span = l.t - series[0].t;
    let long = rise_over(series, LONG_WINDOW.min(0.5 * span));
    let speed = (2.0 * l.ke).sqrt();
    let v_contact = spec.run.max_overlap * (spec.model.kn / 0.5).sqrt();
    let (a, rise, _) = short;
    let mut detail = format!(
        "mean v_x {:.4} → {:.4} σ/τ ({:+.1} %) over t = {:.1}–{:.1} τ",
        a.vx_mean,
        l.vx_mean,
        100.0 * rise,
        a.t,
        l.t,
    );
    if let Some((b, r, _)) = long.filter(|(b, _, _)| b.t < a.t) {
        detail += &format!(" ({:+.1} % since t = {:.1} τ)", 100.0 * r, b.t);
    }
    detail += &format!(
        ", rms speed {speed:.4} σ/τ, KE per disk {:.4} → {:.4}; the overlap limit {} σ \
         corresponds to an impact speed δ·√(k_n/m_eff) = {v_contact:.1} σ/τ",
        a.ke, l.ke, spec.run.max_overlap,
    );
    let accelerating = (short.1 > ACCEL_RISE && short.2)
        || long.is_some_and(|(_, r, ke_up)| r > LONG_RISE && ke_up);
    let outcome = if accelerating {
        StopOutcome::Accelerating
    } else if speed >= v_contact {
        StopOutcome::BeyondHardDisk
    } else {
        detail = format!("the flow was neither accelerating nor faster than that ({detail})");
        StopOutcome::NumericalFailure
    };
    SimError::Stopped {
        outcome,
        detail,
        source: e,
    }
}

pub(super) fn physics(e: SimError, st: &SimState, spec: &RunSpec) -> SimError {
    match e {
        SimError::Dem(d) => classify_stop(d, &st.series, spec),
        other => other,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::study::manifest::Manifest;
    use crate::study::plan::Plan;

    /// The paper's contact law: k_n = 2e5, δ_max = 0.1σ → impact speed δ·√(k_n/m_eff) = 63.2 σ/τ.
    fn spec() -> RunSpec {
        let text =
            "[study]\nname = \"t\"\n[model]\nkn = 2e5\n[scene]\ntheta_deg = 23.0\n".to_string();
        let m = Manifest::parse(std::path::Path::new("t.toml"), text).unwrap();
        Plan::from_manifest(m).points[0].spec.clone()
    }

    /// A series every 0.5 τ over [0, t_end] with mean velocity `vx(t)` and KE ½ (1.05 vx)².
    fn series(t_end: f64, vx: impl Fn(f64) -> f64) -> Vec<SeriesSample> {
        (0..=(2.0 * t_end) as usize)
            .map(|i| {
                let t = 0.5 * i as f64;
                let v = vx(t);
                SeriesSample {
                    t,
                    ke: 0.5 * (1.05 * v).powi(2),
                    ke_rot: 0.0,
                    vx_mean: v,
                    surface: 50.0,
                    max_overlap: 0.01,
                }
            })
            .collect()
    }

    fn overlap() -> DemError {
        DemError::Overlap {
            t: 0.0,
            step: 0,
            particle: 1,
            partner: "particle 2".into(),
            overlap: 0.1002,
            limit: 0.1,
        }
    }

    fn outcome(s: &[SeriesSample]) -> (StopOutcome, String) {
        match classify_stop(overlap(), s, &spec()) {
            SimError::Stopped {
                outcome, detail, ..
            } => (outcome, detail),
            e => panic!("{e}"),
        }
    }

    #[test]
    fn a_slow_runaway_is_accelerating() {
        // +0.9 % per 100 τ, as the 23° BC2 runs that the 100 τ test alone called numerical
        // failures: the last 1000 τ gain ≈ 9 % > 5 %.
        let (o, d) = outcome(&series(5200.0, |t| 60.0 * (0.009 * t / 100.0).exp()));
        assert_eq!(o, StopOutcome::Accelerating, "{d}");
        assert!(d.contains("since t = 4200.0 τ"), "{d}");
        // A fast rise over the last 100 τ alone also counts.
        let (o, d) = outcome(&series(300.0, |t| 20.0 * (0.05 * t / 100.0).exp()));
        assert_eq!(o, StopOutcome::Accelerating, "{d}");
    }

    #[test]
    fn a_fast_steady_flow_is_beyond_the_hard_disk_regime() {
        // Constant v_x = 100 σ/τ: rms speed 105 > 63.2 σ/τ, no rise.
        let (o, d) = outcome(&series(2000.0, |_| 100.0));
        assert_eq!(o, StopOutcome::BeyondHardDisk, "{d}");
        assert_eq!(
            o.to_string(),
            "faster than the hard-disk regime of this k_n"
        );
    }

    #[test]
    fn an_overlap_in_a_slow_steady_flow_is_a_numerical_failure() {
        // v_x = 10 σ/τ with ±1 % wiggles: neither rising nor fast.
        let (o, d) = outcome(&series(2000.0, |t| 10.0 * (1.0 + 0.01 * (t / 37.0).sin())));
        assert_eq!(o, StopOutcome::NumericalFailure, "{d}");
        assert!(d.starts_with("the flow was neither accelerating"), "{d}");
    }
}
