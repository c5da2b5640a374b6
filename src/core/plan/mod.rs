//! The collision-avoidance loop (paper section 4.1; docs/contract.md §3).
//!
//! Interpolate, detect, pick the dominant collision, correct it at the
//! centre of its interval with the most stable candidate posture, insert
//! that posture as a keyframe, and repeat; finally verify the result in
//! continuous time. The paper's `CheckAndCorrect` recursion becomes a loop
//! over the whole animation: after each insertion the spline is rebuilt and
//! every interval checked again, which corrects both halves the recursion
//! would visit and also any collision the new keyframe causes elsewhere.
//!
//! One stage per file, in pipeline order. The stages are private to the
//! loop; what the contract reads of them is re-exported here: the records
//! a plan returns, a candidate's verdicts, the bake's frame grid and the
//! verification's clearance fraction.
//! - `apart` — the self-collision pairs out of the arms' reach, left out;
//! - `detect` — steps 1–2: samples, colliding intervals;
//! - `dominant` — step 3: the collision to correct first;
//! - `task` — step 4: which extremity to keep clear;
//! - `correct` — steps 4–7 for one collision, in order;
//! - `candidates` — step 5: the postures weighed, with their mobility (step 6);
//! - `path` — whether a posture's insertion clears the path;
//! - `select` — step 7: which posture becomes the via point;
//! - this file — step 8: insertion and the loop's limits;
//! - `verify` — step 9: continuous-time certificate;
//! - `warnings` — limit overshoots for the animator;
//! - `outcome` — the records the plan returns (re-exported here);
//! - `bake` — the answer's frames sampled from the planned keyframes.

mod apart;
mod bake;
mod candidates;
mod correct;
mod detect;
mod dominant;
mod outcome;
mod path;
mod select;
mod task;
mod verify;
mod warnings;

use crate::core::collision::{capsules_into, pairs, Capsule, Pair};
use crate::core::kinematics::{chain, forward_placed_into, Frames};
use crate::core::placement::Placement;
use crate::core::scene::{Keyframe, Scene};
use crate::core::skeleton::{ArmId, JointId, Skeleton};
use crate::core::spline::Spline;
pub use bake::{grid_len, grid_times, rate_refusal};
use candidates::Counters;
pub use candidates::{Candidate, PathState, Status};
use detect::Interval;
pub use outcome::{Bake, BakedFrame, Correction, Outcome, PlannedKey, Reason, Stats, Unresolved, Verdict};
use path::Certificate;
use std::time::Instant;
pub use verify::VERIFY_CLEARANCE_FRACTION;
pub use warnings::{Interpolation, Warning, WarningKind};

/// Two keyframes closer than this fraction of the animation's span are the
/// same instant for insertion: a correction there replaces, not adds. A
/// thousandth of the span is below one frame at any `frames` the limits
/// allow, so two keys this close could not be told apart when played.
pub const SAME_TIME_FRACTION: f64 = 1e-3;

/// Loop iterations are capped at this multiple of `max_keyframes_inserted`:
/// replacing an inserted keyframe (a second arm corrected at the same TCol)
/// or giving up on a contact does not count as an insertion, so the cap
/// keeps those bounded too. Each insertion can need at most one attempt per
/// arm plus one give-up: three.
const ITERATION_FACTOR: usize = 3;

/// Iterations allowed on top of [`ITERATION_FACTOR`]·max: with
/// `max_keyframes_inserted = 0` the loop must still be able to give up on
/// the contacts it finds (marking each) and reach the final report; four
/// covers two arms × (not correctable, no valid candidate).
const ITERATION_SLACK: usize = 4;

/// Plans a collision-free animation for `scene` (docs/contract.md §3).
///
/// Deterministic: the same scene gives the same outcome, except where the
/// deadline in `scene.options` cuts the work short.
pub fn plan(scene: &Scene) -> Outcome {
    Planner::new(scene).run()
}

/// A collision given up on: the pair, the span of time it covers (grown
/// as later detections of the same contact overlap it) and why.
#[derive(Debug, Clone, Copy)]
struct Marker {
    pair: Pair,
    span: (f64, f64),
    reason: Reason,
}

/// What one look at the animation found.
enum Look {
    /// Contacts to correct (not given up on), at least one.
    Contacts(Vec<Interval>),
    /// None left to correct; `clean` when none was given up on either, so
    /// the animation is clear.
    Clear {
        /// Nothing given up on.
        clean: bool,
    },
    /// The deadline passed while looking.
    Deadline,
}

