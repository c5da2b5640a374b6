//! Closed-form inverse kinematics of an arm's four model DOFs (docs/method.md,
//! "Candidate search").
//!
//! A human arm reaching a point has one degree of redundancy: the elbow can
//! swing on a circle about the shoulder–hand line (the *swivel*). With the
//! wrist and the elbow's other DOFs frozen (the hand "an extension of the
//! forearm", paper section 3.2), the hand point sits at a fixed vector `w`
//! in the elbow's flexed frame, so the shoulder–hand distance fixes the
//! elbow flexion (`a cos θ + b sin θ = k`), and the swivel fixes the rest:
//! the shoulder rotation that takes the shoulder–hand vector onto the target
//! direction and then turns about it. That rotation is split into the
//! shoulder's three DOF angles (Davenport angles for consecutive
//! perpendicular axes, both branches, the one within limits and nearest the
//! interpolated posture kept). The same machinery places the elbow on the
//! sphere of the upper arm's length, with the forearm's twist as swivel.
//!
//! [`ArmIk::new`] refuses arms it cannot solve so (a shoulder without three
//! DOFs with perpendicular consecutive axes, an elbow not hanging from the
//! shoulder): the candidate search then falls back to damped least squares.

use crate::core::kinematics::{forward_subtree, point_jacobian_column, Frames};
use crate::core::mobility::{task_point, TaskPoint};
use crate::core::skeleton::{Arm, JointId, Skeleton, LIMIT_SLACK_DEG};
use nalgebra::{Isometry3, Matrix3x4, Point3, Rotation3, Unit, UnitQuaternion, Vector3};
use std::f64::consts::{PI, TAU};

/// Consecutive shoulder axes must be perpendicular to this tolerance (the
/// cosine of their angle) for the Davenport split.
const PERPENDICULAR_COS: f64 = 1e-9;

/// A rotation split into angles must rebuild the rotation to this accuracy
/// (radians of residual rotation); a split that does not is refused.
const SPLIT_TOLERANCE: f64 = 1e-7;

/// Below this length (metres) a vector has no direction to swivel about.
const TINY: f64 = 1e-12;

/// Everything fixed about one arm at one interpolated posture q*: the
/// shoulder's base frame, the frozen forearm–hand geometry and the limits.
#[derive(Debug, Clone)]
pub struct ArmIk {
    /// World frame of the shoulder joint before its own DOF rotations.
    base: Isometry3<f64>,
    /// Shoulder DOF axes, shoulder frame.
    axes: [Unit<Vector3<f64>>; 3],
    /// Elbow origin in the (rotated) shoulder frame.
    elbow_offset: Vector3<f64>,
    /// Elbow flexion axis, elbow frame.
    flex_axis: Unit<Vector3<f64>>,
    /// The hand point in the elbow frame after flexion (the other elbow DOFs
    /// and the wrist frozen at q*).
    hand_in_flexed: Vector3<f64>,
    /// Limits of the four model DOFs, degrees.
    limits: [(f64, f64); ARM_DOFS],
    /// The model DOFs at q*, degrees.
    q_star: ArmAngles,
    /// The figure's down (world −Y for a figure standing upright) in the
    /// world: the reference of swivel angles.
    figure_down: Vector3<f64>,
}

// The arm model's DOFs are the skeleton's to define (`Arm::dofs`); named
// here too, where the closed forms count them.
pub use crate::core::skeleton::{ARM_DOFS, FLEXION};

/// A posture of the four model DOFs, degrees, in `arm.dofs` order.
pub type ArmAngles = [f64; ARM_DOFS];

