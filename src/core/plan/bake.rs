//! Baking the final motion into frames at an engine's rate, and checking
//! that playing them back keeps the clearance (docs/contract.md §8).
//!
//! An engine does not evaluate our spline: it plays frames and interpolates
//! between them, and a chord of a curved path can cut into an obstacle the
//! curve passes. So the baked frames are checked as played, for both ways
//! an engine plays them:
//!
//! - [`Interpolation::Linear`]: every DOF angle linearly (BVH channels,
//!   Euler curves), the root's position linearly and its rotation by slerp;
//! - [`Interpolation::Slerp`]: every joint's local rotation by slerp (glTF
//!   `LINEAR` on rotations), the root as above.
//!
//! Between two frames either motion is a fixed interpolation of the two
//! ends, so its speeds are constant and bounded exactly: a DOF turns at
//! `|Δq|/h`, a joint at its rotation angle over `h`, the root at `|Δp|/h`
//! and its angle over `h`; each times its lever arm bounds how fast a
//! limb's points move, as in step 9. A pair is certified between two frames
//! at once by the Lipschitz bound on their two distances, else by the
//! conservative advancement of step 9 ([`advance`]) on the interpolated
//! motion itself. Where a segment is not certified, a frame of the spline
//! is inserted at its middle (marked `extra`) and both halves are checked
//! again, up to [`EXTRA_DEPTH`] halvings; what is still not certified then
//! is reported as a [`Warning::PlaybackClearance`].
//!
//! Pairs that already touch at a frame are the spline's own contacts
//! (reported as unresolved), not playback's: they are not checked there.

use crate::core::collision::{capsules_into, Capsule, Other, Pair};
use crate::core::kinematics::{forward_placed_into, forward_rotations_into, local_rotation, Frames};
use crate::core::placement::{interpolate, rotation_angle, slerp};
use crate::core::plan::outcome::{Bake, BakedFrame};
use crate::core::plan::verify::{advance, certified_between, Advance, SpeedBounds, SPEED_PIECES};
use crate::core::plan::warnings::{Interpolation, Warning};
use crate::core::plan::Planner;
use crate::core::skeleton::LimbId;
use crate::core::spline::Spline;
use nalgebra::{Translation3, UnitQuaternion};

/// Halvings of a frame interval that playback checking may make, inserting
/// a frame of the spline at each middle: at most 2⁴ − 1 = 15 extra frames
/// between two frames of the rate. Each halving divides a chord's sag by
/// four, so four take a 90 Hz chord's sag (tens of micrometres for an arm
/// at speed) to far below any clearance a client asks for.
pub const EXTRA_DEPTH: usize = 4;

/// Pairs farther apart than this above `clearance` (metres) are measured by
/// their bounding boxes only during playback checks; nearer ones exactly.
const EXACT_BAND: f64 = 0.01;

/// Both interpolations, in the order they are checked and reported.
pub const INTERPOLATIONS: [Interpolation; 2] = [Interpolation::Linear, Interpolation::Slerp];

/// A frame under check: the baked frame and, per interpolation, a lower
/// bound of each pair's distance there (as that interpolation poses it).
struct Checked {
    frame: BakedFrame,
    distances: [Vec<f64>; 2],
}

/// A grid time within this many frames of the last keyframe is the last
/// keyframe: a span that is a whole number of frames but for rounding
/// (0.99999999 s at 90 Hz) must not end with a frame a hair from another.
const GRID_SNAP_FRAMES: f64 = 1e-6;

/// The last whole frame of the grid `t0 + k/rate` within a span, and
/// whether it is (within [`GRID_SNAP_FRAMES`]) the end of the span.
fn grid_last(span: f64, rate: f64) -> (usize, bool) {
    let whole = span * rate;
    let last = (whole + GRID_SNAP_FRAMES).floor();
    // Frame 0 is the first keyframe: it is never the end too.
    (last as usize, last >= 1.0 && (whole - last).abs() <= GRID_SNAP_FRAMES)
}

/// Why a frame rate cannot sample an animation of `span` seconds, if it
/// cannot: fewer than one frame interval between the first keyframe and
/// the last would leave the ends alone (or, at a rate so small that its
/// frame time overflows, nothing a file can state).
pub fn rate_refusal(span: f64, rate: f64) -> Option<String> {
    (span * rate < 1.0).then(|| {
        format!(
            "{rate} Hz over the animation's {span} s is less than one frame interval; the rate must be at least \
             {} Hz (one frame per {span} s)",
            1.0 / span
        )
    })
}

