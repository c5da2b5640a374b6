//! Step 7 (paper sections 4.2, 5.3; docs/contract.md §3): which valid
//! candidate becomes the via point. "The most stable position of the arm is
//! used to create an intermediate keyframe": with `caution` 1 the smallest
//! divergence; with `divergence_limit_deg` the first candidate at or under
//! it ("depending on time and precision constraints, the user can specify
//! the tolerable divergence limit"); with `caution` below 1 a blend with the
//! inertia-weighted path length, the "assertive" criterion of section 5.3.
//! Near-equal scores go to the candidate closest to q*, then to generation
//! order.

use crate::core::kinematics::forward;
use crate::core::mobility::inertia;
use crate::core::plan::candidates::{mark_path, Candidate, PathState, Search, Status, WORST_DIVERGENCE_DEG};
use crate::core::plan::path::{PathCheck, PathVerdict, Watch};
use crate::core::plan::Planner;
use crate::core::skeleton::ArmId;
use crate::core::spline::Spline;
use nalgebra::DVector;

/// Scores closer than this (relative to their size) are ties: far below any
/// divergence difference a viewer could see, far above rounding.
const SCORE_TIE: f64 = 1e-12;

/// At most this many ranked candidates get a path check at selection.
const PATH_CHECKS: usize = 160;

/// Places of new collisions selection remembers to screen the next paths
/// at, the latest kept: candidates ranked next to each other are alike, and
/// their paths tend to fail where the last ones did. Each costs one
/// exact distance of one pair at one instant, against the full check's
/// every pair at every instant.
const SCREENS: usize = 8;

/// A path-length normaliser never below this (m·kg^½): keeps the blend
/// finite when every candidate sits on q* itself.
const MIN_PATH_SCALE: f64 = 1e-12;

/// The selection rule's parameters.
#[derive(Debug, Clone, Copy)]
pub struct Rule {
    /// 1 = most stable; towards 0 the path length counts.
    pub caution: f64,
    /// Accept the first candidate at or under this divergence.
    pub divergence_limit_deg: Option<f64>,
}

/// The valid candidates in order of preference under `rule`. `path` gives
/// the path length of candidate `i` (only called when `caution` < 1).
pub fn rank(cands: &[Candidate], rule: Rule, path: &mut dyn FnMut(usize) -> f64) -> Vec<usize> {
    let valid: Vec<usize> = (0..cands.len()).filter(|&i| cands[i].status == Status::Valid).collect();
    rank_among(cands, valid, rule, path)
}

/// [`rank`] over a given set of candidates.
pub fn rank_among(
    cands: &[Candidate],
    valid: Vec<usize>,
    rule: Rule,
    path: &mut dyn FnMut(usize) -> f64,
) -> Vec<usize> {
    let stability = |i: usize| cands[i].theta() / WORST_DIVERGENCE_DEG;
    match rule.divergence_limit_deg {
        // The first acceptable in generation order, then the rest by stability.
        Some(limit) if rule.caution >= 1.0 => {
            let mut under: Vec<usize> = valid.iter().copied().filter(|&i| cands[i].theta() <= limit).collect();
            let mut over: Vec<usize> = valid.iter().copied().filter(|&i| cands[i].theta() > limit).collect();
            sort_by_score(cands, &mut over, &stability);
            under.extend(over);
            under
        }
        limit => {
            let mut pool: Vec<usize> = match limit {
                Some(l) if valid.iter().any(|&i| cands[i].theta() <= l) => {
                    valid.iter().copied().filter(|&i| cands[i].theta() <= l).collect()
                }
                _ => valid,
            };
            if rule.caution >= 1.0 {
                sort_by_score(cands, &mut pool, &stability);
            } else {
                let paths: Vec<(usize, f64)> = pool.iter().map(|&i| (i, path(i))).collect();
                let max = paths.iter().map(|p| p.1).fold(0.0, f64::max).max(MIN_PATH_SCALE);
                let caution = rule.caution;
                let score = |i: usize| {
                    let p = paths.iter().find(|p| p.0 == i).map_or(0.0, |p| p.1);
                    caution * stability(i) + (1.0 - caution) * p / max
                };
                sort_by_score(cands, &mut pool, &score);
            }
            pool
        }
    }
}

