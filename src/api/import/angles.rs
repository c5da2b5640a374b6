//! A bone's local rotation into a joint's DOF angles (degrees): the
//! nearest rebuild of the rotation by the joint's axes — in closed form
//! where they are orthonormal (Euler angles, both branches), by
//! Gauss–Newton otherwise — then each angle shifted by whole turns into its
//! limits, else clamped to them.

use crate::core::skeleton::LIMIT_SLACK_DEG;
use nalgebra::{Matrix3, Unit, UnitQuaternion, Vector3};

/// Splits a local rotation into DOF angles (degrees): for each DOF, the
/// angle asked for (the nearest rebuild of the rotation) and the one kept
/// (shifted by whole turns into the limits, else clamped to them).
pub fn split(axes: &[Unit<Vector3<f64>>], limits: &[(f64, f64)], r: &UnitQuaternion<f64>) -> Vec<(f64, f64)> {
    let candidates: Vec<Vec<f64>> = match axes.len() {
        0 => vec![vec![]],
        1 => vec![vec![twist(&axes[0], r)]],
        2 if axes[0].dot(&axes[1]).abs() < 1e-9 => {
            // R·a₂ = Rot(a₁, q₁)·a₂: q₁ turns a₂ to where R sends it.
            let (a1, a2) = (axes[0], axes[1]);
            let target = r * a2.into_inner();
            let q1 = signed_angle(&a1, &a2, &target);
            let rest = UnitQuaternion::from_axis_angle(&a1, -q1) * r;
            vec![vec![q1, twist(&a2, &rest)]]
        }
        3 if orthonormal(axes) => euler(axes, r),
        _ => vec![gauss_newton(axes, r)],
    };
    let fit = |q: &[f64]| -> Vec<(f64, f64)> {
        q.iter()
            .zip(limits)
            .map(|(&a, &(lo, hi))| {
                let deg = a.to_degrees();
                let kept = into_limits(deg, lo, hi);
                (deg, kept)
            })
            .collect()
    };
    // Of the equivalent splits, the one that needs the least clamping.
    candidates
        .iter()
        .map(|q| fit(q))
        .min_by(|a, b| {
            let cost = |v: &Vec<(f64, f64)>| v.iter().map(|(x, k)| (x - k).abs()).sum::<f64>();
            cost(a).total_cmp(&cost(b))
        })
        .unwrap_or_default()
        .into_iter()
        .map(|(asked, kept)| {
            // An angle a whole number of turns from the kept one is the same angle.
            let d = (asked - kept).rem_euclid(360.0);
            (if d.min(360.0 - d) < 1e-9 { kept } else { asked }, kept)
        })
        .collect()
}

/// An angle shifted by whole turns into `[lo, hi]`, else clamped.
fn into_limits(deg: f64, lo: f64, hi: f64) -> f64 {
    for k in [0.0, 360.0, -360.0, 720.0, -720.0] {
        let a = deg + k;
        if a >= lo - LIMIT_SLACK_DEG && a <= hi + LIMIT_SLACK_DEG {
            return a.clamp(lo, hi);
        }
    }
    // Clamp to whichever limit is nearer on the circle.
    let gap = |x: f64| {
        let d = (deg - x).rem_euclid(360.0);
        d.min(360.0 - d)
    };
    if gap(lo) <= gap(hi) {
        lo
    } else {
        hi
    }
}

/// The twist of `r` about the unit axis `a` (radians): the angle of the
/// rotation about `a` nearest to `r`.
fn twist(a: &Unit<Vector3<f64>>, r: &UnitQuaternion<f64>) -> f64 {
    let q = r.quaternion();
    2.0 * q.imag().dot(a).atan2(q.w)
}

/// The angle about `axis` that turns `from` towards `to` (both projected
/// on the plane perpendicular to `axis`).
fn signed_angle(axis: &Unit<Vector3<f64>>, from: &Vector3<f64>, to: &Vector3<f64>) -> f64 {
    let p = |v: &Vector3<f64>| v - axis.into_inner() * axis.dot(v);
    let (f, t) = (p(from), p(to));
    f.cross(&t).dot(axis).atan2(f.dot(&t))
}

fn orthonormal(axes: &[Unit<Vector3<f64>>]) -> bool {
    (0..axes.len()).all(|i| (i + 1..axes.len()).all(|k| axes[i].dot(&axes[k]).abs() < 1e-9))
}

/// Both splits of `r = Rot(a₁,q₁)·Rot(a₂,q₂)·Rot(a₃,q₃)` for orthonormal
/// axes: in the basis of the axes it is the Tait–Bryan `X·Y·Z` sequence.
fn euler(axes: &[Unit<Vector3<f64>>], r: &UnitQuaternion<f64>) -> Vec<Vec<f64>> {
    let (a1, a2) = (axes[0].into_inner(), axes[1].into_inner());
    // A left-handed set has a₃ = −(a₁ × a₂): solve for −q₃ about a₁ × a₂.
    let right = a1.cross(&a2);
    let flip = if right.dot(&axes[2]) < 0.0 { -1.0 } else { 1.0 };
    let b = Matrix3::from_columns(&[a1, a2, right]);
    let m = b.transpose() * r.to_rotation_matrix().into_inner() * b;
    // Rx(x)·Ry(y)·Rz(z) has m[0][2] = sin y, m[1][2] = −sin x cos y,
    // m[2][2] = cos x cos y, m[0][1] = −cos y sin z, m[0][0] = cos y cos z.
    let y = m[(0, 2)].clamp(-1.0, 1.0).asin();
    let (x, z) = if m[(0, 2)].abs() < 1.0 - 1e-12 {
        ((-m[(1, 2)]).atan2(m[(2, 2)]), (-m[(0, 1)]).atan2(m[(0, 0)]))
    } else {
        (m[(2, 1)].atan2(m[(1, 1)]), 0.0)
    };
    let pi = std::f64::consts::PI;
    vec![vec![x, y, flip * z], vec![x + pi, pi - y, flip * (z + pi)]]
}

