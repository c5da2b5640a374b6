//! The figure of a rig: `adult-50th`'s joints, DOFs, limits and limbs,
//! placed and sized by the rig's own bones (docs/engines.md, "Your own
//! rig"; the scaling rules and their sources are in docs/skeleton.md,
//! "Figures from rigs").
//!
//! - **The bones** that play the joints are found by [`super::bones`]: by
//!   name through a bone map, by Unity's humanoid names, or from a VRM
//!   avatar's humanoid extension.
//! - **The rest pose** is the skin's bind pose: each bone's world
//!   transform at bind, from its node transforms where they agree with the
//!   inverse bind matrices to single-precision rounding (the matrices are
//!   stored as `f32`, the nodes' transforms as JSON doubles, so a rig's
//!   offsets keep the doubles it was written with), else the inverse bind
//!   matrices' own, placed so the root bone stays at its node.
//! - **The figure's frame** is glTF's (+Y up); if the rig faces another
//!   way about +Y than +Z, the figure's frame is turned about +Y so that
//!   its left shoulder is at +X (`turn`, the BVH map's `source_rotation`).
//! - **The rig's rest, in the figure's angles** (`rest_pose`): each joint
//!   with a segment (the shoulder to the elbow, …) is turned by the
//!   shortest arc from `adult-50th`'s segment direction to the rig's, split
//!   into its DOFs, parents first — a T-pose rig's shoulders come out
//!   abducted 90°, the BVH maps' T-pose offset. The offsets are the rig's
//!   bone-to-bone vectors taken back through that pose, so the figure
//!   posed at `rest_pose` has its joints exactly at the rig's bones.
//! - **Limbs, masses and inertias** are `adult-50th`'s scaled by the rig's
//!   segment lengths (see docs/skeleton.md).

use super::bones::{node_name, Found};
use super::glb::{bad, Glb};
use super::tree::{origin_of, rotation_of, Tree};
use crate::api::import::split;
use crate::api::problem::Problem;
use crate::core::skeleton::{InertiaSpec, JointId, Skeleton, SkeletonSpec};
use nalgebra::{Matrix4, UnitQuaternion, Vector3};
use std::collections::BTreeMap;

/// The joint whose direction to the next one is a joint's segment (its
/// rest direction sets the joint's rest angles, its length the joint's
/// scale).
const SEGMENTS: [(&str, &str); 9] = [
    ("thorax", "neck"),
    ("r_shoulder", "r_elbow"),
    ("r_elbow", "r_wrist"),
    ("l_shoulder", "l_elbow"),
    ("l_elbow", "l_wrist"),
    ("r_hip", "r_knee"),
    ("r_knee", "r_ankle"),
    ("l_hip", "l_knee"),
    ("l_knee", "l_ankle"),
];

/// Joints without a segment of their own, sized as the segment before them.
const SCALED_AS: [(&str, &str); 5] =
    [("r_wrist", "r_elbow"), ("l_wrist", "l_elbow"), ("r_ankle", "r_knee"), ("l_ankle", "l_knee"), ("neck", "thorax")];

/// Scale factors this close to 1 are 1: a rig of `adult-50th`'s own
/// lengths keeps its numbers exactly, not to the last bit of a division.
const SCALE_SNAP: f64 = 1e-12;

/// Each mapped node's world rotation and position at bind.
pub type Bind = BTreeMap<usize, (UnitQuaternion<f64>, Vector3<f64>)>;

/// A rig read into a figure, and what it takes to carry poses between them.
#[derive(Debug, Clone)]
pub struct Rig {
    /// The figure, in the request format.
    pub spec: SkeletonSpec,
    /// Figure joint → the rig's node.
    pub bones: BTreeMap<JointId, usize>,
    /// The rig's root bone (the figure's root joint, `pelvis`).
    pub root: usize,
    /// From the rig's frame to the figure's: a turn about +Y.
    pub turn: UnitQuaternion<f64>,
    /// The figure's angles at the rig's rest (degrees).
    pub rest_pose: Vec<f64>,
    /// Each mapped node's world rotation and position at bind.
    pub bind: Bind,
}

