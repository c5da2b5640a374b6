//! Step 9 (docs/contract.md §3): the answer is `collision_free` only if the
//! final spline is clear in continuous time, not just at the samples.
//!
//! Between two samples a pair is certified at once when its distances at
//! both ends, less how far its points can travel in between, leave room
//! (`2·d(t) ≥ d₀ + d₁ − V`); otherwise it is stepped by conservative
//! advancement: from a time where the pair is `d` apart it cannot come
//! within the threshold before its points have travelled `d − threshold`,
//! and per-piece speed bounds (joint speed bounds of the spline times lever
//! arms) say how long that takes. Stepping so never skips a contact.
//!
//! A (pair, interval) the chosen via point's path check already certified
//! on this animation is skipped (see `path::Certificate`
//! and docs/method.md §9).

use crate::core::collision::{Capsule, Other, Pair};
use crate::core::kinematics::{chain_frame, forward};
use crate::core::plan::detect::Interval;
use crate::core::plan::Planner;
use crate::core::skeleton::{JointId, LimbId, Skeleton};
use crate::core::spline::Spline;
use nalgebra::Isometry3;

/// Continuous verification certifies every checked pair stays at least this
/// fraction of `clearance` apart at every time: all of it. A user who asks
/// for 5 mm means 5 mm throughout, not at the samples only. (Candidates'
/// paths are checked with a margin above clearance, see
/// `path::PATH_MARGIN_FRACTION`, so that a via point's
/// path can be certified in finite steps.)
pub const VERIFY_CLEARANCE_FRACTION: f64 = 1.0;

/// Steps of continuous verification per pair before giving up (a
/// certificate that needs more counts as a violation: conservative).
pub const VERIFY_MAX_STEPS: usize = 20_000;

/// Continuous verification uses exact distances only when the bounding-box
/// bound is within this many metres of the threshold; farther pairs step on
/// the cheap bound (a centimetre: a few steps of a fast arm).
const VERIFY_EXACT_BAND: f64 = 0.01;

/// Steps of the scan for the end of a contact found between samples.
const VIOLATION_SCAN_STEPS: usize = 32;

/// Verification looks at the clock every this many steps of one pair.
const DEADLINE_CHECK_STEPS: usize = 1024;

/// Pieces per spline segment for the speed bounds of verification: finer
/// pieces give tighter bounds where the motion is slow, hence longer steps.
pub const SPEED_PIECES: usize = 8;

/// A travel budget below this (metres: a micrometre) means the pair sits on
/// the threshold: counted as a violation rather than crept past.
pub const MIN_VERIFY_TRAVEL: f64 = 1e-6;

/// Per limb and DOF: a bound on the distance from the DOF's joint to any
/// point of the limb (the offsets below it on the chain plus the limb's own
/// reach), 0 when the DOF does not move the limb.
pub fn lever_arms(sk: &Skeleton, chains: &[Vec<JointId>]) -> Vec<Vec<f64>> {
    sk.limbs
        .iter()
        .zip(chains)
        .map(|(l, chain)| {
            let reach = l.start.coords.norm().max(l.end.coords.norm()) + l.radius;
            let mut per_dof = vec![0.0; sk.dof_count];
            for (k, &j) in chain.iter().enumerate() {
                let below: f64 = chain[k + 1..].iter().map(|&c| sk.joints[c].offset.norm()).sum();
                let joint = &sk.joints[j];
                for d in 0..joint.dofs.len() {
                    per_dof[joint.dof(d)] = below + reach;
                }
            }
            per_dof
        })
        .collect()
}

/// Per limb: a bound on the distance from the figure's placement origin
/// (the root joint's parent frame) to any point of the limb, whatever the
/// pose: every offset down its chain plus the limb's own reach. A turning
/// root moves the limb's points at most this far per radian.
pub fn root_lever_arms(sk: &Skeleton, chains: &[Vec<JointId>]) -> Vec<f64> {
    sk.limbs
        .iter()
        .zip(chains)
        .map(|(l, chain)| {
            let offsets: f64 = chain.iter().map(|&j| sk.joints[j].offset.norm()).sum();
            offsets + l.start.coords.norm().max(l.end.coords.norm()) + l.radius
        })
        .collect()
}

