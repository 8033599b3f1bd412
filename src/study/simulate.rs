//! The simulation stage: RunSpec → chute → transient → averaging → [`SimOutput`].
//!
//! Only the logic that drives a simulation lives here: this file is part of the simulation-stage
//! fingerprint (build.rs), so anything that can change a stored result must be here or in the
//! engine/sampler, and nothing else should be (storage, progress display, …).
//!
//! Schedule (all in whole steps of `dt`, counted from t = 0, so the trajectory and what is
//! recorded are exact functions of the spec):
//! - time series every `series_dt` over the whole run (transient included), also at t = 0;
//! - snapshots (positions, velocities, spins) every `snapshot_dt`, at t = 0 and at the end;
//! - samples for the profiles every `sample_dt` during averaging only, `block / sample_dt` per block;
//! - transient: fixed, or `"auto"`: every `steady_check` once `steady_window` has elapsed, the last
//!   `steady_window` of the series is judged by [`crate::measure::steadiness`]; averaging starts at
//!   the first steady verdict, or at `transient_max` (recorded as not steady).
use super::manifest::{Start, Transient};
use super::plan::RunSpec;
use crate::dem::{self, ChuteSpec, Controls, DemError, SeriesSample, Simulation, StartState};
use crate::measure::{self, SampleStore, Sampler, SamplerConfig, SteadyVerdict};
use std::sync::atomic::{AtomicBool, Ordering};

/// Stage of a running simulation.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Phase {
    Transient,
    Average,
}

/// Progress report, sent at every series sample.
#[derive(Debug, Clone)]
pub struct SimProgress {
    pub t: f64,
    /// Current estimate of the final time (grows when an auto transient is extended).
    pub t_end: f64,
    pub phase: Phase,
    pub steps: u64,
    pub n_flow: usize,
}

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
}

/// One stored snapshot.
#[derive(Debug, Clone, PartialEq)]
pub struct Snapshot {
    pub t: f64,
    pub particles: dem::Particles,
}

/// Everything the simulation stage stores.
#[derive(Debug, Clone)]
pub struct SimOutput {
    pub samples: SampleStore,
    pub series: Vec<SeriesSample>,
    pub transient: TransientRecord,
    pub snapshots: Vec<Snapshot>,
    pub steps: u64,
    pub n_flow: usize,
    /// N·steps.
    pub particle_steps: f64,
}

/// Why a simulation did not finish.
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    #[error(transparent)]
    Dem(#[from] DemError),
    #[error("interrupted")]
    Interrupted,
}

fn steps_of(t: f64, dt: f64) -> u64 {
    (t / dt).round() as u64
}

/// Engine inputs of a spec.
pub fn engine_inputs(spec: &RunSpec) -> (ChuteSpec, Controls) {
    let chute = ChuteSpec {
        theta_deg: spec.scene.theta_deg,
        depth: spec.scene.h,
        length: spec.scene.l,
        base: spec.scene.bc,
        seed: spec.scene.seed,
        start: match spec.scene.start {
            Start::Random => StartState::Random,
            Start::Bagnold => StartState::Bagnold {
                amplitude: spec.scene.bagnold_surface_speed,
            },
        },
        polydispersity: spec.model.polydispersity,
    };
    let controls = Controls {
        dt: spec.run.dt,
        skin: spec.run.skin,
        min_steps_per_collision: spec.run.min_steps_per_collision,
        max_overlap: spec.run.max_overlap,
    };
    (chute, controls)
}

/// Run one spec. `progress` is called at every series sample; returning `false` stops the run
/// (→ [`SimError::Interrupted`], nothing returned).
pub fn simulate(
    spec: &RunSpec,
    progress: &mut dyn FnMut(&SimProgress) -> bool,
) -> Result<SimOutput, SimError> {
    run_sim(spec, None, &mut |p, _| progress(p))
}

/// Where the control flow of a run stands (the part of a checkpoint beyond the engine, the
/// recorded series and the snapshots).
pub enum StageState {
    /// In the transient. `checks`/`verdict`: the steadiness checks made so far (auto only);
    /// `target`: the step the current advance runs to (auto: the check to make there), `None`
    /// between advances.
    Transient {
        checks: usize,
        verdict: Option<SteadyVerdict>,
        target: Option<u64>,
    },
    /// Averaging from step `start`, after the transient described by `transient`.
    Average {
        transient: TransientRecord,
        start: u64,
        sampler: Sampler,
    },
}