/// How many frames [`grid_times`] gives for an animation of `span`
/// seconds at `rate` frames per second (without materialising them).
pub fn grid_len(span: f64, rate: f64) -> usize {
    let (last, on_end) = grid_last(span, rate);
    last.saturating_add(if on_end { 1 } else { 2 })
}

/// Frame times at `rate` frames per second from `t0` to `t1`: `t0 + k/rate`
/// for every whole `k` up to the end, and `t1` itself, exactly, as the last.
pub fn grid_times(t0: f64, t1: f64, rate: f64) -> Vec<f64> {
    let (last, on_end) = grid_last(t1 - t0, rate);
    let mut times: Vec<f64> = (0..=last).map(|k| t0 + k as f64 / rate).collect();
    if on_end {
        if let Some(l) = times.last_mut() {
            *l = t1;
        }
    } else {
        times.push(t1);
    }
    times
}

impl Planner<'_> {
    /// The final `spline` baked at `rate` frames per second and checked for
    /// playback (see the module documentation).
    pub(super) fn bake(&mut self, spline: &Spline, rate: f64) -> Bake {
        let (t0, t1) = spline.span();
        let grid: Vec<Checked> = grid_times(t0, t1, rate).into_iter().map(|t| self.checked(spline, t, false)).collect();
        let mut frames = Vec::with_capacity(grid.len());
        let mut found: Vec<(Interpolation, usize, [f64; 2], f64)> = Vec::new();
        let mut cut: Option<f64> = None;
        for (k, pair) in grid.windows(2).enumerate() {
            if k == 0 {
                frames.push(pair[0].frame.clone());
            }
            if cut.is_none() && self.expired() {
                cut = Some(pair[0].frame.time);
            }
            if cut.is_none() {
                let mut extras = Vec::new();
                self.refine(spline, &pair[0], &pair[1], 0, &mut extras, &mut found);
                frames.extend(extras.into_iter().map(|c| c.frame));
            }
            frames.push(pair[1].frame.clone());
        }
        let mut warnings = merged(&self.pairs, found);
        if let Some(t) = cut {
            for interpolation in INTERPOLATIONS {
                warnings.push(Warning::PlaybackClearance { interpolation, interval: [t, t1], pair: None });
            }
        }
        Bake { rate_hz: rate, frames, warnings }
    }

    /// The spline's frame at `t` with each pair's distance under each
    /// interpolation's way of posing it.
    fn checked(&mut self, spline: &Spline, t: f64, extra: bool) -> Checked {
        let sk = self.sk;
        let pose = spline.eval(t);
        let rotations: Vec<UnitQuaternion<f64>> = sk.joint_ids().map(|j| local_rotation(sk, &pose, j)).collect();
        let root = self.placement.at(t);
        let mut frames = Frames::new(sk);
        let mut caps = Vec::new();
        let mut distances = [Vec::new(), Vec::new()];
        for (i, interpolation) in INTERPOLATIONS.into_iter().enumerate() {
            match interpolation {
                Interpolation::Linear => forward_placed_into(sk, &pose, root, &mut frames),
                Interpolation::Slerp => forward_rotations_into(sk, &rotations, root, &mut frames),
            }
            capsules_into(sk, &frames, &mut caps);
            distances[i] = (0..self.pairs.len())
                .map(|p| {
                    let pair = self.pairs[p];
                    self.distance(&pair, &caps, false)
                })
                .collect();
        }
        Checked { frame: BakedFrame { time: t, pose, rotations, root, extra }, distances }
    }

    /// Checks playback between `a` and `b`; where it is not certified,
    /// inserts the spline's frame at the middle into `extras` (in time
    /// order) and checks both halves, down to [`EXTRA_DEPTH`]; what is
    /// still not certified goes to `found` as (interpolation, pair index,
    /// interval, smallest distance).
    fn refine(
        &mut self,
        spline: &Spline,
        a: &Checked,
        b: &Checked,
        depth: usize,
        extras: &mut Vec<Checked>,
        found: &mut Vec<(Interpolation, usize, [f64; 2], f64)>,
    ) {
        let bad = self.uncertified(a, b);
        if bad.is_empty() {
            return;
        }
        if depth == EXTRA_DEPTH {
            found.extend(bad.into_iter().map(|(i, p, d)| (i, p, [a.frame.time, b.frame.time], d)));
            return;
        }
        let m = self.checked(spline, 0.5 * (a.frame.time + b.frame.time), true);
        self.refine(spline, a, &m, depth + 1, extras, found);
        let mut right = Vec::new();
        self.refine(spline, &m, b, depth + 1, &mut right, found);
        extras.push(m);
        extras.extend(right);
    }

    /// The (interpolation, pair index, smallest distance found) that
    /// playback between `a` and `b` does not certify.
    fn uncertified(&mut self, a: &Checked, b: &Checked) -> Vec<(Interpolation, usize, f64)> {
        let clearance = self.scene.options.clearance;
        let h = b.frame.time - a.frame.time;
        let mut out = Vec::new();
        for (i, interpolation) in INTERPOLATIONS.into_iter().enumerate() {
            let (limb_speeds, root_speeds) = self.playback_speeds(interpolation, &a.frame, &b.frame, h);
            for p in 0..self.pairs.len() {
                let (da, db) = (a.distances[i][p], b.distances[i][p]);
                if da < clearance || db < clearance {
                    continue; // the spline's own contact there, not playback's
                }
                let pair = self.pairs[p];
                // The root moves limbs towards obstacles, not towards each other.
                let speed =
                    limb_speeds[pair.limb] + other_limb(&pair).map_or(root_speeds[pair.limb], |l| limb_speeds[l]);
                if certified_between(da, db, speed * h, clearance) {
                    continue;
                }
                if let Some(d) = self.advance_playback(interpolation, a, b, pair, speed, clearance) {
                    out.push((interpolation, p, d));
                }
            }
        }
        out
    }

    /// Per limb, bounds on its points' speed (m/s) while `interpolation`
    /// plays from `a` to `b` over `h` seconds: from the joints (relative to
    /// the root), and from the root's own motion.
    fn playback_speeds(
        &self,
        interpolation: Interpolation,
        a: &BakedFrame,
        b: &BakedFrame,
        h: f64,
    ) -> (Vec<f64>, Vec<f64>) {
        let sk = self.sk;
        let root_linear = (b.root.translation.vector - a.root.translation.vector).norm() / h;
        let root_angular = rotation_angle(&a.root.rotation, &b.root.rotation) / h;
        // Per DOF: its angular speed, or its joint's (every DOF of a joint
        // shares the joint's lever arm).
        let mut dof_speed = vec![0.0; sk.dof_count];
        for joint in &sk.joints {
            for k in 0..joint.dofs.len() {
                let d = joint.dof(k);
                dof_speed[d] = match interpolation {
                    Interpolation::Linear => (b.pose[d] - a.pose[d]).abs().to_radians() / h,
                    Interpolation::Slerp if k == 0 => {
                        let j = sk.dof_owner(d).0;
                        rotation_angle(&a.rotations[j], &b.rotations[j]) / h
                    }
                    Interpolation::Slerp => 0.0,
                };
            }
        }
        let joints = self.levers.iter().map(|lev| lev.iter().zip(&dof_speed).map(|(l, v)| l * v).sum()).collect();
        let root = self.root_levers.iter().map(|r| root_linear + root_angular * r).collect();
        (joints, root)
    }

    /// Conservative advancement of one pair over the interpolated motion
    /// from `a` to `b`, at `speed` (m/s, constant): `None` when certified,
    /// else the smallest distance seen where it failed.
    fn advance_playback(
        &mut self,
        interpolation: Interpolation,
        a: &Checked,
        b: &Checked,
        pair: Pair,
        speed: f64,
        clearance: f64,
    ) -> Option<f64> {
        let (ta, tb) = (a.frame.time, b.frame.time);
        let bounds = SpeedBounds { times: vec![ta, tb], bounds: vec![vec![speed]; SPEED_PIECES], world: None };
        let mut queries = 0u64;
        let result = {
            let this = &*self;
            let capsule = |l: LimbId, s: f64| this.playback_capsule(interpolation, &a.frame, &b.frame, l, s);
            let mut distance = |_: usize, t: f64| {
                let s = (t - ta) / (tb - ta);
                let c = capsule(pair.limb, s);
                let (lb, exact): (f64, Box<dyn Fn() -> f64>) = match pair.other {
                    Other::Obstacle(o) => {
                        let obs = &this.scene.obstacles[o];
                        (obs.distance_lower_bound(&c), Box::new(move || obs.separation(&c)))
                    }
                    Other::Limb(l) => {
                        let other = capsule(l, s);
                        (c.distance_lower_bound(&other), Box::new(move || c.distance(&other)))
                    }
                };
                Some(if lb > clearance + EXACT_BAND {
                    lb
                } else {
                    queries += 1;
                    exact()
                })
            };
            advance(&bounds, &|_| speed, (ta, tb), clearance, &mut distance, &mut |_, _| false, 0.0)
        };
        self.counters.queries += queries;
        match result {
            Advance::Clear => None,
            Advance::Violation { d, .. } => Some(d),
            Advance::Refused { .. } | Advance::Unfinished { .. } => Some(clearance),
        }
    }

    /// The world capsule of `limb` at fraction `s` of the way from frame `a`
    /// to frame `b`, as `interpolation` plays it.
    fn playback_capsule(
        &self,
        interpolation: Interpolation,
        a: &BakedFrame,
        b: &BakedFrame,
        limb: LimbId,
        s: f64,
    ) -> Capsule {
        let sk = self.sk;
        let root = interpolate(&a.root, &b.root, s);
        let chain = &self.chains[limb];
        let iso = chain.iter().fold(root, |iso, &j| {
            let joint = &sk.joints[j];
            let rotation = match interpolation {
                Interpolation::Linear => {
                    let angles: Vec<f64> = (0..joint.dofs.len())
                        .map(|k| {
                            let d = joint.dof(k);
                            a.pose[d] + (b.pose[d] - a.pose[d]) * s
                        })
                        .collect();
                    crate::core::kinematics::joint_rotation(joint, &angles)
                }
                Interpolation::Slerp => slerp(&a.rotations[j], &b.rotations[j], s),
            };
            let mut next = iso * Translation3::from(joint.offset);
            next.rotation *= rotation;
            next
        });
        Capsule::of(&sk.limbs[limb], &iso)
    }
}

