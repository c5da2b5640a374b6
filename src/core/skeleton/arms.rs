//! Step 3 of [`Skeleton::from_spec`](super::Skeleton::from_spec): the arms,
//! the chains the mobility model moves (docs/contract.md §2). Each names its
//! joints and limbs, which must form a shoulder → elbow (→ wrist) chain, and
//! no two arms share a joint.

use super::joints::{is_descendant, JointTree};
use super::limbs::Limbs;
use super::spec::ArmSpec;
use super::{validate_name, Arm, DofId, Joint, JointId, LimbId};
use crate::core::error::{Error, Errors, NameIndex};
use crate::core::limits::Limits;

/// The validated arms and their names.
#[derive(Debug)]
pub(super) struct Arms {
    /// Arms, in declared order.
    pub arms: Vec<Arm>,
    /// Their names.
    pub names: NameIndex,
}

/// Validates the arms against the joints and limbs.
///
/// # Errors
/// Every broken rule, with paths relative to the skeleton (`arms[0].elbow`).
pub(super) fn build(specs: &[ArmSpec], tree: &JointTree, limbs: &Limbs, limits: &Limits) -> Result<Arms, Error> {
    let mut e = Errors::default();
    let mut names = NameIndex::new("arm");
    let children = children_of(&tree.joints);
    let mut arms = Vec::with_capacity(specs.len());
    for (i, a) in specs.iter().enumerate() {
        validate_name(&mut e, &format!("arms[{i}].name"), &a.name, limits);
        names.register(&mut e, format!("arms[{i}].name"), &a.name);
        if let Some(parts) = resolve(&mut e, i, a, tree, limbs) {
            let before = e.len();
            check_chain(&mut e, i, a, &parts, &tree.joints, &limbs.limbs);
            if e.len() == before {
                arms.push(assemble(a, parts, tree, &limbs.limbs, &children));
            }
        }
    }
    e.check()?;
    check_disjoint(&mut e, &arms);
    e.finish_with(Arms { arms, names })
}

/// An arm's joints and limbs, by index.
#[derive(Debug, Clone, Copy)]
struct Parts {
    shoulder: JointId,
    elbow: JointId,
    wrist: Option<JointId>,
    upper: LimbId,
    lower: LimbId,
    hand: Option<LimbId>,
}

/// Looks up every name of arm `i`; `None` when one is unknown (recorded,
/// each with the closest names).
fn resolve(e: &mut Errors, i: usize, a: &ArmSpec, tree: &JointTree, limbs: &Limbs) -> Option<Parts> {
    let p = |f: &str| format!("arms[{i}].{f}");
    let (joints, limbs) = (&tree.names, &limbs.names);
    let shoulder = joints.resolve(e, p("shoulder"), &a.shoulder).map(JointId);
    let elbow = joints.resolve(e, p("elbow"), &a.elbow).map(JointId);
    let wrist = optional(e, joints, p("wrist"), a.wrist.as_deref()).map(|w| w.map(JointId));
    let upper = limbs.resolve(e, p("upper"), &a.upper).map(LimbId);
    let lower = limbs.resolve(e, p("lower"), &a.lower).map(LimbId);
    let hand = optional(e, limbs, p("hand"), a.hand.as_deref()).map(|h| h.map(LimbId));
    Some(Parts { shoulder: shoulder?, elbow: elbow?, wrist: wrist?, upper: upper?, lower: lower?, hand: hand? })
}

/// An optional reference: `Some(None)` when not given, `None` when given
/// but unknown (recorded).
fn optional(e: &mut Errors, names: &NameIndex, path: String, name: Option<&str>) -> Option<Option<usize>> {
    match name {
        None => Some(None),
        Some(n) => names.resolve(e, path, n).map(Some),
    }
}

/// The chain rules: the elbow is the shoulder's child, the shoulder is not
/// the root, both have DOFs, the wrist lies below the elbow, and each limb
/// is carried where it belongs.
fn check_chain(e: &mut Errors, i: usize, a: &ArmSpec, parts: &Parts, joints: &[Joint], limbs: &[super::Limb]) {
    let p = |f: &str| format!("arms[{i}].{f}");
    let Parts { shoulder, elbow, wrist, upper, lower, hand } = *parts;
    if joints[elbow].parent != Some(shoulder) {
        e.push(p("elbow"), format!("the elbow '{}' must be a child of the shoulder '{}'", a.elbow, a.shoulder));
    }
    if joints[shoulder].parent.is_none() {
        e.push(p("shoulder"), "the shoulder must not be the root joint");
    }
    if joints[shoulder].dofs.is_empty() {
        e.push(p("shoulder"), format!("the shoulder '{}' has no DOF", a.shoulder));
    }
    if joints[elbow].dofs.is_empty() {
        e.push(p("elbow"), format!("the elbow '{}' needs a first DOF (flexion)", a.elbow));
    }
    if let Some(w) = wrist {
        if !is_descendant(joints, w, elbow) {
            e.push(p("wrist"), format!("the wrist '{}' must lie below the elbow '{}'", joints[w].name, a.elbow));
        }
    }
    if limbs[upper].joint != shoulder {
        e.push(p("upper"), format!("the upper-arm limb must be carried by the shoulder '{}'", a.shoulder));
    }
    if limbs[lower].joint != elbow {
        e.push(p("lower"), format!("the forearm limb must be carried by the elbow '{}'", a.elbow));
    }
    if let Some(h) = hand {
        if !is_descendant(joints, limbs[h].joint, elbow) || limbs[h].joint == elbow {
            e.push(p("hand"), "the hand limb must be carried by a joint below the elbow (the wrist)");
        }
    }
}

