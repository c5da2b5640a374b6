//! What a plan produces, as domain records: indices into the skeleton and
//! the scene, typed verdicts, poses as full vectors in degrees. The contract's
//! wire shapes (names, JSON) are built from these in `crate::api::response`;
//! the core never spells a status as a string.

use crate::core::collision::Other;
use crate::core::mobility::TaskPoint;
use crate::core::plan::candidates::Candidate;
use crate::core::plan::warnings::Warning;
use crate::core::skeleton::{ArmId, JointId, LimbId};
use nalgebra::{Isometry3, UnitQuaternion};
use serde::Serialize;

/// Whether the final animation is clear (docs/contract.md §4).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Verdict {
    /// Every checked pair keeps `clearance` at every time.
    CollisionFree,
    /// At least one collision remains; see [`Outcome::unresolved`].
    Unresolved,
}

/// The result of [`crate::core::plan::plan`].
#[derive(Debug, Clone)]
pub struct Outcome {
    /// Clear or not.
    pub verdict: Verdict,
    /// Input and inserted keyframes in time order.
    pub keyframes: Vec<PlannedKey>,
    /// One record per correction made, in the order made.
    pub corrections: Vec<Correction>,
    /// Collisions left in the final animation.
    pub unresolved: Vec<Unresolved>,
    /// Things an animator must know.
    pub warnings: Vec<Warning>,
    /// The final animation sampled at the detection times (with `include_frames`).
    pub frames: Option<Vec<(f64, Vec<f64>)>>,
    /// The final animation baked at `output_rate_hz`, checked for playback.
    pub bake: Option<Bake>,
    /// Work counters.
    pub stats: Stats,
}

/// A keyframe of the final animation.
#[derive(Debug, Clone)]
pub struct PlannedKey {
    /// Seconds.
    pub time: f64,
    /// Full pose vector, degrees.
    pub pose: Vec<f64>,
    /// For an input keyframe, the joints its request named (echoed as given);
    /// `None` for an inserted one.
    pub given: Option<Vec<JointId>>,
    /// Index into [`Outcome::corrections`] of the correction that last set it.
    pub correction: Option<usize>,
}

impl PlannedKey {
    /// Whether the planner inserted it.
    pub fn inserted(&self) -> bool {
        self.given.is_none()
    }
}

/// One correction: the dominant collision, the task and the postures weighed.
#[derive(Debug, Clone)]
pub struct Correction {
    /// TCol, seconds: where the via posture was placed.
    pub time: f64,
    /// The corrected arm.
    pub arm: ArmId,
    /// The task limb (the intersected limb whose extremity is nearest).
    pub limb: LimbId,
    /// What it keeps clear of.
    pub other: Other,
    /// Hand or elbow.
    pub task: TaskPoint,
    /// The collision interval, seconds.
    pub interval: [f64; 2],
    /// Index into `candidates` of the chosen posture.
    pub selected: usize,
    /// Divergence of the chosen posture, degrees.
    pub divergence_deg: f64,
    /// Every candidate weighed (empty without `include_candidates`).
    pub candidates: Vec<Candidate>,
    /// Candidates generated and checked for this correction (also without
    /// `include_candidates`).
    pub evaluated: usize,
}

/// A collision the planner could not remove.
#[derive(Debug, Clone)]
pub struct Unresolved {
    /// The limb's arm, when it belongs to one.
    pub arm: Option<ArmId>,
    /// The limb in collision.
    pub limb: LimbId,
    /// Obstacle or body limb.
    pub other: Other,
    /// Seconds.
    pub interval: [f64; 2],
    /// Why it remains.
    pub reason: Reason,
}

/// Why a collision remains (docs/contract.md §4).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Reason {
    /// No candidate posture was valid.
    NoValidCandidate,
    /// An input keyframe itself collides; input keyframes are never altered.
    KeyframeCollides,
    /// The correction would have to alter an input keyframe.
    NotCorrectable,
    /// `max_keyframes_inserted` (or the loop's iteration cap) was reached.
    LimitReached,
    /// The compute deadline passed.
    Deadline,
}

/// Work counters.
#[derive(Debug, Clone, Copy, Default)]
pub struct Stats {
    /// Candidate postures built and checked.
    pub candidates_evaluated: u64,
    /// Exact distance queries.
    pub collision_queries: u64,
    /// Correction loop iterations.
    pub iterations: u64,
}

/// One baked frame: the final motion at one instant, as an engine keys it.
#[derive(Debug, Clone, PartialEq)]
pub struct BakedFrame {
    /// Seconds.
    pub time: f64,
    /// Full pose vector, degrees (the spline at `time`).
    pub pose: Vec<f64>,
    /// Every joint's local rotation at `pose`, in skeleton order (identity
    /// for a joint without DOFs): what slerp playback interpolates.
    pub rotations: Vec<UnitQuaternion<f64>>,
    /// The figure's root transform at `time`.
    pub root: Isometry3<f64>,
    /// Off the rate's grid: inserted so that playback between its
    /// neighbours keeps the clearance.
    pub extra: bool,
}

/// The final motion baked at an output rate, with what playback checking found.
#[derive(Debug, Clone, PartialEq)]
pub struct Bake {
    /// Frames per second of the grid.
    pub rate_hz: f64,
    /// The frames in time order: the grid's, and any extra ones.
    pub frames: Vec<BakedFrame>,
    /// Where playback is not certified to keep the clearance.
    pub warnings: Vec<Warning>,
}
