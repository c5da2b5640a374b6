//! The descent stage of the candidate search (see the parent module):
//! Levenberg–Marquardt descents over the arm's model DOFs from a few of the
//! coarse grid's most stable valid postures, one per side of the obstacle,
//! whose results are then certified lazily (module `certify`).
//!
//! The objective is a sum of squares, so that Gauss–Newton steps reach the
//! optimum in a few iterations:
//! - the divergence as a vector residual that vanishes where θ does: for a
//!   preferred axis v₁ the cross product v₁ × d (its norm is sin θ, and
//!   unlike sin θ itself it is smooth at θ = 0, where a cone would stall
//!   the steps), for a preferred plane v₃ · d, for a sphere nothing;
//! - the constraints as penalties that are zero where they hold: every pair
//!   of the arm inside `clearance` (plus [`PENALTY_MARGIN`]) and the task
//!   limb beyond `proximity` (minus it), [`PENALTY_WEIGHT`] per metre;
//! - DOF limits exactly, by projecting every step onto them.
//!
//! Every iterate a descent accepts is a candidate, weighed like every other
//! (its status, divergence, distance and reason in the answer); the
//! finite-difference probes of the Jacobian are not postures of their own.
//! Paths are checked only at the end (module `certify`).

use super::*;
use nalgebra::{Matrix4, Vector4};

/// Descents start from at most this many of the grid's valid postures: the
/// grid's basins on the paper's scenes and the generated ones number two to
/// four (beyond the hand's two elbow branches, the sides of the obstacle).
const DESCENT_STARTS: usize = 4;

/// Two starts closer than this over the model DOFs (the largest difference,
/// degrees) are the same basin: half the coarse grid's swivel step.
const START_SEPARATION_DEG: f64 = 30.0;

/// A certified posture this close to the preferred direction (degrees) ends
/// the descents: no other can be more stable by more than this, a tenth of
/// the oracle's tolerance (with 0.01°, 11 of the 30 Cy-like load scenes
/// ran all four starts to gain at most 0.07°).
const UNBEATABLE_DEG: f64 = 0.1;

/// Most accepted steps of one descent: Gauss–Newton converges in 3–8 on the
/// examples; the rest is margin for a start far from its optimum.
const DESCENT_ITERATIONS: usize = 16;

/// Most rejected trials (λ raised, the step's bound halved) in a row
/// before a descent ends: the last is under a tenth of a degree.
const DESCENT_REJECTIONS: usize = 8;

/// Finite-difference step of the Jacobian, degrees: the residual's
/// curvature over it is far below its value's rounding.
const FD_STEP_DEG: f64 = 1e-3;

/// Penalty per metre of a constraint's violation: a millimetre weighs as
/// much as a divergence of about 3°.
const PENALTY_WEIGHT: f64 = 50.0;

/// The penalties start this far (metres) inside the constraints, so that
/// the descent's optimum sits at least about this far within them.
const PENALTY_MARGIN: f64 = 5e-4;

/// Largest step of one iterate over the model DOFs (the norm, degrees): a
/// step past this is beyond where the local model can be trusted.
const MAX_STEP_DEG: f64 = 20.0;

/// A descent whose step falls under this (degrees) has converged.
const CONVERGED_STEP_DEG: f64 = 0.01;

/// Levenberg–Marquardt damping at the start (relative to JᵀJ's diagonal),
/// with its factors on rejection and acceptance.
const LAMBDA_START: f64 = 1e-3;
const LAMBDA_UP: f64 = 10.0;

/// The damping of a DOF never falls below this fraction of JᵀJ's largest
/// diagonal: a DOF that hardly moves the residual (the shoulder's rotation
/// for the elbow task) gets no step it cannot justify.
const DAMPING_FLOOR: f64 = 1e-3;
const LAMBDA_DOWN: f64 = 3.0;