/// Sorts candidate indices by score; near-equal scores by deviation from
/// q*, then index.
fn sort_by_score(cands: &[Candidate], pool: &mut [usize], score: &dyn Fn(usize) -> f64) {
    // By score, then each run of near-equal scores (each within the tie of
    // the run's first) by deviation and index: a total order, which a
    // comparison with a tolerance is not.
    pool.sort_by(|&a, &b| score(a).total_cmp(&score(b)).then(a.cmp(&b)));
    let mut start = 0;
    while start < pool.len() {
        let s0 = score(pool[start]);
        let mut end = start + 1;
        while end < pool.len() && {
            let s = score(pool[end]);
            (s - s0).abs() <= SCORE_TIE * (1.0 + s.abs().max(s0.abs()))
        } {
            end += 1;
        }
        pool[start..end].sort_by(|&a, &b| cands[a].deviation.total_cmp(&cands[b].deviation).then(a.cmp(&b)));
        start = end;
    }
}

impl Planner<'_> {
    /// The chosen candidate (step 7): with a divergence limit, the first
    /// acceptable one the search stopped at (its path already certified);
    /// otherwise the best-ranked by
    /// [`rank`] whose path clears — candidates ranked above it get their
    /// path checked and, failing, the status `path_collides`, so the answer
    /// says why each was passed over. When no path clears, the best-ranked
    /// partial correction (its path still touches the obstacle but the
    /// contact is shorter and nothing new is hit): the loop then corrects
    /// what remains. `None` when there is neither.
    pub(super) fn select(
        &self,
        search: &mut Search,
        arm_index: ArmId,
        t_col: f64,
        spline: &Spline,
        check: &mut PathCheck,
    ) -> Option<usize> {
        // With a divergence limit the search certified the one it stopped at.
        if let Some(i) = search.accepted {
            return Some(i);
        }
        let opts = &self.scene.options;
        let rule = Rule { caution: opts.caution, divergence_limit_deg: opts.divergence_limit_deg };
        let cands = &mut search.candidates;
        let ranked = rank(cands, rule, &mut |i| self.path_length(arm_index, &cands[i].pose, t_col, spline));
        // Passed over on the quick check alone: whether each would be a
        // partial correction is asked only if one is needed.
        let mut quick_failed = Vec::new();
        // Where the last full checks found a new collision: a path too close
        // at one of them is passed over at that (see `PathCheck::screen`).
        let mut screens: Vec<Watch> = Vec::new();
        for &i in ranked.iter().take(PATH_CHECKS) {
            if self.expired() {
                return None;
            }
            let verdict = match cands[i].path {
                PathState::Clear => return Some(i),
                PathState::Collides { .. } => continue,
                // A path the quick check already fails is passed over at
                // that; the full one certifies the rest.
                PathState::Unchecked | PathState::Promising => match check.quick(&cands[i].pose) {
                    PathVerdict::Clear => match check.screen(&cands[i].pose, &screens) {
                        Some(verdict) => verdict,
                        None => {
                            let verdict = check.check(&cands[i].pose);
                            if let Some(w) = check.new_collision_at(&verdict) {
                                if !screens.contains(&w) {
                                    if screens.len() == SCREENS {
                                        screens.remove(0);
                                    }
                                    screens.push(w);
                                }
                            }
                            verdict
                        }
                    },
                    failed => {
                        quick_failed.push(i);
                        failed
                    }
                },
            };
            if mark_path(&mut cands[i], verdict) {
                return Some(i);
            }
        }
        // No path clears: only the full check tells a partial correction.
        for i in quick_failed {
            if self.expired() {
                return None;
            }
            let verdict = check.check(&cands[i].pose);
            mark_path(&mut cands[i], verdict);
        }
        let partial: Vec<usize> = (0..cands.len())
            .filter(|&i| cands[i].path == PathState::Collides { reduces: true } && cands[i].divergence_deg.is_some())
            .collect();
        rank_among(cands, partial, rule, &mut |i| self.path_length(arm_index, &cands[i].pose, t_col, spline))
            .first()
            .copied()
    }

    /// Inertia-weighted joint-space length K0 → candidate → K1 over the
    /// arm's model DOFs (ds² = dqᵀ I dq, I at each leg's midpoint): a
    /// minimum-energy proxy for the assertive criterion (paper 5.3, 6).
    fn path_length(&self, arm_index: ArmId, cand: &[f64], t_col: f64, spline: &Spline) -> f64 {
        let sk = self.sk;
        let arm = &sk.arms[arm_index];
        let times = spline.times();
        let k0 = times.iter().rev().find(|&&t| t < t_col).copied().unwrap_or(times[0]);
        let k1 = times.iter().find(|&&t| t > t_col).copied().unwrap_or(times[times.len() - 1]);
        let leg = |a: &[f64], b: &[f64]| {
            let mid: Vec<f64> = a.iter().zip(b).map(|(x, y)| 0.5 * (x + y)).collect();
            let i = inertia(sk, arm, &forward(sk, &mid));
            let dq = DVector::from_iterator(arm.dofs.len(), arm.dofs.iter().map(|&d| (b[d] - a[d]).to_radians()));
            (dq.transpose() * i * &dq)[(0, 0)].max(0.0).sqrt()
        };
        let (p0, p1) = (spline.eval(k0), spline.eval(k1));
        leg(&p0, cand) + leg(cand, &p1)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Point3;

    fn cand(status: Status, theta: Option<f64>, deviation: f64) -> Candidate {
        Candidate {
            pose: vec![],
            status,
            reason: None,
            distance: 0.02,
            divergence_deg: theta,
            ellipsoid: None,
            eigenvalues: None,
            target: Point3::origin(),
            deviation,
            path: PathState::Unchecked,
            shortfall: 0.0,
        }
    }

    const CAUTIOUS: Rule = Rule { caution: 1.0, divergence_limit_deg: None };
    fn no_path(_: usize) -> f64 {
        panic!("the cautious rule needs no path length")
    }

    #[test]
    fn the_most_stable_valid_candidate_comes_first_and_invalid_ones_never() {
        let c = vec![
            cand(Status::Valid, Some(30.0), 0.1),
            cand(Status::Collides, None, 0.0),
            cand(Status::Valid, Some(4.0), 0.5),
            cand(Status::TooFar, None, 0.0),
            cand(Status::Valid, Some(12.0), 0.2),
        ];
        assert_eq!(rank(&c, CAUTIOUS, &mut no_path), vec![2, 4, 0]);
        assert!(rank(&[cand(Status::JointLimit, None, 0.0)], CAUTIOUS, &mut no_path).is_empty());
    }

    #[test]
    fn a_divergence_limit_takes_the_first_acceptable_in_generation_order() {
        let c = vec![
            cand(Status::Valid, Some(30.0), 0.1),
            cand(Status::Valid, Some(9.0), 0.2),
            cand(Status::Valid, Some(2.0), 0.3),
            cand(Status::Valid, Some(25.0), 0.4),
        ];
        let rule = Rule { caution: 1.0, divergence_limit_deg: Some(10.0) };
        // 1 and 2 are acceptable: 1 first (generated first), though 2 is more stable.
        assert_eq!(rank(&c, rule, &mut no_path), vec![1, 2, 3, 0]);
    }

    #[test]
    fn equal_divergences_go_to_the_candidate_nearest_q_star_then_to_order() {
        let c = vec![
            cand(Status::Valid, Some(5.0), 0.4),
            cand(Status::Valid, Some(5.0), 0.1),
            cand(Status::Valid, Some(5.0), 0.1),
        ];
        assert_eq!(rank(&c, CAUTIOUS, &mut no_path), vec![1, 2, 0]);
    }

    #[test]
    fn caution_blends_stability_with_the_path_length() {
        // Candidate 0: stable, long path; 1: unstable, short path.
        let c = vec![cand(Status::Valid, Some(0.0), 0.0), cand(Status::Valid, Some(45.0), 0.0)];
        let path = |i: usize| if i == 0 { 2.0 } else { 1.0 };
        // Scores: caution·θ/90 + (1 − caution)·path/max.
        // caution 1 → 0 then 0.5: stable first.
        assert_eq!(rank(&c, CAUTIOUS, &mut no_path), vec![0, 1]);
        // caution 0 → 1.0 vs 0.5: the short path first.
        assert_eq!(rank(&c, Rule { caution: 0.0, divergence_limit_deg: None }, &mut |i| path(i)), vec![1, 0]);
        // caution 0.6 → 0.4 vs 0.3 + 0.2 = 0.5: stable first again.
        assert_eq!(rank(&c, Rule { caution: 0.6, divergence_limit_deg: None }, &mut |i| path(i)), vec![0, 1]);
        // caution 0.4 → 0.6 vs 0.2 + 0.3 = 0.5: the short path.
        assert_eq!(rank(&c, Rule { caution: 0.4, divergence_limit_deg: None }, &mut |i| path(i)), vec![1, 0]);
    }
}
