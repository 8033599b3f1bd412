//! Time integration (velocity Verlet, translation and rotation), force loop, observation.
//!
//! SKELETON: the public signatures below are the contract other modules code against.
use super::{ContactLaw, Controls, DemError, Particles, Scene};
use serde::{Deserialize, Serialize};

/// One contact as seen by an observer, at the frame's time.
///
/// Sign conventions: `normal` is the unit vector from the partner j to particle i; `branch` is
/// x_i − x_j (minimum image across the periodic boundary; for a base partner, from the base
/// disk's centre); `force` is the total force (normal + tangential) that j exerts on i.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ContactView {
    pub i: u32,
    /// Partner index: a flowing particle, or a base disk when `base` is true.
    pub j: u32,
    pub base: bool,
    pub normal: [f64; 2],
    pub branch: [f64; 2],
    pub force: [f64; 2],
    /// Overlap δ [σ].
    pub overlap: f64,
    /// Rate at which this contact dissipates energy now (dashpots + Coulomb slip) [m g σ / τ] ≥ 0.
    pub power: f64,
}

/// A read-only view of the state at one time. Building it cannot change the trajectory.
pub struct Frame<'a> {
    pub t: f64,
    pub step: u64,
    pub scene: &'a Scene,
    pub particles: &'a Particles,
    /// Every contact with δ > 0, each pair once.
    pub contacts: &'a [ContactView],
}

/// One row of the run's time series (per-disk energies).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SeriesSample {
    pub t: f64,
    /// Translational kinetic energy per flowing disk, ½ m |c|² (mean flow included).
    pub ke: f64,
    /// Rotational kinetic energy per flowing disk, ½ I w².
    pub ke_rot: f64,
    /// Mean x velocity of the flowing disks.
    pub vx_mean: f64,
    /// Surface height: 99th percentile of the disks' top edges (y + radius) [σ].
    pub surface: f64,
    /// Largest overlap δ/σ at this time.
    pub max_overlap: f64,
}

/// Complete engine state; restoring it continues bit-identically.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Checkpoint {
    pub data: Vec<u8>,
}

/// A running simulation.
pub struct Simulation {
    _private: (),
}

impl Simulation {
    /// Validate parameters (physical ranges, steps per collision) and set up lists.
    pub fn new(
        scene: Scene,
        law: ContactLaw,
        particles: Particles,
        controls: Controls,
    ) -> Result<Self, DemError> {
        let _ = (scene, law, particles, controls);
        todo!("engine owner")
    }
    /// Advance `n` steps, checking safety; the state stays at the last good step on error.
    pub fn step(&mut self, n: u64) -> Result<(), DemError> {
        let _ = n;
        todo!("engine owner")
    }
    pub fn time(&self) -> f64 {
        todo!("engine owner")
    }
    pub fn steps(&self) -> u64 {
        todo!("engine owner")
    }
    pub fn dt(&self) -> f64 {
        todo!("engine owner")
    }
    pub fn particles(&self) -> &Particles {
        todo!("engine owner")
    }
    pub fn scene(&self) -> &Scene {
        todo!("engine owner")
    }
    /// The current state with all contacts and their forces. `&mut self` only to reuse buffers.
    pub fn frame(&mut self) -> Frame<'_> {
        todo!("engine owner")
    }
    pub fn series_sample(&self) -> SeriesSample {
        todo!("engine owner")
    }
    pub fn checkpoint(&self) -> Checkpoint {
        todo!("engine owner")
    }
    pub fn restore(ck: &Checkpoint) -> Result<Self, DemError> {
        let _ = ck;
        todo!("engine owner")
    }
}
