//! Start states that reach the flowing branch by themselves, and the order diagnostics of the
//! crystallisation watchdog (docs/starts.md).
//!
//! A monodisperse 2D pack settling from a loose deposition orders into a hexagonal crystal within a
//! few tens of τ unless it is sheared while it settles; once ordered it slides as a rigid plug and
//! never melts. The `auto` start therefore imposes, from t = 0, the steady Bagnold profile that the
//! measured rheology predicts, and the watchdog checks the transient for order and plug flow.
use super::{BaseKind, Particles, SplitMix64};

/// Dense-flow rheology measured with this engine (docs/starts.md gives the data and the fits).
///
/// μ(I) = μ₁ + b·I (linear fit of S/N against I = γ̇σ/√(N/ρ_s) in the bulk bins of the paper grid,
/// e = 0.92, μ_p = 0.5), with μ₁ shifted linearly in the disk friction μ_p and restitution e
/// (short calibration runs at θ = 22°, 20°, 24°). ν(θ) is the bulk area fraction of the paper grid.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Rheology {
    /// μ₁ at e = 0.92, μ_p = 0.5.
    pub mu1: f64,
    /// dμ(I)/dI.
    pub b: f64,
    /// ∂μ₁/∂μ_p and ∂μ₁/∂e.
    pub dmu1_dmu: f64,
    pub dmu1_de: f64,
    /// Bulk ν(θ) = nu_22 + dnu_dtheta·(θ − 22°), clamped to [nu_min, nu_max].
    pub nu_22: f64,
    pub dnu_dtheta: f64,
    pub nu_min: f64,
    pub nu_max: f64,
    /// Bulk T/γ̇² (granular temperature per squared shear rate).
    pub t_over_gdot2: f64,
    /// Dilute surface layer above the dense column [σ]: H_s = (π/4)·H/ν + surface_layer.
    pub surface_layer: f64,
    /// Effective base slip u_b = ℓ_s·γ̇(0) [σ] on each base.
    pub slip_length_bc1: f64,
    pub slip_length_bc2: f64,
    /// Largest inertial number predicted (beyond it the measured rheology has no data and a flow
    /// at such θ accelerates without a steady state).
    pub i_max: f64,
}

/// The rheology the `auto` start uses (docs/starts.md, "Fitted constants").
pub const MEASURED_RHEOLOGY: Rheology = Rheology {
    mu1: 0.3064,
    b: 0.4695,
    dmu1_dmu: 0.0,
    dmu1_de: -0.10,
    nu_22: 0.7462,
    dnu_dtheta: -0.0250,
    nu_min: 0.60,
    nu_max: 0.80,
    t_over_gdot2: 1.5,
    surface_layer: 1.5,
    slip_length_bc1: 0.0,
    slip_length_bc2: 8.0,
    i_max: 0.45,
};

/// The steady flow the rheology predicts for one scene.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct FlowPrediction {
    /// Inertial number from μ(I) = tan θ (0: θ at or below the rheology's θ_stop, no flow).
    pub inertial_number: f64,
    /// Bulk area fraction.
    pub nu: f64,
    /// Bagnold coefficient c: u(y) = u_b + c·[H_s^{3/2} − (H_s − y)^{3/2}] [σ^{-1/2} τ⁻¹].
    pub coefficient: f64,
    /// Surface height H_s [σ].
    pub surface: f64,
    /// Surface speed relative to the base, c·H_s^{3/2} [σ/τ].
    pub surface_speed: f64,
    /// Base slip u_b [σ/τ].
    pub base_slip: f64,
    /// tan θ exceeds μ(i_max): the rheology predicts no steady state (the flow accelerates).
    pub beyond_rheology: bool,
}

impl Rheology {
    /// μ₁ for a disk friction μ_p and restitution e.
    pub fn mu1_at(&self, mu: f64, restitution: f64) -> f64 {
        self.mu1 + self.dmu1_dmu * (mu - 0.5) + self.dmu1_de * (restitution - 0.92)
    }

