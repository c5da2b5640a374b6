//! The mobility model (paper section 3.2, equations 1–8; docs/contract.md §3 step 6).
//!
//! For an arm's model DOFs q (shoulder DOFs plus elbow flexion, in radians):
//! the inertia matrix `I(q) = Σ Aᵢᵀ mᵢ Aᵢ + Bᵢᵀ Dᵢ Bᵢ` (equations 7–8) over the
//! limbs the arm moves, the Jacobian `J = ∂e/∂q` of the task point
//! (equation 3) and the end-point mobility `W = J I⁻¹ Jᵀ` (equations 1–2).
//! Its smallest-eigenvalue direction is the direction the arm is least
//! sensitive to perturbations along: the *preferred axis* of the
//! sensitivity model of Sabes et al. (paper section 2).
//!
//! W is a property of the posture, not of the angles that name it. The
//! shoulder's three Euler-type DOFs are singular where two of their axes
//! line up (abduction ±90° for the built-in figure): there the chart loses
//! a direction and J I⁺ Jᵀ in joint coordinates would jump. So W is
//! computed in coordinates regular everywhere — the shoulder's world angular
//! velocity ω (three components) plus the elbow's flexion rate. Wherever the
//! chart is regular, q̇ ↦ (ω, θ̇) is invertible (ω = B(q)·q̇ₛ) and
//! W = J I⁻¹ Jᵀ is the same in both (J = J_ω T, I = Tᵀ I_ω T); at the
//! singular pose only the regular form is right. `inertia` and `jacobian`
//! are still reported in joint coordinates, the ones the contract names.

use crate::core::kinematics::Frames;
use crate::core::skeleton::{Arm, Skeleton};
use nalgebra::{DMatrix, Dyn, Matrix3, Matrix3x4, Matrix4, OMatrix, Point3, SymmetricEigen, Vector3, U3};

/// Ellipsoid-shape tolerance τ (docs/contract.md §3 step 6): two eigenvalues
/// closer than τ·λ₃ count as equal. 5% is well above numerical noise and
/// below the differences that change the predicted posture visibly.
pub const TAU: f64 = 0.05;

/// Singular values of I below this fraction of the largest count as zero in
/// the pseudo-inverse: a stretched arm's twist moves no mass in the rod
/// model, making I singular (docs/contract.md §3 step 6).
pub const PINV_RELATIVE_CUTOFF: f64 = 1e-9;

/// Which point of the arm the mobility is computed for (paper section 3.1).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum TaskPoint {
    /// The distal end of the hand limb (of the forearm where there is no hand).
    Hand,
    /// The elbow joint's origin.
    Elbow,
}

/// Shape of the mobility ellipsoid and what it prefers.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Ellipsoid {
    /// All eigenvalues within τ: every direction is as stable (divergence 0).
    Sphere,
    /// The two smallest within τ: the plane of v₁, v₂ is preferred.
    Plane,
    /// A distinct smallest eigenvalue: its eigenvector v₁ is preferred.
    Axis,
}

/// The mobility of an arm at a pose for one task point.
#[derive(Debug, Clone)]
pub struct Mobility {
    /// Arm inertia matrix in actuator coordinates, n×n, kg·m²/rad².
    pub inertia: DMatrix<f64>,
    /// Task-point Jacobian, 3×n, m/rad.
    pub jacobian: OMatrix<f64, U3, Dyn>,
    /// End-point mobility matrix W, 3×3, 1/kg.
    pub w: Matrix3<f64>,
    /// Eigenvalues of W, ascending.
    pub eigenvalues: [f64; 3],
    /// Unit eigenvectors, `eigenvectors[i]` for `eigenvalues[i]`, each with
    /// its largest-magnitude component positive.
    pub eigenvectors: [Vector3<f64>; 3],
    /// Ellipsoid classification with τ.
    pub ellipsoid: Ellipsoid,
    /// The task point, world frame.
    pub point: Point3<f64>,
}

/// World position of an arm's task point.
pub fn task_point(sk: &Skeleton, arm: &Arm, frames: &Frames, point: TaskPoint) -> (Point3<f64>, usize) {
    match point {
        TaskPoint::Elbow => (frames.origin(arm.elbow), arm.elbow),
        TaskPoint::Hand => {
            let l = &sk.limbs[arm.hand_point_limb];
            (frames.point(l.joint, &l.end), l.joint)
        }
    }
}

