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
use super::blocks::{
    group_ranges, jackknife_err, mean, plan_groups, Autocorr, BLOCK_TAUS, MIN_RUN_TAUS,
};
use super::sample::{
    AREA, COUNT, CXX, CYX, CYX_U, CYY, DISS, FIELDS, INERTIA, IW, IWW, IWWCY, MASS, MASS_AREA,
    MC2CY, MU, MUU, MXU, MXX, MXY, MYY, NCONTACT, NF, PSI6, PX, PY, QC, WDISS,
};
use super::steady::steadiness_calibrated;
use super::{MeasureError, SampleStore};
use crate::dem::SeriesSample;
use crate::table::Table;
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

/// Relative half-to-half drift of the averaging window's kinetic energy or mean velocity accepted
/// as steady even when it exceeds 3σ of a quiet series (2 %). Why 2 %: across θ = 22–23° the
/// kinetic energy per disk rises by 75 % while the bulk ν falls by 0.035 (H = 50, BC1), so
/// dν/d ln KE ≈ −0.06 and a 2 % drift moves ν by ≈ 0.001, a fifth of the density-plateau
/// tolerance 0.005; T/γ̇², f1–f3 and S/N move by ≲ 2 %, against their 10–25 % tolerances. The
/// transient's own floor (measure::steady, 0.5 %) is stricter and stays: it decides when to stop
/// discarding, and a quiet, precise run would otherwise be discarded for a drift that cannot bias
/// any of its averages while a noisy one with the same drift passes.
pub const AVERAGE_DRIFT_FLOOR: f64 = 0.02;

/// Steadiness of an averaging window: the transient's rule with calibrated errors
/// ([`steadiness_calibrated`]: blocks of 5 τ_int, finite-block correction), plus the drift floor
/// [`AVERAGE_DRIFT_FLOOR`] set by what the averages are used for.
pub fn averaging_verdict(window: &[crate::dem::SeriesSample]) -> SteadyVerdictSummary {
    let sv = steadiness_calibrated(window);
    let mut steady = SteadyVerdictSummary {
        steady: sv.steady,
        drift: sv.drift,
        drift_err: sv.drift_err,
        detail: sv.detail,
    };
    if !steady.steady {
        let (dk, dv) = (
            quantity_drift(window, |s| s.ke),
            quantity_drift(window, |s| s.vx_mean),
        );
        if dk.abs() <= AVERAGE_DRIFT_FLOOR && dv.abs() <= AVERAGE_DRIFT_FLOOR {
            steady.steady = true;
            steady.detail = format!(
                "{}; accepted for averaging: half-to-half drifts ke {dk:+.4}, vx_mean {dv:+.4} are \
                 within {AVERAGE_DRIFT_FLOOR} (bias far below the profile checks)",
                steady.detail
            );
        }
    }
    steady
}

