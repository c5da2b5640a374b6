//! Lazy path certification of the descents' results (see the parent
//! module and `descent`): paths are checked only at the end, best first —
//! a descent's most stable valid iterate; where its path fails, a
//! re-descent watching where; where that clears nothing, a bisection back
//! along the descent (and between the last iterate that clears and the
//! first that does not) for the most stable one whose path clears.

use super::descent::Descended;
use super::*;

/// Re-descents of one run, each watching one more place where the path
/// of its best failed.
const REDESCENTS: usize = 4;

/// A re-descent whose end still fails at a watched place weighs the
/// watched penalties this many times more on the next: a penalty's optimum
/// sits inside its constraint by about the divergence's gradient over the
/// weight, so a tight one needs a heavier weight.
const WATCH_WEIGHT_GROWTH: f64 = 10.0;

/// The heaviest weight on the watched places: a millimetre then weighs as
/// much as a divergence of about 3,000°, far past any trade.
const MAX_WATCH_WEIGHT: f64 = 1000.0;

/// Halvings of the joint-space segment between the last iterate of a
/// descent whose path clears and the first that does not: an eighth of a
/// step.
const SEGMENT_HALVINGS: usize = 3;

/// A run's certification as it goes (see [`Generator::certify_runs`]).
struct Certifying {
    /// The first descent.
    run: Vec<usize>,
    /// The latest descent: the first, then each re-descent's.
    tail: Vec<usize>,
    /// The places watched, and the weight of their penalties.
    watches: Vec<Watch>,
    weight: f64,
    /// Re-descents so far.
    redescents: usize,
}

impl Certifying {
    fn new(run: Vec<usize>) -> Self {
        Certifying { tail: run.clone(), run, watches: Vec::new(), weight: 1.0, redescents: 0 }
    }
}