/// The state one plan shares across its stages.
pub(crate) struct Planner<'a> {
    scene: &'a Scene,
    sk: &'a Skeleton,
    /// The figure's placement in the world over time.
    placement: &'a Placement,
    /// Every checked pair (each arm limb against each obstacle, and the
    /// self-collision pairs when on), in a fixed order.
    pairs: Vec<Pair>,
    /// Joint chain root → carrier for each limb, for cheap single-limb FK.
    chains: Vec<Vec<JointId>>,
    /// Per limb and DOF: bound on the distance from the DOF's joint to any
    /// point of the limb (0 when the DOF does not move the limb).
    levers: Vec<Vec<f64>>,
    /// Per limb: bound on the distance from the placement origin to any
    /// point of the limb (how far a turning root swings it per radian).
    root_levers: Vec<f64>,
    counters: Counters,
    markers: Vec<Marker>,
    /// Detection times: `frames` even samples, first and last keyframe included.
    samples: Vec<f64>,
    /// Last keyframe time minus first, seconds.
    span: f64,
    /// Lower bounds of each pair's distance at each sample of the last
    /// detection, `[sample · pairs + pair]`: verification starts from them.
    sample_distances: Vec<f64>,
    /// The figure at each sample of the last detection (frames and
    /// capsules), for the path checks that would place it there again.
    sampled: Vec<(Frames, Vec<Capsule>)>,
    /// The joints the last detection's spline moves (forward-kinematics
    /// order), when the placement stands still; `None` when it moves.
    moving: Option<Vec<JointId>>,
    /// `[pair][sample interval]`: whether the path check of the last
    /// correction that moved the pair certified it clear over that interval
    /// of the current animation (verification skips those).
    certified: Vec<Vec<bool>>,
}

impl<'a> Planner<'a> {
    fn new(scene: &'a Scene) -> Self {
        let sk = &*scene.skeleton;
        let chains: Vec<Vec<JointId>> = sk.limbs.iter().map(|l| chain(sk, l.joint)).collect();
        let all = pairs(sk, scene.obstacles.len(), scene.options.self_collision);
        let pairs = apart::within_reach(sk, &chains, &scene.keyframes, all, scene.options.clearance);
        let levers = verify::lever_arms(sk, &chains);
        let root_levers = verify::root_lever_arms(sk, &chains);
        let first = scene.keyframes[0].time;
        let last = scene.keyframes[scene.keyframes.len() - 1].time;
        let samples = detect::sample_times(first, last, scene.options.frames);
        let sample_distances = vec![0.0; samples.len() * pairs.len()];
        let certified = vec![vec![false; samples.len() - 1]; pairs.len()];
        Self {
            scene,
            sk,
            placement: &scene.placement,
            pairs,
            chains,
            levers,
            root_levers,
            counters: Counters::default(),
            markers: Vec::new(),
            samples,
            span: last - first,
            sample_distances,
            sampled: Vec::new(),
            moving: None,
            certified,
        }
    }

    fn expired(&self) -> bool {
        self.scene.options.deadline.is_some_and(|d| Instant::now() >= d)
    }

    fn run(mut self) -> Outcome {
        let opts = &self.scene.options;
        let mut keys = self.input_keys();
        self.mark_colliding_keyframes(&self.scene.keyframes);

        let mut corrections: Vec<Correction> = Vec::new();
        let mut inserted = 0usize;
        let mut stop: Option<Reason> = None;
        let mut iterations = 0u64;
        let mut clean = false;
        let cap = ITERATION_FACTOR * opts.max_keyframes_inserted + ITERATION_SLACK;
        loop {
            let spline = build_spline(&keys);
            if self.expired() {
                stop = Some(Reason::Deadline);
                break;
            }
            let intervals = match self.look(&spline) {
                Look::Contacts(intervals) => intervals,
                Look::Clear { clean: c } => {
                    clean = c;
                    break;
                }
                Look::Deadline => {
                    stop = Some(Reason::Deadline);
                    break;
                }
            };
            if iterations as usize >= cap {
                stop = Some(Reason::LimitReached);
                break;
            }
            iterations += 1;
            let dominant = dominant::select_dominant(self.sk, &self.scene.obstacles, intervals);
            let same = SAME_TIME_FRACTION * self.span;
            let t_col = 0.5 * (dominant.start + dominant.end);
            let t_col = match opts.output_rate_hz {
                Some(rate) => on_frame_grid(t_col, rate, &keys, same),
                None => t_col,
            };
            let existing = keys.iter().position(|k| (k.time - t_col).abs() <= same);
            if let Some(k) = existing {
                if keys[k].given.is_some() {
                    self.mark(dominant.pair, dominant.outer, Reason::NotCorrectable);
                    continue;
                }
            } else if inserted >= opts.max_keyframes_inserted {
                stop = Some(Reason::LimitReached);
                break;
            }
            let t_col = existing.map_or(t_col, |k| keys[k].time);
            let Some(correct::Corrected { correction, pose, certificate }) = self.correct(&spline, &dominant, t_col)
            else {
                if self.expired() {
                    stop = Some(Reason::Deadline);
                    break;
                }
                self.mark(dominant.pair, dominant.outer, Reason::NoValidCandidate);
                continue;
            };
            self.take_certificate(correction.arm, certificate.as_ref());
            if self.insert(&mut keys, existing, t_col, pose, correction.arm, corrections.len()) {
                inserted += 1;
            }
            corrections.push(correction);
        }
        self.report(keys, corrections, clean, stop, iterations)
    }

