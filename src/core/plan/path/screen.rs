//! Cheaper looks at a trial's path than the full check (see the parent
//! module): its distances at watched places, and a screen at the places of
//! earlier new collisions.

use super::{overshoot, PathCheck, PathVerdict, Watch, PATH_MARGIN_FRACTION};
use crate::core::collision::{pair_separation, Capsule, Other, Pair};
use crate::core::kinematics::{chain_frame, forward_subtree};
use crate::core::skeleton::{Arm, DofId, JointId, Skeleton};
use crate::core::spline::Spline;
use nalgebra::{Point3, Vector3};

/// The last placements of [`PathCheck::watch`]: the via point's arm model
/// DOF values and the places watched, with what each place's limbs were.
#[derive(Debug, Clone, Default)]
pub(super) struct Watched {
    via: Vec<f64>,
    watches: Vec<Watch>,
    places: Vec<Placed>,
}

/// One watched place as [`PathCheck::watch`] placed it.
#[derive(Debug, Clone, Copy)]
struct Placed {
    /// The shortfall there: exact where `exact`, else a bound above it.
    x: f64,
    /// Whether the place was placed at the latest watched pose; if not,
    /// what follows is of the via point `at`, where the shortfall was `x_at`.
    exact: bool,
    at: [f64; 4],
    x_at: f64,
    /// A pair's limb and its other side's (the limb again for an obstacle).
    caps: [Capsule; 2],
    /// Per arm model DOF: its world axis and its joint's origin.
    axes: [Vector3<f64>; 4],
    origins: [Point3<f64>; 4],
    /// The via point's weight in the interpolant at the place's instant.
    basis: f64,
}

impl Placed {
    /// A watched DOF limit's: its shortfall alone.
    fn limit(x: f64) -> Self {
        let none = Capsule { a: Point3::origin(), b: Point3::origin(), r: 0.0 };
        Placed {
            x,
            exact: true,
            at: [0.0; 4],
            x_at: x,
            caps: [none; 2],
            axes: [Vector3::zeros(); 4],
            origins: [Point3::origin(); 4],
            basis: 0.0,
        }
    }

    /// A bound (metres) on how far the pair's distance moves when the via
    /// point's model DOF `k` moves by `steps[k]` degrees, whichever `k`,
    /// as [`Placed::turned`] moves it: each capsule end `p` moves by
    /// `angle·|axis × (p − joint)| ≤ angle·|p − joint|`, a body limb's
    /// moves add to the arm limb's, and a little is added for rounding.
    /// Both limbs count as moved, which only makes the bound larger.
    fn reach(&self, pair: Pair, steps: &[f64]) -> f64 {
        let mut most: f64 = 0.0;
        for (k, &h) in steps.iter().enumerate() {
            let o = self.origins[k];
            let far = |c: &Capsule| (c.a - o).norm().max((c.b - o).norm());
            let other = match pair.other {
                Other::Limb(_) => far(&self.caps[1]),
                Other::Obstacle(_) => 0.0,
            };
            let moved = (self.basis * h.to_radians()).abs() * (far(&self.caps[0]) + other);
            most = most.max(moved);
        }
        with_rounding(most)
    }

    /// The pair's capsules with the arm's limbs among them turned by
    /// `angle` radians about model DOF `k`'s axis (owned by joint `j`),
    /// to first order.
    fn turned(&self, sk: &Skeleton, arm: &Arm, pair: Pair, j: JointId, k: usize, angle: f64) -> [Capsule; 2] {
        let axis = self.axes[k] * angle;
        let o = self.origins[k];
        let limbs = [Some(pair.limb), if let Other::Limb(b) = pair.other { Some(b) } else { None }];
        let mut caps = self.caps;
        for (c, l) in caps.iter_mut().zip(limbs) {
            if l.is_some_and(|l| arm.limbs.contains(&l) && sk.is_ancestor_or_self(j, sk.limbs[l].joint)) {
                *c = Capsule { a: c.a + axis.cross(&(c.a - o)), b: c.b + axis.cross(&(c.b - o)), r: c.r };
            }
        }
        caps
    }
}

