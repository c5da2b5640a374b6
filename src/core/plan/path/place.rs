//! Placing a trial's limbs at an instant, and the distances and reasons
//! read off them (see the parent module): the whole arm at a checked
//! instant, or only the limbs a pair's distance reads, along their own
//! chains, at any instant.

use super::PathCheck;
use crate::core::collision::{pair_distance_lower_bound, pair_separation, Capsule, Other, Pair};
use crate::core::kinematics::{chain_frame, forward_subtree};
use crate::core::skeleton::LimbId;
use crate::core::spline::Spline;

impl PathCheck<'_> {
    /// Writes the trial's arm DOFs at `t` into the scratch pose (the rest of
    /// which the caller has set).
    pub(super) fn trial_arm_into_pose(&mut self, trial: &Spline, t: f64) {
        let arm = self.arm;
        let mut arm_q = [0.0; 4];
        trial.eval_into(t, &mut arm_q[..arm.dofs.len()]);
        for (k, &d) in arm.dofs.iter().enumerate() {
            self.work_pose[d] = arm_q[k];
        }
    }

    /// Sets the scratch capsules to the trial at checked instant `i`: the
    /// arm's from its joints recomputed below the frame it hangs from, the
    /// other limbs the checked pairs read as they were (no other frame or
    /// capsule is read after it).
    pub(super) fn place(&mut self, trial: &Spline, i: usize, t: f64) {
        let sk = self.sk;
        let arm = self.arm;
        self.work_pose.copy_from_slice(&self.poses[i]);
        self.trial_arm_into_pose(trial, t);
        let before = &self.frames[i];
        self.work_frames.base = before.base;
        if let Some(&j) = self.above_shoulder.last() {
            self.work_frames.joint[j] = before.joint[j];
        }
        forward_subtree(sk, &self.work_pose, &mut self.work_frames, &arm.joints);
        for &l in &self.body_limbs {
            self.work_caps[l] = self.caps[i][l];
        }
        for &l in &arm.limbs {
            let limb = &sk.limbs[l];
            self.work_caps[l] = Capsule::of(limb, &self.work_frames.joint[limb.joint]);
        }
    }

    /// Sets the scratch capsules of `pair`'s limbs (only theirs: the pair's
    /// distance reads no other) to the trial at checked instant `i`: those
    /// the arm carries from the shoulder down, along their own chains from
    /// the frame above it, as [`PathCheck::place`] places them.
    pub(super) fn place_pair(&mut self, trial: &Spline, i: usize, t: f64, pair: Pair) {
        let sk = self.sk;
        let arm = self.arm;
        self.work_pose.copy_from_slice(&self.poses[i]);
        self.trial_arm_into_pose(trial, t);
        for l in pair_limbs(pair) {
            let chain = &self.chains[l];
            self.work_caps[l] = match chain.iter().position(|&j| j == arm.shoulder) {
                Some(from) => {
                    let frames = &self.frames[i];
                    let above = if from == 0 { frames.base } else { frames.joint[chain[from - 1]] };
                    Capsule::of(&sk.limbs[l], &chain_frame(sk, &self.work_pose, &chain[from..], above))
                }
                None => self.caps[i][l],
            };
        }
    }

    /// Sets the scratch capsules of `pair`'s limbs (only theirs: the pair's
    /// distance reads no other) to the trial at any time, each limb placed
    /// along its own chain from the placement, as forward kinematics of the
    /// whole figure would place it.
    pub(super) fn place_pair_at(&mut self, trial: &Spline, t: f64, pair: Pair) {
        let sk = self.sk;
        self.spline.eval_into(t, &mut self.work_pose);
        self.trial_arm_into_pose(trial, t);
        let base = self.placement.at(t);
        for l in pair_limbs(pair) {
            self.work_caps[l] = self.still_capsule(l).unwrap_or_else(|| {
                let iso = match (self.still_above, self.arm.limbs.contains(&l)) {
                    // The same fold from the frame it reaches above the shoulder.
                    (Some(above), true) => {
                        chain_frame(sk, &self.work_pose, &self.chains[l][self.above_shoulder.len()..], above)
                    }
                    _ => chain_frame(sk, &self.work_pose, &self.chains[l], base),
                };
                Capsule::of(&sk.limbs[l], &iso)
            });
        }
    }

    /// Limb `l`'s capsule when it is the same at every instant.
    pub(super) fn still_capsule(&self, l: LimbId) -> Option<Capsule> {
        self.still_limbs[l].then(|| self.caps[0][l])
    }

    /// A lower bound of the pair's distance at the scratch capsules: the
    /// bounding-box bound when it already clears `threshold`, else exact.
    pub(super) fn lower_bound(&mut self, pair: Pair, threshold: f64) -> f64 {
        let lb = pair_distance_lower_bound(&pair, &self.work_caps, self.obstacles);
        if lb >= threshold {
            return lb;
        }
        self.queries += 1;
        pair_separation(&pair, &self.work_caps, self.obstacles)
    }

    pub(super) fn hit_reason(&self, pair: Pair, d: f64, t: f64) -> String {
        format!(
            "on the path: {} within {:.4} m of {} at t {:.3} s",
            self.sk.limbs[pair.limb].name,
            d.max(-1.0),
            self.name(&pair.other),
            t
        )
    }

    pub(super) fn name(&self, other: &Other) -> &str {
        match other {
            Other::Obstacle(o) => &self.obstacles[*o].id,
            Other::Limb(l) => &self.sk.limbs[*l].name,
        }
    }
}

/// The limbs whose capsules a pair's distance reads.
pub(super) fn pair_limbs(pair: Pair) -> impl Iterator<Item = LimbId> {
    let other = match pair.other {
        Other::Limb(b) => Some(b),
        Other::Obstacle(_) => None,
    };
    std::iter::once(pair.limb).chain(other)
}
