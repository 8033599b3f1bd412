//! The simulation stage: RunSpec → chute → transient → averaging → [`SimOutput`].
//!
//! Only the logic that drives a simulation lives here: this folder is part of the simulation-stage
//! fingerprint (build.rs), so anything that can change a stored result must be here or in the
//! engine/sampler, and nothing else should be (storage, progress display, …). Files: `state`
//! (the resumable state and its stepping), `transient`, `watchdog` (crystal and plug detection
//! during the transient), `outcome` (what an engine stop was, physically); averaging is
//! `super::averaging`.
//!
//! Schedule (all in whole steps of `dt`, counted from t = 0, so the trajectory and what is
//! recorded are exact functions of the spec):
//! - time series every `series_dt` over the whole run (transient included), also at t = 0;
//! - snapshots (positions, velocities, spins) every `snapshot_dt`, at t = 0 and at the end;
//! - samples for the profiles every `sample_dt` during averaging only, `block / sample_dt` per block;
//! - transient: fixed, or `"auto"`: every `steady_check` once `steady_window` has elapsed, the last
//!   `steady_window` of the series is judged by [`crate::measure::steadiness`]; averaging starts at
//!   the first steady verdict, or at `transient_max` (recorded as not steady);
//! - averaging: a fixed `average`, or `"auto"`: checked every `average_check` from its start until
//!   the error targets are met, at most `average_max` ([`super::averaging`]).
use super::manifest::{Average, Start};
use super::plan::RunSpec;
use crate::dem::{self, ChuteSpec, Controls, DemError, SeriesSample, StartState};
use crate::measure::SampleStore;
use std::sync::atomic::AtomicBool;

mod outcome;
mod state;
mod transient;
pub mod watchdog;

use outcome::physics;
pub use outcome::{classify_stop, StopOutcome};
pub(in crate::study) use state::Schedule;
pub use state::{Hook, SimState, StageState};
pub use transient::TransientRecord;
pub use watchdog::{flow_state, FlowState, WatchEvent, WatchdogRecord};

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
    /// How an `"auto"` averaging ended (`None` for a fixed one).
    pub averaging: Option<super::averaging::AveragingRecord>,
    /// `"auto"` averaging: the encoded state at the end of averaging (checkpoint codec), from
    /// which a tighter target or a larger cap resumes.
    pub resume_state: Option<Vec<u8>>,
    /// The engine's state at the end (what a continuing point starts from).
    pub end_state: dem::Checkpoint,
}

/// Why a simulation did not finish.
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    #[error(transparent)]
    Dem(#[from] DemError),
    /// The engine stopped a running simulation; `outcome` says what it was physically.
    #[error("{outcome}: {detail}; {source}")]
    Stopped {
        outcome: StopOutcome,
        detail: String,
        source: DemError,
    },
    #[error("interrupted")]
    Interrupted,
}

pub(in crate::study) fn steps_of(t: f64, dt: f64) -> u64 {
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
            // `auto`: positions of the random start; the predicted flow is imposed afterwards.
            // `continue` takes its disks from the parent's end state ([`SimState::from_parent`]).
            Start::Random | Start::Auto | Start::Continue => StartState::Random,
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
        // The driver sets the thread count (`run_sim_until`); it is not part of the spec.
        threads: 1,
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

/// Run one spec from the start (`resume = None`) or from a state handed to `hook` by an earlier
/// run of the same spec; both end with bit-identical outputs. `hook` is called at every series
/// sample; returning `false` stops the run (→ [`SimError::Interrupted`]).
pub fn run_sim(
    spec: &RunSpec,
    resume: Option<SimState>,
    hook: &mut Hook<'_>,
) -> Result<SimOutput, SimError> {
    run_sim_until(spec, resume, hook, None, 1)
}

/// [`run_sim`] that also stops, within a bounded chunk of steps, once `stop` is set: `hook` is
/// then called with the state reached (a checkpoint there resumes bit-identically) and the run
/// ends with [`SimError::Interrupted`]. The engine runs on `threads` threads (1 to
/// [`dem::MAX_THREADS`]), a fresh start, a resumed state and every watchdog restart alike; the
/// outputs are the same bits for every count.
pub fn run_sim_until(
    spec: &RunSpec,
    resume: Option<SimState>,
    hook: &mut Hook<'_>,
    stop: Option<&AtomicBool>,
    threads: usize,
) -> Result<SimOutput, SimError> {
    let mut st = match resume {
        Some(s) => s,
        None => SimState::start(spec)?,
    };
    st.sim.set_threads(threads)?;
    let r = &spec.run;
    let sc = Schedule {
        stop,
        threads,
        ..Schedule::of(spec)
    };
    let dt = sc.dt;

    // Transient.
    if let StageState::Transient { .. } = st.stage {
        transient::run_transient(&mut st, spec, &sc, hook)?;
    }

    // Averaging.
    let StageState::Average { start, .. } = st.stage else {
        unreachable!("averaging follows the transient")
    };
    let averaging = match r.average {
        Average::Fixed(_) => {
            let end = start + sc.n_avg_samples * sc.n_sample;
            st.advance(end, end as f64 * dt, &sc, hook)
                .map_err(|e| physics(e, &st, spec))?;
            None
        }
        Average::Auto => Some(
            super::averaging::average_to_targets(&mut st, spec, start, &sc, hook)
                .map_err(|e| physics(e, &st, spec))?,
        ),
    };
    // Before the closing snapshot: a resumed run must not see it (it is off the schedule).
    let resume_state = averaging
        .as_ref()
        .map(|_| super::checkpoint::encode_state(&st));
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
    let end_state = st.sim.checkpoint();
    Ok(SimOutput {
        samples: sampler.finish(),
        series: st.series,
        transient,
        snapshots: st.snapshots,
        steps,
        n_flow,
        particle_steps: n_flow as f64 * steps as f64,
        averaging,
        resume_state,
        end_state,
    })
}
