//! Skeleton model: a tree of rotational joints carrying rigid capsule limbs
//! (docs/contract.md §2; paper section 4.1: "a hierarchy of rotational joints each
//! having up to three DOFs limited to believable postures").
//!
//! [`SkeletonSpec`] is the JSON form, read and written with serde;
//! [`Skeleton`] is the validated form the pipeline works on, with names
//! resolved to typed indices ([`JointId`], [`LimbId`], [`DofId`], [`ArmId`]: module `ids`), axes normalised, limits in degrees and inertia
//! tensors computed. [`Skeleton::from_spec`] validates in four steps, one
//! module each: `joints` (the tree), `limbs`, `arms`, and `pairs`
//! (the self-collision pairs).

mod arms;
mod ids;
mod joints;
mod limbs;
mod pairs;
mod spec;

pub(crate) use ids::typed_index;
pub use ids::{ArmId, DofId, JointId, LimbId};
pub use spec::{ArmSpec, DofSpec, InertiaSpec, JointSpec, LimbSpec, SkeletonSpec};

use crate::core::error::{Error, Errors, NameIndex};
use crate::core::limits::Limits;
use nalgebra::{Matrix3, Point3, Unit, Vector3};

/// The built-in skeletons' JSON, embedded in the binary.
const ADULT_50TH_JSON: &str = include_str!("../../../data/skeletons/adult-50th.json");

/// Names of the built-in skeletons, in listing order.
pub const BUILTIN_NAMES: &[&str] = &["adult-50th"];

/// The JSON of a built-in skeleton, as shipped.
pub fn builtin_spec(name: &str) -> Option<SkeletonSpec> {
    let json = match name {
        "adult-50th" => ADULT_50TH_JSON,
        _ => return None,
    };
    // The embedded file is checked by the `builtin_skeletons_parse` test.
    Some(serde_json::from_str(json).expect("embedded skeleton JSON is valid"))
}

/// A built-in skeleton, validated.
pub fn builtin(name: &str) -> Option<Skeleton> {
    let spec = builtin_spec(name)?;
    // Validation of every built-in is pinned by a unit test.
    Some(Skeleton::from_spec(spec, &Limits::default()).expect("built-in skeleton is valid"))
}

// ---------------------------------------------------------------------------
// Bounds of a skeleton's numbers
// ---------------------------------------------------------------------------

/// A rotational joint has at most three independent rotations (a ball
/// joint such as the shoulder; paper section 4.1).
pub const MAX_DOFS_PER_JOINT: usize = 3;

/// DOF limits lie within one full turn either way, degrees: a turn covers
/// every posture a rotation can reach, so a limit beyond it is a slip (a
/// value in tenths of a degree, a missing decimal point), not a joint.
pub const DOF_LIMIT_BOUND_DEG: f64 = 360.0;

/// How far outside a DOF's limits an angle may be (degrees) and still count
/// as within them, everywhere: input keyframes, imported clips, the closed
/// forms' postures, interpolated motions. Far below anything a viewer or
/// the model can tell; far above the rounding of decimal round trips in
/// client code and of the closed forms' trigonometry at a limit.
pub const LIMIT_SLACK_DEG: f64 = 1e-6;

/// Largest limb capsule radius, metres: far beyond any human limb (a trunk
/// is about 0.15 m) yet room for larger figures, while a millimetre-for-metre
/// slip (40 for 0.04) lands well above it.
pub const MAX_LIMB_RADIUS_M: f64 = 1.0;

/// Largest limb mass, kg: far beyond any human segment (a 75 kg adult's
/// trunk is about 35 kg) yet room for larger figures, while a
/// gram-for-kilogram slip (1200 for 1.2) lands above it.
pub const MAX_LIMB_MASS_KG: f64 = 1000.0;

/// Shortest DOF axis accepted before normalising; anything shorter is
/// "zero". Far below any axis written by hand (they are unit vectors) and
/// far above the rounding noise of a normalised one (about 1e-16).
const AXIS_MIN_NORM: f64 = 1e-9;

