//! Step 2 of [`Skeleton::from_spec`](super::Skeleton::from_spec): the limbs.
//! Each is a capsule carried by a known joint, with a mass, a centre of mass
//! and an inertia tensor about it (docs/contract.md §2).

use super::spec::{InertiaSpec, LimbSpec};
use super::{validate_name, vec3, JointId, Limb, MAX_LIMB_MASS_KG, MAX_LIMB_RADIUS_M};
use crate::core::error::{Error, Errors, NameIndex};
use crate::core::limits::Limits;
use nalgebra::{Matrix3, Point3};

/// Entries of an explicit tensor are compared relative to its largest one;
/// this floor keeps the comparison meaningful for an all-zero tensor.
const INERTIA_SCALE_FLOOR: f64 = 1e-12;

/// Relative tolerance of the symmetry and positive semi-definiteness checks
/// of an explicit tensor: room for the rounding of decimal input, far below
/// any physical asymmetry.
const INERTIA_RELATIVE_TOLERANCE: f64 = 1e-9;

/// The validated limbs and their names.
#[derive(Debug)]
pub(super) struct Limbs {
    /// Limbs, in declared order.
    pub limbs: Vec<Limb>,
    /// Their names.
    pub names: NameIndex,
}

/// Validates the limbs against the joint names: unique names, a known
/// carrying joint, a finite segment, radius in (0, 1] m, mass in
/// (0, 1000] kg, centre of mass a fraction in [0, 1], a valid inertia.
///
/// # Errors
/// Every broken rule, with paths relative to the skeleton (`limbs[3].mass`).
pub(super) fn build(specs: &[LimbSpec], joint_names: &NameIndex, limits: &Limits) -> Result<Limbs, Error> {
    let mut e = Errors::default();
    let mut names = NameIndex::new("limb");
    let mut limbs = Vec::with_capacity(specs.len());
    for (i, l) in specs.iter().enumerate() {
        let p = |f: &str| format!("limbs[{i}].{f}");
        validate_name(&mut e, &p("name"), &l.name, limits);
        names.register(&mut e, p("name"), &l.name);
        let joint = joint_names.resolve(&mut e, p("joint"), &l.joint).map(JointId);
        let start = Point3::from(vec3(&mut e, &p("start"), l.start, limits));
        let end = Point3::from(vec3(&mut e, &p("end"), l.end, limits));
        if e.finite(|| p("radius"), l.radius) && !(l.radius > 0.0 && l.radius <= MAX_LIMB_RADIUS_M) {
            e.push(p("radius"), format!("radius must be in (0, {MAX_LIMB_RADIUS_M}] metres, got {}", l.radius));
        }
        if e.finite(|| p("mass"), l.mass) && !(l.mass > 0.0 && l.mass <= MAX_LIMB_MASS_KG) {
            e.push(p("mass"), format!("mass must be in (0, {MAX_LIMB_MASS_KG}] kg, got {}", l.mass));
        }
        if e.finite(|| p("com"), l.com) && !(0.0..=1.0).contains(&l.com) {
            e.push(p("com"), format!("com is a fraction from start to end and must be in [0, 1], got {}", l.com));
        }
        let com = start + (end - start) * l.com;
        let inertia = inertia_tensor(&mut e, &p("inertia"), &l.inertia, start, end, l.radius, l.mass);
        if let Some(joint) = joint {
            limbs.push(Limb { name: l.name.clone(), joint, start, end, radius: l.radius, mass: l.mass, com, inertia });
        }
    }
    e.finish_with(Limbs { limbs, names })
}

