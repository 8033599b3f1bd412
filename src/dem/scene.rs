//! Scene description: the periodic strip, its rough base, the disks and the run controls.
//!
//! SKELETON: types are the contract (fields may be added); bodies are the engine owner's.
use serde::{Deserialize, Serialize};

/// A disk that never moves (base roughness).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct FixedDisk {
    pub x: f64,
    pub y: f64,
    pub radius: f64,
}

/// The geometry the disks move in: periodic along x with period `length`, open top.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Scene {
    /// Period L along x [σ].
    pub length: f64,
    /// Gravity (g_x, g_y) [g]; for the chute (sin θ, −cos θ).
    pub gravity: [f64; 2],
    /// Fixed base disks (empty: no base, e.g. a gas test).
    pub base: Vec<FixedDisk>,
    /// A flowing disk whose centre goes below this height has passed through the base (error).
    /// `None`: no such check (no base).
    pub floor: Option<f64>,
}

/// Flowing disks, structure of arrays. Index = particle id (stable for the whole run).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Particles {
    pub x: Vec<f64>,
    pub y: Vec<f64>,
    pub vx: Vec<f64>,
    pub vy: Vec<f64>,
    /// Angular velocity ω (scalar about z, counter-clockwise positive).
    pub omega: Vec<f64>,
    pub radius: Vec<f64>,
    pub mass: Vec<f64>,
    /// Moment of inertia (m σ²/10 for the paper's disks: κ = 0.4).
    pub inertia: Vec<f64>,
}

impl Particles {
    pub fn len(&self) -> usize {
        self.x.len()
    }
    pub fn is_empty(&self) -> bool {
        self.x.is_empty()
    }
}

/// Rough base of the paper: BC1 = touching fixed disks of diameter 2σ, BC2 = diameter σ.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum BaseKind {
    BC1,
    BC2,
}

/// How the flowing disks start. Always reproducible from the seed.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum StartState {
    /// Disordered loose packing (random positions, no lattice) with small random velocities.
    Random,
    /// Disordered packing with a Bagnold velocity profile u(y) = amplitude·[H^{3/2} − (H − y)^{3/2}]/H^{3/2}
    /// superposed, to shorten the transient (issue 5/6).
    Bagnold { amplitude: f64 },
}

/// Everything needed to build the paper's chute scene and its initial disks.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ChuteSpec {
    pub theta_deg: f64,
    /// Nominal depth H [σ]: N = H·L flowing disks.
    pub depth: f64,
    /// Slope length L [σ].
    pub length: f64,
    pub base: BaseKind,
    pub seed: u64,
    pub start: StartState,
    /// Relative spread of diameters (uniform in [1 − p, 1 + p]σ, mass ∝ area); 0 = monodisperse.
    pub polydispersity: f64,
}

/// Integration and safety controls.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Controls {
    /// Time step [τ].
    pub dt: f64,
    /// Verlet-list skin [σ].
    pub skin: f64,
    /// Refuse dt with fewer steps per collision than this (PHYSICS.md: 20).
    pub min_steps_per_collision: f64,
    /// Stop when an overlap exceeds this fraction of the pair's mean diameter.
    pub max_overlap: f64,
}

impl Default for Controls {
    fn default() -> Self {
        Controls {
            dt: 1e-4,
            skin: 0.3,
            min_steps_per_collision: 20.0,
            max_overlap: 0.1,
        }
    }
}

/// Build the paper's chute: base disks (BC1/BC2, touching, centres on y = 0), gravity
/// (sin θ, −cos θ), and N = round(H·L) flowing disks in a disordered, seeded start state.
pub fn build_chute(spec: &ChuteSpec) -> Result<(Scene, Particles), crate::dem::DemError> {
    let _ = spec;
    todo!("engine owner")
}