    /// The input keyframes as the plan's first keyframes.
    fn input_keys(&self) -> Vec<PlannedKey> {
        self.scene
            .keyframes
            .iter()
            .map(|k| PlannedKey { time: k.time, pose: k.pose.clone(), correction: None, given: Some(k.given.clone()) })
            .collect()
    }

    /// Steps 1–2 and 9 on `spline`: the contacts not given up on at the
    /// samples, else the first one verification finds between them.
    fn look(&mut self, spline: &Spline) -> Look {
        let mut intervals = self.detect(spline);
        if intervals.iter().any(|iv| iv.unfinished) {
            return Look::Deadline;
        }
        // A contact given up on stays given up on as it grows or shifts.
        for iv in &intervals {
            if let Some(m) = self.markers.iter_mut().find(|m| m.pair == iv.pair && overlaps(m.span, iv.outer)) {
                m.span = (m.span.0.min(iv.outer.0), m.span.1.max(iv.outer.1));
            }
        }
        intervals.retain(|iv| !self.is_marked(iv));
        if intervals.is_empty() {
            // Nothing at the samples: look between them.
            match self.verify(spline) {
                Some(iv) if iv.unfinished => return Look::Deadline,
                Some(iv) => intervals.push(iv),
                // With nothing given up on, nothing was filtered out: the spline is clear.
                None => return Look::Clear { clean: self.markers.is_empty() },
            }
        }
        Look::Contacts(intervals)
    }

    /// Step 8: the corrected posture `pose` of `arm` as a keyframe at
    /// `t_col` — a new one, or the one already there (`existing`), which
    /// takes the arm's joints and keeps the other arm's correction. `index`
    /// is the correction's; `true` when a keyframe was added.
    fn insert(
        &self,
        keys: &mut Vec<PlannedKey>,
        existing: Option<usize>,
        t_col: f64,
        pose: Vec<f64>,
        arm: ArmId,
        index: usize,
    ) -> bool {
        match existing {
            Some(k) => {
                // Take the new arm's posture, keep the other arm's correction.
                for &j in &self.sk.arms[arm].joints {
                    let joint = &self.sk.joints[j];
                    let r = joint.pose_span();
                    keys[k].pose[r.clone()].copy_from_slice(&pose[r]);
                }
                keys[k].correction = Some(index);
                false
            }
            None => {
                let at = keys.partition_point(|k| k.time < t_col);
                keys.insert(at, PlannedKey { time: t_col, pose, correction: Some(index), given: None });
                true
            }
        }
    }

