//! Named kinetic-theory models: Table I and two corrections proposed for the dense regime, all in
//! one bulk form (σ = m = 1)
//!
//! ```text
//! N = F1(ν) T,   S = F2(ν) T^½ γ̇,   Γ = F3 T^{3/2},
//! ```
//!
//! so that in the bulk of a steady incline flow (S γ̇ = Γ, S/N = tan θ)
//!
//! ```text
//! T/γ̇² = F2/F3,   tan θ = √(F2 F3)/F1.
//! ```
//!
//! - [`Model::TableI`]: F = f of Jenkins & Richman (1985) as tabulated by Mitarai & Nakanishi,
//!   PRL 94, 128001 (2005) ([`super::kinetic`]).
//! - [`Model::CollisionalTemperature`]: Mitarai & Nakanishi, PRE 75, 031305 (2007). Colliding
//!   pairs approach more slowly than molecular chaos assumes; the collisions see a "collisional
//!   temperature" T_c = χ T < T. T_c replaces T in the collisional part of N and in Γ:
//!   F1 = (4/π)ν(1 + 2rνg0 χ), F3 = f3 χ^{3/2}, F2 = f2.
//! - [`Model::CorrelationLength`]: J. T. Jenkins, Phys. Fluids 18, 103307 (2006), in the form of
//!   Jenkins & Berzi for inclined flows: correlated motion over a length L ≥ σ lowers the
//!   dissipation, Γ = f3 T^{3/2} σ/L, with L/σ = (c/√2) G^{1/3} √(R_KT/R), G = ν g0,
//!   R = T/γ̇², R_KT = f2/f3. In the bulk R = R_KT ℓ, so ℓ = L/σ = max(1, ((c/√2) G^{1/3})^{2/3}).
//!
//! Verified from the sources: the MN 2007 abstract (T_c corrects Γ and the normal stress, not the
//! shear stress). Ours: the χ(ν) law, and the correlation-length law for disks (the sphere form
//! with G^{1/3}; Jenkins 2006's own disk form was not retrieved). Details: docs/theory.md.
use super::kinetic::{self, KineticParams, TheoryError};
use crate::numtext::shortest;
use serde::Serialize;

/// How χ = T_c/T depends on the state.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[serde(tag = "law", rename_all = "snake_case")]
pub enum ChiLaw {
    /// A fixed χ (a measured value).
    Fixed { chi: f64 },
    /// χ = 1/(1 + b ν g0): 1 in the dilute limit, → 0 at ν_c where g0 diverges.
    Rational { b: f64 },
}

impl ChiLaw {
    /// χ at packing ν with contact value g0.
    pub fn chi(&self, nu: f64, g0: f64) -> f64 {
        match *self {
            ChiLaw::Fixed { chi } => chi,
            ChiLaw::Rational { b } => 1.0 / (1.0 + b * nu * g0),
        }
    }
}

/// A kinetic-theory model (see the module doc).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
/// Serialised under the names `--model` takes ("table1", not "table_i").
#[serde(tag = "model", rename_all = "kebab-case")]
pub enum Model {
    #[serde(rename = "table1")]
    TableI,
    CollisionalTemperature {
        chi: ChiLaw,
    },
    CorrelationLength {
        c: f64,
    },
}

/// The model names `granstudy theory --model` accepts, with what each needs.
pub const MODEL_HELP: &[(&str, &str)] = &[
    (
        "table1",
        "Jenkins–Richman 1985 as in Mitarai & Nakanishi 2005, Table I (no parameter)",
    ),
    (
        "collisional-temperature",
        "Mitarai & Nakanishi 2007: T_c = χT in the collisional N and in Γ; --chi X (fixed χ) or --chi-b B (χ = 1/(1 + B ν g0))",
    ),
    (
        "correlation-length",
        "Jenkins 2006 / Jenkins & Berzi: Γ reduced by σ/L, L/σ = (c/√2) G^{1/3} √(R_KT/R); --corr-c C",
    ),
];

/// The three constitutive functions of a model at one ν, and the corrections applied.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Effective {
    pub nu: f64,
    pub g0: f64,
    pub f1: f64,
    pub f2: f64,
    pub f3: f64,
    /// χ = T_c/T (collisional-temperature model only).
    pub chi: Option<f64>,
    /// ℓ = L/σ in the bulk (correlation-length model only).
    pub ell: Option<f64>,
}

