//! The oracle's plain-arithmetic transcription of the mobility equations,
//! for ranking (see the parent module).

use super::*;

// ---------------------------------------------------------------------------
// θ, fast: the mobility model in plain arithmetic, for the search
// ---------------------------------------------------------------------------
//
// `core::mobility::mobility` is the model, but in a debug build it costs a
// quarter of a millisecond, and an elbow-task grid has some 50 000
// statically valid postures. The search ranks by this transcription of the
// same equations instead (inertia I = Σ Aᵀ m A + Bᵀ D B over the arm's
// limbs, the task point's Jacobian J, W = J I⁺ Jᵀ with the same
// pseudo-inverse cut-off, its eigen-decomposition and the library's
// ellipsoid classification); every θ the test reports or compares is the
// library's, and the test checks that the two agree (see `FAST_THETA_CHECK`).

/// Eigenvalues and unit eigenvectors (columns: `v[i][k]` is component i of
/// vector k) of a symmetric matrix, by cyclic Jacobi rotations.
pub(super) fn symmetric_eigen<const N: usize>(mut a: [[f64; N]; N]) -> ([f64; N], [[f64; N]; N]) {
    let mut v = [[0.0; N]; N];
    for (i, row) in v.iter_mut().enumerate() {
        row[i] = 1.0;
    }
    for _sweep in 0..64 {
        let mut off = 0.0;
        let mut all = 0.0;
        for p in 0..N {
            for q in 0..N {
                all += a[p][q] * a[p][q];
                if p != q {
                    off += a[p][q] * a[p][q];
                }
            }
        }
        if off <= 1e-32 * all {
            break;
        }
        for p in 0..N {
            for q in p + 1..N {
                // Negligible next to the diagonal: rounding, not coupling.
                if a[p][q].abs() <= 1e-18 * (a[p][p].abs() + a[q][q].abs()) {
                    a[p][q] = 0.0;
                    a[q][p] = 0.0;
                    continue;
                }
                let theta = (a[q][q] - a[p][p]) / (2.0 * a[p][q]);
                let t = theta.signum() / (theta.abs() + (theta * theta + 1.0).sqrt());
                let c = 1.0 / (t * t + 1.0).sqrt();
                let s = t * c;
                for k in 0..N {
                    let (x, y) = (a[k][p], a[k][q]);
                    a[k][p] = c * x - s * y;
                    a[k][q] = s * x + c * y;
                }
                for k in 0..N {
                    let (x, y) = (a[p][k], a[q][k]);
                    a[p][k] = c * x - s * y;
                    a[q][k] = s * x + c * y;
                }
                for row in v.iter_mut() {
                    let (x, y) = (row[p], row[q]);
                    row[p] = c * x - s * y;
                    row[q] = s * x + c * y;
                }
            }
        }
    }
    let mut values = [0.0; N];
    for (i, x) in values.iter_mut().enumerate() {
        *x = a[i][i];
    }
    (values, v)
}

