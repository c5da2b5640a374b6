//! A pose fitted to bone turns: the step the BVH import and the glTF rig
//! reader share. Each mapped joint is given the world turn its bone made
//! from the source's rest, applied to the target posed as that rest;
//! joints are solved parents first, the local rotation split into the
//! joint's DOF angles ([`super::split`]: the nearest within its limits),
//! and every angle that had to be clamped is reported (the parent module's
//! documentation has the equations).

use super::{split, Clamp};
use crate::core::kinematics::Frames;
use crate::core::skeleton::{JointId, Skeleton, LIMIT_SLACK_DEG};
use nalgebra::{Unit, UnitQuaternion, Vector3};
use std::collections::BTreeMap;

/// The pose (degrees, every DOF of `sk`) whose mapped joints have turned
/// from `rest` (the target's frames at the source's rest pose) by
/// `turns` — joint index to its bone's turn `D`, in the figure's frame —
/// so that each joint's world rotation is `D·W(rest)` as nearly as its
/// DOFs and limits allow. Unmapped joints stay at 0. `at` is the
/// keyframe's index and time, for the clamps pushed onto `clamped`.
pub fn fit_pose(
    sk: &Skeleton,
    rest: &Frames,
    turns: &BTreeMap<JointId, UnitQuaternion<f64>>,
    at: (usize, f64),
    clamped: &mut Vec<Clamp>,
) -> Vec<f64> {
    let (index, t) = at;
    let mut q = vec![0.0; sk.dof_count];
    let mut world = vec![UnitQuaternion::identity(); sk.joints.len()];
    for &j in &sk.fk_order {
        let joint = &sk.joints[j];
        let parent = joint.parent.map_or(UnitQuaternion::identity(), |p| world[p]);
        if let Some(turn) = turns.get(&j) {
            let goal = turn * rest.joint[j].rotation;
            let local = parent.inverse() * goal;
            let axes: Vec<Unit<Vector3<f64>>> = joint.dofs.iter().map(|d| d.axis).collect();
            let limits: Vec<(f64, f64)> = joint.dofs.iter().map(|d| (d.min_deg, d.max_deg)).collect();
            for (k, (asked, kept)) in split(&axes, &limits, &local).into_iter().enumerate() {
                if (asked - kept).abs() > LIMIT_SLACK_DEG {
                    clamped.push(Clamp {
                        keyframe: index,
                        time: t,
                        joint: joint.name.clone(),
                        dof: joint.dofs[k].name.clone(),
                        asked,
                        kept,
                        limits: limits[k],
                    });
                }
                q[joint.dof(k)] = kept;
            }
        }
        world[j] = parent * crate::core::kinematics::local_rotation(sk, &q, j);
    }
    q
}
