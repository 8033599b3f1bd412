//! Depth profiles with block-average uncertainties, from stored sample sums.
//!
//! # Definitions (per bin of width Δy; A = L·Δy·n_samples; sums as stored by `sample.rs`)
//! * `nu` = Σ area/A (exact disk area in the bin); `rho` = Σ m·(area fraction)/A.
//! * `vx`, `vy` = Σ m c/Σ m (centres); `spin` ω = Σ I w/Σ I.
//! * `T` = Σ m |c − v(y_i)|²/(2 Σ 1) with v_x(y) the bin's least-squares line in y (from the
//!   stored Σ m u c_x, Σ m u, Σ m u²): the mean shear across the bin, which would add
//!   γ̇²Δy²/24 to T, is removed; v_y is the bin mean. `T_rot` = Σ I (w − ω)²/Σ 1.
//! * Stress, compressive positive: Π_αβ = [Σ m c′_α c′_β + Σ_c ℓ r_α f_β]/A (c′ about the bin
//!   mean). `N` = Π_yy; `S` = −Π_yx, the x-momentum flux through y-planes with the sign flipped so
//!   that S > 0 for flow along +x (down the slope) and, in steady flow, S/N → tan θ
//!   (Π_yx = −sin θ × weight above). `N_xx` = Π_xx.
//! * `dissipation` Γ = Σ P/A (half of each contact's power at each centre, see `sample.rs`).
//! * `q_y` = [Σ ½ m|c − v|²(c_y − v_y) + Σ ½ I w²(c_y − v_y) + Σ_c ℓ ½ r_y f·(u_i + u_j)
//!   − Σ_c ℓ r_y f·v(y)]/A: the total energy flux minus the work flux of the stress on the mean
//!   translational flow (Π_yβ v_β). In the contact term v(y) is the bin's linear v_x line
//!   integrated over the part of each branch inside the bin (the stored first moment Σ ℓ r_y f ū);
//!   because each contact's weight is uniform along its branch, this equals the average over the
//!   bin's planes of Π^c_yx(y₀) v_x(y₀) exactly for a linear v_x. With these definitions the steady
//!   energy balance −∂_y q + S γ̇ − Γ = Π_yy ∂_y v_y (≈ 0) holds plane by plane (method of planes),
//!   so the measured residual tests the measurement. Rotational energy is counted whole (½ I w²):
//!   mean spin included, which the balance needs; it also means the couple flux ω·I⟨w′c′_y⟩
//!   (small, zero on average for monodisperse contacts) is part of q_y.
//! * `shear_rate` γ̇ = ∂_y v_x and `dq_dy` by central differences of the bin means,
//!   (f_{b+1} − f_{b−1})/(2Δy), one-sided (f_{b+1} − f_b)/Δy at an end or next to an empty bin.
//!   `half_vorticity` = −½ γ̇ (to compare with `spin`).
//! * `load` = mass per unit length of the disks whose centres lie above the bin's planes, averaged
//!   over the planes of the bin (exact from the stored first moment); `N_balance` =
//!   N/(load g cos θ) and `S_balance` = S/(load g sin θ), both → 1 in steady flow (momentum balance);
//!   `energy_residual` = −∂_y q + S γ̇ − Γ.
//! * `psi6` = ⟨|ψ6|⟩ (centres); `coordination` = contacts per disk.
//! * Derived (dimensionless, σ = m = g = 1): `N_over_T`, `S_over_sqrtT_gdot` = S/(√T γ̇),
//!   `Sgdot_over_T32` = S γ̇/T^{3/2}, `T_over_gdot2`, `dq_over_Sgdot`, `T_rot_over_T`,
//!   `inertial_number` I = γ̇σ/√(N/ρ_p) with ρ_p = Σ m/Σ disk area (4m/(πσ²) for the paper's
//!   disks), `mu` = S/N.
//!
//! # Uncertainties
//! Every column (raw or derived, including differences across bins), the surface height and the
//! bulk means are functions of the summed block data; their errors are jackknife errors over
//! groups of consecutive stored blocks: θ_(k) recomputed from all groups but k,
//! σ² = (n−1)/n Σ (θ_(k) − θ̄)². For a plain mean this is the standard error of the block means;
//! for ratios and differences it propagates correlations between numerator and denominator
//! without linearising by hand. The integrated correlation time τ_int (Sokal's automatic window)
//! is measured on the series of each reported bulk quantity itself — ν, v_x, T/γ̇², S/N, T_rot/T,
//! ∂q/(Sγ̇) and the energy residual, each evaluated on every stored block's sums over the run's
//! bulk bins — and on the fine-sampled ke and vx_mean (modes faster than a block). The stored
//! blocks are merged into groups of at least [`BLOCK_TAUS`] = 5 τ_int of the slowest of these
//! (keeping ≥ 4 groups), one grouping for all so that ratios keep their covariances. Each of those
//! bulk quantities' errors is divided by √efficiency of its own ρ_k, the fraction of the variance
//! of the mean that groups of that length see ([`Autocorr::block_efficiency`]; ≈ 0.8 at 5 τ_int
//! for an exponential decay); every other error by the smallest efficiency. A run shorter than
//! [`MIN_RUN_TAUS`] = 20 τ_int of its slowest series (or whose Sokal window does not close) cannot
//! calibrate itself: its errors are flagged as lower bounds (`RunSummary.error_basis`).
//! `RunSummary.block_tau` is the group length and `corr_tau` the slowest τ_int. Slow modes longer
//! than the run cannot be seen by any within-run estimator: the report compares these errors
//! with the scatter between independent replicas.