/// The Jacobian (3×n, per radian) of a task point over the arm's model DOFs.
pub fn jacobian(sk: &Skeleton, arm: &Arm, frames: &Frames, point: TaskPoint) -> OMatrix<f64, U3, Dyn> {
    let (p, carrier) = task_point(sk, arm, frames, point);
    let j4 = jacobian_in(sk, &joint_columns(sk, arm, frames), carrier, &p);
    OMatrix::<f64, U3, Dyn>::from_fn(arm.dofs.len(), |r, c| j4[(r, c)])
}

/// The arm's inertia matrix I(q) (equations 4–8) over its model DOFs, in
/// joint coordinates.
pub fn inertia(sk: &Skeleton, arm: &Arm, frames: &Frames) -> DMatrix<f64> {
    let n = arm.dofs.len();
    let i4 = inertia4(sk, arm, frames);
    DMatrix::from_fn(n, n, |r, c| i4[(r, c)])
}

/// [`inertia`] in fixed 4×4 storage: an arm has at most 3 shoulder DOFs and
/// the elbow's flexion; unused rows and columns stay zero.
fn inertia4(sk: &Skeleton, arm: &Arm, frames: &Frames) -> Matrix4<f64> {
    inertia_in(sk, arm, frames, &joint_columns(sk, arm, frames))
}

/// One generalised coordinate of the arm: turning about `axis` (world, unit)
/// through `origin` moves every limb carried by `carries`.
#[derive(Debug, Clone, Copy)]
struct Column {
    axis: Vector3<f64>,
    origin: Point3<f64>,
    /// The joint whose subtree this coordinate moves.
    carries: usize,
}

/// The arm's model DOFs as coordinates (joint coordinates, the chart).
fn joint_columns(sk: &Skeleton, arm: &Arm, frames: &Frames) -> [Option<Column>; 4] {
    let mut cols = [None; 4];
    for (k, &d) in arm.dofs.iter().enumerate().take(4) {
        let (owner, _) = sk.dof_owner(d);
        cols[k] = Some(Column { axis: frames.dof_axis[d], origin: frames.origin(owner), carries: owner });
    }
    cols
}

/// Coordinates regular at every posture: for a shoulder of three DOFs whose
/// consecutive axes are not parallel (a ball joint in some Euler order), the
/// world angular velocity about x, y and z, then the elbow's flexion; for
/// any other shoulder, the joint coordinates themselves.
fn regular_columns(sk: &Skeleton, arm: &Arm, frames: &Frames) -> [Option<Column>; 4] {
    let mut cols = joint_columns(sk, arm, frames);
    let shoulder = &sk.joints[arm.shoulder];
    let axes: Vec<Vector3<f64>> = shoulder.dofs.iter().map(|d| d.axis.into_inner()).collect();
    let ball = axes.len() == 3
        && axes[0].cross(&axes[1]).norm() > BALL_AXIS_SINE
        && axes[1].cross(&axes[2]).norm() > BALL_AXIS_SINE;
    if ball && arm.dofs.len() == 4 {
        let origin = frames.origin(arm.shoulder);
        for (k, axis) in [Vector3::x(), Vector3::y(), Vector3::z()].into_iter().enumerate() {
            cols[k] = Some(Column { axis, origin, carries: arm.shoulder });
        }
    }
    cols
}

/// Consecutive shoulder axes whose cross product is longer than this (the
/// sine of their angle) make a ball joint: a tenth of a radian and more.
const BALL_AXIS_SINE: f64 = 0.1;

/// I(q) in the given coordinates (equations 4–8).
///
/// Every limb the arm carries contributes, with the wrist frozen: the hand
/// moves rigidly with the forearm ("hands are seen as extensions of
/// forearms", section 3.2). Summing the forearm and hand separately with the
/// same angular Jacobian equals treating them as one rigid limb.
fn inertia_in(sk: &Skeleton, arm: &Arm, frames: &Frames, cols: &[Option<Column>; 4]) -> Matrix4<f64> {
    let mut i_mat = Matrix4::<f64>::zeros();
    for &l in &arm.limbs {
        let limb = &sk.limbs[l];
        let c = frames.point(limb.joint, &limb.com);
        let mut a = Matrix3x4::<f64>::zeros();
        let mut b = Matrix3x4::<f64>::zeros();
        for (k, col) in cols.iter().enumerate() {
            if let Some(col) = col.filter(|col| sk.is_ancestor_or_self(col.carries, limb.joint)) {
                // Equation 5: A = ∂c/∂q; equation 6: B = the coordinate's world axis.
                a.set_column(k, &col.axis.cross(&(c - col.origin)));
                b.set_column(k, &col.axis);
            }
        }
        // D in world coordinates: R D_local Rᵀ.
        let r = frames.joint[limb.joint].rotation.to_rotation_matrix();
        let d_world = r.matrix() * limb.inertia * r.matrix().transpose();
        i_mat += a.transpose() * a * limb.mass + b.transpose() * d_world * b;
    }
    // Symmetrise away rounding.
    (i_mat + i_mat.transpose()) * 0.5
}

