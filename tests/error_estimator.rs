//! The within-run error estimator against an analytic case: the AR(1) process
//! x_k = φ x_{k−1} + ε_k has ρ_k = φ^k, τ_int = (1+φ)/(2(1−φ)) and, for n samples of the stationary
//! process with variance σ_x², Var(x̄) = (σ_x²/n)[(1+φ)/(1−φ) − 2φ(1−φ^n)/(n(1−φ)²)] exactly.
use granstudy::measure::blocks::{
    block_error, group_ranges, integrated_autocorr, jackknife_err, mean, mean_error, plan_groups,
    Autocorr, MIN_RUN_TAUS,
};

/// Deterministic uniform innovations on (−½, ½) (variance 1/12); the AR(1) formulas hold for any
/// i.i.d. innovations.
struct Lcg(u64);
impl Lcg {
    fn next(&mut self) -> f64 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((self.0 >> 11) as f64 / (1u64 << 53) as f64) - 0.5
    }
}

/// n samples of the stationary AR(1) (after a burn-in of 50 correlation times).
fn ar1(rng: &mut Lcg, phi: f64, n: usize) -> Vec<f64> {
    let burn = (50.0 / (1.0 - phi)) as usize;
    let mut x = 0.0;
    for _ in 0..burn {
        x = phi * x + rng.next();
    }
    (0..n)
        .map(|_| {
            x = phi * x + rng.next();
            x
        })
        .collect()
}

fn var_of_mean(phi: f64, n: usize) -> f64 {
    let sx2 = (1.0 / 12.0) / (1.0 - phi * phi);
    let nf = n as f64;
    sx2 / nf
        * ((1.0 + phi) / (1.0 - phi)
            - 2.0 * phi * (1.0 - phi.powi(n as i32)) / (nf * (1.0 - phi).powi(2)))
}

/// Mean of err²/Var_true over the replicas, its standard error (from the replicas' own scatter),
/// and the RMS of the z-scores x̄/err (true mean 0).
fn calibration(errs: &[f64], means: &[f64], var_true: f64) -> (f64, f64, f64) {
    let r: Vec<f64> = errs.iter().map(|e| e * e / var_true).collect();
    let m = r.len() as f64;
    let mr = r.iter().sum::<f64>() / m;
    let sd = (r.iter().map(|x| (x - mr).powi(2)).sum::<f64>() / (m - 1.0)).sqrt();
    let zrms = (means
        .iter()
        .zip(errs)
        .map(|(x, e)| (x / e).powi(2))
        .sum::<f64>()
        / m)
        .sqrt();
    (mr, sd / m.sqrt(), zrms)
}

#[test]
fn tau_int_of_ar1() {
    let mut rng = Lcg(7);
    for (phi, n) in [(0.5, 200_000), (0.9, 400_000)] {
        let x = ar1(&mut rng, phi, n);
        let exact = (1.0 + phi) / (2.0 * (1.0 - phi));
        let t = integrated_autocorr(&x);
        // Statistical error of τ_int with Sokal's window M ≈ 5τ: τ√(2(2M+1)/n) (Sokal 1996,
        // eq. 3.19) — 0.4 % at φ = 0.5, 1.0 % at φ = 0.9; the truncated tail e^{−M/τ_exp} is below
        // 0.1 %. Allow 4σ of the statistical error.
        let m = 5.0 * exact;
        let sigma = exact * (2.0 * (2.0 * m + 1.0) / n as f64).sqrt();
        assert!(
            (t - exact).abs() < 4.0 * sigma,
            "φ = {phi}: τ_int = {t}, exact {exact} (σ {sigma})"
        );
    }
}