impl ArmIk {
    /// The solver for `arm` at q* (`frames` are q*'s), or `None` when the
    /// arm's shape does not allow the closed form.
    pub fn new(sk: &Skeleton, arm: &Arm, frames: &Frames, q_star: &[f64]) -> Option<Self> {
        let shoulder = &sk.joints[arm.shoulder];
        let elbow = &sk.joints[arm.elbow];
        if arm.dofs.len() != ARM_DOFS
            || shoulder.dofs.len() != 3
            || elbow.parent != Some(arm.shoulder)
            || elbow.dofs.is_empty()
        {
            return None;
        }
        let axes = [shoulder.dofs[0].axis, shoulder.dofs[1].axis, shoulder.dofs[2].axis];
        if axes[0].dot(&axes[1]).abs() > PERPENDICULAR_COS || axes[1].dot(&axes[2]).abs() > PERPENDICULAR_COS {
            return None;
        }
        let own = |j: JointId, from: usize| {
            let joint = &sk.joints[j];
            joint.dofs.iter().enumerate().skip(from).fold(UnitQuaternion::identity(), |r, (k, d)| {
                r * UnitQuaternion::from_axis_angle(&d.axis, q_star[joint.dof(k)].to_radians())
            })
        };
        let mut base = frames.joint[arm.shoulder];
        base.rotation *= own(arm.shoulder, 0).inverse();
        // The elbow frame after flexion only: its full frame less the rotations after flexion.
        let mut flexed = frames.joint[arm.elbow];
        flexed.rotation *= own(arm.elbow, 1).inverse();
        let hand_limb = &sk.limbs[arm.hand_point_limb];
        let hand_world = frames.point(hand_limb.joint, &hand_limb.end);
        let hand_in_flexed = flexed.inverse_transform_point(&hand_world).coords;
        let mut limits = [(0.0, 0.0); ARM_DOFS];
        let mut qs = [0.0; ARM_DOFS];
        for (k, &d) in arm.dofs.iter().enumerate() {
            let (j, i) = sk.dof_owner(d);
            let dof = &sk.joints[j].dofs[i];
            limits[k] = (dof.min_deg, dof.max_deg);
            qs[k] = q_star[d];
        }
        Some(Self {
            base,
            axes,
            elbow_offset: elbow.offset,
            flex_axis: elbow.dofs[0].axis,
            hand_in_flexed,
            limits,
            q_star: qs,
            figure_down: frames.figure_direction(-Vector3::y()),
        })
    }

    /// The shoulder joint's world position.
    pub fn shoulder(&self) -> Point3<f64> {
        Point3::from(self.base.translation.vector)
    }

    /// The upper arm's length (shoulder to elbow), metres.
    pub fn upper_length(&self) -> f64 {
        self.elbow_offset.norm()
    }

    /// The shoulder-to-hand vector in the rotated shoulder frame at elbow
    /// flexion `flex` (radians).
    fn hand_vector(&self, flex: f64) -> Vector3<f64> {
        self.elbow_offset + Rotation3::from_axis_angle(&self.flex_axis, flex) * self.hand_in_flexed
    }

    /// Elbow flexions (degrees, within limits) that put the hand point
    /// `reach` metres from the shoulder: the roots of `a cos θ + b sin θ = k`.
    pub fn flexions_for_reach(&self, reach: f64) -> Vec<f64> {
        let f = self.flex_axis.into_inner();
        let w = self.hand_in_flexed;
        let o = self.elbow_offset;
        let w_par = f * f.dot(&w);
        let w_perp = w - w_par;
        let w_cross = f.cross(&w);
        let a = 2.0 * o.dot(&w_perp);
        let b = 2.0 * o.dot(&w_cross);
        let k = reach * reach - o.norm_squared() - w.norm_squared() - 2.0 * o.dot(&w_par);
        let rho = a.hypot(b);
        if rho < TINY || (k / rho).abs() > 1.0 {
            return Vec::new();
        }
        let phi = b.atan2(a);
        let delta = (k / rho).acos();
        let mut out: Vec<f64> = Vec::with_capacity(2);
        for theta in [phi + delta, phi - delta] {
            if let Some(deg) = within(theta.to_degrees(), self.limits[FLEXION]) {
                if out.iter().all(|x| (x - deg).abs() > 1e-9) {
                    out.push(deg);
                }
            }
        }
        out
    }

