//! What the candidate search asks of a path and what it hears back (see
//! the parent module): the verdict, where a path failed, and the judge
//! [`PathCheck`] is.

use super::PathCheck;
use crate::core::collision::Pair;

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
        /// Where it failed, for the search to keep clear of (see
        /// [`PathCheck::watch`]).
        at: Option<Watch>,
    },
}

/// Where a path failed: what the search watches in later postures.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Watch {
    /// A pair came too close at an instant.
    Pair {
        /// The pair.
        pair: Pair,
        /// The instant, seconds.
        t: f64,
    },
    /// The arm's model DOF `k` left its limits.
    Limit {
        /// Index into the arm's model DOFs.
        k: usize,
    },
}

/// What the candidate search asks of the path a posture makes.
pub trait PathJudge {
    /// A quick, necessary condition of [`PathJudge::check`].
    fn quick(&mut self, pose: &[f64]) -> PathVerdict;
    /// The full verdict.
    fn check(&mut self, pose: &[f64]) -> PathVerdict;
    /// How far the path of `pose` falls short at each watched place,
    /// appended to `out`: metres inside the path's clearance for a pair,
    /// degrees past the limit for a DOF (negative where it holds).
    /// A pair surely short by less than `floor` metres may be given as a
    /// bound above its shortfall that is itself below `floor`.
    fn watch(&mut self, pose: &[f64], watches: &[Watch], floor: f64, out: &mut Vec<f64>);
    /// [`PathJudge::watch`]'s shortfalls at `pose`, each with how much it
    /// changes when the via point's arm model DOF `k` moves by `steps[k]`
    /// degrees (the differences of a Jacobian's forward differences). A
    /// pair whose shortfall stays at or below `floor` metres whatever the
    /// steps (where the caller's penalty is flat) gets differences of 0.
    fn watch_differences(
        &mut self,
        pose: &[f64],
        watches: &[Watch],
        steps: &[f64],
        floor: f64,
        out: &mut Vec<(f64, [f64; 4])>,
    );
    /// The places to watch for a failure at `w`: a pair at the checked
    /// instants about its instant too (a path pushed off at one instant
    /// comes closest at the next), a DOF as it is.
    fn around(&self, w: Watch) -> Vec<Watch>;
}

impl PathJudge for PathCheck<'_> {
    fn quick(&mut self, pose: &[f64]) -> PathVerdict {
        PathCheck::quick(self, pose)
    }
    fn check(&mut self, pose: &[f64]) -> PathVerdict {
        PathCheck::check(self, pose)
    }
    fn watch(&mut self, pose: &[f64], watches: &[Watch], floor: f64, out: &mut Vec<f64>) {
        PathCheck::watch(self, pose, watches, floor, out)
    }
    fn watch_differences(
        &mut self,
        pose: &[f64],
        watches: &[Watch],
        steps: &[f64],
        floor: f64,
        out: &mut Vec<(f64, [f64; 4])>,
    ) {
        PathCheck::watch_differences(self, pose, watches, steps, floor, out)
    }
    fn around(&self, w: Watch) -> Vec<Watch> {
        match w {
            Watch::Limit { .. } => vec![w],
            Watch::Pair { pair, t } => {
                let at = self.times.partition_point(|x| x.0 < t);
                let lo = at.saturating_sub(WATCHED_INSTANTS);
                let hi = (at + WATCHED_INSTANTS).min(self.times.len());
                let mut v: Vec<Watch> = self.times[lo..hi].iter().map(|&(t, _)| Watch::Pair { pair, t }).collect();
                if !v.contains(&w) {
                    v.push(w);
                }
                v
            }
        }
    }
}

/// A pair's failure is watched at this many checked instants on each side
/// of its own.
const WATCHED_INSTANTS: usize = 6;