impl Effective {
    /// Bulk T/γ̇² = F2/F3.
    pub fn t_over_gdot2(&self) -> f64 {
        self.f2 / self.f3
    }
    /// Bulk tan θ = √(F2 F3)/F1.
    pub fn tan_theta(&self) -> f64 {
        (self.f2 * self.f3).sqrt() / self.f1
    }
}

fn bad(name: &'static str, value: f64, why: &'static str) -> TheoryError {
    TheoryError::BadParam { name, value, why }
}

impl Model {
    /// Parse a model name and its parameters (CLI and manifests): `table1`,
    /// `collisional-temperature` (alias `mn07`) with `chi` or `chi_b`, `correlation-length`
    /// (alias `jenkins06`) with `corr_c`.
    pub fn parse(
        name: &str,
        chi: Option<f64>,
        chi_b: Option<f64>,
        corr_c: Option<f64>,
    ) -> Result<Model, TheoryError> {
        let m = match name {
            "table1" | "table-i" => Model::TableI,
            "collisional-temperature" | "mn07" => match (chi, chi_b) {
                (Some(chi), None) => Model::CollisionalTemperature {
                    chi: ChiLaw::Fixed { chi },
                },
                (None, Some(b)) => Model::CollisionalTemperature {
                    chi: ChiLaw::Rational { b },
                },
                (None, None) => {
                    return Err(TheoryError::Model(
                        "collisional-temperature needs --chi X (fixed χ = T_c/T in (0, 1]) or --chi-b B (χ = 1/(1 + B ν g0), B ≥ 0)".into(),
                    ))
                }
                (Some(_), Some(_)) => {
                    return Err(TheoryError::Model(
                        "give either --chi or --chi-b, not both".into(),
                    ))
                }
            },
            "correlation-length" | "jenkins06" => match corr_c {
                Some(c) => Model::CorrelationLength { c },
                None => {
                    return Err(TheoryError::Model(
                        "correlation-length needs --corr-c C (C ≥ 0)".into(),
                    ))
                }
            },
            other => {
                let names: Vec<&str> = MODEL_HELP.iter().map(|m| m.0).collect();
                return Err(TheoryError::Model(format!(
                    "unknown model `{other}`; models: {}",
                    names.join(", ")
                )));
            }
        };
        let extra = match m {
            Model::TableI => chi.or(chi_b).or(corr_c).is_some(),
            Model::CollisionalTemperature { .. } => corr_c.is_some(),
            Model::CorrelationLength { .. } => chi.or(chi_b).is_some(),
        };
        if extra {
            return Err(TheoryError::Model(format!(
                "a parameter was given that model `{name}` does not take"
            )));
        }
        m.validate()?;
        Ok(m)
    }