/// The task point's Jacobian in the given coordinates.
fn jacobian_in(sk: &Skeleton, cols: &[Option<Column>; 4], carrier: usize, p: &Point3<f64>) -> Matrix3x4<f64> {
    let mut j = Matrix3x4::<f64>::zeros();
    for (k, col) in cols.iter().enumerate() {
        if let Some(col) = col.filter(|col| sk.is_ancestor_or_self(col.carries, carrier)) {
            j.set_column(k, &col.axis.cross(&(p - col.origin)));
        }
    }
    j
}

/// The inverse of a symmetric positive definite matrix by Cholesky, where
/// it is provably what [`pinv_symmetric`] gives — every eigenvalue above
/// [`PINV_RELATIVE_CUTOFF`]·λmax, since each lies between 1/‖M⁻¹‖_F and
/// tr M — else `None`. A tenth of the eigen-decomposition's work.
pub fn inverse_spd(m: &Matrix4<f64>) -> Option<Matrix4<f64>> {
    let inv = m.cholesky()?.inverse();
    let norm = inv.norm();
    (norm.is_finite() && 1.0 / norm > PINV_RELATIVE_CUTOFF * m.trace()).then_some(inv)
}

/// Moore–Penrose pseudo-inverse of a symmetric positive semi-definite
/// matrix, eigenvalues below [`PINV_RELATIVE_CUTOFF`]·λmax counting as zero
/// (fixed 4×4 storage; zero padding stays zero).
pub fn pinv_symmetric(m: &Matrix4<f64>) -> Matrix4<f64> {
    let eig = SymmetricEigen::new(*m);
    let max = eig.eigenvalues.iter().cloned().fold(0.0, f64::max);
    let mut inv = Matrix4::zeros();
    // Also catches NaN: no mass anywhere means no mobility to speak of.
    if max.partial_cmp(&0.0) != Some(std::cmp::Ordering::Greater) {
        return inv;
    }
    for k in 0..4 {
        let l = eig.eigenvalues[k];
        if l > PINV_RELATIVE_CUTOFF * max {
            let v = eig.eigenvectors.column(k);
            inv += v * v.transpose() / l;
        }
    }
    inv
}

/// W = J I⁺ Jᵀ in coordinates regular at every posture.
pub fn mobility_matrix(sk: &Skeleton, arm: &Arm, frames: &Frames, point: TaskPoint) -> Matrix3<f64> {
    let cols = regular_columns(sk, arm, frames);
    let (p, carrier) = task_point(sk, arm, frames, point);
    let j = jacobian_in(sk, &cols, carrier, &p);
    let i = inertia_in(sk, arm, frames, &cols);
    let w = j * inverse_spd(&i).unwrap_or_else(|| pinv_symmetric(&i)) * j.transpose();
    (w + w.transpose()) * 0.5
}

/// What the candidate search needs of the mobility: W's eigen-structure
/// and the task point, without the inertia and Jacobian matrices of
/// [`Mobility`] (the same numbers: W comes from [`mobility_matrix`] alike).
#[derive(Debug, Clone, Copy)]
pub struct Preference {
    /// Eigenvalues of W, ascending.
    pub eigenvalues: [f64; 3],
    /// Unit eigenvectors, as in [`Mobility::eigenvectors`].
    pub eigenvectors: [Vector3<f64>; 3],
    /// Ellipsoid classification with τ.
    pub ellipsoid: Ellipsoid,
    /// The task point, world frame.
    pub point: Point3<f64>,
}

/// The arm's [`Preference`] for a task point at the given frames.
pub fn preference(sk: &Skeleton, arm: &Arm, frames: &Frames, point: TaskPoint) -> Preference {
    let (eigenvalues, eigenvectors) = sorted_eigen(&mobility_matrix(sk, arm, frames, point));
    let ellipsoid = classify(&eigenvalues);
    let (point, _) = task_point(sk, arm, frames, point);
    Preference { eigenvalues, eigenvectors, ellipsoid, point }
}