    /// Predicted steady flow: I from μ(I) = tan θ, γ̇(y) = I·√(ν g cos θ (H_s − y)) (pressure
    /// P = ρ_s ν g cos θ (H_s − y), I = γ̇σ/√(P/ρ_s), σ = g = 1), integrated to the Bagnold profile
    /// u(y) = u_b + (2/3) I √(ν cos θ) [H_s^{3/2} − (H_s − y)^{3/2}]; u_b = ℓ_s γ̇(0).
    pub fn predict(
        &self,
        theta_deg: f64,
        depth: f64,
        restitution: f64,
        mu: f64,
        base: BaseKind,
    ) -> FlowPrediction {
        let t = theta_deg.to_radians();
        let nu =
            (self.nu_22 + self.dnu_dtheta * (theta_deg - 22.0)).clamp(self.nu_min, self.nu_max);
        let i_raw = (t.tan() - self.mu1_at(mu, restitution)) / self.b;
        let beyond = i_raw > self.i_max;
        let i = i_raw.clamp(0.0, self.i_max);
        let surface = 0.25 * std::f64::consts::PI * depth / nu + self.surface_layer;
        let k = (nu * t.cos()).sqrt();
        let coefficient = 2.0 / 3.0 * i * k;
        let gdot_base = i * k * surface.sqrt();
        let slip = match base {
            BaseKind::BC1 => self.slip_length_bc1,
            BaseKind::BC2 => self.slip_length_bc2,
        };
        let (coefficient, surface) = (sig6(coefficient), sig6(surface));
        FlowPrediction {
            inertial_number: sig6(i),
            nu: sig6(nu),
            coefficient,
            surface,
            surface_speed: sig6(coefficient * surface.powf(1.5)),
            base_slip: sig6(slip * gdot_base),
            beyond_rheology: beyond,
        }
    }
}

/// `x` to 6 significant digits. The predicted numbers are stored in run specs, whose JSON must
/// read back bit-identically; a short decimal does with any correct parser, and 6 digits are far
/// below the rheology's own accuracy (≈ 10 %).
fn sig6(x: f64) -> f64 {
    format!("{x:.5e}").parse().unwrap_or(x)
}

/// Impose a predicted flow on freshly deposited disks (positions untouched): a disk with a fraction
/// q of the disks below it gets u_b·s + s·U·[1 − (1 − q)^{3/2}] along x, where s = `speed_factor`
/// (the height it will have after settling is ≈ q·H_s), plus velocity fluctuations uniform in
/// ±√(3T) per component, T = `temperature_factor`·(T/γ̇²)·γ̇(q)² (the predicted granular
/// temperature), from a generator seeded with `seed`. Spins start at −½ du/dy (the bulk's measured
/// spin). Deterministic: a function of the positions, the prediction and the seed only.
pub fn impose_flow(
    p: &mut Particles,
    pred: &FlowPrediction,
    rheology: &Rheology,
    speed_factor: f64,
    temperature_factor: f64,
    seed: u64,
) {
    let n = p.len();
    if n == 0 {
        return;
    }
    let mut order: Vec<usize> = (0..n).collect();
    order.sort_by(|&a, &b| p.y[a].total_cmp(&p.y[b]).then(a.cmp(&b)));
    let mut rng = SplitMix64::new(seed ^ 0x7374_6172_7473_2e72);
    let hs = pred.surface.max(1.0);
    let u_surf = speed_factor * pred.surface_speed;
    for (rank, &i) in order.iter().enumerate() {
        let q = (rank as f64 + 0.5) / n as f64;
        let depth_frac = 1.0 - q;
        // du/dy = (3/2)·U/H_s·√(1 − q).
        let gdot = 1.5 * u_surf / hs * depth_frac.sqrt();
        let temp = temperature_factor * rheology.t_over_gdot2 * gdot * gdot;
        let a = (3.0 * temp).sqrt();
        let u = speed_factor * pred.base_slip + u_surf * (1.0 - depth_frac.powf(1.5));
        p.vx[i] = u + rng.range(-a, a);
        p.vy[i] = rng.range(-a, a);
        p.omega[i] = -0.5 * gdot;
    }
}

/// Order and shear of the bulk at one instant (the watchdog's measurement).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct OrderCheck {
    /// Time [τ].
    pub t: f64,
    /// Mean local |ψ6| of the bulk disks (same definition as the sampler's: neighbours closer than
    /// 1.2 (R_i + R_j), at least 2 neighbours).
    pub psi6: f64,
    /// Mean v_x of the lower and upper bulk slabs [σ/τ].
    pub vx_low: f64,
    pub vx_up: f64,
    /// (v_up − v_low)/|v_up|: ≈ 0.4–0.5 for a Bagnold flow, ≈ 0 for a plug.
    pub shear_index: f64,
    /// Widest band of consecutive [`BAND_DY`] height bins (between the base layer and the dilute
    /// surface, [`BAND`]) whose mean |ψ6| is above [`super::order::CRYSTAL_PSI6`] [σ]; 0 when none.
    /// A crystalline layer inside a sheared bulk can leave the bulk mean below the threshold.
    #[serde(default)]
    pub band: f64,
    /// Lower edge of that band [σ] (NaN when there is none).
    #[serde(default = "nan")]
    pub band_lo: f64,
}

