//! Conversions between stage outputs and [`Table`]s, and the units written into file metadata.
use super::simulate::{SimOutput, Snapshot};
use crate::dem::SeriesSample;
use crate::table::Table;
use std::collections::BTreeMap;

/// Units of the known columns (σ = m = g = 1, τ = √(σ/g)); written as JSON into `units` metadata.
pub fn units() -> BTreeMap<&'static str, &'static str> {
    BTreeMap::from([
        ("theta_deg", "degree"),
        ("H", "sigma (nominal depth, N = H*L)"),
        ("bc", "BC1 = base disks of diameter 2 sigma, BC2 = sigma"),
        ("key", "simulation cache key (sha256)"),
        ("y", "sigma (bin centre above the base disks' centre line)"),
        ("nu", "1 (area fraction)"),
        ("vx", "sigma/tau"),
        ("spin", "1/tau"),
        ("shear_rate", "1/tau"),
        ("T", "m sigma^2/tau^2 = m g sigma"),
        ("T_rot", "m sigma^2/tau^2 = m g sigma"),
        ("S", "m g / sigma (2D stress)"),
        ("N", "m g / sigma (2D stress, compressive positive)"),
        ("dissipation", "m g / (sigma tau) (power per area)"),
        ("q_y", "m g / tau (energy flux)"),
        ("dq_dy", "m g / (sigma tau)"),
        ("psi6", "1"),
        ("t", "tau (from the start of the run)"),
        ("ke", "m g sigma per flowing disk"),
        ("ke_rot", "m g sigma per flowing disk"),
        ("vx_mean", "sigma/tau"),
        ("surface", "sigma"),
        ("max_overlap", "sigma"),
        ("phase", "transient | average"),
        ("x", "sigma"),
        ("vy", "sigma/tau"),
        ("omega", "1/tau"),
        ("radius", "sigma"),
        // The remaining profile columns (probe of session 16: their units were missing).
        (
            "region",
            "bottom | bulk | surface | other (measurement layer of the bin)",
        ),
        ("rho", "m / sigma^2 (mass per area)"),
        ("half_vorticity", "1/tau (-1/2 dvx/dy)"),
        ("N_xx", "m g / sigma (2D stress, compressive positive)"),
        (
            "dissipation_work",
            "m g / (sigma tau) (power per area, from the contact work)",
        ),
        ("coordination", "1 (contacts per disk)"),
        (
            "load",
            "m g / sigma (weight of the layer above y per length)",
        ),
        ("N_balance", "1 (N / (load cos theta))"),
        ("S_balance", "1 (S / (load sin theta))"),
        (
            "energy_residual",
            "m g / (sigma tau) (-dq/dy + S gdot - dissipation)",
        ),
        (
            "energy_residual_work",
            "m g / (sigma tau) (-dq/dy + S gdot - dissipation_work)",
        ),
        ("N_over_T", "1 / sigma^2 (f1 of the theory)"),
        ("S_over_sqrtT_gdot", "m^(1/2) / sigma (f2 of the theory)"),
        ("Sgdot_over_T32", "1 / (m^(1/2) sigma^3) (f3 of the theory)"),
        ("T_over_gdot2", "m sigma^2"),
        ("dq_over_Sgdot", "1"),
        ("T_rot_over_T", "1"),
        ("inertial_number", "1 (I = gdot sigma / sqrt(N / rho_p))"),
        ("mu", "1 (S / N)"),
        ("chi", "1 (T_c / T, collisional temperature over T)"),
        (
            "chi_pairs",
            "count (approaching pairs in the estimate; a mean over replicas)",
        ),
        // Coordinates other than θ, H and bc, by their column names.
        ("L", "sigma (strip length)"),
        ("seed", "1 (start seed)"),
        ("replica", "1 (replica index; 0 = the manifest's seed)"),
        (
            "n_replicas",
            "count (replicas a row stands for: 1, or those holding the bin on a mean row)",
        ),
        ("kn", "m g / sigma (normal stiffness)"),
        ("model.mu", "1 (contact friction coefficient)"),
        ("restitution", "1 (normal restitution e_p)"),
        ("dt", "tau"),
        ("transient", "tau, or auto"),
        ("transient_max", "tau"),
        ("average", "tau, or auto"),
        ("average_max", "tau"),
        ("average_min", "tau (NaN: not set)"),
        ("average_check", "tau"),
        ("start", "auto | bagnold | random | continue"),
        (
            "target",
            "error targets of an auto averaging, quantity:target (none: fixed average)",
        ),
        (
            "bagnold_amplitude",
            "sigma^(-1/2) / tau (Bagnold coefficient A of the start)",
        ),
        ("kt_over_kn", "1"),
        ("gamma_n", "1/tau (normal damping)"),
        ("gamma_t", "1/tau (tangential damping)"),
        ("inertia_factor", "1 (I = inertia_factor m sigma^2)"),
        (
            "polydispersity",
            "1 (diameters uniform in [1-p, 1+p] sigma)",
        ),
        ("steady_window", "tau"),
        ("steady_check", "tau"),
        ("block", "tau"),
        ("sample_dt", "tau"),
        ("series_dt", "tau"),
        ("snapshot_dt", "tau"),
        ("skin", "sigma (neighbour-list skin)"),
        ("min_steps_per_collision", "1"),
        ("run.max_overlap", "sigma"),
        ("dy", "sigma (bin width)"),
        ("dy_fine", "sigma (sampler slab width)"),
        ("bottom", "sigma"),
        ("bulk_from_base", "sigma"),
        ("bulk_from_surface", "sigma"),
        ("psi6_crystal", "1"),
    ])
}

