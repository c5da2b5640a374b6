//! The corrected motion as a Biovision hierarchy (`.bvh`,
//! `application/x-bvh`): a HIERARCHY section from the skeleton and a MOTION
//! section of frames at a fixed frame time (docs/engines.md, "BVH").
//!
//! - Joints keep their names and nest as in the skeleton; `OFFSET` is the
//!   joint's `offset` in metres. A joint without children ends in an
//!   `End Site` at the far end of the limb it carries (or at its origin).
//! - **Channels.** A BVH joint's rotation is the product of its rotation
//!   channels in the order listed, each about a coordinate axis of the
//!   joint's frame — the contract's rule `Rot(axis₁, q₁)·Rot(axis₂, q₂)·…`
//!   when every DOF axis is ± a coordinate axis, all different. Such a joint
//!   (every joint of `adult-50th`) gets one channel per DOF in declared
//!   order, valued `±q` (the sign of its axis): the angles of the JSON
//!   answer, exactly. Any other joint (an oblique axis, or no DOFs) gets
//!   `Zrotation Xrotation Yrotation`, the Euler angles of its rotation.
//! - **Three rotation channels on every joint.** Blender's importer (and
//!   MotionBuilder's) accepts joints of 0, 3 or 6 channels only, so a joint
//!   of one or two DOFs is padded with a channel about each axis it has no
//!   DOF about, in X, Y, Z order after its own, always 0: a zero turn is
//!   the identity wherever it stands in the product, so the rotation is
//!   unchanged and the DOF channels still hold the answer's angles.
//! - **The root** has `Xposition Yposition Zposition` too, holding its world
//!   position (the rest offset while the figure stands still), with
//!   `OFFSET 0 0 0`, as CMU-style files do, so importers that add the
//!   offset and those that do not agree.

use super::Clip;
use crate::core::skeleton::{JointId, Skeleton};
use nalgebra::{Matrix3, Point3, UnitQuaternion, Vector3};
use std::fmt::Write;

/// How a joint's rotation is written.
#[derive(Debug, Clone, PartialEq)]
pub enum Channels {
    /// One channel per DOF: `(axis 0/1/2 for X/Y/Z, sign)`, then a zero
    /// channel about each other axis ([`padding`]).
    Dofs(Vec<(usize, f64)>),
    /// `Zrotation Xrotation Yrotation` of the joint's whole rotation.
    Zxy,
}

/// The channels of joint `j` (`placed`: the root carries a root transform,
/// which only Euler angles can hold).
pub fn channels(sk: &Skeleton, j: JointId, placed: bool) -> Channels {
    let joint = &sk.joints[j];
    if placed || joint.dofs.is_empty() {
        return Channels::Zxy;
    }
    let mut out = Vec::with_capacity(joint.dofs.len());
    for d in &joint.dofs {
        let a = d.axis.into_inner();
        let Some(k) = (0..3).find(|&k| (a[k].abs() - 1.0).abs() < 1e-12) else { return Channels::Zxy };
        if out.iter().any(|&(c, _)| c == k) {
            return Channels::Zxy;
        }
        out.push((k, a[k].signum()));
    }
    Channels::Dofs(out)
}

const AXIS: [&str; 3] = ["X", "Y", "Z"];

/// The axes a joint of `dofs` channels has no DOF about, in X, Y, Z order:
/// its zero channels, which make its rotation channels three.
pub fn padding(dofs: &[(usize, f64)]) -> impl Iterator<Item = usize> + '_ {
    (0..3).filter(|k| !dofs.iter().any(|&(c, _)| c == *k))
}

/// Euler angles (degrees) `[z, x, y]` with `R = Rz(z)·Rx(x)·Ry(y)`.
pub fn zxy_degrees(r: &UnitQuaternion<f64>) -> [f64; 3] {
    let m: Matrix3<f64> = r.to_rotation_matrix().into_inner();
    // R = Rz·Rx·Ry has R[2][1] = sin x, R[0][1] = −sin z cos x,
    // R[1][1] = cos z cos x, R[2][0] = −cos x sin y, R[2][2] = cos x cos y.
    let sx = m[(2, 1)].clamp(-1.0, 1.0);
    let x = sx.asin();
    let (z, y) = if sx.abs() < 1.0 - 1e-12 {
        ((-m[(0, 1)]).atan2(m[(1, 1)]), (-m[(2, 0)]).atan2(m[(2, 2)]))
    } else {
        // Gimbal lock (x = ±90°): only z ± y is defined; put it all in z.
        (m[(1, 0)].atan2(m[(0, 0)]), 0.0)
    };
    [z.to_degrees(), x.to_degrees(), y.to_degrees()]
}

/// The rotation of Euler angles `[z, x, y]` (degrees), `Rz·Rx·Ry`.
pub fn from_zxy_degrees(a: [f64; 3]) -> UnitQuaternion<f64> {
    UnitQuaternion::from_axis_angle(&Vector3::z_axis(), a[0].to_radians())
        * UnitQuaternion::from_axis_angle(&Vector3::x_axis(), a[1].to_radians())
        * UnitQuaternion::from_axis_angle(&Vector3::y_axis(), a[2].to_radians())
}

