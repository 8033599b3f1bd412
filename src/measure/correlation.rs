//! Pre-collisional velocity correlations from stored snapshots: the collisional temperature of
//! Mitarai & Nakanishi, PRE 75, 031305 (2007).
//!
//! Molecular chaos (the assumption of kinetic theory) says that two disks about to collide have
//! independent velocities. Then the normal relative velocity g_n = (c_i − c_j)·n of approaching
//! pairs at contact is distributed as exp(−g_n²/4T) (each component of c_i − c_j has variance
//! 2T, T per degree of freedom, m = 1), and weighting by the collision flux |g_n| gives
//! ⟨g_n²⟩_coll = Σ|g_n|³/Σ|g_n| = 4T. We define the collisional temperature by
//!
//! ```text
//! T_c = Σ|g_n|³ / (4 Σ|g_n|)     (approaching pairs with a gap in (0, δ]),
//! ```
//!
//! so that T_c = T without correlations, and measure χ = T_c/T. c are the fluctuation velocities
//! about the mean flow u(y) of the same snapshots (bins of `dy`, linear between bin centres);
//! n = (x_i − x_j)/|x_i − x_j| (periodic in x). Pairs already in contact (gap ≤ 0) are not
//! "pre-collisional" in a soft-disk flow (many are enduring contacts) and are left out; δ is a
//! parameter (docs/theory.md).
//!
//! Not part of the simulation: reads snapshots only, so changing it re-runs no simulation.
use super::MeasureError;

/// One snapshot of the flowing disks (slices of equal length).
#[derive(Debug, Clone, Copy)]
pub struct Frame<'a> {
    pub x: &'a [f64],
    pub y: &'a [f64],
    pub vx: &'a [f64],
    pub vy: &'a [f64],
    pub radius: &'a [f64],
}

/// Mean flow u(y) = (⟨v_x⟩, ⟨v_y⟩) of a set of frames, in bins of width `dy` from y = 0.
#[derive(Debug, Clone, PartialEq)]
pub struct MeanFlow {
    pub dy: f64,
    /// Per bin: mean v_x, mean v_y, count (NaN means where a bin is empty).
    pub vx: Vec<f64>,
    pub vy: Vec<f64>,
    pub n: Vec<usize>,
}

impl MeanFlow {
    /// Bin the disks of every frame by centre height.
    pub fn of(frames: &[Frame], dy: f64) -> Result<MeanFlow, MeasureError> {
        if !(dy.is_finite() && dy > 0.0) {
            return Err(MeasureError::Config(format!(
                "bin width dy = {dy} must be > 0"
            )));
        }
        let ymax = frames
            .iter()
            .flat_map(|f| f.y.iter().copied())
            .filter(|y| y.is_finite())
            .fold(0.0f64, f64::max);
        let nb = (ymax / dy).floor() as usize + 1;
        let (mut sx, mut sy, mut n) = (vec![0.0; nb], vec![0.0; nb], vec![0usize; nb]);
        for f in frames {
            for i in 0..f.y.len() {
                if !(f.y[i].is_finite() && f.y[i] >= 0.0) {
                    continue;
                }
                let b = ((f.y[i] / dy).floor() as usize).min(nb - 1);
                sx[b] += f.vx[i];
                sy[b] += f.vy[i];
                n[b] += 1;
            }
        }
        let mean = |s: &[f64]| -> Vec<f64> {
            s.iter()
                .zip(&n)
                .map(|(&v, &k)| if k > 0 { v / k as f64 } else { f64::NAN })
                .collect()
        };
        Ok(MeanFlow {
            dy,
            vx: mean(&sx),
            vy: mean(&sy),
            n,
        })
    }

    /// u(y): linear between the centres of the nearest non-empty bins (constant beyond the ends).
    pub fn at(&self, y: f64) -> (f64, f64) {
        if !y.is_finite() {
            return (f64::NAN, f64::NAN);
        }
        let c = |b: usize| (b as f64 + 0.5) * self.dy;
        let filled: Vec<usize> = (0..self.n.len()).filter(|&b| self.n[b] > 0).collect();
        let (Some(&first), Some(&last)) = (filled.first(), filled.last()) else {
            return (0.0, 0.0);
        };
        if y <= c(first) {
            return (self.vx[first], self.vy[first]);
        }
        if y >= c(last) {
            return (self.vx[last], self.vy[last]);
        }
        let k = filled.partition_point(|&b| c(b) <= y);
        let (a, b) = (filled[k - 1], filled[k]);
        let s = (y - c(a)) / (c(b) - c(a));
        (
            self.vx[a] + s * (self.vx[b] - self.vx[a]),
            self.vy[a] + s * (self.vy[b] - self.vy[a]),
        )
    }
}

/// The measured collisional temperature of a region.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct CollisionalTemperature {
    /// T = ⟨|c|²⟩/2 over the disks with centres in the region.
    pub t: f64,
    /// T_c = Σ|g_n|³/(4Σ|g_n|) over the approaching near-contact pairs whose midpoint is in it.
    pub t_c: f64,
    /// χ = T_c/T.
    pub chi: f64,
    /// Standard error of χ from the frame-to-frame scatter (NaN with fewer than 2 frames).
    pub chi_err: f64,
    pub disks: usize,
    pub pairs: usize,
}

