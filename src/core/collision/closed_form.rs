//! Closed-form distances from a limb's axis (a segment) to the obstacles
//! most scenes are made of: cylinders, balls and capsules. parry3d answers
//! these by GJK, which is general but iterates over support points; these
//! answer them directly (a ball or capsule is a segment–segment distance,
//! which parry computes in closed form too), and the tests here and the
//! property tests of `obstacle` hold them to a sampled search and to parry's
//! GJK within 1e-9 m. Boxes, convex hulls and meshes stay with parry.

use nalgebra::{Isometry3, Point3, Vector3};
use parry3d_f64::query;
use parry3d_f64::shape::Segment;

/// An obstacle shape with a closed-form segment distance.
#[derive(Debug, Clone, Copy)]
pub(super) enum Primitive {
    /// A ball or a capsule: every point within `radius` of the segment
    /// `a`–`b` (world frame; `a == b` for a ball).
    Round { a: Point3<f64>, b: Point3<f64>, radius: f64 },
    /// A solid cylinder of `radius` along its local Y from `-half_height`
    /// to `half_height`, placed by `iso`.
    Cylinder { iso: Isometry3<f64>, radius: f64, half_height: f64 },
}

impl Primitive {
    /// The same primitive in another frame (see [`super::Obstacle::placed`]).
    pub(super) fn placed(&self, by: &Isometry3<f64>) -> Primitive {
        match *self {
            Primitive::Round { a, b, radius } => Primitive::Round { a: by * a, b: by * b, radius },
            Primitive::Cylinder { iso, radius, half_height } => {
                Primitive::Cylinder { iso: by * iso, radius, half_height }
            }
        }
    }

    /// Distance from the segment `a`–`b` to the solid shape; 0 when they meet.
    pub(super) fn segment_distance(&self, a: &Point3<f64>, b: &Point3<f64>) -> f64 {
        match *self {
            Primitive::Round { a: c, b: d, radius } => {
                // parry's segment–segment distance is itself closed-form.
                let d = query::details::distance_segment_segment(
                    &Isometry3::identity(),
                    &Segment::new(*a, *b),
                    &Segment::new(c, d),
                );
                (d - radius).max(0.0)
            }
            Primitive::Cylinder { iso, radius, half_height } => {
                let a = iso.inverse_transform_point(a);
                let b = iso.inverse_transform_point(b);
                segment_cylinder(&a, &b, radius, half_height)
            }
        }
    }
}

/// `p` minus its projection onto the solid cylinder of `radius` along Y
/// from `-h` to `h` (zero inside).
fn cylinder_offset(p: &Point3<f64>, radius: f64, h: f64) -> Vector3<f64> {
    let rho = (p.x * p.x + p.z * p.z).sqrt();
    let (dx, dz) = if rho > radius {
        let k = 1.0 - radius / rho;
        (p.x * k, p.z * k)
    } else {
        (0.0, 0.0)
    };
    let dy = p.y - p.y.clamp(-h, h);
    Vector3::new(dx, dy, dz)
}

/// Iterations of the root search below: each at least halves the bracket
/// every second step, so 200 is far past `f64` resolution on `[0, 1]`.
const MAX_ROOT_STEPS: usize = 200;

/// Distance from the segment `a`–`b` to the solid cylinder of `radius`
/// along the local Y axis from `-h` to `h` (both points in its frame).
///
/// The squared distance to a convex set, `D(t) = |p(t) − Π(p(t))|²`, is a
/// convex function of the segment parameter with the continuous,
/// non-decreasing derivative `g(t) = 2 (p − Π(p))·(b − a)`. The minimum is
/// at an end where `g` does not change sign, otherwise at the root of `g`,
/// found by regula falsi with the Illinois modification (superlinear, and
/// the bracket always holds the root). Hitting a point inside (`Π(p) = p`)
/// ends it at once: the segment meets the cylinder.
pub(super) fn segment_cylinder(a: &Point3<f64>, b: &Point3<f64>, radius: f64, h: f64) -> f64 {
    let ab = b - a;
    let at = |t: f64| cylinder_offset(&(a + ab * t), radius, h);
    let (off0, off1) = (at(0.0), at(1.0));
    let (g0, g1) = (off0.dot(&ab), off1.dot(&ab));
    if g0 >= 0.0 {
        return off0.norm();
    }
    if g1 <= 0.0 {
        return off1.norm();
    }
    let (mut lo, mut hi, mut glo, mut ghi) = (0.0_f64, 1.0_f64, g0, g1);
    let mut best = off0.norm().min(off1.norm());
    let mut side = 0i8;
    for _ in 0..MAX_ROOT_STEPS {
        let mut t = (lo * ghi - hi * glo) / (ghi - glo);
        if !(t > lo && t < hi) {
            t = 0.5 * (lo + hi);
        }
        let off = at(t);
        let d = off.norm();
        best = best.min(d);
        if d == 0.0 {
            return 0.0;
        }
        let g = off.dot(&ab);
        if g == 0.0 {
            break;
        }
        if g < 0.0 {
            lo = t;
            glo = g;
            if side == -1 {
                ghi *= 0.5;
            }
            side = -1;
        } else {
            hi = t;
            ghi = g;
            if side == 1 {
                glo *= 0.5;
            }
            side = 1;
        }
        if hi - lo <= 1e-15 {
            break;
        }
    }
    best
}