/// Inertia about the centre of mass in the joint frame (docs/contract.md §2).
pub(super) fn inertia_tensor(
    e: &mut Errors,
    path: &str,
    spec: &InertiaSpec,
    start: Point3<f64>,
    end: Point3<f64>,
    radius: f64,
    mass: f64,
) -> Matrix3<f64> {
    let seg = end - start;
    let len = seg.norm();
    let uut = if len > 0.0 {
        let u = seg / len;
        u * u.transpose()
    } else {
        Matrix3::zeros()
    };
    let perp = Matrix3::identity() - uut;
    match spec {
        InertiaSpec::Model(m) => match m.as_str() {
            // Thin uniform rod: m L^2 / 12 about axes through the com
            // perpendicular to the segment, nothing about the segment.
            "rod" => perp * (mass * len * len / 12.0),
            // Solid cylinder of the capsule's radius.
            "cylinder" => {
                perp * (mass * (3.0 * radius * radius + len * len) / 12.0) + uut * (mass * radius * radius / 2.0)
            }
            "point" => Matrix3::zeros(),
            other => {
                let models = ["rod", "cylinder", "point"];
                e.push(
                    path,
                    format!(
                        "unknown inertia model '{other}'; use \"rod\", \"cylinder\", \"point\" or a 3x3 tensor{}",
                        crate::core::error::did_you_mean(other, models)
                    ),
                );
                Matrix3::zeros()
            }
        },
        InertiaSpec::Tensor(t) => {
            let m = Matrix3::from_fn(|r, c| t[r][c]);
            if m.iter().any(|x| !x.is_finite()) {
                e.push(path, "tensor entries must be finite numbers");
                return Matrix3::zeros();
            }
            let scale = m.abs().max().max(INERTIA_SCALE_FLOOR);
            if (m - m.transpose()).abs().max() > INERTIA_RELATIVE_TOLERANCE * scale {
                e.push(path, "the inertia tensor must be symmetric");
            } else if m.symmetric_eigenvalues().min() < -INERTIA_RELATIVE_TOLERANCE * scale {
                e.push(path, "the inertia tensor must be positive semi-definite");
            }
            m
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector3;

    fn joints() -> NameIndex {
        let mut n = NameIndex::new("joint");
        for j in ["root", "r_elbow"] {
            n.insert(j).unwrap();
        }
        n
    }

    fn limb() -> LimbSpec {
        LimbSpec {
            name: "r_forearm".into(),
            joint: "r_elbow".into(),
            start: [0.0; 3],
            end: [0.0, -0.25, 0.0],
            radius: 0.04,
            mass: 1.2,
            com: 0.43,
            inertia: InertiaSpec::rod(),
            note: None,
        }
    }

    fn errors(specs: &[LimbSpec]) -> Vec<String> {
        match build(specs, &joints(), &Limits::default()) {
            Err(e) => e.field_errors().iter().map(ToString::to_string).collect(),
            Ok(_) => panic!("expected a validation error"),
        }
    }

    #[test]
    fn a_limb_is_carried_by_its_joint_with_its_centre_of_mass() {
        let l = build(&[limb()], &joints(), &Limits::default()).unwrap();
        assert_eq!(l.limbs[0].joint, JointId(1));
        assert!((l.limbs[0].com.y + 0.25 * 0.43).abs() < 1e-15);
        assert_eq!(l.names.get("r_forearm"), Some(0));
    }

    #[test]
    fn each_bound_has_its_message() {
        let mut l = limb();
        l.joint = "r_elbw".into();
        l.radius = 2.0;
        l.mass = 1500.0;
        l.com = 1.5;
        l.inertia = InertiaSpec::Model("cylindre".into());
        assert_eq!(
            errors(&[l]),
            [
                "limbs[0].joint: unknown joint 'r_elbw'; did you mean 'r_elbow'?",
                "limbs[0].radius: radius must be in (0, 1] metres, got 2",
                "limbs[0].mass: mass must be in (0, 1000] kg, got 1500",
                "limbs[0].com: com is a fraction from start to end and must be in [0, 1], got 1.5",
                "limbs[0].inertia: unknown inertia model 'cylindre'; use \"rod\", \"cylinder\", \"point\" or a \
                 3x3 tensor; did you mean 'cylinder'?",
            ]
        );
        assert_eq!(errors(&[limb(), limb()]), ["limbs[1].name: duplicate limb name 'r_forearm'"]);
    }

    #[test]
    fn explicit_tensors_must_be_symmetric_and_positive() {
        let mut l = limb();
        l.inertia = InertiaSpec::Tensor([[1.0, 0.5, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]);
        assert_eq!(errors(&[l.clone()]), ["limbs[0].inertia: the inertia tensor must be symmetric"]);
        l.inertia = InertiaSpec::Tensor([[-1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]);
        assert_eq!(errors(&[l]), ["limbs[0].inertia: the inertia tensor must be positive semi-definite"]);
    }

    #[test]
    fn rod_and_cylinder_inertia_closed_forms() {
        let mut e = Errors::default();
        let (a, b) = (Point3::origin(), Point3::new(0.0, -2.0, 0.0));
        let rod = inertia_tensor(&mut e, "", &InertiaSpec::Model("rod".into()), a, b, 0.1, 3.0);
        // m L^2 / 12 = 3 * 4 / 12 = 1 about x and z, 0 about y.
        assert!((rod - Matrix3::from_diagonal(&Vector3::new(1.0, 0.0, 1.0))).abs().max() < 1e-15);
        let cyl = inertia_tensor(&mut e, "", &InertiaSpec::Model("cylinder".into()), a, b, 0.1, 3.0);
        let perp = 3.0 * (3.0 * 0.01 + 4.0) / 12.0;
        let axial = 3.0 * 0.01 / 2.0;
        assert!((cyl - Matrix3::from_diagonal(&Vector3::new(perp, axial, perp))).abs().max() < 1e-15);
        assert!(e.0.is_empty());
    }
}
