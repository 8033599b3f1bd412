//! Constitutive relations of the Jenkins–Richman (1985) kinetic theory for 2D rough inelastic
//! disks, exactly as tabulated by Mitarai & Nakanishi, PRL 94, 128001 (2005), Table I, with the
//! radial distribution function of Volfson, Tsimring & Aranson, PRE 68, 021301 (2003) (paper Eq. 13).
//!
//! In units σ = m = 1 (d = 2) the constitutive relations are (paper Eqs. 6–9)
//! N = f1(ν) T, S = f2(ν) T^½ γ̇, Γ = f3(ν) T^{3/2}, q = −f4(ν) T^½ ∂_y T,
//! and in the bulk (∂_y q ≈ 0, S γ̇ = Γ, S/N = tan θ) the paper's Eqs. 11–12 follow:
//! T/γ̇² = f2/f3 and tan θ = √(f2 f3)/f1.
//!
//! Every function is pure; bad input (ν outside (0, ν_c), non-finite or out-of-range parameters)
//! is an error, never a NaN.
use crate::numtext::shortest;
use serde::Serialize;

/// Close-packing fraction at which the VTA03 g0 diverges.
pub const NU_C: f64 = 0.82;
/// Centre of the logistic switch between the gas and the dense forms of g0 (VTA03).
pub const NU_0: f64 = 0.7006;
/// Width of that switch (VTA03).
pub const M_0: f64 = 0.0111;

/// The paper's measured bulk T̃/T factors (caption of its Fig. 1), by θ in degrees.
pub const PAPER_TROT_FACTORS: [(f64, f64); 4] =
    [(20.0, 0.456), (21.0, 0.513), (22.0, 0.571), (23.0, 0.696)];

/// A number as an error message shows it: in full between 1e-4 and 1e6, else in exponent form
/// (ν = 1e-300 printed 300 digits).
pub fn short(x: f64) -> String {
    if x == 0.0 || !x.is_finite() || (1e-4..1e6).contains(&x.abs()) {
        format!("{x}")
    } else {
        format!("{x:e}")
    }
}

/// Errors of the kinetic-theory functions.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum TheoryError {
    #[error("packing fraction ν = {} is outside (0, ν_c = {NU_C}) where g0 is defined", short(*.0))]
    NuOutOfRange(f64),
    #[error("parameter {name} = {} is invalid: {why}", short(*value))]
    BadParam {
        name: &'static str,
        value: f64,
        why: &'static str,
    },
    #[error("inclination θ = {0}° is outside (0°, 90°)")]
    BadTheta(f64),
    #[error("serialising the theory report: {0}")]
    Json(String),
    #[error("{0}")]
    Model(String),
}

/// Material parameters of the theory: normal restitution e_p, tangential restitution β
/// (1 = perfectly rough), κ = 4I/(mσ²) (0.4 for I = mσ²/10) and t = T̃/T.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct KineticParams {
    pub e_p: f64,
    pub beta: f64,
    pub kappa: f64,
    pub t: f64,
}

impl Default for KineticParams {
    /// The paper's comparison values: e_p = 0.92, β = 1, κ = 0.4, T̃/T = 1.
    fn default() -> Self {
        KineticParams {
            e_p: 0.92,
            beta: 1.0,
            kappa: 0.4,
            t: 1.0,
        }
    }
}

