//! Step 1 of [`Skeleton::from_spec`](super::Skeleton::from_spec): the joint
//! tree. Names, parents, offsets and DOFs are checked, the single root is
//! found, and the joints are ordered parents-first.

use super::spec::JointSpec;
use super::{validate_name, vec3, Dof, DofId, Joint, JointId, AXIS_MIN_NORM, DOF_LIMIT_BOUND_DEG, MAX_DOFS_PER_JOINT};
use crate::core::error::{Error, Errors, NameIndex};
use crate::core::limits::Limits;
use nalgebra::{Unit, Vector3};

/// The validated joint tree.
#[derive(Debug)]
pub(super) struct JointTree {
    /// Joints, in declared order.
    pub joints: Vec<Joint>,
    /// Their names.
    pub names: NameIndex,
    /// The joints, every parent before its children.
    pub fk_order: Vec<JointId>,
    /// Total DOF count: the length of a pose vector.
    pub dof_count: usize,
}

/// Validates the joints: unique names, known parents, exactly one root, no
/// cycle, 0 to 3 DOFs each with a non-zero axis and sane limits.
///
/// # Errors
/// Every broken rule, with paths relative to the skeleton (`joints[2].parent`).
pub(super) fn build(specs: &[JointSpec], limits: &Limits) -> Result<JointTree, Error> {
    let mut e = Errors::default();
    // All names first: a parent may be declared after its child.
    let mut names = NameIndex::new("joint");
    for (i, j) in specs.iter().enumerate() {
        validate_name(&mut e, &format!("joints[{i}].name"), &j.name, limits);
        names.register(&mut e, format!("joints[{i}].name"), &j.name);
    }

    let mut joints = Vec::with_capacity(specs.len());
    let mut dof_count = 0;
    for (i, j) in specs.iter().enumerate() {
        let p = |f: &str| format!("joints[{i}].{f}");
        let parent = parent(&mut e, &names, i, j, &p("parent")).map(JointId);
        let offset = vec3(&mut e, &p("offset"), j.offset, limits);
        if j.dofs.len() > MAX_DOFS_PER_JOINT {
            e.push(p("dofs"), format!("{} DOFs; a joint has 0 to {MAX_DOFS_PER_JOINT}", j.dofs.len()));
        }
        let dofs = dofs(&mut e, i, j, limits);
        joints.push(Joint { name: j.name.clone(), parent, offset, first_dof: DofId(dof_count), dofs });
        dof_count += j.dofs.len();
    }
    check_single_root(&mut e, specs);
    e.check()?;

    let fk_order = topological_order(&joints).map_err(|cycle_at| {
        Error::field(
            format!("joints[{cycle_at}].parent"),
            format!("joint '{}' is part of a parent cycle", joints[cycle_at].name),
        )
    })?;
    Ok(JointTree { joints, names, fk_order, dof_count })
}

/// The parent of joint `i`: `None` for a root, and for a parent that is
/// unknown or the joint itself (both recorded).
fn parent(e: &mut Errors, names: &NameIndex, i: usize, j: &JointSpec, path: &str) -> Option<usize> {
    let k = names.resolve(e, path, j.parent.as_deref()?)?;
    if k == i {
        e.push(path, "a joint cannot be its own parent");
        return None;
    }
    Some(k)
}

/// The DOFs of joint `i`: unique names, a non-zero axis (normalised), finite
/// limits with min below max, within one turn either way.
fn dofs(e: &mut Errors, i: usize, j: &JointSpec, limits: &Limits) -> Vec<Dof> {
    let mut names = NameIndex::new("DOF");
    let mut dofs = Vec::with_capacity(j.dofs.len());
    for (k, d) in j.dofs.iter().enumerate() {
        let dp = |f: &str| format!("joints[{i}].dofs[{k}].{f}");
        validate_name(e, &dp("name"), &d.name, limits);
        if names.insert(&d.name).is_err() {
            e.push(dp("name"), format!("duplicate DOF name '{}' in joint '{}'", d.name, j.name));
        }
        let axis = vec3(e, &dp("axis"), d.axis, limits);
        let axis = Unit::try_new(axis, AXIS_MIN_NORM).unwrap_or_else(|| {
            e.push(dp("axis"), "the axis must not be zero");
            Vector3::x_axis()
        });
        let ok_min = e.finite(|| dp("min"), d.min);
        let ok_max = e.finite(|| dp("max"), d.max);
        if ok_min && ok_max {
            if d.min >= d.max {
                e.push(dp("min"), format!("min ({}) must be below max ({})", d.min, d.max));
            }
            if d.min < -DOF_LIMIT_BOUND_DEG || d.max > DOF_LIMIT_BOUND_DEG {
                e.push(
                    dp("min"),
                    format!("limits must lie within [-{DOF_LIMIT_BOUND_DEG}, {DOF_LIMIT_BOUND_DEG}] degrees"),
                );
            }
        }
        dofs.push(Dof { name: d.name.clone(), axis, min_deg: d.min, max_deg: d.max });
    }
    dofs
}