// ---------------------------------------------------------------------------
// Validated form
// ---------------------------------------------------------------------------

/// A validated skeleton. Joints keep their declared order; `fk_order` lists
/// them parents-first for forward kinematics.
#[derive(Debug, Clone)]
pub struct Skeleton {
    /// Skeleton name.
    pub name: String,
    /// Joints, in declared order.
    pub joints: Vec<Joint>,
    /// Limbs, in declared order.
    pub limbs: Vec<Limb>,
    /// Arms, in declared order.
    pub arms: Vec<Arm>,
    /// The joints, every parent before its children.
    pub fk_order: Vec<JointId>,
    /// Total DOF count: the length of a pose vector.
    pub dof_count: usize,
    /// Limb pairs checked for self-collision: (arm limb, other limb).
    pub self_pairs: Vec<(LimbId, LimbId)>,
    /// The JSON it was built from, for echoing.
    pub spec: SkeletonSpec,
    joint_names: NameIndex,
    limb_names: NameIndex,
    arm_names: NameIndex,
}

/// A validated joint.
#[derive(Debug, Clone)]
pub struct Joint {
    /// Name.
    pub name: String,
    /// Parent joint.
    pub parent: Option<JointId>,
    /// Origin in the parent frame at rest, metres.
    pub offset: Vector3<f64>,
    /// DOFs in application order.
    pub dofs: Vec<Dof>,
    /// This joint's first DOF in a pose vector; the others follow it.
    pub first_dof: DofId,
}

impl Joint {
    /// The pose-vector index of this joint's `k`-th DOF.
    pub fn dof(&self, k: usize) -> DofId {
        DofId(self.first_dof.0 + k)
    }

    /// This joint's DOFs in a pose vector, in order: `&pose[joint.pose_span()]`.
    pub fn pose_span(&self) -> std::ops::Range<usize> {
        self.first_dof.0..self.first_dof.0 + self.dofs.len()
    }
}

/// A validated DOF: unit axis, limits in degrees.
#[derive(Debug, Clone)]
pub struct Dof {
    /// Name within the joint.
    pub name: String,
    /// Unit rotation axis in the joint frame.
    pub axis: Unit<Vector3<f64>>,
    /// Lower limit, degrees.
    pub min_deg: f64,
    /// Upper limit, degrees.
    pub max_deg: f64,
}

/// A validated limb: a capsule with mass properties.
#[derive(Debug, Clone)]
pub struct Limb {
    /// Name.
    pub name: String,
    /// Carrying joint.
    pub joint: JointId,
    /// Segment start, carrying joint frame.
    pub start: Point3<f64>,
    /// Segment end, carrying joint frame.
    pub end: Point3<f64>,
    /// Capsule radius, metres.
    pub radius: f64,
    /// Mass, kg.
    pub mass: f64,
    /// Centre of mass, carrying joint frame.
    pub com: Point3<f64>,
    /// Inertia tensor about the centre of mass, carrying joint frame, kg·m².
    pub inertia: Matrix3<f64>,
}

/// The arm model's DOFs (`Arm::dofs`): the shoulder's three, then the
/// elbow's flexion; an arm whose shoulder has fewer has fewer.
pub const ARM_DOFS: usize = 4;

/// Where the elbow's flexion stands among the [`ARM_DOFS`] (after the
/// shoulder's three), in `Arm::dofs` and in the closed forms' postures
/// (`ik::ArmAngles`).
pub const FLEXION: usize = 3;

