//! Self-collision pairs that no posture of the arm can bring near (see
//! docs/method.md §5, "Pairs out of reach"): checking them costs every
//! stage of a plan, at every instant, and can never change an answer.
//!
//! A pair (arm limb `a`, body limb `b`) is out of reach when `b` is fixed
//! relative to the frame the arm hangs from for the whole plan — no DOF
//! between them moves in the keyframes, and none of them is a model DOF a
//! correction may change — and `b` lies farther from the shoulder than `a`
//! can reach from it in any posture, by [`APART_MARGIN`] beyond twice the
//! clearance: further than any threshold a stage measures a pair against.

use crate::core::collision::{Capsule, Other, Pair};
use crate::core::kinematics::forward;
use crate::core::scene::Keyframe;
use crate::core::skeleton::{DofId, JointId, LimbId, Skeleton};

/// How far beyond twice the clearance (metres) a pair must stay whatever
/// the arm does to be left out: the stages' thresholds are at most
/// `clearance` plus a tenth of it, or plus half a millimetre.
pub const APART_MARGIN: f64 = 0.01;

/// `pairs` without the self-collision pairs out of reach of their arm over
/// the animation of `keyframes` (see the module docs), in their order.
/// `chains`: each limb's joints from the root down
/// ([`crate::core::kinematics::chain`]).
pub fn within_reach(
    sk: &Skeleton,
    chains: &[Vec<JointId>],
    keyframes: &[Keyframe],
    pairs: Vec<Pair>,
    clearance: f64,
) -> Vec<Pair> {
    let Some(first) = keyframes.first() else { return pairs };
    // DOFs the plan never moves: the same in every keyframe, and no arm's
    // model DOF (only those does a correction change).
    let fixed: Vec<bool> = (0..sk.dof_count)
        .map(|d| {
            keyframes.iter().all(|k| k.pose[d].to_bits() == first.pose[d].to_bits())
                && !sk.arms.iter().any(|arm| arm.dofs.contains(&DofId(d)))
        })
        .collect();
    let joint_fixed = |j: JointId| {
        let joint = &sk.joints[j];
        joint.pose_span().all(|d| fixed[d])
    };
    let frames = forward(sk, &first.pose);
    pairs
        .into_iter()
        .filter(|pair| {
            let Other::Limb(b) = pair.other else { return true };
            let Some(arm) = sk.arm_of_limb(pair.limb).map(|i| &sk.arms[i]) else { return true };
            let Some(reach) = reach_from(sk, &chains[pair.limb], arm.shoulder, pair.limb) else { return true };
            // The joints between the arm's frame and b's, below where their
            // chains meet: b is fixed relative to the arm's frame when none moves.
            let a_chain = &chains[pair.limb];
            let up = &a_chain[..a_chain.iter().position(|&j| j == arm.shoulder).unwrap_or(0)];
            let down = &chains[b];
            let common = up.iter().zip(down).take_while(|(x, y)| x == y).count();
            if !up[common..].iter().chain(&down[common..]).all(|&j| joint_fixed(j)) {
                return true;
            }
            let o = frames.origin(arm.shoulder);
            let shoulder = Capsule { a: o, b: o, r: 0.0 };
            let gap = shoulder.distance(&Capsule::of(&sk.limbs[b], &frames.joint[sk.limbs[b].joint]));
            gap - reach < 2.0 * clearance + APART_MARGIN
        })
        .collect()
}

