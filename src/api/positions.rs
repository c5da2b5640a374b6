//! World positions on an answer (`options.include_positions`,
//! docs/contract.md §4): for every keyframe and frame, the origin of each
//! joint and each arm's two task points (its hand point and its elbow), in
//! world coordinates of the request's convention and unit, the figure
//! placed where its root stands at that time. An engine reads where the
//! hand is at a via point without rebuilding the figure's kinematics.
//!
//! Computed by the same forward kinematics the planner checks with; the
//! answer attaches them to each pose as written
//! (`Plan::attach_positions`).

use crate::api::convention::Convention;
use crate::core::kinematics::Frames;
use crate::core::mobility::{task_point, TaskPoint};
use crate::core::skeleton::Skeleton;
use nalgebra::Point3;
use serde::ser::{SerializeMap, Serializer};
use serde::Serialize;

/// Named values as a JSON object, in the order given (skeleton order).
#[derive(Debug, Clone, PartialEq)]
pub struct Named<T>(pub Vec<(String, T)>);

impl<T: Serialize> Serialize for Named<T> {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let mut m = s.serialize_map(Some(self.0.len()))?;
        for (k, v) in &self.0 {
            m.serialize_entry(k, v)?;
        }
        m.end()
    }
}

/// An arm's task points in the world.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ArmPointsOut {
    /// The hand point: the distal end of the hand limb (of the forearm for
    /// an arm without a hand).
    pub hand: [f64; 3],
    /// The elbow joint's origin.
    pub elbow: [f64; 3],
}

/// The world positions of one pose, in the request's convention and unit.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PositionsOut {
    /// Every joint's origin, by name, in skeleton order.
    pub joints: Named<[f64; 3]>,
    /// Each arm's task points, by arm name.
    pub arms: Named<ArmPointsOut>,
}

impl PositionsOut {
    /// The positions of the posed figure `frames` (glTF axes, metres), in
    /// `convention`.
    pub fn of(sk: &Skeleton, frames: &Frames, convention: Convention) -> Self {
        let out = |p: Point3<f64>| convention.point_out([p.x, p.y, p.z]);
        PositionsOut {
            joints: Named(sk.joint_ids().map(|j| (sk.joints[j].name.clone(), out(frames.origin(j)))).collect()),
            arms: Named(
                sk.arms
                    .iter()
                    .map(|arm| {
                        let hand = out(task_point(sk, arm, frames, TaskPoint::Hand).0);
                        let elbow = out(task_point(sk, arm, frames, TaskPoint::Elbow).0);
                        (arm.name.clone(), ArmPointsOut { hand, elbow })
                    })
                    .collect(),
            ),
        }
    }
}
