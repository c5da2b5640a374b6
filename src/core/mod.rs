//! The planning core: a pure, deterministic library (no HTTP, no async).
pub mod collision;
pub mod error;
pub mod ik;
pub mod kinematics;
pub mod limits;
pub mod mobility;
pub mod placement;
pub mod plan;
pub mod scene;
pub mod skeleton;
pub mod spline;
#[cfg(test)]
mod testing;