    /// The outcome: what remains on the final animation of `keys` (nothing
    /// to look for when the loop's last look found it `clean`), its
    /// warnings, frames and bake. `stop` is why the loop ended early.
    fn report(
        &mut self,
        keys: Vec<PlannedKey>,
        corrections: Vec<Correction>,
        clean: bool,
        stop: Option<Reason>,
        iterations: u64,
    ) -> Outcome {
        let opts = &self.scene.options;
        let spline = build_spline(&keys);
        let mut unresolved = Vec::new();
        // The loop's last detection and verification were of this very
        // spline; when they found nothing at all there is nothing to redo.
        let mut remaining = if clean { Vec::new() } else { self.detect(&spline) };
        if !clean && remaining.is_empty() {
            if let Some(iv) = self.verify_all(&spline) {
                remaining.push(iv);
            }
        }
        for iv in &remaining {
            let reason = if iv.unfinished {
                Reason::Deadline
            } else {
                // A contact nobody gave up on remains because the loop
                // stopped: the reason it stopped, else its iteration cap.
                self.marker_for(iv).map(|m| m.reason).or(stop).unwrap_or(Reason::LimitReached)
            };
            unresolved.push(Unresolved {
                arm: self.sk.arm_of_limb(iv.pair.limb),
                limb: iv.pair.limb,
                other: iv.pair.other,
                interval: [iv.start, iv.end],
                reason,
            });
        }
        let verdict = if unresolved.is_empty() { Verdict::CollisionFree } else { Verdict::Unresolved };
        let mut warnings = warnings::limit_overshoots(self.sk, &spline);
        let bake = opts.output_rate_hz.map(|rate| self.bake(&spline, rate));
        warnings.extend(bake.iter().flat_map(|b| b.warnings.iter().cloned()));
        let frames = (opts.include_frames && bake.is_none())
            .then(|| self.samples.iter().map(|&t| (t, spline.eval(t))).collect());
        Outcome {
            verdict,
            keyframes: keys,
            corrections,
            unresolved,
            warnings,
            frames,
            bake,
            stats: Stats {
                candidates_evaluated: self.counters.candidates,
                collision_queries: self.counters.queries,
                iterations,
            },
        }
    }

    /// After a correction of `arm`: every pair it moves is certified where
    /// the correction's path check certified it, and nowhere else (what an
    /// earlier correction proved of those pairs no longer holds).
    fn take_certificate(&mut self, arm: ArmId, certificate: Option<&Certificate>) {
        let arm = &self.sk.arms[arm];
        for (p, pair) in self.pairs.iter().enumerate() {
            if !correct::involves(arm, pair) {
                continue;
            }
            self.certified[p] = match certificate {
                Some(c) => c.covers(*pair, &self.samples),
                None => vec![false; self.samples.len() - 1],
            };
        }
    }

    fn mark(&mut self, pair: Pair, span: (f64, f64), reason: Reason) {
        self.markers.push(Marker { pair, span, reason });
    }

    fn marker_for(&self, iv: &Interval) -> Option<&Marker> {
        self.markers.iter().find(|m| m.pair == iv.pair && overlaps(m.span, iv.outer))
    }

    fn is_marked(&self, iv: &Interval) -> bool {
        self.marker_for(iv).is_some()
    }

    /// Input keyframes that collide can never be fixed: mark them once.
    fn mark_colliding_keyframes(&mut self, keyframes: &[Keyframe]) {
        let mut frames = Frames::new(self.sk);
        let mut caps = Vec::new();
        for k in keyframes {
            forward_placed_into(self.sk, &k.pose, self.placement.at(k.time), &mut frames);
            capsules_into(self.sk, &frames, &mut caps);
            for i in 0..self.pairs.len() {
                let pair = self.pairs[i];
                if self.distance(&pair, &caps, true) < self.scene.options.clearance {
                    self.mark(pair, (k.time, k.time), Reason::KeyframeCollides);
                }
            }
        }
    }
}

/// Whether two closed time spans share a point.
fn overlaps(a: (f64, f64), b: (f64, f64)) -> bool {
    a.0 <= b.1 && b.0 <= a.1
}

/// The contact's centre `t` moved to the nearest frame of the bake at
/// `rate` (`t₀ + k/rate` from the first keyframe, as
/// [`bake::grid_times`] counts them), so that playback at that rate
/// passes through the via posture exactly: by half a frame at most, and
/// only to a frame strictly between the first and last keyframes and not
/// within `same` of a given keyframe that `t` itself is not that close to
/// (else the other neighbouring frame, else `t` as it is).
fn on_frame_grid(t: f64, rate: f64, keys: &[PlannedKey], same: f64) -> f64 {
    let (Some(first), Some(last)) = (keys.first(), keys.last()) else { return t };
    let (t0, t1) = (first.time, last.time);
    let near_given = |x: f64| keys.iter().any(|k| k.given.is_some() && (k.time - x).abs() <= same);
    if near_given(t) {
        return t;
    }
    let k = (t - t0) * rate;
    let (lo, hi) = (k.floor(), k.ceil());
    let nearest = if k - lo <= hi - k { [lo, hi] } else { [hi, lo] };
    nearest.into_iter().map(|k| t0 + k / rate).find(|&x| x > t0 && x < t1 && !near_given(x)).unwrap_or(t)
}

