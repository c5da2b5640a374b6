//! Steps 1–2 (paper section 4.1; docs/contract.md §3): sample the
//! interpolated animation and find where each checked pair comes closer
//! than `clearance`, grouped into intervals of consecutive colliding samples.

use crate::core::collision::{
    capsules_into, pair_distance, pair_distance_lower_bound, pair_separation, Capsule, Other, Pair,
};
use crate::core::kinematics::{forward_placed_into, forward_subtree, Frames};
use crate::core::plan::Planner;
use crate::core::skeleton::{JointId, Skeleton};
use crate::core::spline::Spline;

/// A run of consecutive colliding samples of one pair.
#[derive(Debug, Clone)]
pub struct Interval {
    /// The colliding pair.
    pub pair: Pair,
    /// First colliding sample, seconds.
    pub start: f64,
    /// Last colliding sample, seconds.
    pub end: f64,
    /// Widened to the neighbouring clear samples: where the contact may begin and end.
    pub outer: (f64, f64),
    /// Smallest signed distance seen, metres (negative: penetration).
    pub min_distance: f64,
    /// The deadline stopped the check here: from `start` on, this pair (and
    /// any after it) was not checked.
    pub unfinished: bool,
}

impl Interval {
    /// The placeholder for a check the deadline cut short.
    pub fn unfinished(pair: Pair, from: f64, to: f64) -> Self {
        Interval { pair, start: from, end: to, outer: (from, to), min_distance: f64::INFINITY, unfinished: true }
    }
}

/// `frames` even sample times over `[first, last]`, both included (at least
/// two). The last is `last` exactly, not the sum of the steps.
pub fn sample_times(first: f64, last: f64, frames: usize) -> Vec<f64> {
    let n = frames.max(2);
    (0..n).map(|i| if i == n - 1 { last } else { first + (last - first) * i as f64 / (n - 1) as f64 }).collect()
}

/// The joints, in forward-kinematics order, whose frames `spline` moves
/// relative to the figure's placement: those with a DOF on their chain
/// that is not constant over it. A constant DOF's spline is its value bit
/// for bit (every coefficient but the first is zero: the keyframes'
/// differences are exactly zero), so every other joint's frame is the same
/// at every instant.
pub fn moving_joints(sk: &Skeleton, spline: &Spline) -> Vec<JointId> {
    let dof_moves: Vec<bool> =
        (0..sk.dof_count).map(|d| (0..spline.segments()).any(|seg| spline.max_speed(seg, d) != 0.0)).collect();
    let mut moves = vec![false; sk.joints.len()];
    for &j in &sk.fk_order {
        let joint = &sk.joints[j];
        moves[j] = joint.parent.is_some_and(|p| moves[p]) || joint.pose_span().any(|d| dof_moves[d]);
    }
    sk.fk_order.iter().copied().filter(|&j| moves[j]).collect()
}

/// Groups per-sample distances of one pair into colliding intervals:
/// `distances[s]` is the pair's distance at `samples[s]`; a sample collides
/// when its distance is below `clearance`.
pub fn group(pair: Pair, samples: &[f64], distances: &[f64], clearance: f64) -> Vec<Interval> {
    let mut out = Vec::new();
    let mut open: Option<Interval> = None;
    for (s, (&t, &d)) in samples.iter().zip(distances).enumerate() {
        let prev = if s > 0 { samples[s - 1] } else { t };
        let next = samples.get(s + 1).copied().unwrap_or(t);
        if d < clearance {
            match &mut open {
                Some(iv) => {
                    iv.end = t;
                    iv.outer.1 = next;
                    iv.min_distance = iv.min_distance.min(d);
                }
                None => {
                    open = Some(Interval {
                        pair,
                        start: t,
                        end: t,
                        outer: (prev, next),
                        min_distance: d,
                        unfinished: false,
                    })
                }
            }
        } else if let Some(iv) = open.take() {
            out.push(iv);
        }
    }
    out.extend(open);
    out
}

