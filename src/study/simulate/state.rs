//! The resumable state of a running simulation and its stepping on the spec's schedule.
use super::watchdog::{self, WatchdogRecord};
use super::{engine_inputs, steps_of, Phase, SimError, SimProgress, Snapshot, TransientRecord};
use crate::dem::start::MEASURED_RHEOLOGY;
use crate::dem::{self, DemError, SeriesSample, Simulation};
use crate::measure::{Sampler, SteadyVerdict};
use crate::study::manifest::Start;
use crate::study::plan::RunSpec;
use std::sync::atomic::{AtomicBool, Ordering};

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
    /// The watchdog's record (kept across restarts).
    pub watch: WatchdogRecord,
}

/// Engine steps between two looks at the stop flag, as particle-steps (≈ 0.1 s of one core).
const STOP_CHUNK: u64 = 4_000_000;

/// Step counts of a spec's schedule.
pub(in crate::study) struct Schedule<'a> {
    /// Checked between bounded chunks of steps (see [`STOP_CHUNK`]); set: stop now.
    pub(super) stop: Option<&'a AtomicBool>,
    /// Threads of the engine (`Simulation::set_threads`); not part of the spec: every count
    /// gives the same bits.
    pub(super) threads: usize,
    pub(in crate::study) dt: f64,
    pub(super) n_series: u64,
    pub(super) n_snap: u64,
    pub(in crate::study) n_sample: u64,
    /// Samples of the averaging (of its cap for `"auto"`).
    pub(in crate::study) n_avg_samples: u64,
    pub(super) samples_per_block: usize,
}

impl Schedule<'_> {
    pub(super) fn of(spec: &RunSpec) -> Self {
        let r = &spec.run;
        let dt = r.dt;
        let n_sample = steps_of(r.sample_dt, dt).max(1);
        Schedule {
            stop: None,
            threads: 1,
            dt,
            n_series: steps_of(r.series_dt, dt).max(1),
            n_snap: steps_of(r.snapshot_dt, dt).max(1),
            n_sample,
            n_avg_samples: steps_of(r.average_bound(), dt) / n_sample,
            samples_per_block: (r.block / r.sample_dt).round().max(1.0) as usize,
        }
    }
}

/// Hook called at every series sample with the progress and the full state (to checkpoint it);
/// returning `false` stops the run.
pub type Hook<'a> = dyn FnMut(&SimProgress, &SimState) -> bool + 'a;

/// The spec's moments of inertia: I = f m σ², σ the disk's diameter (f = 0.1: κ = 4I/(mσ²) = 0.4,
/// the paper's value; docs/physics.md).
fn set_inertia(p: &mut dem::Particles, spec: &RunSpec) {
    let f = spec.model.inertia_factor;
    for i in 0..p.len() {
        let d = 2.0 * p.radius[i];
        p.inertia[i] = f * p.mass[i] * d * d;
    }
}

impl SimState {
    /// The state at t = 0: chute built, first series sample and snapshot recorded.
    pub fn start(spec: &RunSpec) -> Result<Self, SimError> {
        if spec.scene.start == Start::Continue {
            return Err(SimError::Dem(DemError::InvalidParameter {
                name: "start",
                value: f64::NAN,
                reason: "a continuation starts from its parent's end state (SimState::from_parent)"
                    .into(),
            }));
        }
        let watch = WatchdogRecord {
            recovers: spec.scene.start == Start::Auto,
            ..Default::default()
        };
        Self::start_attempt(spec, watch)
    }