/// Computes the arm's mobility for a task point at the given frames.
pub fn mobility(sk: &Skeleton, arm: &Arm, frames: &Frames, point: TaskPoint) -> Mobility {
    let n = arm.dofs.len();
    let i4 = inertia4(sk, arm, frames);
    let jacobian = jacobian(sk, arm, frames, point);
    let w = mobility_matrix(sk, arm, frames, point);
    let inertia = DMatrix::from_fn(n, n, |r, c| i4[(r, c)]);
    let (eigenvalues, eigenvectors) = sorted_eigen(&w);
    let ellipsoid = classify(&eigenvalues);
    let (p, _) = task_point(sk, arm, frames, point);
    Mobility { inertia, jacobian, w, eigenvalues, eigenvectors, ellipsoid, point: p }
}

/// Eigen-decomposition of a symmetric 3×3 matrix, ascending, with the sign
/// convention of the contract (largest-magnitude component positive).
pub fn sorted_eigen(w: &Matrix3<f64>) -> ([f64; 3], [Vector3<f64>; 3]) {
    let eig = SymmetricEigen::new(*w);
    let mut idx = [0usize, 1, 2];
    idx.sort_by(|&a, &b| eig.eigenvalues[a].total_cmp(&eig.eigenvalues[b]));
    let vals = idx.map(|k| eig.eigenvalues[k]);
    let vecs = idx.map(|k| {
        let v: Vector3<f64> = eig.eigenvectors.column(k).into_owned();
        let v = v.normalize();
        let big = (0..3).max_by(|&a, &b| v[a].abs().total_cmp(&v[b].abs())).unwrap_or(0);
        if v[big] < 0.0 {
            -v
        } else {
            v
        }
    });
    (vals, vecs)
}

/// Ellipsoid shape from ascending eigenvalues (docs/contract.md §3 step 6).
pub fn classify(l: &[f64; 3]) -> Ellipsoid {
    let [l1, l2, l3] = *l;
    if l3 - l1 <= TAU * l3 {
        Ellipsoid::Sphere
    } else if l2 - l1 <= TAU * l3 {
        Ellipsoid::Plane
    } else {
        Ellipsoid::Axis
    }
}

/// Divergence θ in degrees (paper section 4.2, figure 3): the angle between
/// the preferred axis (a line, so 0–90°) or plane and the direction from the
/// task point to the obstacle. A sphere prefers every direction: 0.
pub fn divergence(m: &Mobility, to_obstacle: &Vector3<f64>) -> f64 {
    divergence_of(m.ellipsoid, &m.eigenvectors, to_obstacle)
}

/// [`divergence`] from an ellipsoid's class and eigenvectors.
pub fn divergence_of(ellipsoid: Ellipsoid, eigenvectors: &[Vector3<f64>; 3], to_obstacle: &Vector3<f64>) -> f64 {
    let n = to_obstacle.norm();
    if n.partial_cmp(&0.0) != Some(std::cmp::Ordering::Greater) {
        // The point touches the obstacle: no direction; report the worst.
        return 90.0;
    }
    let d = to_obstacle / n;
    let deg = match ellipsoid {
        Ellipsoid::Sphere => 0.0,
        Ellipsoid::Axis => d.dot(&eigenvectors[0]).abs().min(1.0).acos(),
        // Angle between a line and a plane: asin of its component along the normal v₃.
        Ellipsoid::Plane => d.dot(&eigenvectors[2]).abs().min(1.0).asin(),
    }
    .to_degrees();
    deg.clamp(0.0, 90.0)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::core::kinematics::forward;
    use crate::core::limits::Limits;
    use crate::core::skeleton::{builtin, Skeleton, SkeletonSpec};

    use crate::core::testing::Rng;

    fn random_pose(sk: &Skeleton, rng: &mut Rng) -> Vec<f64> {
        let mut q = vec![0.0; sk.dof_count];
        for j in &sk.joints {
            for (k, d) in j.dofs.iter().enumerate() {
                q[j.first_dof + k] = d.min_deg + (d.max_deg - d.min_deg) * rng.next();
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
                    assert_eq!(
                        (m.eigenvalues, m.eigenvectors, m.ellipsoid),
                        (p.eigenvalues, p.eigenvectors, p.ellipsoid)
                    );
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
                        assert!(
                            err < 1e-7,
                            "arm {} {:?} dof {c}: analytic {:?} fd {:?}",
                            arm.name,
                            point,
                            j.column(c),
                            fd
                        );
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
                    q[arm.dofs[3]] = 60.0;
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
                        q[arm.dofs[3]] = 60.0;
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
}