/// Writes `clip` (uniform times `1/rate_hz` apart) as BVH text.
pub fn write_bvh(sk: &Skeleton, clip: &Clip, rate_hz: f64) -> String {
    let root = sk.fk_order[0];
    let placed = clip.root.is_some();
    let chans: Vec<Channels> = sk.joint_ids().map(|j| channels(sk, j, j == root && placed)).collect();
    let mut children = vec![Vec::new(); sk.joints.len()];
    for j in sk.joint_ids() {
        if let Some(p) = sk.joints[j].parent {
            children[p].push(j);
        }
    }
    // Writing into a String cannot fail.
    let mut s = String::from("HIERARCHY\n");
    hierarchy(sk, root, 0, &chans, &children, &mut s);
    let _ = writeln!(s, "MOTION\nFrames: {}\nFrame Time: {}", clip.times.len(), 1.0 / rate_hz);
    let order = depth_first(root, &children);
    for (f, pose) in clip.poses.iter().enumerate() {
        let mut line = Vec::new();
        for &j in &order {
            let joint = &sk.joints[j];
            if j == root {
                let p = match &clip.root {
                    Some(r) => r[f] * Point3::from(joint.offset),
                    None => Point3::from(joint.offset),
                };
                line.extend([p.x, p.y, p.z]);
            }
            match &chans[j] {
                Channels::Dofs(c) => {
                    line.extend(c.iter().enumerate().map(|(k, &(_, sign))| sign * pose[joint.dof(k)]));
                    line.extend(padding(c).map(|_| 0.0));
                }
                Channels::Zxy => {
                    let mut r = crate::core::kinematics::local_rotation(sk, pose, j);
                    if let (true, Some(roots)) = (j == root, &clip.root) {
                        r = roots[f].rotation * r;
                    }
                    line.extend(zxy_degrees(&r));
                }
            }
        }
        let text: Vec<String> = line.iter().map(|x| format!("{}", x + 0.0)).collect();
        let _ = writeln!(s, "{}", text.join(" "));
    }
    s
}

/// Joints in the order BVH lists them: depth first, children in skeleton order.
fn depth_first(root: JointId, children: &[Vec<JointId>]) -> Vec<JointId> {
    let mut out = Vec::with_capacity(children.len());
    let mut stack = vec![root];
    while let Some(j) = stack.pop() {
        out.push(j);
        stack.extend(children[j].iter().rev());
    }
    out
}

fn hierarchy(sk: &Skeleton, j: JointId, depth: usize, chans: &[Channels], children: &[Vec<JointId>], s: &mut String) {
    let joint = &sk.joints[j];
    let pad = "\t".repeat(depth);
    let is_root = joint.parent.is_none();
    let offset = if is_root { Vector3::zeros() } else { joint.offset };
    let _ = writeln!(s, "{pad}{} {}\n{pad}{{", if is_root { "ROOT" } else { "JOINT" }, joint.name);
    let _ = writeln!(s, "{pad}\tOFFSET {} {} {}", offset.x + 0.0, offset.y + 0.0, offset.z + 0.0);
    let mut names: Vec<String> = Vec::new();
    if is_root {
        names.extend(["Xposition", "Yposition", "Zposition"].map(String::from));
    }
    match &chans[j] {
        Channels::Dofs(c) => {
            let axes = c.iter().map(|&(k, _)| k).chain(padding(c));
            names.extend(axes.map(|k| format!("{}rotation", AXIS[k])));
        }
        Channels::Zxy => names.extend(["Zrotation", "Xrotation", "Yrotation"].map(String::from)),
    }
    let _ = writeln!(s, "{pad}\tCHANNELS {} {}", names.len(), names.join(" "));
    for &c in &children[j] {
        hierarchy(sk, c, depth + 1, chans, children, s);
    }
    if children[j].is_empty() {
        // The end of the longest limb the joint carries, else its origin.
        let end = sk
            .limbs
            .iter()
            .filter(|l| l.joint == j)
            .map(|l| l.end.coords)
            .max_by(|a, b| a.norm().total_cmp(&b.norm()))
            .unwrap_or_else(Vector3::zeros);
        let _ = writeln!(
            s,
            "{pad}\tEnd Site\n{pad}\t{{\n{pad}\t\tOFFSET {} {} {}\n{pad}\t}}",
            end.x + 0.0,
            end.y + 0.0,
            end.z + 0.0
        );
    }
    let _ = writeln!(s, "{pad}}}");
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::core::skeleton::builtin;

    #[test]
    fn zxy_angles_rebuild_the_rotation() {
        let mut seed = 11u64;
        let mut rnd = || {
            seed ^= seed << 13;
            seed ^= seed >> 7;
            seed ^= seed << 17;
            (seed >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
        };
        for _ in 0..200 {
            let r = UnitQuaternion::from_scaled_axis(Vector3::new(rnd(), rnd(), rnd()) * 2.5);
            let back = from_zxy_degrees(zxy_degrees(&r));
            assert!(r.angle_to(&back) < 1e-9, "{r:?}");
        }
        // Gimbal lock: x = 90°.
        let r = from_zxy_degrees([30.0, 90.0, 20.0]);
        assert!(r.angle_to(&from_zxy_degrees(zxy_degrees(&r))) < 1e-7);
        // Each axis alone.
        assert!((zxy_degrees(&from_zxy_degrees([0.0, 0.0, 40.0]))[2] - 40.0).abs() < 1e-12);
    }

    #[test]
    fn adult_50th_joints_write_their_dofs_as_channels() {
        let sk = builtin("adult-50th").unwrap();
        let j = sk.joint_index("r_shoulder").unwrap();
        // flexion about −X, abduction about −Z, rotation about +Y.
        assert_eq!(channels(&sk, j, false), Channels::Dofs(vec![(0, -1.0), (2, -1.0), (1, 1.0)]));
        assert_eq!(channels(&sk, sk.joint_index("pelvis").unwrap(), false), Channels::Zxy);
    }
}
