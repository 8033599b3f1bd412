//! Studies: manifest → plan (grid of fully resolved RunSpecs) → simulate → profile → outputs.
pub mod manifest;
pub mod plan;
pub mod runner;
pub mod simulate;

pub use manifest::{Manifest, ManifestError};
pub use plan::{canonical_json, Coord, Plan, Point, RunSpec};