/// Whether a pair `d₀` and `d₁` apart at two samples, whose points travel
/// at most `travel` between them, stays at least `threshold` apart in
/// between: the distance is 1-Lipschitz in the points' motion, so
/// `d(t) ≥ max(d₀ − a, d₁ − b)` with `a + b ≤ travel`, hence
/// `2·d(t) ≥ d₀ + d₁ − travel`.
pub fn certified_between(d0: f64, d1: f64, travel: f64, threshold: f64) -> bool {
    d0 + d1 - travel >= 2.0 * threshold
}

/// Per-piece speed bounds on equal pieces of each spline segment.
#[derive(Debug, Clone)]
pub struct SpeedBounds {
    /// The spline's knot times.
    pub times: Vec<f64>,
    /// `[segment · SPEED_PIECES + piece][limb]`, m/s, relative to the
    /// figure's placement: what the joints move. Two limbs of the body move
    /// relative to each other by this alone, however the root moves.
    pub bounds: Vec<Vec<f64>>,
    /// The same relative to the world, when the placement moves (the
    /// root's own speed added); `None` when it stands still, and `bounds`
    /// is the world speed too.
    pub world: Option<Vec<Vec<f64>>>,
}

impl SpeedBounds {
    /// The piece containing `t` (the last piece for `t` at or past the end).
    pub fn piece_at(&self, t: f64) -> usize {
        let seg = match self.times.binary_search_by(|x| x.total_cmp(&t)) {
            Ok(k) => k.min(self.times.len() - 2),
            Err(k) => k.saturating_sub(1).min(self.times.len() - 2),
        };
        let h = self.times[seg + 1] - self.times[seg];
        let k = (((t - self.times[seg]) / h) * SPEED_PIECES as f64).floor() as usize;
        seg * SPEED_PIECES + k.min(SPEED_PIECES - 1)
    }

    /// Bound on how far any point of `limb` (plus `other`, for a limb pair)
    /// travels between `ta` and `tb`, metres.
    pub fn travel(&self, limb: LimbId, other: Option<LimbId>, ta: f64, tb: f64) -> f64 {
        let mut total = 0.0;
        let mut t = ta;
        let mut piece = self.piece_at(ta);
        while t < tb && piece < self.bounds.len() {
            let end = self.piece_end(piece).min(tb);
            let v = self.pair_speed(piece, limb, other);
            total += v * (end - t);
            t = end;
            piece += 1;
        }
        total
    }

    /// Bound on the speed (m/s) at which `limb` and `other` (a body limb)
    /// approach each other on `piece`, or, without `other`, at which `limb`
    /// moves in the world (towards any obstacle).
    pub fn pair_speed(&self, piece: usize, limb: LimbId, other: Option<LimbId>) -> f64 {
        match other {
            Some(b) => self.bounds[piece][limb] + self.bounds[piece][b],
            None => self.world.as_ref().map_or(self.bounds[piece][limb], |w| w[piece][limb]),
        }
    }

    /// End time of a piece.
    pub fn piece_end(&self, piece: usize) -> f64 {
        let (seg, k) = (piece / SPEED_PIECES, piece % SPEED_PIECES);
        if k + 1 == SPEED_PIECES {
            return self.times[seg + 1];
        }
        let h = self.times[seg + 1] - self.times[seg];
        self.times[seg] + h * (k + 1) as f64 / SPEED_PIECES as f64
    }
}

/// What conservative advancement over a span found.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Advance {
    /// Certified: never within the threshold.
    Clear,
    /// Within the threshold (or on it) at `t`, `d` apart.
    Violation { t: f64, d: f64 },
    /// The step cap was reached at `t`: not certified.
    Refused { t: f64 },
    /// The deadline passed at `t`.
    Unfinished { t: f64 },
}

/// Conservative advancement over `[t0, t1]`: `distance(t)` gives a lower
/// bound of the pair's distance (`None` when the deadline passed), `speed`
/// the pair's speed bound on a piece of `bounds`. A violation for which
/// `skip(t)` is true (already given up on) is stepped past by `skip_step`
/// seconds' travel and the walk goes on.
pub fn advance(
    bounds: &SpeedBounds,
    speed: &dyn Fn(usize) -> f64,
    (t0, t1): (f64, f64),
    threshold: f64,
    distance: &mut dyn FnMut(usize, f64) -> Option<f64>,
    skip: &mut dyn FnMut(f64, f64) -> bool,
    skip_step: f64,
) -> Advance {
    let mut t = t0;
    for step in 0..VERIFY_MAX_STEPS {
        let Some(d) = distance(step, t) else {
            return Advance::Unfinished { t };
        };
        let mut budget = d - threshold;
        let mut piece = bounds.piece_at(t);
        if d < threshold || budget < MIN_VERIFY_TRAVEL {
            if !skip(t, d) {
                return Advance::Violation { t, d };
            }
            // Already given up on here: look further along.
            budget = speed(piece) * skip_step;
        }
        // Spend the travel budget piece by piece.
        loop {
            let v = speed(piece);
            let end = bounds.piece_end(piece);
            if v > 0.0 && t + budget / v < end {
                t += budget / v;
                break;
            }
            budget -= v * (end - t);
            t = end;
            if t >= t1 || piece + 1 >= bounds.bounds.len() {
                break;
            }
            piece += 1;
        }
        if t >= t1 {
            return Advance::Clear;
        }
    }
    Advance::Refused { t }
}