impl KineticParams {
    /// Same parameters with another T̃/T.
    pub fn with_t(self, t: f64) -> Self {
        KineticParams { t, ..self }
    }
    /// Check ranges: 0 < e_p ≤ 1, −1 ≤ β ≤ 1, κ > 0, t ≥ 0, all finite, and C > 0.
    pub fn validate(&self) -> Result<(), TheoryError> {
        let bad = |name, value, why| Err(TheoryError::BadParam { name, value, why });
        if !(self.e_p.is_finite() && self.e_p > 0.0 && self.e_p <= 1.0) {
            return bad("e_p", self.e_p, "normal restitution must be in (0, 1]");
        }
        if !(self.beta.is_finite() && (-1.0..=1.0).contains(&self.beta)) {
            return bad(
                "beta",
                self.beta,
                "tangential restitution must be in [-1, 1]",
            );
        }
        if !(self.kappa.is_finite() && self.kappa > 0.0) {
            return bad("kappa", self.kappa, "κ = 4I/(mσ²) must be positive");
        }
        if !(self.t.is_finite() && self.t >= 0.0) {
            return bad("t", self.t, "T̃/T must be finite and non-negative");
        }
        if self.c() <= 0.0 {
            return bad(
                "t",
                self.t,
                "gives C ≤ 0 in f2 (Table I), no physical viscosity",
            );
        }
        Ok(())
    }
    /// a = κ(1+β)/[2(1+κ)] (Table I).
    pub fn a(&self) -> f64 {
        self.kappa * (1.0 + self.beta) / (2.0 * (1.0 + self.kappa))
    }
    /// r = (1+e_p)/2 (Table I).
    pub fn r(&self) -> f64 {
        0.5 * (1.0 + self.e_p)
    }
    /// C = [−(1−t)a² + (5−8r)a + 2(5−3r)]/2 (Table I).
    pub fn c(&self) -> f64 {
        let (a, r) = (self.a(), self.r());
        0.5 * (-(1.0 - self.t) * a * a + (5.0 - 8.0 * r) * a + 2.0 * (5.0 - 3.0 * r))
    }
}

fn check_nu(nu: f64) -> Result<(), TheoryError> {
    if nu.is_finite() && nu > 0.0 && nu < NU_C {
        Ok(())
    } else {
        Err(TheoryError::NuOutOfRange(nu))
    }
}

/// Radial distribution function at contact, VTA03 as quoted in the paper's Eq. 13:
/// g0 = g_c + (g_f − g_c)/(1 + exp(−(ν − ν0)/m0)), g_c = (1 − 7ν/16)/(1 − ν)²,
/// g_f = [(1 + e_p) ν (√(ν_c/ν) − 1)]⁻¹, ν_c = 0.82, ν0 = 0.7006, m0 = 0.0111.
/// g_c is the Henderson hard-disk form; g_f carries the divergence at ν_c.
pub fn g0(nu: f64, e_p: f64) -> Result<f64, TheoryError> {
    check_nu(nu)?;
    if !(e_p.is_finite() && e_p > 0.0 && e_p <= 1.0) {
        return Err(TheoryError::BadParam {
            name: "e_p",
            value: e_p,
            why: "must be in (0, 1]",
        });
    }
    Ok(g0_unchecked(nu, e_p))
}

/// Below ν0 − [`G_F_CUTOFF`]·m0 the switch weight 1/(1 + exp((ν0−ν)/m0)) is < 4.3e-18 and the
/// dense branch g_f is dropped: g0 = g_c there. Without the cut, g_f ∝ ν^{-1/2} times the weight's
/// floor exp(−ν0/m0) ≈ 3.5e-28 made g0 grow without bound as ν → 0 (g0(1e-200) = 2.2e72) instead
/// of tending to 1; for ν ≳ 1e-23 the cut changes no bit of g0 (the term is below half an ulp).
const G_F_CUTOFF: f64 = 40.0;

fn g0_unchecked(nu: f64, e_p: f64) -> f64 {
    let gc = (1.0 - 7.0 * nu / 16.0) / ((1.0 - nu) * (1.0 - nu));
    let x = (NU_0 - nu) / M_0;
    if x > G_F_CUTOFF {
        return gc;
    }
    let gf = 1.0 / ((1.0 + e_p) * nu * ((NU_C / nu).sqrt() - 1.0));
    gc + (gf - gc) / (1.0 + x.exp())
}

/// All four functions at one ν (and g0), evaluated together.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Coefficients {
    pub nu: f64,
    pub g0: f64,
    pub f1: f64,
    pub f2: f64,
    pub f3: f64,
    pub f4: f64,
}

impl Coefficients {
    /// Bulk Bagnold coefficient T/γ̇² = f2/f3 (paper Eq. 11, σ = m = 1).
    pub fn t_over_gdot2(&self) -> f64 {
        self.f2 / self.f3
    }
    /// tan θ = √(f2 f3)/f1 (paper Eq. 12).
    pub fn tan_theta(&self) -> f64 {
        (self.f2 * self.f3).sqrt() / self.f1
    }
}

/// g0 and f1–f4 at ν.
pub fn coefficients(nu: f64, p: &KineticParams) -> Result<Coefficients, TheoryError> {
    check_nu(nu)?;
    p.validate()?;
    let g = g0_unchecked(nu, p.e_p);
    Ok(Coefficients {
        nu,
        g0: g,
        f1: f1_g(nu, g, p),
        f2: f2_g(nu, g, p),
        f3: f3_g(nu, g, p),
        f4: f4_g(nu, g),
    })
}