    /// The posture that puts the hand point at `target` with swivel angle
    /// `swivel` (radians, see [`ArmIk::hand_swivel`]) and elbow flexion
    /// `flex` (degrees, from [`ArmIk::flexions_for_reach`]). `None` when the
    /// shoulder angles fall outside their limits.
    pub fn reach_hand(&self, target: &Point3<f64>, swivel: f64, flex: f64) -> Option<ArmAngles> {
        let h = self.hand_vector(flex.to_radians());
        let r = self.aim(&h, &(target - self.shoulder()), &self.elbow_offset, swivel)?;
        let s = self.split(&r)?;
        Some([s[0], s[1], s[2], flex])
    }

    /// The posture that puts the elbow at `target` (on the sphere of the
    /// upper arm's length about the shoulder: only its direction counts)
    /// with the forearm at elbow flexion `flex` (degrees) turned to swivel
    /// angle `swivel` about the upper arm (radians, see [`ArmIk::elbow_swivel`]).
    pub fn place_elbow(&self, target: &Point3<f64>, swivel: f64, flex: f64) -> Option<ArmAngles> {
        let flex = within(flex, self.limits[FLEXION])?;
        let h = self.hand_vector(flex.to_radians());
        let r = self.aim(&self.elbow_offset, &(target - self.shoulder()), &h, swivel)?;
        let s = self.split(&r)?;
        Some([s[0], s[1], s[2], flex])
    }

    /// The swivel of a posture for the hand task: the angle of the elbow
    /// about the shoulder–hand line, from the downward vertical.
    pub fn hand_swivel(&self, q: &ArmAngles) -> f64 {
        let r = self.shoulder_rotation(q);
        let d = r * self.hand_vector(q[FLEXION].to_radians());
        swivel_of(&d, &(r * self.elbow_offset), &self.down())
    }

    /// The swivel of a posture for the elbow task: the angle of the hand
    /// about the upper arm, from the downward vertical.
    pub fn elbow_swivel(&self, q: &ArmAngles) -> f64 {
        let r = self.shoulder_rotation(q);
        swivel_of(&(r * self.elbow_offset), &(r * self.hand_vector(q[FLEXION].to_radians())), &self.down())
    }

    /// The model DOFs at q*.
    pub fn q_star(&self) -> ArmAngles {
        self.q_star
    }

    /// The figure's down in the shoulder's base frame: the reference of
    /// swivel angles.
    fn down(&self) -> Vector3<f64> {
        self.base.rotation.inverse() * self.figure_down
    }

    /// The shoulder rotation (base frame) of a posture.
    fn shoulder_rotation(&self, q: &ArmAngles) -> Rotation3<f64> {
        (0..3).fold(Rotation3::identity(), |r, k| r * Rotation3::from_axis_angle(&self.axes[k], q[k].to_radians()))
    }

    /// The shoulder rotation (base frame) taking `primary` (rotated-shoulder
    /// frame) onto the world direction `toward`, turned about it so that
    /// `secondary` has swivel angle `swivel`.
    fn aim(
        &self,
        primary: &Vector3<f64>,
        toward: &Vector3<f64>,
        secondary: &Vector3<f64>,
        swivel: f64,
    ) -> Option<Rotation3<f64>> {
        let d = self.base.rotation.inverse() * toward;
        if d.norm() < TINY || primary.norm() < TINY {
            return None;
        }
        let r0 = Rotation3::rotation_between(primary, &d).unwrap_or_else(|| {
            // Opposite directions: half a turn about any perpendicular.
            let p = any_perpendicular(primary);
            Rotation3::from_axis_angle(&Unit::new_normalize(p), PI)
        });
        let axis = Unit::new_normalize(d);
        let now = swivel_of(&d, &(r0 * secondary), &self.down());
        Some(Rotation3::from_axis_angle(&axis, swivel - now) * r0)
    }

