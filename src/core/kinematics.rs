//! Forward kinematics and point Jacobians (docs/contract.md §2; paper equation 3).
//!
//! A joint's world transform is `parent · Translate(offset) · R` with
//! `R = Rot(axis1, q1) · Rot(axis2, q2) · Rot(axis3, q3)`. Poses are vectors
//! of DOF angles in **degrees** (the unit of the contract, so input keyframes
//! survive a round trip bit for bit); this module converts to radians, and
//! every Jacobian it returns is per radian.

use crate::core::skeleton::{DofId, Joint, JointId, Skeleton};
use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};

/// World frames of one pose: one isometry per joint and the world axis of
/// every DOF (the axis it rotates about, given the DOFs before it).
#[derive(Debug, Clone)]
pub struct Frames {
    /// World transform of each joint, after its own DOF rotations.
    pub joint: Vec<Isometry3<f64>>,
    /// World rotation axis of each DOF, indexed like the pose vector.
    pub dof_axis: Vec<Vector3<f64>>,
    /// The figure's placement in the world (the root joint's parent frame,
    /// [`crate::core::placement`]): identity for a figure that stands at
    /// the world origin, as the built-in figure does by default.
    pub base: Isometry3<f64>,
}

impl Frames {
    /// Frames with room for `sk`, all at identity.
    pub fn new(sk: &Skeleton) -> Self {
        Self {
            joint: vec![Isometry3::identity(); sk.joints.len()],
            dof_axis: vec![Vector3::zeros(); sk.dof_count],
            base: Isometry3::identity(),
        }
    }

    /// A direction given in the figure's own frame (its up, its left) in
    /// world coordinates: `v` itself, bit for bit, when the figure is not
    /// turned.
    pub fn figure_direction(&self, v: Vector3<f64>) -> Vector3<f64> {
        if self.base.rotation == UnitQuaternion::identity() {
            v
        } else {
            self.base.rotation * v
        }
    }

    /// Origin of joint `j` in world coordinates.
    pub fn origin(&self, j: JointId) -> Point3<f64> {
        Point3::from(self.joint[j].translation.vector)
    }

    /// A point given in joint `j`'s frame, in world coordinates.
    pub fn point(&self, j: JointId, local: &Point3<f64>) -> Point3<f64> {
        self.joint[j] * local
    }
}

/// Forward kinematics of the whole skeleton at `pose` (degrees), the figure
/// at the world origin.
pub fn forward(sk: &Skeleton, pose: &[f64]) -> Frames {
    forward_placed(sk, pose, Isometry3::identity())
}

/// Forward kinematics of the whole skeleton at `pose` (degrees), the figure
/// placed in the world by `base` (the root joint's parent frame).
pub fn forward_placed(sk: &Skeleton, pose: &[f64], base: Isometry3<f64>) -> Frames {
    let mut f = Frames::new(sk);
    forward_placed_into(sk, pose, base, &mut f);
    f
}

/// Forward kinematics into an existing buffer (no allocation), the figure
/// at the world origin.
pub fn forward_into(sk: &Skeleton, pose: &[f64], out: &mut Frames) {
    forward_placed_into(sk, pose, Isometry3::identity(), out);
}

/// [`forward_placed`] into an existing buffer (no allocation).
pub fn forward_placed_into(sk: &Skeleton, pose: &[f64], base: Isometry3<f64>, out: &mut Frames) {
    debug_assert_eq!(pose.len(), sk.dof_count);
    out.base = base;
    for &j in &sk.fk_order {
        update_joint(sk, pose, out, j);
    }
}

/// Recomputes only the joints of `joints` (which must be listed parents
/// first and closed under descent), trusting every other joint's frame and
/// the placement `out.base`.
pub fn forward_subtree(sk: &Skeleton, pose: &[f64], out: &mut Frames, joints: &[JointId]) {
    for &j in joints {
        update_joint(sk, pose, out, j);
    }
}

fn update_joint(sk: &Skeleton, pose: &[f64], out: &mut Frames, j: JointId) {
    let joint = &sk.joints[j];
    let parent = match joint.parent {
        Some(p) => out.joint[p],
        None => out.base,
    };
    out.joint[j] = joint_frame(sk, pose, j, parent, Some(&mut out.dof_axis));
}

