//! The path a via point makes (paper section 4.2; docs/method.md,
//! "Validity"): a candidate is valid only if, inserted as a keyframe at
//! TCol, the re-interpolated arm clears the obstacle between the
//! neighbouring keyframes, meets nothing it did not meet before, and keeps
//! the arm within its DOF limits (no further outside them than before: a
//! via point that swings the arm past its limits is no way round the
//! obstacle).
//!
//! Inserting a keyframe whose value lies on the old spline leaves every
//! other DOF's spline exactly as it was (the clamped cubic interpolant is
//! unique, and the old one already passes through that point), so only the
//! corrected arm's model DOFs change: the check re-interpolates just those,
//! recomputes just the arm's joints, and compares each checked pair with the
//! animation before the correction at the same instants.

mod bounds;
mod certificate;
mod judge;
mod place;
mod screen;

use bounds::{max_speed, CERTIFY_DEPTH};
pub use certificate::Certificate;
pub use judge::{PathJudge, PathVerdict, Watch};

use crate::core::collision::{
    capsules_into, pair_distance_lower_bound, pair_separation, Capsule, Obstacle, Other, Pair,
};
use crate::core::kinematics::{forward_placed_into, forward_subtree, Frames};
use crate::core::placement::Placement;
use crate::core::plan::verify::certified_between;
use crate::core::skeleton::{Arm, DofId, JointId, LimbId, Skeleton, LIMIT_SLACK_DEG};
use crate::core::spline::Spline;

/// Grid steps on each side of the via point, between it and its
/// neighbouring keyframes: with the animation's own samples, enough that a
/// sparse `frames` still sees the path, and fine enough (an eighth of the
/// interval) to catch the swing of one cubic piece.
pub const PATH_CHECK_GRID: usize = 16;

/// Away from the via point itself, the path must keep this fraction of
/// `clearance` on top of it: the samples stand for the time between them,
/// and continuous verification certifies the full clearance only where the
/// samples leave it room to step. A tenth is a few steps of a fast arm.
pub const PATH_MARGIN_FRACTION: f64 = 0.1;

/// How far DOF `d` of `spline` leaves `[min, max]`, degrees (0 when it
/// stays inside), and between which keyframes it leaves them most: the
/// cubic's extremes inside each interval (its keyframes are in limits).
fn overshoot(spline: &Spline, d: usize, min: f64, max: f64) -> (f64, [f64; 2]) {
    let times = spline.times();
    let mut worst: (f64, [f64; 2]) = (0.0, [times[0], times[times.len() - 1]]);
    for seg in 0..spline.segments() {
        for (_, v) in spline.interior_extremes(seg, d) {
            let over = (v - max).max(min - v);
            if over > worst.0 {
                worst = (over, [times[seg], times[seg + 1]]);
            }
        }
    }
    worst
}

/// What moves a limb's points besides the corrected arm's DOFs, for the
/// speed bounds of the path's certificate.
#[derive(Debug, Clone, Copy)]
pub struct Motion<'a> {
    /// The figure's placement in the world over time.
    pub placement: &'a Placement,
    /// Per limb and DOF: the lever-arm bound of verification.
    pub levers: &'a [Vec<f64>],
    /// Per limb: its reach from the placement origin (see
    /// [`crate::core::plan::verify::root_lever_arms`]).
    pub root_levers: &'a [f64],
    /// Per limb: its joints from the root down (see
    /// [`crate::core::kinematics::chain`]), to place one limb alone.
    pub chains: &'a [Vec<JointId>],
}

/// The figure as detection placed it, for a path check in the world's
/// frame (see [`PathCheck::new`]).
#[derive(Debug, Clone, Copy)]
pub struct Sampled<'s> {
    /// At each sample: the frames and capsules.
    pub placements: &'s [(Frames, Vec<Capsule>)],
    /// The joints the animation moves, forward-kinematics order, when the
    /// placement stands still: every other joint's frame is the same at
    /// any instant as at the samples.
    pub moving: Option<&'s [JointId]>,
}