fn f1_g(nu: f64, g: f64, p: &KineticParams) -> f64 {
    4.0 / std::f64::consts::PI * nu * (1.0 + 2.0 * p.r() * nu * g)
}

fn f2_g(nu: f64, g: f64, p: &KineticParams) -> f64 {
    let pi = std::f64::consts::PI;
    let (a, r, c, t, k) = (p.a(), p.r(), p.c(), p.t, p.kappa);
    let kinetic = 1.0 / (c * g * pi.sqrt())
        * (1.0 + nu * g * (r + a))
        * (1.0 + nu * g * ((3.0 * r - 2.0) * r + 2.0 * a * r - a * a * (1.0 + t / k)));
    let collisional = 4.0 * nu * nu * g * r / pi.powf(1.5) * (1.0 + a / (2.0 * r));
    kinetic + collisional
}

fn f3_g(nu: f64, g: f64, p: &KineticParams) -> f64 {
    let pi = std::f64::consts::PI;
    let (r, e, b, k, t) = (p.r(), p.e_p, p.beta, p.kappa, p.t);
    4.0 * nu * nu * g * r / pi.powf(1.5)
        * (8.0 * (1.0 - e)
            + 4.0 * k * (1.0 + b) / (1.0 + e) / ((1.0 + k) * (1.0 + k))
                * (2.0 + k * (1.0 - b) - (1.0 + b) * t))
}

/// f4 in q = −f4(ν) T^½ ∂_y T (σ = m = 1).
///
/// Source, what was found and what is assumed: the rough-disk conductivity of Jenkins & Richman,
/// Phys. Fluids 28, 3485 (1985) could not be retrieved (the paper under study does not print it, and
/// no later text quoting its 2D form was found). We use the 2D Enskog conductivity of smooth elastic
/// hard disks (Gass, J. Chem. Phys. 54, 1898 (1971); docs/physics.md):
/// f4 = (2/√π)[1/g0 + 3ν + (9/4 + 4/π) ν² g0] = (2/(√π g0))(1 + 3νg0/2)² + (8/π^{3/2}) ν² g0.
/// Consistency check that supports it: the same Enskog construction gives the 2D shear viscosity
/// (1/(2√π))[1/g0 + 2ν + (1 + 8/π)ν² g0], which is exactly Table I's f2 at e_p = 1, β = −1 (smooth).
/// Neglected: the inelastic (r) and roughness (a) corrections of JR85, of relative order 1 − r = 0.04
/// and a ≤ 0.29. f4 is used only for the paper's order-of-magnitude estimate of ∂_y q/(S γ̇).
fn f4_g(nu: f64, g: f64) -> f64 {
    let pi = std::f64::consts::PI;
    2.0 / pi.sqrt() * (1.0 / g + 3.0 * nu + (9.0 / 4.0 + 4.0 / pi) * nu * nu * g)
}

/// f1 = (4/π) ν (1 + 2 r ν g0) (Table I).
pub fn f1(nu: f64, p: &KineticParams) -> Result<f64, TheoryError> {
    Ok(coefficients(nu, p)?.f1)
}
/// f2 (Table I): kinetic part (1/(C g0 √π))(1 + νg0(r+a))[1 + νg0((3r−2)r + 2ar − a²(1 + t/κ))]
/// plus collisional part (4ν²g0 r/π^{3/2})(1 + a/(2r)).
pub fn f2(nu: f64, p: &KineticParams) -> Result<f64, TheoryError> {
    Ok(coefficients(nu, p)?.f2)
}
/// f3 = (4ν²g0 r/π^{3/2})[8(1−e_p) + 4κ(1+β)(1+e_p)⁻¹(1+κ)⁻²(2 + κ(1−β) − (1+β)t)] (Table I).
pub fn f3(nu: f64, p: &KineticParams) -> Result<f64, TheoryError> {
    Ok(coefficients(nu, p)?.f3)
}
/// f4 (see the private implementation's doc: 2D Enskog smooth elastic form).
pub fn f4(nu: f64, p: &KineticParams) -> Result<f64, TheoryError> {
    Ok(coefficients(nu, p)?.f4)
}
/// Bulk T/γ̇² = f2/f3 (paper Eq. 11).
pub fn t_over_gdot2(nu: f64, p: &KineticParams) -> Result<f64, TheoryError> {
    Ok(coefficients(nu, p)?.t_over_gdot2())
}
/// tan θ(ν) = √(f2 f3)/f1 (paper Eq. 12).
pub fn tan_theta(nu: f64, p: &KineticParams) -> Result<f64, TheoryError> {
    Ok(coefficients(nu, p)?.tan_theta())
}