/// Forward-kinematics shortcuts for verification: capsules of limbs that
/// never move, and for the others the frame below their unmoving ancestors.
struct ChainCache {
    fixed: Vec<Option<Capsule>>,
    /// Per limb: chain position to start at, and the frame there relative
    /// to the figure's placement.
    prefixes: Vec<(usize, Isometry3<f64>)>,
}

impl Planner<'_> {
    /// The first between-samples violation not already given up on.
    pub(super) fn verify(&mut self, spline: &Spline) -> Option<Interval> {
        self.verify_pairs(spline, true)
    }

    /// The first violation of any pair, given up on or not (for reporting).
    pub(super) fn verify_all(&mut self, spline: &Spline) -> Option<Interval> {
        self.verify_pairs(spline, false)
    }

    fn verify_pairs(&mut self, spline: &Spline, skip_marked: bool) -> Option<Interval> {
        let speeds = self.limb_speed_bounds(spline);
        // Limbs that never move (no DOF of theirs changes) keep one capsule;
        // the others start their forward kinematics below the unmoving
        // joints at the top of their chain.
        let t0 = spline.span().0;
        let start_pose = spline.eval(t0);
        let fixed: Vec<Option<Capsule>> = self
            .sk
            .limb_ids()
            .map(|l| {
                let world = speeds.world.as_ref().unwrap_or(&speeds.bounds);
                world.iter().all(|piece| piece[l] == 0.0).then(|| self.limb_capsule(&start_pose, t0, l))
            })
            .collect();
        let moving: Vec<bool> =
            (0..self.sk.dof_count).map(|d| (0..spline.segments()).any(|seg| spline.max_speed(seg, d) > 0.0)).collect();
        // Relative to the figure: placed in the world at each instant.
        let frames = forward(self.sk, &start_pose);
        let prefixes: Vec<(usize, Isometry3<f64>)> = self
            .chains
            .iter()
            .map(|chain| {
                let still = chain.iter().take_while(|&&j| {
                    let joint = &self.sk.joints[j];
                    joint.pose_span().all(|d| !moving[d])
                });
                match still.last() {
                    Some(&j) => (chain.iter().position(|&c| c == j).map_or(0, |k| k + 1), frames.joint[j]),
                    None => (0, Isometry3::identity()),
                }
            })
            .collect();
        let cache = ChainCache { fixed, prefixes };
        let mut found: Option<Interval> = None;
        for i in 0..self.pairs.len() {
            if self.expired() {
                let (t0, t1) = spline.span();
                return Some(Interval::unfinished(self.pairs[i], t0, t1));
            }
            if let Some(iv) = self.verify_pair(spline, &speeds, &cache, i, skip_marked) {
                if found.as_ref().is_none_or(|f| iv.start < f.start) {
                    found = Some(iv);
                }
            }
        }
        found
    }

    /// Upper bounds of each limb's point speeds (m/s) on each of
    /// [`SPEED_PIECES`] equal pieces of every spline segment: Σ over the
    /// DOFs that move it of |q̇|max × lever arm; in the world, when the
    /// placement moves, plus its own motion there (its linear speed, and its
    /// angular speed × the limb's reach from the placement origin). A world
    /// point is `R(t) y(t) + p(t)` with `y` in the figure frame, so
    /// `|ẋ| ≤ |ṗ| + |ω|·|y| + |ẏ|`.
    fn limb_speed_bounds(&self, spline: &Spline) -> SpeedBounds {
        let times = spline.times();
        let moving = self.placement.is_moving();
        let mut bounds = Vec::with_capacity(spline.segments() * SPEED_PIECES);
        let mut world = Vec::with_capacity(if moving { bounds.capacity() } else { 0 });
        let mut dof_speed = vec![0.0; self.sk.dof_count];
        for seg in 0..spline.segments() {
            let h = (times[seg + 1] - times[seg]) / SPEED_PIECES as f64;
            for k in 0..SPEED_PIECES {
                for (d, v) in dof_speed.iter_mut().enumerate() {
                    *v = spline.max_speed_between(seg, d, k as f64 * h, (k + 1) as f64 * h).to_radians();
                }
                let joints: Vec<f64> =
                    self.levers.iter().map(|lev| lev.iter().zip(&dof_speed).map(|(l, v)| l * v).sum()).collect();
                if moving {
                    let ta = times[seg] + k as f64 * h;
                    let (lin, ang) = self.placement.speeds(ta, ta + h);
                    world.push(joints.iter().zip(&self.root_levers).map(|(v, r)| v + lin + ang * r).collect());
                }
                bounds.push(joints);
            }
        }
        SpeedBounds { times: times.to_vec(), bounds, world: moving.then_some(world) }
    }

    /// Certifies one pair between every two consecutive samples, at once
    /// where [`certified_between`] allows, else by [`advance`].
    fn verify_pair(
        &mut self,
        spline: &Spline,
        speeds: &SpeedBounds,
        cache: &ChainCache,
        index: usize,
        skip_marked: bool,
    ) -> Option<Interval> {
        let threshold = VERIFY_CLEARANCE_FRACTION * self.scene.options.clearance;
        let pair = self.pairs[index];
        let n = self.pairs.len();
        let other = match pair.other {
            Other::Limb(b) => Some(b),
            Other::Obstacle(_) => None,
        };
        for s in 0..self.samples.len() - 1 {
            if self.certified[index][s] {
                continue;
            }
            let (ta, tb) = (self.samples[s], self.samples[s + 1]);
            let (da, db) = (self.sample_distances[s * n + index], self.sample_distances[(s + 1) * n + index]);
            if certified_between(da, db, speeds.travel(pair.limb, other, ta, tb), threshold) {
                continue;
            }
            if let Some(iv) = self.advance_pair(spline, speeds, cache, pair, (ta, tb), skip_marked) {
                return Some(iv);
            }
        }
        None
    }

    /// [`advance`] for one pair of the plan over `span`.
    fn advance_pair(
        &mut self,
        spline: &Spline,
        speeds: &SpeedBounds,
        cache: &ChainCache,
        pair: Pair,
        span: (f64, f64),
        skip_marked: bool,
    ) -> Option<Interval> {
        let threshold = VERIFY_CLEARANCE_FRACTION * self.scene.options.clearance;
        let other_limb = match pair.other {
            Other::Limb(b) => Some(b),
            Other::Obstacle(_) => None,
        };
        let speed = |piece: usize| speeds.pair_speed(piece, pair.limb, other_limb);
        let dt_sample = self.span / (self.samples.len().max(2) - 1) as f64;
        let mut pose = vec![0.0; self.sk.dof_count];
        let found = {
            let this = &*self;
            let mut queries = 0u64;
            let mut distance = |step: usize, t: f64| {
                if step % DEADLINE_CHECK_STEPS == DEADLINE_CHECK_STEPS - 1 && this.expired() {
                    return None;
                }
                spline.eval_into(t, &mut pose);
                let capsule = |l: LimbId| {
                    cache.fixed[l].unwrap_or_else(|| {
                        let (from, rel) = cache.prefixes[l];
                        this.limb_capsule_from(&pose, l, from, this.placement.place(t, &rel))
                    })
                };
                let a = capsule(pair.limb);
                let (lb, exact): (f64, &dyn Fn() -> f64) = match pair.other {
                    Other::Obstacle(o) => {
                        let obs = &this.scene.obstacles[o];
                        (obs.distance_lower_bound(&a), &move || obs.separation(&a))
                    }
                    Other::Limb(b) => {
                        let bc = capsule(b);
                        (a.distance_lower_bound(&bc), &move || a.distance(&bc))
                    }
                };
                Some(if lb > threshold + VERIFY_EXACT_BAND {
                    lb
                } else {
                    queries += 1;
                    exact()
                })
            };
            let mut skip = |t: f64, d: f64| {
                let iv = violation(pair, t, d, dt_sample);
                skip_marked && this.is_marked(&iv)
            };
            let r = advance(speeds, &speed, span, threshold, &mut distance, &mut skip, dt_sample);
            (r, queries)
        };
        self.counters.queries += found.1;
        match found.0 {
            Advance::Clear => None,
            Advance::Violation { t, d } => {
                Some(self.extend_violation(spline, violation(pair, t, d, dt_sample), span.1, threshold))
            }
            // A certificate that needs this many steps is not given: report it.
            Advance::Refused { t } => Some(violation(pair, t, threshold, dt_sample)),
            Advance::Unfinished { t } => Some(Interval::unfinished(pair, t, span.1)),
        }
    }

    /// A violation found between samples starts at `iv.start`; walk forward
    /// in [`VIOLATION_SCAN_STEPS`] even steps up to `until` to find where
    /// it ends, so that the correction aims at the contact's centre (paper
    /// section 4.2) rather than at its first instant.
    fn extend_violation(&mut self, spline: &Spline, mut iv: Interval, until: f64, threshold: f64) -> Interval {
        let step = (until - iv.start) / VIOLATION_SCAN_STEPS as f64;
        let mut pose = vec![0.0; self.sk.dof_count];
        for k in 1..=VIOLATION_SCAN_STEPS {
            let t = iv.start + step * k as f64;
            spline.eval_into(t, &mut pose);
            let a = self.limb_capsule(&pose, t, iv.pair.limb);
            self.counters.queries += 1;
            let d = match iv.pair.other {
                Other::Obstacle(o) => self.scene.obstacles[o].separation(&a),
                Other::Limb(b) => a.distance(&self.limb_capsule(&pose, t, b)),
            };
            if d >= threshold {
                break;
            }
            iv.end = t;
            iv.min_distance = iv.min_distance.min(d);
        }
        iv.outer.1 = iv.outer.1.max(iv.end);
        iv
    }

    /// World capsule of one limb at `pose` and time `t` (for the figure's
    /// placement then), computing only its joint chain.
    pub(super) fn limb_capsule(&self, pose: &[f64], t: f64, limb: LimbId) -> Capsule {
        self.limb_capsule_from(pose, limb, 0, self.placement.place(t, &Isometry3::identity()))
    }

    /// As [`Planner::limb_capsule`], starting at chain position `from` with
    /// `iso` the world frame reached there (a cached, unmoving prefix, placed).
    fn limb_capsule_from(&self, pose: &[f64], limb: LimbId, from: usize, iso: Isometry3<f64>) -> Capsule {
        let l = &self.sk.limbs[limb];
        let iso = chain_frame(self.sk, pose, &self.chains[limb][from..], iso);
        Capsule::of(l, &iso)
    }
}