/// A validated arm (docs/contract.md §2): the mobility model's chain.
#[derive(Debug, Clone)]
pub struct Arm {
    /// Name.
    pub name: String,
    /// Shoulder joint.
    pub shoulder: JointId,
    /// Elbow joint.
    pub elbow: JointId,
    /// Wrist joint.
    pub wrist: Option<JointId>,
    /// Upper-arm limb.
    pub upper: LimbId,
    /// Forearm limb.
    pub lower: LimbId,
    /// Hand limb.
    pub hand: Option<LimbId>,
    /// The model's DOFs in a pose vector: the shoulder's DOFs, then the
    /// elbow's first DOF (flexion). Every other arm DOF is frozen.
    pub dofs: Vec<DofId>,
    /// Every joint from the shoulder down (the shoulder's subtree), parents first.
    pub joints: Vec<JointId>,
    /// Every limb carried by those joints: the limbs that move with the arm.
    pub limbs: Vec<LimbId>,
    /// The limb whose distal end is the hand point (hand, else forearm).
    pub hand_point_limb: LimbId,
}

impl Skeleton {
    /// Validates a JSON skeleton (every rule of docs/contract.md §2) against
    /// `limits`: its sizes, then the joint tree, the limbs, the arms, and
    /// finally the self-collision pairs. Each step reports every broken rule
    /// it finds; a step runs only when the ones before it passed.
    ///
    /// # Errors
    /// [`Error::Invalid`] listing each broken rule with its JSON path, relative
    /// to the skeleton object (callers prefix it).
    pub fn from_spec(spec: SkeletonSpec, limits: &Limits) -> Result<Self, Error> {
        check_sizes(&spec, limits)?;
        let tree = joints::build(&spec.joints, limits)?;
        let limbs = limbs::build(&spec.limbs, &tree.names, limits)?;
        let arms = arms::build(&spec.arms, &tree, &limbs, limits)?;
        let self_pairs = pairs::self_collision_pairs(&tree.joints, &limbs.limbs, &arms.arms);
        Ok(Skeleton {
            name: spec.name.clone(),
            joints: tree.joints,
            limbs: limbs.limbs,
            arms: arms.arms,
            fk_order: tree.fk_order,
            dof_count: tree.dof_count,
            self_pairs,
            spec,
            joint_names: tree.names,
            limb_names: limbs.names,
            arm_names: arms.names,
        })
    }

    /// The joint named `name`.
    pub fn joint_index(&self, name: &str) -> Option<JointId> {
        self.joint_names.get(name).map(JointId)
    }

    /// The root joint (validation admits exactly one): the first in
    /// `fk_order`, as every parent comes before its children.
    pub fn root(&self) -> JointId {
        self.fk_order[0]
    }

    /// Every joint, in declared order.
    pub fn joint_ids(&self) -> impl Iterator<Item = JointId> {
        (0..self.joints.len()).map(JointId)
    }

    /// Index of the arm named `name`.
    pub fn arm_index(&self, name: &str) -> Option<ArmId> {
        self.arm_names.get(name).map(ArmId)
    }

    /// The limb named `name`.
    pub fn limb_index(&self, name: &str) -> Option<LimbId> {
        self.limb_names.get(name).map(LimbId)
    }

    /// The joint names, for lookups that report unknown names.
    pub fn joint_names(&self) -> &NameIndex {
        &self.joint_names
    }

    /// The arm names, for lookups that report unknown names.
    pub fn arm_names(&self) -> &NameIndex {
        &self.arm_names
    }

    /// Every limb, in declared order.
    pub fn limb_ids(&self) -> impl Iterator<Item = LimbId> {
        (0..self.limbs.len()).map(LimbId)
    }

    /// The limb names, for lookups that report unknown names.
    pub fn limb_names(&self) -> &NameIndex {
        &self.limb_names
    }

    /// `(joint, dof)` of a pose-vector index: the joint and the DOF's
    /// number among the joint's own.
    pub fn dof_owner(&self, dof: DofId) -> (JointId, usize) {
        for (j, joint) in self.joints.iter().enumerate() {
            if joint.pose_span().contains(&dof.0) {
                return (JointId(j), dof.0 - joint.first_dof.0);
            }
        }
        // A pose index is always below dof_count, which the loop covers.
        unreachable!("dof index {dof:?} out of range")
    }

