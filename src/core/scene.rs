//! A validated planning problem: skeleton, keyframes, obstacles, options
//! (docs/contract.md §2). Built by the request layer (`crate::api`), which owns
//! the JSON shapes and their validation; the pipeline trusts it.

use crate::core::collision::Obstacle;
use crate::core::placement::Placement;
use crate::core::skeleton::{JointId, Skeleton};
use std::sync::Arc;
use std::time::Instant;

/// One input keyframe.
#[derive(Debug, Clone)]
pub struct Keyframe {
    /// Time, seconds.
    pub time: f64,
    /// Full pose vector, degrees (joints missing from the request at 0).
    pub pose: Vec<f64>,
    /// Joints the request gave, in skeleton order: echoed as given.
    pub given: Vec<JointId>,
}

/// Planner options (docs/contract.md §2, "Options"). [`Options::default`] is
/// the one place their defaults are written: the request layer fills every
/// option a client leaves out from it.
#[derive(Debug, Clone)]
pub struct Options {
    /// Samples over the animation, first and last keyframe included.
    pub frames: usize,
    /// Metres a limb must stay away from an obstacle.
    pub clearance: f64,
    /// A candidate's task limb must pass within this distance, metres.
    pub proximity: f64,
    /// Accept the first valid candidate at or under this divergence.
    pub divergence_limit_deg: Option<f64>,
    /// Most keyframes the planner may insert.
    pub max_keyframes_inserted: usize,
    /// Check arm limbs against the rest of the body.
    pub self_collision: bool,
    /// 1 = the paper's cautious (most stable) criterion; towards 0 blends in
    /// the assertive shortest-path criterion.
    pub caution: f64,
    /// Stop computing past this instant.
    pub deadline: Option<Instant>,
    /// Return the sampled frames of the final animation.
    pub include_frames: bool,
    /// Return every candidate's diagnostics.
    pub include_candidates: bool,
    /// Bake the final motion into frames at this rate (frames per second),
    /// checked for playback (docs/contract.md §8); `None`: no baking.
    pub output_rate_hz: Option<f64>,
}

/// Default `frames`: the paper's 20 (section 5.1).
pub const DEFAULT_FRAMES: usize = 20;
/// Default `clearance`, metres (5 mm; docs/skeleton.md sizes the built-in
/// figure's rest pose against it).
pub const DEFAULT_CLEARANCE: f64 = 0.005;
/// Default `proximity`, metres.
pub const DEFAULT_PROXIMITY: f64 = 0.10;
/// Default `max_keyframes_inserted`.
pub const DEFAULT_MAX_INSERTED: usize = 8;
/// Default `caution`: 1, the paper's criterion (the most stable candidate).
pub const DEFAULT_CAUTION: f64 = 1.0;

impl Default for Options {
    fn default() -> Self {
        Self {
            frames: DEFAULT_FRAMES,
            clearance: DEFAULT_CLEARANCE,
            proximity: DEFAULT_PROXIMITY,
            divergence_limit_deg: None,
            max_keyframes_inserted: DEFAULT_MAX_INSERTED,
            self_collision: true,
            caution: DEFAULT_CAUTION,
            deadline: None,
            include_frames: false,
            include_candidates: true,
            output_rate_hz: None,
        }
    }
}

// The bounds of the options a client may set (the size limits, such as the
// most `frames`, are the service's: see [`crate::core::limits`]).

/// Fewest `frames`: the first and the last keyframe.
pub const MIN_FRAMES: usize = 2;
/// Largest `clearance`, metres: a metre is more than an arm's length, so a
/// larger value is a unit slip (millimetres for metres).
pub const MAX_CLEARANCE_M: f64 = 1.0;
/// Largest `proximity`, metres: an arm reaches under a metre from the
/// shoulder, so a task point 2 m from the obstacle is no longer near it.
pub const MAX_PROXIMITY_M: f64 = 2.0;
/// Largest `output_rate_hz`, frames per second: above any display or
/// engine tick (VR runs at 90 to 144); a larger value is a slip (a frame
/// time in milliseconds for a rate). The number of frames has its own
/// limit ([`crate::core::limits::Limits::max_output_frames`]).
pub const MAX_OUTPUT_RATE_HZ: f64 = 1000.0;
/// Largest `divergence_limit_deg`: a divergence is the angle between a
/// direction and an axis or plane, at most 90° by construction.
pub const MAX_DIVERGENCE_LIMIT_DEG: f64 = 90.0;

/// A validated planning problem.
#[derive(Debug, Clone)]
pub struct Scene {
    /// The figure.
    pub skeleton: Arc<Skeleton>,
    /// At least two keyframes, times strictly increasing, angles within limits.
    pub keyframes: Vec<Keyframe>,
    /// Obstacles, world coordinates.
    pub obstacles: Vec<Obstacle>,
    /// Where the figure stands in the world over time: keyed at the input
    /// keyframes, or [`Placement::origin`].
    pub placement: Placement,
    /// Options.
    pub options: Options,
}