/// Penalty per degree a watched DOF leaves its limits by on the path:
/// a degree weighs as much as a divergence of about 6°.
const LIMIT_WEIGHT: f64 = 0.1;

/// Watched DOF limits are kept this far inside (degrees).
const LIMIT_MARGIN_DEG: f64 = 0.05;

/// The residual of a watched place whose path falls `x` short there
/// (metres for a pair, degrees for a DOF limit; negative where it holds),
/// its penalty weighed by `weight`.
fn watch_residual(w: &Watch, x: f64, weight: f64) -> f64 {
    match w {
        Watch::Pair { .. } => weight * PENALTY_WEIGHT * (x + PENALTY_MARGIN).max(0.0),
        Watch::Limit { .. } => weight * LIMIT_WEIGHT * (x + LIMIT_MARGIN_DEG).max(0.0),
    }
}

/// What the descent stage found.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Descended {
    /// No posture whose path clears.
    Nothing,
    /// One at an optimum of the objective (with the places it watched).
    Optimum,
    /// Only one found back along a descent, short of its optimum: the
    /// path bounds it there, which the joint-space polish walks along.
    Bisected,
}

/// The objective at one posture, with what its residual was computed in.
struct Probe {
    r: Vec<f64>,
    /// Per checked pair: a lower bound of its separation (exact where the
    /// bounding boxes could not rule it out).
    gaps: Vec<f64>,
    /// The farthest any arm limb's capsule end lies from a model DOF's
    /// joint: a step of `h` radians moves no limb point farther than
    /// `|h|` times this (0 in a probe of a Jacobian, which needs none).
    lever: f64,
    /// The ellipsoid class the divergence residual used.
    class: Ellipsoid,
    /// The preferred axis (axis) or plane normal (plane), unit.
    axis: Vector3<f64>,
}

impl Probe {
    fn cost(&self) -> f64 {
        sum_of_squares(&self.r)
    }
}

/// Σ x², in order.
fn sum_of_squares(r: &[f64]) -> f64 {
    r.iter().map(|x| x * x).sum()
}