/// Exactly one joint is declared without a parent (a parent that is
/// unknown is an error of its own, not a second root).
fn check_single_root(e: &mut Errors, specs: &[JointSpec]) {
    let roots: Vec<&str> = specs.iter().filter(|j| j.parent.is_none()).map(|j| j.name.as_str()).collect();
    if roots.len() > 1 {
        e.push(
            "joints",
            format!("exactly one root joint (parent null) is allowed; found {}: {}", roots.len(), roots.join(", ")),
        );
    } else if roots.is_empty() && !specs.is_empty() {
        e.push("joints", "no root joint (one joint must have parent null); the parents form a cycle");
    }
}

/// Parents-first order (by depth, then declared order), or the index of a
/// joint on a cycle.
fn topological_order(joints: &[Joint]) -> Result<Vec<JointId>, usize> {
    let n = joints.len();
    let mut depth: Vec<Option<usize>> = vec![None; n];
    for start in 0..n {
        // Walk up to a joint of known depth; more than n steps means a cycle.
        let mut path = Vec::new();
        let mut j = JointId(start);
        while depth[j].is_none() {
            path.push(j);
            if path.len() > n {
                return Err(start);
            }
            match joints[j].parent {
                None => {
                    depth[j] = Some(0);
                    path.pop();
                    break;
                }
                Some(p) => j = p,
            }
        }
        // Back down the walk: each parent's depth is known by now.
        let mut known = depth[j];
        while let Some(k) = path.pop() {
            known = known.map(|d| d + 1);
            depth[k] = known;
        }
    }
    let mut order: Vec<JointId> = (0..n).map(JointId).collect();
    order.sort_by_key(|&j| (depth[j], j));
    Ok(order)
}

/// Whether `j` is a strict descendant of `a`. The tree is acyclic here.
pub(super) fn is_descendant(joints: &[Joint], mut j: JointId, a: JointId) -> bool {
    let mut steps = 0;
    while let Some(p) = joints[j].parent {
        if p == a {
            return true;
        }
        j = p;
        steps += 1;
        if steps > joints.len() {
            return false;
        }
    }
    false
}

#[cfg(test)]
mod tests {
    use super::super::spec::DofSpec;
    use super::*;

    fn joint(name: &str, parent: Option<&str>, dofs: usize) -> JointSpec {
        let dof = |k: usize| DofSpec { name: format!("d{k}"), axis: [0.0, 0.0, 1.0], min: -90.0, max: 90.0 };
        JointSpec {
            name: name.into(),
            parent: parent.map(Into::into),
            offset: [0.0, 0.1, 0.0],
            dofs: (0..dofs).map(dof).collect(),
            note: None,
        }
    }

    fn errors(specs: &[JointSpec]) -> Vec<String> {
        match build(specs, &Limits::default()) {
            Err(e) => e.field_errors().iter().map(ToString::to_string).collect(),
            Ok(_) => panic!("expected a validation error"),
        }
    }

    #[test]
    fn parents_come_first_and_dofs_are_numbered_in_declared_order() {
        // Declared child first: the order puts the root first anyway.
        let specs = [joint("hand", Some("arm"), 1), joint("arm", Some("root"), 3), joint("root", None, 0)];
        let t = build(&specs, &Limits::default()).unwrap();
        assert_eq!(t.fk_order, [2, 1, 0].map(JointId));
        assert_eq!(t.dof_count, 4);
        assert_eq!(t.joints[0].first_dof, DofId(0));
        assert_eq!(t.joints[1].first_dof, DofId(1));
        assert_eq!(t.joints[0].parent, Some(JointId(1)));
        assert_eq!(t.names.get("root"), Some(2));
    }

    #[test]
    fn an_unknown_parent_names_the_closest_joint() {
        let specs =
            [joint("root", None, 0), joint("r_shoulder", Some("root"), 3), joint("r_elbow", Some("r_sholder"), 2)];
        assert_eq!(errors(&specs), ["joints[2].parent: unknown joint 'r_sholder'; did you mean 'r_shoulder'?"]);
    }

    #[test]
    fn roots_self_parents_and_cycles() {
        assert_eq!(errors(&[joint("a", Some("a"), 0)])[0], "joints[0].parent: a joint cannot be its own parent");
        let two = errors(&[joint("a", None, 0), joint("b", None, 0)]);
        assert_eq!(two, ["joints: exactly one root joint (parent null) is allowed; found 2: a, b"]);
        let cycle = errors(&[joint("root", None, 0), joint("b", Some("c"), 0), joint("c", Some("b"), 0)]);
        assert_eq!(cycle, ["joints[1].parent: joint 'b' is part of a parent cycle"]);
    }

    #[test]
    fn dof_rules() {
        let mut j = joint("a", Some("root"), 2);
        j.dofs[1].name = "d0".into();
        j.dofs[0].min = -400.0;
        j.dofs[1].axis = [0.0; 3];
        let r = errors(&[joint("root", None, 0), j, joint("b", Some("root"), 4)]);
        assert_eq!(
            r,
            [
                "joints[1].dofs[0].min: limits must lie within [-360, 360] degrees",
                "joints[1].dofs[1].name: duplicate DOF name 'd0' in joint 'a'",
                "joints[1].dofs[1].axis: the axis must not be zero",
                "joints[2].dofs: 4 DOFs; a joint has 0 to 3",
            ]
        );
    }
}