mod balance;
mod bulk;
mod collisional;
mod columns;
mod errors;
mod estimate;
mod order;
mod output;
mod regions;
mod window;

pub use collisional::{add_collisional_temperature, COLLISION_GAP};
pub use window::{averaging_verdict, AVERAGE_DRIFT_FLOOR};

use super::{MeasureError, SampleStore};
use crate::dem::SeriesSample;
use crate::table::Table;
use estimate::{bins_with_area, check_inputs, leave_out, Blocks, Estimate, Estimator};
use regions::Regions;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// Profile settings (manifest `[measure]`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ProfileSettings {
    /// Bin width Δy (σ), a multiple of the stored resolution.
    pub dy: f64,
    /// Bottom layer: y ≤ bottom (σ) (paper: 10).
    pub bottom: f64,
    /// Bulk: from `bulk_from_base` above the base to `bulk_from_surface` below the surface (15, 15).
    pub bulk_from_base: f64,
    pub bulk_from_surface: f64,
    /// |ψ6| above which a bin counts as crystalline.
    pub psi6_crystal: f64,
}

impl Default for ProfileSettings {
    /// Δy = 1σ, bottom layer y ≤ 10, bulk 15σ from the base and from the surface (the paper's
    /// regions for H = 50), crystalline when ⟨|ψ6|⟩ > `dem::order::CRYSTAL_PSI6` (0.75, the start
    /// watchdog's threshold and the manifest's default, so that library, watchdog and study agree).
    /// A hexagonal lattice with rms displacements 0.05σ gives 0.92 (tests/measure.rs), the sheared
    /// dense flow at θ = 22° (ν ≈ 0.75, H = 20 and 50) 0.60–0.62 in the bulk (tests/measure_flow.rs),
    /// sheared, partly layered flows up to 0.74.
    fn default() -> Self {
        ProfileSettings {
            dy: 1.0,
            bottom: 10.0,
            bulk_from_base: 15.0,
            bulk_from_surface: 15.0,
            psi6_crystal: crate::dem::order::CRYSTAL_PSI6,
        }
    }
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
    /// Measured surface height (σ) and its uncertainty.
    pub surface: f64,
    pub surface_err: f64,
    /// Bulk region `[bulk_lo, bulk_hi]` and bottom layer top (σ).
    pub bulk_lo: f64,
    pub bulk_hi: f64,
    pub bottom_hi: f64,
    pub steady: SteadyVerdictSummary,
    /// True when a crystalline plug or layer was detected (ψ6 above threshold in the bulk).
    pub crystallized: bool,
    /// The widest band of adjacent bins with ψ6 above the threshold, between the bottom layer and
    /// the top of the bulk (the bins the crystal flag scans); None when there is none, and in
    /// summaries written before it was stored.
    #[serde(default)]
    pub crystal_band: Option<CrystalBand>,
    /// Block length used for errors and the measured correlation time (τ).
    pub block_tau: f64,
    pub corr_tau: f64,
    pub n_blocks: usize,
    /// Bulk averages (value, uncertainty) of profile columns and derived ratios, by column name
    /// (at least: nu, T_over_gdot2, dq_over_Sgdot, T_rot_over_T, S_over_N, psi6, shear_rate, T,
    /// N_over_T, S_over_sqrtT_gdot, Sgdot_over_T32, inertial_number, mu).
    /// Measurement adds: every profile column (mean over the bulk bins), `S_over_N` (= mu),
    /// `energy_residual_over_Sgdot` and `energy_residual_work_over_Sgdot` (bulk mean of
    /// −∂q + Sγ̇ − Γ over bulk mean of Sγ̇, with the engine's and the work-based Γ), and the global
    /// `dissipation_over_gravity_work`, `dissipation_work_over_gravity_work` (whole column:
    /// Σ Γ / Σ m g·c, 1 in steady flow).
    pub bulk: BTreeMap<String, (f64, f64)>,
    /// Mass per unit length measured / expected (N m / L).
    pub mass_ratio: f64,
    /// Half-to-half drift of each bulk mean over the averaging window: (second-half mean −
    /// first-half mean, its 1σ ≈ 2 × the whole window's error, as each half has half the data).
    /// For a linear drift it is also how far the window's mean lies from the value at its end:
    /// the bound a slowly drifting run puts on each quantity. Empty when there is no bulk or
    /// fewer than 2 stored blocks per half.
    #[serde(default)]
    pub bulk_drift: BTreeMap<String, (f64, f64)>,
    /// What the errors rest on: the measured correlation times and whether the run was long
    /// enough to calibrate its own errors.
    #[serde(default)]
    pub error_basis: ErrorBasis,
}