fn build_spline(keys: &[PlannedKey]) -> Spline {
    let times: Vec<f64> = keys.iter().map(|k| k.time).collect();
    let poses: Vec<&[f64]> = keys.iter().map(|k| k.pose.as_slice()).collect();
    Spline::interpolate(&times, &poses)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn key(time: f64, given: bool) -> PlannedKey {
        PlannedKey { time, pose: vec![], given: given.then(Vec::new), correction: None }
    }

    #[test]
    fn a_contact_s_centre_moves_to_the_nearest_frame_inside_the_animation_and_off_given_keyframes() {
        let keys = [key(0.0, true), key(0.5, true), key(1.0, true)];
        let same = 1e-3;
        // 0.4474 s at 30 Hz: frame 13 (0.4333 s), 14 ms away, not 14 (0.4667 s).
        assert_eq!(on_frame_grid(0.4474, 30.0, &keys, same), 13.0 / 30.0);
        // Nearest is the given keyframe at 0.5 s: the other neighbour instead.
        assert_eq!(on_frame_grid(0.49, 10.0, &keys, same), 4.0 / 10.0);
        // Nearest is the first keyframe: the next frame inside.
        assert_eq!(on_frame_grid(0.01, 10.0, &keys, same), 1.0 / 10.0);
        // At a given keyframe already (it is replaced there): unmoved.
        assert_eq!(on_frame_grid(0.5, 7.0, &keys, same), 0.5);
        // No frame strictly inside the animation: unmoved.
        assert_eq!(on_frame_grid(0.3, 1.0, &[key(0.0, true), key(1.0, true)], same), 0.3);
        // The grid counts from the first keyframe.
        assert_eq!(on_frame_grid(2.26, 4.0, &[key(2.0, true), key(3.0, true)], same), 2.0 + 1.0 / 4.0);
    }

    #[test]
    fn what_verification_skips_on_the_strength_of_a_path_certificate_a_full_verification_finds_clear() {
        // Cy-like scenes with the pole moved about, and a ball and a box:
        // each collision-free answer's animation is verified again by a
        // fresh planner that has no certificate, pair by pair over every
        // interval, and must come out clean too.
        use crate::core::collision::{ObstacleSpec, ShapeSpec};
        let pole = |x: f64, z: f64| ObstacleSpec {
            id: "pole".into(),
            shape: ShapeSpec::Cylinder { radius: 0.04, half_height: 0.5 },
            position: [x, 0.987, z],
            rotation: None,
        };
        let mut scenes: Vec<Vec<ObstacleSpec>> = Vec::new();
        for dx in [-0.02, 0.0, 0.03] {
            for dz in [-0.03, 0.0, 0.02] {
                scenes.push(vec![pole(-0.2 + dx, 0.4015 + dz)]);
            }
        }
        scenes.push(vec![ObstacleSpec {
            id: "ball".into(),
            shape: ShapeSpec::Sphere { radius: 0.06 },
            position: [-0.22, 1.0, 0.40],
            rotation: None,
        }]);
        scenes.push(vec![ObstacleSpec {
            id: "box".into(),
            shape: ShapeSpec::Box { half_extents: [0.03, 0.2, 0.03] },
            position: [-0.2, 0.95, 0.41],
            rotation: None,
        }]);
        let mut corrected = 0;
        for obstacles in &scenes {
            let scene = crate::core::testing::arm_scene([20.0, 20.0, 0.0, 30.0], [60.0, -20.0, 40.0, 60.0], obstacles);
            let out = plan(&scene);
            if out.verdict != Verdict::CollisionFree || out.corrections.is_empty() {
                continue;
            }
            corrected += 1;
            let spline = build_spline(&out.keyframes);
            let mut fresh = Planner::new(&scene);
            assert!(fresh.detect(&spline).is_empty(), "{:?}", obstacles[0].position);
            let found = fresh.verify_all(&spline);
            assert!(found.is_none(), "{:?}: {found:?}", obstacles[0].position);
        }
        assert!(corrected >= 8, "only {corrected} of {} scenes corrected collision-free", scenes.len());
    }

    #[test]
    fn closed_spans_overlap_when_they_share_a_point() {
        assert!(overlaps((0.0, 1.0), (1.0, 2.0)));
        assert!(overlaps((0.5, 0.5), (0.0, 1.0)));
        assert!(!overlaps((0.0, 1.0), (1.0 + 1e-12, 2.0)));
    }
}
