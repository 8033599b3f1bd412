//! The profile table: one row per bin, every column with its error, and the metadata that
//! documents how the errors were made.
use super::errors::ErrorPlan;
use super::estimate::Estimate;
use super::regions::Regions;
use super::{ProfileSettings, COLUMNS};
use crate::measure::blocks::BLOCK_TAUS;
use crate::measure::MeasureError;
use crate::table::Table;

/// The table of [`super::compute_profiles`] (its doc lists the columns and metadata keys), all but
/// `profile.notes`, which the caller adds once every stage has written its notes.
pub(super) fn profile_table(
    regions: Regions,
    full: &Estimate,
    errs: &[Vec<f64>],
    plan: &ErrorPlan,
    settings: &ProfileSettings,
    dy_fine: f64,
    blocking: String,
) -> Result<Table, MeasureError> {
    let (h, group_tau, corr_tau, n_groups, err_scale) = (
        dy_fine,
        plan.group_tau,
        plan.corr_tau,
        plan.n_groups,
        plan.err_scale,
    );
    let mut t = Table::new();
    let push = |t: &mut Table, name: &str, v: Vec<f64>| {
        t.push_f64(name, v)
            .map_err(|e| MeasureError::Corrupt(e.to_string()))
    };
    push(&mut t, "y", regions.y)?;
    t.push_str("region", regions.region)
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
    Ok(t)
}
