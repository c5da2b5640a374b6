//! Step 4 of [`Skeleton::from_spec`](super::Skeleton::from_spec): the limb
//! pairs checked for self-collision (docs/contract.md §2).

use super::{Arm, Joint, Limb, LimbId};

/// Non-adjacent (arm limb, other limb) pairs: adjacent are limbs carried by
/// the same joint, by a joint and its parent, and the upper arm with the
/// limbs of the joint its shoulder hangs from. A pair of two arm limbs is
/// listed once, from its lower index.
pub(super) fn self_collision_pairs(joints: &[Joint], limbs: &[Limb], arms: &[Arm]) -> Vec<(LimbId, LimbId)> {
    let hangs_from = |upper: LimbId, other: LimbId| {
        arms.iter().any(|arm| arm.upper == upper && Some(limbs[other].joint) == joints[arm.shoulder].parent)
    };
    let adjacent = |a: LimbId, b: LimbId| {
        let (ja, jb) = (limbs[a].joint, limbs[b].joint);
        ja == jb
            || joints[ja].parent == Some(jb)
            || joints[jb].parent == Some(ja)
            || hangs_from(a, b)
            || hangs_from(b, a)
    };
    let in_arm = |l: LimbId| arms.iter().any(|arm| arm.limbs.contains(&l));
    let mut pairs = Vec::new();
    for arm in arms {
        for &a in &arm.limbs {
            for b in (0..limbs.len()).map(LimbId) {
                if a == b || adjacent(a, b) || (in_arm(b) && b < a) {
                    continue;
                }
                pairs.push((a, b));
            }
        }
    }
    pairs
}

#[cfg(test)]
mod tests {
    use super::super::{builtin, LimbId};

    #[test]
    fn self_collision_pairs_skip_adjacent_limbs() {
        let s = builtin("adult-50th").unwrap();
        let name = |i: LimbId| s.limbs[i].name.as_str();
        let has = |a: &str, b: &str| {
            s.self_pairs.iter().any(|&(x, y)| (name(x) == a && name(y) == b) || (name(x) == b && name(y) == a))
        };
        assert!(!has("r_upper_arm", "r_forearm"), "joint and child");
        assert!(!has("r_upper_arm", "thorax"), "upper arm and the limb its shoulder hangs from");
        assert!(!has("r_forearm", "r_hand"));
        assert!(has("r_forearm", "thorax"));
        assert!(has("r_hand", "head"));
        assert!(has("r_hand", "l_hand"));
        // Two arm limbs are paired once only.
        let n = s
            .self_pairs
            .iter()
            .filter(|&&(x, y)| (name(x), name(y)) == ("r_hand", "l_hand") || (name(x), name(y)) == ("l_hand", "r_hand"))
            .count();
        assert_eq!(n, 1);
    }

    #[test]
    fn every_pair_has_an_arm_limb_and_no_pair_repeats() {
        let s = builtin("adult-50th").unwrap();
        let mut seen = std::collections::HashSet::new();
        for &(a, b) in &s.self_pairs {
            assert!(s.arm_of_limb(a).is_some(), "the first limb of a pair moves with an arm");
            assert!(seen.insert((a.min(b), a.max(b))), "pair ({a:?}, {b:?}) is listed twice");
        }
    }
}
