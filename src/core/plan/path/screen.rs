//! Cheaper looks at a trial's path than the full check (see the parent
//! module): its distances at watched places, and a screen at the places of
//! earlier new collisions.

use super::{overshoot, PathCheck, PathVerdict, Watch, PATH_MARGIN_FRACTION};
use crate::core::collision::pair_separation;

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
            let threshold =
                if t == self.t_slot { self.clearance } else { self.clearance * (1.0 + PATH_MARGIN_FRACTION) };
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
    /// the correction already had.
    pub fn watch(&mut self, pose: &[f64], watches: &[Watch], out: &mut Vec<f64>) {
        if watches.is_empty() {
            return;
        }
        let trial = self.trial(pose);
        for w in watches {
            match *w {
                Watch::Pair { pair, t } => {
                    match self.times.iter().position(|x| x.0 == t) {
                        Some(i) => self.place_pair(&trial, i, t, pair),
                        None => self.place_pair_at(&trial, t, pair),
                    }
                    let threshold =
                        if t == self.t_slot { self.clearance } else { self.clearance * (1.0 + PATH_MARGIN_FRACTION) };
                    self.queries += 1;
                    out.push(threshold - pair_separation(&pair, &self.work_caps, self.obstacles));
                }
                Watch::Limit { k } => {
                    let (min, max, before) = self.limits[k];
                    out.push(overshoot(&trial, k, min, max).0 - before);
                }
            }
        }
    }
}