#[cfg(test)]
mod tests {
    use super::*;

    fn p(x: f64, y: f64, z: f64) -> Point3<f64> {
        Point3::new(x, y, z)
    }

    /// The same distance by brute force: the segment sampled densely, then
    /// the best sample refined by golden-section search (the function is
    /// convex, so the bracket about the best sample holds the minimum).
    fn sampled(a: &Point3<f64>, b: &Point3<f64>, r: f64, h: f64) -> f64 {
        let f = |t: f64| cylinder_offset(&(a + (b - a) * t), r, h).norm();
        let n: usize = 2000;
        let k = (0..=n).min_by(|&i, &j| f(i as f64 / n as f64).total_cmp(&f(j as f64 / n as f64))).unwrap_or(0);
        let (mut lo, mut hi) = (k.saturating_sub(1) as f64 / n as f64, (k + 1).min(n) as f64 / n as f64);
        let g = 0.5 * (5f64.sqrt() - 1.0);
        for _ in 0..200 {
            let (x1, x2) = (hi - g * (hi - lo), lo + g * (hi - lo));
            if f(x1) < f(x2) {
                hi = x2;
            } else {
                lo = x1;
            }
        }
        f(0.5 * (lo + hi))
    }

    #[test]
    fn cylinder_cases_known_by_construction() {
        let (r, h) = (0.04, 0.5);
        // Beside the side, parallel to the axis: 0.2 − 0.04.
        assert!((segment_cylinder(&p(0.2, -0.1, 0.0), &p(0.2, 0.1, 0.0), r, h) - 0.16).abs() < 1e-15);
        // Crossing in front of it, horizontally: the closest approach 0.3 − 0.04.
        assert!((segment_cylinder(&p(-1.0, 0.0, 0.3), &p(1.0, 0.0, 0.3), r, h) - 0.26).abs() < 1e-12);
        // Above the top cap, over its disc: 0.7 − 0.5.
        assert!((segment_cylinder(&p(-0.01, 0.7, 0.0), &p(0.02, 0.7, 0.01), r, h) - 0.2).abs() < 1e-12);
        // Past the rim, diagonally: from (0.1, 0.6, 0) to the rim point (0.04, 0.5, 0).
        let d = segment_cylinder(&p(0.1, 0.6, 0.0), &p(0.1, 0.6, 0.0), r, h);
        assert!((d - (0.06f64.hypot(0.1))).abs() < 1e-15, "{d}");
        // Through it.
        assert_eq!(segment_cylinder(&p(-1.0, 0.0, 0.0), &p(1.0, 0.0, 0.01), r, h), 0.0);
        // Wholly inside.
        assert_eq!(segment_cylinder(&p(0.0, -0.1, 0.0), &p(0.01, 0.1, 0.0), r, h), 0.0);
    }

    proptest::proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig { cases: 1000, .. Default::default() })]
        /// Against the sampled search, on random cylinders and segments
        /// (ends inside, beside, above and through it): never above it,
        /// and within 1e-9 m.
        #[test]
        fn cylinder_agrees_with_a_sampled_search(
            r in 0.01..0.3f64,
            h in 0.01..0.6f64,
            a in proptest::array::uniform3(-1.0..1.0f64),
            b in proptest::array::uniform3(-1.0..1.0f64),
        ) {
            let (a, b) = (Point3::from(a), Point3::from(b));
            let exact = segment_cylinder(&a, &b, r, h);
            let brute = sampled(&a, &b, r, h);
            proptest::prop_assert!(exact <= brute + 1e-12 && exact >= brute - 1e-9, "{exact} vs {brute}");
        }
    }
}