/// Lower end of the ν scan (the dilute limit of tan θ(ν) is finite, so nothing is lost below).
pub const NU_SCAN_MIN: f64 = 1e-4;
/// Number of scan intervals on (NU_SCAN_MIN, ν_c): fine enough (Δν ≈ 4×10⁻⁵) to separate the
/// branches of tan θ(ν), which are ≥ 0.01 apart for θ away from the extrema.
pub const NU_SCAN_N: usize = 20_000;

/// Every ν in (0, ν_c) with √(f2f3)/f1 = tan θ: scan a fine grid for sign changes of
/// tan θ(ν) − tan θ, then bisect each bracket to machine precision. Returned ascending.
/// An empty Vec means the theory has no bulk solution at this θ (e.g. θ = 20–23° at T̃/T = 1).
/// A tangential touch (double root inside one scan interval) can be missed; it is a measure-zero case.
pub fn nu_of_theta(theta_deg: f64, p: &KineticParams) -> Result<Vec<f64>, TheoryError> {
    if !(theta_deg.is_finite() && theta_deg > 0.0 && theta_deg < 90.0) {
        return Err(TheoryError::BadTheta(theta_deg));
    }
    nu_of_tan(theta_deg.to_radians().tan(), p)
}

/// As [`nu_of_theta`], for a target tan θ.
pub fn nu_of_tan(target: f64, p: &KineticParams) -> Result<Vec<f64>, TheoryError> {
    p.validate()?;
    let h = |nu: f64| coefficients(nu, p).map(|c| c.tan_theta() - target);
    scan_roots(h)
}

/// Roots of `h` on (NU_SCAN_MIN, ν_c): sign changes on a grid of [`NU_SCAN_N`] intervals, each
/// bisected to machine precision; ascending. Shared by Table I and the corrected models.
pub fn scan_roots(h: impl Fn(f64) -> Result<f64, TheoryError>) -> Result<Vec<f64>, TheoryError> {
    let hi_end = NU_C * (1.0 - 1e-9);
    let x = |i: usize| NU_SCAN_MIN + (hi_end - NU_SCAN_MIN) * i as f64 / NU_SCAN_N as f64;
    let mut roots = Vec::new();
    let mut x0 = x(0);
    let mut h0 = h(x0)?;
    if h0 == 0.0 {
        roots.push(x0);
    }
    for i in 1..=NU_SCAN_N {
        let x1 = x(i);
        let h1 = h(x1)?;
        if h1 == 0.0 {
            roots.push(x1);
        } else if h0 * h1 < 0.0 {
            let (mut lo, mut hi, mut hlo) = (x0, x1, h0);
            for _ in 0..200 {
                let mid = 0.5 * (lo + hi);
                if mid <= lo || mid >= hi {
                    break;
                }
                let hm = h(mid)?;
                if hm == 0.0 {
                    lo = mid;
                    hi = mid;
                    break;
                }
                if hlo * hm < 0.0 {
                    hi = mid;
                } else {
                    lo = mid;
                    hlo = hm;
                }
            }
            roots.push(0.5 * (lo + hi));
        }
        x0 = x1;
        h0 = h1;
    }
    Ok(roots)
}

/// What `granstudy theory` prints.
#[derive(Debug, Clone, Serialize)]
struct CliOut {
    params: KineticParams,
    nu: f64,
    g0: f64,
    f1: f64,
    f2: f64,
    f3: f64,
    f4: f64,
    t_over_gdot2: f64,
    tan_theta: f64,
    theta_deg: f64,
}