/// JSON of the units of `t`'s columns (`"*_err"` columns share their quantity's unit).
pub fn units_json(t: &Table) -> String {
    let u = units();
    let mut m = serde_json::Map::new();
    for n in t.names() {
        let base = n.strip_suffix("_err").unwrap_or(n);
        if let Some(v) = u.get(base) {
            m.insert(n.clone(), serde_json::Value::String((*v).into()));
        }
    }
    serde_json::Value::Object(m).to_string()
}

/// Time series → table (`phase` marks the samples at or after the start of averaging).
pub fn series_table(series: &[SeriesSample], avg_start: f64) -> Table {
    let mut t = Table::new();
    let col = |f: fn(&SeriesSample) -> f64| series.iter().map(f).collect::<Vec<_>>();
    t.push_f64("t", col(|s| s.t)).expect("cols");
    t.push_f64("ke", col(|s| s.ke)).expect("cols");
    t.push_f64("ke_rot", col(|s| s.ke_rot)).expect("cols");
    t.push_f64("vx_mean", col(|s| s.vx_mean)).expect("cols");
    t.push_f64("surface", col(|s| s.surface)).expect("cols");
    t.push_f64("max_overlap", col(|s| s.max_overlap))
        .expect("cols");
    // Half a step of slack: the start time is a whole number of steps.
    let phase = series
        .iter()
        .map(|s| {
            if s.t >= avg_start - 1e-9 * avg_start.max(1.0) {
                "average"
            } else {
                "transient"
            }
            .to_string()
        })
        .collect();
    t.push_str("phase", phase).expect("cols");
    t
}

/// Inverse of [`series_table`]; returns (all samples, averaging samples).
pub fn series_from_table(t: &Table) -> Result<(Vec<SeriesSample>, Vec<SeriesSample>), String> {
    let get = |n: &str| {
        t.f64(n)
            .ok_or_else(|| format!("series table lacks the f64 column `{n}`"))
    };
    let (tt, ke, kr, vx, su, mo) = (
        get("t")?,
        get("ke")?,
        get("ke_rot")?,
        get("vx_mean")?,
        get("surface")?,
        get("max_overlap")?,
    );
    let phase = t.str("phase").ok_or("series table lacks `phase`")?;
    let mut all = Vec::with_capacity(tt.len());
    let mut avg = Vec::new();
    for i in 0..tt.len() {
        let s = SeriesSample {
            t: tt[i],
            ke: ke[i],
            ke_rot: kr[i],
            vx_mean: vx[i],
            surface: su[i],
            max_overlap: mo[i],
        };
        all.push(s);
        if phase[i] == "average" {
            avg.push(s);
        }
    }
    Ok((all, avg))
}

