//! The answer of `POST /v1/plan` (docs/contract.md §4) as wire types: the
//! core's [`Outcome`] with names in place of indices. Every verdict is a
//! typed enum that serialises in snake_case, so JSON and gRPC spell the
//! same values and a new variant fails to compile on both.

use crate::core::collision::{Obstacle, Other};
use crate::core::mobility::{Ellipsoid, TaskPoint};
use crate::core::plan::candidates::{Candidate, Status};
use crate::core::plan::{self, Outcome, Reason, Verdict, WarningKind};
use crate::core::skeleton::Skeleton;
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
        let joints: Vec<usize> = (0..sk.joints.len()).filter(|&j| !sk.joints[j].dofs.is_empty()).collect();
        Self::of(sk, pose, &joints)
    }

    /// The listed joints.
    pub fn of(sk: &Skeleton, pose: &[f64], joints: &[usize]) -> Self {
        PoseOut(
            joints
                .iter()
                .map(|&j| {
                    let joint = &sk.joints[j];
                    (joint.name.clone(), pose[joint.first_dof..joint.first_dof + joint.dofs.len()].to_vec())
                })
                .collect(),
        )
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
}

/// One correction: the dominant collision and the candidates weighed.
#[derive(Debug, Clone, Serialize)]
pub struct CorrectionOut {
    /// TCol, seconds: the centre of the collision interval.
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

/// A warning for the animator.
#[derive(Debug, Clone, Serialize)]
pub struct WarningOut {
    /// What kind.
    pub kind: WarningKind,
    /// Joint.
    pub joint: String,
    /// DOF of the joint.
    pub dof: String,
    /// Keyframe interval where the spline leaves the limits, seconds.
    pub interval: [f64; 2],
    /// Worst angle reached, degrees.
    pub angle: f64,
}

/// A sampled frame.
#[derive(Debug, Clone, Serialize)]
pub struct FrameOut {
    /// Seconds.
    pub time: f64,
    /// Every joint with DOFs, degrees.
    pub pose: PoseOut,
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
        let warnings = o
            .warnings
            .iter()
            .map(|w| WarningOut {
                kind: w.kind,
                joint: sk.joints[w.joint].name.clone(),
                dof: sk.joints[w.joint].dofs[w.dof].name.clone(),
                interval: w.interval,
                angle: w.angle,
            })
            .collect();
        let frames = o
            .frames
            .map(|f| f.into_iter().map(|(time, pose)| FrameOut { time, pose: PoseOut::full(sk, &pose) }).collect());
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

impl CorrectionOut {
    fn new(sk: &Skeleton, obstacles: &[Obstacle], c: &plan::Correction) -> Self {
        let arm = &sk.arms[c.arm];
        let joints: Vec<usize> = arm.joints.iter().copied().filter(|&j| !sk.joints[j].dofs.is_empty()).collect();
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