/// How far any point of limb `l` (its joints from the root down, `chain`)
/// can be from joint `shoulder`'s origin in any posture: the offsets of the joints below it down to the limb's,
/// then the limb's own farthest point and radius. `None` when the limb
/// does not hang below that joint.
fn reach_from(sk: &Skeleton, chain: &[JointId], shoulder: JointId, l: LimbId) -> Option<f64> {
    let limb = &sk.limbs[l];
    let at = chain.iter().position(|&j| j == shoulder)?;
    let below: f64 = chain[at + 1..].iter().map(|&j| sk.joints[j].offset.norm()).sum();
    Some(below + limb.start.coords.norm().max(limb.end.coords.norm()) + limb.radius)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::core::collision::pairs;
    use crate::core::kinematics::chain;

    fn chains(sk: &Skeleton) -> Vec<Vec<JointId>> {
        sk.limbs.iter().map(|l| chain(sk, l.joint)).collect()
    }
    use crate::core::skeleton::builtin;
    use crate::core::testing::Rng;

    fn keyframe(sk: &Skeleton, time: f64, set: &[(DofId, f64)]) -> Keyframe {
        let mut pose = vec![0.0; sk.dof_count];
        for &(d, v) in set {
            pose[d] = v;
        }
        Keyframe { time, pose, given: Vec::new() }
    }

    #[test]
    fn a_pair_left_out_stays_apart_in_every_posture_of_the_arm() {
        // Postures drawn across every arm's model DOFs' ranges: no pair left
        // out comes within twice the clearance plus the margin, and some
        // pairs are left out (the legs' far limbs), else this tests nothing.
        let sk = builtin("adult-50th").unwrap();
        let keys = [keyframe(&sk, 0.0, &[]), keyframe(&sk, 1.0, &[])];
        let all = pairs(&sk, 0, true);
        let kept = within_reach(&sk, &chains(&sk), &keys, all.clone(), 0.005);
        let out: Vec<Pair> = all.iter().copied().filter(|p| !kept.contains(p)).collect();
        assert!(out.len() >= 8, "only {} pairs left out", out.len());
        let mut rng = Rng(3);
        for _ in 0..4000 {
            let mut pose = vec![0.0; sk.dof_count];
            for arm in &sk.arms {
                for &d in &arm.dofs {
                    let (j, k) = sk.dof_owner(d);
                    let dof = &sk.joints[j].dofs[k];
                    pose[d] = dof.min_deg + (dof.max_deg - dof.min_deg) * rng.next();
                }
            }
            let f = forward(&sk, &pose);
            for p in &out {
                let Other::Limb(b) = p.other else { panic!("only self-collision pairs are left out") };
                let cap = |l: LimbId| Capsule::of(&sk.limbs[l], &f.joint[sk.limbs[l].joint]);
                let d = cap(p.limb).distance(&cap(b));
                assert!(d >= 2.0 * 0.005 + APART_MARGIN, "{} – {} at {d}", sk.limbs[p.limb].name, sk.limbs[b].name);
            }
        }
    }

    #[test]
    fn a_body_that_moves_keeps_its_pairs() {
        // The right knee bends between the keyframes: the right shank and
        // foot are no longer fixed relative to the arms' frames.
        let sk = builtin("adult-50th").unwrap();
        let knee = sk.joint_index("r_knee").unwrap();
        let d = sk.joints[knee].first_dof;
        let still = [keyframe(&sk, 0.0, &[]), keyframe(&sk, 1.0, &[])];
        let bent = [keyframe(&sk, 0.0, &[]), keyframe(&sk, 1.0, &[(d, 40.0)])];
        let all = pairs(&sk, 1, true);
        let shank =
            |ps: &[Pair]| ps.iter().filter(|p| matches!(p.other, Other::Limb(b) if sk.limbs[b].joint == knee)).count();
        assert_eq!(
            shank(&within_reach(&sk, &chains(&sk), &still, all.clone(), 0.005)),
            0,
            "still, the shank is out of reach"
        );
        assert!(shank(&within_reach(&sk, &chains(&sk), &bent, all.clone(), 0.005)) > 0, "bending, it is checked");
        let kept = within_reach(&sk, &chains(&sk), &bent, all.clone(), 0.005);
        assert!(
            all.iter().filter(|p| matches!(p.other, Other::Obstacle(_))).all(|p| kept.contains(p)),
            "obstacle pairs stay"
        );
    }
}