/// A violation instant as an interval of one sample's width around it.
fn violation(pair: Pair, t: f64, d: f64, dt_sample: f64) -> Interval {
    Interval { pair, start: t, end: t, outer: (t - dt_sample, t + dt_sample), min_distance: d, unfinished: false }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// One segment [0, 1] with every piece's bound `v` for limb 0.
    fn uniform(v: f64) -> SpeedBounds {
        SpeedBounds { times: vec![0.0, 1.0], bounds: vec![vec![v]; SPEED_PIECES], world: None }
    }

    fn run(b: &SpeedBounds, d: impl Fn(f64) -> f64, threshold: f64) -> (Advance, usize) {
        let mut calls = 0;
        let r = advance(
            b,
            &|p| b.bounds[p][0],
            (0.0, 1.0),
            threshold,
            &mut |_, t| {
                calls += 1;
                Some(d(t))
            },
            &mut |_, _| false,
            0.05,
        );
        (r, calls)
    }

    #[test]
    fn world_speed_bounds_hold_for_a_walking_turning_figure() {
        // Each limb's speed in the world, by finite differences of its
        // capsule's ends along the spline and the placement, against the
        // bound of its piece; and two limbs' relative speed against theirs.
        for seed in [3, 777] {
            let scene = crate::core::testing::walking_scene(seed);
            let planner = Planner::new(&scene);
            let poses: Vec<&[f64]> = scene.keyframes.iter().map(|k| k.pose.as_slice()).collect();
            let spline = Spline::interpolate(&[0.0, 1.0], &poses);
            let speeds = planner.limb_speed_bounds(&spline);
            assert!(speeds.world.is_some(), "the placement moves");
            let steps = 2000;
            let dt = 1.0 / steps as f64;
            let limbs = scene.skeleton.limbs.len();
            let (mut prev, mut q) = (Vec::new(), vec![0.0; scene.skeleton.dof_count]);
            for k in 0..=steps {
                let t = k as f64 * dt;
                spline.eval_into(t, &mut q);
                let caps: Vec<Capsule> = scene.skeleton.limb_ids().map(|l| planner.limb_capsule(&q, t, l)).collect();
                if k > 0 {
                    let piece = speeds.piece_at(t - 0.5 * dt);
                    for l in scene.skeleton.limb_ids() {
                        let (a, b): (&Capsule, &Capsule) = (&prev[l], &caps[l]);
                        let v = (b.a - a.a).norm().max((b.b - a.b).norm()) / dt;
                        assert!(v <= speeds.pair_speed(piece, l, None) * (1.0 + 1e-6) + 1e-9, "limb {l:?} at {t}");
                    }
                    // Two limbs' ends approach each other no faster than
                    // their joint speeds allow: the root turns and carries
                    // both, which changes no distance between them.
                    let (x, y) = (LimbId(3), LimbId(limbs - 1));
                    let gap = |c: &[Capsule]| (c[x].a - c[y].a).norm();
                    let v = (gap(&caps) - gap(&prev)).abs() / dt;
                    assert!(v <= speeds.pair_speed(piece, x, Some(y)) * (1.0 + 1e-6) + 1e-9, "pair at {t}");
                }
                prev = caps;
            }
        }
    }

    #[test]
    fn the_sample_certificate_is_the_lipschitz_bound() {
        // 0.5 and 0.5 apart, travel 0.5: in between at least 0.25.
        assert!(certified_between(0.5, 0.5, 0.5, 0.25));
        assert!(!certified_between(0.5, 0.5, 0.5, 0.25 + 1e-9));
        assert!(!certified_between(0.3, 0.01, 0.29, 0.05), "an end below the threshold");
    }

    #[test]
    fn travel_sums_piece_bounds_over_the_span() {
        let mut b = uniform(1.0);
        b.bounds[SPEED_PIECES - 1][0] = 3.0; // the last eighth is faster
        assert!((b.travel(LimbId(0), None, 0.0, 0.5) - 0.5).abs() < 1e-12);
        let last = 1.0 / SPEED_PIECES as f64;
        assert!((b.travel(LimbId(0), None, 0.0, 1.0) - (1.0 - last + 3.0 * last)).abs() < 1e-12);
        assert_eq!(b.piece_at(1.0), SPEED_PIECES - 1);
        assert_eq!(b.piece_at(0.0), 0);
    }

    #[test]
    fn a_tight_speed_bound_certifies_a_pair_that_stays_clear() {
        // Approaching at exactly the bound, 0.5 → 0.1 over the span, threshold 0.05.
        let (r, calls) = run(&uniform(0.4), |t| 0.5 - 0.4 * t, 0.05);
        assert_eq!(r, Advance::Clear);
        assert!(calls <= 2, "a tight bound steps in one go: {calls}");
    }

    #[test]
    fn a_pair_that_reaches_the_threshold_is_refused_where_it_does() {
        // 0.5 − 0.5 t reaches the threshold 0.05 at t = 0.9.
        let (r, _) = run(&uniform(0.5), |t| 0.5 - 0.5 * t, 0.05);
        match r {
            Advance::Violation { t, d } => {
                assert!((t - 0.9).abs() < 1e-5, "at {t}");
                assert!(d - 0.05 < MIN_VERIFY_TRAVEL);
            }
            other => panic!("expected a violation, got {other:?}"),
        }
    }

    #[test]
    fn a_loose_bound_still_never_steps_over_a_dip() {
        // The true motion dips to 0.02 at t = 0.5 and recovers; the bound
        // (1 m/s) exceeds the true speed (|d'| ≤ 0.9): the dip is found.
        let d = |t: f64| 0.02 + 0.9 * (t - 0.5) * (t - 0.5);
        let (r, _) = run(&uniform(1.0), d, 0.05);
        assert!(matches!(r, Advance::Violation { t, .. } if t < 0.5), "{r:?}");
    }

    #[test]
    fn a_step_cap_refuses_rather_than_certifies() {
        // Distance pinned just above the threshold: each step creeps a
        // micrometre over a metre-per-second bound and never gets through.
        let (r, calls) = run(&uniform(1.0), |_| 0.05 + 2.0 * MIN_VERIFY_TRAVEL, 0.05);
        assert!(matches!(r, Advance::Refused { .. }), "{r:?}");
        assert_eq!(calls, VERIFY_MAX_STEPS);
    }
}
