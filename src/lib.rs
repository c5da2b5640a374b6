//! # viapoint
//!
//! Makes keyframe animations of human figures collision-free the way people
//! move: where an arm would pass through an obstacle, it inserts the
//! intermediate keyframe a neuroscience model predicts — the posture least
//! sensitive to perturbations towards the obstacle (Nebel, Eurographics
//! 2000, after Sabes et al.).
//!
//! ## Map of the crate
//! The pure, deterministic planning core (no HTTP, no async):
//! - [`core::skeleton`] — joints, DOFs, capsule limbs, arms, and their typed indices
//!   ([`core::skeleton::JointId`] and kin); the built-in `adult-50th`.
//! - [`core::kinematics`] — forward kinematics and point Jacobians.
//! - [`core::ik`] — the arm's closed-form inverse kinematics over its swivel.
//! - [`core::spline`] — clamped C2 cubic interpolation of keyframes.
//! - [`core::placement`] — the figure's root in the world over time.
//! - [`core::collision`] — obstacles and capsule distance queries (parry3d).
//! - [`core::mobility`] — inertia, Jacobian, mobility matrix W, ellipsoid, divergence.
//! - [`core::plan`] — the pipeline, one private stage per file, in order:
//!   apart (pairs out of reach), detect, dominant, task, correct (steps 4–7
//!   for one contact), candidates, path, select, the insertion loop itself,
//!   verify, warnings, bake; outcome holds the records it returns.
//! - [`core::scene`], [`core::limits`], [`core::error`] — inputs, bounds, errors.
//!
//! The contract and its shells:
//! - [`api`] — the contract: request shapes and validation, the typed answer ([`api::response`]), problems; shared by both shells.
//! - [`cli`] — `viapoint plan` and `viapoint mobility`.
//! - [`service`] — the HTTP service (axum, tokio); the only module that knows them.

pub mod api;
pub mod cli;
pub mod core;
pub mod service;