fn nan() -> f64 {
    f64::NAN
}

/// Fractions of the disks (by height rank) in the bulk: above the base layer, below the dilute
/// surface. The lower and upper slabs in which v_x is compared.
const BULK: (f64, f64) = (0.25, 0.85);
const SLAB_LOW: (f64, f64) = (0.25, 0.45);
const SLAB_UP: (f64, f64) = (0.65, 0.85);
/// Height-rank fractions scanned for ordered bands: above the base layer (a tenth of the disks,
/// ≈ 10σ at H = 100, the measurement's bottom layer) up to the bulk's top.
const BAND: (f64, f64) = (0.10, 0.85);
/// Height bins of the band scan [σ] (the measurement's default Δy).
pub const BAND_DY: f64 = 1.0;
/// Fewest disks for a bin to count (a bin cut by the rank limits holds only a few).
const BAND_MIN_DISKS: usize = 3;

/// Measure bulk |ψ6| and the shear between two bulk slabs (see [`OrderCheck`]).
pub fn order_check(t: f64, p: &Particles, length: f64) -> OrderCheck {
    let n = p.len();
    let mut order: Vec<usize> = (0..n).collect();
    order.sort_by(|&a, &b| p.y[a].total_cmp(&p.y[b]).then(a.cmp(&b)));
    let slab = |(a, b): (f64, f64)| {
        let (i0, i1) = ((a * n as f64) as usize, ((b * n as f64) as usize).min(n));
        &order[i0..i1.max(i0)]
    };
    let mean_vx = |ids: &[usize]| {
        if ids.is_empty() {
            return 0.0;
        }
        ids.iter().map(|&i| p.vx[i]).sum::<f64>() / ids.len() as f64
    };
    let (vx_low, vx_up) = (mean_vx(slab(SLAB_LOW)), mean_vx(slab(SLAB_UP)));
    let shear_index = if vx_up.abs() > 0.0 {
        (vx_up - vx_low) / vx_up.abs()
    } else {
        0.0
    };
    let (mut scratch, mut psi) = (Vec::new(), Vec::new());
    super::order::local_psi6_into(p, length, &mut scratch, &mut psi);
    let bulk = slab(BULK);
    let psi6 = if bulk.is_empty() {
        0.0
    } else {
        bulk.iter().map(|&i| psi[i]).sum::<f64>() / bulk.len() as f64
    };
    let (band, band_lo) = ordered_band(p, &psi, slab(BAND));
    OrderCheck {
        t,
        psi6,
        vx_low,
        vx_up,
        shear_index,
        band,
        band_lo,
    }
}