    /// Short name, as `--model` takes it.
    pub fn name(&self) -> &'static str {
        match self {
            Model::TableI => "table1",
            Model::CollisionalTemperature { .. } => "collisional-temperature",
            Model::CorrelationLength { .. } => "correlation-length",
        }
    }

    /// The model's parameters as `theory` takes them: "--chi-b 2", "--corr-c 1", "none".
    pub fn parameters(&self) -> String {
        match *self {
            Model::TableI => "no parameter".into(),
            Model::CollisionalTemperature {
                chi: ChiLaw::Fixed { chi },
            } => format!("--chi {}", kinetic::short(chi)),
            Model::CollisionalTemperature {
                chi: ChiLaw::Rational { b },
            } => format!("--chi-b {}", kinetic::short(b)),
            Model::CorrelationLength { c } => format!("--corr-c {}", kinetic::short(c)),
        }
    }

    /// Check the model's own parameters.
    pub fn validate(&self) -> Result<(), TheoryError> {
        match *self {
            Model::TableI => Ok(()),
            Model::CollisionalTemperature {
                chi: ChiLaw::Fixed { chi },
            } => {
                if chi.is_finite() && chi > 0.0 && chi <= 1.0 {
                    Ok(())
                } else {
                    Err(bad("chi", chi, "χ = T_c/T must be in (0, 1]"))
                }
            }
            Model::CollisionalTemperature {
                chi: ChiLaw::Rational { b },
            } => {
                if b.is_finite() && b >= 0.0 {
                    Ok(())
                } else {
                    Err(bad("chi_b", b, "must be finite and ≥ 0"))
                }
            }
            Model::CorrelationLength { c } => {
                if c.is_finite() && c >= 0.0 {
                    Ok(())
                } else {
                    Err(bad("corr_c", c, "must be finite and ≥ 0"))
                }
            }
        }
    }

    /// F1, F2, F3 in the bulk of a steady flow at ν.
    pub fn effective(&self, nu: f64, p: &KineticParams) -> Result<Effective, TheoryError> {
        self.validate()?;
        let k = kinetic::coefficients(nu, p)?;
        let mut e = Effective {
            nu,
            g0: k.g0,
            f1: k.f1,
            f2: k.f2,
            f3: k.f3,
            chi: None,
            ell: None,
        };
        match *self {
            Model::TableI => {}
            Model::CollisionalTemperature { chi } => {
                let x = chi.chi(nu, k.g0);
                e.f1 = 4.0 / std::f64::consts::PI * nu * (1.0 + 2.0 * p.r() * nu * k.g0 * x);
                e.f3 = k.f3 * x.powf(1.5);
                e.chi = Some(x);
            }
            Model::CorrelationLength { c } => {
                let l = bulk_ell(c, nu * k.g0);
                e.f3 = k.f3 / l;
                e.ell = Some(l);
            }
        }
        Ok(e)
    }

    /// Γ/T^{3/2} at a measured state (ν, R = T/γ̇²): for the correlation-length model ℓ depends
    /// on R (ℓ = max(1, (c/√2) G^{1/3} √(R_KT/R))); the other models ignore R.
    pub fn dissipation_at(
        &self,
        nu: f64,
        p: &KineticParams,
        t_over_gdot2: f64,
    ) -> Result<f64, TheoryError> {
        match *self {
            Model::CorrelationLength { c } => {
                self.validate()?;
                if !(t_over_gdot2.is_finite() && t_over_gdot2 > 0.0) {
                    return Err(bad("T/gdot^2", t_over_gdot2, "must be finite and > 0"));
                }
                let k = kinetic::coefficients(nu, p)?;
                Ok(k.f3 / ell_at(c, nu * k.g0, k.f2 / k.f3, t_over_gdot2))
            }
            _ => Ok(self.effective(nu, p)?.f3),
        }
    }

    /// tan θ = √(F2 F3)/F1 at ν.
    pub fn tan_theta(&self, nu: f64, p: &KineticParams) -> Result<f64, TheoryError> {
        Ok(self.effective(nu, p)?.tan_theta())
    }

    /// Every ν in (0, ν_c) with tan θ(ν) = tan θ, ascending (scan as [`kinetic::nu_of_tan`]).
    pub fn nu_of_theta(&self, theta_deg: f64, p: &KineticParams) -> Result<Vec<f64>, TheoryError> {
        if !(theta_deg.is_finite() && theta_deg > 0.0 && theta_deg < 90.0) {
            return Err(TheoryError::BadTheta(theta_deg));
        }
        let target = theta_deg.to_radians().tan();
        self.validate()?;
        p.validate()?;
        let h = |nu: f64| self.tan_theta(nu, p).map(|t| t - target);
        kinetic::scan_roots(h)
    }

    /// dν/dθ [per degree] along tan θ(ν) at fixed parameters, at (θ, ν):
    /// (π/180) sec²θ / (d tan θ/dν), by a central difference of step 1e-5 in ν.
    pub fn dnu_dtheta(&self, theta_deg: f64, nu: f64, p: &KineticParams) -> Option<f64> {
        let h = 1e-5;
        let a = self.tan_theta(nu - h, p).ok()?;
        let b = self.tan_theta(nu + h, p).ok()?;
        let c = theta_deg.to_radians().cos();
        let s = std::f64::consts::PI / 180.0 / (c * c) / ((b - a) / (2.0 * h));
        s.is_finite().then_some(s)
    }
}

/// ℓ in the bulk: the fixed point of ℓ = max(1, (c/√2) G^{1/3} ℓ^{-1/2}) (R = R_KT ℓ),
/// ℓ = max(1, ((c/√2) G^{1/3})^{2/3}).
pub fn bulk_ell(c: f64, big_g: f64) -> f64 {
    (c / std::f64::consts::SQRT_2 * big_g.cbrt())
        .powf(2.0 / 3.0)
        .max(1.0)
}

