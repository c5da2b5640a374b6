//! Steps 4–7 for one dominant collision (paper section 4.2): at TCol, the
//! task, the candidate postures with their mobility, and the selection of
//! the via posture.

use crate::core::collision::{capsules_into, Obstacle, Other, Pair};
use crate::core::kinematics::forward_placed;
use crate::core::plan::candidates::{self, Status};
use crate::core::plan::detect::Interval;
use crate::core::plan::outcome::Correction;
use crate::core::plan::path::{Certificate, Motion, PathCheck, Sampled};
use crate::core::plan::{Planner, SAME_TIME_FRACTION};
use crate::core::skeleton::Arm;
use crate::core::spline::Spline;
use nalgebra::Isometry3;
use std::borrow::Cow;

impl Planner<'_> {
    /// Corrects `iv` at `t_col`: the correction's record, the full pose of
    /// the chosen posture and what its path check proved of the motion it
    /// makes. `None` when no candidate is valid.
    pub(super) fn correct(&mut self, spline: &Spline, iv: &Interval, t_col: f64) -> Option<Corrected> {
        let sk = self.sk;
        let opts = &self.scene.options;
        let arm_index = sk.arm_of_limb(iv.pair.limb).expect("pair limbs are arm limbs");
        let arm = &sk.arms[arm_index];
        let q_star = spline.eval(t_col);
        let frames = forward_placed(sk, &q_star, self.placement.at(t_col));
        let mut caps = Vec::new();
        capsules_into(sk, &frames, &mut caps);
        let task = self.task(spline, arm, iv.pair, t_col, &frames, &caps);

        // Every pair that involves this arm: what a candidate must keep clear.
        let arm_pairs: Vec<Pair> = self.pairs.iter().copied().filter(|p| involves(arm, p)).collect();
        // The search and its path checks run in the figure's own frame at
        // TCol: the obstacles and the placement over time are moved into
        // it, so the same scene placed anywhere in the world is searched on
        // the same numbers (an unplaced figure's, bit for bit as they are).
        let to_figure = frames.base.inverse();
        let local: Cow<[Obstacle]> = if frames.base == Isometry3::identity() {
            Cow::Borrowed(&self.scene.obstacles)
        } else {
            Cow::Owned(self.scene.obstacles.iter().map(|o| o.placed(&to_figure)).collect())
        };
        let placement = self.placement.relative_to(&frames.base);
        // Detection placed the figure at the samples in the world's frame:
        // where that is the search's, bit for bit, the path check starts
        // from those placements rather than making them again.
        let world = frames.base == Isometry3::identity()
            && self.samples.iter().all(|&t| placement.at(t) == self.placement.at(t));
        let setup = candidates::Setup {
            sk,
            arm,
            obstacles: &local,
            other: iv.pair.other,
            point: task.point,
            limb: task.extremity_limb,
            q_star: &q_star,
            velocity: to_figure.rotation * task.velocity,
            pairs: &arm_pairs,
            clearance: opts.clearance,
            proximity: opts.proximity,
            divergence_limit_deg: opts.divergence_limit_deg,
            deadline: opts.deadline,
        };
        let mut check = PathCheck::new(
            sk,
            arm,
            &local,
            &arm_pairs,
            iv.pair.other,
            opts.clearance,
            spline,
            &self.samples,
            t_col,
            SAME_TIME_FRACTION * self.span,
            Motion {
                placement: &placement,
                levers: &self.levers,
                root_levers: &self.root_levers,
                chains: &self.chains,
            },
            world.then(|| Sampled { placements: &self.sampled, moving: self.moving.as_deref() }),
        );
        let mut search = candidates::generate(&setup, &mut self.counters, &mut check);
        let selected = self.select(&mut search, arm_index, t_col, spline, &mut check);
        self.counters.queries += check.queries;
        let cands = search.candidates;
        tracing::debug!(
            t_col,
            limb = %sk.limbs[task.limb].name,
            task = ?task.point,
            candidates = cands.len(),
            valid = cands.iter().filter(|c| c.status == Status::Valid).count(),
            "correcting"
        );
        let selected = selected?;
        let pose = cands[selected].pose.clone();
        let certificate = check.certificate(&pose);
        let correction = Correction {
            time: t_col,
            arm: arm_index,
            limb: task.limb,
            other: iv.pair.other,
            task: task.point,
            interval: [iv.start, iv.end],
            selected,
            divergence_deg: cands[selected].divergence_deg.unwrap_or(0.0),
            evaluated: cands.len(),
            candidates: if opts.include_candidates { cands } else { Vec::new() },
        };
        Some(Corrected { correction, pose, certificate })
    }
}

/// A correction made: what [`Planner::correct`] returns.
pub(super) struct Corrected {
    pub correction: Correction,
    /// The via keyframe's full pose.
    pub pose: Vec<f64>,
    /// What the path check proved of the motion with that keyframe (`None`
    /// only if the chosen posture's path was never checked clear).
    pub certificate: Option<Certificate>,
}

/// Whether `pair` involves a limb of `arm`: a correction of the arm moves it.
pub(super) fn involves(arm: &Arm, pair: &Pair) -> bool {
    arm.limbs.contains(&pair.limb) || matches!(pair.other, Other::Limb(b) if arm.limbs.contains(&b))
}
