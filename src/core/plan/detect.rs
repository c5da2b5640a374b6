//! Steps 1–2 (paper section 4.1; docs/contract.md §3): sample the
//! interpolated animation and find where each checked pair comes closer
//! than `clearance`, grouped into intervals of consecutive colliding samples.

use crate::core::collision::{capsules_into, pair_distance, pair_distance_lower_bound, pair_separation, Capsule, Pair};
use crate::core::kinematics::{forward_placed_into, Frames};
use crate::core::plan::Planner;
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
        let mut frames = Frames::new(self.sk);
        let mut caps = Vec::new();
        let mut pose = vec![0.0; self.sk.dof_count];
        let n = self.pairs.len();
        let mut done = self.samples.len();
        self.sampled.clear();
        for s in 0..self.samples.len() {
            if self.expired() {
                done = s;
                break;
            }
            spline.eval_into(self.samples[s], &mut pose);
            forward_placed_into(self.sk, &pose, self.placement.at(self.samples[s]), &mut frames);
            capsules_into(self.sk, &frames, &mut caps);
            self.sampled.push((frames.clone(), caps.clone()));
            for i in 0..n {
                let pair = self.pairs[i];
                self.sample_distances[s * n + i] = self.distance(&pair, &caps, true);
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
    use crate::core::collision::Other;

    const PAIR: Pair = Pair { limb: 3, other: Other::Obstacle(0) };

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
    fn exactly_at_clearance_is_clear() {
        assert!(group(PAIR, &[0.0, 1.0], &[0.005, 0.005], 0.005).is_empty());
    }
}