impl PathCheck<'_> {
    /// Where `verdict` (of [`PathCheck::check`]) failed, if that is a new
    /// collision at a checked instant: a pair other than the corrected
    /// contact (or outside the neighbours), held to the clearance there,
    /// too close. Any path too close there collides and is no partial
    /// correction (see [`PathCheck::screen`]).
    pub fn new_collision_at(&self, verdict: &PathVerdict) -> Option<Watch> {
        let PathVerdict::Collides { at: Some(w @ Watch::Pair { pair, t }), .. } = *verdict else { return None };
        let i = self.times.iter().position(|x| x.0 == t)?;
        let p = self.pairs.iter().position(|&q| q == pair)?;
        let corrected = self.times[i].1 && pair.other == self.other;
        (!corrected && !self.before[i][p]).then_some(w)
    }

    /// The verdict of [`PathCheck::check`] on `pose` if its path is too
    /// close at one of `places` (each from [`PathCheck::new_collision_at`]):
    /// it collides there, a new collision, so the full check would find it
    /// colliding and no partial correction. `None` when it clears them
    /// all, which says nothing of the rest. Its reason names that place,
    /// which need not be the path's first hit.
    pub fn screen(&mut self, pose: &[f64], places: &[Watch]) -> Option<PathVerdict> {
        if places.is_empty() {
            return None;
        }
        let trial = self.trial(pose);
        for &w in places {
            let Watch::Pair { pair, t } = w else { continue };
            let Some(i) = self.times.iter().position(|x| x.0 == t) else { continue };
            self.place_pair(&trial, i, t, pair);
            let threshold = self.threshold_at(t);
            self.queries += 1;
            let d = pair_separation(&pair, &self.work_caps, self.obstacles);
            if d < threshold {
                return Some(PathVerdict::Collides {
                    reason: self.hit_reason(pair, d, t),
                    reduces: false,
                    at: Some(w),
                });
            }
        }
        None
    }

    /// How far the path of `pose` falls short at each watched place (see
    /// [`super::PathJudge::watch`]): a pair's distance below the clearance the
    /// check asks there, a DOF's overshoot beyond what the motion before
    /// the correction already had. What each place's limbs were placed at is
    /// kept for [`PathCheck::watch_differences`] at the same pose.
    ///
    /// A pair whose shortfall was exact at an earlier watch of the same
    /// places and cannot have risen to `floor` since (a via point moved by
    /// `Δ` moves the DOF by `basis(t)·Δ` at the place's instant, and each
    /// limb point by at most that angle times its lever, summed over the
    /// DOFs) is not placed again: its shortfall is given as that bound,
    /// itself below `floor`. Where the caller's penalty is flat below
    /// `floor` (the descents' hinge), what it makes of either is the same.
    pub fn watch(&mut self, pose: &[f64], watches: &[Watch], floor: f64, out: &mut Vec<f64>) {
        if watches.is_empty() {
            return;
        }
        let mut trial: Option<Spline> = None;
        let mut watched = std::mem::take(&mut self.watched);
        let via = place_via(self.arm, pose);
        let before = std::mem::take(&mut watched.places);
        let kept = if watched.watches.len() <= watches.len() && watched.watches[..] == watches[..watched.watches.len()]
        {
            before.len()
        } else {
            0
        };
        watched.watches.clear();
        watched.watches.extend_from_slice(watches);
        for (n, &w) in watches.iter().enumerate() {
            if let (Watch::Pair { pair, .. }, Some(old)) = (w, before[..kept].get(n)) {
                let bound = old.x_at + self.moved_since(pair, old, &via);
                if bound < floor {
                    out.push(bound);
                    watched.places.push(Placed { x: bound, exact: false, ..*old });
                    continue;
                }
            }
            let trial = trial.get_or_insert_with(|| self.trial(pose));
            let place = self.place_watch(trial, w, via);
            out.push(place.x);
            watched.places.push(place);
        }
        watched.via.clear();
        watched.via.extend_from_slice(&via[..self.arm.dofs.len()]);
        self.watched = watched;
    }

    /// A bound (metres) on how far the distance of `pair` at `old`'s
    /// instant has moved since `old` was placed, now that the via point is
    /// at `via` (see [`PathCheck::watch`]); a little is added for rounding.
    fn moved_since(&self, pair: Pair, old: &Placed, via: &[f64; 4]) -> f64 {
        let mut moved = 0.0;
        for (k, &d) in self.arm.dofs.iter().enumerate() {
            moved += (old.basis * (via[k] - old.at[k]).to_radians()).abs() * self.pair_lever(pair, d);
        }
        with_rounding(moved)
    }

    /// How far a turn of one radian about model DOF `d` can move the
    /// pair's two sides apart or together: the arm limb's lever, plus the
    /// other limb's where the other side is a limb (zero off the arm).
    fn pair_lever(&self, pair: Pair, d: DofId) -> f64 {
        self.levers[pair.limb][d]
            + match pair.other {
                Other::Limb(b) => self.levers[b][d],
                Other::Obstacle(_) => 0.0,
            }
    }

    /// Places watched place `w` on `trial` (the via point at `via`).
    fn place_watch(&mut self, trial: &Spline, w: Watch, via: [f64; 4]) -> Placed {
        let place = match w {
            Watch::Pair { pair, t } => {
                self.place_pair_moving(trial, t, pair);
                self.queries += 1;
                let x = self.threshold_at(t) - pair_separation(&pair, &self.work_caps, self.obstacles);
                let mut basis = [0.0];
                self.basis.eval_into(t, &mut basis);
                let frames = &self.work_frames;
                let other = match pair.other {
                    Other::Limb(b) => self.work_caps[b],
                    Other::Obstacle(_) => self.work_caps[pair.limb],
                };
                Placed {
                    x,
                    exact: true,
                    at: via,
                    x_at: x,
                    caps: [self.work_caps[pair.limb], other],
                    axes: std::array::from_fn(|k| {
                        self.arm.dofs.get(k).map_or_else(Vector3::zeros, |&d| frames.dof_axis[d])
                    }),
                    origins: std::array::from_fn(|k| {
                        self.model_joints.get(k).map_or_else(Point3::origin, |&j| frames.origin(j))
                    }),
                    basis: basis[0],
                }
            }
            Watch::Limit { k } => {
                let (min, max, before) = self.limits[k];
                Placed::limit(overshoot(trial, k, min, max).0 - before)
            }
        };
        place
    }

    /// The clearance the check asks of a pair at instant `t`: the full
    /// clearance at the via point, with [`PATH_MARGIN_FRACTION`] elsewhere.
    pub(super) fn threshold_at(&self, t: f64) -> f64 {
        if t == self.t_slot {
            self.clearance
        } else {
            self.clearance * (1.0 + PATH_MARGIN_FRACTION)
        }
    }

    /// [`PathCheck::watch`]'s shortfalls at `pose`, each with how much it
    /// changes when the via point's arm model DOF `k` moves by `steps[k]`
    /// degrees — the forward differences a Jacobian is made of, at no
    /// placement of its own when [`PathCheck::watch`] has just placed the
    /// same pose (a descent's Jacobian is taken where its last accepted
    /// trial was watched), else at one per watched place, not one per DOF.
    ///
    /// The interpolant is linear in its keyframe values, so the step moves
    /// the DOF by `basis(t)·step` at instant `t`; the pair's limbs are
    /// moved along their linearised motion, every point `p` carried by the
    /// DOF's joint turned by that angle about the DOF's axis through the
    /// joint, `p + angle·axis × (p − joint)`. That is the first-order motion
    /// the full placement would give, off by the angle's square (under
    /// 1e-10 m for the descents' steps), far below what a forward
    /// difference resolves. A watched DOF limit is re-interpolated exactly.
    ///
    /// A pair whose shortfall stays at or below `floor` whatever the steps
    /// gets differences of 0 without a query: a step turns each point `p`
    /// by at most `angle·|p − joint|`, and a distance moves no more than
    /// its points do. Where the caller's penalty is flat below `floor`
    /// (the descents' hinge), its Jacobian rows are the same, bit for bit;
    /// most watched instants lie well clear of the pair's closest one.
    pub fn watch_differences(
        &mut self,
        pose: &[f64],
        watches: &[Watch],
        steps: &[f64],
        floor: f64,
        out: &mut Vec<(f64, [f64; 4])>,
    ) {
        if watches.is_empty() {
            return;
        }
        let same =
            self.watched.watches == watches && self.arm.dofs.iter().zip(&self.watched.via).all(|(&d, &v)| pose[d] == v);
        if !same {
            let mut scratch = Vec::with_capacity(watches.len());
            self.watch(pose, watches, floor, &mut scratch);
        }
        let mut watched = std::mem::take(&mut self.watched);
        let mut trial: Option<Spline> = None;
        for (&w, place) in watches.iter().zip(watched.places.iter_mut()) {
            let mut diff = [0.0; 4];
            if let Watch::Pair { pair, .. } = w {
                // Placed at an earlier pose: left out if the steps cannot
                // lift its bound to the floor either, else placed now.
                if !place.exact && place.x + self.step_reach(pair, place.basis, steps) >= floor {
                    let trial = trial.get_or_insert_with(|| self.trial(pose));
                    *place = self.place_watch(trial, w, place_via(self.arm, pose));
                }
            }
            match w {
                Watch::Pair { .. } if !place.exact => {}
                Watch::Pair { pair, .. } if place.x + place.reach(pair, steps) < floor => {}
                Watch::Pair { pair, t } => {
                    let threshold = self.threshold_at(t);
                    self.queries += steps.len() as u64;
                    for (k, &h) in steps.iter().enumerate() {
                        let turned = place.turned(
                            self.sk,
                            self.arm,
                            pair,
                            self.model_joints[k],
                            k,
                            place.basis * h.to_radians(),
                        );
                        self.work_caps[pair.limb] = turned[0];
                        if let Other::Limb(b) = pair.other {
                            self.work_caps[b] = turned[1];
                        }
                        diff[k] = threshold - pair_separation(&pair, &self.work_caps, self.obstacles) - place.x;
                    }
                }
                Watch::Limit { k } => {
                    if let Some(&h) = steps.get(k) {
                        let (min, max, before) = self.limits[k];
                        let moved = self.trial_moved(k, h);
                        diff[k] = overshoot(&moved, k, min, max).0 - before - place.x;
                    }
                }
            }
            out.push((place.x, diff));
        }
        self.watched = watched;
    }

    /// [`Placed::reach`] from the levers alone, wherever the limbs are.
    fn step_reach(&self, pair: Pair, basis: f64, steps: &[f64]) -> f64 {
        let mut most: f64 = 0.0;
        for (&d, &h) in self.arm.dofs.iter().zip(steps) {
            most = most.max((basis * h.to_radians()).abs() * self.pair_lever(pair, d));
        }
        with_rounding(most)
    }

    /// Sets the scratch capsules of `pair`'s limbs to the trial at instant
    /// `t`, as [`PathCheck::place_pair`] and [`PathCheck::place_pair_at`]
    /// would (the same frames, bit for bit), with the joints and DOF axes
    /// of the pair's arm limbs' chains in the scratch frames.
    fn place_pair_moving(&mut self, trial: &Spline, t: f64, pair: Pair) {
        let sk = self.sk;
        let arm = self.arm;
        let checked = self.times.iter().position(|x| x.0 == t);
        match checked {
            Some(i) => self.work_pose.copy_from_slice(&self.poses[i]),
            None => self.spline.eval_into(t, &mut self.work_pose),
        }
        self.trial_arm_into_pose(trial, t);
        let above = match (checked, self.above_shoulder.last()) {
            (Some(i), Some(&j)) => self.frames[i].joint[j],
            (Some(i), None) => self.frames[i].base,
            (None, _) => match self.still_above {
                Some(above) => above,
                None => chain_frame(sk, &self.work_pose, &self.above_shoulder, self.placement.at(t)),
            },
        };
        match self.above_shoulder.last() {
            Some(&j) => self.work_frames.joint[j] = above,
            None => self.work_frames.base = above,
        }
        // Each arm limb's own chain from the shoulder, parents first: what
        // its capsule and the axes that turn it read.
        for l in super::place::pair_limbs(pair) {
            if arm.limbs.contains(&l) {
                let chain = &self.chains[l][self.above_shoulder.len()..];
                forward_subtree(sk, &self.work_pose, &mut self.work_frames, chain);
            }
        }
        for l in super::place::pair_limbs(pair) {
            let limb = &sk.limbs[l];
            self.work_caps[l] = if arm.limbs.contains(&l) {
                Capsule::of(limb, &self.work_frames.joint[limb.joint])
            } else {
                match checked {
                    Some(i) => self.caps[i][l],
                    None => self.still_capsule(l).unwrap_or_else(|| {
                        Capsule::of(limb, &chain_frame(sk, &self.work_pose, &self.chains[l], self.placement.at(t)))
                    }),
                }
            };
        }
    }

    /// The trial (as last made by [`PathCheck::trial`]) with the via
    /// point's arm model DOF `k` moved by `h` degrees.
    fn trial_moved(&mut self, k: usize, h: f64) -> Spline {
        self.key_values[self.slot][k] += h;
        let values: Vec<&[f64]> = self.key_values.iter().map(|v| v.as_slice()).collect();
        let moved = Spline::interpolate(&self.key_times, &values);
        self.key_values[self.slot][k] -= h;
        moved
    }
}

/// The via point's arm model DOF values in `pose`, padded to four.
fn place_via(arm: &Arm, pose: &[f64]) -> [f64; 4] {
    std::array::from_fn(|k| arm.dofs.get(k).map_or(0.0, |&d| pose[d]))
}

/// A bound on a distance's move with a little added for the rounding of
/// the distances it is compared with.
fn with_rounding(bound: f64) -> f64 {
    bound * (1.0 + 1e-6) + 1e-12
}
