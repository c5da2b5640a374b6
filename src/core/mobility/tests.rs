//! Tests of the mobility (see the parent module): W against the paper's
//! joint-coordinate form, finite differences and closed forms.

use super::*;
use crate::core::kinematics::forward;
use crate::core::limits::Limits;
use crate::core::skeleton::{builtin, Skeleton, SkeletonSpec, FLEXION};

use crate::core::testing::Rng;

fn random_pose(sk: &Skeleton, rng: &mut Rng) -> Vec<f64> {
    let mut q = vec![0.0; sk.dof_count];
    for j in &sk.joints {
        for (k, d) in j.dofs.iter().enumerate() {
            q[j.dof(k)] = d.min_deg + (d.max_deg - d.min_deg) * rng.next();
        }
    }
    q
}

#[test]
fn the_search_s_preference_is_the_mobility_s_eigen_structure_exactly() {
    let sk = builtin("adult-50th").unwrap();
    let mut rng = Rng(0x51ED_2701);
    for _ in 0..100 {
        let q = random_pose(&sk, &mut rng);
        let f = forward(&sk, &q);
        for arm in &sk.arms {
            for point in [TaskPoint::Hand, TaskPoint::Elbow] {
                let (m, p) = (mobility(&sk, arm, &f, point), preference(&sk, arm, &f, point));
                assert_eq!((m.eigenvalues, m.eigenvectors, m.ellipsoid), (p.eigenvalues, p.eigenvectors, p.ellipsoid));
                assert_eq!(m.point, p.point);
                let to = Vector3::new(0.3, -0.2, 0.5);
                assert_eq!(divergence(&m, &to), divergence_of(p.ellipsoid, &p.eigenvectors, &to));
            }
        }
    }
}

#[test]
fn jacobian_matches_central_finite_differences_at_random_poses() {
    let sk = builtin("adult-50th").unwrap();
    let mut rng = Rng(0x9E37_79B9_7F4A_7C15);
    let h = 1e-6_f64; // radians
    for _ in 0..150 {
        let q = random_pose(&sk, &mut rng);
        for arm in &sk.arms {
            for point in [TaskPoint::Hand, TaskPoint::Elbow] {
                let j = jacobian(&sk, arm, &forward(&sk, &q), point);
                for (c, &d) in arm.dofs.iter().enumerate() {
                    let mut qp = q.clone();
                    let mut qm = q.clone();
                    qp[d] += h.to_degrees();
                    qm[d] -= h.to_degrees();
                    let pp = task_point(&sk, arm, &forward(&sk, &qp), point).0;
                    let pm = task_point(&sk, arm, &forward(&sk, &qm), point).0;
                    let fd = (pp - pm) / (2.0 * h);
                    let err = (fd - j.column(c)).norm();
                    assert!(err < 1e-7, "arm {} {:?} dof {c}: analytic {:?} fd {:?}", arm.name, point, j.column(c), fd);
                }
            }
        }
    }
}

/// A planar two-link arm in the X–Y plane: shoulder and elbow about +Z,
/// point masses at the link centres of mass plus rod inertia.
fn two_link(l1: f64, l2: f64, m1: f64, m2: f64, c1: f64, c2: f64, model: &str) -> Skeleton {
    let json = format!(
        r#"{{"name":"planar","joints":[
          {{"name":"base","parent":null,"offset":[0,0,0]}},
          {{"name":"s","parent":"base","offset":[0,0,0],"dofs":[{{"name":"q1","axis":[0,0,1],"min":-180,"max":180}}]}},
          {{"name":"e","parent":"s","offset":[{l1},0,0],"dofs":[{{"name":"q2","axis":[0,0,1],"min":-180,"max":180}}]}}],
         "limbs":[
          {{"name":"u","joint":"s","start":[0,0,0],"end":[{l1},0,0],"radius":0.01,"mass":{m1},"com":{c1},"inertia":"{model}"}},
          {{"name":"f","joint":"e","start":[0,0,0],"end":[{l2},0,0],"radius":0.01,"mass":{m2},"com":{c2},"inertia":"{model}"}}],
         "arms":[{{"name":"a","shoulder":"s","elbow":"e","upper":"u","lower":"f"}}]}}"#
    );
    let spec: SkeletonSpec = serde_json::from_str(&json).unwrap();
    Skeleton::from_spec(spec, &Limits::default()).unwrap()
}