/// The rig of `glb` with the bones `found`, on `builtin`'s joints
/// (`adult-50th`).
///
/// # Errors
/// 422 at the path that names a bone (`map.bones.…`, the VRM extension's
/// entry) for a joint whose parent joint is not mapped or for bones at
/// the same place, and at `skins[i].inverseBindMatrices` naming the node
/// whose matrix is not invertible.
pub fn build(glb: &Glb<'_>, tree: &Tree, found: &Found, builtin: &Skeleton) -> Result<Rig, Problem> {
    let name_of = |n: usize| node_name(glb, n);
    let (root, bones) = (found.root, &found.bones);
    for &j in bones.keys() {
        if let Some(p) = builtin.joints[j].parent {
            if !bones.contains_key(&p) {
                return Err(bad(
                    found.path(builtin, j),
                    format!("mapped, but its parent joint '{}' is not", builtin.joints[p].name),
                ));
            }
        }
    }
    let bind = bind_pose(glb, tree, root, &bones.values().copied().collect::<Vec<_>>())?;
    let pos = |j: JointId| bind[&bones[&j]].1;
    let joint = |name: &str| builtin.joint_index(name);

    // The figure's facing: its left shoulder at +X.
    let (rs, ls) = (joint("r_shoulder"), joint("l_shoulder"));
    let across = match (rs, ls) {
        (Some(r), Some(l)) => pos(l) - pos(r),
        _ => Vector3::x(),
    };
    let angle = across.z.atan2(across.x);
    let turn = if angle.abs() < SCALE_SNAP {
        UnitQuaternion::identity()
    } else {
        UnitQuaternion::from_axis_angle(&Vector3::y_axis(), angle)
    };

    // The rig's rest in the figure's angles, parents first.
    let segment = |j: JointId| {
        SEGMENTS
            .iter()
            .find(|(a, _)| *a == builtin.joints[j].name)
            .and_then(|(_, c)| joint(c))
            .filter(|c| bones.contains_key(c))
    };
    let mut rest_pose = vec![0.0; builtin.dof_count];
    let mut world = vec![UnitQuaternion::identity(); builtin.joints.len()];
    for &j in &builtin.fk_order {
        let parent = builtin.joints[j].parent.map_or(UnitQuaternion::identity(), |p| world[p]);
        let mut local = UnitQuaternion::identity();
        if let (Some(c), true) = (segment(j), bones.contains_key(&j)) {
            let d1 = parent.inverse() * (turn * (pos(c) - pos(j)));
            let d0 = builtin.joints[c].offset;
            if d1.norm() < 1e-9 {
                return Err(bad(
                    found.path(builtin, c),
                    format!(
                        "bone '{}' is where '{}' is: a segment needs a length",
                        name_of(bones[&c]),
                        name_of(bones[&j])
                    ),
                ));
            }
            let jt = &builtin.joints[j];
            let arc = UnitQuaternion::rotation_between(&d0, &d1).unwrap_or_else(|| {
                jt.dofs.first().map_or(UnitQuaternion::identity(), |d| {
                    UnitQuaternion::from_axis_angle(&d.axis, std::f64::consts::PI)
                })
            });
            let axes: Vec<_> = jt.dofs.iter().map(|d| d.axis).collect();
            let limits: Vec<_> = jt.dofs.iter().map(|d| (d.min_deg, d.max_deg)).collect();
            for (k, (_, kept)) in split(&axes, &limits, &arc).into_iter().enumerate() {
                rest_pose[jt.dof(k)] = if kept.abs() < SCALE_SNAP { 0.0 } else { kept };
            }
            local = crate::core::kinematics::local_rotation(builtin, &rest_pose, j);
        }
        world[j] = parent * local;
    }

    // Offsets, scales, limbs.
    let mut spec = builtin.spec.clone();
    spec.name = "rig".into();
    spec.note = Some(format!(
        "{} placed and sized by a glTF rig's bones (docs/skeleton.md, \"Figures from rigs\")",
        builtin.name
    ));
    let snap = |s: f64| if (s - 1.0).abs() < SCALE_SNAP { 1.0 } else { s };
    let mut offset: Vec<Vector3<f64>> = builtin.joints.iter().map(|j| j.offset).collect();
    let body = match (rs, ls) {
        (Some(r), Some(l)) => {
            let adult = |j: JointId| crate::core::kinematics::forward(builtin, &vec![0.0; builtin.dof_count]).origin(j);
            snap((pos(l) - pos(r)).norm() / (adult(l) - adult(r)).norm())
        }
        _ => 1.0,
    };
    let mut scale = vec![body; builtin.joints.len()];
    for &j in &builtin.fk_order {
        match builtin.joints[j].parent {
            None => offset[j] = turn * pos(j),
            Some(p) if bones.contains_key(&j) => offset[j] = world[p].inverse() * (turn * (pos(j) - pos(p))),
            Some(p) => offset[j] = builtin.joints[j].offset * scale[p],
        }
    }
    for &j in &builtin.fk_order {
        let name = builtin.joints[j].name.as_str();
        scale[j] = if let Some(c) = segment(j) {
            snap(offset[c].norm() / builtin.joints[c].offset.norm())
        } else if let Some((_, from)) = SCALED_AS.iter().find(|(a, _)| *a == name) {
            joint(from).map_or(body, |f| scale[f])
        } else {
            body
        };
    }
    for (j, js) in spec.joints.iter_mut().enumerate() {
        js.offset = [offset[j].x, offset[j].y, offset[j].z];
        js.note = None;
    }
    for (l, ls) in spec.limbs.iter_mut().enumerate() {
        let limb = &builtin.limbs[l];
        let j = limb.joint;
        let s = scale[j];
        let place = |p: [f64; 3]| -> [f64; 3] {
            let child = builtin.joint_ids().find(|&c| {
                builtin.joints[c].parent == Some(j)
                    && bones.contains_key(&c)
                    && builtin.joints[c].offset == Vector3::from(p)
            });
            match child {
                Some(c) => [offset[c].x, offset[c].y, offset[c].z],
                None => p.map(|x| x * s),
            }
        };
        ls.start = place(ls.start);
        ls.end = place(ls.end);
        ls.radius *= s;
        ls.mass *= s * s * s;
        if let InertiaSpec::Tensor(t) = &mut ls.inertia {
            for row in t.iter_mut() {
                for x in row.iter_mut() {
                    *x *= s.powi(5);
                }
            }
        }
        ls.note = (s != 1.0).then(|| format!("{}'s {} scaled by {s:.4}", builtin.name, limb.name));
    }
    let bind_of: Bind = bones.values().map(|&n| (n, bind[&n])).collect();
    Ok(Rig { spec, bones: bones.clone(), root, turn, rest_pose, bind: bind_of })
}

