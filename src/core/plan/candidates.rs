//! Step 5, candidate intermediate postures, with their mobility (step 6)
//! (paper section 4.2; docs/contract.md §3).
//!
//! The paper takes its candidate set from an earlier paper we cannot read;
//! this is our design (docs/method.md). From the interpolated posture q* at
//! `TCol`, targets for the task extremity are laid around the obstacle on
//! the circle perpendicular to the extremity's interpolated velocity: for
//! each of [`DIRECTIONS`] directions a ray from outside finds the obstacle's
//! surface, and the target sits beyond it at each of [`RINGS`] gaps inside
//! `proximity`. Each target is reached by damped least-squares inverse
//! kinematics over the arm's model DOFs, regularised towards q*, so every
//! candidate stays close to the interpolated curve (paper: "any newly
//! generated position of a limb should be closely related to the previously
//! interpolated curve"). The wrist keeps its interpolated angles.
//!
//! Each candidate is then checked, cheapest test first: DOF limits, then
//! collisions of the arm (all obstacles, and the body when self-collision is
//! on, with clearance), then proximity to the obstacle. Valid ones get
//! their mobility and divergence (section 3.2, 4.2).

use crate::core::collision::{
    capsules_into, pair_distance_lower_bound, pair_separation, Capsule, Obstacle, Other, Pair, Target,
};
use crate::core::kinematics::{forward_subtree, point_jacobian_column, Frames};
use crate::core::mobility::{divergence, mobility, task_point, Ellipsoid, TaskPoint};
use crate::core::skeleton::{Arm, Skeleton};
use nalgebra::{Matrix3x4, Point3, Vector3};
use std::time::Instant;

/// Directions sampled on the circle around the obstacle: every 30°.
pub const DIRECTIONS: usize = 12;

/// Gaps from the obstacle surface, as fractions of the band between
/// `clearance` and `proximity`: near, middle and far passes.
pub const RINGS: [f64; 3] = [0.25, 0.5, 0.8];

/// How far outside the obstacle's reach the surface-finding rays start (metres).
const RAY_MARGIN: f64 = 0.01;

/// IK stops when the extremity is this close to its target (metres): a
/// tenth of a millimetre is far below what a viewer or the 5 mm default
/// clearance can tell apart.
pub const IK_TOLERANCE: f64 = 1e-4;

/// IK iteration cap: damped Gauss–Newton on ≤ 4 DOFs converges in a handful
/// of steps when the target is reachable; the cap bounds unreachable ones.
pub const IK_MAX_ITERATIONS: usize = 40;

/// Weight of the pull towards q* (m² per rad²): small enough that reachable
/// targets are met to [`IK_TOLERANCE`], large enough to fix the redundant
/// swivel of a 4-DOF arm at its interpolated value.
pub const IK_REGULARISATION: f64 = 1e-5;

/// Levenberg–Marquardt damping (m²) keeps steps bounded near singularities.
pub const IK_DAMPING: f64 = 1e-4;

/// Largest joint change of one IK step (radians), for robustness far from
/// the solution.
pub const IK_MAX_STEP: f64 = 0.35;

/// Why a candidate was kept or discarded.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Status {
    /// Clear of collisions, within limits and within proximity.
    Valid,
    /// The arm touches an obstacle or the body (closer than clearance).
    Collides,
    /// A model DOF is outside its limits.
    JointLimit,
    /// The task limb does not pass within `proximity` of the obstacle.
    TooFar,
}

/// One weighed posture and its diagnostics.
#[derive(Debug, Clone)]
pub struct Candidate {
    /// Full pose, degrees (only the arm's model DOFs differ from q*).
    pub pose: Vec<f64>,
    /// Verdict.
    pub status: Status,
    /// Human-readable detail of a discard (which limit, which contact).
    pub reason: Option<String>,
    /// Signed distance of the task limb to the obstacle, metres (a limb
    /// whose axis enters the obstacle reports minus its radius).
    pub distance: f64,
    /// Divergence from the preferred axis or plane, degrees (valid only).
    pub divergence_deg: Option<f64>,
    /// Ellipsoid class (valid only).
    pub ellipsoid: Option<Ellipsoid>,
    /// Eigenvalues of W, ascending (valid only).
    pub eigenvalues: Option<[f64; 3]>,
    /// The extremity target the IK aimed at, world frame.
    pub target: Point3<f64>,
    /// Distance between the reached extremity and the target, metres.
    pub ik_residual: f64,
    /// Euclidean distance to q* over the model DOFs, radians.
    pub deviation: f64,
}

