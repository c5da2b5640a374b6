//! The answer of `POST /v1/plan` (docs/contract.md §4) as wire types: the
//! core's [`Outcome`] with names in place of indices. Every verdict is a
//! typed enum that serialises in snake_case, so JSON and gRPC spell the
//! same values and a new variant fails to compile on both.

use crate::api::convention::Convention;
use crate::api::positions::PositionsOut;
use crate::core::collision::{Obstacle, Other};
use crate::core::kinematics::{forward_placed_into, joint_rotation, Frames};
use crate::core::mobility::{Ellipsoid, TaskPoint};
use crate::core::plan::{self, Interpolation, Outcome, Reason, Verdict, WarningKind};
use crate::core::plan::{Candidate, Status};
use crate::core::scene::Scene;
use crate::core::skeleton::{JointId, Skeleton};
use nalgebra::{Isometry3, UnitQuaternion};
use serde::ser::{SerializeMap, Serializer};
use serde::Serialize;

/// A pose as a JSON object `{ joint: [angles in degrees] }` in skeleton order.
#[derive(Debug, Clone, PartialEq)]
pub struct PoseOut(pub Vec<(String, Vec<f64>)>);

impl Serialize for PoseOut {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let mut m = s.serialize_map(Some(self.0.len()))?;
        for (k, v) in &self.0 {
            m.serialize_entry(k, v)?;
        }
        m.end()
    }
}

impl PoseOut {
    /// Every joint with DOFs.
    pub fn full(sk: &Skeleton, pose: &[f64]) -> Self {
        let joints: Vec<JointId> = sk.joint_ids().filter(|&j| !sk.joints[j].dofs.is_empty()).collect();
        Self::of(sk, pose, &joints)
    }

    /// The listed joints.
    pub fn of(sk: &Skeleton, pose: &[f64], joints: &[JointId]) -> Self {
        PoseOut(
            joints
                .iter()
                .map(|&j| {
                    let joint = &sk.joints[j];
                    (joint.name.clone(), pose[joint.pose_span()].to_vec())
                })
                .collect(),
        )
    }

    /// The full pose vector of this pose as the answer writes it into
    /// `pose`: the joints it names (every one the skeleton's: the answer was
    /// written from it), the others at rest.
    fn write_into(&self, sk: &Skeleton, pose: &mut [f64]) {
        pose.fill(0.0);
        for (name, angles) in &self.0 {
            if let Some(j) = sk.joint_index(name) {
                let joint = &sk.joints[j];
                for (k, a) in angles.iter().enumerate().take(joint.dofs.len()) {
                    pose[joint.dof(k)] = *a;
                }
            }
        }
    }
}

/// Per-joint local rotations as a JSON object `{ joint: [x, y, z, w] }` in
/// skeleton order: each joint's rotation relative to its parent's frame
/// (the product of its DOF rotations, docs/contract.md §2.1), as an
/// engine's bone holds it.
#[derive(Debug, Clone, PartialEq)]
pub struct RotationsOut(pub Vec<(String, [f64; 4])>);

impl Serialize for RotationsOut {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let mut m = s.serialize_map(Some(self.0.len()))?;
        for (k, v) in &self.0 {
            m.serialize_entry(k, v)?;
        }
        m.end()
    }
}

impl RotationsOut {
    /// The rotations of the joints of `pose` (their angles in degrees),
    /// glTF axes. Every joint of a pose is the skeleton's (the pose was
    /// built from it); an unknown name would be skipped.
    pub fn of(sk: &Skeleton, pose: &PoseOut) -> Self {
        RotationsOut(
            pose.0
                .iter()
                .filter_map(|(name, angles)| {
                    let j = sk.joint_index(name)?;
                    Some((name.clone(), quaternion(&joint_rotation(&sk.joints[j], angles))))
                })
                .collect(),
        )
    }
}

/// `[x, y, z, w]` of a unit quaternion.
pub fn quaternion(q: &UnitQuaternion<f64>) -> [f64; 4] {
    [q.i, q.j, q.k, q.w]
}

