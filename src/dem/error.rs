//! Engine errors: each names the time, the particle and the quantity, so a user can act on it.

/// Why a simulation refused to start or stopped.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum DemError {
    /// Time step too coarse to resolve a collision (velocity Verlet needs ≳ 20 steps per contact).
    #[error("dt = {dt:e} τ resolves a collision (t_c = {t_c:e} τ) with only {steps:.1} steps; at least {min_steps} are needed, so dt must be ≤ {dt_max:e} τ")]
    UnresolvedCollision {
        dt: f64,
        t_c: f64,
        steps: f64,
        min_steps: f64,
        dt_max: f64,
    },
    /// A parameter outside its physical range.
    #[error("invalid parameter `{name}` = {value}: {reason}")]
    InvalidParameter {
        name: &'static str,
        value: f64,
        reason: String,
    },
    /// Overlap beyond the safe fraction of σ: the contact is not resolved any more.
    #[error("at t = {t:.4} τ (step {step}) particle {particle} overlaps {partner} by {overlap:.4} σ, more than the safe limit {limit:.4} σ")]
    Overlap {
        t: f64,
        step: u64,
        particle: usize,
        partner: String,
        overlap: f64,
        limit: f64,
    },
    /// A position, velocity or spin became NaN or infinite.
    #[error("at t = {t:.4} τ (step {step}) particle {particle} has a non-finite {quantity}")]
    NonFinite {
        t: f64,
        step: u64,
        particle: usize,
        quantity: &'static str,
    },
    /// A flowing disk fell through the rough base.
    #[error(
        "at t = {t:.4} τ (step {step}) particle {particle} passed through the base (y = {y:.4} σ)"
    )]
    ThroughBase {
        t: f64,
        step: u64,
        particle: usize,
        y: f64,
    },
    /// The initial state could not be built (e.g. no room to place the disks).
    #[error("cannot build the initial state: {0}")]
    InitialState(String),
    /// A checkpoint does not match this engine or scene.
    #[error("checkpoint does not match: {0}")]
    Checkpoint(String),
}

/// The error for a parameter outside its range (`name` as the caller knows it).
pub(super) fn invalid(name: &'static str, value: f64, reason: impl Into<String>) -> DemError {
    DemError::InvalidParameter {
        name,
        value,
        reason: reason.into(),
    }
}