#[test]
fn planar_two_link_inertia_matches_closed_form() {
    // Textbook two-link manipulator (e.g. Spong, Robot Modeling and Control):
    //   I11 = m1 lc1² + I1 + m2 (l1² + lc2² + 2 l1 lc2 cos q2) + I2
    //   I12 = m2 (lc2² + l1 lc2 cos q2) + I2
    //   I22 = m2 lc2² + I2,  with Ik = mk lk² / 12 for rods.
    let (l1, l2, m1, m2, c1, c2) = (0.365, 0.475, 2.1, 1.65, 0.436, 0.43);
    for model in ["rod", "point"] {
        let sk = two_link(l1, l2, m1, m2, c1, c2, model);
        for q2 in [-120.0_f64, -30.0, 0.0, 45.0, 90.0, 150.0] {
            let q = vec![17.0, q2];
            let f = forward(&sk, &q);
            let i = inertia(&sk, &sk.arms[0], &f);
            let (lc1, lc2) = (c1 * l1, c2 * l2);
            let (i1, i2) = if model == "rod" { (m1 * l1 * l1 / 12.0, m2 * l2 * l2 / 12.0) } else { (0.0, 0.0) };
            let c = q2.to_radians().cos();
            let i11 = m1 * lc1 * lc1 + i1 + m2 * (l1 * l1 + lc2 * lc2 + 2.0 * l1 * lc2 * c) + i2;
            let i12 = m2 * (lc2 * lc2 + l1 * lc2 * c) + i2;
            let i22 = m2 * lc2 * lc2 + i2;
            let expect = DMatrix::from_row_slice(2, 2, &[i11, i12, i12, i22]);
            assert!((&i - &expect).abs().max() < 1e-12, "{model} q2={q2}: {i} vs {expect}");
        }
    }
}

#[test]
fn eigenpairs_satisfy_w_v_equals_lambda_v() {
    let sk = builtin("adult-50th").unwrap();
    let mut rng = Rng(42);
    for _ in 0..100 {
        let q = random_pose(&sk, &mut rng);
        let f = forward(&sk, &q);
        for arm in &sk.arms {
            let m = mobility(&sk, arm, &f, TaskPoint::Hand);
            assert!(m.eigenvalues[0] <= m.eigenvalues[1] && m.eigenvalues[1] <= m.eigenvalues[2]);
            for k in 0..3 {
                let v = m.eigenvectors[k];
                let r = (m.w * v - v * m.eigenvalues[k]).norm();
                assert!(r < 1e-9 * (1.0 + m.eigenvalues[2]), "residual {r}");
                assert!((v.norm() - 1.0).abs() < 1e-12);
                let big = (0..3).max_by(|&a, &b| v[a].abs().total_cmp(&v[b].abs())).unwrap();
                assert!(v[big] > 0.0, "sign convention");
            }
            assert!(m.w.iter().all(|x| x.is_finite()));
        }
    }
}

#[test]
fn stretched_rod_arm_is_singular_but_never_nan() {
    // Arm straight down, all angles 0: the humeral twist moves no mass
    // in the rod model, so I has a zero eigenvalue.
    let sk = builtin("adult-50th").unwrap();
    let q = vec![0.0; sk.dof_count];
    let f = forward(&sk, &q);
    let arm = &sk.arms[0];
    let i = inertia(&sk, arm, &f);
    let eig = SymmetricEigen::new(i.clone());
    let max = eig.eigenvalues.max();
    assert!(eig.eigenvalues.min() < 1e-12 * max, "I should be singular: {}", eig.eigenvalues);
    for point in [TaskPoint::Hand, TaskPoint::Elbow] {
        let m = mobility(&sk, arm, &f, point);
        assert!(m.w.iter().all(|x| x.is_finite()));
        assert!(m.eigenvalues.iter().all(|x| x.is_finite()));
        // The pseudo-inverse satisfies I Y I = I.
        let i4 = Matrix4::from_fn(|r, c| if r < 4 && c < 4 { i[(r, c)] } else { 0.0 });
        let y = pinv_symmetric(&i4);
        assert!((i4 * y * i4 - i4).abs().max() < 1e-9 * max);
    }
}

