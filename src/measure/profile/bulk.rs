//! Bulk means of the profile columns with their errors, the energy-balance closure over the
//! bulk, the per-block bulk scalars whose correlation sets the errors, and the half-to-half drift.
use super::errors::ErrorPlan;
use super::estimate::{Blocks, Estimate, Estimator};
use super::{col, COLUMNS};
use std::collections::BTreeMap;

/// Mean over `idx` of column values (NaN if any is NaN or idx empty).
pub(super) fn mean_over(v: &[f64], idx: &[usize]) -> f64 {
    if idx.is_empty() {
        return f64::NAN;
    }
    idx.iter().map(|&b| v[b]).sum::<f64>() / idx.len() as f64
}

/// The reported bulk quantities whose own correlation sets the error: bulk means of ν, v_x,
/// T/γ̇², S/N, T_rot/T, ∂q/(Sγ̇) and the energy residual over the production, in that order.
/// `cols` are one estimate's columns (possibly of a single stored block).
pub(super) fn bulk_scalars(
    cols: &[Vec<f64>],
    bulk_idx: &[usize],
    n_bins: usize,
) -> Vec<(&'static str, f64)> {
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

/// Bulk mean of every column (`mu` also as `S_over_N`) and the energy residuals over the bulk
/// production S γ̇, each with its jackknife error over the replicas `reps`.
pub(super) fn bulk_means(
    full: &Estimate,
    reps: &[Estimate],
    bulk_idx: &[usize],
    n_bins: usize,
    plan: &ErrorPlan,
) -> BTreeMap<String, (f64, f64)> {
    let mut bulk = BTreeMap::new();
    for (c, name) in COLUMNS.iter().enumerate() {
        let v = mean_over(&full.cols[c], bulk_idx);
        let r: Vec<f64> = reps
            .iter()
            .map(|e| mean_over(&e.cols[c], bulk_idx))
            .collect();
        let key = if *name == "mu" { "S_over_N" } else { name };
        bulk.insert(name.to_string(), (v, plan.jk_of(key, &r)));
    }
    if let Some(&v) = bulk.get("mu") {
        bulk.insert("S_over_N".into(), v);
    }
    // Energy balance closure relative to the production S γ̇ (ratio of bulk means).
    let rel = |cols: &[Vec<f64>], res: &str| {
        let res = mean_over(&cols[col(res)], bulk_idx);
        let prod: Vec<f64> = (0..n_bins)
            .map(|b| cols[col("S")][b] * cols[col("shear_rate")][b])
            .collect();
        res / mean_over(&prod, bulk_idx)
    };
    for (key, res) in [
        ("energy_residual_over_Sgdot", "energy_residual"),
        ("energy_residual_work_over_Sgdot", "energy_residual_work"),
    ] {
        let r: Vec<f64> = reps.iter().map(|e| rel(&e.cols, res)).collect();
        bulk.insert(key.into(), (rel(&full.cols, res), plan.jk_of(key, &r)));
    }
    bulk
}

/// Half-to-half drift of the bulk means (second half − first half, 2 × the whole window's
/// error); empty for fewer than 4 stored blocks.
pub(super) fn bulk_drift(
    blocks: &Blocks,
    est: &Estimator,
    bulk: &BTreeMap<String, (f64, f64)>,
    bulk_idx: &[usize],
    nbk: usize,
) -> BTreeMap<String, (f64, f64)> {
    let mut bulk_drift = BTreeMap::new();
    if !bulk_idx.is_empty() && nbk >= 4 {
        let h2 = nbk / 2;
        let halves = blocks.sum_groups(&[0..h2, h2..2 * h2]);
        let (e1, e2) = (est.estimate(&halves[0], h2), est.estimate(&halves[1], h2));
        for (c, name) in COLUMNS.iter().enumerate() {
            let d = mean_over(&e2.cols[c], bulk_idx) - mean_over(&e1.cols[c], bulk_idx);
            let err = bulk.get(*name).map_or(f64::NAN, |v| 2.0 * v.1);
            bulk_drift.insert(name.to_string(), (d, err));
        }
        if let Some(&v) = bulk_drift.get("mu") {
            bulk_drift.insert("S_over_N".into(), v);
        }
    }
    bulk_drift
}