impl Planner<'_> {
    /// Distance of a pair after a cheap bounding-box rejection: a lower
    /// bound when that already clears `clearance`, else exact — with the
    /// penetration depth when `depth` (see [`pair_separation`] otherwise).
    pub(super) fn distance(&mut self, pair: &Pair, caps: &[Capsule], depth: bool) -> f64 {
        let lb = pair_distance_lower_bound(pair, caps, &self.scene.obstacles);
        if lb >= self.scene.options.clearance {
            return lb;
        }
        self.counters.queries += 1;
        if depth {
            pair_distance(pair, caps, &self.scene.obstacles)
        } else {
            pair_separation(pair, caps, &self.scene.obstacles)
        }
    }

    /// Every pair's colliding intervals at the samples of `spline`, in the
    /// order they close (runs still open at the end last, by pair); also
    /// records each sample's distances for verification. When the deadline
    /// passes, the intervals found so far and an unfinished marker.
    pub(super) fn detect(&mut self, spline: &Spline) -> Vec<Interval> {
        let sk = self.sk;
        let mut frames = Frames::new(sk);
        let mut caps = Vec::new();
        let mut pose = vec![0.0; sk.dof_count];
        let n = self.pairs.len();
        let mut done = self.samples.len();
        self.sampled.clear();
        // With the figure's placement still, the joints the spline does not
        // move keep their first sample's frames, and a pair of limbs that
        // neither moves (or a limb that does not, against an obstacle)
        // keeps its distance.
        self.moving = (!self.placement.is_moving()).then(|| moving_joints(sk, spline));
        let still_limb: Vec<bool> = match &self.moving {
            Some(moving) => sk.limbs.iter().map(|l| !moving.contains(&l.joint)).collect(),
            None => vec![false; sk.limbs.len()],
        };
        let still_pair: Vec<bool> = self
            .pairs
            .iter()
            .map(|p| {
                still_limb[p.limb]
                    && match p.other {
                        Other::Limb(b) => still_limb[b],
                        Other::Obstacle(_) => true,
                    }
            })
            .collect();
        for s in 0..self.samples.len() {
            if self.expired() {
                done = s;
                break;
            }
            spline.eval_into(self.samples[s], &mut pose);
            match self.moving.as_deref() {
                Some(moving) if s > 0 => {
                    forward_subtree(sk, &pose, &mut frames, moving);
                    for (l, limb) in sk.limbs.iter().enumerate() {
                        if !still_limb[l] {
                            caps[l] = Capsule::of(limb, &frames.joint[limb.joint]);
                        }
                    }
                }
                _ => {
                    forward_placed_into(sk, &pose, self.placement.at(self.samples[s]), &mut frames);
                    capsules_into(sk, &frames, &mut caps);
                }
            }
            self.sampled.push((frames.clone(), caps.clone()));
            for (i, &still) in still_pair.iter().enumerate() {
                let pair = self.pairs[i];
                self.sample_distances[s * n + i] =
                    if s > 0 && still { self.sample_distances[i] } else { self.distance(&pair, &caps, true) };
            }
        }
        let clearance = self.scene.options.clearance;
        let samples = &self.samples[..done];
        let last = samples.last().copied();
        let mut column = vec![0.0; done];
        let mut out = Vec::new();
        for i in 0..n {
            for (s, d) in column.iter_mut().enumerate() {
                *d = self.sample_distances[s * n + i];
            }
            out.extend(group(self.pairs[i], samples, &column, clearance));
        }
        // Closing order: by the clear sample that ends the run; runs that
        // reach the last sample after those that close there. Stable, so
        // pairs keep their order within a tie.
        out.sort_by(|a, b| a.outer.1.total_cmp(&b.outer.1).then((Some(a.end) == last).cmp(&(Some(b.end) == last))));
        if done < self.samples.len() {
            if let Some(&pair) = self.pairs.first() {
                out.push(Interval::unfinished(pair, self.samples[done], spline.span().1));
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::core::collision::{ObstacleId, Other};
    use crate::core::skeleton::LimbId;

    const PAIR: Pair = Pair { limb: LimbId(3), other: Other::Obstacle(ObstacleId(0)) };

    #[test]
    fn samples_are_even_and_end_exactly_at_the_last_keyframe() {
        let s = sample_times(0.1, 0.7, 4);
        assert_eq!(s.len(), 4);
        assert!((s[1] - 0.3).abs() < 1e-15 && (s[2] - 0.5).abs() < 1e-15);
        assert_eq!(s[3], 0.7);
        assert_eq!(sample_times(0.0, 1.0, 1), vec![0.0, 1.0], "at least the two ends");
    }

    #[test]
    fn consecutive_colliding_samples_form_one_interval_with_outer_bounds() {
        let t = [0.0, 0.25, 0.5, 0.75, 1.0];
        let d = [0.1, 0.004, -0.02, 0.001, 0.1];
        let iv = group(PAIR, &t, &d, 0.005);
        assert_eq!(iv.len(), 1);
        assert_eq!((iv[0].start, iv[0].end), (0.25, 0.75));
        assert_eq!(iv[0].outer, (0.0, 1.0), "widened to the clear neighbours");
        assert_eq!(iv[0].min_distance, -0.02);
    }

    #[test]
    fn separate_runs_are_separate_intervals_and_the_ends_stay_inside_the_span() {
        let t = [0.0, 0.25, 0.5, 0.75, 1.0];
        let d = [0.0, 0.1, 0.1, 0.0, 0.0];
        let iv = group(PAIR, &t, &d, 0.005);
        assert_eq!(iv.len(), 2);
        assert_eq!((iv[0].start, iv[0].end, iv[0].outer), (0.0, 0.0, (0.0, 0.25)));
        assert_eq!((iv[1].start, iv[1].end, iv[1].outer), (0.75, 1.0, (0.5, 1.0)));
    }

    #[test]
    fn the_joints_a_spline_leaves_still_keep_their_frames_bit_for_bit() {
        // The right arm moves, and the thorax's DOF bends between the
        // keyframes here too: the frames from the first instant with only
        // the moving joints recomputed are forward kinematics of the whole
        // figure, to the bit, at instants across the span.
        use crate::core::kinematics::forward;
        let mut scene = crate::core::testing::arm_scene([20.0, 20.0, 0.0, 30.0], [60.0, -20.0, 40.0, 60.0], &[]);
        let sk = std::sync::Arc::clone(&scene.skeleton);
        let thorax = sk.joint_index("thorax").unwrap();
        scene.keyframes[1].pose[sk.joints[thorax].first_dof] = 10.0;
        let poses: Vec<&[f64]> = scene.keyframes.iter().map(|k| k.pose.as_slice()).collect();
        let spline = Spline::interpolate(&[0.0, 1.0], &poses);
        let moving = moving_joints(&sk, &spline);
        let name = |j: JointId| sk.joints[j].name.as_str();
        assert!(moving.iter().any(|&j| name(j) == "r_elbow") && moving.iter().any(|&j| name(j) == "l_elbow"));
        assert!(!moving.iter().any(|&j| name(j) == "r_knee" || name(j) == "pelvis"), "{moving:?}");
        let mut frames = forward(&sk, &spline.eval(0.0));
        for k in 1..=16 {
            let q = spline.eval(k as f64 / 16.0);
            forward_subtree(&sk, &q, &mut frames, &moving);
            let full = forward(&sk, &q);
            assert_eq!(frames.joint, full.joint, "at {}", k as f64 / 16.0);
            assert_eq!(frames.dof_axis, full.dof_axis, "at {}", k as f64 / 16.0);
        }
    }

    #[test]
    fn exactly_at_clearance_is_clear() {
        assert!(group(PAIR, &[0.0, 1.0], &[0.005, 0.005], 0.005).is_empty());
    }
}
