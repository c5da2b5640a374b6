//! Step 4 (paper sections 3.1 and 4.2; docs/contract.md §3): what the
//! brain plans to keep clear. "Before starting the correction process, we
//! look for any related intersections at the same time step. If there are
//! other intersections between the selected arm and the obstacle, we have to
//! correct them during the same process … the brain would focus on the task
//! of avoiding the collision between the obstacle and the intersected limb
//! whose extremity is closest to it." The extremity of the upper arm is the
//! elbow; of the forearm and hand, the hand point.

use crate::core::collision::{pair_distance, Capsule, Other, Pair};
use crate::core::kinematics::{forward_placed, Frames};
use crate::core::mobility::{task_point, TaskPoint};
use crate::core::plan::Planner;
use crate::core::skeleton::{Arm, LimbId};
use crate::core::spline::Spline;
use nalgebra::{Point3, Vector3};

/// The task of one correction.
#[derive(Debug, Clone)]
pub struct Task {
    /// The intersected limb whose extremity is closest (reported as the
    /// correction's limb).
    pub limb: LimbId,
    /// Its extremity.
    pub point: TaskPoint,
    /// The limb that ends at the task point (the upper arm for the elbow,
    /// the hand-point limb for the hand): its gap is what `proximity` bounds.
    pub extremity_limb: LimbId,
    /// The extremity's interpolated world velocity at TCol, m/s.
    pub velocity: Vector3<f64>,
}

/// Central differences of the extremity's path use this fraction of the
/// animation's span as the half step: small against any motion detail a
/// 20-frame sampling resolves, large against rounding of f64 times.
const VELOCITY_STEP_FRACTION: f64 = 1e-4;

/// The extremity a limb stands for.
pub fn extremity(arm: &Arm, limb: LimbId) -> TaskPoint {
    if limb == arm.upper {
        TaskPoint::Elbow
    } else {
        TaskPoint::Hand
    }
}

/// Of the `(limb, gap of its extremity to the obstacle)` touching it, the
/// nearest; the first listed on ties.
pub fn nearest(touching: &[(LimbId, f64)]) -> Option<LimbId> {
    let mut best: Option<(f64, LimbId)> = None;
    for &(l, gap) in touching {
        if best.is_none_or(|(g, _)| gap < g) {
            best = Some((gap, l));
        }
    }
    best.map(|(_, l)| l)
}

impl Planner<'_> {
    /// The task at `t_col` for the arm of `pair`, given the frames and
    /// capsules of the interpolated pose there.
    pub(super) fn task(
        &self,
        spline: &Spline,
        arm: &Arm,
        pair: Pair,
        t_col: f64,
        frames: &Frames,
        caps: &[Capsule],
    ) -> Task {
        let sk = self.sk;
        let clearance = self.scene.options.clearance;
        let mut touching = Vec::new();
        for &l in &arm.limbs {
            let p = Pair { limb: l, other: pair.other };
            // Only pairs that are checked at all: a limb is always "touching"
            // its own neighbours.
            if l != pair.limb && !self.pairs.contains(&p) {
                continue;
            }
            if l == pair.limb || pair_distance(&p, caps, &self.scene.obstacles) < clearance {
                let (e, _) = task_point(sk, arm, frames, extremity(arm, l));
                touching.push((l, self.point_gap(&pair.other, &e, caps)));
            }
        }
        let limb = nearest(&touching).unwrap_or(pair.limb);
        let point = extremity(arm, limb);
        let extremity_limb = match point {
            TaskPoint::Elbow => arm.upper,
            TaskPoint::Hand => arm.hand_point_limb,
        };
        // The extremity's interpolated velocity, by central differences of FK.
        let (t0, t1) = spline.span();
        let h = VELOCITY_STEP_FRACTION * self.span;
        let (ta, tb) = ((t_col - h).max(t0), (t_col + h).min(t1));
        // World velocity: the placement's motion included, as obstacles stand still in the world.
        let at = |t: f64| forward_placed(sk, &spline.eval(t), self.placement.at(t));
        let pa = task_point(sk, arm, &at(ta), point).0;
        let pb = task_point(sk, arm, &at(tb), point).0;
        Task { limb, point, extremity_limb, velocity: (pb - pa) / (tb - ta) }
    }

    /// Distance from a point to the obstacle or body limb.
    fn point_gap(&self, other: &Other, p: &Point3<f64>, caps: &[Capsule]) -> f64 {
        match other {
            Other::Obstacle(o) => (self.scene.obstacles[*o].closest_point(p) - p).norm(),
            Other::Limb(l) => (caps[*l].closest_point(p) - p).norm(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::core::skeleton::builtin;

    #[test]
    fn the_upper_arm_stands_for_the_elbow_and_the_rest_for_the_hand() {
        let sk = builtin("adult-50th").unwrap();
        let arm = &sk.arms[0];
        assert_eq!(extremity(arm, arm.upper), TaskPoint::Elbow);
        assert_eq!(extremity(arm, arm.lower), TaskPoint::Hand);
        assert_eq!(extremity(arm, arm.hand.unwrap()), TaskPoint::Hand);
    }

    #[test]
    fn the_nearest_extremity_wins_and_ties_keep_the_first() {
        let l = LimbId;
        assert_eq!(nearest(&[(l(4), 0.03), (l(5), 0.01), (l(6), 0.02)]), Some(l(5)));
        assert_eq!(nearest(&[(l(4), 0.01), (l(5), 0.01)]), Some(l(4)));
        assert_eq!(nearest(&[]), None);
    }
}