#[test]
fn the_cholesky_inverse_is_the_pseudo_inverse_where_it_answers_and_declines_the_singular() {
    let sk = builtin("adult-50th").unwrap();
    let mut rng = Rng(0xC401_E5C1);
    let mut answered = 0;
    for _ in 0..200 {
        let q = random_pose(&sk, &mut rng);
        let f = forward(&sk, &q);
        for arm in &sk.arms {
            for i4 in [inertia4(&sk, arm, &f), inertia_in(&sk, arm, &f, &regular_columns(&sk, arm, &f))] {
                let Some(inv) = inverse_spd(&i4) else { continue };
                answered += 1;
                let pinv = pinv_symmetric(&i4);
                assert!((inv - pinv).abs().max() <= 1e-9 * pinv.abs().max(), "{inv} vs {pinv}");
                assert!((i4 * inv - Matrix4::identity()).abs().max() < 1e-9);
            }
        }
    }
    assert!(answered > 600, "the inverse answered only {answered} of 800");
    // Rank-deficient: the padding of a three-DOF arm, and a rank-one matrix.
    let mut padded = Matrix4::identity();
    padded[(3, 3)] = 0.0;
    assert_eq!(inverse_spd(&padded), None);
    let v = nalgebra::Vector4::new(1.0, 2.0, 3.0, 4.0);
    assert_eq!(inverse_spd(&(v * v.transpose())), None);
    // Definite, but past the cutoff: the pseudo-inverse would drop λ = 1e-12.
    let tiny = Matrix4::from_diagonal(&nalgebra::Vector4::new(1.0, 1.0, 1.0, 1e-12));
    assert_eq!(inverse_spd(&tiny), None);
}

/// W the way the paper writes it, in joint coordinates: J I⁺ Jᵀ.
fn chart_w(sk: &Skeleton, arm: &Arm, f: &Frames, point: TaskPoint) -> Matrix3<f64> {
    let j = jacobian(sk, arm, f, point);
    let i = inertia(sk, arm, f);
    let n = arm.dofs.len();
    let mut j4 = Matrix3x4::zeros();
    let mut i4 = Matrix4::zeros();
    for r in 0..n {
        j4.set_column(r, &j.column(r));
        for c in 0..n {
            i4[(r, c)] = i[(r, c)];
        }
    }
    j4 * pinv_symmetric(&i4) * j4.transpose()
}

#[test]
fn regular_coordinates_give_the_joint_coordinates_w_at_regular_poses() {
    let sk = builtin("adult-50th").unwrap();
    let mut rng = Rng(7);
    let mut checked = 0;
    for _ in 0..200 {
        let q = random_pose(&sk, &mut rng);
        for arm in &sk.arms {
            // Away from the chart's singularity (abduction ±90°).
            if (q[arm.dofs[1]].abs() - 90.0).abs() < 5.0 {
                continue;
            }
            let f = forward(&sk, &q);
            for point in [TaskPoint::Hand, TaskPoint::Elbow] {
                let a = mobility_matrix(&sk, arm, &f, point);
                let b = chart_w(&sk, arm, &f, point);
                let scale = b.norm().max(1e-12);
                assert!((a - b).norm() < 1e-9 * scale, "{} {point:?} at {q:?}: {a} vs {b}", arm.name);
                checked += 1;
            }
        }
    }
    assert!(checked > 500, "{checked}");
}

