//! Contact law L2 of Silbert et al., PRE 64, 051302 (2001): linear spring-dashpot normal force,
//! tangential spring with history capped by Coulomb friction (`docs/physics.md`).
//!
//! Sign convention of the contact-point velocity (used by the engine's force loop and by
//! `Simulation::frame`). The unit normal n points from j to i, t = ẑ × n = (−n_y, n_x), and a
//! spin ω is ω ẑ. The contact point sits at −R_i n from i's centre and at +R_j n from j's, so
//! its velocity as part of i is v_i + ω_i ẑ × (−R_i n) = v_i − R_i ω_i t, and as part of j
//! v_j + ω_j ẑ × (R_j n) = v_j + R_j ω_j t. The slip velocity is therefore
//!
//!   v_c = v_i − v_j − (R_i ω_i + R_j ω_j) t,   v_t = v_c · t = (v_i − v_j)·t − (R_i ω_i + R_j ω_j),
//!
//! which is Silbert et al.'s v_ij − (ω_i R_i + ω_j R_j) × n_ij with n_ij = (r_i − r_j)/|r_i − r_j|.
//! Written as "+ (R_i ω_i + R_j ω_j) × n" (a common form), with n from j to i the sign is right
//! only if the product is read as n × (Rω) (= −(Rω) ẑ × n), i.e. it is the same vector. The
//! tests pin the sign: `oblique_sliding_follows_coulomb_impulse` checks the spin a sliding
//! impact produces and angular momentum about the contact point, and
//! `oblique_sticking_reverses_slip` that a spin-only slip reverses. The tangential force
//! F_t t acts on i (−F_t t on j), and its torque on i is (−R_i n) × (F_t t) = −R_i F_t ẑ, on j
//! (R_j n) × (−F_t t) = −R_j F_t ẑ: both disks get −R F_t, as the force loop adds.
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