    /// Whether joint `a` lies on the path from joint `j` up to the root (inclusive of `j`).
    pub fn is_ancestor_or_self(&self, a: JointId, j: JointId) -> bool {
        joints::is_descendant(&self.joints, j, a) || a == j
    }

    /// The arm a limb belongs to, if any.
    pub fn arm_of_limb(&self, limb: LimbId) -> Option<ArmId> {
        self.arms.iter().position(|a| a.limbs.contains(&limb)).map(ArmId)
    }
}

/// Step 0: the skeleton's name and its sizes, checked before any
/// per-element work so an oversized skeleton costs nothing more.
fn check_sizes(spec: &SkeletonSpec, limits: &Limits) -> Result<(), Error> {
    let mut e = Errors::default();
    validate_name(&mut e, "name", &spec.name, limits);
    if spec.joints.is_empty() {
        e.push("joints", "a skeleton needs at least one joint");
    }
    let counts = [
        ("joints", spec.joints.len(), limits.max_joints),
        ("limbs", spec.limbs.len(), limits.max_limbs),
        ("arms", spec.arms.len(), limits.max_arms),
    ];
    for (what, n, max) in counts {
        if n > max {
            e.push(what, format!("{n} {what}; the limit is {max}"));
        }
    }
    e.finish()
}

/// A name is 1 to `max_name_len` bytes without control characters.
fn validate_name(e: &mut Errors, path: &str, name: &str, limits: &Limits) {
    if name.is_empty() {
        e.push(path, "must not be empty");
    } else if name.len() > limits.max_name_len {
        e.push(path, format!("longer than {} bytes", limits.max_name_len));
    } else if name.chars().any(|c| c.is_control()) {
        e.push(path, "must not contain control characters");
    }
}