/// The figure's root transform in an answer: where its own frame stands in
/// the world (docs/contract.md §2.4), in the request's convention.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct RootOut {
    /// World position (metres, or centimetres for `unreal`).
    pub position: [f64; 3],
    /// Orientation quaternion `[x, y, z, w]`.
    pub rotation: [f64; 4],
}

impl From<&Isometry3<f64>> for RootOut {
    fn from(iso: &Isometry3<f64>) -> Self {
        let t = iso.translation.vector;
        RootOut { position: [t.x, t.y, t.z], rotation: quaternion(&iso.rotation) }
    }
}

/// The answer of `POST /v1/plan`.
#[derive(Debug, Clone, Serialize)]
pub struct Plan {
    /// `collision_free` or `unresolved`.
    pub status: Verdict,
    /// Input and inserted keyframes in time order.
    pub keyframes: Vec<KeyframeOut>,
    /// One entry per correction made.
    pub corrections: Vec<CorrectionOut>,
    /// Collisions left in the final animation.
    pub unresolved: Vec<UnresolvedOut>,
    /// Things an animator must know (limit overshoots).
    pub warnings: Vec<WarningOut>,
    /// Sampled frames of the final animation (with `include_frames`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub frames: Option<Vec<FrameOut>>,
    /// Work counters.
    pub stats: Stats,
}

/// A keyframe of the answer.
#[derive(Debug, Clone, Serialize)]
pub struct KeyframeOut {
    /// Seconds.
    pub time: f64,
    /// Degrees; input keyframes echo exactly the joints they gave.
    pub pose: PoseOut,
    /// Whether the planner inserted it.
    pub inserted: bool,
    /// Index into `corrections` of the correction that made it.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub correction: Option<usize>,
    /// The figure's root transform here, when the request placed it: as
    /// given for an input keyframe, interpolated for an inserted one.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub root: Option<RootOut>,
    /// Local rotations of the joints of `pose` (with `output_rate_hz`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub rotations: Option<RotationsOut>,
    /// World positions of the joints and task points (with `include_positions`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub positions: Option<PositionsOut>,
}

/// One correction: the dominant collision and the candidates weighed.
#[derive(Debug, Clone, Serialize)]
pub struct CorrectionOut {
    /// TCol, seconds: the centre of the collision interval; with
    /// `output_rate_hz`, moved to the nearest frame of that rate (by half a
    /// frame at most), so playback passes through the via posture.
    pub time: f64,
    /// The arm corrected.
    pub arm: String,
    /// The task limb (the intersected limb whose extremity is nearest).
    pub limb: String,
    /// Obstacle id, or the body limb's name for a self-collision.
    pub obstacle: String,
    /// `hand` or `elbow`.
    pub task: TaskPoint,
    /// `[t_start, t_end]` of the collision interval, seconds.
    pub interval: [f64; 2],
    /// Index into `candidates` of the chosen posture.
    pub selected: usize,
    /// Divergence of the chosen posture, degrees.
    pub divergence_deg: f64,
    /// Candidate postures generated and checked (also without `include_candidates`).
    pub candidates_evaluated: usize,
    /// Every candidate weighed (empty without `include_candidates`).
    pub candidates: Vec<CandidateOut>,
}

/// One candidate's diagnostics.
#[derive(Debug, Clone, Serialize)]
pub struct CandidateOut {
    /// The arm's joints at this candidate, degrees.
    pub pose: PoseOut,
    /// Verdict.
    pub status: Status,
    /// Why it was discarded.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub reason: Option<String>,
    /// Divergence, degrees (valid candidates).
    pub divergence_deg: Option<f64>,
    /// Ellipsoid class (valid candidates).
    pub ellipsoid: Option<Ellipsoid>,
    /// Eigenvalues of W, ascending, 1/kg (valid candidates).
    pub eigenvalues: Option<[f64; 3]>,
    /// Signed distance of the task limb to the obstacle, metres.
    pub distance: f64,
}

