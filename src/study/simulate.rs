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
    let r = &spec.run;
    let dt = r.dt;
    let n_series = steps_of(r.series_dt, dt).max(1);
    let n_snap = steps_of(r.snapshot_dt, dt).max(1);
    let n_sample = steps_of(r.sample_dt, dt).max(1);
    let n_avg_samples = steps_of(r.average, dt) / n_sample;
    let samples_per_block = (r.block / r.sample_dt).round().max(1.0) as usize;

    let mut series = vec![sim.series_sample()];
    let mut snapshots = vec![Snapshot {
        t: sim.time(),
        particles: sim.particles().clone(),
    }];

    // Advance to `target`, recording series and snapshots on their absolute schedules, and
    // samples at the given steps.
    struct Run<'a> {
        sim: Simulation,
        series: &'a mut Vec<SeriesSample>,
        snapshots: &'a mut Vec<Snapshot>,
        n_series: u64,
        n_snap: u64,
        n_flow: usize,
    }
    impl Run<'_> {
        fn advance(
            &mut self,
            target: u64,
            t_end: f64,
            phase: Phase,
            mut sampler: Option<(&mut Sampler, u64, u64)>,
            progress: &mut dyn FnMut(&SimProgress) -> bool,
        ) -> Result<(), SimError> {
            loop {
                let now = self.sim.steps();
                if now >= target {
                    return Ok(());
                }
                let next_mult = |n: u64| (now / n + 1) * n;
                let mut next = target
                    .min(next_mult(self.n_series))
                    .min(next_mult(self.n_snap));
                if let Some((_, start, every)) = &sampler {
                    let k = (now.saturating_sub(*start)) / every + 1;
                    next = next.min(start + k * every);
                }
                self.sim.step(next - now)?;
                let s = self.sim.steps();
                if let Some((sm, start, every)) = sampler.as_mut() {
                    if s > *start && (s - *start).is_multiple_of(*every) {
                        sm.record(&self.sim.frame());
                    }
                }
                if s.is_multiple_of(self.n_snap) {
                    self.snapshots.push(Snapshot {
                        t: self.sim.time(),
                        particles: self.sim.particles().clone(),
                    });
                }
                if s.is_multiple_of(self.n_series) {
                    self.series.push(self.sim.series_sample());
                    let p = SimProgress {
                        t: self.sim.time(),
                        t_end,
                        phase,
                        steps: s,
                        n_flow: self.n_flow,
                    };
                    if !progress(&p) {
                        return Err(SimError::Interrupted);
                    }
                }
            }
        }
    }
    let mut run = Run {
        sim,
        series: &mut series,
        snapshots: &mut snapshots,
        n_series,
        n_snap,
        n_flow,
    };

    // Transient.
    let transient = match r.transient {
        Transient::Fixed(t) => {
            let n = steps_of(t, dt);
            run.advance(n, t + r.average, Phase::Transient, None, progress)?;
            TransientRecord {
                auto: false,
                length: run.sim.time(),
                steady_reached: None,
                verdict: None,
                checks: 0,
            }
        }
        Transient::Auto => {
            let n_check = steps_of(r.steady_check, dt).max(1);
            let n_max = steps_of(r.transient_max, dt);
            let n_window = steps_of(r.steady_window, dt);
            let mut checks = 0;
            let mut verdict = None;
            let mut steady = false;
            loop {
                let now = run.sim.steps();
                if now >= n_max {
                    break;
                }
                let target = ((now / n_check + 1) * n_check).min(n_max);
                let t_end = (target as f64 * dt + r.steady_check).min(r.transient_max) + r.average;
                run.advance(target, t_end, Phase::Transient, None, progress)?;
                let s = run.sim.steps();
                if s >= n_window {
                    let t0 = (s - n_window) as f64 * dt;
                    let i0 = run.series.partition_point(|x| x.t < t0 - 0.5 * dt);
                    let v = measure::steadiness(&run.series[i0..]);
                    checks += 1;
                    steady = v.steady;
                    verdict = Some(v);
                    if steady {
                        break;
                    }
                }
            }
            TransientRecord {
                auto: true,
                length: run.sim.time(),
                steady_reached: Some(steady),
                verdict,
                checks,
            }
        }
    };

    // Averaging.
    let start = run.sim.steps();
    let end = start + n_avg_samples * n_sample;
    let t_end = end as f64 * dt;
    let mut sampler = Sampler::new(
        SamplerConfig {
            dy_fine: spec.measure.dy_fine,
            samples_per_block,
        },
        r.sample_dt,
    );
    run.advance(
        end,
        t_end,
        Phase::Average,
        Some((&mut sampler, start, n_sample)),
        progress,
    )?;
    let last_snap = run.snapshots.last().map(|s| s.t);
    if last_snap != Some(run.sim.time()) {
        let s = Snapshot {
            t: run.sim.time(),
            particles: run.sim.particles().clone(),
        };
        run.snapshots.push(s);
    }
    let steps = run.sim.steps();
    Ok(SimOutput {
        samples: sampler.finish(),
        series,
        transient,
        snapshots,
        steps,
        n_flow,
        particle_steps: n_flow as f64 * steps as f64,
    })
}