/// One correction's path check: the animation before it, at the instants
/// checked, and the keyframes a candidate is inserted among.
pub struct PathCheck<'a> {
    sk: &'a Skeleton,
    arm: &'a Arm,
    obstacles: &'a [Obstacle],
    /// The corrected contact's other side.
    other: Other,
    clearance: f64,
    /// Pairs that involve the arm: only they can change.
    pairs: Vec<Pair>,
    /// Instants checked, with whether each lies between the neighbours.
    times: Vec<(f64, bool)>,
    /// The via point's own instant (checked without the margin).
    t_slot: f64,
    /// Per instant: the pose, frames and capsules before the correction.
    poses: Vec<Vec<f64>>,
    frames: Vec<Frames>,
    caps: Vec<Vec<Capsule>>,
    /// Per instant and pair: whether it collided before the correction.
    before: Vec<Vec<bool>>,
    /// Keyframe times with the candidate's slot, and the arm's model DOF
    /// values at the others.
    key_times: Vec<f64>,
    key_values: Vec<Vec<f64>>,
    slot: usize,
    /// The via point's weight in the interpolant over time: the clamped
    /// cubic is linear in its keyframe values, so moving the via point's
    /// value of a DOF by δ moves that DOF by `basis(t)·δ` at `t`.
    basis: Spline,
    /// The joints above the shoulder, root first: where the arm hangs from.
    above_shoulder: Vec<JointId>,
    /// The animation before the correction (for the other DOFs' speeds).
    spline: Spline,
    /// The placement over time.
    placement: &'a Placement,
    /// Per limb and DOF: the lever-arm bound of verification.
    levers: &'a [Vec<f64>],
    /// Per limb: its joints from the root down.
    chains: &'a [Vec<JointId>],
    /// Per interval between checked instants and per limb: the speed bound
    /// (m/s) its points get from the DOFs outside the arm's model.
    other_speeds: Vec<Vec<f64>>,
    /// The same from the placement's motion (zero when it stands still):
    /// it moves limbs towards obstacles, never towards each other.
    root_speeds: Vec<Vec<f64>>,
    /// Per model DOF of the arm: its limits, and how far (degrees) the
    /// motion before the correction already leaves them.
    limits: Vec<(f64, f64, f64)>,
    /// Per model DOF of the arm: its joint, and the model DOFs on joints
    /// below it (they alone, with the DOFs outside the model, change how
    /// far the arm's points are from that joint).
    model_joints: Vec<JointId>,
    below: Vec<Vec<usize>>,
    /// Exact distance queries made, for the answer's stats.
    pub queries: u64,
    /// The arm's model DOF values of every posture whose path came out
    /// clear, with which pairs were checked at which instants.
    cleared: Vec<(Vec<f64>, Vec<Vec<bool>>)>,
    /// What the last watch placed, for the differences at the same pose.
    watched: screen::Watched,
    /// The limbs outside the arm that the checked pairs read.
    body_limbs: Vec<LimbId>,
    /// The frame the arm hangs from, when it is the same at every instant
    /// (the placement and every joint above the shoulder stand still).
    still_above: Option<nalgebra::Isometry3<f64>>,
    /// Per limb: whether its capsule is the same at every instant (none
    /// the arm carries).
    still_limbs: Vec<bool>,
    /// Scratch.
    work_frames: Frames,
    work_caps: Vec<Capsule>,
    work_pose: Vec<f64>,
}

