//! The DEM engine: 2D soft disks, Silbert et al. (2001) model L2, on a periodic rough incline.
//!
//! Pure: no manifests, caches, files or progress bars. Callers build a [`Scene`], a
//! [`ContactLaw`], [`Particles`] and [`Controls`], advance a [`Simulation`] and look at it through
//! [`Frame`]s (which cannot change the trajectory) and [`SeriesSample`]s.
//!
//! Units: σ = m = g = 1, τ = √(σ/g) (PHYSICS.md).

pub mod contact;
pub mod engine;
pub mod error;
pub mod neighbor;
pub mod scene;
pub mod start;

pub use contact::ContactLaw;
pub use engine::{Checkpoint, ContactView, Frame, SeriesSample, Simulation};
pub use error::DemError;
pub use scene::{
    build_chute, BaseKind, ChuteSpec, Controls, FixedDisk, Particles, Scene, SplitMix64, StartState,
};
