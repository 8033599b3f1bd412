//! In-run sampler: accumulates per (time block, fine slab) sums from engine frames. SKELETON.
//!
//! Part of the simulation stage's fingerprint (build.rs): what it stores is what a run produced.
use crate::dem::Frame;
use crate::table::Table;

/// Sampler settings (resolved from the manifest's `[measure]`/`[run]` sections).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct SamplerConfig {
    /// Fine slab width stored [σ]; profile bins are multiples of it (default 0.25).
    pub dy_fine: f64,
    /// Number of samples per stored time block.
    pub samples_per_block: usize,
}

/// The stored result of sampling: named per-(block, slab) sums plus what is needed to read them.
#[derive(Debug, Clone, PartialEq)]
pub struct SampleStore {
    pub dy_fine: f64,
    pub n_slabs: usize,
    pub n_blocks: usize,
    pub samples_per_block: usize,
    /// Time between samples [τ].
    pub sample_dt: f64,
    /// Slope length L [σ] and number of flowing disks, for normalisation.
    pub length: f64,
    pub n_flow: usize,
    /// Named sums, each of length n_blocks·n_slabs, block-major.
    pub fields: std::collections::BTreeMap<String, Vec<f64>>,
}

impl SampleStore {
    /// Long table (block, slab, fields…) for Parquet storage.
    pub fn to_table(&self) -> Table {
        todo!("measure owner")
    }
    /// Inverse of [`SampleStore::to_table`]; checks shapes, never panics on a bad table.
    pub fn from_table(t: &Table) -> Result<Self, super::MeasureError> {
        let _ = t;
        todo!("measure owner")
    }
}

/// Accumulates frames into blocks.
pub struct Sampler {
    _private: (),
}

impl Sampler {
    pub fn new(cfg: SamplerConfig, sample_dt: f64) -> Self {
        let _ = (cfg, sample_dt);
        todo!("measure owner")
    }
    /// Add one frame (called every `sample_dt`); closes a block every `samples_per_block` frames.
    pub fn record(&mut self, frame: &Frame<'_>) {
        let _ = frame;
        todo!("measure owner")
    }
    /// Finish: drop an incomplete last block and return the store.
    pub fn finish(self) -> SampleStore {
        todo!("measure owner")
    }
}
