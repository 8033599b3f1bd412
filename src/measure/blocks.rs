//! Block-average statistics: integrated autocorrelation time, standard error from block means,
//! jackknife over blocks, and the grouping of stored blocks into longer ones.

/// Mean of a slice (NaN when empty).
pub fn mean(x: &[f64]) -> f64 {
    if x.is_empty() {
        return f64::NAN;
    }
    x.iter().sum::<f64>() / x.len() as f64
}

/// Blocks (or jackknife groups) are at least this many integrated autocorrelation times long.
///
/// Why 5: for blocks of b samples the variance of the block means underestimates the variance of
/// the mean by the fraction ≈ 2 Σ_k min(k, b) ρ_k / (2 τ_int b) — for an exponential decay
/// about τ_int/b (Flyvbjerg & Petersen, J. Chem. Phys. 91, 461 (1989)). At b = 2 τ_int (the old
/// rule) that is ≈ 50 % of the variance; at 5 τ_int ≈ 20 %, which [`Autocorr::block_efficiency`]
/// then removes using the measured ρ_k. Longer blocks would leave too few of them in a run.
pub const BLOCK_TAUS: f64 = 5.0;

/// A run shorter than this many integrated autocorrelation times cannot calibrate its own error:
/// it holds fewer than 4 groups of [`BLOCK_TAUS`] τ_int, and the relative statistical error of
/// τ_int itself, ≈ √(2(2M+1)/n) with M ≈ 5 τ_int (Sokal, §3), exceeds √(20 τ_int/n) ≈ 1. Its
/// errors are then reported as lower bounds.
pub const MIN_RUN_TAUS: f64 = 20.0;

/// Normalised autocorrelation of an evenly sampled series up to Sokal's automatic window.
#[derive(Debug, Clone, PartialEq)]
pub struct Autocorr {
    /// τ_int = ½ + Σ_{k=1}^{M} ρ_k, in sampling intervals.
    pub tau_int: f64,
    /// ρ_1 … ρ_M (ρ_0 = 1 is implied).
    pub rho: Vec<f64>,
    /// Sample variance c_0 of the series.
    pub var: f64,
    /// Whether the window closed (M ≥ 5 τ_int reached before n/2 lags). When it did not, the
    /// series is too short for its own correlation and τ_int is a lower bound.
    pub window_closed: bool,
}

impl Autocorr {
    /// Sokal's automatic windowing (A. D. Sokal, "Monte Carlo methods in statistical mechanics",
    /// Cargèse lectures 1996, §3): the sum of ρ_k stops at the smallest M ≥ c·τ_int(M), c = 5, which
    /// balances the bias of the truncated tail (≈ e^{−c} for an exponential decay) against the
    /// variance of the summed noise (∝ M/n). `None` for fewer than 8 samples or a constant series.
    pub fn measure(x: &[f64]) -> Option<Autocorr> {
        let n = x.len();
        if n < 8 {
            return None;
        }
        let m = mean(x);
        let d: Vec<f64> = x.iter().map(|v| v - m).collect();
        let c0: f64 = d.iter().map(|v| v * v).sum::<f64>() / n as f64;
        if c0.is_nan() || c0 <= 0.0 || !c0.is_finite() {
            return None;
        }
        let mut tau = 0.5;
        let mut rho = Vec::new();
        let mut window_closed = false;
        for k in 1..n / 2 {
            let ck: f64 = d[..n - k]
                .iter()
                .zip(&d[k..])
                .map(|(a, b)| a * b)
                .sum::<f64>()
                / n as f64;
            rho.push(ck / c0);
            tau += ck / c0;
            if (k as f64) >= 5.0 * tau {
                window_closed = true;
                break;
            }
        }
        Some(Autocorr {
            tau_int: tau.max(0.5),
            rho,
            var: c0,
            window_closed,
        })
    }

    /// Expected b·Var(block mean)/(2 τ_int c_0) for blocks of `b` samples: the fraction of the
    /// true variance of the mean that block means of that length see,
    /// [1 + 2 Σ_{k<b} (1 − k/b) ρ_k] / (2 τ_int) (exact for a stationary series; the sum runs over
    /// the measured window). Clamped to [0.5, 1]: a block shorter than ~τ_int is not rescued by
    /// a correction that large, and noise in ρ_k must not inflate the error.
    pub fn block_efficiency(&self, b: f64) -> f64 {
        if !(b.is_finite() && b >= 1.0) {
            return 0.5;
        }
        let mut s = 1.0;
        for (i, r) in self.rho.iter().enumerate() {
            let k = (i + 1) as f64;
            if k >= b {
                break;
            }
            s += 2.0 * (1.0 - k / b) * r;
        }
        (s / (2.0 * self.tau_int)).clamp(0.5, 1.0)
    }
}