    /// Splits a shoulder rotation into its three DOF angles (degrees): of
    /// the two branches, those within limits, the one nearest q*.
    fn split(&self, r: &Rotation3<f64>) -> Option<[f64; 3]> {
        let [a1, a2, a3] = self.axes.map(|a| a.into_inner());
        let m = a1.dot(&(r * a3)).clamp(-1.0, 1.0);
        let (alpha, beta) = (a1.dot(&a3), a1.dot(&a2.cross(&a3)));
        let phi = beta.atan2(alpha);
        let delta = (m / alpha.hypot(beta)).clamp(-1.0, 1.0).acos();
        let mut best: Option<([f64; 3], f64)> = None;
        for q2 in [phi + delta, phi - delta] {
            let r2 = Rotation3::from_axis_angle(&self.axes[1], q2);
            let v = r2 * a3;
            let u = r * a3;
            let vp = v - a1 * a1.dot(&v);
            let up = u - a1 * a1.dot(&u);
            // At the chart's singularity q1 and q3 turn about one line: keep q1 at q*.
            let q1 = if vp.norm() < 1e-9 || up.norm() < 1e-9 {
                self.q_star[0].to_radians()
            } else {
                a1.dot(&vp.cross(&up)).atan2(vp.dot(&up))
            };
            let r1 = Rotation3::from_axis_angle(&self.axes[0], q1);
            let m3 = (r1 * r2).inverse() * r;
            let b = any_perpendicular(&a3);
            let mb = m3 * b;
            let q3 = a3.dot(&b.cross(&mb)).atan2(b.dot(&mb));
            let rebuilt = r1 * r2 * Rotation3::from_axis_angle(&self.axes[2], q3);
            if rebuilt.angle_to(r) > SPLIT_TOLERANCE {
                continue;
            }
            let Some(angles) = [q1, q2, q3]
                .iter()
                .enumerate()
                .map(|(k, q)| nearest_within(q.to_degrees(), self.limits[k], self.q_star[k]))
                .collect::<Option<Vec<f64>>>()
            else {
                continue;
            };
            let dev: f64 = (0..3).map(|k| (angles[k] - self.q_star[k]).powi(2)).sum();
            if best.as_ref().is_none_or(|(_, d)| dev < *d) {
                best = Some(([angles[0], angles[1], angles[2]], dev));
            }
        }
        best.map(|(a, _)| a)
    }
}

/// The angle of `v` about the direction `d`, measured from `reference`
/// (both projected on the plane perpendicular to `d`); when `reference` is
/// along `d`, from a horizontal fallback. Radians in (−π, π].
pub fn swivel_of(d: &Vector3<f64>, v: &Vector3<f64>, reference: &Vector3<f64>) -> f64 {
    let n = d.normalize();
    let project = |x: &Vector3<f64>| x - n * n.dot(x);
    let mut r = project(reference);
    if r.norm() < 1e-6 * reference.norm().max(TINY) {
        r = project(&any_perpendicular(&n));
    }
    let p = project(v);
    n.dot(&r.cross(&p)).atan2(r.dot(&p))
}

/// An angle (degrees) shifted by whole turns into `[lo, hi]`, if possible.
fn within(deg: f64, (lo, hi): (f64, f64)) -> Option<f64> {
    nearest_within(deg, (lo, hi), 0.5 * (lo + hi))
}

/// Of `deg` shifted by whole turns, the value within `[lo, hi]` nearest
/// `near`, if any.
fn nearest_within(deg: f64, (lo, hi): (f64, f64), near: f64) -> Option<f64> {
    let turn = TAU.to_degrees();
    let base = deg - turn * ((deg - near) / turn).round();
    [base, base - turn, base + turn]
        .into_iter()
        .filter(|v| *v >= lo - LIMIT_SLACK_DEG && *v <= hi + LIMIT_SLACK_DEG)
        .min_by(|a, b| (a - near).abs().total_cmp(&(b - near).abs()))
        .map(|v| v.clamp(lo, hi))
}

/// A unit vector perpendicular to `n`.
pub fn any_perpendicular(n: &Vector3<f64>) -> Vector3<f64> {
    let helper = if n.x.abs() < 0.9 * n.norm() { Vector3::x() } else { Vector3::y() };
    n.cross(&helper).normalize()
}