/// The world rotation and position at bind of each of `nodes` (see the
/// module documentation): the nodes' own transforms where every skin
/// joint's `world·inverseBind` agrees, else the inverse bind matrices
/// placed at the root bone.
fn bind_pose(glb: &Glb<'_>, tree: &Tree, root: usize, nodes: &[usize]) -> Result<Bind, Problem> {
    let world = tree.world_at(None, 0.0);
    let name = |n: usize| glb.gltf.nodes.get(n).and_then(|x| x.name.clone()).unwrap_or_else(|| format!("node {n}"));
    let (si, skin) = glb
        .gltf
        .skins
        .iter()
        .enumerate()
        .find(|(_, s)| s.joints.contains(&root))
        .ok_or_else(|| bad("skins", format!("no skin has the root bone '{}' among its joints", name(root))))?;
    let path = format!("skins[{si}].inverseBindMatrices");
    let ibm: Vec<Matrix4<f64>> = match skin.inverse_bind_matrices {
        None => vec![Matrix4::identity(); skin.joints.len()],
        Some(a) => {
            let rows = glb.rows(a, &["MAT4"])?;
            if rows.len() != skin.joints.len() {
                return Err(bad(&path, format!("{} matrices for {} joints", rows.len(), skin.joints.len())));
            }
            rows.iter().map(|r| Matrix4::from_column_slice(r)).collect()
        }
    };
    let mut inverse = BTreeMap::new();
    for (k, (&n, m)) in skin.joints.iter().zip(&ibm).enumerate() {
        if n >= world.len() {
            return Err(bad(format!("skins[{si}].joints[{k}]"), format!("no node {n}")));
        }
        let affine = (m[(3, 0)], m[(3, 1)], m[(3, 2)], m[(3, 3)]) == (0.0, 0.0, 0.0, 1.0);
        let det = m.fixed_view::<3, 3>(0, 0).determinant();
        let inv = m.try_inverse().filter(|_| affine && det.is_finite() && det.abs() > 1e-12);
        match inv {
            Some(i) => {
                inverse.insert(n, (i, world[n] * m));
            }
            None => {
                return Err(bad(
                    format!("{path}[{k}]"),
                    format!(
                        "the inverse bind matrix of bone '{}' (node {n}) is not an invertible affine matrix",
                        name(n)
                    ),
                ))
            }
        }
    }
    let Some(&(_, reference)) = inverse.get(&root) else {
        return Err(bad(
            format!("skins[{si}].joints"),
            format!("the root bone '{}' is not a joint of the skin", name(root)),
        ));
    };
    let tolerance = 1e-5 * (1.0 + reference.amax());
    let agree = inverse.values().all(|(_, b)| (b - reference).amax() <= tolerance);
    let mut out = BTreeMap::new();
    for &n in nodes {
        let m = match (agree, inverse.get(&n)) {
            (true, _) | (false, None) => world[n],
            (false, Some((inv, _))) => reference * inv,
        };
        let r = rotation_of(&m).ok_or_else(|| {
            bad(format!("nodes[{n}]"), format!("bone '{}' has a degenerate or mirrored transform at bind", name(n)))
        })?;
        out.insert(n, (r, origin_of(&m)));
    }
    Ok(out)
}
