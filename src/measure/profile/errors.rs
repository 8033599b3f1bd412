//! Error planning: correlation times of the bulk quantities and the series, the grouping of the
//! stored blocks they imply, the finite-group factors, the lower-bound guard, and the jackknife
//! errors and blocking check that rest on that grouping.
use super::bulk::{bulk_scalars, mean_over};
use super::estimate::{leave_out, Blocks, Estimate, Estimator};
use super::regions::Regions;
use super::{col, ErrorBasis, COLUMNS};
use crate::dem::SeriesSample;
use crate::measure::blocks::{
    group_ranges, jackknife_err, plan_groups, Autocorr, BLOCK_TAUS, MIN_RUN_TAUS,
};
use std::collections::BTreeMap;
use std::ops::Range;

/// The grouping of the stored blocks used for every error, and the factors applied to the
/// jackknife errors.
pub(super) struct ErrorPlan {
    pub(super) ranges: Vec<Range<usize>>,
    pub(super) n_groups: usize,
    pub(super) group_tau: f64,
    pub(super) corr_tau: f64,
    /// Factor for every error that is not a bulk quantity's own (the largest correction).
    pub(super) err_scale: f64,
    /// Each bulk quantity's own finite-group factor, by name.
    quantity_scale: BTreeMap<String, f64>,
    pub(super) error_basis: ErrorBasis,
}

impl ErrorPlan {
    /// Jackknife error of replicas `r`, with the common factor.
    pub(super) fn jk(&self, r: &[f64]) -> f64 {
        jackknife_err(r) * self.err_scale
    }

    /// Jackknife error of the bulk quantity `name` (its own factor, else the common one).
    pub(super) fn jk_of(&self, name: &str, r: &[f64]) -> f64 {
        jackknife_err(r)
            * self
                .quantity_scale
                .get(name)
                .copied()
                .unwrap_or(self.err_scale)
    }
}

/// Measure the correlation times and plan the groups. τ_int is measured on the series of every
/// reported bulk quantity itself — its value in each stored block, from that block's sums over
/// the run's bulk bins — and on the fine-sampled ke and vx_mean of the series (fast modes shorter
/// than a block). The slowest of them sets the group length; each bulk quantity's finite-group
/// correction uses its own ρ_k, every other error the largest correction.
pub(super) fn plan_errors(
    window: &[SeriesSample],
    blocks: &Blocks,
    est: &Estimator,
    regions: &Regions,
    nbk: usize,
    block_tau: f64,
    notes: &mut Vec<String>,
) -> ErrorPlan {
    let (bulk_idx, n_bins) = (&regions.bulk_idx, regions.y.len());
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
        let single: Vec<Range<usize>> = (0..nbk).map(|b| b..b + 1).collect();
        let per_block: Vec<Vec<(&str, f64)>> = blocks
            .sum_groups(&single)
            .iter()
            .map(|g| bulk_scalars(&est.estimate(g, 1).cols, bulk_idx, n_bins))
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
    ErrorPlan {
        ranges,
        n_groups,
        group_tau,
        corr_tau,
        err_scale,
        quantity_scale,
        error_basis,
    }
}

/// Jackknife error of every column in every bin, from the replicas.
pub(super) fn column_errors(reps: &[Estimate], n_bins: usize, plan: &ErrorPlan) -> Vec<Vec<f64>> {
    (0..COLUMNS.len())
        .map(|c| {
            (0..n_bins)
                .map(|b| {
                    let r: Vec<f64> = reps.iter().map(|e| e.cols[c][b]).collect();
                    plan.jk(&r)
                })
                .collect()
        })
        .collect()
}

/// Blocking check: jackknife errors of the bulk means of T and S for groups of 1, 2, 4, …
/// stored blocks (while ≥ 4 groups remain); they should plateau once groups exceed the
/// correlation time. Recorded in the metadata beside the group length actually used.
pub(super) fn blocking_check(
    blocks: &Blocks,
    est: &Estimator,
    total: &[f64],
    bulk_idx: &[usize],
    nbk: usize,
    block_tau: f64,
) -> String {
    let mut lines = Vec::new();
    let mut f = 1usize;
    while nbk / f >= 4 {
        let rr = group_ranges(nbk, nbk / f);
        let gs = blocks.sum_groups(&rr);
        let (mut rt, mut rs) = (Vec::new(), Vec::new());
        for (g, r) in gs.iter().zip(&rr) {
            let sums = leave_out(total, g);
            let e = est.estimate(&sums, nbk - r.len());
            rt.push(mean_over(&e.cols[col("T")], bulk_idx));
            rs.push(mean_over(&e.cols[col("S")], bulk_idx));
        }
        lines.push(format!(
            "{:.3} τ: err(T) {:.3e}, err(S) {:.3e}",
            f as f64 * block_tau,
            jackknife_err(&rt),
            jackknife_err(&rs)
        ));
        f *= 2;
    }
    lines.join("; ")
}
