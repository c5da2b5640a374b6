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
use crate::core::skeleton::{Arm, JointId, Skeleton, ARM_DOFS};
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
pub fn task_point(sk: &Skeleton, arm: &Arm, frames: &Frames, point: TaskPoint) -> (Point3<f64>, JointId) {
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

// The fixed 4×4 (and 3×4) storage below is one row and column per model DOF.
const _: () = assert!(ARM_DOFS == 4, "the mobility model's fixed storage holds ARM_DOFS = 4 DOFs");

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
    carries: JointId,
}

/// The arm's model DOFs as coordinates (joint coordinates, the chart).
fn joint_columns(sk: &Skeleton, arm: &Arm, frames: &Frames) -> [Option<Column>; ARM_DOFS] {
    let mut cols = [None; ARM_DOFS];
    for (k, &d) in arm.dofs.iter().enumerate().take(ARM_DOFS) {
        let (owner, _) = sk.dof_owner(d);
        cols[k] = Some(Column { axis: frames.dof_axis[d], origin: frames.origin(owner), carries: owner });
    }
    cols
}

/// Coordinates regular at every posture: for a shoulder of three DOFs whose
/// consecutive axes are not parallel (a ball joint in some Euler order), the
/// world angular velocity about x, y and z, then the elbow's flexion; for
/// any other shoulder, the joint coordinates themselves.
fn regular_columns(sk: &Skeleton, arm: &Arm, frames: &Frames) -> [Option<Column>; ARM_DOFS] {
    let mut cols = joint_columns(sk, arm, frames);
    let shoulder = &sk.joints[arm.shoulder];
    let axes: Vec<Vector3<f64>> = shoulder.dofs.iter().map(|d| d.axis.into_inner()).collect();
    let ball = axes.len() == 3
        && axes[0].cross(&axes[1]).norm() > BALL_AXIS_SINE
        && axes[1].cross(&axes[2]).norm() > BALL_AXIS_SINE;
    if ball && arm.dofs.len() == ARM_DOFS {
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
fn inertia_in(sk: &Skeleton, arm: &Arm, frames: &Frames, cols: &[Option<Column>; ARM_DOFS]) -> Matrix4<f64> {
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
fn jacobian_in(sk: &Skeleton, cols: &[Option<Column>; ARM_DOFS], carrier: JointId, p: &Point3<f64>) -> Matrix3x4<f64> {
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
mod tests;