impl Generator<'_, '_, '_> {
    /// Certifies the descents' results, most stable first, until none left
    /// could beat the best certified. A run's best valid iterate is checked;
    /// where its path fails at a pair and an instant (or a DOF limit), that
    /// place is watched from then on, as a penalty, by a re-descent from
    /// there ([`REDESCENTS`] at most). Where that does not clear either,
    /// the most advanced iterate of the first descent whose path clears, by
    /// bisection along it and then between it and the first that does not.
    /// Whether one clears. `known`: the verdicts of runs certified already,
    /// by their start.
    pub(super) fn certify_runs(
        &mut self,
        runs: Vec<Vec<usize>>,
        dofs: &[DofId],
        known: &HashMap<usize, Option<(usize, bool)>>,
    ) -> Descended {
        let mut best: Option<(f64, bool)> = None;
        let record = |this: &Self, best: &mut Option<(f64, bool)>, result: Option<(usize, bool)>| {
            if let Some((found, optimum)) = result {
                let t = objective(&this.out[found]);
                if best.is_none_or(|b| t < b.0) {
                    *best = Some((t, optimum));
                }
            }
        };
        let mut open: Vec<Certifying> = Vec::new();
        for run in runs {
            if self.best_valid(&run).is_none() {
                continue;
            }
            match known.get(&run[0]) {
                Some(&result) => record(self, &mut best, result),
                None => open.push(Certifying::new(run)),
            }
        }
        // Best first: one step of the run whose most stable posture is the
        // most stable of all, until none left could beat the best certified.
        // A run whose re-descents push it off its optimum waits while
        // another's reach is better.
        while !self.stop() {
            let Some((k, reach)) = open
                .iter()
                .enumerate()
                .map(|(k, c)| (k, self.reach(c)))
                .min_by(|a, b| a.1.total_cmp(&b.1).then(a.0.cmp(&b.0)))
            else {
                break;
            };
            if best.is_some_and(|b| b.0 <= reach) {
                break;
            }
            if let Some(result) = self.step(&mut open[k], dofs) {
                open.remove(k);
                record(self, &mut best, result);
            }
        }
        match best {
            None => Descended::Nothing,
            Some((_, true)) => Descended::Optimum,
            Some((_, false)) => Descended::Bisected,
        }
    }

    /// How stable a run's certified posture could be: its latest descent's
    /// most stable valid posture, else where it ended.
    fn reach(&self, c: &Certifying) -> f64 {
        self.best_valid(&c.tail).or(c.tail.last().copied()).map_or(f64::INFINITY, |i| objective(&self.out[i]))
    }

    /// One run's certified posture, if any, all steps at once.
    pub(super) fn certify_run(&mut self, run: &[usize], dofs: &[DofId]) -> Option<(usize, bool)> {
        let mut c = Certifying::new(run.to_vec());
        loop {
            if let Some(result) = self.step(&mut c, dofs) {
                return result;
            }
        }
    }

    /// One step of a run's certification (see [`Generator::certify_runs`]):
    /// the path check of its latest descent's end, and on failure a
    /// re-descent watching where it failed; its verdict once it has one.
    fn step(&mut self, c: &mut Certifying, dofs: &[DofId]) -> Option<Option<(usize, bool)>> {
        // The descent's end, where its path is known to fail (it then goes
        // on from there), else its most stable valid iterate.
        let last = c.tail.last().copied().filter(|i| self.failed_at.contains_key(i));
        let Some(end) = last.or_else(|| self.best_valid(&c.tail)) else {
            return Some(self.back_along(&c.run));
        };
        let verdict = match self.out[end].status {
            Status::Valid => self.certify(end),
            _ => Err(self.failed_at.get(&end).copied()),
        };
        match verdict {
            Ok(()) => Some(Some((end, true))),
            Err(Some(w)) if c.redescents < REDESCENTS && !self.stop() => {
                if c.watches.contains(&w) {
                    // Watched and still short: the penalty's optimum lies
                    // inside the constraint; weigh it more.
                    if c.weight >= MAX_WATCH_WEIGHT {
                        return Some(self.settle(c, end));
                    }
                    c.weight *= WATCH_WEIGHT_GROWTH;
                }
                for x in self.path.around(w) {
                    if !c.watches.contains(&x) {
                        c.watches.push(x);
                    }
                }
                c.tail = self.descent(end, dofs, &c.watches, c.weight);
                c.redescents += 1;
                None
            }
            Err(_) => Some(self.settle(c, end)),
        }
    }

    /// Where a run's re-descents are spent and its latest descent's most
    /// stable valid iterate `refused` did not clear: that descent's own end,
    /// where the watched places hold best, if it is another valid posture
    /// and its path clears (an optimum of the watched objective); else
    /// back along the first descent ([`Generator::back_along`]).
    fn settle(&mut self, c: &Certifying, refused: usize) -> Option<(usize, bool)> {
        if let Some(&end) = c.tail.last() {
            if end != refused && self.out[end].status == Status::Valid && !self.stop() && self.certify(end).is_ok() {
                return Some((end, true));
            }
        }
        self.back_along(&c.run)
    }

    /// Where the re-descents clear nothing: the most advanced iterate of
    /// the first descent `run` whose path clears, by bisection along it and
    /// then between it and the first that does not.
    fn back_along(&mut self, run: &[usize]) -> Option<(usize, bool)> {
        if self.stop() {
            return None;
        }
        let valid: Vec<usize> = run.iter().copied().filter(|&i| self.out[i].status == Status::Valid).collect();
        let last = valid.len().checked_sub(1)?;
        if self.certify(valid[last]).is_ok() {
            return Some((valid[last], false));
        }
        if self.certify(valid[0]).is_err() {
            return None;
        }
        // valid[lo] clears, valid[hi] does not.
        let (mut lo, mut hi) = (0, last);
        while hi - lo > 1 {
            let mid = (lo + hi) / 2;
            if self.certify(valid[mid]).is_ok() {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        Some((self.bisect_segment(valid[lo], valid[hi]), false))
    }

    /// The most stable valid candidate of `run` whose path is not known to fail.
    fn best_valid(&self, run: &[usize]) -> Option<usize> {
        run.iter()
            .copied()
            .filter(|&i| self.out[i].status == Status::Valid)
            .min_by(|&a, &b| objective(&self.out[a]).total_cmp(&objective(&self.out[b])).then(a.cmp(&b)))
    }

    /// Between `clear` (its path certified) and `fails` (its path not):
    /// the posture nearest `fails` on the segment whose path clears.
    fn bisect_segment(&mut self, clear: usize, fails: usize) -> usize {
        let (mut lo, mut hi) = (clear, fails);
        let goal = self.out[clear].target;
        for _ in 0..SEGMENT_HALVINGS {
            if self.stop() {
                break;
            }
            let pose: Vec<f64> = self.out[lo].pose.iter().zip(&self.out[hi].pose).map(|(a, b)| 0.5 * (a + b)).collect();
            let mid = self.add_pose(pose, goal, None);
            if mid == lo || mid == hi {
                break;
            }
            if self.out[mid].status == Status::Valid && self.certify(mid).is_ok() {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        if objective(&self.out[lo]) <= objective(&self.out[clear]) {
            lo
        } else {
            clear
        }
    }

    /// The quick path check ([`Generator::check_path`]), then the full one,
    /// of a valid candidate (each once): `Ok` where its path clears, else
    /// where it failed if known.
    pub(super) fn certify(&mut self, i: usize) -> Result<(), Option<Watch>> {
        if self.out[i].path == PathState::Clear {
            return Ok(());
        }
        if !self.check_path(i) {
            return Err(self.failed_at.get(&i).copied());
        }
        match self.path.check(&self.out[i].pose) {
            PathVerdict::Clear => {
                self.out[i].path = PathState::Clear;
                Ok(())
            }
            verdict => {
                self.mark_failed(i, verdict);
                Err(self.failed_at.get(&i).copied())
            }
        }
    }
}