/// Integrated autocorrelation time of an evenly sampled series, in units of the sampling interval:
/// τ_int = ½ + Σ_{k=1}^{M} ρ_k, with Sokal's automatic window (see [`Autocorr::measure`]), so that
/// the variance of the mean of n samples is 2 τ_int σ²/n. Returns NaN for fewer than 8 samples or a
/// constant series (then there is nothing to correlate).
pub fn integrated_autocorr(x: &[f64]) -> f64 {
    Autocorr::measure(x).map_or(f64::NAN, |a| a.tau_int)
}

/// A mean with its calibrated standard error and how it was obtained.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MeanError {
    pub mean: f64,
    /// Standard error of the mean (NaN with fewer than 2 blocks).
    pub err: f64,
    /// Measured τ_int [samples] and the block length used [samples].
    pub tau_int: f64,
    pub block_len: usize,
    pub n_blocks: usize,
}

/// Standard error of the mean of a correlated series: blocks of ⌈[`BLOCK_TAUS`] · τ_int⌉ samples
/// (τ_int measured on the series itself by Sokal's windowing), the standard error of the block
/// means, divided by √[`Autocorr::block_efficiency`] to remove the residual bias of finite blocks.
/// Why blocks and not 2 τ_int c_0/n directly: the jackknife over the same blocks carries the
/// estimate to ratios and differences of means (profile errors), and both must agree.
pub fn mean_error(x: &[f64]) -> MeanError {
    let Some(ac) = Autocorr::measure(x) else {
        let (m, e, nb) = block_error(x, 1);
        return MeanError {
            mean: m,
            err: e,
            tau_int: f64::NAN,
            block_len: 1,
            n_blocks: nb,
        };
    };
    let len = block_len(ac.tau_int);
    let (m, e, nb) = block_error(x, len);
    MeanError {
        mean: m,
        err: e / ac.block_efficiency(len as f64).sqrt(),
        tau_int: ac.tau_int,
        block_len: len,
        n_blocks: nb,
    }
}

/// Block length [samples] for a measured τ_int [samples]: ⌈[`BLOCK_TAUS`] · τ_int⌉, at least 1.
pub fn block_len(tau_int: f64) -> usize {
    if tau_int.is_finite() && tau_int > 0.0 {
        ((BLOCK_TAUS * tau_int).ceil() as usize).max(1)
    } else {
        1
    }
}

/// Standard error of the mean from block means of `x` (blocks of `len` samples, remainder dropped).
/// Returns (mean over all used samples, standard error, number of blocks); NaN error for < 2 blocks.
pub fn block_error(x: &[f64], len: usize) -> (f64, f64, usize) {
    let len = len.max(1);
    let nb = x.len() / len;
    if nb == 0 {
        return (mean(x), f64::NAN, 0);
    }
    let means: Vec<f64> = (0..nb).map(|b| mean(&x[b * len..(b + 1) * len])).collect();
    let m = mean(&means);
    if nb < 2 {
        return (m, f64::NAN, nb);
    }
    let var = means.iter().map(|v| (v - m) * (v - m)).sum::<f64>() / (nb - 1) as f64;
    (m, (var / nb as f64).sqrt(), nb)
}

/// How a run's stored blocks are grouped for its errors, from the correlation of every series that
/// matters ([`plan_groups`]).
#[derive(Debug, Clone, PartialEq)]
pub struct GroupPlan {
    pub n_groups: usize,
    /// Group length [τ].
    pub group_tau: f64,
    /// τ_int of the slowest series [τ] (NaN when none could be measured) and its index.
    pub corr_tau: f64,
    pub slowest: Option<usize>,
    /// Finite-group factor 1/√efficiency per input series (its own ρ_k at the common group length).
    pub scales: Vec<f64>,
    /// The largest of `scales` (1 when there are none): for quantities without their own series.
    pub max_scale: f64,
    /// True when fewer groups than [`BLOCK_TAUS`] τ_int each fit and the minimum of 4 was imposed.
    pub groups_short: bool,
    /// The errors are lower bounds: run shorter than [`MIN_RUN_TAUS`] τ_int of the slowest series,
    /// a Sokal window that did not close, or no series measured.
    pub lower_bound: bool,
    /// Names of series whose window did not close.
    pub open: Vec<String>,
}

