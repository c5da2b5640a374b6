//! Speed bounds along a trial and the continuous certificate between
//! checked instants (see the parent module; docs/method.md §5).

use super::PathCheck;
use crate::core::collision::Pair;
use crate::core::plan::verify::certified_between;
use crate::core::skeleton::LimbId;
use crate::core::spline::Spline;

/// Halvings of a time step the continuous certificate may make before it
/// calls the path uncertain (1/256 of a grid step).
pub(super) const CERTIFY_DEPTH: usize = 8;

/// Largest |velocity| of DOF `d` of `spline` over `[ta, tb]`, degrees per second.
pub(super) fn max_speed(spline: &Spline, d: usize, ta: f64, tb: f64) -> f64 {
    let times = spline.times();
    let mut seg = spline.segment_at(ta);
    let mut m: f64 = 0.0;
    loop {
        let (s0, s1) = (times[seg], times[seg + 1]);
        let (u0, u1) = ((ta.max(s0) - s0), (tb.min(s1) - s0));
        if u1 > u0 {
            m = m.max(spline.max_speed_between(seg, d, u0, u1));
        }
        if s1 >= tb || seg + 2 >= times.len() {
            break;
        }
        seg += 1;
    }
    m
}

impl PathCheck<'_> {
    /// Per interval between checked instants and per limb, a bound on the
    /// speed of the limb's points (m/s, relative to the figure's placement)
    /// along `trial`: the other DOFs' part is fixed, the arm's comes from
    /// the trial, and for the arm's limbs from `reach` (what
    /// [`PathCheck::reach_into`] recorded at every instant) too.
    pub(super) fn speeds(&self, trial: &Spline, reach: &[f64]) -> Vec<Vec<f64>> {
        let arm = self.arm;
        let stride = arm.limbs.len() * arm.dofs.len();
        (0..self.times.len() - 1)
            .map(|i| {
                let (ta, tb) = (self.times[i].0, self.times[i + 1].0);
                let arm_speed: Vec<f64> =
                    (0..arm.dofs.len()).map(|k| max_speed(trial, k, ta, tb).to_radians()).collect();
                let mut row: Vec<f64> = (0..self.sk.limbs.len())
                    .map(|l| {
                        self.other_speeds[i][l]
                            + arm.dofs.iter().zip(&arm_speed).map(|(&d, v)| self.levers[l][d] * v).sum::<f64>()
                    })
                    .collect();
                for (n, &l) in arm.limbs.iter().enumerate() {
                    let at = |i: usize| &reach[i * stride + n * arm.dofs.len()..][..arm.dofs.len()];
                    row[l] = row[l].min(self.arm_speed_bound(l, &arm_speed, (at(i), at(i + 1)), tb - ta, i));
                }
                row
            })
            .collect()
    }

    /// Appends, for the arm placed by [`PathCheck::place`], each arm limb's
    /// reach from each model DOF's joint: the distance from the joint to
    /// the limb's farthest point.
    pub(super) fn reach_into(&self, reach: &mut Vec<f64>) {
        for &l in &self.arm.limbs {
            let c = &self.work_caps[l];
            for &j in &self.model_joints {
                let o = self.work_frames.joint[j].translation.vector;
                reach.push((c.a.coords - o).norm().max((c.b.coords - o).norm()) + c.r);
            }
        }
    }

    /// A bound on the speed of arm limb `l`'s points over checked interval
    /// `i` (`dt` long) from where the limb is at its two ends rather than
    /// from the longest the chain can reach: a model DOF turning at `q̇`
    /// about its joint moves a point `R` from that joint at most `q̇·R`,
    /// and `R` changes only as the DOFs below that joint move the point,
    /// at most `δ = Σ lever·q̇` over them, so over the interval
    /// `R ≤ (R(ta) + R(tb) + δ·dt) / 2` (never above the chain's reach).
    /// `reach` holds `R` of each model DOF at the two ends.
    pub(super) fn arm_speed_bound(
        &self,
        l: LimbId,
        arm_speed: &[f64],
        reach: (&[f64], &[f64]),
        dt: f64,
        i: usize,
    ) -> f64 {
        let mut v = self.other_speeds[i][l];
        for (k, &d) in self.arm.dofs.iter().enumerate() {
            let lever = self.levers[l][d];
            if lever == 0.0 {
                continue;
            }
            v += lever.min(self.reach_bound(l, k, arm_speed, (reach.0[k], reach.1[k]), dt, i)) * arm_speed[k];
        }
        v
    }

    /// A bound on arm limb `l`'s reach from model DOF `k`'s joint over
    /// checked interval `i`, `dt` long, from the reaches at its two ends
    /// (see [`PathCheck::arm_speed_bound`]).
    pub(super) fn reach_bound(
        &self,
        l: LimbId,
        k: usize,
        arm_speed: &[f64],
        (ra, rb): (f64, f64),
        dt: f64,
        i: usize,
    ) -> f64 {
        let arm = self.arm;
        let delta = self.other_speeds[i][l]
            + self.below[k].iter().map(|&b| self.levers[l][arm.dofs[b]] * arm_speed[b]).sum::<f64>();
        0.5 * (ra + rb + delta * dt)
    }

    /// Whether a pair keeps clearance between two instants (`None`), else
    /// where it may not: bisection of the Lipschitz certificate down to
    /// `depth` halvings, `speed` bounding the pair's points' speed (m/s)
    /// over the whole interval.
    pub(super) fn certify(
        &mut self,
        trial: &Spline,
        pair: Pair,
        speed: f64,
        (ta, da): (f64, f64),
        (tb, db): (f64, f64),
        depth: usize,
    ) -> Option<(f64, f64)> {
        if certified_between(da, db, speed * (tb - ta), self.clearance) {
            return None;
        }
        let tm = 0.5 * (ta + tb);
        self.place_pair_at(trial, tm, pair);
        // Exact at the midpoints: a bounding-box bound just over clearance
        // would leave no room to certify either half.
        let dm = self.lower_bound(pair, f64::INFINITY);
        if dm < self.clearance || depth == 0 {
            return Some((tm, dm));
        }
        self.certify(trial, pair, speed, (ta, da), (tm, dm), depth - 1)
            .or_else(|| self.certify(trial, pair, speed, (tm, dm), (tb, db), depth - 1))
    }
}