/// Everything the generator needs about one correction.
pub struct Setup<'a> {
    /// The skeleton.
    pub sk: &'a Skeleton,
    /// The arm being corrected.
    pub arm: &'a Arm,
    /// The request's obstacles.
    pub obstacles: &'a [Obstacle],
    /// What to keep clear of.
    pub other: Other,
    /// The task extremity.
    pub point: TaskPoint,
    /// The limb that ends at the task point (upper arm for the elbow, the
    /// hand-point limb for the hand): its gap is what `proximity` bounds.
    pub limb: usize,
    /// Interpolated pose at TCol, degrees.
    pub q_star: &'a [f64],
    /// World velocity of the task extremity at TCol, m/s.
    pub velocity: Vector3<f64>,
    /// Pairs that involve this arm (obstacles and, optionally, the body).
    pub pairs: &'a [Pair],
    /// Minimum gap, metres.
    pub clearance: f64,
    /// Maximum gap of the task limb to the obstacle, metres.
    pub proximity: f64,
    /// Stop early past this instant.
    pub deadline: Option<Instant>,
}

/// Counters for the response's stats.
#[derive(Debug, Default, Clone, Copy)]
pub struct Counters {
    /// Candidates built and checked.
    pub candidates: u64,
    /// Exact distance queries made.
    pub queries: u64,
}

impl Setup<'_> {
    fn target(&self, caps: &[Capsule]) -> Target<'_> {
        match self.other {
            Other::Obstacle(o) => Target::Obstacle(&self.obstacles[o]),
            Other::Limb(l) => Target::Limb(caps[l]),
        }
    }
}

/// Builds and checks the candidate set. Returns the candidates in
/// generation order and whether the deadline cut the set short.
pub fn generate(task: &Setup, counters: &mut Counters) -> (Vec<Candidate>, bool) {
    let sk = task.sk;
    let mut frames = crate::core::kinematics::forward(sk, task.q_star);
    let mut caps = Vec::with_capacity(sk.limbs.len());
    capsules_into(sk, &frames, &mut caps);
    let base_caps = caps.clone();
    let target = task.target(&base_caps);

    let (e_star, _) = task_point(sk, task.arm, &frames, task.point);
    let c = target.closest_point(&e_star);
    let (lo, hi) = target.bounds();
    let centre = Point3::from((lo.coords + hi.coords) * 0.5);

    // The circle's normal: the extremity's direction of travel.
    let normal = unit_or(task.velocity, || fallback_normal(&(e_star - c)));
    // The first direction points from the obstacle towards the extremity,
    // so the first candidates are those nearest the interpolated path.
    let toward = if (e_star - c).norm() > 1e-9 { e_star - c } else { e_star - centre };
    let u0 = unit_or(toward - normal * toward.dot(&normal), || any_perpendicular(&normal));
    let u1 = normal.cross(&u0);

    let extremity_radius = match task.point {
        TaskPoint::Elbow => sk.limbs[task.arm.upper].radius.max(sk.limbs[task.arm.lower].radius),
        TaskPoint::Hand => sk.limbs[task.arm.hand_point_limb].radius,
    };

    let mut out = Vec::with_capacity(DIRECTIONS * RINGS.len());
    let mut seed = task.q_star.to_vec();
    let mut cut = false;
    'outer: for k in direction_order() {
        let angle = std::f64::consts::TAU * k as f64 / DIRECTIONS as f64;
        let u = u0 * angle.cos() + u1 * angle.sin();
        // Walk a ray from outside back towards c: the first hit is the
        // obstacle's surface on the side u points to. The ray starts just
        // beyond the obstacle's reach along u (its support function), which
        // keeps it short.
        let reach = target.extent(&c, &u).max(0.0) + RAY_MARGIN;
        let origin = c + u * reach;
        let surface = match target.cast_ray(&origin, &(-u), reach) {
            Some(toi) => origin - u * toi,
            None => c,
        };
        // Each direction starts from q*, later rings from the previous ring's
        // solution (warm start: neighbouring targets, neighbouring postures).
        seed.copy_from_slice(task.q_star);
        for &f in &RINGS {
            if task.deadline.is_some_and(|d| Instant::now() >= d) {
                cut = true;
                break 'outer;
            }
            let gap = task.clearance + f * (task.proximity - task.clearance);
            let goal = surface + u * (extremity_radius + gap);
            let (pose, residual) = solve_ik(sk, task.arm, task.point, &seed, task.q_star, &goal, &mut frames);
            seed.copy_from_slice(&pose);
            let cand = evaluate(task, pose, goal, residual, &mut frames, &mut caps, &base_caps, counters);
            out.push(cand);
        }
    }
    (out, cut)
}

