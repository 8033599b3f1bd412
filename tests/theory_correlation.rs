//! The collisional-temperature measurement (src/measure/correlation.rs) on constructed states.
use granstudy::measure::correlation::{chi_profile, collisional_temperature, Frame, MeanFlow};

fn still(nb: usize) -> MeanFlow {
    MeanFlow {
        dy: 1.0,
        vx: vec![0.0; nb],
        vy: vec![0.0; nb],
        n: vec![1; nb],
    }
}

#[test]
fn hand_computed_pairs() {
    // Disks of radius 0.5 at y = 5 (and 6.08), L = 100, δ = 0.1, no mean flow:
    // (0,1) gap 0.05, g_n = −2 (approaching); (2,3) gap 0.08 vertical, g_n = −1; (4,5) gap 0.05,
    // receding (g_n = +2, left out); (6,7) across the periodic edge, gap 0.05, g_n = −1;
    // (8,9) gap 0.2 > δ (left out); (10,11) overlapping (left out).
    // T_c = (2³ + 1 + 1)/(4 (2 + 1 + 1)) = 0.625.
    let x = [
        10.0, 11.05, 20.0, 20.0, 30.0, 31.05, 0.2, 99.15, 40.0, 41.2, 50.0, 50.9,
    ];
    let y = [5.0, 5.0, 5.0, 6.08, 5.0, 5.0, 5.0, 5.0, 5.0, 5.0, 5.0, 5.0];
    let vx = [
        1.0, -1.0, 0.0, 0.0, -1.0, 1.0, -0.5, 0.5, 1.0, -1.0, 1.0, -1.0,
    ];
    let vy = [0.0, 0.0, 0.5, -0.5, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0];
    let radius = [0.5; 12];
    let f = Frame {
        x: &x,
        y: &y,
        vx: &vx,
        vy: &vy,
        radius: &radius,
    };
    let c = collisional_temperature(&[f], &still(10), 100.0, 0.0, 10.0, 0.1).unwrap();
    assert_eq!(c.pairs, 3);
    assert_eq!(c.disks, 12);
    // Σ|c|² = 1+1+0.25+0.25+1+1+0.25+0.25+1+1+1+1 = 9 → T = 9/24.
    assert!((c.t - 9.0 / 24.0).abs() < 1e-15, "{}", c.t);
    assert!((c.t_c - 0.625).abs() < 1e-15, "{}", c.t_c);
    assert!((c.chi - 0.625 / (9.0 / 24.0)).abs() < 1e-14);
    // A region that holds no pair midpoint is an error, not a NaN.
    assert!(collisional_temperature(&[f], &still(10), 100.0, 7.0, 9.0, 0.1).is_err());
    assert!(collisional_temperature(&[f], &still(10), 100.0, 0.0, 10.0, 0.0).is_err());
}

#[test]
fn mean_flow_is_subtracted() {
    // Disks at bin centres with v_x = 0.3 y: the mean flow is exact there and linear between,
    // so every fluctuation is zero except the one added by hand.
    let y: Vec<f64> = (0..10).map(|b| b as f64 + 0.5).collect();
    let x: Vec<f64> = (0..10).map(|b| 3.0 * b as f64).collect();
    let vx: Vec<f64> = y.iter().map(|y| 0.3 * y).collect();
    let vy = vec![0.0; 10];
    let radius = vec![0.5; 10];
    let f = Frame {
        x: &x,
        y: &y,
        vx: &vx,
        vy: &vy,
        radius: &radius,
    };
    let flow = MeanFlow::of(&[f], 1.0).unwrap();
    for (yy, want) in [(0.5, 0.15), (3.2, 0.96), (9.5, 2.85)] {
        assert!((flow.at(yy).0 - want).abs() < 1e-12, "u({yy})");
    }
}

/// Uniform random numbers (SplitMix64), so the test does not depend on another crate's stream.
struct Rng(u64);
impl Rng {
    fn u(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9E3779B97F4A7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58476D1CE4E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D049BB133111EB);
        ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
    }
    fn normal(&mut self) -> f64 {
        let (a, b) = (self.u().max(1e-300), self.u());
        (-2.0 * a.ln()).sqrt() * (2.0 * std::f64::consts::PI * b).cos()
    }
}