pub(super) fn cross(a: &V3, b: &V3) -> V3 {
    [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
}

/// `p` turned by `angle` radians about the line through `o` along the unit `u`
/// (Rodrigues).
pub(super) fn rotate_about(p: &V3, o: &V3, u: &V3, angle: f64) -> V3 {
    let v = sub(p, o);
    let (c, s) = (angle.cos(), angle.sin());
    let uxv = cross(u, &v);
    let k = dot(u, &v) * (1.0 - c);
    [
        o[0] + v[0] * c + uxv[0] * s + u[0] * k,
        o[1] + v[1] * c + uxv[1] * s + u[1] * k,
        o[2] + v[2] * c + uxv[2] * s + u[2] * k,
    ]
}

/// What [`fast_theta`] needs of the skeleton, as plain numbers.
pub(super) struct FastModel {
    /// Per model DOF: the joint that owns it.
    pub(super) owners: [JointId; 4],
    pub(super) limbs: Vec<FastLimb>,
    /// Which model DOFs move the task point.
    pub(super) moves_point: [bool; 4],
}

impl FastModel {
    pub(super) fn new(sk: &Skeleton, arm: &Arm, dofs: &[DofId; 4], task: TaskPoint) -> Self {
        let owners = dofs.map(|d| sk.dof_owner(d).0);
        let carrier = match task {
            TaskPoint::Elbow => arm.elbow,
            TaskPoint::Hand => sk.limbs[arm.hand_point_limb].joint,
        };
        let limbs = arm
            .limbs
            .iter()
            .map(|&l| {
                let limb = &sk.limbs[l];
                let mut d = [[0.0; 3]; 3];
                for (i, row) in d.iter_mut().enumerate() {
                    for (j, x) in row.iter_mut().enumerate() {
                        *x = limb.inertia[(i, j)];
                    }
                }
                FastLimb {
                    joint: limb.joint,
                    mass: limb.mass,
                    com: limb.com,
                    inertia: d,
                    moved: owners.map(|o| sk.is_ancestor_or_self(o, limb.joint)),
                }
            })
            .collect();
        FastModel { owners, limbs, moves_point: owners.map(|o| sk.is_ancestor_or_self(o, carrier)) }
    }
}

/// An arm limb for [`fast_theta`].
pub(super) struct FastLimb {
    /// Carrying joint.
    pub(super) joint: JointId,
    pub(super) mass: f64,
    /// Centre of mass and inertia tensor about it, carrying joint's frame.
    pub(super) com: Point3<f64>,
    pub(super) inertia: [[f64; 3]; 3],
    /// Which model DOFs move it.
    pub(super) moved: [bool; 4],
}

/// The rotation matrix of a unit quaternion.
pub(super) fn rotation_matrix(q: &UnitQuaternion<f64>) -> [[f64; 3]; 3] {
    let c = q.coords; // [i, j, k, w]
    let (x, y, z, w) = (c[0], c[1], c[2], c[3]);
    [
        [1.0 - 2.0 * (y * y + z * z), 2.0 * (x * y - z * w), 2.0 * (x * z + y * w)],
        [2.0 * (x * y + z * w), 1.0 - 2.0 * (x * x + z * z), 2.0 * (y * z - x * w)],
        [2.0 * (x * z - y * w), 2.0 * (y * z + x * w), 1.0 - 2.0 * (x * x + y * y)],
    ]
}

/// The inverse of a symmetric matrix by Cholesky factorisation, when it is
/// positive definite with every eigenvalue above 1e-6 of the largest — its
/// pseudo-inverse with the library's cut-off (1e-9) is then the inverse
/// itself; `None` otherwise. The bound: λmin ≥ 1/‖A⁻¹‖_F and λmax ≤ tr A.
pub(super) fn well_conditioned_inverse(a: &[[f64; 4]; 4]) -> Option<[[f64; 4]; 4]> {
    let mut l = [[0.0; 4]; 4];
    for i in 0..4 {
        for j in 0..=i {
            let mut sum = a[i][j];
            for k in 0..j {
                sum -= l[i][k] * l[j][k];
            }
            if i == j {
                if sum.partial_cmp(&0.0) != Some(std::cmp::Ordering::Greater) {
                    return None;
                }
                l[i][i] = sum.sqrt();
            } else {
                l[i][j] = sum / l[j][j];
            }
        }
    }
    // L⁻¹ (lower triangular), then A⁻¹ = L⁻ᵀ L⁻¹.
    let mut li = [[0.0; 4]; 4];
    for i in 0..4 {
        li[i][i] = 1.0 / l[i][i];
        for j in 0..i {
            let mut sum = 0.0;
            for k in j..i {
                sum -= l[i][k] * li[k][j];
            }
            li[i][j] = sum / l[i][i];
        }
    }
    let mut inv = [[0.0; 4]; 4];
    for i in 0..4 {
        for j in 0..4 {
            for k in i.max(j)..4 {
                inv[i][j] += li[k][i] * li[k][j];
            }
        }
    }
    let frobenius = inv.iter().flatten().map(|x| x * x).sum::<f64>().sqrt();
    let trace = a[0][0] + a[1][1] + a[2][2] + a[3][3];
    (1.0 / frobenius > 1e-6 * trace).then_some(inv)
}

/// θ at these frames, in degrees: [`Problem::theta`] without the library.
pub(super) fn fast_theta(p: &Problem, f: &Frames) -> f64 {
    let (sk, arm, fm) = (p.sk, p.arm, &p.fast);
    let axes: [V3; 4] = p.dofs.map(|d| {
        let a = f.dof_axis[d];
        [a.x, a.y, a.z]
    });
    let origins: [V3; 4] = fm.owners.map(|j| v3(&f.origin(j)));
    // Inertia in actuator coordinates (equations 4–8): Σ Aᵀ m A + Bᵀ D B.
    let mut inertia = [[0.0; 4]; 4];
    for FastLimb { joint, mass, com, inertia: d_local, moved } in &fm.limbs {
        let c = v3(&f.point(*joint, com));
        let mut a = [[0.0; 3]; 4]; // columns: ∂c/∂q_k
        let mut b = [[0.0; 3]; 4]; // columns: the DOF's world axis
        for k in 0..4 {
            if moved[k] {
                a[k] = cross(&axes[k], &sub(&c, &origins[k]));
                b[k] = axes[k];
            }
        }
        // D in world coordinates: R D Rᵀ.
        let r = rotation_matrix(&f.joint[*joint].rotation);
        let mut rd = [[0.0; 3]; 3];
        for i in 0..3 {
            for j in 0..3 {
                rd[i][j] = r[i][0] * d_local[0][j] + r[i][1] * d_local[1][j] + r[i][2] * d_local[2][j];
            }
        }
        let mut d = [[0.0; 3]; 3];
        for i in 0..3 {
            for j in 0..3 {
                d[i][j] = rd[i][0] * r[j][0] + rd[i][1] * r[j][1] + rd[i][2] * r[j][2];
            }
        }
        let mut db = [[0.0; 3]; 4]; // columns: D b_k
        for k in 0..4 {
            for i in 0..3 {
                db[k][i] = d[i][0] * b[k][0] + d[i][1] * b[k][1] + d[i][2] * b[k][2];
            }
        }
        for r in 0..4 {
            for c2 in 0..4 {
                inertia[r][c2] += mass * dot(&a[r], &a[c2]) + dot(&b[r], &db[c2]);
            }
        }
    }
    for r in 0..4 {
        for c2 in r + 1..4 {
            let m = 0.5 * (inertia[r][c2] + inertia[c2][r]);
            inertia[r][c2] = m;
            inertia[c2][r] = m;
        }
    }
    // Pseudo-inverse with the library's relative cut-off: the inverse
    // itself where no eigenvalue comes near the cut-off, else from the
    // eigen-decomposition.
    let pinv = well_conditioned_inverse(&inertia).unwrap_or_else(|| {
        let (values, vectors) = symmetric_eigen(inertia);
        let max = values.iter().cloned().fold(0.0, f64::max);
        let mut pinv = [[0.0; 4]; 4];
        if max > 0.0 {
            for k in 0..4 {
                if values[k] > PINV_RELATIVE_CUTOFF * max {
                    for i in 0..4 {
                        for j in 0..4 {
                            pinv[i][j] += vectors[i][k] * vectors[j][k] / values[k];
                        }
                    }
                }
            }
        }
        pinv
    });
    // The task point's Jacobian (equation 3).
    let point = match p.task {
        TaskPoint::Elbow => v3(&f.origin(arm.elbow)),
        TaskPoint::Hand => {
            let l = &sk.limbs[arm.hand_point_limb];
            v3(&f.point(l.joint, &l.end))
        }
    };
    let mut jac = [[0.0; 3]; 4]; // columns
    for k in 0..4 {
        if fm.moves_point[k] {
            jac[k] = cross(&axes[k], &sub(&point, &origins[k]));
        }
    }
    // W = J I⁺ Jᵀ (equations 1–2).
    let mut pj = [[0.0; 3]; 4]; // I⁺ Jᵀ: row r, column i
    for r in 0..4 {
        for i in 0..3 {
            pj[r][i] =
                pinv[r][0] * jac[0][i] + pinv[r][1] * jac[1][i] + pinv[r][2] * jac[2][i] + pinv[r][3] * jac[3][i];
        }
    }
    let mut w = [[0.0; 3]; 3];
    for i in 0..3 {
        for j in 0..3 {
            w[i][j] = jac[0][i] * pj[0][j] + jac[1][i] * pj[1][j] + jac[2][i] * pj[2][j] + jac[3][i] * pj[3][j];
        }
    }
    for i in 0..3 {
        for j in i + 1..3 {
            let m = 0.5 * (w[i][j] + w[j][i]);
            w[i][j] = m;
            w[j][i] = m;
        }
    }
    let (values, vectors) = symmetric_eigen(w);
    let mut order = [0usize, 1, 2];
    order.sort_by(|&a, &b| values[a].total_cmp(&values[b]));
    let sorted = order.map(|k| values[k]);
    let vector = |k: usize| [vectors[0][order[k]], vectors[1][order[k]], vectors[2][order[k]]];
    // The divergence from the direction to O's closest point.
    let closest = v3(&p.obstacles[p.o].closest_point(&point));
    let to = sub(&closest, &point);
    let n = norm(&to);
    if n.partial_cmp(&0.0) != Some(std::cmp::Ordering::Greater) {
        return 90.0;
    }
    let u = [to[0] / n, to[1] / n, to[2] / n];
    match classify(&sorted) {
        Ellipsoid::Sphere => 0.0,
        Ellipsoid::Axis => dot(&u, &vector(0)).abs().min(1.0).acos().to_degrees(),
        Ellipsoid::Plane => dot(&u, &vector(2)).abs().min(1.0).asin().to_degrees(),
    }
}