/// ℓ at a measured R = T/γ̇²: max(1, (c/√2) G^{1/3} √(R_KT/R)).
pub fn ell_at(c: f64, big_g: f64, r_kt: f64, r: f64) -> f64 {
    (c / std::f64::consts::SQRT_2 * big_g.cbrt() * (r_kt / r).sqrt()).max(1.0)
}

/// What `granstudy theory --model NAME` prints.
#[derive(Debug, Clone, Serialize)]
struct ModelOut {
    model: Model,
    params: KineticParams,
    #[serde(flatten)]
    eff: Effective,
    t_over_gdot2: f64,
    tan_theta: f64,
    theta_deg: f64,
    /// ν(θ) roots, when `--theta` is given.
    #[serde(skip_serializing_if = "Option::is_none")]
    nu_of_theta: Option<NuOfTheta>,
}

/// `{"theta_deg": θ, "nu": [roots…]}` (was a bare `[θ, [roots]]` pair: probe of session 16).
#[derive(Debug, Clone, Serialize)]
struct NuOfTheta {
    theta_deg: f64,
    nu: Vec<f64>,
}

/// `granstudy theory --model NAME --nu X [--theta θ] …`: F1–F3, T/γ̇², tan θ at ν and, with θ,
/// every ν(θ) of the model.
pub fn cli_report(
    model: &Model,
    nu: f64,
    theta: Option<f64>,
    p: &KineticParams,
    json: bool,
) -> Result<String, TheoryError> {
    let eff = model.effective(nu, p)?;
    // The model's own factor can leave no dissipation where Table I has some (χ^{3/2} → 0 for a
    // huge --chi-b): refused as the default path refuses f3 ≤ 0 (probe of session 16).
    if !(eff.f3 > 0.0 && eff.f1.is_finite() && eff.tan_theta().is_finite()) {
        return Err(TheoryError::Model(format!(
            "model {} with {} at ν = {} gives F3 = {} (F1 = {}): no collisional dissipation, so \
             tan θ = √(F2 F3)/F1 and T/γ̇² = F2/F3 mean nothing; choose a parameter that keeps F3 > 0",
            model.name(),
            model.parameters(),
            kinetic::short(nu),
            kinetic::short(eff.f3),
            kinetic::short(eff.f1)
        )));
    }
    let roots = match theta {
        Some(th) => Some((th, model.nu_of_theta(th, p)?)),
        None => None,
    };
    let out = ModelOut {
        model: *model,
        params: *p,
        eff,
        t_over_gdot2: eff.t_over_gdot2(),
        tan_theta: eff.tan_theta(),
        theta_deg: eff.tan_theta().atan().to_degrees(),
        nu_of_theta: roots
            .clone()
            .map(|(theta_deg, nu)| NuOfTheta { theta_deg, nu }),
    };
    if json {
        return serde_json::to_string_pretty(&out).map_err(|e| TheoryError::Json(e.to_string()));
    }
    let corr = match (eff.chi, eff.ell) {
        (Some(x), _) => format!("chi = T_c/T        = {x:.10e}\n"),
        (_, Some(l)) => format!("ell = L/sigma      = {l:.10e}   (bulk)\n"),
        _ => String::new(),
    };
    let mut s = format!(
        "model: {} ({})\n\
         parameters: e_p = {}, beta = {}, kappa = {}, T_rot/T = {}\n\
         nu                 = {}\n\
         g0                 = {:.10e}\n\
         {corr}\
         F1 (N/T)           = {:.10e}\n\
         F2 (S/(T^1/2 gdot))= {:.10e}\n\
         F3 (Gamma/T^3/2)   = {:.10e}\n\
         F2/F3 (T/gdot^2)   = {:.10e}\n\
         sqrt(F2 F3)/F1     = {:.10e}   (tan theta; theta = {:.4} deg)\n",
        model.name(),
        model.parameters(),
        shortest(p.e_p),
        shortest(p.beta),
        shortest(p.kappa),
        shortest(p.t),
        shortest(nu),
        eff.g0,
        eff.f1,
        eff.f2,
        eff.f3,
        out.t_over_gdot2,
        out.tan_theta,
        out.theta_deg
    );
    if let Some((th, r)) = roots {
        let list: Vec<String> = r.iter().map(|x| format!("{x:.6}")).collect();
        s += &format!(
            "nu(theta = {th} deg) = {}\n",
            if list.is_empty() {
                "no solution".to_string()
            } else {
                list.join(", ")
            }
        );
    }
    Ok(s)
}
