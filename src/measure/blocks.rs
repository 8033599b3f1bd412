//! Block-average statistics: integrated autocorrelation time, standard error from block means,
//! jackknife over blocks, and the grouping of stored blocks into longer ones.

/// Mean of a slice (NaN when empty).
pub fn mean(x: &[f64]) -> f64 {
    if x.is_empty() {
        return f64::NAN;
    }
    x.iter().sum::<f64>() / x.len() as f64
}

/// Integrated autocorrelation time of an evenly sampled series, in units of the sampling interval:
/// τ_int = ½ + Σ_{k=1}^{M} ρ_k, with Sokal's automatic window (smallest M ≥ 5 τ_int(M)), so that
/// the variance of the mean of n samples is 2 τ_int σ²/n. Returns NaN for fewer than 8 samples or a
/// constant series (then there is nothing to correlate).
pub fn integrated_autocorr(x: &[f64]) -> f64 {
    let n = x.len();
    if n < 8 {
        return f64::NAN;
    }
    let m = mean(x);
    let d: Vec<f64> = x.iter().map(|v| v - m).collect();
    let c0: f64 = d.iter().map(|v| v * v).sum::<f64>() / n as f64;
    if c0.is_nan() || c0 <= 0.0 || !c0.is_finite() {
        return f64::NAN;
    }
    let mut tau = 0.5;
    for k in 1..n / 2 {
        let ck: f64 = d[..n - k]
            .iter()
            .zip(&d[k..])
            .map(|(a, b)| a * b)
            .sum::<f64>()
            / n as f64;
        tau += ck / c0;
        if (k as f64) >= 5.0 * tau {
            break;
        }
    }
    tau.max(0.5)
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
