//! Size limits on everything a client controls.
//!
//! Every limit bounds memory or compute a single request can claim; each is
//! configurable by the service (see README "Limits") and documented there.

/// Upper bounds on input sizes, checked during validation.
#[derive(Debug, Clone, PartialEq)]
pub struct Limits {
    /// Joints in one skeleton.
    pub max_joints: usize,
    /// Limbs in one skeleton.
    pub max_limbs: usize,
    /// Arms in one skeleton.
    pub max_arms: usize,
    /// Keyframes in one plan request.
    pub max_keyframes: usize,
    /// Obstacles in one plan request.
    pub max_obstacles: usize,
    /// Vertices of one mesh or convex obstacle.
    pub max_mesh_vertices: usize,
    /// Triangles of one mesh obstacle.
    pub max_mesh_triangles: usize,
    /// Total vertices over all obstacles of a request.
    pub max_total_vertices: usize,
    /// The `frames` option (detection samples).
    pub max_frames: usize,
    /// Baked frames of an answer (`output_rate_hz` × the animation's span,
    /// plus one): bounds the answer's size, about 0.7 kB of JSON a frame
    /// for the built-in figure.
    pub max_output_frames: usize,
    /// The `max_keyframes_inserted` option.
    pub max_inserted: usize,
    /// Scenes in one batch request.
    pub max_batch: usize,
    /// Length of any name (joint, limb, DOF, obstacle id).
    pub max_name_len: usize,
    /// Absolute value of any coordinate, time or size, in metres or seconds:
    /// keeps arithmetic far from overflow and rejects unit mistakes (mm for m).
    pub max_abs_coordinate: f64,
}

impl Default for Limits {
    fn default() -> Self {
        Self {
            max_joints: 64,
            max_limbs: 64,
            max_arms: 4,
            max_keyframes: 256,
            max_obstacles: 64,
            max_mesh_vertices: 10_000,
            max_mesh_triangles: 20_000,
            max_total_vertices: 50_000,
            max_frames: 2_000,
            max_output_frames: 20_000,
            max_inserted: 32,
            max_batch: 256,
            max_name_len: 64,
            max_abs_coordinate: 1.0e4,
        }
    }
}