/// Refuse a state where the bulk relations mean nothing: f2 ≤ 0 (no viscosity) or f3 ≤ 0 (no
/// collisional dissipation; at β = 1 this is T̃/T ≥ 1 + 8(1−e_p)(1+e_p)(1+κ)²/(16κ), 1.376 at
/// e_p = 0.92), or a value that is not finite (underflow at ν → 0), so that tan θ, θ and a root
/// are never printed from them.
pub fn usable(c: &Coefficients, p: &KineticParams) -> Result<(), TheoryError> {
    // Underflow only where ν² g0 can underflow: an exact zero at a moderate ν is the physics
    // (e_p = 1 at T̃/T = 1 dissipates nothing), whose knob is e_p or t, not ν (probe of session
    // 15: `--nu 0.5 --e 1` blamed ν).
    let underflow = (c.f2 == 0.0 || c.f3 == 0.0) && c.nu < 1e-100;
    let finite = [
        c.g0,
        c.f1,
        c.f2,
        c.f3,
        c.f4,
        c.t_over_gdot2(),
        c.tan_theta(),
    ]
    .iter()
    .all(|x| x.is_finite());
    let (name, value, why) = if underflow {
        (
            "nu",
            c.nu,
            "gives f2 or f3 = 0 (f3 ∝ ν² underflows as ν → 0): use a larger ν",
        )
    } else if !(c.f2 > 0.0) {
        ("t", p.t, "gives f2 ≤ 0 (no positive shear viscosity): tan θ = √(f2 f3)/f1 and T/γ̇² = f2/f3 mean nothing")
    } else if !(c.f3 > 0.0) && p.e_p >= 1.0 {
        ("e", p.e_p, "gives f3 ≤ 0 (elastic disks, e_p = 1, dissipate nothing in collisions at this T̃/T): tan θ = √(f2 f3)/f1 and T/γ̇² = f2/f3 mean nothing: use e_p < 1")
    } else if !(c.f3 > 0.0) {
        ("t", p.t, "gives f3 ≤ 0 (no collisional dissipation): tan θ = √(f2 f3)/f1 and T/γ̇² = f2/f3 mean nothing")
    } else if !finite {
        ("nu", c.nu, "gives a value that is not finite")
    } else {
        return Ok(());
    };
    Err(TheoryError::BadParam { name, value, why })
}

/// The `granstudy theory --nu X [--t T̃/T] [--e e_p] [--json]` output: g0, f1–f4, f2/f3 and
/// √(f2f3)/f1 at ν (β = 1, κ = 0.4 fixed; t and e default to 1 and 0.92).
pub fn cli_report(
    nu: f64,
    t: Option<f64>,
    e: Option<f64>,
    json: bool,
) -> Result<String, TheoryError> {
    let mut p = KineticParams::default();
    if let Some(t) = t {
        p.t = t;
    }
    if let Some(e) = e {
        p.e_p = e;
    }
    p.validate()?;
    let c = coefficients(nu, &p)?;
    usable(&c, &p)?;
    let out = CliOut {
        params: p,
        nu,
        g0: c.g0,
        f1: c.f1,
        f2: c.f2,
        f3: c.f3,
        f4: c.f4,
        t_over_gdot2: c.t_over_gdot2(),
        tan_theta: c.tan_theta(),
        theta_deg: c.tan_theta().atan().to_degrees(),
    };
    if json {
        return serde_json::to_string_pretty(&out).map_err(|e| TheoryError::Json(e.to_string()));
    }
    Ok(format!(
        "Jenkins–Richman kinetic theory (Mitarai & Nakanishi 2005, Table I; g0 of VTA03)\n\
         parameters: e_p = {}, beta = {}, kappa = {}, T_rot/T = {}\n\
         nu                 = {}\n\
         g0                 = {:.10e}\n\
         f1 (N/T)           = {:.10e}\n\
         f2 (S/(T^1/2 gdot))= {:.10e}\n\
         f3 (Gamma/T^3/2)   = {:.10e}\n\
         f4 (heat cond.)    = {:.10e}   [2D Enskog smooth elastic form, see docs]\n\
         f2/f3 (T/gdot^2)   = {:.10e}\n\
         sqrt(f2 f3)/f1     = {:.10e}   (tan theta; theta = {:.4} deg)\n",
        shortest(p.e_p),
        shortest(p.beta),
        shortest(p.kappa),
        shortest(p.t),
        shortest(nu),
        out.g0,
        out.f1,
        out.f2,
        out.f3,
        out.f4,
        out.t_over_gdot2,
        out.tan_theta,
        out.theta_deg
    ))
}