/// Directions 0, +1, −1, +2, −2, …: nearest the interpolated side first.
fn direction_order() -> impl Iterator<Item = usize> {
    (0..DIRECTIONS).map(|i| {
        let step = i.div_ceil(2);
        if i % 2 == 1 {
            step
        } else {
            (DIRECTIONS - step) % DIRECTIONS
        }
    })
}

fn unit_or(v: Vector3<f64>, f: impl FnOnce() -> Vector3<f64>) -> Vector3<f64> {
    let n = v.norm();
    if n > 1e-9 {
        v / n
    } else {
        f()
    }
}

/// A circle normal when the extremity stands still: perpendicular to the
/// approach direction, preferring the vertical.
fn fallback_normal(approach: &Vector3<f64>) -> Vector3<f64> {
    let a = unit_or(*approach, Vector3::z);
    let y = Vector3::y();
    unit_or(y - a * a.dot(&y), || any_perpendicular(&a))
}

fn any_perpendicular(n: &Vector3<f64>) -> Vector3<f64> {
    let helper = if n.x.abs() < 0.9 { Vector3::x() } else { Vector3::y() };
    n.cross(&helper).normalize()
}

/// Damped least-squares IK over the arm's model DOFs, regularised towards
/// `q_star`: minimises `|e(q) − goal|² + μ|q − q*|²`. Returns the pose and
/// the remaining distance to the goal. `frames` must hold the frames of a
/// pose that equals `seed` outside the arm; it is left at the result.
pub fn solve_ik(
    sk: &Skeleton,
    arm: &Arm,
    point: TaskPoint,
    seed: &[f64],
    q_star: &[f64],
    goal: &Point3<f64>,
    frames: &mut Frames,
) -> (Vec<f64>, f64) {
    // An arm has at most 3 shoulder DOFs + elbow flexion: fixed 4×4
    // algebra, unused dimensions left at zero (their step solves to zero).
    let n = arm.dofs.len();
    debug_assert!(n <= 4);
    let mut q = seed.to_vec();
    let mut residual = f64::INFINITY;
    let (_, carrier) = task_point(sk, arm, frames, point);
    for _ in 0..IK_MAX_ITERATIONS {
        forward_subtree(sk, &q, frames, &arm.joints);
        let (p, _) = task_point(sk, arm, frames, point);
        let r = goal - p;
        residual = r.norm();
        if residual < IK_TOLERANCE {
            break;
        }
        let mut j = Matrix3x4::<f64>::zeros();
        for (c, &d) in arm.dofs.iter().enumerate() {
            j.set_column(c, &point_jacobian_column(sk, frames, carrier, &p, d));
        }
        let mut a = j.transpose() * j;
        let mut b = j.transpose() * r;
        for (i, &d) in arm.dofs.iter().enumerate() {
            b[i] -= IK_REGULARISATION * (q[d] - q_star[d]).to_radians();
        }
        for i in 0..4 {
            a[(i, i)] += IK_REGULARISATION + IK_DAMPING;
        }
        let Some(step) = a.cholesky().map(|c| c.solve(&b)) else {
            break;
        };
        let scale = (IK_MAX_STEP / step.amax().max(1e-300)).min(1.0);
        for (i, &d) in arm.dofs.iter().enumerate() {
            q[d] += (step[i] * scale).to_degrees();
        }
    }
    forward_subtree(sk, &q, frames, &arm.joints);
    let (p, _) = task_point(sk, arm, frames, point);
    residual = residual.min((goal - p).norm());
    (q, residual)
}