impl Generator<'_, '_, '_> {
    /// The model DOFs a descent moves: all four for the hand task; for the
    /// elbow task the shoulder's, the forearm staying at q*'s flexion.
    fn descent_dofs(&self) -> Vec<DofId> {
        let dofs = &self.setup.arm.dofs;
        let n = dofs.len().min(4);
        let n = match self.setup.point {
            TaskPoint::Hand => n,
            TaskPoint::Elbow => n.saturating_sub(1),
        };
        dofs[..n].to_vec()
    }

    /// The descent stage: whether it found a posture whose path clears (the
    /// quick check and the full one both), and whether at an optimum of the
    /// objective with its watched places.
    pub(super) fn descend(&mut self) -> Descended {
        let dofs = self.descent_dofs();
        if dofs.is_empty() {
            return Descended::Nothing;
        }
        let starts = self.starts(&dofs);
        let mut runs: Vec<Vec<usize>> = Vec::with_capacity(starts.len());
        // Runs certified already, by their start.
        let mut known: HashMap<usize, Option<(usize, bool)>> = HashMap::new();
        for s in starts {
            if self.stop() {
                break;
            }
            let run = self.descent(s, &dofs, &[], 1.0);
            // A run that reaches θ ≈ 0 (its path checked already or not, as
            // with a divergence limit) is certified at once: if it clears
            // there, no other start can be more stable by more than
            // [`UNBEATABLE_DEG`], and the others are not run.
            if run.iter().any(|&i| self.near_zero(i)) {
                let result = self.certify_run(&run, &dofs);
                if let Some((found, optimum)) = result.filter(|&(found, _)| self.near_zero(found)) {
                    debug_assert_eq!(self.out[found].path, PathState::Clear);
                    return if optimum { Descended::Optimum } else { Descended::Bisected };
                }
                known.insert(s, result);
            }
            runs.push(run);
        }
        self.certify_runs(runs, &dofs, &known)
    }

    /// Whether candidate `i` diverges by [`UNBEATABLE_DEG`] at most.
    fn near_zero(&self, i: usize) -> bool {
        self.out[i].divergence_deg.is_some_and(|t| t <= UNBEATABLE_DEG)
    }

    /// The most stable valid postures of the grid, one per basin.
    fn starts(&self, dofs: &[DofId]) -> Vec<usize> {
        let mut order: Vec<usize> = (0..self.out.len()).filter(|&i| self.out[i].status == Status::Valid).collect();
        order.sort_by(|&a, &b| objective(&self.out[a]).total_cmp(&objective(&self.out[b])).then(a.cmp(&b)));
        // For the elbow task the upper arm's direction is the basin: the
        // grid's swivels turn the arm about it, moving neither the elbow
        // nor the upper arm, and their descents end alike.
        let upper_arm = |i: usize| {
            let (sk, arm) = (self.setup.sk, self.setup.arm);
            let f = forward(sk, &self.out[i].pose);
            let (elbow, _) = task_point(sk, arm, &f, TaskPoint::Elbow);
            (elbow - f.origin(arm.shoulder)).normalize()
        };
        let elbow_task = self.setup.point == TaskPoint::Elbow;
        let mut starts: Vec<(usize, Option<Vector3<f64>>)> = Vec::new();
        for i in order {
            if starts.len() >= DESCENT_STARTS {
                break;
            }
            let direction = elbow_task.then(|| upper_arm(i));
            let far = |&(s, ds): &(usize, Option<Vector3<f64>>)| match (direction, ds) {
                (Some(a), Some(b)) => a.angle(&b).to_degrees() >= START_SEPARATION_DEG,
                _ => dofs.iter().any(|&d| (self.out[i].pose[d] - self.out[s].pose[d]).abs() >= START_SEPARATION_DEG),
            };
            if starts.iter().all(far) {
                starts.push((i, direction));
            }
        }
        starts.into_iter().map(|(i, _)| i).collect()
    }

    /// One descent from candidate `start`: the candidates it went through,
    /// in order (the start first).
    pub(super) fn descent(&mut self, start: usize, dofs: &[DofId], watches: &[Watch], weight: f64) -> Vec<usize> {
        let sk = self.setup.sk;
        let limits: Vec<(f64, f64)> = dofs
            .iter()
            .map(|&d| {
                let (j, k) = sk.dof_owner(d);
                (sk.joints[j].dofs[k].min_deg, sk.joints[j].dofs[k].max_deg)
            })
            .collect();
        let goal = self.out[start].target;
        let mut pose = self.out[start].pose.clone();
        let Some(mut here) = self.probe(&pose, None, watches, weight, None) else { return vec![start] };
        let mut cost = here.cost();
        let mut lambda = LAMBDA_START;
        let mut run = vec![start];
        let n = dofs.len();
        'steps: for _ in 0..DESCENT_ITERATIONS {
            if self.stop() {
                break;
            }
            // Forward differences, inward at a limit; the watched places'
            // from the path check's linearised motion, at one placement
            // each (see `PathCheck::watch_differences`).
            let mut jac = vec![[0.0; 4]; here.r.len()];
            let steps: Vec<f64> = dofs
                .iter()
                .enumerate()
                .map(|(k, &d)| if pose[d] + FD_STEP_DEG > limits[k].1 { -FD_STEP_DEG } else { FD_STEP_DEG })
                .collect();
            for (k, (&d, &h)) in dofs.iter().zip(&steps).enumerate() {
                let mut p = pose.clone();
                p[d] += h;
                // A pair clear of the penalty by more than the step can move
                // two limb points together stays at zero, bit for bit.
                let moved = 2.0 * (h.to_radians().abs() * here.lever * (1.0 + 1e-6) + 1e-12);
                let Some(probe) = self.probe(&p, Some((here.class, here.axis, &here.gaps, moved)), &[], weight, None)
                else {
                    continue; // (never: without a limit a probe is made)
                };
                for (row, (a, b)) in jac.iter_mut().zip(probe.r.iter().zip(&here.r)) {
                    row[k] = (a - b) / h.to_radians();
                }
            }
            if !watches.is_empty() {
                let mut diffs = Vec::with_capacity(watches.len());
                self.path.watch_differences(&pose, watches, &steps, -PENALTY_MARGIN, &mut diffs);
                let from = here.r.len() - watches.len();
                for ((row, &(x, dx)), w) in jac[from..].iter_mut().zip(&diffs).zip(watches) {
                    for (k, &h) in steps.iter().enumerate() {
                        row[k] = (watch_residual(w, x + dx[k], weight) - watch_residual(w, x, weight)) / h.to_radians();
                    }
                }
            }
            let mut jtj = Matrix4::<f64>::zeros();
            let mut jtr = Vector4::<f64>::zeros();
            for (row, &r) in jac.iter().zip(&here.r) {
                for a in 0..n {
                    jtr[a] += row[a] * r;
                    for b in 0..n {
                        jtj[(a, b)] += row[a] * row[b];
                    }
                }
            }
            let scale = (0..n).map(|a| jtj[(a, a)]).fold(0.0, f64::max).max(1e-12);
            let mut radius = MAX_STEP_DEG;
            for _ in 0..DESCENT_REJECTIONS {
                let mut m = jtj;
                for a in 0..4 {
                    m[(a, a)] = if a < n { m[(a, a)] + lambda * (m[(a, a)] + DAMPING_FLOOR * scale) } else { 1.0 };
                }
                let Some(step) = m.cholesky().map(|c| c.solve(&(-jtr))) else {
                    lambda *= LAMBDA_UP;
                    continue;
                };
                let mut step: Vec<f64> = (0..n).map(|a| step[a].to_degrees()).collect();
                let norm = step.iter().map(|s| s * s).sum::<f64>().sqrt();
                if norm > radius {
                    step.iter_mut().for_each(|s| *s *= radius / norm);
                }
                let mut trial = pose.clone();
                let mut moved: f64 = 0.0;
                for (k, &d) in dofs.iter().enumerate() {
                    trial[d] = (pose[d] + step[k]).clamp(limits[k].0, limits[k].1);
                    moved = moved.max((trial[d] - pose[d]).abs());
                }
                if moved < CONVERGED_STEP_DEG {
                    break 'steps;
                }
                let accepted = self.probe(&trial, None, watches, weight, Some(cost)).filter(|p| p.cost() < cost);
                if let Some(probe) = accepted {
                    pose = trial;
                    cost = probe.cost();
                    here = probe;
                    lambda = (lambda / LAMBDA_DOWN).max(1e-9);
                    let i = self.add_pose(pose.clone(), goal, None);
                    if run.last() != Some(&i) {
                        run.push(i);
                    }
                    continue 'steps;
                }
                lambda *= LAMBDA_UP;
                radius *= 0.5;
            }
            break;
        }
        run
    }

    /// The objective's residual at `pose`. `frame`: the class and the axis
    /// sign of the posture the Jacobian is taken about, so that a probe's
    /// residual differs from it only by the motion (an eigenvector's sign
    /// is a convention, and a class may change across the probe).
    ///
    /// A probe of a Jacobian also gets the probe it differs from: its pairs'
    /// separations and how far at most the difference moves them, so a pair
    /// that stays clear of the penalty is not measured again.
    ///
    /// `None` when the cost is sure to reach `limit` (a trial step that
    /// cannot be accepted; never without a limit): the constraints'
    /// penalties are summed before the mobility is computed, and all but
    /// the watched places' before those are placed. Squares are non-negative and rounding is monotone,
    /// so a part of the sum in its own order is never above the whole: the
    /// trial is refused exactly when the whole would refuse it.
    fn probe(
        &mut self,
        pose: &[f64],
        frame: Option<(Ellipsoid, Vector3<f64>, &[f64], f64)>,
        watches: &[Watch],
        weight: f64,
        limit: Option<f64>,
    ) -> Option<Probe> {
        let setup = self.setup;
        let sk = setup.sk;
        let arm = setup.arm;
        forward_subtree(sk, pose, &mut self.frames, &arm.joints);
        for &l in &arm.limbs {
            let limb = &sk.limbs[l];
            self.caps[l] = Capsule::of(limb, &self.frames.joint[limb.joint]);
        }
        let target = setup.target(&self.caps);
        // The constraints' residuals first, after the divergence's three.
        let mut r = Vec::with_capacity(4 + setup.pairs.len() + watches.len());
        r.extend([0.0; 3]);
        let threshold = setup.clearance + PENALTY_MARGIN;
        let mut gaps = Vec::with_capacity(setup.pairs.len());
        for (p, pair) in setup.pairs.iter().enumerate() {
            if let Some((.., before, moved)) = frame {
                if before[p] >= threshold + moved {
                    gaps.push(before[p] - moved);
                    r.push(0.0);
                    continue;
                }
            }
            let lb = pair_distance_lower_bound(pair, &self.caps, setup.obstacles);
            let gap = if lb >= threshold {
                gaps.push(lb);
                0.0
            } else {
                self.counters.queries += 1;
                let d = pair_separation(pair, &self.caps, setup.obstacles);
                gaps.push(d);
                (threshold - d).max(0.0)
            };
            r.push(PENALTY_WEIGHT * gap);
        }
        self.counters.queries += 1;
        let reach = target.separation(&self.caps[setup.limb]);
        r.push(PENALTY_WEIGHT * (reach - (setup.proximity - PENALTY_MARGIN)).max(0.0));
        let reaches = |r: &[f64]| limit.is_some_and(|l| sum_of_squares(r) >= l);
        if reaches(&r) {
            return None;
        }
        let m = preference(sk, arm, &self.frames, setup.point);
        let (class, reference) = match frame {
            Some((class, axis, ..)) => (class, Some(axis)),
            None => (m.ellipsoid, None),
        };
        let mut axis = match class {
            Ellipsoid::Plane => m.eigenvectors[2],
            _ => m.eigenvectors[0],
        };
        if reference.is_some_and(|r| r.dot(&axis) < 0.0) {
            axis = -axis;
        }
        let to = target.closest_point(&m.point) - m.point;
        let d = if to.norm() > 1e-12 { to / to.norm() } else { Vector3::zeros() };
        let divergence = match class {
            Ellipsoid::Sphere => [0.0; 3],
            Ellipsoid::Axis => axis.cross(&d).into(),
            Ellipsoid::Plane => [axis.dot(&d), 0.0, 0.0],
        };
        r[..3].copy_from_slice(&divergence);
        if !watches.is_empty() {
            if reaches(&r) {
                return None;
            }
            let from = r.len();
            self.path.watch(pose, watches, -PENALTY_MARGIN, &mut r);
            for (x, w) in r[from..].iter_mut().zip(watches) {
                *x = watch_residual(w, *x, weight);
            }
        }
        // Only a probe a Jacobian may be taken about needs its lever; a
        // probe of the Jacobian itself (with `frame`) never is one.
        let mut lever: f64 = 0.0;
        if frame.is_none() {
            for &l in &arm.limbs {
                let c = &self.caps[l];
                for &d in &arm.dofs {
                    let o = self.frames.origin(sk.dof_owner(d).0);
                    lever = lever.max((c.a - o).norm()).max((c.b - o).norm());
                }
            }
        }
        Some(Probe { r, gaps, lever, class, axis })
    }
}