/// A vector of finite coordinates within the coordinate limit, metres.
fn vec3(e: &mut Errors, path: &str, v: [f64; 3], limits: &Limits) -> Vector3<f64> {
    for (k, x) in v.iter().enumerate() {
        if !x.is_finite() {
            e.push(format!("{path}[{k}]"), format!("must be a finite number, got {x}"));
        } else if x.abs() > limits.max_abs_coordinate {
            e.push(format!("{path}[{k}]"), format!("|{x}| exceeds {} (metres)", limits.max_abs_coordinate));
        }
    }
    Vector3::from(v)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn builtin_skeletons_parse_and_validate() {
        for name in BUILTIN_NAMES {
            let s = builtin(name).unwrap();
            assert_eq!(s.name, *name);
        }
        let s = builtin("adult-50th").unwrap();
        assert_eq!(s.joints.len(), 15, "the paper's figure has 15 joints");
        assert_eq!(s.limbs.len(), 19, "the paper's figure has 19 limbs");
        assert_eq!(s.arms.len(), 2);
        for arm in &s.arms {
            assert_eq!(arm.dofs.len(), ARM_DOFS, "shoulder 3 DOFs + elbow flexion");
        }
        assert_eq!(s.arm_index("left"), Some(ArmId(1)));
        assert_eq!(s.limb_index("r_hand").map(|l| s.limbs[l].name.as_str()), Some("r_hand"));
        assert_eq!(s.joint_names().unknown("r_sholder"), "unknown joint 'r_sholder'; did you mean 'r_shoulder'?");
    }

    fn tiny() -> SkeletonSpec {
        serde_json::from_str(
            r#"{"name":"t","joints":[
                {"name":"root","parent":null,"offset":[0,0,0]},
                {"name":"a","parent":"root","offset":[0,1,0],"dofs":[{"name":"x","axis":[2,0,0],"min":-10,"max":10}]}
            ],"limbs":[{"name":"l","joint":"a","start":[0,0,0],"end":[0,-1,0],"radius":0.1,"mass":1,"com":0.5}]}"#,
        )
        .unwrap()
    }

    #[test]
    fn axes_are_normalised() {
        let s = Skeleton::from_spec(tiny(), &Limits::default()).unwrap();
        assert_eq!(s.joints[1].dofs[0].axis.into_inner(), Vector3::x());
    }

    fn reasons(spec: SkeletonSpec) -> Vec<String> {
        match Skeleton::from_spec(spec, &Limits::default()) {
            Err(Error::Invalid(v)) => v.into_iter().map(|f| format!("{} {}", f.path, f.reason)).collect(),
            Ok(_) => panic!("expected a validation error"),
        }
    }

    #[test]
    fn sizes_are_checked_first() {
        let limits = Limits { max_limbs: 0, max_arms: 0, ..Limits::default() };
        let mut s = tiny();
        s.name = String::new();
        s.arms.push(ArmSpec {
            name: "x".into(),
            shoulder: "a".into(),
            elbow: "a".into(),
            wrist: None,
            upper: "l".into(),
            lower: "l".into(),
            hand: None,
        });
        let Err(Error::Invalid(v)) = Skeleton::from_spec(s, &limits) else { panic!("over the limits") };
        let r: Vec<String> = v.iter().map(ToString::to_string).collect();
        assert_eq!(r, ["name: must not be empty", "limbs: 1 limbs; the limit is 0", "arms: 1 arms; the limit is 0"]);
        let mut s = tiny();
        s.joints.clear();
        assert_eq!(reasons(s), ["joints a skeleton needs at least one joint"]);
    }

    #[test]
    fn each_rule_has_a_precise_error() {
        let mut s = tiny();
        s.joints[1].dofs[0].axis = [0.0, 0.0, 0.0];
        assert!(reasons(s)[0].starts_with("joints[1].dofs[0].axis"));

        let mut s = tiny();
        s.joints[1].dofs[0].min = 20.0;
        assert!(reasons(s)[0].contains("must be below max"));

        let mut s = tiny();
        s.joints[1].parent = Some("nope".into());
        assert!(reasons(s).iter().any(|r| r.contains("unknown joint 'nope'")));

        let mut s = tiny();
        s.joints.push(s.joints[1].clone());
        assert!(reasons(s).iter().any(|r| r.contains("duplicate joint name")));

        let mut s = tiny();
        s.limbs[0].mass = -1.0;
        assert!(reasons(s)[0].starts_with("limbs[0].mass"));

        let mut s = tiny();
        s.limbs[0].radius = f64::NAN;
        assert!(reasons(s)[0].contains("finite"));

        let mut s = tiny();
        s.limbs[0].joint = "ghost".into();
        assert!(reasons(s)[0].contains("unknown joint 'ghost'"));

        let mut s = tiny();
        let d = s.joints[1].dofs[0].clone();
        s.joints[1].dofs = vec![
            d.clone(),
            DofSpec { name: "y".into(), ..d.clone() },
            DofSpec { name: "z".into(), ..d.clone() },
            DofSpec { name: "w".into(), ..d },
        ];
        assert!(reasons(s)[0].contains("a joint has 0 to 3"));
    }

    #[test]
    fn cycles_and_multiple_roots_are_rejected() {
        let mut s = tiny();
        s.joints[0].parent = Some("a".into());
        let r = reasons(s);
        assert!(r[0].contains("cycle"), "{r:?}");

        let mut s = tiny();
        s.joints.push(JointSpec {
            name: "b".into(),
            parent: Some("c".into()),
            offset: [0.0; 3],
            dofs: vec![],
            note: None,
        });
        s.joints.push(JointSpec {
            name: "c".into(),
            parent: Some("b".into()),
            offset: [0.0; 3],
            dofs: vec![],
            note: None,
        });
        let r = reasons(s);
        assert!(r[0].contains("cycle"), "{r:?}");

        let mut s = tiny();
        s.joints[1].parent = None;
        assert!(reasons(s)[0].contains("exactly one root"));
    }
}