/// Group `n_blocks` stored blocks of `block_tau` for errors, from the measured autocorrelation of
/// each series `(name, autocorrelation, sampling interval [τ])`: groups of at least
/// [`BLOCK_TAUS`] τ_int of the slowest series (at least 4 groups), each series' error divided by
/// √[`Autocorr::block_efficiency`] of its own ρ_k at that group length. Why the slowest sets the
/// length for all: a profile's ratios and differences mix quantities, and one set of jackknife
/// groups keeps their covariances.
pub fn plan_groups(
    series: &[(String, Autocorr, f64)],
    n_blocks: usize,
    block_tau: f64,
) -> GroupPlan {
    let slowest = series
        .iter()
        .enumerate()
        .max_by(|a, b| (a.1 .1.tau_int * a.1 .2).total_cmp(&(b.1 .1.tau_int * b.1 .2)))
        .map(|(i, _)| i);
    let corr_tau = slowest.map_or(f64::NAN, |i| series[i].1.tau_int * series[i].2);
    let want = if corr_tau.is_finite() {
        (BLOCK_TAUS * corr_tau / block_tau).ceil().max(1.0)
    } else {
        1.0
    };
    let mut n_groups = ((n_blocks as f64 / want).floor() as usize).max(1);
    let min_groups = n_blocks.min(4);
    let groups_short = n_groups < min_groups;
    n_groups = n_groups.max(min_groups);
    let group_tau = n_blocks as f64 / n_groups as f64 * block_tau;
    let scales: Vec<f64> = series
        .iter()
        .map(|(_, ac, dt)| 1.0 / ac.block_efficiency(group_tau / dt).sqrt())
        .collect();
    let max_scale = scales.iter().copied().fold(1.0, f64::max);
    let open: Vec<String> = series
        .iter()
        .filter(|s| !s.1.window_closed)
        .map(|s| s.0.clone())
        .collect();
    let run_tau = n_blocks as f64 * block_tau;
    let lower_bound =
        !corr_tau.is_finite() || run_tau < MIN_RUN_TAUS * corr_tau || !open.is_empty();
    GroupPlan {
        n_groups,
        group_tau,
        corr_tau,
        slowest,
        scales,
        max_scale,
        groups_short,
        lower_bound,
        open,
    }
}

/// Split `n` consecutive blocks into `groups` contiguous groups as evenly as possible:
/// group g = blocks [g·n/groups, (g+1)·n/groups).
pub fn group_ranges(n: usize, groups: usize) -> Vec<std::ops::Range<usize>> {
    let groups = groups.clamp(1, n.max(1));
    (0..groups)
        .map(|g| g * n / groups..(g + 1) * n / groups)
        .collect()
}

/// Jackknife standard error from leave-one-group-out replicates θ_(k):
/// σ² = (n−1)/n Σ_k (θ_(k) − θ̄)² (Efron & Stein). NaN if any replicate is NaN or n < 2.
pub fn jackknife_err(replicates: &[f64]) -> f64 {
    let n = replicates.len();
    if n < 2 || replicates.iter().any(|v| !v.is_finite()) {
        return f64::NAN;
    }
    let m = mean(replicates);
    let s: f64 = replicates.iter().map(|v| (v - m) * (v - m)).sum();
    ((n - 1) as f64 / n as f64 * s).sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn jackknife_of_mean_is_standard_error() {
        // For the plain mean the jackknife error equals s/√n exactly.
        let x = [1.0, 2.0, 4.0, 7.0, 11.0];
        let n = x.len() as f64;
        let m = mean(&x);
        let reps: Vec<f64> = (0..x.len())
            .map(|k| (x.iter().sum::<f64>() - x[k]) / (n - 1.0))
            .collect();
        let s2 = x.iter().map(|v| (v - m) * (v - m)).sum::<f64>() / (n - 1.0);
        assert!((jackknife_err(&reps) - (s2 / n).sqrt()).abs() < 1e-12);
    }

    #[test]
    fn autocorr_of_white_and_ar1() {
        // AR(1) with coefficient a has τ_int = ½(1+a)/(1−a); a = 0.8 → 4.5. Deterministic LCG noise.
        let mut s: u64 = 12345;
        let mut rnd = || {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((s >> 11) as f64 / (1u64 << 53) as f64) - 0.5
        };
        let mut x = vec![0.0; 200_000];
        for k in 1..x.len() {
            x[k] = 0.8 * x[k - 1] + rnd();
        }
        let t = integrated_autocorr(&x);
        // Statistical error of τ_int with window M≈5τ: ≈ τ√(2(2M+1)/n) ≈ 2 %; allow 10 %.
        assert!((t - 4.5).abs() < 0.45, "tau = {t}");
        let w: Vec<f64> = (0..100_000).map(|_| rnd()).collect();
        assert!((integrated_autocorr(&w) - 0.5).abs() < 0.05);
    }

    #[test]
    fn groups_cover_all_blocks() {
        let g = group_ranges(10, 3);
        assert_eq!(g, vec![0..3, 3..6, 6..10]);
        assert_eq!(group_ranges(3, 8).len(), 3);
    }
}