#[allow(clippy::too_many_arguments)]
fn evaluate(
    task: &Setup,
    pose: Vec<f64>,
    goal: Point3<f64>,
    ik_residual: f64,
    frames: &mut Frames,
    caps: &mut Vec<Capsule>,
    base_caps: &[Capsule],
    counters: &mut Counters,
) -> Candidate {
    let sk = task.sk;
    counters.candidates += 1;
    let deviation = task.arm.dofs.iter().map(|&d| (pose[d] - task.q_star[d]).to_radians().powi(2)).sum::<f64>().sqrt();
    // `frames` already holds this pose (solve_ik leaves it there).
    caps.clear();
    caps.extend_from_slice(base_caps);
    for &l in &task.arm.limbs {
        let limb = &sk.limbs[l];
        caps[l] = Capsule::of(limb, &frames.joint[limb.joint]);
    }
    let target = task.target(caps);
    counters.queries += 1;
    let distance = target.separation(&caps[task.limb]);
    let mut cand = Candidate {
        pose,
        status: Status::Valid,
        reason: None,
        distance,
        divergence_deg: None,
        ellipsoid: None,
        eigenvalues: None,
        target: goal,
        ik_residual,
        deviation,
    };

    for &d in &task.arm.dofs {
        let (j, k) = sk.dof_owner(d);
        let dof = &sk.joints[j].dofs[k];
        let v = cand.pose[d];
        if v < dof.min_deg - LIMIT_SLACK_DEG || v > dof.max_deg + LIMIT_SLACK_DEG {
            cand.status = Status::JointLimit;
            cand.reason = Some(format!(
                "{}.{} = {:.1}° outside [{}, {}]",
                sk.joints[j].name, dof.name, v, dof.min_deg, dof.max_deg
            ));
            return cand;
        }
    }
    for pair in task.pairs {
        if pair_distance_lower_bound(pair, caps, task.obstacles) >= task.clearance {
            continue;
        }
        counters.queries += 1;
        let d = pair_separation(pair, caps, task.obstacles);
        if d < task.clearance {
            cand.status = Status::Collides;
            let other = match pair.other {
                Other::Obstacle(o) => task.obstacles[o].id.clone(),
                Other::Limb(b) => sk.limbs[b].name.clone(),
            };
            cand.reason = Some(format!(
                "{} within {:.4} m of {} (clearance {})",
                sk.limbs[pair.limb].name, d, other, task.clearance
            ));
            return cand;
        }
    }
    if distance > task.proximity {
        cand.status = Status::TooFar;
        cand.reason = Some(format!(
            "{} passes {:.4} m from the obstacle (proximity {})",
            sk.limbs[task.limb].name, distance, task.proximity
        ));
        return cand;
    }
    let m = mobility(sk, task.arm, frames, task.point);
    let closest = target.closest_point(&m.point);
    cand.divergence_deg = Some(divergence(&m, &(closest - m.point)));
    cand.ellipsoid = Some(m.ellipsoid);
    cand.eigenvalues = Some(m.eigenvalues);
    cand
}

/// Limits are compared with this slack (degrees) so that a posture exactly
/// at a limit, after a round trip through radians, still counts as within.
const LIMIT_SLACK_DEG: f64 = 1e-9;

#[cfg(test)]
mod tests {
    use super::*;
    use crate::core::kinematics::forward;
    use crate::core::skeleton::builtin;

    #[test]
    fn direction_order_alternates_from_the_interpolated_side() {
        let v: Vec<usize> = direction_order().collect();
        assert_eq!(v, vec![0, 1, 11, 2, 10, 3, 9, 4, 8, 5, 7, 6]);
    }

    #[test]
    fn ik_reaches_a_reachable_target_and_stays_near_q_star() {
        let sk = builtin("adult-50th").unwrap();
        let arm = &sk.arms[0];
        let mut q = vec![0.0; sk.dof_count];
        q[arm.dofs[0]] = 40.0;
        q[arm.dofs[3]] = 60.0;
        let mut frames = forward(&sk, &q);
        let (p0, _) = task_point(&sk, arm, &frames, TaskPoint::Hand);
        let goal = p0 + Vector3::new(0.03, 0.05, -0.02);
        let (sol, residual) = solve_ik(&sk, arm, TaskPoint::Hand, &q, &q, &goal, &mut frames);
        assert!(residual < IK_TOLERANCE, "residual {residual}");
        // Check the answer independently with a fresh forward pass.
        let (p, _) = task_point(&sk, arm, &forward(&sk, &sol), TaskPoint::Hand);
        assert!((p - goal).norm() < IK_TOLERANCE);
        // Only the model DOFs moved.
        for d in 0..sk.dof_count {
            if !arm.dofs.contains(&d) {
                assert_eq!(sol[d], q[d]);
            }
        }
        // A small displacement needs a small joint change.
        let dev: f64 = arm.dofs.iter().map(|&d| (sol[d] - q[d]).abs()).fold(0.0, f64::max);
        assert!(dev < 20.0, "{dev}");
    }
}