#[test]
fn w_is_continuous_through_the_shoulder_gimbal_pose() {
    // r_shoulder [30, ±90, 20], elbow 60: at abduction exactly ±90° the
    // flexion and rotation axes line up; W must not notice.
    let sk = builtin("adult-50th").unwrap();
    for arm in &sk.arms {
        for base in [90.0, -90.0] {
            let at = |abd: f64| {
                let mut q = vec![0.0; sk.dof_count];
                q[arm.dofs[0]] = 30.0;
                q[arm.dofs[1]] = abd;
                q[arm.dofs[2]] = 20.0;
                q[arm.dofs[FLEXION]] = 60.0;
                mobility(&sk, arm, &forward(&sk, &q), TaskPoint::Hand)
            };
            let (below, on, above) = (at(base - 0.01), at(base), at(base + 0.01));
            for k in 0..3 {
                let l = on.eigenvalues[k];
                assert!(
                    (below.eigenvalues[k] - l).abs() < 1e-3 * l,
                    "{} λ{k}: {} vs {l}",
                    arm.name,
                    below.eigenvalues[k]
                );
                assert!(
                    (above.eigenvalues[k] - l).abs() < 1e-3 * l,
                    "{} λ{k}: {} vs {l}",
                    arm.name,
                    above.eigenvalues[k]
                );
            }
            assert!((below.w - on.w).norm() < 1e-3 * on.w.norm());
            // The chart form really is singular there: it drops a direction.
            let chart = chart_w(
                &sk,
                arm,
                &forward(&sk, &{
                    let mut q = vec![0.0; sk.dof_count];
                    q[arm.dofs[0]] = 30.0;
                    q[arm.dofs[1]] = base;
                    q[arm.dofs[2]] = 20.0;
                    q[arm.dofs[FLEXION]] = 60.0;
                    q
                }),
                TaskPoint::Hand,
            );
            let (chart_l, _) = sorted_eigen(&chart);
            assert!(chart_l[0] < 0.5 * on.eigenvalues[0], "chart λ1 {} vs {}", chart_l[0], on.eigenvalues[0]);
        }
    }
}

fn constructed(vals: [f64; 3]) -> Mobility {
    // W = diag(vals) in the world axes: v1 = x, v2 = y, v3 = z.
    let w = Matrix3::from_diagonal(&Vector3::from(vals));
    let (eigenvalues, eigenvectors) = sorted_eigen(&w);
    Mobility {
        inertia: DMatrix::zeros(1, 1),
        jacobian: OMatrix::<f64, U3, Dyn>::zeros(1),
        w,
        eigenvalues,
        eigenvectors,
        ellipsoid: classify(&eigenvalues),
        point: Point3::origin(),
    }
}

#[test]
fn divergence_on_constructed_cases() {
    let axis = constructed([1.0, 2.0, 3.0]);
    assert_eq!(axis.ellipsoid, Ellipsoid::Axis);
    assert!(divergence(&axis, &Vector3::new(-2.0, 0.0, 0.0)).abs() < 1e-12, "along v1 (either sense): 0°");
    assert!((divergence(&axis, &Vector3::new(1.0, 1.0, 0.0)) - 45.0).abs() < 1e-12);
    assert!((divergence(&axis, &Vector3::new(0.0, 0.0, 5.0)) - 90.0).abs() < 1e-12);

    let plane = constructed([1.0, 1.02, 3.0]);
    assert_eq!(plane.ellipsoid, Ellipsoid::Plane);
    assert!(divergence(&plane, &Vector3::new(0.3, -0.7, 0.0)).abs() < 1e-12, "in the plane: 0°");
    assert!((divergence(&plane, &Vector3::new(0.0, 1.0, 1.0)) - 45.0).abs() < 1e-12);
    assert!((divergence(&plane, &Vector3::new(0.0, 0.0, -1.0)) - 90.0).abs() < 1e-12);

    let sphere = constructed([1.0, 1.03, 1.04]);
    assert_eq!(sphere.ellipsoid, Ellipsoid::Sphere);
    assert_eq!(divergence(&sphere, &Vector3::new(0.2, 0.9, -0.1)), 0.0);

    // Either side of τ = 5%.
    assert_eq!(classify(&[0.96, 0.97, 1.0]), Ellipsoid::Sphere);
    assert_eq!(classify(&[0.94, 0.97, 1.0]), Ellipsoid::Plane);
    assert_eq!(classify(&[0.9, 0.94, 1.0]), Ellipsoid::Plane);
    assert_eq!(classify(&[0.9, 0.96, 1.0]), Ellipsoid::Axis);
}
