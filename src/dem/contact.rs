//! Contact law L2 of Silbert et al., PRE 64, 051302 (2001): linear spring-dashpot normal force,
//! tangential spring with history capped by Coulomb friction (PHYSICS.md).
//!
//! SKELETON: signatures are the contract; bodies are the engine owner's to write.
use serde::{Deserialize, Serialize};

/// Parameters of the linear spring-dashpot law with tangential history (all in m, σ, τ units).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ContactLaw {
    /// Normal stiffness k_n [m g/σ].
    pub kn: f64,
    /// Tangential stiffness k_t [m g/σ].
    pub kt: f64,
    /// Normal damping γ_n [τ⁻¹]; the dashpot force is m_eff γ_n v_n.
    pub gamma_n: f64,
    /// Tangential damping γ_t [τ⁻¹].
    pub gamma_t: f64,
    /// Coulomb friction coefficient μ.
    pub mu: f64,
}

impl ContactLaw {
    /// γ_n giving restitution `e` for a pair of effective mass `m_eff`:
    /// γ_n = −2 ln e √(k_n/m_eff) / √(π² + ln² e) (exact for the linear spring-dashpot).
    pub fn gamma_n_for_restitution(e: f64, kn: f64, m_eff: f64) -> f64 {
        let l = e.ln();
        -2.0 * l * (kn / m_eff).sqrt() / (std::f64::consts::PI.powi(2) + l * l).sqrt()
    }
    /// Normal restitution e = exp(−π γ_n / √(4 k_n/m_eff − γ_n²)) of a pair of effective mass m_eff.
    pub fn restitution(&self, m_eff: f64) -> f64 {
        (-std::f64::consts::PI * self.gamma_n
            / (4.0 * self.kn / m_eff - self.gamma_n.powi(2)).sqrt())
        .exp()
    }
    /// Collision time t_c = π / √(k_n/m_eff − γ_n²/4).
    pub fn collision_time(&self, m_eff: f64) -> f64 {
        std::f64::consts::PI / (self.kn / m_eff - 0.25 * self.gamma_n.powi(2)).sqrt()
    }
}
