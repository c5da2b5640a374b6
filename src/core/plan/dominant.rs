//! Step 3 (paper section 4.2; docs/contract.md §3): the dominant collision.
//!
//! "We define a dominant intersection as a collision whose correction
//! suppresses the largest number of collisions. Practically, we sort all the
//! collisions produced by the interpolation and select the one which occurs
//! for the longest duration. The time step chosen for the correction is the
//! centre of this period." Ties, which the paper leaves open, go to the
//! deeper penetration, then the earlier start, then limb and obstacle name
//! order, so the choice never depends on the order pairs are checked in.

use crate::core::collision::{Obstacle, Other};
use crate::core::plan::detect::Interval;
use crate::core::skeleton::{LimbId, Skeleton};
use std::cmp::Ordering;

/// The interval to correct first. `intervals` must not be empty.
pub fn select_dominant(sk: &Skeleton, obstacles: &[Obstacle], intervals: Vec<Interval>) -> Interval {
    let name = |o: &Other| match o {
        Other::Obstacle(i) => obstacles[*i].id.as_str(),
        Other::Limb(l) => sk.limbs[*l].name.as_str(),
    };
    intervals
        .into_iter()
        .min_by(|a, b| dominance(a, b, &|l| sk.limbs[l].name.as_str(), &name))
        .expect("called with at least one interval")
}

/// `Less` when `a` dominates `b`: longer, then deeper, then earlier, then
/// by limb name, then by the other side's name.
fn dominance<'n>(
    a: &Interval,
    b: &Interval,
    limb_name: &dyn Fn(LimbId) -> &'n str,
    other_name: &dyn Fn(&Other) -> &'n str,
) -> Ordering {
    (b.end - b.start)
        .total_cmp(&(a.end - a.start))
        .then(a.min_distance.total_cmp(&b.min_distance))
        .then(a.start.total_cmp(&b.start))
        .then_with(|| limb_name(a.pair.limb).cmp(limb_name(b.pair.limb)))
        .then_with(|| other_name(&a.pair.other).cmp(other_name(&b.pair.other)))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::core::collision::{ObstacleId, Pair};

    fn iv(limb: usize, other: usize, start: f64, end: f64, depth: f64) -> Interval {
        Interval {
            pair: Pair { limb: LimbId(limb), other: Other::Obstacle(ObstacleId(other)) },
            start,
            end,
            outer: (start, end),
            min_distance: depth,
            unfinished: false,
        }
    }

    fn pick(v: Vec<Interval>) -> Interval {
        let limbs = ["b_limb", "a_limb"];
        let others = ["Z", "Y"];
        v.into_iter()
            .min_by(|a, b| {
                dominance(a, b, &|l| limbs[l], &|o| match o {
                    Other::Obstacle(i) => others[*i],
                    Other::Limb(_) => unreachable!("obstacles only here"),
                })
            })
            .unwrap()
    }

    #[test]
    fn the_longest_interval_dominates_whatever_its_depth() {
        let d = pick(vec![iv(0, 0, 0.1, 0.2, -0.05), iv(0, 1, 0.3, 0.6, 0.001), iv(1, 0, 0.0, 0.25, -0.1)]);
        assert_eq!((d.start, d.end), (0.3, 0.6));
    }

    #[test]
    fn equal_lengths_go_to_the_deeper_then_the_earlier() {
        let d = pick(vec![iv(0, 0, 0.5, 0.7, -0.01), iv(0, 1, 0.6, 0.8, -0.02)]);
        assert_eq!(d.start, 0.6, "deeper");
        let d = pick(vec![iv(0, 0, 0.5, 0.7, -0.01), iv(0, 1, 0.2, 0.4, -0.01)]);
        assert_eq!(d.start, 0.2, "earlier");
    }

    #[test]
    fn full_ties_go_by_limb_name_then_obstacle_name_not_by_order() {
        // Limb 1 is "a_limb", which sorts before limb 0 "b_limb".
        let a = iv(0, 0, 0.2, 0.4, -0.01);
        let b = iv(1, 0, 0.2, 0.4, -0.01);
        assert_eq!(pick(vec![a.clone(), b.clone()]).pair.limb, LimbId(1));
        assert_eq!(pick(vec![b, a]).pair.limb, LimbId(1));
        // Same limb: obstacle 1 is "Y", before "Z".
        let c = iv(0, 0, 0.2, 0.4, -0.01);
        let e = iv(0, 1, 0.2, 0.4, -0.01);
        assert_eq!(pick(vec![c, e]).pair.other, Other::Obstacle(ObstacleId(1)));
    }
}