    /// The state at t = 0 of start attempt `watch.attempt`: attempt 0 is the spec's start; a
    /// restart k ≥ 1 (auto only) deposits the disks anew from a seed derived from the spec's seed
    /// and k, with the imposed surface speed × (1 + 0.25 k) and the velocity fluctuations
    /// × (1 + k).
    pub(super) fn start_attempt(spec: &RunSpec, watch: WatchdogRecord) -> Result<Self, SimError> {
        let (mut chute, controls) = engine_inputs(spec);
        let k = watch.attempt;
        if k > 0 {
            let mut g = dem::SplitMix64::new(spec.scene.seed ^ 0x7265_6d65_6c74_0000);
            for _ in 0..k {
                chute.seed = g.next_u64();
            }
        }
        let (scene, mut particles) = dem::scene::build_chute(&chute)?;
        if spec.scene.start == Start::Auto {
            let s = &spec.scene;
            let pred = MEASURED_RHEOLOGY.predict(
                s.theta_deg,
                s.h,
                spec.model.restitution,
                spec.model.mu,
                s.bc,
            );
            let kf = k as f64;
            dem::start::impose_flow(
                &mut particles,
                &pred,
                &MEASURED_RHEOLOGY,
                1.0 + watchdog::SPEED_STEP * kf,
                (1.0 + watchdog::KICK_STEP * kf).powi(2),
                chute.seed,
            );
        }
        set_inertia(&mut particles, spec);
        let sim = Simulation::new(scene, spec.contact_law(), particles, controls)?;
        Ok(Self::at_start(sim, watch))
    }

    /// The state at t = 0 of `sim`: in the transient, with the first series sample and snapshot
    /// recorded.
    fn at_start(sim: Simulation, watch: WatchdogRecord) -> Self {
        let series = vec![sim.series_sample()];
        let snapshots = vec![Snapshot {
            t: sim.time(),
            particles: sim.particles().clone(),
        }];
        SimState {
            n_flow: sim.particles().len(),
            sim,
            series,
            snapshots,
            stage: StageState::Transient {
                checks: 0,
                verdict: None,
                target: None,
            },
            watch,
        }
    }

    /// The state at t = 0 of a continuation: the disks (positions, velocities, spins) of the
    /// parent's end state `parent` on the parent's base, with this spec's gravity (θ), contact law
    /// and controls. The engine is built anew from them; when this spec's tangential law (k_t, μ)
    /// is the parent's, the tangential contact histories ξ of the parent's contacts are carried
    /// over (`Simulation::carry_tangential_history`: the springs hold their load, capped by this
    /// spec's Coulomb limit). Otherwise they start at zero, as in a fresh start: under another k_t
    /// the same ξ is another force, under another μ it may exceed the cap (they rebuild within
    /// one collision time). The watchdog records only: a restart would not be a continuation.
    /// Also returns whether the histories were carried, for the caller to record.
    pub fn from_parent(spec: &RunSpec, parent: &dem::Checkpoint) -> Result<(Self, bool), SimError> {
        let p = Simulation::restore(parent)?;
        let (_, controls) = engine_inputs(spec);
        let mut particles = p.particles().clone();
        let n = spec.n_flow();
        let d_base = spec.scene.bc.diameter();
        let base_ok = p.scene().base.len() as f64 == (spec.scene.l / d_base).round()
            && p.scene().base.iter().all(|b| b.radius == 0.5 * d_base);
        if particles.len() != n || p.scene().length != spec.scene.l || !base_ok {
            return Err(SimError::Dem(DemError::InvalidParameter {
                name: "parent",
                value: particles.len() as f64,
                reason: format!(
                    "the parent's end state ({} disks, L = {}, {} base disks) does not fit this \
                     spec (N = {n}, L = {}, {:?})",
                    particles.len(),
                    p.scene().length,
                    p.scene().base.len(),
                    spec.scene.l,
                    spec.scene.bc
                ),
            }));
        }
        let t = spec.scene.theta_deg.to_radians();
        let scene = dem::Scene {
            gravity: [t.sin(), -t.cos()],
            ..p.scene().clone()
        };
        set_inertia(&mut particles, spec);
        let mut sim = Simulation::new(scene, spec.contact_law(), particles, controls)?;
        let carried = sim.carry_tangential_history(&p)?;
        Ok((Self::at_start(sim, WatchdogRecord::default()), carried))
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
    pub(in crate::study) fn advance(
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
