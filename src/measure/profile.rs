//! Depth profiles with block-average uncertainties, from stored sample sums. SKELETON.
use super::{MeasureError, SampleStore};
use crate::dem::SeriesSample;
use crate::table::Table;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// Profile settings (manifest `[measure]`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ProfileSettings {
    /// Bin width Δy [σ], a multiple of the stored resolution.
    pub dy: f64,
    /// Bottom layer: y ≤ bottom [σ] (paper: 10).
    pub bottom: f64,
    /// Bulk: from `bulk_from_base` above the base to `bulk_from_surface` below the surface (15, 15).
    pub bulk_from_base: f64,
    pub bulk_from_surface: f64,
    /// |ψ6| above which a bin counts as crystalline.
    pub psi6_crystal: f64,
}

/// Physical context of the run (from its spec).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ProfileContext {
    pub theta_deg: f64,
    pub depth: f64,
    pub length: f64,
    pub n_flow: usize,
    /// Disk moment-of-inertia factor I/(mσ²) (0.1).
    pub inertia_factor: f64,
}

/// Per-run results beside the profile: regions, steadiness, order, bulk means with errors.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunSummary {
    /// Measured surface height [σ] and its uncertainty.
    pub surface: f64,
    pub surface_err: f64,
    /// Bulk region [bulk_lo, bulk_hi] and bottom layer top [σ].
    pub bulk_lo: f64,
    pub bulk_hi: f64,
    pub bottom_hi: f64,
    pub steady: SteadyVerdictSummary,
    /// True when a crystalline plug or layer was detected (ψ6 above threshold in the bulk).
    pub crystallized: bool,
    /// Block length used for errors and the measured correlation time [τ].
    pub block_tau: f64,
    pub corr_tau: f64,
    pub n_blocks: usize,
    /// Bulk averages (value, uncertainty) of profile columns and derived ratios, by column name
    /// (at least: nu, T_over_gdot2, dq_over_Sgdot, T_rot_over_T, S_over_N, psi6, shear_rate, T,
    /// N_over_T, S_over_sqrtT_gdot, Sgdot_over_T32, inertial_number, mu).
    pub bulk: BTreeMap<String, (f64, f64)>,
    /// Mass per unit length measured / expected (N m / L).
    pub mass_ratio: f64,
}

/// Steadiness of the averaging window, as stored in the summary.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SteadyVerdictSummary {
    pub steady: bool,
    pub drift: f64,
    pub drift_err: f64,
    pub detail: String,
}

/// Profiles (one row per bin; contract columns of DESIGN.md with `_err`) and the run summary.
pub fn compute_profiles(
    store: &SampleStore,
    series: &[SeriesSample],
    ctx: &ProfileContext,
    settings: &ProfileSettings,
) -> Result<(Table, RunSummary), MeasureError> {
    let _ = (store, series, ctx, settings);
    todo!("measure owner")
}