#[test]
fn mean_error_is_calibrated_on_ar1() {
    // 200 independent series of 20 000 samples, φ = 0.9 (τ_int = 9.5, blocks of 48, ≈ 416 blocks).
    let (phi, n, reps) = (0.9, 20_000, 200);
    let mut rng = Lcg(11);
    let (mut errs, mut means) = (Vec::new(), Vec::new());
    for _ in 0..reps {
        let x = ar1(&mut rng, phi, n);
        let me = mean_error(&x);
        // τ_int of one series scatters by τ√(2(2M+1)/n) ≈ 0.93 samples; 5 (τ − 4σ) ≈ 29.
        assert!(me.block_len >= 29, "block of {} samples", me.block_len);
        errs.push(me.err);
        means.push(me.mean);
    }
    let vt = var_of_mean(phi, n);
    let (ratio, se, zrms) = calibration(&errs, &means, vt);
    println!("φ = 0.9: ⟨err²⟩/Var = {ratio:.4} ± {se:.4}, z RMS {zrms:.3}");
    // The estimator is unbiased up to O(1/n_blocks) terms (≈ 0.25 %); the replicas' scatter sets
    // the tolerance: 4 standard errors of the mean ratio (≈ 2 %). The z-score RMS over 200
    // replicas has a statistical error ≈ 1/√(2·200) = 0.05; allow 4σ.
    assert!(
        (ratio - 1.0).abs() < 4.0 * se + 0.0025,
        "⟨err²⟩/Var = {ratio} ± {se}"
    );
    assert!((zrms - 1.0).abs() < 0.2, "z RMS {zrms}");
}

