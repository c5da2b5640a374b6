//! The path a via point makes (paper section 4.2; docs/method.md,
//! "Validity"): a candidate is valid only if, inserted as a keyframe at
//! TCol, the re-interpolated arm clears the obstacle between the
//! neighbouring keyframes and meets nothing it did not meet before.
//!
//! Inserting a keyframe whose value lies on the old spline leaves every
//! other DOF's spline exactly as it was (the clamped cubic interpolant is
//! unique, and the old one already passes through that point), so only the
//! corrected arm's model DOFs change: the check re-interpolates just those,
//! recomputes just the arm's joints, and compares each checked pair with the
//! animation before the correction at the same instants.

use crate::core::collision::{
    capsules_into, pair_distance_lower_bound, pair_separation, Capsule, Obstacle, Other, Pair,
};
use crate::core::kinematics::{forward_into, forward_subtree, Frames};
use crate::core::skeleton::{Arm, Skeleton};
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

/// What inserting a candidate would do to the path.
#[derive(Debug, Clone, PartialEq)]
pub enum PathVerdict {
    /// The arm clears the corrected obstacle between the neighbouring
    /// keyframes and meets nothing new anywhere.
    Clear,
    /// It does not.
    Collides {
        /// Which limb, what, when and how close: for the answer.
        reason: String,
        /// Whether the insertion at least shortens the corrected contact
        /// without any new collision (a partial correction).
        reduces: bool,
    },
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
    /// Exact distance queries made, for the answer's stats.
    pub queries: u64,
    /// Scratch.
    work_frames: Frames,
    work_caps: Vec<Capsule>,
    work_pose: Vec<f64>,
}

impl<'a> PathCheck<'a> {
    /// The check for a via point at `t_col` on `spline` (the animation before
    /// the correction), over the animation's `samples` and a grid about the
    /// via point. Keyframes within `same` seconds of `t_col` are replaced
    /// rather than added to.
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
    ) -> Self {
        let pairs: Vec<Pair> = pairs
            .iter()
            .copied()
            .filter(|p| arm.limbs.contains(&p.limb) || matches!(p.other, Other::Limb(b) if arm.limbs.contains(&b)))
            .collect();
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
        let lo = key_times[slot.saturating_sub(1)];
        let hi = key_times[(slot + 1).min(key_times.len() - 1)];
        let mut times: Vec<(f64, bool)> = samples.iter().map(|&s| (s, s > lo && s < hi)).collect();
        for k in 1..PATH_CHECK_GRID {
            let f = k as f64 / PATH_CHECK_GRID as f64;
            times.push((lo + (t_slot - lo) * f, true));
            times.push((t_slot + (hi - t_slot) * f, true));
        }
        times.push((t_slot, true));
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
            queries: 0,
            work_frames: Frames::new(sk),
            work_caps: Vec::new(),
            work_pose: vec![0.0; sk.dof_count],
        };
        for i in 0..this.times.len() {
            let q = spline.eval(this.times[i].0);
            let mut f = Frames::new(sk);
            forward_into(sk, &q, &mut f);
            let mut c = Vec::new();
            capsules_into(sk, &f, &mut c);
            let hits: Vec<bool> =
                (0..this.pairs.len()).map(|p| this.collides(this.pairs[p], &c, this.clearance)).collect();
            this.poses.push(q);
            this.frames.push(f);
            this.caps.push(c);
            this.before.push(hits);
        }
        this
    }

    /// Whether a pair is closer than `threshold`, bounding boxes first.
    fn collides(&mut self, pair: Pair, caps: &[Capsule], threshold: f64) -> bool {
        if pair_distance_lower_bound(&pair, caps, self.obstacles) >= threshold {
            return false;
        }
        self.queries += 1;
        pair_separation(&pair, caps, self.obstacles) < threshold
    }

    /// The verdict on inserting `pose` (a full pose; only the arm's model
    /// DOFs are read) at the via point.
    pub fn check(&mut self, pose: &[f64]) -> PathVerdict {
        let sk = self.sk;
        let arm = self.arm;
        self.key_values[self.slot] = arm.dofs.iter().map(|&d| pose[d]).collect();
        let values: Vec<&[f64]> = self.key_values.iter().map(|v| v.as_slice()).collect();
        let trial = Spline::interpolate(&self.key_times, &values);
        let mut arm_q = vec![0.0; arm.dofs.len()];
        let (mut corrected_before, mut corrected_after) = (0usize, 0usize);
        let mut first: Option<String> = None;
        let mut new_collision = false;
        for i in 0..self.times.len() {
            let (t, between) = self.times[i];
            trial.eval_into(t, &mut arm_q);
            self.work_pose.copy_from_slice(&self.poses[i]);
            for (k, &d) in arm.dofs.iter().enumerate() {
                self.work_pose[d] = arm_q[k];
            }
            self.work_frames.clone_from(&self.frames[i]);
            forward_subtree(sk, &self.work_pose, &mut self.work_frames, &arm.joints);
            self.work_caps.clone_from(&self.caps[i]);
            for &l in &arm.limbs {
                let limb = &sk.limbs[l];
                self.work_caps[l] = Capsule::of(limb, &self.work_frames.joint[limb.joint]);
            }
            let threshold =
                if t == self.t_slot { self.clearance } else { self.clearance * (1.0 + PATH_MARGIN_FRACTION) };
            for p in 0..self.pairs.len() {
                let pair = self.pairs[p];
                let caps = std::mem::take(&mut self.work_caps);
                let hit = self.collides(pair, &caps, threshold);
                let d = if hit { pair_separation(&pair, &caps, self.obstacles) } else { 0.0 };
                self.work_caps = caps;
                let corrected = between && pair.other == self.other;
                if corrected {
                    corrected_before += usize::from(self.before[i][p]);
                    corrected_after += usize::from(hit);
                }
                if hit && (corrected || !self.before[i][p]) {
                    new_collision |= !corrected;
                    if first.is_none() {
                        first = Some(format!(
                            "on the path: {} within {:.4} m of {} at t {:.3} s",
                            sk.limbs[pair.limb].name,
                            d,
                            self.name(&pair.other),
                            t
                        ));
                    }
                }
            }
        }
        match first {
            None => PathVerdict::Clear,
            Some(reason) => {
                PathVerdict::Collides { reason, reduces: !new_collision && corrected_after < corrected_before }
            }
        }
    }

    fn name(&self, other: &Other) -> &str {
        match other {
            Other::Obstacle(o) => &self.obstacles[*o].id,
            Other::Limb(l) => &self.sk.limbs[*l].name,
        }
    }
}