/// The complete state of a running simulation at a series sample: with the spec, everything
/// needed to continue it bit-identically ([`run_sim`] with `Some(state)`).
pub struct SimState {
    pub sim: Simulation,
    pub series: Vec<SeriesSample>,
    pub snapshots: Vec<Snapshot>,
    pub n_flow: usize,
    pub stage: StageState,
}

/// Step counts of a spec's schedule.
struct Schedule<'a> {
    /// Checked between bounded chunks of steps (see [`STOP_CHUNK`]); set: stop now.
    stop: Option<&'a AtomicBool>,
    dt: f64,
    n_series: u64,
    n_snap: u64,
    n_sample: u64,
    n_avg_samples: u64,
    samples_per_block: usize,
}

impl Schedule<'_> {
    fn of(spec: &RunSpec) -> Self {
        let r = &spec.run;
        let dt = r.dt;
        let n_sample = steps_of(r.sample_dt, dt).max(1);
        Schedule {
            stop: None,
            dt,
            n_series: steps_of(r.series_dt, dt).max(1),
            n_snap: steps_of(r.snapshot_dt, dt).max(1),
            n_sample,
            n_avg_samples: steps_of(r.average, dt) / n_sample,
            samples_per_block: (r.block / r.sample_dt).round().max(1.0) as usize,
        }
    }
}

/// Hook called at every series sample with the progress and the full state (to checkpoint it);
/// returning `false` stops the run.
pub type Hook<'a> = dyn FnMut(&SimProgress, &SimState) -> bool + 'a;

impl SimState {
    /// The state at t = 0: chute built, first series sample and snapshot recorded.
    pub fn start(spec: &RunSpec) -> Result<Self, SimError> {
        let (chute, controls) = engine_inputs(spec);
        let (scene, mut particles) = dem::scene::build_chute(&chute)?;
        // I = f m σ², σ the disk's diameter (f = 0.1: κ = 4I/(mσ²) = 0.4, PHYSICS.md).
        let f = spec.model.inertia_factor;
        for i in 0..particles.len() {
            let d = 2.0 * particles.radius[i];
            particles.inertia[i] = f * particles.mass[i] * d * d;
        }
        let n_flow = particles.len();
        let sim = Simulation::new(scene, spec.contact_law(), particles, controls)?;
        let series = vec![sim.series_sample()];
        let snapshots = vec![Snapshot {
            t: sim.time(),
            particles: sim.particles().clone(),
        }];
        Ok(SimState {
            sim,
            series,
            snapshots,
            n_flow,
            stage: StageState::Transient {
                checks: 0,
                verdict: None,
                target: None,
            },
        })
    }

    /// Current phase.
    pub fn phase(&self) -> Phase {
        match self.stage {
            StageState::Transient { .. } => Phase::Transient,
            StageState::Average { .. } => Phase::Average,
        }
    }