/// The arm of a valid chain: the model's DOFs (the shoulder's, then the
/// elbow's flexion), the shoulder's subtree parents-first, and its limbs.
fn assemble(a: &ArmSpec, parts: Parts, tree: &JointTree, limbs: &[super::Limb], children: &[Vec<JointId>]) -> Arm {
    let Parts { shoulder, elbow, wrist, upper, lower, hand } = parts;
    let joints = &tree.joints;
    let mut dofs: Vec<DofId> = (0..joints[shoulder].dofs.len()).map(|k| joints[shoulder].dof(k)).collect();
    dofs.push(joints[elbow].first_dof);
    let mut sub = subtree(children, shoulder);
    let arm_limbs: Vec<LimbId> = (0..limbs.len()).map(LimbId).filter(|&l| sub.contains(&limbs[l].joint)).collect();
    // Arm joints parents-first, so an arm can be re-posed on its own.
    let mut rank = vec![0; joints.len()];
    for (k, &j) in tree.fk_order.iter().enumerate() {
        rank[j] = k;
    }
    sub.sort_by_key(|&j| rank[j]);
    Arm {
        name: a.name.clone(),
        shoulder,
        elbow,
        wrist,
        upper,
        lower,
        hand,
        dofs,
        joints: sub,
        limbs: arm_limbs,
        hand_point_limb: hand.unwrap_or(lower),
    }
}

/// No joint belongs to two arms.
fn check_disjoint(e: &mut Errors, arms: &[Arm]) {
    for (i, a) in arms.iter().enumerate() {
        for b in &arms[..i] {
            if a.joints.iter().any(|j| b.joints.contains(j)) {
                e.push(format!("arms[{i}]"), format!("arm '{}' shares joints with arm '{}'", a.name, b.name));
            }
        }
    }
}

/// Each joint's children, in declared order.
fn children_of(joints: &[Joint]) -> Vec<Vec<JointId>> {
    let mut c = vec![Vec::new(); joints.len()];
    for (i, j) in joints.iter().enumerate() {
        if let Some(p) = j.parent {
            c[p].push(JointId(i));
        }
    }
    c
}

/// `root` and every joint below it, in index order.
fn subtree(children: &[Vec<JointId>], root: JointId) -> Vec<JointId> {
    let mut out = vec![root];
    let mut k = 0;
    while k < out.len() {
        out.extend_from_slice(&children[out[k]]);
        k += 1;
    }
    out.sort_unstable();
    out
}

#[cfg(test)]
mod tests {
    use super::super::{builtin_spec, joints, limbs};
    use super::*;

    /// The built-in skeleton's joints and limbs, and its arms to vary.
    fn adult() -> (JointTree, Limbs, Vec<ArmSpec>) {
        let spec = builtin_spec("adult-50th").unwrap();
        let limits = Limits::default();
        let tree = joints::build(&spec.joints, &limits).unwrap();
        let limbs = limbs::build(&spec.limbs, &tree.names, &limits).unwrap();
        (tree, limbs, spec.arms)
    }

    fn errors(specs: &[ArmSpec]) -> Vec<String> {
        let (tree, limbs, _) = adult();
        match build(specs, &tree, &limbs, &Limits::default()) {
            Err(e) => e.field_errors().iter().map(ToString::to_string).collect(),
            Ok(_) => panic!("expected a validation error"),
        }
    }

    #[test]
    fn an_arm_moves_the_shoulder_subtree_parents_first() {
        let (tree, limbs, specs) = adult();
        let arms = build(&specs, &tree, &limbs, &Limits::default()).unwrap();
        let right = &arms.arms[arms.names.get("right").unwrap()];
        assert_eq!(right.joints[0], right.shoulder, "the shoulder heads its chain");
        assert_eq!(right.dofs.len(), super::super::ARM_DOFS, "shoulder 3 DOFs + elbow flexion");
        assert_eq!(right.hand_point_limb, right.hand.unwrap());
        for &l in &right.limbs {
            assert!(right.joints.contains(&limbs.limbs[l].joint));
        }
    }

    #[test]
    fn unknown_parts_name_the_closest_ones() {
        let (_, _, mut specs) = adult();
        specs[0].shoulder = "r_sholder".into();
        specs[0].hand = Some("r_hnd".into());
        assert_eq!(
            errors(&specs[..1]),
            [
                "arms[0].shoulder: unknown joint 'r_sholder'; did you mean 'r_shoulder'?",
                "arms[0].hand: unknown limb 'r_hnd'; did you mean 'r_hand'?",
            ]
        );
    }

    #[test]
    fn chain_rules() {
        let (_, _, specs) = adult();
        let mut bad = specs[0].clone();
        std::mem::swap(&mut bad.upper, &mut bad.lower);
        let r = errors(&[bad]);
        assert!(r[0].starts_with("arms[0].upper: the upper-arm limb must be carried by the shoulder"), "{r:?}");
        assert!(r[1].starts_with("arms[0].lower: the forearm limb must be carried by the elbow"), "{r:?}");
        let mut twice = specs[0].clone();
        twice.name = "again".into();
        assert_eq!(errors(&[specs[0].clone(), twice]), ["arms[1]: arm 'again' shares joints with arm 'right'"]);
        assert_eq!(
            errors(&[specs[0].clone(), specs[0].clone()]).first().unwrap(),
            "arms[1].name: duplicate arm name 'right'"
        );
    }
}