/// A collision the planner could not remove.
#[derive(Debug, Clone, Serialize)]
pub struct UnresolvedOut {
    /// Arm.
    pub arm: String,
    /// Limb.
    pub limb: String,
    /// Obstacle id or body limb.
    pub obstacle: String,
    /// `[t_start, t_end]`, seconds.
    pub interval: [f64; 2],
    /// Why it remains.
    pub reason: Reason,
}

/// A warning for the animator or the integrator: a `kind`, a `message` for
/// a person, and the fields of that kind (docs/contract.md §4):
///
/// | `kind` | fields |
/// |---|---|
/// | `limit_overshoot` | `joint`, `dof`, `interval`, `angle` (worst, degrees) |
/// | `clamped_to_limits` | `keyframe` (index in the request), `joint`, `dof`, `angle` (given), `limit` (used instead) |
/// | `units_suspect` | `obstacle`, `factor` (what one client unit would have to be, in the convention's unit) |
/// | `playback_clearance` | `interpolation`, `interval`, `limb`, `obstacle`, `distance` |
#[derive(Debug, Clone, Default, Serialize)]
pub struct WarningOut {
    /// What kind.
    pub kind: WarningKind,
    /// What happened, for a person.
    pub message: String,
    /// Joint.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub joint: Option<String>,
    /// DOF of the joint.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub dof: Option<String>,
    /// Seconds: the keyframe interval of an overshoot, the frame interval
    /// of a playback warning.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub interval: Option<[f64; 2]>,
    /// Degrees: the worst angle of an overshoot, the given angle of a clamp.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub angle: Option<f64>,
    /// Index of the input keyframe concerned.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub keyframe: Option<usize>,
    /// Degrees: the limit a clamped angle was set to.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub limit: Option<f64>,
    /// Obstacle id (or a body limb's name, for playback).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub obstacle: Option<String>,
    /// The scale (client units of the convention's unit) at which the scene would make sense.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub factor: Option<f64>,
    /// The limb concerned.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub limb: Option<String>,
    /// How the baked frames were played back.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub interpolation: Option<Interpolation>,
    /// Signed distance, in the convention's unit.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub distance: Option<f64>,
}

/// A sampled frame.
#[derive(Debug, Clone, Serialize)]
pub struct FrameOut {
    /// Seconds.
    pub time: f64,
    /// Every joint with DOFs, degrees.
    pub pose: PoseOut,
    /// Local rotation of every joint with DOFs (baked frames, with `output_rate_hz`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub rotations: Option<RotationsOut>,
    /// The figure's root transform, when the request placed it.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub root: Option<RootOut>,
    /// A frame off the rate's grid, inserted so that playback between its
    /// neighbours keeps the clearance (baked frames only; see docs/contract.md §8).
    #[serde(skip_serializing_if = "std::ops::Not::not")]
    pub extra: bool,
    /// World positions of the joints and task points (with `include_positions`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub positions: Option<PositionsOut>,
}

/// Work counters.
#[derive(Debug, Clone, Default, Serialize)]
pub struct Stats {
    /// Wall-clock time of the plan, filled by the caller (the only
    /// non-deterministic number of a response).
    pub elapsed_ms: f64,
    /// Candidate postures built and checked.
    pub candidates_evaluated: u64,
    /// Exact distance queries.
    pub collision_queries: u64,
    /// Correction loop iterations.
    pub iterations: u64,
}

/// Names an obstacle or a body limb.
fn other_name(sk: &Skeleton, obstacles: &[Obstacle], other: &Other) -> String {
    match other {
        Other::Obstacle(o) => obstacles[*o].id.clone(),
        Other::Limb(l) => sk.limbs[*l].name.clone(),
    }
}

