//! Measurement: from engine frames to depth profiles with uncertainties.
//!
//! Two cached stages (DESIGN.md): [`sample`] runs inside the simulation stage and accumulates, per
//! time block and per fine slab, the sums that every profile needs (so the raw frames never need
//! storing); [`profile`] turns those stored sums into profiles at any bin width that is a multiple of
//! the stored resolution, with block-average uncertainties, and is cached on its own key.
//! [`steady`] judges steadiness from the time series.

pub mod blocks;
pub mod profile;
pub mod sample;
pub mod steady;

pub use profile::{compute_profiles, ProfileContext, ProfileSettings, RunSummary};
pub use sample::{SampleStore, Sampler, SamplerConfig};
pub use steady::{steadiness, steady_since, SteadyVerdict};

/// Measurement errors.
#[derive(Debug, thiserror::Error)]
pub enum MeasureError {
    #[error("bin width {dy} σ is not a positive multiple of the stored resolution {fine} σ")]
    BinWidth { dy: f64, fine: f64 },
    #[error("not enough data: {0}")]
    NotEnoughData(String),
    #[error("stored sample data is inconsistent: {0}")]
    Corrupt(String),
    #[error("invalid measurement setting: {0}")]
    Config(String),
}
