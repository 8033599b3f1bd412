//! Whole-column checks independent of the binning details: mass per unit length and the global
//! power balance.
use super::col;
use super::errors::ErrorPlan;
use super::estimate::{leave_out, Estimate};
use crate::measure::sample::{DISS, NF, PX, PY, WDISS};
use crate::measure::SampleStore;
use std::collections::BTreeMap;

/// Mass per unit length from the output ρ column over the expected N m / L (checks normalisation
/// and that no populated bin was dropped).
pub(super) fn mass_ratio(full: &Estimate, store: &SampleStore, dy: f64) -> f64 {
    let mass_line: f64 = full.cols[col("rho")]
        .iter()
        .filter(|v| v.is_finite())
        .sum::<f64>()
        * dy;
    let expected = store.total_mass / store.length;
    mass_line / expected
}

/// Global power balance: total dissipation over the work of gravity, Σ P / Σ m g·c; 1 in
/// steady flow (the energy of the whole column is constant), above 1 while it decelerates.
/// A check of the engine's per-contact `power` independent of any binning. Inserted into `bulk`
/// (engine's and work-based dissipation) with jackknife errors over the groups.
pub(super) fn power_balance(
    total: &[f64],
    groups: &[Vec<f64>],
    ns: usize,
    theta: f64,
    plan: &ErrorPlan,
    bulk: &mut BTreeMap<String, (f64, f64)>,
    notes: &mut Vec<String>,
) {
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
        let pr = power_ratio(total, field);
        let pr_reps: Vec<f64> = (0..plan.n_groups)
            .map(|g| power_ratio(&leave_out(total, &groups[g]), field))
            .collect();
        let pr_err = plan.jk(&pr_reps);
        bulk.insert(name.into(), (pr, pr_err));
        notes.push(format!(
            "global power balance: {name} = {pr:.5} ± {pr_err:.5}"
        ));
    }
}
