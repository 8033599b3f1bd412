//! The DEM engine: 2D soft disks, Silbert et al. (2001) model L2, on a periodic rough incline.
//!
//! Pure: no manifests, caches, files or progress bars. Callers build a [`Scene`], a
//! [`ContactLaw`], [`Particles`] and [`Controls`], advance a [`Simulation`] and look at it through
//! [`Frame`]s (which cannot change the trajectory) and [`SeriesSample`]s.
//!
//! Units: σ = m = g = 1, τ = √(σ/g). The model, its parameters and the sign conventions are
//! described in `docs/physics.md`; the layering in `docs/architecture.md`.
//!
//! Files, one concern each (the split follows LAMMPS: pair style, fix, neighbor, restart):
//! - [`contact`]: the contact law's parameters and its closed-form collision relations;
//! - `simulation`: the [`Simulation`] state, its validation and construction;
//! - `force`: the force loop (normal spring-dashpot, tangential history with Coulomb cap);
//! - `integrate`: the velocity-Verlet step and its safety checks;
//! - `sweep`: which listed pairs touch (scalar, AVX2, AVX-512, chosen at run time);
//! - `pair_simd`: contact forces 8 at a time (AVX-512, monodisperse with friction);
//! - `drift`: the kick–drift pass over all disks, plain and AVX2 (chosen at run time);
//! - `parallel`: one scene on several threads, bit-identical to one thread;
//! - [`neighbor`]: the cell and Verlet lists; `rebuild`: when to rebuild them, and the cell re-sort;
//! - `observe`: read-only views ([`Frame`], [`ContactView`], [`SeriesSample`]);
//! - `restart`: the [`Checkpoint`] format (save and bit-identical restore), and the tangential
//!   histories carried into a continuation;
//! - [`scene`]: geometry, start states and the rough bases; [`start`]: the predicted flowing
//!   start and the crystallisation watchdog's re-melt; [`error`]: what can stop a run.

pub mod contact;
mod drift;
pub mod error;
mod force;
mod integrate;
pub mod neighbor;
mod observe;
pub mod order;
mod pair_simd;
mod parallel;
mod rebuild;
mod restart;
pub mod scene;
mod simulation;
pub mod start;
mod sweep;

pub use contact::ContactLaw;
pub use error::DemError;
pub use observe::{ContactView, Frame, SeriesSample};
pub use restart::{Checkpoint, PairHistory};
pub use scene::{
    build_chute, BaseKind, ChuteSpec, Controls, FixedDisk, Particles, Scene, SplitMix64, StartState,
};
pub use simulation::{CodePath, Simulation, MAX_THREADS};