/// Relative drift (second-half mean − first-half mean)/mean of one series quantity, judged by
/// the same rule as `steadiness_calibrated` (both fields of the probe set to the quantity).
fn quantity_drift(
    window: &[crate::dem::SeriesSample],
    f: impl Fn(&crate::dem::SeriesSample) -> f64,
) -> f64 {
    let probe: Vec<crate::dem::SeriesSample> = window
        .iter()
        .map(|s| crate::dem::SeriesSample {
            ke: f(s),
            vx_mean: f(s),
            ..*s
        })
        .collect();
    steadiness_calibrated(&probe).drift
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

/// A span of at least this many σ of adjacent bins with |γ̇| < PLUG_GDOT_FRAC × the column-mean
/// shear rate, or with ψ6 above threshold, between the bottom layer and `bulk_from_surface` below
/// the surface, counts as a plug / crystalline layer.
const PLUG_MIN_SPAN: f64 = 5.0;
const PLUG_GDOT_FRAC: f64 = 0.1;

/// Aggregate fine-slab sums (slab-major, NF per slab) into bins of `k` slabs, converting the
/// position moments (Σ m u, Σ m u², Σ m u c_x, Σ ℓ r_y f ū) to the bin centre (exact).
pub(crate) fn rebin(fine: &[f64], n_slabs: usize, k: usize, h: f64) -> Vec<f64> {
    let n_bins = n_slabs.div_ceil(k);
    let mut out = vec![0.0; n_bins * NF];
    for s in 0..n_slabs {
        let b = s / k;
        let d = (s as f64 + 0.5) * h - (b as f64 + 0.5) * k as f64 * h;
        let fs = &fine[s * NF..(s + 1) * NF];
        let o = &mut out[b * NF..(b + 1) * NF];
        for f in 0..NF {
            o[f] += fs[f];
        }
        o[MU] += d * fs[MASS];
        o[MUU] += 2.0 * d * fs[MU] + d * d * fs[MASS];
        o[MXU] += d * fs[PX];
        o[CYX_U] += d * fs[CYX];
        o[super::sample::CYY_U] += d * fs[CYY];
    }
    out
}

/// Scalars needed by [`columns`].
struct Norm {
    n_samples: f64,
    length: f64,
    dy: f64,
    cos: f64,
    sin: f64,
    rho_p: f64,
}

/// Central difference, one-sided at ends / next to non-finite values.
fn derivative(f: &[f64], dy: f64) -> Vec<f64> {
    let n = f.len();
    (0..n)
        .map(|b| {
            let lo = (b > 0 && f[b - 1].is_finite()).then(|| f[b - 1]);
            let hi = (b + 1 < n && f[b + 1].is_finite()).then(|| f[b + 1]);
            match (lo, hi) {
                (Some(l), Some(h)) => (h - l) / (2.0 * dy),
                (None, Some(h)) => (h - f[b]) / dy,
                (Some(l), None) => (f[b] - l) / dy,
                (None, None) => f64::NAN,
            }
        })
        .collect()
}

/// All profile columns from bin sums `bins` (n_bins × NF) over `norm.n_samples` samples.
fn columns(bins: &[f64], norm: &Norm) -> Vec<Vec<f64>> {
    let nb = bins.len() / NF;
    let a = norm.length * norm.dy * norm.n_samples;
    let mut c: Vec<Vec<f64>> = vec![vec![f64::NAN; nb]; COLUMNS.len()];
    let div = |x: f64, y: f64| if y > 0.0 { x / y } else { f64::NAN };
    // Mean-flow line per bin: (v0 at yref, slope), from the bin's own mass or the nearest bin
    // with mass (above first, then below) for bins crossed only by branches.
    let mut line: Vec<Option<(f64, f64, f64)>> = vec![None; nb];
    for (b, l) in line.iter_mut().enumerate() {
        let s = &bins[b * NF..(b + 1) * NF];
        let m = s[MASS];
        if m > 0.0 {
            let yb = (b as f64 + 0.5) * norm.dy;
            let (vx, ubar) = (s[PX] / m, s[MU] / m);
            let suu = s[MUU] - s[MU] * s[MU] / m;
            let sux = s[MXU] - s[MU] * s[PX] / m;
            let g = if suu > 1e-12 * m * norm.dy * norm.dy {
                sux / suu
            } else {
                0.0
            };
            *l = Some((vx, g, yb + ubar));
        }
    }
    let load_above: Vec<f64> = {
        let mut acc = 0.0;
        let mut v = vec![0.0; nb];
        for b in (0..nb).rev() {
            v[b] = acc;
            acc += bins[b * NF + MASS];
        }
        v
    };
    for b in 0..nb {
        let s = &bins[b * NF..(b + 1) * NF];
        let yb = (b as f64 + 0.5) * norm.dy;
        let m = s[MASS];
        let cnt = s[COUNT];
        c[col("nu")][b] = s[AREA] / a;
        c[col("rho")][b] = s[MASS_AREA] / a;
        c[col("coordination")][b] = div(s[NCONTACT], cnt);
        c[col("psi6")][b] = div(s[PSI6], cnt);
        c[col("dissipation")][b] = s[DISS] / a;
        c[col("dissipation_work")][b] = s[WDISS] / a;
        c[col("load")][b] = (load_above[b] + (s[MU] + 0.5 * norm.dy * m) / norm.dy)
            / (norm.length * norm.n_samples);
        let (vx, vy) = (div(s[PX], m), div(s[PY], m));
        c[col("vx")][b] = vx;
        c[col("vy")][b] = vy;
        c[col("spin")][b] = div(s[IW], s[INERTIA]);
        let mut pk_xy = 0.0;
        let mut pk_yy = 0.0;
        let mut pk_xx = 0.0;
        let mut qk = 0.0;
        if m > 0.0 && cnt > 0.0 {
            let ssx = s[MXX] - s[PX] * s[PX] / m;
            let ssy = s[MYY] - s[PY] * s[PY] / m;
            let suu = s[MUU] - s[MU] * s[MU] / m;
            let sux = s[MXU] - s[MU] * s[PX] / m;
            let resid_x = if suu > 1e-12 * m * norm.dy * norm.dy {
                ssx - sux * sux / suu
            } else {
                ssx
            };
            c[col("T")][b] = (resid_x + ssy) / (2.0 * cnt);
            let om = div(s[IW], s[INERTIA]);
            c[col("T_rot")][b] = if s[INERTIA] > 0.0 {
                (s[IWW] - s[IW] * om) / cnt
            } else {
                f64::NAN
            };
            pk_xy = s[MXY] - s[PX] * s[PY] / m;
            pk_yy = ssy;
            pk_xx = ssx;
            // ½ Σ m |c − v|² (c_y − v_y), expanded in raw moments.
            let v2 = vx * vx + vy * vy;
            let mc2 = s[MXX] + s[MYY];
            let trans = s[MC2CY] - vy * mc2 - 2.0 * (vx * s[MXY] + vy * s[MYY])
                + 2.0 * vy * (vx * s[PX] + vy * s[PY])
                + v2 * s[PY]
                - v2 * vy * m;
            let rot = s[IWWCY] - vy * s[IWW];
            qk = 0.5 * (trans + rot);
        }
        c[col("S")][b] = -(pk_xy + s[CYX]) / a;
        c[col("N")][b] = (pk_yy + s[CYY]) / a;
        c[col("N_xx")][b] = (pk_xx + s[CXX]) / a;
        // Contact energy flux minus mean-flow work along the branch parts in this bin.
        let own = line[b];
        let nearest = own.or_else(|| {
            (b + 1..nb)
                .find_map(|k| line[k])
                .or_else(|| (0..b).rev().find_map(|k| line[k]))
        });
        let work = match nearest {
            Some((v0, g, yref)) => {
                s[CYX] * (v0 + g * (yb - yref))
                    + g * s[CYX_U]
                    + s[CYY] * if vy.is_finite() { vy } else { 0.0 }
            }
            None => f64::NAN,
        };
        c[col("q_y")][b] = (qk + s[QC] - work) / a;
    }
    let gdot = derivative(&c[col("vx")], norm.dy);
    let dq = derivative(&c[col("q_y")], norm.dy);
    for b in 0..nb {
        let g = gdot[b];
        let (s_, n_, t) = (c[col("S")][b], c[col("N")][b], c[col("T")][b]);
        let load = c[col("load")][b];
        c[col("shear_rate")][b] = g;
        c[col("half_vorticity")][b] = -0.5 * g;
        c[col("dq_dy")][b] = dq[b];
        c[col("N_balance")][b] = n_ / (load * norm.cos);
        c[col("S_balance")][b] = s_ / (load * norm.sin);
        c[col("energy_residual")][b] = -dq[b] + s_ * g - c[col("dissipation")][b];
        c[col("energy_residual_work")][b] = -dq[b] + s_ * g - c[col("dissipation_work")][b];
        c[col("N_over_T")][b] = n_ / t;
        c[col("S_over_sqrtT_gdot")][b] = s_ / (t.sqrt() * g);
        c[col("Sgdot_over_T32")][b] = s_ * g / t.powf(1.5);
        c[col("T_over_gdot2")][b] = t / (g * g);
        c[col("dq_over_Sgdot")][b] = dq[b] / (s_ * g);
        c[col("T_rot_over_T")][b] = c[col("T_rot")][b] / t;
        c[col("inertial_number")][b] = g.abs() / (n_ / norm.rho_p).sqrt();
        c[col("mu")][b] = s_ / n_;
    }
    // Non-finite where undefined (e.g. empty bins, γ̇ = 0): keep NaN, never ±inf.
    for v in c.iter_mut().flatten() {
        if !v.is_finite() {
            *v = f64::NAN;
        }
    }
    c
}

/// Surface height: where ν falls to half its bulk value, linearly interpolated between bin
/// centres, scanning down from the top (the top-most crossing). The bulk value is the mean ν over
/// the bulk region [bulk_from_base, h − bulk_from_surface] (or, for a shallow column,
/// [bottom, h]; or all bins below h), iterated three times from the first guess
/// h = (Σ ν Δy)/max ν.
fn surface_height(nu: &[f64], dy: f64, st: &ProfileSettings) -> f64 {
    let y = |b: usize| (b as f64 + 0.5) * dy;
    let max = nu
        .iter()
        .cloned()
        .filter(|v| v.is_finite())
        .fold(0.0, f64::max);
    if max <= 0.0 {
        return f64::NAN;
    }
    let total: f64 = nu.iter().filter(|v| v.is_finite()).sum::<f64>() * dy;
    let mut h = total / max;
    for _ in 0..3 {
        let pick = |lo: f64, hi: f64| -> Vec<f64> {
            (0..nu.len())
                .filter(|&b| y(b) >= lo && y(b) <= hi)
                .map(|b| nu[b])
                .collect()
        };
        let mut sel = pick(st.bulk_from_base, h - st.bulk_from_surface);
        if sel.is_empty() {
            sel = pick(st.bottom, h);
        }
        if sel.is_empty() {
            sel = pick(f64::NEG_INFINITY, h);
        }
        let half = 0.5 * mean(&sel);
        if !half.is_finite() || half <= 0.0 {
            return f64::NAN;
        }
        let Some(b) = (0..nu.len()).rev().find(|&b| nu[b] >= half) else {
            return f64::NAN;
        };
        h = if b + 1 < nu.len() {
            y(b) + (nu[b] - half) / (nu[b] - nu[b + 1]) * dy
        } else {
            y(b) + 0.5 * dy
        };
    }
    h
}

/// Mean over `idx` of column values (NaN if any is NaN or idx empty).
fn mean_over(v: &[f64], idx: &[usize]) -> f64 {
    if idx.is_empty() {
        return f64::NAN;
    }
    idx.iter().map(|&b| v[b]).sum::<f64>() / idx.len() as f64
}

/// The reported bulk quantities whose own correlation sets the error: bulk means of ν, v_x,
/// T/γ̇², S/N, T_rot/T, ∂q/(Sγ̇) and the energy residual over the production, in that order.
/// `cols` are one estimate's columns (possibly of a single stored block).
fn bulk_scalars(cols: &[Vec<f64>], bulk_idx: &[usize], n_bins: usize) -> Vec<(&'static str, f64)> {
    let m = |c: &str| mean_over(&cols[col(c)], bulk_idx);
    let prod: Vec<f64> = (0..n_bins)
        .map(|b| cols[col("S")][b] * cols[col("shear_rate")][b])
        .collect();
    vec![
        ("nu", m("nu")),
        ("vx", m("vx")),
        ("T_over_gdot2", m("T_over_gdot2")),
        ("S_over_N", m("mu")),
        ("T_rot_over_T", m("T_rot_over_T")),
        ("dq_over_Sgdot", m("dq_over_Sgdot")),
        (
            "energy_residual_over_Sgdot",
            m("energy_residual") / mean_over(&prod, bulk_idx),
        ),
    ]
}

/// Everything computed from one set of summed blocks.
struct Estimate {
    cols: Vec<Vec<f64>>,
    surface: f64,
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
    let h = store.dy_fine;
    let ratio = settings.dy / h;
    let k = ratio.round();
    if !(settings.dy.is_finite() && h > 0.0 && k >= 1.0 && (ratio - k).abs() <= 1e-9 * ratio) {
        return Err(MeasureError::BinWidth {
            dy: settings.dy,
            fine: h,
        });
    }
    let k = k as usize;
    for (name, v) in [
        ("bottom", settings.bottom),
        ("bulk_from_base", settings.bulk_from_base),
        ("bulk_from_surface", settings.bulk_from_surface),
        ("psi6_crystal", settings.psi6_crystal),
    ] {
        if !v.is_finite() {
            return Err(MeasureError::Config(format!("{name} = {v} must be finite")));
        }
    }
    if !(ctx.theta_deg.is_finite() && ctx.theta_deg > 0.0 && ctx.theta_deg < 90.0) {
        return Err(MeasureError::Config(format!(
            "theta_deg = {} not in (0, 90)",
            ctx.theta_deg
        )));
    }
    if store.n_blocks < 2 {
        return Err(MeasureError::NotEnoughData(format!(
            "{} complete block(s) stored; block errors need at least 2",
            store.n_blocks
        )));
    }
    if !(store.length.is_finite() && store.length > 0.0) || store.samples_per_block == 0 {
        return Err(MeasureError::Corrupt(format!(
            "length = {}, samples_per_block = {}",
            store.length, store.samples_per_block
        )));
    }
    let ns = store.n_slabs;
    let fields: Vec<&[f64]> = FIELDS
        .iter()
        .map(|f| match store.fields.get(*f) {
            Some(v) if v.len() == store.n_blocks * ns => Ok(v.as_slice()),
            Some(v) => Err(MeasureError::Corrupt(format!(
                "field `{f}` has {} values, expected n_blocks·n_slabs = {}",
                v.len(),
                store.n_blocks * ns
            ))),
            None => Err(MeasureError::Corrupt(format!("field `{f}` missing"))),
        })
        .collect::<Result<_, _>>()?;

    let mut notes: Vec<String> = Vec::new();
    // Series restricted to the averaging window.
    let block_tau = store.block_tau();
    let (w0, w1) = (
        store.t_first,
        store.t_first + store.n_blocks as f64 * block_tau,
    );
    let eps = 0.5 * store.sample_dt;
    let mut window: Vec<SeriesSample> = series
        .iter()
        .filter(|s| s.t >= w0 - eps && s.t < w1 - eps)
        .copied()
        .collect();
    if window.len() < 8 && series.len() >= 8 {
        notes.push(format!(
            "series has {} samples inside the averaging window {w0}–{w1} τ; using all {}",
            window.len(),
            series.len()
        ));
        window = series.to_vec();
    }
    // Fine sums (slab-major) of groups of consecutive blocks, and their total.
    let sum_groups = |ranges: &[std::ops::Range<usize>]| -> Vec<Vec<f64>> {
        ranges
            .iter()
            .map(|r| {
                let mut g = vec![0.0; ns * NF];
                for b in r.clone() {
                    for (f, col) in fields.iter().enumerate() {
                        for s in 0..ns {
                            g[s * NF + f] += col[b * ns + s];
                        }
                    }
                }
                g
            })
            .collect()
    };
    let whole = std::iter::once(0..store.n_blocks).collect::<Vec<_>>();
    let total = sum_groups(&whole).remove(0);
    // Bins up to the highest one holding any disk area.
    let n_bins_all = ns.div_ceil(k);
    let top_slab = (0..ns).rev().find(|&s| total[s * NF + AREA] > 0.0);
    let Some(top_slab) = top_slab else {
        return Err(MeasureError::NotEnoughData(
            "no disk area in any slab".into(),
        ));
    };
    let n_bins = (top_slab / k + 1).min(n_bins_all);

    let theta = ctx.theta_deg.to_radians();
    let area_sum: f64 = (0..ns).map(|s| total[s * NF + AREA]).sum();
    let massa_sum: f64 = (0..ns).map(|s| total[s * NF + MASS_AREA]).sum();
    let rho_p = massa_sum / area_sum;
    let spb = store.samples_per_block as f64;
    let estimate = |sums: &[f64], n_blocks: usize| -> Estimate {
        let bins = rebin(sums, ns, k, h);
        let norm = Norm {
            n_samples: n_blocks as f64 * spb,
            length: store.length,
            dy: settings.dy,
            cos: theta.cos(),
            sin: theta.sin(),
            rho_p,
        };
        let mut cols = columns(&bins, &norm);
        for c in cols.iter_mut() {
            c.truncate(n_bins);
        }
        let surface = surface_height(&cols[col("nu")], settings.dy, settings);
        Estimate { cols, surface }
    };
    let full = estimate(&total, store.n_blocks);
    let surface = full.surface;
    // Regions.
    let y: Vec<f64> = (0..n_bins)
        .map(|b| (b as f64 + 0.5) * settings.dy)
        .collect();
    let bulk_lo = settings.bulk_from_base;
    let bulk_hi = surface - settings.bulk_from_surface;
    let region: Vec<String> = y
        .iter()
        .map(|&yy| {
            if yy <= settings.bottom {
                "bottom"
            } else if yy >= bulk_lo && yy <= bulk_hi {
                "bulk"
            } else if yy > surface {
                "surface"
            } else {
                "other"
            }
            .to_string()
        })
        .collect();
    let bulk_idx: Vec<usize> = (0..n_bins).filter(|&b| region[b] == "bulk").collect();
    // Correlation times and block grouping. τ_int is measured on the series of every reported
    // bulk quantity itself — its value in each stored block, from that block's sums over the
    // run's bulk bins — and on the fine-sampled ke and vx_mean of the series (fast modes shorter
    // than a block). The slowest of them sets the group length; each bulk quantity's
    // finite-group correction uses its own ρ_k, every other error the largest correction.
    let nbk = store.n_blocks;
    let mut taus: Vec<(String, Autocorr, f64)> = Vec::new();
    if window.len() >= 8 {
        let dt = (window[window.len() - 1].t - window[0].t) / (window.len() - 1) as f64;
        let ke: Vec<f64> = window.iter().map(|s| s.ke).collect();
        let vx: Vec<f64> = window.iter().map(|s| s.vx_mean).collect();
        for (name, x) in [("ke", &ke), ("vx_mean", &vx)] {
            if let Some(ac) = Autocorr::measure(x) {
                taus.push((format!("series {name}"), ac, dt));
            }
        }
    } else {
        notes.push("no usable time series: ke and vx_mean correlation not measured".into());
    }
    if !bulk_idx.is_empty() {
        let single: Vec<std::ops::Range<usize>> = (0..nbk).map(|b| b..b + 1).collect();
        let per_block: Vec<Vec<(&str, f64)>> = sum_groups(&single)
            .iter()
            .map(|g| bulk_scalars(&estimate(g, 1).cols, &bulk_idx, n_bins))
            .collect();
        for (q, (name, _)) in per_block[0].iter().enumerate() {
            let x: Vec<f64> = per_block.iter().map(|v| v[q].1).collect();
            match Autocorr::measure(&x) {
                Some(ac) if x.iter().all(|v| v.is_finite()) => {
                    taus.push((name.to_string(), ac, block_tau))
                }
                _ => notes.push(format!(
                    "bulk {name}: per-block series not usable (non-finite, constant or < 8 \
                     blocks): τ_int not measured"
                )),
            }
        }
    }
    let plan = plan_groups(&taus, nbk, block_tau);
    let slowest = plan.slowest.map(|i| &taus[i]);
    let (corr_tau, n_groups, group_tau, err_scale) =
        (plan.corr_tau, plan.n_groups, plan.group_tau, plan.max_scale);
    if plan.groups_short {
        notes.push(format!(
            "groups shorter than {BLOCK_TAUS} correlation times ({corr_tau:.3} τ) even after merging to \
             {n_groups} groups: errors rest on the finite-block correction; average longer"
        ));
    }
    let ranges = group_ranges(nbk, n_groups);
    if n_groups < nbk {
        notes.push(format!(
            "stored blocks of {block_tau} τ merged into {n_groups} groups of ≈{group_tau:.3} τ \
             (≥ {BLOCK_TAUS} × correlation time {corr_tau:.3} τ)"
        ));
    }
    // Each bulk quantity's error carries its own finite-group factor, every other error the
    // largest one.
    let quantity_scale: BTreeMap<String, f64> = taus
        .iter()
        .zip(&plan.scales)
        .filter(|((n, _, _), _)| !n.starts_with("series "))
        .map(|((n, _, _), s)| (n.clone(), *s))
        .collect();
    let jk = |r: &[f64]| jackknife_err(r) * err_scale;
    let jk_of = |name: &str, r: &[f64]| {
        jackknife_err(r) * quantity_scale.get(name).copied().unwrap_or(err_scale)
    };
    let run_tau = nbk as f64 * block_tau;
    let mut error_basis = ErrorBasis {
        tau_int: taus
            .iter()
            .map(|(n, ac, dt)| (n.clone(), ac.tau_int * dt))
            .collect(),
        slowest: slowest.map_or(String::new(), |s| s.0.clone()),
        run_over_tau_int: run_tau / corr_tau,
        lower_bound: false,
        detail: String::new(),
    };
    let open = &plan.open;
    if !corr_tau.is_finite() {
        error_basis.lower_bound = true;
        error_basis.detail = "error is a lower bound: correlation time not measured".into();
    } else if plan.lower_bound {
        error_basis.lower_bound = true;
        let mut why = Vec::new();
        if run_tau < MIN_RUN_TAUS * corr_tau {
            why.push(format!(
                "run shorter than {MIN_RUN_TAUS} τ_int ({run_tau:.1} τ = {:.1} τ_int of the slowest \
                 quantity, {}, τ_int = {corr_tau:.3} τ)",
                run_tau / corr_tau,
                error_basis.slowest
            ));
        }
        if !open.is_empty() {
            why.push(format!(
                "autocorrelation window not closed for {} (correlated over most of the run)",
                open.join(", ")
            ));
        }
        error_basis.detail = format!("error is a lower bound: {}", why.join("; "));
    } else {
        error_basis.detail = format!(
            "run = {:.1} τ_int of the slowest quantity ({}, τ_int = {corr_tau:.3} τ)",
            run_tau / corr_tau,
            error_basis.slowest
        );
    }
    notes.push(error_basis.detail.clone());
    if let Some((name, ac, dt)) = slowest {
        notes.push(format!(
            "errors: jackknife over {n_groups} groups; slowest {name} (τ_int = {:.3} samples of \
             {dt} τ); finite-group factors: profile columns × {err_scale:.4}, {}",
            ac.tau_int,
            quantity_scale
                .iter()
                .map(|(n, s)| format!("{n} × {s:.4}"))
                .collect::<Vec<_>>()
                .join(", ")
        ));
    }
    let groups = sum_groups(&ranges);
    let reps: Vec<Estimate> = (0..n_groups)
        .map(|g| {
            let sums: Vec<f64> = total.iter().zip(&groups[g]).map(|(t, x)| t - x).collect();
            estimate(&sums, nbk - ranges[g].len())
        })
        .collect();

    // Errors.
    let errs: Vec<Vec<f64>> = (0..COLUMNS.len())
        .map(|c| {
            (0..n_bins)
                .map(|b| {
                    let r: Vec<f64> = reps.iter().map(|e| e.cols[c][b]).collect();
                    jk(&r)
                })
                .collect()
        })
        .collect();
    let surface_err = jk(&reps.iter().map(|e| e.surface).collect::<Vec<_>>());

    let mut blocking = String::new();
    if bulk_idx.is_empty() {
        notes.push(format!(
            "empty bulk region [{bulk_lo}, {bulk_hi}] σ (surface {surface:.3} σ): no bulk means"
        ));
    }
    // Blocking check: jackknife errors of the bulk means of T and S for groups of 1, 2, 4, …
    // stored blocks (while ≥ 4 groups remain); they should plateau once groups exceed the
    // correlation time. Recorded in the metadata beside the group length actually used.
    if !bulk_idx.is_empty() {
        let mut lines = Vec::new();
        let mut f = 1usize;
        while nbk / f >= 4 {
            let rr = group_ranges(nbk, nbk / f);
            let gs = sum_groups(&rr);
            let (mut rt, mut rs) = (Vec::new(), Vec::new());
            for (g, r) in gs.iter().zip(&rr) {
                let sums: Vec<f64> = total.iter().zip(g).map(|(t, x)| t - x).collect();
                let e = estimate(&sums, nbk - r.len());
                rt.push(mean_over(&e.cols[col("T")], &bulk_idx));
                rs.push(mean_over(&e.cols[col("S")], &bulk_idx));
            }
            lines.push(format!(
                "{:.3} τ: err(T) {:.3e}, err(S) {:.3e}",
                f as f64 * block_tau,
                jackknife_err(&rt),
                jackknife_err(&rs)
            ));
            f *= 2;
        }
        blocking = lines.join("; ");
    }
    let mut bulk = BTreeMap::new();
    if !bulk_idx.is_empty() {
        for (c, name) in COLUMNS.iter().enumerate() {
            let v = mean_over(&full.cols[c], &bulk_idx);
            let r: Vec<f64> = reps
                .iter()
                .map(|e| mean_over(&e.cols[c], &bulk_idx))
                .collect();
            let key = if *name == "mu" { "S_over_N" } else { name };
            bulk.insert(name.to_string(), (v, jk_of(key, &r)));
        }
        if let Some(&v) = bulk.get("mu") {
            bulk.insert("S_over_N".into(), v);
        }
        // Energy balance closure relative to the production S γ̇ (ratio of bulk means).
        let rel = |cols: &[Vec<f64>], res: &str| {
            let res = mean_over(&cols[col(res)], &bulk_idx);
            let prod: Vec<f64> = (0..n_bins)
                .map(|b| cols[col("S")][b] * cols[col("shear_rate")][b])
                .collect();
            res / mean_over(&prod, &bulk_idx)
        };
        for (key, res) in [
            ("energy_residual_over_Sgdot", "energy_residual"),
            ("energy_residual_work_over_Sgdot", "energy_residual_work"),
        ] {
            let r: Vec<f64> = reps.iter().map(|e| rel(&e.cols, res)).collect();
            bulk.insert(key.into(), (rel(&full.cols, res), jk_of(key, &r)));
        }
    }

    // Half-to-half drift of the bulk means.
    let mut bulk_drift = BTreeMap::new();
    if !bulk_idx.is_empty() && nbk >= 4 {
        let h2 = nbk / 2;
        let halves = sum_groups(&[0..h2, h2..2 * h2]);
        let (e1, e2) = (estimate(&halves[0], h2), estimate(&halves[1], h2));
        for (c, name) in COLUMNS.iter().enumerate() {
            let d = mean_over(&e2.cols[c], &bulk_idx) - mean_over(&e1.cols[c], &bulk_idx);
            let err = bulk.get(*name).map_or(f64::NAN, |v| 2.0 * v.1);
            bulk_drift.insert(name.to_string(), (d, err));
        }
        if let Some(&v) = bulk_drift.get("mu") {
            bulk_drift.insert("S_over_N".into(), v);
        }
    }

    // Crystal / plug detection between the bottom layer and bulk_from_surface below the surface.
    let span_idx: Vec<usize> = (0..n_bins)
        .filter(|&b| y[b] > settings.bottom && y[b] <= bulk_hi)
        .collect();
    let gcol = &full.cols[col("shear_rate")];
    let vxc = &full.cols[col("vx")];
    let vfin: Vec<f64> = vxc.iter().cloned().filter(|v| v.is_finite()).collect();
    let gref = if vfin.is_empty() || surface.is_nan() || surface <= 0.0 {
        f64::NAN
    } else {
        (vfin.iter().cloned().fold(f64::NEG_INFINITY, f64::max)
            - vfin.iter().cloned().fold(f64::INFINITY, f64::min))
            / surface
    };
    let longest = |pred: &dyn Fn(usize) -> bool| -> f64 {
        let (mut best, mut run) = (0usize, 0usize);
        let mut prev: Option<usize> = None;
        for &b in &span_idx {
            if pred(b) {
                run = if prev == Some(b.wrapping_sub(1)) {
                    run + 1
                } else {
                    1
                };
                prev = Some(b);
                best = best.max(run);
            } else {
                run = 0;
                prev = None;
            }
        }
        best as f64 * settings.dy
    };
    let psi = &full.cols[col("psi6")];
    let crystal_span = longest(&|b| psi[b] > settings.psi6_crystal);
    let plug_span = longest(&|b| gcol[b].abs() < PLUG_GDOT_FRAC * gref);
    let bulk_psi = bulk.get("psi6").map_or(f64::NAN, |v| v.0);
    let crystallized = bulk_psi > settings.psi6_crystal
        || crystal_span >= PLUG_MIN_SPAN
        || plug_span >= PLUG_MIN_SPAN;
    notes.push(format!(
        "order: bulk ⟨|ψ6|⟩ = {bulk_psi:.3} (threshold {}), longest span with ψ6 above it {crystal_span} σ, \
         longest span with |γ̇| < {PLUG_GDOT_FRAC} × column mean {gref:.4} τ⁻¹: {plug_span} σ \
         (plug/crystal when ≥ {PLUG_MIN_SPAN} σ)",
        settings.psi6_crystal
    ));

    let steady = averaging_verdict(&window);

    // Mass per unit length from the output ρ column (checks normalisation and that no populated
    // bin was dropped).
    let mass_line: f64 = full.cols[col("rho")]
        .iter()
        .filter(|v| v.is_finite())
        .sum::<f64>()
        * settings.dy;
    let expected = store.total_mass / store.length;
    // Global power balance: total dissipation over the work of gravity, Σ P / Σ m g·c; 1 in
    // steady flow (the energy of the whole column is constant), above 1 while it decelerates.
    // A check of the engine's per-contact `power` independent of any binning.
    let gx = theta.sin();
    let gy = -theta.cos();
    let power_ratio = |sums: &[f64], field: usize| {
        let (mut d, mut w) = (0.0, 0.0);
        for s in 0..ns {
            d += sums[s * NF + field];
            w += gx * sums[s * NF + PX] + gy * sums[s * NF + PY];
        }
        d / w
    };
    for (name, field) in [
        ("dissipation_over_gravity_work", DISS),
        ("dissipation_work_over_gravity_work", WDISS),
    ] {
        let pr = power_ratio(&total, field);
        let pr_reps: Vec<f64> = (0..n_groups)
            .map(|g| {
                let sums: Vec<f64> = total.iter().zip(&groups[g]).map(|(t, x)| t - x).collect();
                power_ratio(&sums, field)
            })
            .collect();
        let pr_err = jk(&pr_reps);
        bulk.insert(name.into(), (pr, pr_err));
        notes.push(format!(
            "global power balance: {name} = {pr:.5} ± {pr_err:.5}"
        ));
    }
    let mass_ratio = mass_line / expected;
    if store.n_clipped > 0 {
        notes.push(format!(
            "{} disk/contact samples fell outside the slab range",
            store.n_clipped
        ));
    }

    // Table.
    let mut t = Table::new();
    let push = |t: &mut Table, name: &str, v: Vec<f64>| {
        t.push_f64(name, v)
            .map_err(|e| MeasureError::Corrupt(e.to_string()))
    };
    push(&mut t, "y", y.clone())?;
    t.push_str("region", region)
        .map_err(|e| MeasureError::Corrupt(e.to_string()))?;
    for (c, name) in COLUMNS.iter().enumerate() {
        push(&mut t, name, full.cols[c].clone())?;
        push(&mut t, &format!("{name}_err"), errs[c].clone())?;
    }
    let md = &mut t.metadata;
    md.insert("profile.dy".into(), format!("{:?}", settings.dy));
    md.insert("profile.dy_fine".into(), format!("{h:?}"));
    md.insert("profile.block_tau".into(), format!("{group_tau:?}"));
    md.insert("profile.corr_tau".into(), format!("{corr_tau:?}"));
    md.insert("profile.n_groups".into(), n_groups.to_string());
    md.insert("profile.err_scale".into(), format!("{err_scale:?}"));
    md.insert("profile.blocking".into(), blocking);
    md.insert(
        "profile.error_method".into(),
        format!(
            "jackknife over groups of consecutive blocks (leave one group out), groups ≥ {BLOCK_TAUS} \
             τ_int of the slowest of the bulk quantities' per-block series and the series' ke, \
             vx_mean (Sokal window); finite-group correction per bulk quantity from its own ρ_k, \
             other errors × {err_scale:?}"
        ),
    );
    md.insert(
        "profile.units".into(),
        "y σ; nu 1; rho m/σ²; vx,vy √(gσ); spin,shear_rate √(g/σ); T,T_rot m g σ; S,N,N_xx m g/σ; \
         dissipation m g^{3/2} σ^{-3/2}; q_y m g^{3/2} σ^{-1/2}; load m/σ; derived columns dimensionless"
            .into(),
    );
    md.insert("profile.notes".into(), notes.join("\n"));

    let summary = RunSummary {
        surface,
        surface_err,
        bulk_lo,
        bulk_hi,
        bottom_hi: settings.bottom,
        steady,
        crystallized,
        block_tau: group_tau,
        corr_tau,
        n_blocks: n_groups,
        bulk,
        mass_ratio,
        bulk_drift,
        error_basis,
    };
    Ok((t, summary))
}
