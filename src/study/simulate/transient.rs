//! The transient: a fixed length, or `"auto"` until the steadiness test passes (or
//! `transient_max`), with the watchdog checking throughout; it ends by starting the averaging.
use super::outcome::physics;
use super::state::{Hook, Schedule, SimState, StageState};
use super::watchdog::WatchdogRecord;
use super::{steps_of, SimError};
use crate::measure::{self, Sampler, SamplerConfig, SteadyVerdict};
use crate::study::manifest::Transient;
use crate::study::plan::RunSpec;

/// How the transient ended.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct TransientRecord {
    pub auto: bool,
    /// Time at which averaging started [τ].
    pub length: f64,
    /// For "auto": whether a steady verdict was reached before `transient_max`.
    pub steady_reached: Option<bool>,
    /// The last steadiness verdict (auto only).
    pub verdict: Option<SteadyVerdict>,
    pub checks: usize,
    /// What the crystallisation watchdog saw and did.
    /// (Boxed: keeps the stage enum small.)
    #[serde(default)]
    pub watchdog: Box<WatchdogRecord>,
}

/// Run the transient of `st` (in its transient stage) to its end and switch it to averaging.
pub(super) fn run_transient(
    st: &mut SimState,
    spec: &RunSpec,
    sc: &Schedule,
    hook: &mut Hook<'_>,
) -> Result<(), SimError> {
    let r = &spec.run;
    let dt = sc.dt;
    let transient = match r.transient {
        Transient::Fixed(t) => {
            let n = steps_of(t, dt);
            while st
                .advance_watched(spec, n, t + r.average_bound(), sc, hook)
                .map_err(|e| physics(e, st, spec))?
            {}
            TransientRecord {
                auto: false,
                length: st.sim.time(),
                steady_reached: None,
                verdict: None,
                checks: 0,
                watchdog: Box::new(st.watch.clone()),
            }
        }
        Transient::Auto => {
            let n_check = steps_of(r.steady_check, dt).max(1);
            let n_max = steps_of(r.transient_max, dt);
            let n_window = steps_of(r.steady_window, dt);
            loop {
                let StageState::Transient { target, .. } = &mut st.stage else {
                    unreachable!("in the transient")
                };
                let tg = match *target {
                    Some(tg) => tg,
                    None => {
                        let now = st.sim.steps();
                        if now >= n_max {
                            break;
                        }
                        let tg = ((now / n_check + 1) * n_check).min(n_max);
                        *target = Some(tg);
                        tg
                    }
                };
                let t_end =
                    (tg as f64 * dt + r.steady_check).min(r.transient_max) + r.average_bound();
                if st
                    .advance_watched(spec, tg, t_end, sc, hook)
                    .map_err(|e| physics(e, st, spec))?
                {
                    continue;
                }
                let s = st.sim.steps();
                let StageState::Transient {
                    target,
                    checks,
                    verdict,
                } = &mut st.stage
                else {
                    unreachable!("in the transient")
                };
                *target = None;
                if s >= n_window {
                    let t0 = (s - n_window) as f64 * dt;
                    let i0 = st.series.partition_point(|x| x.t < t0 - 0.5 * dt);
                    let v = measure::steadiness(&st.series[i0..]);
                    *checks += 1;
                    let steady = v.steady;
                    *verdict = Some(v);
                    if steady {
                        break;
                    }
                }
            }
            let StageState::Transient {
                checks, verdict, ..
            } = &st.stage
            else {
                unreachable!("in the transient")
            };
            TransientRecord {
                auto: true,
                length: st.sim.time(),
                steady_reached: Some(verdict.as_ref().is_some_and(|v| v.steady)),
                verdict: verdict.clone(),
                checks: *checks,
                watchdog: Box::new(st.watch.clone()),
            }
        }
    };
    st.stage = StageState::Average {
        transient,
        start: st.sim.steps(),
        sampler: Sampler::new(
            SamplerConfig {
                dy_fine: spec.measure.dy_fine,
                samples_per_block: sc.samples_per_block,
            },
            r.sample_dt,
        ),
    };
    Ok(())
}