/// The other limb of a self-collision pair.
fn other_limb(pair: &Pair) -> Option<LimbId> {
    match pair.other {
        Other::Limb(l) => Some(l),
        Other::Obstacle(_) => None,
    }
}

/// Playback findings as warnings: one per interpolation and pair for each
/// run of adjacent intervals, with the smallest distance found in it.
fn merged(pairs: &[Pair], mut found: Vec<(Interpolation, usize, [f64; 2], f64)>) -> Vec<Warning> {
    found.sort_by(|x, y| (x.0 as u8, x.1).cmp(&(y.0 as u8, y.1)).then(x.2[0].total_cmp(&y.2[0])));
    let mut out: Vec<(Interpolation, usize, [f64; 2], f64)> = Vec::new();
    for f in found {
        match out.last_mut() {
            Some(last) if last.0 == f.0 && last.1 == f.1 && last.2[1] >= f.2[0] => {
                last.2[1] = last.2[1].max(f.2[1]);
                last.3 = last.3.min(f.3);
            }
            _ => out.push(f),
        }
    }
    out.into_iter()
        .map(|(interpolation, p, interval, d)| Warning::PlaybackClearance {
            interpolation,
            interval,
            pair: Some((pairs[p], d)),
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::core::collision::ObstacleId;
    use crate::core::testing::walking_scene as scene;

    #[test]
    fn playback_speed_bounds_hold_over_the_interpolated_motion() {
        // The bound of each limb's speed between two frames, against the
        // speed of its capsule's ends by finite differences of the very
        // motion played, for both interpolations.
        for seed in [7, 1234, 99_991] {
            let scene = scene(seed);
            let mut planner = Planner::new(&scene);
            let times = [0.0, 1.0];
            let poses: Vec<&[f64]> = scene.keyframes.iter().map(|k| k.pose.as_slice()).collect();
            let spline = Spline::interpolate(&times, &poses);
            let (a, b) = (planner.checked(&spline, 0.2, false), planner.checked(&spline, 0.45, false));
            let h = b.frame.time - a.frame.time;
            for interpolation in INTERPOLATIONS {
                let (joints, root) = planner.playback_speeds(interpolation, &a.frame, &b.frame, h);
                let steps = 400;
                for l in scene.skeleton.limb_ids() {
                    let mut fastest: f64 = 0.0;
                    for k in 0..steps {
                        let (s0, s1) = (k as f64 / steps as f64, (k + 1) as f64 / steps as f64);
                        let c0 = planner.playback_capsule(interpolation, &a.frame, &b.frame, l, s0);
                        let c1 = planner.playback_capsule(interpolation, &a.frame, &b.frame, l, s1);
                        let dt = h / steps as f64;
                        fastest = fastest.max((c1.a - c0.a).norm() / dt).max((c1.b - c0.b).norm() / dt);
                    }
                    let bound = joints[l] + root[l];
                    assert!(fastest <= bound * (1.0 + 1e-9), "{interpolation:?} limb {l:?}: {fastest} > {bound}");
                    // Not a vacuous bound: within a few times the true speed.
                    assert!(bound < 20.0 * fastest.max(1e-3), "{interpolation:?} limb {l:?}: {bound} vs {fastest}");
                }
            }
        }
    }

    #[test]
    fn the_ends_of_playback_are_the_frames() {
        let scene = scene(5);
        let mut planner = Planner::new(&scene);
        let poses: Vec<&[f64]> = scene.keyframes.iter().map(|k| k.pose.as_slice()).collect();
        let spline = Spline::interpolate(&[0.0, 1.0], &poses);
        let (a, b) = (planner.checked(&spline, 0.3, false), planner.checked(&spline, 0.6, false));
        let mut frames = Frames::new(&scene.skeleton);
        for (s, f) in [(0.0, &a.frame), (1.0, &b.frame)] {
            forward_placed_into(&scene.skeleton, &f.pose, f.root, &mut frames);
            for interpolation in INTERPOLATIONS {
                for l in scene.skeleton.limb_ids() {
                    let c = planner.playback_capsule(interpolation, &a.frame, &b.frame, l, s);
                    let limb = &scene.skeleton.limbs[l];
                    let expect = Capsule::of(limb, &frames.joint[limb.joint]);
                    assert!(
                        (c.a - expect.a).norm() < 1e-12 && (c.b - expect.b).norm() < 1e-12,
                        "{interpolation:?} {l:?}"
                    );
                }
            }
        }
    }

    #[test]
    fn findings_merge_per_interpolation_and_pair_over_adjacent_intervals() {
        let pairs = [
            Pair { limb: LimbId(3), other: Other::Obstacle(ObstacleId(0)) },
            Pair { limb: LimbId(4), other: Other::Obstacle(ObstacleId(0)) },
        ];
        let found = vec![
            (Interpolation::Slerp, 0, [0.2, 0.3], 0.004),
            (Interpolation::Linear, 0, [0.3, 0.4], 0.003),
            (Interpolation::Linear, 0, [0.2, 0.3], 0.0045),
            (Interpolation::Linear, 1, [0.5, 0.6], 0.001),
            (Interpolation::Linear, 0, [0.7, 0.8], 0.002),
        ];
        let w = merged(&pairs, found);
        let got: Vec<_> = w
            .iter()
            .map(|w| match w {
                Warning::PlaybackClearance { interpolation, interval, pair: Some((p, d)) } => {
                    (*interpolation, p.limb.index(), *interval, *d)
                }
                other => panic!("{other:?}"),
            })
            .collect();
        assert_eq!(
            got,
            [
                (Interpolation::Linear, 3, [0.2, 0.4], 0.003),
                (Interpolation::Linear, 3, [0.7, 0.8], 0.002),
                (Interpolation::Linear, 4, [0.5, 0.6], 0.001),
                (Interpolation::Slerp, 3, [0.2, 0.3], 0.004),
            ]
        );
    }

    #[test]
    fn the_grid_is_the_rate_from_the_first_keyframe_and_ends_on_the_last() {
        let t = grid_times(0.0, 1.0, 90.0);
        assert_eq!(t.len(), 91);
        assert_eq!(grid_len(1.0, 90.0), 91);
        // A rate under one frame per span still keeps both ends.
        assert_eq!(grid_times(0.0, 1.0, 1e-6), vec![0.0, 1.0]);
        assert_eq!(grid_len(1e-9, 30.0), 2);
        assert!(rate_refusal(1.0, 1e-6).is_some() && rate_refusal(1e-9, 30.0).is_some());
        assert!(rate_refusal(1.0, 5e-324).is_some());
        assert_eq!(rate_refusal(1.0, 1.0), None);
        assert_eq!((t[0], t[90]), (0.0, 1.0));
        assert!((t[45] - 0.5).abs() < 1e-15);
        // 1.05 s at 30 Hz: 31 whole frames up to 1.0 s, then 1.05 itself.
        let t = grid_times(2.0, 3.05, 30.0);
        assert_eq!(t.len(), 33);
        assert_eq!(grid_len(1.05, 30.0), 33);
        assert!((t[31] - (2.0 + 31.0 / 30.0)).abs() < 1e-12 && t[32] == 3.05);
        // A whole number of frames but for rounding: no sliver at the end.
        let t = grid_times(0.0, 0.999_999_99, 90.0);
        assert_eq!(t.len(), 91);
        assert_eq!(*t.last().unwrap(), 0.999_999_99);
        // 30 s at 90 Hz, the case the old frame cap refused.
        assert_eq!(grid_len(30.0, 90.0), 2701);
    }
}