// ---------------------------------------------------------------------------
// The general fallback: damped least squares
// ---------------------------------------------------------------------------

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
    debug_assert!(n <= ARM_DOFS);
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
        for i in 0..ARM_DOFS {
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::core::kinematics::forward;
    use crate::core::skeleton::{builtin, DofId};

    fn with(arm: &Arm, base: &[f64], a: &ArmAngles) -> Vec<f64> {
        let mut q = base.to_vec();
        for (k, &d) in arm.dofs.iter().enumerate() {
            q[d] = a[k];
        }
        q
    }

    use crate::core::testing::Rng;

    #[test]
    fn reached_hand_positions_are_the_targets_by_forward_kinematics() {
        let sk = builtin("adult-50th").unwrap();
        let mut rng = Rng(11);
        let mut solved = 0;
        for arm in &sk.arms {
            for _ in 0..60 {
                // q* with a bent wrist and pronation, so the frozen DOFs matter.
                let mut q = vec![0.0; sk.dof_count];
                for j in &sk.joints {
                    for (k, d) in j.dofs.iter().enumerate() {
                        q[j.dof(k)] = d.min_deg + (d.max_deg - d.min_deg) * rng.next();
                    }
                }
                let f = forward(&sk, &q);
                let ik = ArmIk::new(&sk, arm, &f, &q).expect("the built-in arm has the closed form");
                // A target the arm can reach: the hand of another random posture.
                let other: ArmAngles = [
                    -40.0 + 200.0 * rng.next(),
                    -30.0 + 150.0 * rng.next(),
                    -80.0 + 140.0 * rng.next(),
                    5.0 + 135.0 * rng.next(),
                ];
                let target = task_point(&sk, arm, &forward(&sk, &with(arm, &q, &other)), TaskPoint::Hand).0;
                let reach = (target - ik.shoulder()).norm();
                for flex in ik.flexions_for_reach(reach) {
                    for k in 0..8 {
                        let swivel = -PI + TAU * k as f64 / 8.0;
                        let Some(a) = ik.reach_hand(&target, swivel, flex) else { continue };
                        let qa = with(arm, &q, &a);
                        let p = task_point(&sk, arm, &forward(&sk, &qa), TaskPoint::Hand).0;
                        assert!((p - target).norm() < 1e-9, "missed by {}", (p - target).norm());
                        let back = ik.hand_swivel(&a);
                        let err = (back - swivel + PI).rem_euclid(TAU) - PI;
                        assert!(err.abs() < 1e-7, "swivel {swivel} came back {back}");
                        for (k, &v) in a.iter().enumerate() {
                            assert!(v >= ik.limits[k].0 && v <= ik.limits[k].1, "dof {k} = {v}");
                        }
                        solved += 1;
                    }
                }
            }
        }
        assert!(solved > 200, "only {solved} solutions");
    }

    #[test]
    fn the_interpolated_posture_is_in_its_own_family() {
        // q*'s own hand position and swivel give q* back.
        let sk = builtin("adult-50th").unwrap();
        let arm = &sk.arms[0];
        let mut q = vec![0.0; sk.dof_count];
        let star: ArmAngles = [35.0, 20.0, 10.0, 70.0];
        for (k, &d) in arm.dofs.iter().enumerate() {
            q[d] = star[k];
        }
        let f = forward(&sk, &q);
        let ik = ArmIk::new(&sk, arm, &f, &q).unwrap();
        let target = task_point(&sk, arm, &f, TaskPoint::Hand).0;
        let flexes = ik.flexions_for_reach((target - ik.shoulder()).norm());
        assert!(flexes.iter().any(|x| (x - 70.0).abs() < 1e-9), "{flexes:?}");
        let a = ik.reach_hand(&target, ik.hand_swivel(&star), 70.0).unwrap();
        for k in 0..ARM_DOFS {
            assert!((a[k] - star[k]).abs() < 1e-7, "{a:?}");
        }
        // And for the elbow task.
        let elbow = f.origin(arm.elbow);
        let b = ik.place_elbow(&elbow, ik.elbow_swivel(&star), 70.0).unwrap();
        for k in 0..ARM_DOFS {
            assert!((b[k] - star[k]).abs() < 1e-7, "{b:?}");
        }
    }

    #[test]
    fn placed_elbows_lie_on_the_target_direction() {
        let sk = builtin("adult-50th").unwrap();
        let arm = &sk.arms[1];
        let q = vec![0.0; sk.dof_count];
        let f = forward(&sk, &q);
        let ik = ArmIk::new(&sk, arm, &f, &q).unwrap();
        let s = ik.shoulder();
        for dir in [Vector3::new(0.3, -0.8, 0.5), Vector3::new(0.9, 0.1, 0.2), Vector3::new(0.1, -0.4, 0.9)] {
            let target = s + dir * 0.7; // beyond the elbow: only the direction counts
            for k in 0..6 {
                let Some(a) = ik.place_elbow(&target, -PI + TAU * k as f64 / 6.0, 45.0) else { continue };
                let e = forward(&sk, &with(arm, &q, &a)).origin(arm.elbow);
                let got = (e - s).normalize();
                assert!((got - dir.normalize()).norm() < 1e-9, "{got:?}");
                assert!(((e - s).norm() - ik.upper_length()).abs() < 1e-12);
            }
        }
    }

    #[test]
    fn out_of_reach_has_no_flexion() {
        let sk = builtin("adult-50th").unwrap();
        let arm = &sk.arms[0];
        let q = vec![0.0; sk.dof_count];
        let ik = ArmIk::new(&sk, arm, &forward(&sk, &q), &q).unwrap();
        assert!(ik.flexions_for_reach(2.0).is_empty());
        // Fully stretched: 0.365 + 0.285 + 0.19 m at flexion 0.
        let full = ik.flexions_for_reach(0.84 - 1e-9);
        assert_eq!(full.len(), 1);
        assert!(full[0].abs() < 0.01, "{full:?}");
    }

    #[test]
    fn swivel_is_measured_from_the_reference_about_the_direction() {
        let d = Vector3::z();
        let down = -Vector3::y();
        assert!(swivel_of(&d, &-Vector3::y(), &down).abs() < 1e-15);
        assert!((swivel_of(&d, &Vector3::x(), &down) - PI / 2.0).abs() < 1e-12);
        assert!((swivel_of(&d, &(Vector3::y() + Vector3::z()), &down).abs() - PI).abs() < 1e-12);
    }
    #[test]
    fn ik_reaches_a_reachable_target_and_stays_near_q_star() {
        let sk = builtin("adult-50th").unwrap();
        let arm = &sk.arms[0];
        let mut q = vec![0.0; sk.dof_count];
        q[arm.dofs[0]] = 40.0;
        q[arm.dofs[FLEXION]] = 60.0;
        let mut frames = forward(&sk, &q);
        let (p0, _) = task_point(&sk, arm, &frames, TaskPoint::Hand);
        let goal = p0 + Vector3::new(0.03, 0.05, -0.02);
        let (sol, residual) = solve_ik(&sk, arm, TaskPoint::Hand, &q, &q, &goal, &mut frames);
        assert!(residual < IK_TOLERANCE, "residual {residual}");
        // Check the answer independently with a fresh forward pass.
        let (p, _) = task_point(&sk, arm, &forward(&sk, &sol), TaskPoint::Hand);
        assert!((p - goal).norm() < IK_TOLERANCE);
        // Only the model DOFs moved.
        for d in (0..sk.dof_count).map(DofId) {
            if !arm.dofs.contains(&d) {
                assert_eq!(sol[d], q[d]);
            }
        }
        // A small displacement needs a small joint change.
        let dev: f64 = arm.dofs.iter().map(|&d| (sol[d] - q[d]).abs()).fold(0.0, f64::max);
        assert!(dev < 20.0, "{dev}");
    }
}
