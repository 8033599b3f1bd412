//! Kinetic theory of Jenkins & Richman (1985) for 2D rough inelastic disks. SKELETON.
pub mod kinetic;