impl Plan {
    /// The wire form of a plan's outcome (`stats.elapsed_ms` left at 0).
    pub fn from_outcome(sk: &Skeleton, obstacles: &[Obstacle], o: Outcome) -> Self {
        let keyframes = o
            .keyframes
            .iter()
            .map(|k| KeyframeOut {
                time: k.time,
                pose: match &k.given {
                    Some(g) => PoseOut::of(sk, &k.pose, g),
                    None => PoseOut::full(sk, &k.pose),
                },
                inserted: k.inserted(),
                correction: k.correction,
                root: None,
                rotations: None,
                positions: None,
            })
            .collect();
        let corrections = o.corrections.iter().map(|c| CorrectionOut::new(sk, obstacles, c)).collect();
        let unresolved = o
            .unresolved
            .iter()
            .map(|u| UnresolvedOut {
                arm: u.arm.map_or_else(String::new, |a| sk.arms[a].name.clone()),
                limb: sk.limbs[u.limb].name.clone(),
                obstacle: other_name(sk, obstacles, &u.other),
                interval: u.interval,
                reason: u.reason,
            })
            .collect();
        let warnings = o.warnings.iter().map(|w| WarningOut::of(sk, obstacles, w)).collect();
        let frames = match o.bake {
            Some(bake) => Some(
                bake.frames
                    .into_iter()
                    .map(|f| FrameOut {
                        time: f.time,
                        rotations: Some(RotationsOut(
                            (0..sk.joints.len())
                                .filter(|&j| !sk.joints[j].dofs.is_empty())
                                .map(|j| (sk.joints[j].name.clone(), quaternion(&f.rotations[j])))
                                .collect(),
                        )),
                        pose: PoseOut::full(sk, &f.pose),
                        root: None,
                        extra: f.extra,
                        positions: None,
                    })
                    .collect(),
            ),
            None => o.frames.map(|f| {
                f.into_iter()
                    .map(|(time, pose)| FrameOut {
                        time,
                        pose: PoseOut::full(sk, &pose),
                        rotations: None,
                        root: None,
                        extra: false,
                        positions: None,
                    })
                    .collect()
            }),
        };
        Plan {
            status: o.verdict,
            keyframes,
            corrections,
            unresolved,
            warnings,
            frames,
            stats: Stats {
                elapsed_ms: 0.0,
                candidates_evaluated: o.stats.candidates_evaluated,
                collision_queries: o.stats.collision_queries,
                iterations: o.stats.iterations,
            },
        }
    }
}

impl WarningOut {
    /// The wire form of a planner's warning (glTF terms; the request layer
    /// converts its lengths to the request's convention).
    pub fn of(sk: &Skeleton, obstacles: &[Obstacle], w: &plan::Warning) -> Self {
        match *w {
            plan::Warning::LimitOvershoot { joint, dof, interval, angle } => {
                let joint = &sk.joints[joint];
                let dof = &joint.dofs[dof];
                WarningOut {
                    kind: w.kind(),
                    message: format!(
                        "the interpolated motion leaves the limits [{}, {}]° of {}.{} between the keyframes at {} s \
                         and {} s, reaching {:.3}°",
                        dof.min_deg, dof.max_deg, joint.name, dof.name, interval[0], interval[1], angle
                    ),
                    joint: Some(joint.name.clone()),
                    dof: Some(dof.name.clone()),
                    interval: Some(interval),
                    angle: Some(angle),
                    ..WarningOut::default()
                }
            }
            plan::Warning::PlaybackClearance { interpolation, interval, pair } => {
                let how = match interpolation {
                    Interpolation::Linear => "linear",
                    Interpolation::Slerp => "slerp",
                };
                let (message, limb, obstacle, distance) = match pair {
                    Some((pair, d)) => {
                        let limb = sk.limbs[pair.limb].name.clone();
                        let other = other_name(sk, obstacles, &pair.other);
                        (
                            format!(
                                "played back with {how} interpolation, the frames between {:.4} s and {:.4} s are not \
                                 certified to keep {limb} clear of {other} (down to {:.4} m found), even with extra \
                                 frames: bake at a higher rate or play the spline",
                                interval[0], interval[1], d
                            ),
                            Some(limb),
                            Some(other),
                            Some(d),
                        )
                    }
                    None => (
                        format!(
                            "playback with {how} interpolation was not checked from {:.4} s on: the deadline passed",
                            interval[0]
                        ),
                        None,
                        None,
                        None,
                    ),
                };
                WarningOut {
                    kind: w.kind(),
                    message,
                    interval: Some(interval),
                    limb,
                    obstacle,
                    distance,
                    interpolation: Some(interpolation),
                    ..WarningOut::default()
                }
            }
        }
    }
}