impl<'a> PathCheck<'a> {
    /// The check for a via point at `t_col` on `spline` (the animation before
    /// the correction), over the animation's `samples` and a grid about the
    /// via point. Keyframes within `same` seconds of `t_col` are replaced
    /// rather than added to. `pairs` are the checked pairs that involve the
    /// arm: only they can change. `sampled`: the figure at each of
    /// `samples` (frames and capsules) as detection placed it, when the
    /// check's frame is the world's, so that those instants are not placed
    /// again; they must be what the check would compute, bit for bit.
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        sk: &'a Skeleton,
        arm: &'a Arm,
        obstacles: &'a [Obstacle],
        pairs: &[Pair],
        other: Other,
        clearance: f64,
        spline: &Spline,
        samples: &[f64],
        t_col: f64,
        same: f64,
        motion: Motion<'a>,
        sampled: Option<Sampled<'_>>,
    ) -> Self {
        let Motion { placement, levers, root_levers, chains } = motion;
        let pairs = pairs.to_vec();
        let mut body_limbs: Vec<LimbId> =
            pairs.iter().flat_map(|&p| place::pair_limbs(p)).filter(|l| !arm.limbs.contains(l)).collect();
        body_limbs.sort_unstable();
        body_limbs.dedup();
        let knots = spline.times();
        let mut key_times: Vec<f64> = knots.to_vec();
        let slot = match key_times.iter().position(|t| (t - t_col).abs() <= same) {
            Some(k) => k,
            None => {
                let at = key_times.partition_point(|&t| t < t_col);
                key_times.insert(at, t_col);
                at
            }
        };
        let t_slot = key_times[slot];
        let key_values: Vec<Vec<f64>> = key_times
            .iter()
            .map(|&t| {
                let q = spline.eval(t);
                arm.dofs.iter().map(|&d| q[d]).collect()
            })
            .collect();
        let unit: Vec<[f64; 1]> = (0..key_times.len()).map(|k| [f64::from(u8::from(k == slot))]).collect();
        let basis = Spline::interpolate(&key_times, &unit.iter().map(|v| &v[..]).collect::<Vec<_>>());
        let lo = key_times[slot.saturating_sub(1)];
        let hi = key_times[(slot + 1).min(key_times.len() - 1)];
        let mut times: Vec<(f64, bool)> = samples.iter().map(|&s| (s, s > lo && s < hi)).collect();
        for k in 1..PATH_CHECK_GRID {
            let f = k as f64 / PATH_CHECK_GRID as f64;
            times.push((lo + (t_slot - lo) * f, true));
            times.push((t_slot + (hi - t_slot) * f, true));
        }
        times.push((t_slot, true));
        times.sort_by(|a, b| a.0.total_cmp(&b.0));
        times.dedup_by(|a, b| a.0 == b.0);
        let mut this = Self {
            sk,
            arm,
            obstacles,
            other,
            clearance,
            pairs,
            times,
            t_slot,
            poses: Vec::new(),
            frames: Vec::new(),
            caps: Vec::new(),
            before: Vec::new(),
            key_times,
            key_values,
            slot,
            basis,
            above_shoulder: {
                let chain = arm.limbs.first().map_or(&[][..], |&l| &chains[l][..]);
                chain[..chain.iter().position(|&j| j == arm.shoulder).unwrap_or(0)].to_vec()
            },
            spline: spline.clone(),
            placement,
            levers,
            chains,
            other_speeds: Vec::new(),
            model_joints: arm.dofs.iter().map(|&d| sk.dof_owner(d).0).collect(),
            below: Vec::new(),
            root_speeds: Vec::new(),
            limits: arm
                .dofs
                .iter()
                .map(|&d| {
                    let (j, k) = sk.dof_owner(d);
                    let dof = &sk.joints[j].dofs[k];
                    (dof.min_deg, dof.max_deg, overshoot(spline, d.index(), dof.min_deg, dof.max_deg).0)
                })
                .collect(),
            queries: 0,
            cleared: Vec::new(),
            watched: screen::Watched::default(),
            body_limbs,
            still_above: None,
            still_limbs: vec![false; sk.limbs.len()],
            work_frames: Frames::new(sk),
            work_caps: Vec::new(),
            work_pose: vec![0.0; sk.dof_count],
        };
        this.below = this
            .model_joints
            .iter()
            .map(|&j| {
                (0..arm.dofs.len())
                    .filter(|&k| {
                        let mut at = sk.joints[this.model_joints[k]].parent;
                        while let Some(a) = at {
                            if a == j {
                                return true;
                            }
                            at = sk.joints[a].parent;
                        }
                        false
                    })
                    .collect()
            })
            .collect();
        // The DOFs outside the arm's model that move at all: the others add
        // nothing to any bound (a sum over these alone is the same sum).
        let others: Vec<usize> = (0..sk.dof_count)
            .filter(|d| {
                !arm.dofs.contains(&DofId(*d)) && (0..spline.segments()).any(|seg| spline.max_speed(seg, *d) > 0.0)
            })
            .collect();
        this.other_speeds = (0..this.times.len().saturating_sub(1))
            .map(|i| {
                let (ta, tb) = (this.times[i].0, this.times[i + 1].0);
                let dof_speed: Vec<f64> = others.iter().map(|&d| max_speed(spline, d, ta, tb).to_radians()).collect();
                levers.iter().map(|lev| others.iter().zip(&dof_speed).map(|(&d, v)| lev[d] * v).sum()).collect()
            })
            .collect();
        let moving = placement.is_moving();
        this.root_speeds = (0..this.times.len().saturating_sub(1))
            .map(|i| {
                let (lin, ang) =
                    if moving { placement.speeds(this.times[i].0, this.times[i + 1].0) } else { (0.0, 0.0) };
                root_levers.iter().map(|r| lin + ang * r).collect()
            })
            .collect();
        let sampled = sampled.filter(|known| known.placements.len() == samples.len());
        for i in 0..this.times.len() {
            let t = this.times[i].0;
            let q = spline.eval(t);
            let known = sampled.map(|k| k.placements);
            let (f, c) = match (known.zip(samples.iter().position(|&s| s == t)), sampled) {
                (Some((known, s)), _) => known[s].clone(),
                // Between the samples, only the joints the animation moves.
                (None, Some(Sampled { placements: [(f0, c0), ..], moving: Some(moving) })) => {
                    let (mut f, mut c) = (f0.clone(), c0.clone());
                    forward_subtree(sk, &q, &mut f, moving);
                    for (l, limb) in sk.limbs.iter().enumerate() {
                        if moving.contains(&limb.joint) {
                            c[l] = Capsule::of(limb, &f.joint[limb.joint]);
                        }
                    }
                    (f, c)
                }
                _ => {
                    let mut f = Frames::new(sk);
                    forward_placed_into(sk, &q, placement.at(t), &mut f);
                    let mut c = Vec::new();
                    capsules_into(sk, &f, &mut c);
                    (f, c)
                }
            };
            let hits: Vec<bool> = (0..this.pairs.len())
                .map(|p| {
                    let pair = this.pairs[p];
                    pair_distance_lower_bound(&pair, &c, this.obstacles) < this.clearance && {
                        this.queries += 1;
                        pair_separation(&pair, &c, this.obstacles) < this.clearance
                    }
                })
                .collect();
            this.poses.push(q);
            this.frames.push(f);
            this.caps.push(c);
            this.before.push(hits);
        }
        // Every limb's capsule, for the midpoints that place only a pair's.
        this.work_caps.clone_from(&this.caps[0]);
        // What the animation leaves still is placed at any instant as at
        // the first: the arm's frame above the shoulder, the still limbs.
        if let Some(moving) = sampled.and_then(|k| k.moving) {
            // (Not the limbs the arm carries, however still before: a trial moves them.)
            this.still_limbs = (0..sk.limbs.len())
                .map(|l| !moving.contains(&sk.limbs[l].joint) && !chains[l].contains(&arm.shoulder))
                .collect();
            if !this.above_shoulder.iter().any(|j| moving.contains(j)) {
                this.still_above = Some(match this.above_shoulder.last() {
                    Some(&j) => this.frames[0].joint[j],
                    None => this.frames[0].base,
                });
            }
        }
        this
    }

    /// Whether the arm's motion `trial` (its model DOFs re-interpolated with
    /// the via point) leaves a DOF's limits by more than the motion before
    /// the correction did — anywhere: the spline is C2, so a keyframe bends
    /// the intervals beyond its neighbours too. A via point that swings the
    /// arm past its limits is no way round the obstacle, even where it
    /// clears it.
    fn leaves_limits(&self, trial: &Spline) -> Option<PathVerdict> {
        for (k, &(min, max, before)) in self.limits.iter().enumerate() {
            let (over, [lo, hi]) = overshoot(trial, k, min, max);
            if over > before + LIMIT_SLACK_DEG {
                let (j, i) = self.sk.dof_owner(self.arm.dofs[k]);
                return Some(PathVerdict::Collides {
                    reason: format!(
                        "on the path: {}.{} leaves [{}, {}] by {:.1}° between t = {:.4} and {:.4}",
                        self.sk.joints[j].name, self.sk.joints[j].dofs[i].name, min, max, over, lo, hi
                    ),
                    reduces: false,
                    at: Some(Watch::Limit { k }),
                });
            }
        }
        None
    }

    /// The arm's model DOFs re-interpolated with `pose` (a full pose) at the
    /// via point.
    fn trial(&mut self, pose: &[f64]) -> Spline {
        self.key_values[self.slot] = self.arm.dofs.iter().map(|&d| pose[d]).collect();
        let values: Vec<&[f64]> = self.key_values.iter().map(|v| v.as_slice()).collect();
        Spline::interpolate(&self.key_times, &values)
    }

    /// A quick, necessary condition of [`PathCheck::check`] for the search:
    /// the arm against the corrected obstacle only, at the instants between
    /// the neighbouring keyframes, no certificate. A `Collides` here is a
    /// `Collides` of the full check; a `Clear` still needs it.
    pub fn quick(&mut self, pose: &[f64]) -> PathVerdict {
        let trial = self.trial(pose);
        if let Some(verdict) = self.leaves_limits(&trial) {
            return verdict;
        }
        for i in 0..self.times.len() {
            let (t, between) = self.times[i];
            if !between || t == self.t_slot {
                continue;
            }
            self.place(&trial, i, t);
            let threshold = self.clearance * (1.0 + PATH_MARGIN_FRACTION);
            for p in 0..self.pairs.len() {
                let pair = self.pairs[p];
                if pair.other != self.other {
                    continue;
                }
                let d = self.lower_bound(pair, threshold);
                if d < threshold {
                    return PathVerdict::Collides {
                        reason: self.hit_reason(pair, d, t),
                        reduces: false,
                        at: Some(Watch::Pair { pair, t }),
                    };
                }
            }
        }
        PathVerdict::Clear
    }

    /// The verdict on inserting `pose` (a full pose; only the arm's model
    /// DOFs are read) at the via point: first at the instants checked (with
    /// [`PATH_MARGIN_FRACTION`] away from the via point), then — only for a
    /// path that passes there — certified in continuous time between them,
    /// as step 9 will verify it, so that a chosen via point is not followed
    /// by a second correction of the same contact.
    pub fn check(&mut self, pose: &[f64]) -> PathVerdict {
        let arm = self.arm;
        let trial = self.trial(pose);
        if let Some(verdict) = self.leaves_limits(&trial) {
            return verdict;
        }
        let (mut corrected_before, mut corrected_after) = (0usize, 0usize);
        let mut first: Option<(String, Watch)> = None;
        let mut new_collision = false;
        // Per instant and pair: a lower bound of the distance, or None where
        // the pair may collide (it did before the correction).
        let mut bounds: Vec<Vec<Option<f64>>> = Vec::with_capacity(self.times.len());
        // Per instant, arm limb and model DOF: how far the limb's farthest
        // point is from the DOF's joint (see `arm_speed_bound`).
        let mut reach: Vec<f64> = Vec::with_capacity(self.times.len() * arm.limbs.len() * arm.dofs.len());
        for i in 0..self.times.len() {
            let (t, between) = self.times[i];
            self.place(&trial, i, t);
            self.reach_into(&mut reach);
            let threshold = self.threshold_at(t);
            let mut row = Vec::with_capacity(self.pairs.len());
            for p in 0..self.pairs.len() {
                let pair = self.pairs[p];
                let d = self.lower_bound(pair, threshold);
                let hit = d < threshold;
                let corrected = between && pair.other == self.other;
                if corrected {
                    corrected_before += usize::from(self.before[i][p]);
                    corrected_after += usize::from(hit);
                }
                let checked = corrected || !self.before[i][p];
                if hit && checked {
                    new_collision |= !corrected;
                    if first.is_none() {
                        first = Some((self.hit_reason(pair, d, t), Watch::Pair { pair, t }));
                    }
                }
                row.push(checked.then_some(d));
            }
            bounds.push(row);
            // A new collision settles the verdict: it collides, and is no
            // partial correction, whatever the later instants hold.
            if new_collision {
                break;
            }
        }
        if let Some((reason, at)) = first {
            return PathVerdict::Collides {
                reason,
                reduces: !new_collision && corrected_after < corrected_before,
                at: Some(at),
            };
        }
        let speeds = self.speeds(&trial, &reach);
        for p in 0..self.pairs.len() {
            let pair = self.pairs[p];
            for (i, w) in bounds.windows(2).enumerate() {
                let (Some(da), Some(db)) = (w[0][p], w[1][p]) else { continue };
                let (ta, tb) = (self.times[i].0, self.times[i + 1].0);
                let speed = speeds[i][pair.limb]
                    + match pair.other {
                        Other::Limb(b) => speeds[i][b],
                        Other::Obstacle(_) => self.root_speeds[i][pair.limb],
                    };
                // Most intervals certify at once: no call for them.
                if certified_between(da, db, speed * (tb - ta), self.clearance) {
                    continue;
                }
                if let Some((t, d)) = self.certify(&trial, pair, speed, (ta, da), (tb, db), CERTIFY_DEPTH) {
                    let reason = if d < self.clearance {
                        self.hit_reason(pair, d, t)
                    } else {
                        format!(
                            "on the path: {} not certified clear of {} near t {:.3} s ({:.4} m there)",
                            self.sk.limbs[pair.limb].name,
                            self.name(&pair.other),
                            t,
                            d
                        )
                    };
                    return PathVerdict::Collides { reason, reduces: false, at: Some(Watch::Pair { pair, t }) };
                }
            }
        }
        let checked = bounds.iter().map(|row| row.iter().map(Option::is_some).collect()).collect();
        self.cleared.push((self.key_values[self.slot].clone(), checked));
        PathVerdict::Clear
    }
}

#[cfg(test)]
mod tests;