/// Widest run of consecutive [`BAND_DY`] bins of the disks `ids` (sorted by height) whose mean
/// |ψ6| exceeds the crystal threshold: (width, lower edge) [σ], (0, NaN) when none.
fn ordered_band(p: &Particles, psi: &[f64], ids: &[usize]) -> (f64, f64) {
    let (Some(&first), Some(&last)) = (ids.first(), ids.last()) else {
        return (0.0, f64::NAN);
    };
    let y0 = (p.y[first] / BAND_DY).floor() * BAND_DY;
    let nb = ((p.y[last] - y0) / BAND_DY) as usize + 1;
    let (mut sum, mut count) = (vec![0.0; nb], vec![0usize; nb]);
    for &i in ids {
        let b = (((p.y[i] - y0) / BAND_DY) as usize).min(nb - 1);
        sum[b] += psi[i];
        count[b] += 1;
    }
    let (mut best, mut best_at, mut run) = (0usize, 0usize, 0usize);
    for b in 0..nb {
        let ordered =
            count[b] >= BAND_MIN_DISKS && sum[b] / count[b] as f64 > super::order::CRYSTAL_PSI6;
        run = if ordered { run + 1 } else { 0 };
        if run > best {
            best = run;
            best_at = b + 1 - run;
        }
    }
    if best == 0 {
        (0.0, f64::NAN)
    } else {
        (best as f64 * BAND_DY, y0 + best_at as f64 * BAND_DY)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn lattice(nx: usize, ny: usize, vx: impl Fn(f64) -> f64) -> Particles {
        let mut p = Particles::default();
        for j in 0..ny {
            for i in 0..nx {
                let y = 1.0 + j as f64 * 0.75f64.sqrt();
                p.x.push(i as f64 + 0.5 * (j % 2) as f64);
                p.y.push(y);
                p.vx.push(vx(y));
                p.vy.push(0.0);
                p.omega.push(0.0);
                p.radius.push(0.5);
                p.mass.push(1.0);
                p.inertia.push(0.1);
            }
        }
        p
    }

    #[test]
    fn hexagonal_plug_is_ordered_and_unsheared() {
        // A perfect triangular lattice: every disk has 6 neighbours at 60°, |ψ6| = 1 exactly
        // (up to rounding), and uniform v_x gives shear index 0.
        let p = lattice(20, 20, |_| 3.0);
        let c = order_check(0.0, &p, 20.0);
        assert!((c.psi6 - 1.0).abs() < 1e-9, "{c:?}");
        assert!(c.shear_index.abs() < 1e-12, "{c:?}");
        // Ordered from the 10th to the 85th percentile of heights: 0.75 × 20 rows × √0.75 σ.
        assert!(c.band >= 12.0 && c.band <= 14.0, "{c:?}");
    }

    #[test]
    fn ordered_band_inside_a_disordered_bulk_is_found() {
        // Rows 8–15 of a 24-row lattice keep their lattice sites (|ψ6| = 1); the others are
        // displaced at random by up to ±0.45σ (mean |ψ6| well below 0.75). The bulk mean stays
        // below the threshold; the band is the 8 ordered rows, 8 × √0.75 ≈ 6.9σ tall, starting
        // within one row of row 8's height (the rows next to it see displaced neighbours).
        let mut p = lattice(20, 24, |_| 1.0);
        let mut rng = crate::dem::SplitMix64::new(7);
        let h = 0.75f64.sqrt();
        for i in 0..p.len() {
            let row = ((p.y[i] - 1.0) / h).round() as usize;
            if !(8..16).contains(&row) {
                p.x[i] += rng.range(-0.45, 0.45);
                p.y[i] += rng.range(-0.45, 0.45);
            }
        }
        let c = order_check(0.0, &p, 20.0);
        assert!(c.psi6 < 0.75, "{c:?}");
        assert!(c.band >= 4.0 && c.band <= 8.0, "{c:?}");
        let row8 = 1.0 + 8.0 * h;
        assert!((c.band_lo - row8).abs() <= 1.5, "{c:?}");
        // Fully disordered: no band.
        let mut q = lattice(20, 24, |_| 1.0);
        for i in 0..q.len() {
            q.x[i] += rng.range(-0.45, 0.45);
            q.y[i] += rng.range(-0.45, 0.45);
        }
        let c = order_check(0.0, &q, 20.0);
        assert_eq!(c.band, 0.0, "{c:?}");
        assert!(c.band_lo.is_nan());
    }

    #[test]
    fn bagnold_profile_has_the_expected_shear_index() {
        // u ∝ 1 − (1 − q)^{3/2} sampled at the slab means: (f(0.75) − f(0.35))/f(0.75) ≈ 0.456
        // for a continuous profile; the lattice's discrete slabs agree within 0.03.
        let h = 20.0 * 0.75f64.sqrt();
        let p = lattice(20, 20, |y| 1.0 - (1.0 - (y - 1.0) / h).max(0.0).powf(1.5));
        let c = order_check(0.0, &p, 20.0);
        assert!((c.shear_index - 0.456).abs() < 0.03, "{c:?}");
    }

    #[test]
    fn prediction_matches_the_measured_bagnold_coefficients() {
        // Bagnold coefficients fitted to the steady paper-grid runs (reports/paper, BC1, H = 50):
        // 0.0773 (20°), 0.0936 (21°), 0.1106 (22°), 0.1386 (23°). The prediction comes from the
        // μ(I) fit, not from these numbers, so agreement is a check: 10 % is the spread of the
        // H = 50/100 and BC1/BC2 values about their mean (0.0753–0.0773 at 20°) plus the linear
        // μ(I) fit's curvature at the ends of its I range.
        let r = MEASURED_RHEOLOGY;
        for (th, c) in [
            (20.0, 0.0773),
            (21.0, 0.0936),
            (22.0, 0.1106),
            (23.0, 0.1386),
        ] {
            let p = r.predict(th, 50.0, 0.92, 0.5, BaseKind::BC1);
            assert!(
                (p.coefficient / c - 1.0).abs() < 0.10,
                "θ = {th}: {p:?} vs {c}"
            );
        }
    }
}