#[test]
fn molecular_chaos_gives_chi_one() {
    // Independent Maxwellian velocities (T = 1) on random non-overlapping disks (area fraction
    // ≈ 0.35 after random sequential addition): χ = 1 up to sampling noise. 40 frames give
    // ≈ 10⁴ approaching pairs with gap ≤ 0.1. Under the flux weighting g_n²/4T is exponential
    // (relative spread 1 per pair), so χ has a relative error ≈ 1/√(pairs) ≈ 1 % (a little more
    // for the weighting): |χ − 1| < 4 standard errors (frame scatter) and < 0.06 (≈ 4–5 σ) are
    // safe, and fail for a correlation of ≥ 10 % (the dense flows measure far more).
    let mut rng = Rng(7);
    let (l, h) = (40.0, 40.0);
    let mut frames_data = Vec::new();
    for _ in 0..40 {
        let (mut x, mut y) = (Vec::new(), Vec::new());
        let mut tries = 0;
        while x.len() < 1000 && tries < 200_000 {
            tries += 1;
            let (px, py) = (rng.u() * l, 0.5 + rng.u() * (h - 1.0));
            let ok = x.iter().zip(&y).all(|(&qx, &qy): (&f64, &f64)| {
                let mut dx: f64 = px - qx;
                dx -= l * (dx / l).round();
                dx * dx + (py - qy) * (py - qy) >= 1.0
            });
            if ok {
                x.push(px);
                y.push(py);
            }
        }
        let n = x.len();
        let vx: Vec<f64> = (0..n).map(|_| rng.normal()).collect();
        let vy: Vec<f64> = (0..n).map(|_| rng.normal()).collect();
        frames_data.push((x, y, vx, vy, vec![0.5; n]));
    }
    let frames: Vec<Frame> = frames_data
        .iter()
        .map(|(x, y, vx, vy, r)| Frame {
            x,
            y,
            vx,
            vy,
            radius: r,
        })
        .collect();
    let c = collisional_temperature(&frames, &still(40), l, 2.0, h - 2.0, 0.1).unwrap();
    assert!(c.pairs > 5_000, "pairs {}", c.pairs);
    assert!((c.t - 1.0).abs() < 0.02, "T = {}", c.t);
    assert!(
        (c.chi - 1.0).abs() < 4.0 * c.chi_err && (c.chi - 1.0).abs() < 0.06,
        "χ = {} ± {}",
        c.chi,
        c.chi_err
    );
    // The profile form on the same frames: its bulk (bins 2–37, i.e. y ∈ [2, 38)) holds the same
    // disks and pairs as the region [2, 38] (a centre exactly at 38 has probability zero), so the
    // same χ up to summation order. Per bin (≈ 250 pairs each) χ scatters about 1 with the
    // jackknife error over 10 groups of 4 frames: z = (χ − 1)/σ is then Student-t with 9 degrees
    // of freedom, E z² = 9/7, and the mean of z² over 36 bins is 1.29 ± 0.38 (sd of t₉² is 2.3):
    // RMS z in [0.6, 1.7] is a 3σ band, and fails for errors off by a factor 2 either way.
    let groups: Vec<usize> = (0..frames.len()).map(|k| k / 4).collect();
    let bulk: Vec<usize> = (2..38).collect();
    let p = chi_profile(&frames, &groups, &still(40), l, &bulk, 0.1).unwrap();
    assert_eq!(p.n_groups, 10);
    assert_eq!(p.bulk.2, c.pairs);
    assert!(
        (p.bulk.0 - c.chi).abs() < 1e-12,
        "{} vs {}",
        p.bulk.0,
        c.chi
    );
    let z2: Vec<f64> = bulk
        .iter()
        .map(|&b| ((p.chi[b] - 1.0) / p.chi_err[b]).powi(2))
        .collect();
    assert!(z2.iter().all(|z| z.is_finite()), "{z2:?}");
    let rms = (z2.iter().sum::<f64>() / z2.len() as f64).sqrt();
    assert!((0.6..=1.7).contains(&rms), "RMS z = {rms}");
}

#[test]
fn chi_profile_jackknife_by_hand() {
    // Two frames, one group each; one approaching pair per frame in bin 5 (y = 5.x), no mean flow.
    // Frame A: v_x = ±1, g_n = −2, Σ|c|² = 2. Frame B: v_x = ±0.5 and v_y = 0.3 for both (the
    // pair is horizontal, so v_y leaves g_n = −1), Σ|c|² = 2 (0.25 + 0.09) = 0.68.
    // All: T = 2.68/8 = 0.335, T_c = (8 + 1)/(4 · 3) = 0.75, χ = 0.75/0.335.
    // Leave A out: T = 0.68/4, T_c = 1/4 → χ = 0.25/0.17; leave B out: T = 0.5, T_c = 1 → χ = 2.
    // Jackknife: σ² = (1/2) Σ (χ_(k) − χ̄)² = ((2 − 0.25/0.17)/2)².
    let (x, y, r) = ([10.0, 11.05], [5.2, 5.2], [0.5, 0.5]);
    let (vxa, vya) = ([1.0, -1.0], [0.0, 0.0]);
    let (vxb, vyb) = ([0.5, -0.5], [0.3, 0.3]);
    let fa = Frame {
        x: &x,
        y: &y,
        vx: &vxa,
        vy: &vya,
        radius: &r,
    };
    let fb = Frame {
        x: &x,
        y: &y,
        vx: &vxb,
        vy: &vyb,
        radius: &r,
    };
    let c = chi_profile(&[fa, fb], &[0, 1], &still(10), 100.0, &[4, 5, 6], 0.1).unwrap();
    assert_eq!(c.n_groups, 2);
    assert_eq!(c.pairs[5], 2);
    assert!(c.pairs.iter().enumerate().all(|(b, &p)| b == 5 || p == 0));
    let want = 0.75 / 0.335;
    assert!((c.chi[5] - want).abs() < 1e-14, "{}", c.chi[5]);
    let err = (2.0 - 0.25 / 0.17) / 2.0;
    assert!(
        (c.chi_err[5] - err).abs() < 1e-14,
        "{} vs {err}",
        c.chi_err[5]
    );
    // The bulk (bins 4–6) holds the same disks and pairs.
    assert!((c.bulk.0 - want).abs() < 1e-14 && (c.bulk.1 - err).abs() < 1e-14);
    assert_eq!(c.bulk.2, 2);
    // Bins without a pair are NaN, not zero.
    assert!(c.chi[3].is_nan() && c.chi_err[3].is_nan());
    // One group: no error.
    let one = chi_profile(&[fa, fb], &[0, 0], &still(10), 100.0, &[5], 0.1).unwrap();
    assert!((one.chi[5] - want).abs() < 1e-14 && one.chi_err[5].is_nan());
    // Tags that do not match the frames are refused.
    assert!(chi_profile(&[fa, fb], &[0], &still(10), 100.0, &[5], 0.1).is_err());
}