/// Snapshots → long table (one row per snapshot and disk).
pub fn snapshots_table(snaps: &[Snapshot]) -> Table {
    let mut t = Table::new();
    let (mut si, mut ts, mut id) = (Vec::new(), Vec::new(), Vec::new());
    let (mut x, mut y, mut vx, mut vy, mut om, mut r) = (
        Vec::new(),
        Vec::new(),
        Vec::new(),
        Vec::new(),
        Vec::new(),
        Vec::new(),
    );
    for (k, s) in snaps.iter().enumerate() {
        let p = &s.particles;
        for i in 0..p.len() {
            si.push(k as i64);
            ts.push(s.t);
            id.push(i as i64);
            x.push(p.x[i]);
            y.push(p.y[i]);
            vx.push(p.vx[i]);
            vy.push(p.vy[i]);
            om.push(p.omega[i]);
            r.push(p.radius[i]);
        }
    }
    t.push_i64("snapshot", si).expect("cols");
    t.push_f64("t", ts).expect("cols");
    t.push_i64("id", id).expect("cols");
    t.push_f64("x", x).expect("cols");
    t.push_f64("y", y).expect("cols");
    t.push_f64("vx", vx).expect("cols");
    t.push_f64("vy", vy).expect("cols");
    t.push_f64("omega", om).expect("cols");
    t.push_f64("radius", r).expect("cols");
    t
}

/// Facts about a simulation, stored in `meta.json`'s `info`.
pub fn sim_info(out: &SimOutput) -> serde_json::Value {
    serde_json::json!({
        "transient": out.transient,
        "steps": out.steps,
        "n_flow": out.n_flow,
        "particle_steps": out.particle_steps,
        "n_series": out.series.len(),
        "n_snapshots": out.snapshots.len(),
    })
}

/// Write a value as TOML: unlike JSON, TOML keeps NaN and ±inf (a summary may hold NaN, e.g.
/// the drift of a window too short to judge), so the record reads back exactly.
pub fn to_toml<T: serde::Serialize>(v: &T) -> Result<String, String> {
    toml::to_string(v).map_err(|e| e.to_string())
}

/// Inverse of [`to_toml`].
pub fn from_toml<T: serde::de::DeserializeOwned>(s: &str) -> Result<T, String> {
    toml::from_str(s).map_err(|e| e.message().to_string())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::measure::profile::SteadyVerdictSummary;
    use crate::measure::RunSummary;

    #[test]
    fn summary_with_nan_and_inf_round_trips() {
        let s = RunSummary {
            surface: 51.25,
            surface_err: f64::NAN,
            bulk_lo: 15.0,
            bulk_hi: f64::INFINITY,
            bottom_hi: 10.0,
            steady: SteadyVerdictSummary {
                steady: false,
                drift: f64::NAN,
                drift_err: f64::NEG_INFINITY,
                detail: "x \"y\"\nz".into(),
            },
            crystallized: true,
            crystal_band: Some(crate::measure::profile::CrystalBand {
                y_lo: 12.0,
                y_hi: 19.5,
                width: 7.5,
                peak: 0.81,
                threshold: 0.75,
            }),
            block_tau: 20.0,
            corr_tau: 0.1 + 0.2,
            n_blocks: 7,
            bulk: [
                ("nu".to_string(), (0.8, f64::NAN)),
                ("T".to_string(), (1e-300, 2.5)),
            ]
            .into_iter()
            .collect(),
            mass_ratio: 1.0,
            bulk_drift: Default::default(),
            error_basis: Default::default(),
        };
        let text = to_toml(&s).unwrap();
        let back: RunSummary = from_toml(&text).unwrap();
        // NaN != NaN: compare the TOML forms and a few fields.
        assert_eq!(to_toml(&back).unwrap(), text);
        assert!(back.surface_err.is_nan() && back.steady.drift.is_nan());
        assert_eq!(back.bulk_hi, f64::INFINITY);
        assert_eq!(back.corr_tau, 0.1 + 0.2);
        assert_eq!(back.bulk["T"], (1e-300, 2.5));
        assert_eq!(back.steady.detail, s.steady.detail);
        assert_eq!(back.crystal_band, s.crystal_band);
    }
}