/// The world frame of joint `j` from its parent's: `parent · Translate(offset)
/// · Rot(axis₁, q₁) · Rot(axis₂, q₂) · …`. With `axes`, also records each of
/// its DOFs' world axis. The one place a joint transform is composed.
/// Inlined everywhere: it is the innermost step of every placement, and
/// where the compiler chose not to (a third caller of the path check's
/// placement), the load test's scenes took 3–5% more instructions.
#[inline(always)]
fn joint_frame(
    sk: &Skeleton,
    pose: &[f64],
    j: JointId,
    parent: Isometry3<f64>,
    mut axes: Option<&mut [Vector3<f64>]>,
) -> Isometry3<f64> {
    let joint = &sk.joints[j];
    let mut iso = parent * Translation3::from(joint.offset);
    for (k, dof) in joint.dofs.iter().enumerate() {
        let i = joint.dof(k);
        if let Some(axes) = axes.as_deref_mut() {
            axes[i] = iso.rotation * dof.axis.into_inner();
        }
        iso.rotation *= UnitQuaternion::from_axis_angle(&dof.axis, pose[i].to_radians());
    }
    iso
}

/// The local rotation of joint `j` at `pose` (degrees), relative to its
/// parent's frame: `Rot(axis₁, q₁) · Rot(axis₂, q₂) · …`, the rotation
/// [`forward`] composes, as a unit quaternion (identity for a joint
/// without DOFs). What an engine's bone holds as its local rotation.
pub fn local_rotation(sk: &Skeleton, pose: &[f64], j: JointId) -> UnitQuaternion<f64> {
    let joint = &sk.joints[j];
    joint_rotation(joint, &pose[joint.pose_span()])
}

/// [`local_rotation`] of `joint` from its own angles (degrees, one per DOF
/// in declared order).
pub fn joint_rotation(joint: &Joint, angles: &[f64]) -> UnitQuaternion<f64> {
    let mut r = UnitQuaternion::identity();
    for (dof, a) in joint.dofs.iter().zip(angles) {
        r *= UnitQuaternion::from_axis_angle(&dof.axis, a.to_radians());
    }
    r
}

/// Forward kinematics from each joint's local rotation (one per joint, in
/// skeleton order; identity for a joint without DOFs) rather than from DOF
/// angles: how an engine poses a skeleton from quaternion keys, e.g. after
/// slerping each joint's rotation between two frames. Only the joint
/// frames are set (`dof_axis` is left as it was).
pub fn forward_rotations_into(
    sk: &Skeleton,
    rotations: &[UnitQuaternion<f64>],
    base: Isometry3<f64>,
    out: &mut Frames,
) {
    debug_assert_eq!(rotations.len(), sk.joints.len());
    out.base = base;
    for &j in &sk.fk_order {
        let joint = &sk.joints[j];
        let parent = match joint.parent {
            Some(p) => out.joint[p],
            None => base,
        };
        let mut iso = parent * Translation3::from(joint.offset);
        iso.rotation *= rotations[j];
        out.joint[j] = iso;
    }
}

/// The joints from the root down to `joint`, root first.
pub fn chain(sk: &Skeleton, joint: JointId) -> Vec<JointId> {
    let mut c = vec![joint];
    while let Some(p) = c.last().and_then(|&j| sk.joints[j].parent) {
        c.push(p);
    }
    c.reverse();
    c
}

/// The world frame at the end of `chain` (a root-first run of [`chain`])
/// starting from `start`, the frame of the joint above its first element:
/// forward kinematics of one limb without the rest of the body.
pub fn chain_frame(sk: &Skeleton, pose: &[f64], chain: &[JointId], start: Isometry3<f64>) -> Isometry3<f64> {
    chain.iter().fold(start, |iso, &j| joint_frame(sk, pose, j, iso, None))
}