/// Sums of one frame over one region (a bin or the bulk): Σ|c|², disks, Σ|g_n|, Σ|g_n|³, pairs.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
struct Sums {
    c2: f64,
    disks: usize,
    g1: f64,
    g3: f64,
    pairs: usize,
}

impl Sums {
    fn add(&mut self, o: &Sums) {
        self.c2 += o.c2;
        self.disks += o.disks;
        self.g1 += o.g1;
        self.g3 += o.g3;
        self.pairs += o.pairs;
    }
    fn minus(&self, o: &Sums) -> Sums {
        Sums {
            c2: self.c2 - o.c2,
            disks: self.disks - o.disks,
            g1: self.g1 - o.g1,
            g3: self.g3 - o.g3,
            pairs: self.pairs - o.pairs,
        }
    }
    fn t(&self) -> f64 {
        self.c2 / (2.0 * self.disks as f64)
    }
    fn t_c(&self) -> f64 {
        self.g3 / (4.0 * self.g1)
    }
    /// χ = T_c/T; NaN without a disk or an approaching pair.
    fn chi(&self) -> f64 {
        if self.disks == 0 || self.pairs == 0 {
            f64::NAN
        } else {
            self.t_c() / self.t()
        }
    }
}

fn check_args(length: f64, gap: f64) -> Result<(), MeasureError> {
    if !(length.is_finite() && length > 0.0) {
        return Err(MeasureError::Config(format!("length {length} must be > 0")));
    }
    if !(gap.is_finite() && gap > 0.0) {
        return Err(MeasureError::Config(format!(
            "pair gap δ = {gap} must be > 0"
        )));
    }
    Ok(())
}

/// The sums of one frame in each of `n_regions` regions: a disk counts in `region(y_i)`, a pair
/// in `region(midpoint y)` (None: in no region). Fluctuations about `flow`, pairs with a gap in
/// (0, `gap`], periodic length `length` in x.
fn frame_sums(
    f: &Frame,
    flow: &MeanFlow,
    length: f64,
    gap: f64,
    n_regions: usize,
    region: impl Fn(f64) -> Option<usize>,
) -> Result<Vec<Sums>, MeasureError> {
    let n = f.x.len();
    if [f.y.len(), f.vx.len(), f.vy.len(), f.radius.len()]
        .iter()
        .any(|&k| k != n)
    {
        return Err(MeasureError::Corrupt(
            "snapshot columns of different lengths".into(),
        ));
    }
    let mut out = vec![Sums::default(); n_regions];
    let c: Vec<(f64, f64)> = (0..n)
        .map(|i| {
            let (ux, uy) = flow.at(f.y[i]);
            (f.vx[i] - ux, f.vy[i] - uy)
        })
        .collect();
    for (&yi, ci) in f.y.iter().zip(&c) {
        if let Some(r) = region(yi).filter(|&r| r < n_regions) {
            out[r].c2 += ci.0 * ci.0 + ci.1 * ci.1;
            out[r].disks += 1;
        }
    }
    // Pairs: sweep in y (sorted), |Δy| ≤ R_i + R_j + δ.
    let rmax = f.radius.iter().copied().fold(0.0f64, f64::max);
    let mut order: Vec<usize> = (0..n).filter(|&i| f.y[i].is_finite()).collect();
    order.sort_by(|&a, &b| f.y[a].total_cmp(&f.y[b]));
    for a in 0..order.len() {
        let i = order[a];
        for &j in &order[a + 1..] {
            let dy = f.y[j] - f.y[i];
            if dy > 2.0 * rmax + gap {
                break;
            }
            let Some(r) = region(0.5 * (f.y[i] + f.y[j])).filter(|&r| r < n_regions) else {
                continue;
            };
            let mut dx = f.x[i] - f.x[j];
            dx -= length * (dx / length).round();
            let dyij = f.y[i] - f.y[j];
            let d = (dx * dx + dyij * dyij).sqrt();
            let s = d - f.radius[i] - f.radius[j];
            if !(s > 0.0 && s <= gap) {
                continue;
            }
            let gn = ((c[i].0 - c[j].0) * dx + (c[i].1 - c[j].1) * dyij) / d;
            if gn < 0.0 {
                let g = -gn;
                out[r].g1 += g;
                out[r].g3 += g * g * g;
                out[r].pairs += 1;
            }
        }
    }
    Ok(out)
}