impl CorrectionOut {
    fn new(sk: &Skeleton, obstacles: &[Obstacle], c: &plan::Correction) -> Self {
        let arm = &sk.arms[c.arm];
        let joints: Vec<JointId> = arm.joints.iter().copied().filter(|&j| !sk.joints[j].dofs.is_empty()).collect();
        let candidate = |c: &Candidate| CandidateOut {
            pose: PoseOut::of(sk, &c.pose, &joints),
            status: c.status,
            reason: c.reason.clone(),
            divergence_deg: c.divergence_deg,
            ellipsoid: c.ellipsoid,
            eigenvalues: c.eigenvalues,
            distance: c.distance,
        };
        CorrectionOut {
            time: c.time,
            arm: arm.name.clone(),
            limb: sk.limbs[c.limb].name.clone(),
            obstacle: other_name(sk, obstacles, &c.other),
            task: c.task,
            interval: c.interval,
            selected: c.selected,
            divergence_deg: c.divergence_deg,
            candidates_evaluated: c.evaluated,
            candidates: c.candidates.iter().map(candidate).collect(),
        }
    }
}

impl RootOut {
    /// A root transform of the core (glTF, metres) in client terms.
    pub fn into_convention(self, convention: Convention) -> RootOut {
        RootOut { position: convention.point_out(self.position), rotation: convention.quaternion_out(self.rotation) }
    }
}

impl Plan {
    /// The answer's world-space numbers in client terms: the joints'
    /// rotations, candidate and warning distances (roots are placed in
    /// client terms when they are attached). Angles and times stay as they are.
    pub fn convert_to(&mut self, convention: Convention) {
        let plan = self;
        if convention == Convention::Gltf {
            return;
        }
        // Roots are placed in client terms already (see `api::place_answer`).
        for f in plan.frames.iter_mut().flatten() {
            if let Some(rot) = &mut f.rotations {
                for (_, q) in &mut rot.0 {
                    *q = convention.quaternion_out(*q);
                }
            }
        }
        for k in &mut plan.keyframes {
            if let Some(rot) = &mut k.rotations {
                for (_, q) in &mut rot.0 {
                    *q = convention.quaternion_out(*q);
                }
            }
        }
        for c in &mut plan.corrections {
            for cand in &mut c.candidates {
                cand.distance = convention.length_out(cand.distance);
                if let Some(r) = &mut cand.reason {
                    *r = convention.text_out(r);
                }
            }
        }
        for w in &mut plan.warnings {
            if let Some(d) = &mut w.distance {
                *d = convention.length_out(*d);
            }
            w.message = convention.text_out(&w.message);
        }
    }

    /// Writes `positions` on every keyframe and frame, the answer to a
    /// request in `convention` planned as `scene`: each pose as written (the
    /// joints an input keyframe does not name at rest, as the contract
    /// says), placed by the root at its time.
    pub(crate) fn attach_positions(&mut self, scene: &Scene, convention: Convention) {
        let sk = &scene.skeleton;
        let mut frames = Frames::new(sk);
        let mut pose = vec![0.0; sk.dof_count];
        let mut at = |time: f64, written: &PoseOut| {
            written.write_into(sk, &mut pose);
            forward_placed_into(sk, &pose, scene.placement.at(time), &mut frames);
            Some(PositionsOut::of(sk, &frames, convention))
        };
        for k in &mut self.keyframes {
            k.positions = at(k.time, &k.pose);
        }
        for f in self.frames.iter_mut().flatten() {
            f.positions = at(f.time, &f.pose);
        }
    }
}