/// Linear velocity of a world point carried by joint `carrier` when DOF `dof`
/// turns at one radian per second: `axis × (p − origin)`, or zero when the
/// DOF does not move that joint.
pub fn point_jacobian_column(
    sk: &Skeleton,
    frames: &Frames,
    carrier: JointId,
    p: &Point3<f64>,
    dof: DofId,
) -> Vector3<f64> {
    let (owner, _) = sk.dof_owner(dof);
    if !sk.is_ancestor_or_self(owner, carrier) {
        return Vector3::zeros();
    }
    frames.dof_axis[dof].cross(&(p - frames.origin(owner)))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::core::skeleton::builtin;

    fn approx(a: Point3<f64>, b: [f64; 3]) {
        let d = (a - Point3::from(b)).norm();
        assert!(d < 1e-12, "{a:?} vs {b:?}");
    }

    #[test]
    fn one_chain_gives_the_frames_of_the_whole_body() {
        let sk = builtin("adult-50th").unwrap();
        let mut q = vec![0.0; sk.dof_count];
        for (i, v) in q.iter_mut().enumerate() {
            *v = 7.0 + 3.0 * i as f64;
        }
        let f = forward(&sk, &q);
        for j in sk.joint_ids() {
            let c = chain(&sk, j);
            assert_eq!(c.last(), Some(&j));
            assert!(sk.joints[c[0]].parent.is_none(), "starts at the root");
            let iso = chain_frame(&sk, &q, &c, Isometry3::identity());
            assert!((iso.translation.vector - f.joint[j].translation.vector).norm() < 1e-12);
            assert!(iso.rotation.angle_to(&f.joint[j].rotation) < 1e-12);
            // Starting part-way down with the frame reached there.
            if c.len() > 2 {
                let mid = chain_frame(&sk, &q, &c[..2], Isometry3::identity());
                let rest = chain_frame(&sk, &q, &c[2..], mid);
                assert!((rest.translation.vector - iso.translation.vector).norm() < 1e-12);
            }
        }
    }

    #[test]
    fn rotations_pose_the_skeleton_as_its_angles_do() {
        let sk = builtin("adult-50th").unwrap();
        let q: Vec<f64> = (0..sk.dof_count).map(|i| 11.0 - 2.5 * i as f64).collect();
        let base = Isometry3::from_parts(
            Translation3::new(1.0, -0.5, 3.0),
            UnitQuaternion::from_axis_angle(&Vector3::y_axis(), 0.8),
        );
        let by_angles = forward_placed(&sk, &q, base);
        let rotations: Vec<_> = sk.joint_ids().map(|j| local_rotation(&sk, &q, j)).collect();
        let mut by_rotations = Frames::new(&sk);
        forward_rotations_into(&sk, &rotations, base, &mut by_rotations);
        for j in 0..sk.joints.len() {
            let (a, b) = (by_angles.joint[j], by_rotations.joint[j]);
            assert!((a.translation.vector - b.translation.vector).norm() < 1e-14, "{}", sk.joints[j].name);
            assert!(a.rotation.angle_to(&b.rotation) < 1e-7, "{}", sk.joints[j].name);
        }
        // The placement is the root's parent frame: the pelvis stands 0.95 m
        // above the base, turned with it.
        let pelvis = by_angles.origin(sk.joint_index("pelvis").unwrap());
        assert!((pelvis - Point3::new(1.0, 0.45, 3.0)).norm() < 1e-15, "{pelvis}");
    }

    #[test]
    fn rest_pose_positions_are_the_summed_offsets() {
        let sk = builtin("adult-50th").unwrap();
        let f = forward(&sk, &vec![0.0; sk.dof_count]);
        let j = |n: &str| sk.joint_index(n).unwrap();
        approx(f.origin(j("r_shoulder")), [-0.2, 1.425, 0.0]);
        approx(f.origin(j("r_elbow")), [-0.2, 1.06, 0.0]);
        approx(f.origin(j("r_wrist")), [-0.2, 0.775, 0.0]);
        approx(f.origin(j("l_shoulder")), [0.2, 1.425, 0.0]);
    }

    #[test]
    fn hand_computed_positions_of_a_flexed_arm() {
        // Shoulder flexion 90° raises the right arm forward (+Z); elbow
        // flexion 90° then points the forearm up (+Y). By hand:
        // elbow = shoulder + 0.365 z, wrist = elbow + 0.285 y.
        let sk = builtin("adult-50th").unwrap();
        let mut q = vec![0.0; sk.dof_count];
        let sh = sk.joint_index("r_shoulder").unwrap();
        let el = sk.joint_index("r_elbow").unwrap();
        q[sk.joints[sh].first_dof] = 90.0;
        q[sk.joints[el].first_dof] = 90.0;
        let f = forward(&sk, &q);
        approx(f.origin(el), [-0.2, 1.425, 0.365]);
        approx(f.origin(sk.joint_index("r_wrist").unwrap()), [-0.2, 1.71, 0.365]);

        // Right abduction 90° alone puts the elbow out to the side (−X).
        let mut q = vec![0.0; sk.dof_count];
        q[sk.joints[sh].dof(1)] = 90.0;
        let f = forward(&sk, &q);
        approx(f.origin(el), [-0.565, 1.425, 0.0]);

        // Trunk flexion 30° tips the shoulder forward about the thorax joint
        // at (0, 1.10, 0): the shoulder offset (−0.2, 0.325, 0) rotates to
        // (−0.2, 0.325 cos30, 0.325 sin30).
        let mut q = vec![0.0; sk.dof_count];
        let th = sk.joint_index("thorax").unwrap();
        q[sk.joints[th].first_dof] = 30.0;
        let f = forward(&sk, &q);
        let c = 30f64.to_radians();
        approx(f.origin(sh), [-0.2, 1.10 + 0.325 * c.cos(), 0.325 * c.sin()]);
    }
}
