//! What a path check that came out clear proved (see the parent module):
//! step 9 skips what it certified (docs/method.md §9).

use super::PathCheck;
use crate::core::collision::Pair;

/// What a [`PathCheck::check`] that came out clear proved of a via point's
/// motion: per checked pair, the instants between which it certified the
/// pair clear in continuous time (both ends checked). Step 9 need not prove
/// it again on the animation that keyframe makes.
#[derive(Debug, Clone, PartialEq)]
pub struct Certificate {
    /// The instants checked, seconds, ascending.
    pub times: Vec<f64>,
    /// The pairs checked: every pair that involves the corrected arm.
    pub pairs: Vec<Pair>,
    /// `[instant][pair]`: whether the pair was held to the clearance there.
    /// Between two instants where it was, the pair is certified.
    pub checked: Vec<Vec<bool>>,
}

impl Certificate {
    /// Per interval between two consecutive `samples`: whether `pair` is
    /// certified over all of it, i.e. it is one of the pairs checked, both
    /// ends are instants checked, and the pair was held to the clearance
    /// at every instant from the one to the other.
    pub fn covers(&self, pair: Pair, samples: &[f64]) -> Vec<bool> {
        let intervals = samples.len().saturating_sub(1);
        let Some(p) = self.pairs.iter().position(|&q| q == pair) else { return vec![false; intervals] };
        // unchecked[i]: instants before the i-th at which the pair was not held.
        let mut unchecked = Vec::with_capacity(self.times.len() + 1);
        unchecked.push(0usize);
        for row in &self.checked {
            unchecked.push(unchecked[unchecked.len() - 1] + usize::from(!row[p]));
        }
        let at = |t: f64| self.times.binary_search_by(|x| x.total_cmp(&t)).ok();
        samples
            .windows(2)
            .map(|w| match (at(w[0]), at(w[1])) {
                (Some(a), Some(b)) if a < b => unchecked[b + 1] == unchecked[a],
                _ => false,
            })
            .collect()
    }
}

impl PathCheck<'_> {
    /// What the check proved of `pose`'s path, if it came out clear (see
    /// [`Certificate`]).
    pub fn certificate(&self, pose: &[f64]) -> Option<Certificate> {
        let values: Vec<f64> = self.arm.dofs.iter().map(|&d| pose[d]).collect();
        let (_, checked) = self.cleared.iter().find(|(v, _)| *v == values)?;
        Some(Certificate {
            times: self.times.iter().map(|x| x.0).collect(),
            pairs: self.pairs.clone(),
            checked: checked.clone(),
        })
    }
}