#[test]
fn fixed_blocks_underestimate_a_slow_series_calibrated_blocks_do_not() {
    // φ = 0.99: τ_int = 99.5 samples. 100 series of 50 000 samples.
    let (phi, n, reps) = (0.99, 50_000, 100);
    let mut rng = Lcg(23);
    let (mut new_e, mut fixed_e, mut two_tau_e, mut means) =
        (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    for _ in 0..reps {
        let x = ar1(&mut rng, phi, n);
        let me = mean_error(&x);
        new_e.push(me.err);
        means.push(me.mean);
        fixed_e.push(block_error(&x, 10).1);
        // The former rule: blocks of 2 τ_int, no correction.
        let ac = Autocorr::measure(&x).unwrap();
        two_tau_e.push(block_error(&x, (2.0 * ac.tau_int).ceil() as usize).1);
    }
    let vt = var_of_mean(phi, n);
    let (r_new, se_new, z_new) = calibration(&new_e, &means, vt);
    let (r_fix, _, z_fix) = calibration(&fixed_e, &means, vt);
    let (r_two, se_two, _) = calibration(&two_tau_e, &means, vt);
    println!(
        "φ = 0.99: ⟨err²⟩/Var calibrated {r_new:.4} ± {se_new:.4} (z RMS {z_new:.3}), \
         2τ blocks {r_two:.4} ± {se_two:.4}, fixed 10-sample blocks {r_fix:.4} (z RMS {z_fix:.3})"
    );
    // Fixed blocks of 10 samples see [1 + 2Σ_{k<10}(1−k/10)0.99^k]/199 ≈ 4.9 % of the variance:
    // errors ≈ 4.5× too small, z-scores spread ≈ 4.5×.
    assert!(r_fix < 0.2, "fixed blocks: ⟨err²⟩/Var = {r_fix}");
    assert!(z_fix > 2.0, "fixed blocks: z RMS {z_fix}");
    // Blocks of 2 τ_int see ≈ 1 − 2φ/(b(1−φ)(1+φ)) ≈ 50 % of it (Flyvbjerg & Petersen bias).
    assert!(
        r_two < 0.75 && r_two + 4.0 * se_two < 1.0,
        "2τ blocks: ⟨err²⟩/Var = {r_two} ± {se_two}"
    );
    // The calibrated estimator: ≈ 100 blocks per series, the ratio's scatter sets the tolerance
    // (4 standard errors ≈ 6 %) plus the O(1/n_blocks) mean-subtraction bias (1 %).
    assert!(
        (r_new - 1.0).abs() < 4.0 * se_new + 0.01,
        "calibrated: ⟨err²⟩/Var = {r_new} ± {se_new}"
    );
    // z RMS over 100 replicas: statistical error ≈ 1/√200 = 0.07, plus the t-distribution excess of
    // ≈ 100 blocks (≈ 1 %); allow 4σ.
    assert!((z_new - 1.0).abs() < 0.3, "calibrated: z RMS {z_new}");
}

/// The profile stage's error of a per-block series: `plan_groups` over all series, then the
/// leave-one-group-out jackknife of the mean of series `q`, times its own finite-group factor.
fn planned_error(series: &[Vec<f64>], q: usize) -> (f64, f64, bool) {
    let n = series[0].len();
    let taus: Vec<(String, Autocorr, f64)> = series
        .iter()
        .enumerate()
        .map(|(i, x)| (format!("q{i}"), Autocorr::measure(x).unwrap(), 1.0))
        .collect();
    let plan = plan_groups(&taus, n, 1.0);
    let x = &series[q];
    let total: f64 = x.iter().sum();
    let reps: Vec<f64> = group_ranges(n, plan.n_groups)
        .into_iter()
        .map(|r| (total - x[r.clone()].iter().sum::<f64>()) / (n - r.len()) as f64)
        .collect();
    (
        mean(x),
        jackknife_err(&reps) * plan.scales[q],
        plan.lower_bound,
    )
}

#[test]
fn per_quantity_errors_from_the_slowest_grouping_are_calibrated_on_ar1() {
    // Two per-block series per run, as the profile stage sees them: a fast one (φ = 0.5, τ_int =
    // 1.5 blocks) and a slow one (φ = 0.95, τ_int = 19.5 blocks), 4000 blocks = 205 slowest τ_int.
    // The slow one sets groups of ≈ 98 blocks for both; each is corrected with its own ρ_k.
    let (n, reps) = (4000, 200);
    let mut rng = Lcg(31);
    let (mut ef, mut es, mut mf, mut ms) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    for _ in 0..reps {
        let s = vec![ar1(&mut rng, 0.5, n), ar1(&mut rng, 0.95, n)];
        let (m0, e0, lb0) = planned_error(&s, 0);
        let (m1, e1, _) = planned_error(&s, 1);
        assert!(
            !lb0,
            "a run of 205 τ_int is long enough to calibrate itself"
        );
        mf.push(m0);
        ef.push(e0);
        ms.push(m1);
        es.push(e1);
    }
    for (name, phi, e, m) in [("fast", 0.5, &ef, &mf), ("slow", 0.95, &es, &ms)] {
        let (r, se, z) = calibration(e, m, var_of_mean(phi, n));
        println!("{name} (φ = {phi}): ⟨err²⟩/Var = {r:.4} ± {se:.4}, z RMS {z:.3}");
        // ≈ 40 groups: the ratio's replica scatter sets the tolerance (4 standard errors ≈ 4 %),
        // plus the O(1/n_groups) mean-subtraction bias (2.5 %) and the truncated-window bias of
        // the slow series' ρ_k (e^{−5} ≈ 0.7 %).
        assert!(
            (r - 1.0).abs() < 4.0 * se + 0.035,
            "{name}: ⟨err²⟩/Var = {r} ± {se}"
        );
        // z RMS over 200 replicas: statistical error ≈ 0.05, t-excess of 40 groups ≈ 1.3 %; 4σ.
        assert!((z - 1.0).abs() < 0.21, "{name}: z RMS {z}");
    }
}

#[test]
fn a_run_too_short_for_its_slowest_series_is_flagged_a_lower_bound() {
    // φ = 0.99 (τ_int = 99.5 blocks) over 400 blocks: 4 τ_int, far below MIN_RUN_TAUS = 20.
    let mut rng = Lcg(37);
    let fast = ar1(&mut rng, 0.5, 400);
    let slow = ar1(&mut rng, 0.99, 400);
    let (_, _, lb) = planned_error(&[fast.clone(), slow], 0);
    assert!(
        lb,
        "the fast series' error must be flagged too: the slow one sets the groups"
    );
    // The same fast series alone is 267 τ_int long: not a lower bound.
    let (_, _, lb) = planned_error(&[fast], 0);
    assert!(!lb);
    assert_eq!(MIN_RUN_TAUS, 20.0);
}