/// A band of adjacent crystalline bins (ψ6 above `threshold`), heights in σ.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CrystalBand {
    /// Lower and upper edge: the outer bin edges, bin centre ∓ Δy/2.
    pub y_lo: f64,
    pub y_hi: f64,
    /// y_hi − y_lo as (number of bins) × Δy.
    pub width: f64,
    /// Largest ψ6 in the band.
    pub peak: f64,
    /// The ψ6 threshold it was found with (`ProfileSettings::psi6_crystal`).
    pub threshold: f64,
}

/// Correlation times behind a run's errors and the lower-bound guard.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct ErrorBasis {
    /// Integrated autocorrelation time [τ] by series: each bulk quantity's per-block series
    /// (`nu`, `vx`, `T_over_gdot2`, …) and the fine-sampled `series ke`, `series vx_mean`.
    pub tau_int: BTreeMap<String, f64>,
    /// The series with the largest τ_int (it sets the group length).
    pub slowest: String,
    /// Averaging window over the slowest τ_int.
    pub run_over_tau_int: f64,
    /// True when the run is shorter than `MIN_RUN_TAUS` slowest τ_int (or a Sokal window did not
    /// close, or nothing could be measured): every error of the run is then a lower bound.
    pub lower_bound: bool,
    /// One line for the report ("error is a lower bound: run shorter than 20 τ_int …").
    pub detail: String,
}

/// Steadiness of the averaging window, as stored in the summary.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SteadyVerdictSummary {
    pub steady: bool,
    pub drift: f64,
    pub drift_err: f64,
    pub detail: String,
}

/// Measured profile columns, in output order (each is followed by `<name>_err` in the table).
pub const COLUMNS: &[&str] = &[
    "nu",
    "rho",
    "vx",
    "vy",
    "spin",
    "shear_rate",
    "half_vorticity",
    "T",
    "T_rot",
    "S",
    "N",
    "N_xx",
    "dissipation",
    "dissipation_work",
    "q_y",
    "dq_dy",
    "psi6",
    "coordination",
    "load",
    "N_balance",
    "S_balance",
    "energy_residual",
    "energy_residual_work",
    "N_over_T",
    "S_over_sqrtT_gdot",
    "Sgdot_over_T32",
    "T_over_gdot2",
    "dq_over_Sgdot",
    "T_rot_over_T",
    "inertial_number",
    "mu",
];

fn col(name: &str) -> usize {
    COLUMNS
        .iter()
        .position(|c| *c == name)
        .expect("known column")
}

