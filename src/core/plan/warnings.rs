//! The warnings the planner raises (docs/contract.md §4), and the limit
//! overshoots among them (§3 step 9): a cubic spline through keyframes
//! within the DOF limits can still leave them between keyframes. The
//! animator must know, even when no collision is involved: each DOF and
//! keyframe interval where it happens is reported with its worst angle.

use crate::core::collision::Pair;
use crate::core::skeleton::{JointId, Skeleton, LIMIT_SLACK_DEG};
use crate::core::spline::Spline;
use serde::Serialize;

/// Kinds of warning (docs/contract.md §4).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum WarningKind {
    /// The spline leaves a DOF's limits between two keyframes.
    #[default]
    LimitOvershoot,
    /// An input angle beyond its DOF's limits was clamped to the limit
    /// (`clamp_to_limits`; raised by the request layer).
    ClampedToLimits,
    /// The scene looks like it is in another unit than the convention's
    /// (raised by the request layer).
    UnitsSuspect,
    /// Baked frames played back with an interpolation come closer than
    /// `clearance` between two frames, even with extra frames inserted.
    PlaybackClearance,
}

/// How an engine plays baked frames between two of them (docs/contract.md §8).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Interpolation {
    /// Every DOF angle, and the root's position, linearly; the root's
    /// rotation by slerp (as BVH channels or Euler curves are played).
    Linear,
    /// Every joint's local rotation quaternion by slerp, the root's
    /// position linearly (glTF `LINEAR` on rotations).
    Slerp,
}

/// A warning the planner raises (the request layer adds its own kinds).
#[derive(Debug, Clone, PartialEq)]
pub enum Warning {
    /// The spline leaves a DOF's limits between two keyframes.
    LimitOvershoot {
        /// The joint.
        joint: JointId,
        /// The DOF's number among the joint's own.
        dof: usize,
        /// Keyframe interval concerned, seconds.
        interval: [f64; 2],
        /// Worst angle reached, degrees.
        angle: f64,
    },
    /// Baked frames played back with `interpolation` are not certified to
    /// keep `clearance` over `interval` (docs/contract.md §8).
    PlaybackClearance {
        /// How the frames are played.
        interpolation: Interpolation,
        /// Between these two frames, seconds.
        interval: [f64; 2],
        /// The pair, and the smallest distance found (metres); `None` when
        /// the deadline stopped the check first.
        pair: Option<(Pair, f64)>,
    },
}

impl Warning {
    /// Its kind.
    pub fn kind(&self) -> WarningKind {
        match self {
            Warning::LimitOvershoot { .. } => WarningKind::LimitOvershoot,
            Warning::PlaybackClearance { .. } => WarningKind::PlaybackClearance,
        }
    }
}

/// How far `v` lies outside `[lo, hi]`, degrees (0 inside).
fn excess(v: f64, lo: f64, hi: f64) -> f64 {
    if v > hi {
        v - hi
    } else if v < lo {
        lo - v
    } else {
        0.0
    }
}

/// Every (DOF, keyframe interval) where the spline leaves the DOF's limits.
pub fn limit_overshoots(sk: &Skeleton, spline: &Spline) -> Vec<Warning> {
    let times = spline.times();
    let mut out = Vec::new();
    for j in sk.joint_ids() {
        let joint = &sk.joints[j];
        for (k, dof) in joint.dofs.iter().enumerate() {
            let d = joint.dof(k);
            for seg in 0..spline.segments() {
                let mut worst: Option<f64> = None;
                for (_, v) in spline.interior_extremes(seg, d.index()) {
                    let over = excess(v, dof.min_deg, dof.max_deg);
                    if over > LIMIT_SLACK_DEG && worst.is_none_or(|w| over > excess(w, dof.min_deg, dof.max_deg)) {
                        worst = Some(v);
                    }
                }
                if let Some(angle) = worst {
                    out.push(Warning::LimitOvershoot {
                        joint: j,
                        dof: k,
                        interval: [times[seg], times[seg + 1]],
                        angle,
                    });
                }
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::core::skeleton::builtin;

    #[test]
    fn excess_is_the_distance_outside_the_range() {
        assert_eq!(excess(5.0, 0.0, 150.0), 0.0);
        assert_eq!(excess(-3.0, 0.0, 150.0), 3.0);
        assert_eq!(excess(152.5, 0.0, 150.0), 2.5);
    }

    #[test]
    fn an_elbow_swinging_past_its_limit_between_keys_is_reported_once_per_interval() {
        // Elbow flexion 0 → 150 → 0 at t = 0, 0.2, 1: the clamped spline
        // overshoots 150° in the first interval (a short, fast rise).
        let sk = builtin("adult-50th").unwrap();
        let arm = &sk.arms[0];
        let d = arm.dofs[crate::core::skeleton::FLEXION];
        let mut poses = vec![vec![0.0; sk.dof_count]; 3];
        poses[1][d] = 150.0;
        let refs: Vec<&[f64]> = poses.iter().map(|p| p.as_slice()).collect();
        let spline = Spline::interpolate(&[0.0, 0.2, 1.0], &refs);
        let w = limit_overshoots(&sk, &spline);
        assert!(!w.is_empty());
        for x in &w {
            let Warning::LimitOvershoot { joint, dof, angle, .. } = *x else { panic!("{x:?}") };
            let dof = &sk.joints[joint].dofs[dof];
            assert!(angle > dof.max_deg + LIMIT_SLACK_DEG || angle < dof.min_deg - LIMIT_SLACK_DEG);
        }
        assert!(
            w.iter().any(|x| matches!(x, Warning::LimitOvershoot { joint, .. } if *joint == sk.dof_owner(d).0)),
            "the elbow is among them: {w:?}"
        );
    }
}