    /// Advance to `target`, recording series and snapshots on their absolute schedules, and (when
    /// averaging) samples every `n_sample` steps after the start. Re-entrant: every event is a
    /// function of the absolute step, so continuing a restored state repeats nothing and skips
    /// nothing.
    fn advance(
        &mut self,
        target: u64,
        t_end: f64,
        sc: &Schedule,
        hook: &mut Hook<'_>,
    ) -> Result<(), SimError> {
        let phase = self.phase();
        loop {
            let now = self.sim.steps();
            if now >= target {
                return Ok(());
            }
            let next_mult = |n: u64| (now / n + 1) * n;
            let mut next = target.min(next_mult(sc.n_series)).min(next_mult(sc.n_snap));
            if let StageState::Average { start, .. } = &self.stage {
                let k = (now.saturating_sub(*start)) / sc.n_sample + 1;
                next = next.min(start + k * sc.n_sample);
            }
            // In chunks of about STOP_CHUNK particle-steps, so a stop request is seen within
            // ~0.1 s whatever dt and N. Grouping does not change the trajectory (the engine's
            // observer sync is never fed back); a stop between series samples hands the state
            // to `hook` (to checkpoint it: every event is a function of the absolute step).
            let chunk = (STOP_CHUNK / self.n_flow.max(1) as u64).max(1);
            let mut at = now;
            while at < next {
                let k = chunk.min(next - at);
                self.sim.step(k)?;
                at += k;
                if at < next && sc.stop.is_some_and(|f| f.load(Ordering::SeqCst)) {
                    let p = SimProgress {
                        t: self.sim.time(),
                        t_end,
                        phase,
                        steps: at,
                        n_flow: self.n_flow,
                    };
                    hook(&p, self);
                    return Err(SimError::Interrupted);
                }
            }
            let s = self.sim.steps();
            if let StageState::Average { start, sampler, .. } = &mut self.stage {
                if s > *start && (s - *start).is_multiple_of(sc.n_sample) {
                    sampler.record(&self.sim.frame());
                }
            }
            if s.is_multiple_of(sc.n_snap) {
                self.snapshots.push(Snapshot {
                    t: self.sim.time(),
                    particles: self.sim.particles().clone(),
                });
            }
            if s.is_multiple_of(sc.n_series) {
                self.series.push(self.sim.series_sample());
                let p = SimProgress {
                    t: self.sim.time(),
                    t_end,
                    phase,
                    steps: s,
                    n_flow: self.n_flow,
                };
                if !hook(&p, self) {
                    return Err(SimError::Interrupted);
                }
            }
        }
    }
}

/// Run one spec from the start (`resume = None`) or from a state handed to `hook` by an earlier
/// run of the same spec; both end with bit-identical outputs. `hook` is called at every series
/// sample; returning `false` stops the run (→ [`SimError::Interrupted`]).
pub fn run_sim(
    spec: &RunSpec,
    resume: Option<SimState>,
    hook: &mut Hook<'_>,
) -> Result<SimOutput, SimError> {
    run_sim_until(spec, resume, hook, None)
}

/// Engine steps between two looks at the stop flag, as particle-steps (≈ 0.1 s of one core).
const STOP_CHUNK: u64 = 4_000_000;

/// [`run_sim`] that also stops, within a bounded chunk of steps, once `stop` is set: `hook` is
/// then called with the state reached (a checkpoint there resumes bit-identically) and the run
/// ends with [`SimError::Interrupted`].
pub fn run_sim_until(
    spec: &RunSpec,
    resume: Option<SimState>,
    hook: &mut Hook<'_>,
    stop: Option<&AtomicBool>,
) -> Result<SimOutput, SimError> {
    let mut st = match resume {
        Some(s) => s,
        None => SimState::start(spec)?,
    };
    let r = &spec.run;
    let sc = Schedule {
        stop,
        ..Schedule::of(spec)
    };
    let dt = sc.dt;

    // Transient.
    if let StageState::Transient { .. } = st.stage {
        let transient = match r.transient {
            Transient::Fixed(t) => {
                let n = steps_of(t, dt);
                st.advance(n, t + r.average, &sc, hook)?;
                TransientRecord {
                    auto: false,
                    length: st.sim.time(),
                    steady_reached: None,
                    verdict: None,
                    checks: 0,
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
                    let t_end = (tg as f64 * dt + r.steady_check).min(r.transient_max) + r.average;
                    st.advance(tg, t_end, &sc, hook)?;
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
    }

    // Averaging.
    let StageState::Average { start, .. } = st.stage else {
        unreachable!("averaging follows the transient")
    };
    let end = start + sc.n_avg_samples * sc.n_sample;
    st.advance(end, end as f64 * dt, &sc, hook)?;
    let last_snap = st.snapshots.last().map(|s| s.t);
    if last_snap != Some(st.sim.time()) {
        let s = Snapshot {
            t: st.sim.time(),
            particles: st.sim.particles().clone(),
        };
        st.snapshots.push(s);
    }
    let steps = st.sim.steps();
    let StageState::Average {
        transient, sampler, ..
    } = st.stage
    else {
        unreachable!("averaging follows the transient")
    };
    let n_flow = st.n_flow;
    Ok(SimOutput {
        samples: sampler.finish(),
        series: st.series,
        transient,
        snapshots: st.snapshots,
        steps,
        n_flow,
        particle_steps: n_flow as f64 * steps as f64,
    })
}