/// Profiles (one row per bin; every column of [`COLUMNS`] with its `_err`) and the run summary.
///
/// Rows: bins of width `settings.dy` from y = 0 up to the highest bin holding disk area; columns
/// `y`, `region`, then every name of [`COLUMNS`] followed by `<name>_err`. Table metadata:
/// `profile.dy`, `profile.dy_fine`, `profile.block_tau` (group length used for errors),
/// `profile.corr_tau`, `profile.n_groups`, `profile.blocking` (error of the bulk T and S against
/// group length), `profile.error_method`, `profile.units`, `profile.notes` (merging, order and
/// power-balance diagnostics). `series` may be the whole run's series: the part inside the
/// averaging window (from the store's `t_first`) is used.
pub fn compute_profiles(
    store: &SampleStore,
    series: &[SeriesSample],
    ctx: &ProfileContext,
    settings: &ProfileSettings,
) -> Result<(Table, RunSummary), MeasureError> {
    let k = check_inputs(store, ctx, settings)?;
    let ns = store.n_slabs;
    let blocks = Blocks::new(store)?;
    let mut notes: Vec<String> = Vec::new();
    let window = window::window_series(store, series, &mut notes);
    let block_tau = store.block_tau();
    let nbk = store.n_blocks;
    let total = blocks.sum_groups(std::slice::from_ref(&(0..nbk))).remove(0);
    let n_bins = bins_with_area(&total, ns, k)?;
    let est = Estimator::new(store, ctx, settings, k, &total, n_bins);
    let full = est.estimate(&total, nbk);
    let surface = full.surface;
    let regions = Regions::new(n_bins, surface, settings);
    let (bulk_lo, bulk_hi) = (regions.bulk_lo, regions.bulk_hi);
    let bulk_idx = regions.bulk_idx.clone();

    let plan = errors::plan_errors(&window, &blocks, &est, &regions, nbk, block_tau, &mut notes);
    let groups = blocks.sum_groups(&plan.ranges);
    let reps: Vec<Estimate> = (0..plan.n_groups)
        .map(|g| est.estimate(&leave_out(&total, &groups[g]), nbk - plan.ranges[g].len()))
        .collect();
    let errs = errors::column_errors(&reps, n_bins, &plan);
    let surface_err = plan.jk(&reps.iter().map(|e| e.surface).collect::<Vec<_>>());

    let mut blocking = String::new();
    let mut bulk = BTreeMap::new();
    if bulk_idx.is_empty() {
        notes.push(format!(
            "empty bulk region [{bulk_lo}, {bulk_hi}] σ (surface {surface:.3} σ): no bulk means"
        ));
    } else {
        blocking = errors::blocking_check(&blocks, &est, &total, &bulk_idx, nbk, block_tau);
        bulk = bulk::bulk_means(&full, &reps, &bulk_idx, n_bins, &plan);
    }
    let bulk_drift = bulk::bulk_drift(&blocks, &est, &bulk, &bulk_idx, nbk);

    let bulk_psi = bulk.get("psi6").map_or(f64::NAN, |v| v.0);
    let order = order::detect_order(&full, &regions, surface, bulk_psi, settings);
    notes.push(order.note);

    let steady = averaging_verdict(&window);

    let mass_ratio = balance::mass_ratio(&full, store, settings.dy);
    let theta = ctx.theta_deg.to_radians();
    balance::power_balance(&total, &groups, ns, theta, &plan, &mut bulk, &mut notes);
    if store.n_clipped > 0 {
        notes.push(format!(
            "{} disk/contact samples fell outside the slab range",
            store.n_clipped
        ));
    }

    let mut t = output::profile_table(
        regions,
        &full,
        &errs,
        &plan,
        settings,
        store.dy_fine,
        blocking,
    )?;
    t.metadata.insert("profile.notes".into(), notes.join("\n"));

    let summary = RunSummary {
        surface,
        surface_err,
        bulk_lo,
        bulk_hi,
        bottom_hi: settings.bottom,
        steady,
        crystallized: order.crystallized,
        crystal_band: order.crystal_band,
        block_tau: plan.group_tau,
        corr_tau: plan.corr_tau,
        n_blocks: plan.n_groups,
        bulk,
        mass_ratio,
        bulk_drift,
        error_basis: plan.error_basis,
    };
    Ok((t, summary))
}
