//! From the stored blocks to one estimate: input checks, sums over groups of consecutive blocks,
//! and the columns and surface height of one set of summed blocks. The full run, every
//! leave-one-group-out replica and every single block go through the same [`Estimator`], so
//! their values are comparable bit for bit.
use super::columns::{columns, rebin, Norm};
use super::regions::surface_height;
use super::{col, ProfileContext, ProfileSettings};
use crate::measure::sample::{AREA, FIELDS, MASS_AREA, NF};
use crate::measure::{MeasureError, SampleStore};
use std::ops::Range;

/// Checks the settings, context and store shape; returns the number of stored slabs per bin.
pub(super) fn check_inputs(
    store: &SampleStore,
    ctx: &ProfileContext,
    settings: &ProfileSettings,
) -> Result<usize, MeasureError> {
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
    Ok(k)
}

/// The stored per-block fine-slab fields, checked for shape.
pub(super) struct Blocks<'a> {
    fields: Vec<&'a [f64]>,
    ns: usize,
}

impl<'a> Blocks<'a> {
    pub(super) fn new(store: &'a SampleStore) -> Result<Self, MeasureError> {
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
        Ok(Blocks { fields, ns })
    }

    /// Fine sums (slab-major) of groups of consecutive blocks.
    pub(super) fn sum_groups(&self, ranges: &[Range<usize>]) -> Vec<Vec<f64>> {
        let ns = self.ns;
        ranges
            .iter()
            .map(|r| {
                let mut g = vec![0.0; ns * NF];
                for b in r.clone() {
                    for (f, col) in self.fields.iter().enumerate() {
                        for s in 0..ns {
                            g[s * NF + f] += col[b * ns + s];
                        }
                    }
                }
                g
            })
            .collect()
    }
}

/// The sums of all blocks but one group: `total` − `group`.
pub(super) fn leave_out(total: &[f64], group: &[f64]) -> Vec<f64> {
    total.iter().zip(group).map(|(t, x)| t - x).collect()
}

/// Number of output bins: up to the highest one holding any disk area.
pub(super) fn bins_with_area(total: &[f64], ns: usize, k: usize) -> Result<usize, MeasureError> {
    let n_bins_all = ns.div_ceil(k);
    let top_slab = (0..ns).rev().find(|&s| total[s * NF + AREA] > 0.0);
    let Some(top_slab) = top_slab else {
        return Err(MeasureError::NotEnoughData(
            "no disk area in any slab".into(),
        ));
    };
    Ok((top_slab / k + 1).min(n_bins_all))
}

/// Everything computed from one set of summed blocks.
pub(super) struct Estimate {
    pub(super) cols: Vec<Vec<f64>>,
    pub(super) surface: f64,
}

/// What an estimate needs besides the sums: binning, normalisation and the run's particle density
/// (from the whole run, the same for every estimate).
pub(super) struct Estimator<'a> {
    ns: usize,
    k: usize,
    h: f64,
    spb: f64,
    length: f64,
    theta: f64,
    rho_p: f64,
    n_bins: usize,
    settings: &'a ProfileSettings,
}

impl<'a> Estimator<'a> {
    pub(super) fn new(
        store: &SampleStore,
        ctx: &ProfileContext,
        settings: &'a ProfileSettings,
        k: usize,
        total: &[f64],
        n_bins: usize,
    ) -> Self {
        let ns = store.n_slabs;
        let theta = ctx.theta_deg.to_radians();
        let area_sum: f64 = (0..ns).map(|s| total[s * NF + AREA]).sum();
        let massa_sum: f64 = (0..ns).map(|s| total[s * NF + MASS_AREA]).sum();
        let rho_p = massa_sum / area_sum;
        Estimator {
            ns,
            k,
            h: store.dy_fine,
            spb: store.samples_per_block as f64,
            length: store.length,
            theta,
            rho_p,
            n_bins,
            settings,
        }
    }

    /// Columns (truncated to the output bins) and surface height of `sums` over `n_blocks` blocks.
    pub(super) fn estimate(&self, sums: &[f64], n_blocks: usize) -> Estimate {
        let settings = self.settings;
        let bins = rebin(sums, self.ns, self.k, self.h);
        let norm = Norm {
            n_samples: n_blocks as f64 * self.spb,
            length: self.length,
            dy: settings.dy,
            cos: self.theta.cos(),
            sin: self.theta.sin(),
            rho_p: self.rho_p,
        };
        let mut cols = columns(&bins, &norm);
        for c in cols.iter_mut() {
            c.truncate(self.n_bins);
        }
        let surface = surface_height(&cols[col("nu")], settings.dy, settings);
        Estimate { cols, surface }
    }
}