/// The angles (radians) whose DOF product is nearest `r`, by Gauss–Newton
/// on the rotation error: for axes no closed form covers. Started from a
/// grid of postures (every angle at −90°, 0 or 90°), since one start can
/// settle in a local minimum; the best end wins.
fn gauss_newton(axes: &[Unit<Vector3<f64>>], r: &UnitQuaternion<f64>) -> Vec<f64> {
    let n = axes.len();
    let product = |q: &[f64]| {
        axes.iter().zip(q).fold(UnitQuaternion::identity(), |acc, (a, &x)| acc * UnitQuaternion::from_axis_angle(a, x))
    };
    let descend = |mut q: Vec<f64>| {
        // 30 steps: each is quadratic near the answer, far more than a
        // reachable rotation needs; an unreachable one ends at its nearest.
        for _ in 0..30 {
            let err = (r * product(&q).inverse()).scaled_axis();
            if err.norm() < 1e-14 {
                break;
            }
            // Column k: the world axis of DOF k after the DOFs before it.
            let mut jac = nalgebra::DMatrix::zeros(3, n);
            let mut acc = UnitQuaternion::identity();
            for k in 0..n {
                jac.set_column(k, &(acc * axes[k].into_inner()));
                acc *= UnitQuaternion::from_axis_angle(&axes[k], q[k]);
            }
            let e = nalgebra::DVector::from_column_slice(err.as_slice());
            let Ok(step) = jac.svd(true, true).solve(&e, 1e-12) else { break };
            // Steps of at most half a radian keep the linearisation honest.
            let scale = (0.5 / step.amax()).min(1.0);
            for k in 0..n {
                q[k] += step[k] * scale;
            }
        }
        let residual = r.angle_to(&product(&q));
        (residual, q)
    };
    let quarter = std::f64::consts::FRAC_PI_2;
    let starts = 3usize.pow(n as u32);
    (0..starts)
        .map(|mut i| {
            let q: Vec<f64> = (0..n)
                .map(|_| {
                    let v = (i % 3) as f64 - 1.0;
                    i /= 3;
                    v * quarter
                })
                .collect();
            descend(q)
        })
        .min_by(|a, b| a.0.total_cmp(&b.0))
        .map(|(_, q)| q)
        .unwrap_or_else(|| vec![0.0; n])
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rnd(seed: &mut u64) -> f64 {
        *seed ^= *seed << 13;
        *seed ^= *seed >> 7;
        *seed ^= *seed << 17;
        (*seed >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
    }

    fn rebuild(axes: &[Unit<Vector3<f64>>], q: &[f64]) -> UnitQuaternion<f64> {
        axes.iter()
            .zip(q)
            .fold(UnitQuaternion::identity(), |acc, (a, &x)| acc * UnitQuaternion::from_axis_angle(a, x.to_radians()))
    }

    #[test]
    fn splits_rebuild_reachable_rotations() {
        let mut seed = 5u64;
        let wide = [(-360.0, 360.0); 3];
        let sets: Vec<Vec<Unit<Vector3<f64>>>> = vec![
            vec![-Vector3::x_axis(), -Vector3::z_axis(), Vector3::y_axis()],
            vec![Vector3::x_axis(), Vector3::y_axis()],
            vec![Vector3::z_axis()],
            vec![
                Unit::new_normalize(Vector3::new(0.6, 0.8, 0.0)),
                Vector3::z_axis(),
                Unit::new_normalize(Vector3::new(0.0, 0.6, 0.8)),
            ],
        ];
        for axes in &sets {
            for _ in 0..100 {
                let q: Vec<f64> = axes.iter().map(|_| rnd(&mut seed) * 80.0).collect();
                let r = rebuild(axes, &q);
                let got: Vec<f64> = split(axes, &wide[..axes.len()], &r).into_iter().map(|(_, k)| k).collect();
                assert!(rebuild(axes, &got).angle_to(&r) < 1e-9, "{axes:?} {q:?} -> {got:?}");
            }
        }
    }

    #[test]
    fn limits_pick_the_branch_and_clamp_the_rest() {
        let axes = [Vector3::x_axis(), Vector3::y_axis(), Vector3::z_axis()];
        // Rot(x, 180°)·Rot(y, 180°) is Rot(z, 180°): within [−10, 190] for z
        // only, the split must choose (0, 0, 180).
        let r = rebuild(&axes, &[0.0, 0.0, 180.0]);
        let got = split(&axes, &[(-10.0, 10.0), (-10.0, 10.0), (-10.0, 190.0)], &r);
        assert!(got.iter().zip([0.0, 0.0, 180.0]).all(|((_, k), w)| (k - w).abs() < 1e-9), "{got:?}");
        // Out of reach: kept at the limit, the asked angle reported.
        let r = rebuild(&axes[..1], &[-10.0]);
        let got = split(&axes[..1], &[(0.0, 150.0)], &r);
        assert!((got[0].0 + 10.0).abs() < 1e-9 && got[0].1 == 0.0, "{got:?}");
    }
}