/// T_c and T of the disks with centres in [y_lo, y_hi] over `frames`, with fluctuations about
/// `flow`, pairs with a gap in (0, `gap`] (periodic length `length` in x).
pub fn collisional_temperature(
    frames: &[Frame],
    flow: &MeanFlow,
    length: f64,
    y_lo: f64,
    y_hi: f64,
    gap: f64,
) -> Result<CollisionalTemperature, MeasureError> {
    check_args(length, gap)?;
    let inside = |y: f64| (y >= y_lo && y <= y_hi).then_some(0);
    let mut per = Vec::with_capacity(frames.len());
    for f in frames {
        per.push(frame_sums(f, flow, length, gap, 1, inside)?[0]);
    }
    let mut sum = Sums::default();
    per.iter().for_each(|p| sum.add(p));
    if sum.disks == 0 || sum.pairs == 0 {
        return Err(MeasureError::NotEnoughData(format!(
            "{} disks and {} approaching near-contact pairs in y ∈ [{y_lo}, {y_hi}]",
            sum.disks, sum.pairs
        )));
    }
    // Frame-to-frame scatter of χ (frames ≥ 10 τ apart are nearly independent at these T).
    let chis: Vec<f64> = per.iter().map(Sums::chi).filter(|c| !c.is_nan()).collect();
    let chi_err = if chis.len() >= 2 {
        let m = chis.iter().sum::<f64>() / chis.len() as f64;
        let v = chis.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (chis.len() - 1) as f64;
        (v / chis.len() as f64).sqrt()
    } else {
        f64::NAN
    };
    Ok(CollisionalTemperature {
        t: sum.t(),
        t_c: sum.t_c(),
        chi: sum.chi(),
        chi_err,
        disks: sum.disks,
        pairs: sum.pairs,
    })
}

/// χ = T_c/T per bin of a profile and over its bulk, with jackknife errors.
#[derive(Debug, Clone, PartialEq)]
pub struct ChiProfile {
    /// Per bin (NaN where the bin holds no disk or no approaching near-contact pair; errors NaN
    /// with fewer than 2 groups holding data, or when leaving one group out leaves no pair).
    pub chi: Vec<f64>,
    pub chi_err: Vec<f64>,
    /// Approaching near-contact pairs counted per bin (midpoint in the bin).
    pub pairs: Vec<usize>,
    /// Over the bulk bins together: (χ, error, pairs).
    pub bulk: (f64, f64, usize),
    /// Groups holding at least one frame (the errors' groups).
    pub n_groups: usize,
}

/// χ per bin of `flow` (its width and number of bins, from y = 0) and over the bins `bulk`
/// (indices), from `frames`, each tagged with its group in `group` (consecutive frames of one
/// error group).
///
/// Each χ is a ratio of sums over all frames; its error is the jackknife over groups (leave one
/// group out, σ² = (n−1)/n Σ(χ_(k) − χ̄)²), the estimator of the profile's other columns, so
/// that groups as long as the profile's error groups (≥ 5 τ_int) carry the slow fluctuations
/// of T and T_c together (the caller applies the profile's finite-group factor).
pub fn chi_profile(
    frames: &[Frame],
    group: &[usize],
    flow: &MeanFlow,
    length: f64,
    bulk: &[usize],
    gap: f64,
) -> Result<ChiProfile, MeasureError> {
    check_args(length, gap)?;
    let (dy, n_bins) = (flow.dy, flow.n.len());
    if !(dy.is_finite() && dy > 0.0) {
        return Err(MeasureError::Config(format!(
            "bin width dy = {dy} must be > 0"
        )));
    }
    if group.len() != frames.len() {
        return Err(MeasureError::Config(format!(
            "{} group tags for {} frames",
            group.len(),
            frames.len()
        )));
    }
    let n_groups = group.iter().map(|&g| g + 1).max().unwrap_or(0);
    // Region nb is the bulk: a bin's sums are also added to it below.
    let bin = |y: f64| {
        let b = (y / dy).floor();
        (b >= 0.0 && b < n_bins as f64).then_some(b as usize)
    };
    let mut by_group = vec![vec![Sums::default(); n_bins + 1]; n_groups];
    for (f, &g) in frames.iter().zip(group) {
        let s = frame_sums(f, flow, length, gap, n_bins, bin)?;
        for (b, sb) in s.iter().enumerate() {
            by_group[g][b].add(sb);
            if bulk.contains(&b) {
                by_group[g][n_bins].add(sb);
            }
        }
    }
    let mut total = vec![Sums::default(); n_bins + 1];
    for gs in &by_group {
        for (t, s) in total.iter_mut().zip(gs) {
            t.add(s);
        }
    }
    let jack = |r: usize| -> f64 {
        let used: Vec<f64> = by_group
            .iter()
            .filter(|gs| gs[r].pairs > 0 || gs[r].disks > 0)
            .map(|gs| total[r].minus(&gs[r]).chi())
            .collect();
        let n = used.len();
        if n < 2 || used.iter().any(|c| c.is_nan()) {
            return f64::NAN;
        }
        let m = used.iter().sum::<f64>() / n as f64;
        ((n - 1) as f64 / n as f64 * used.iter().map(|c| (c - m).powi(2)).sum::<f64>()).sqrt()
    };
    Ok(ChiProfile {
        chi: (0..n_bins).map(|b| total[b].chi()).collect(),
        chi_err: (0..n_bins).map(jack).collect(),
        pairs: (0..n_bins).map(|b| total[b].pairs).collect(),
        bulk: (total[n_bins].chi(), jack(n_bins), total[n_bins].pairs),
        n_groups: {
            let mut g = group.to_vec();
            g.sort_unstable();
            g.dedup();
            g.len()
        },
    })
}
