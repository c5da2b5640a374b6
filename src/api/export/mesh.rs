//! Triangulated capsules for the exported figure: one per limb, around the
//! limb's segment with its collision radius, so what an engine draws is the
//! volume the planner kept clear.

use nalgebra::{Point3, Vector3};

/// Divisions around a limb capsule's axis.
pub const AROUND: u32 = 16;
/// Rings from a capsule's equator to its pole.
pub const RINGS: u32 = 4;

/// A capsule around the segment `a`–`b` of radius `r` (a sphere when the
/// segment has no length): vertices and counter-clockwise (outward)
/// triangles.
pub fn capsule(a: Point3<f64>, b: Point3<f64>, r: f64) -> (Vec<Point3<f64>>, Vec<[u32; 3]>) {
    let ab = b - a;
    let long = ab.norm() > 1e-12;
    let axis = if long { ab.normalize() } else { Vector3::y() };
    // Any unit vector perpendicular to the axis, then the third of a
    // right-handed frame.
    let helper = if axis.x.abs() < 0.9 { Vector3::x() } else { Vector3::z() };
    let e1 = axis.cross(&helper).normalize();
    let e2 = axis.cross(&e1);
    let ring_point = |centre: &Point3<f64>, phi: f64, theta: f64| {
        centre + (e1 * theta.cos() + e2 * theta.sin()) * (r * phi.cos()) + axis * (r * phi.sin())
    };
    let quarter = std::f64::consts::FRAC_PI_2;
    let mut v = vec![a - axis * r];
    // Rings from the bottom pole to the equator at `a`, then from the
    // equator at `b` (the same one for a sphere) to the top pole.
    let mut rings: Vec<(Point3<f64>, f64)> =
        (1..=RINGS).map(|k| (a, -quarter + quarter * k as f64 / RINGS as f64)).collect();
    rings.extend((u32::from(!long)..RINGS).map(|k| (b, quarter * k as f64 / RINGS as f64)));
    for (centre, phi) in &rings {
        for s in 0..AROUND {
            v.push(ring_point(centre, *phi, std::f64::consts::TAU * s as f64 / AROUND as f64));
        }
    }
    v.push(b + axis * r);
    let top = v.len() as u32 - 1;
    let ring = |k: u32, s: u32| 1 + k * AROUND + s % AROUND;
    let mut t = Vec::new();
    for s in 0..AROUND {
        t.push([0, ring(0, s + 1), ring(0, s)]);
    }
    for k in 0..rings.len() as u32 - 1 {
        for s in 0..AROUND {
            t.push([ring(k, s), ring(k, s + 1), ring(k + 1, s + 1)]);
            t.push([ring(k, s), ring(k + 1, s + 1), ring(k + 1, s)]);
        }
    }
    let last = rings.len() as u32 - 1;
    for s in 0..AROUND {
        t.push([ring(last, s), ring(last, s + 1), top]);
    }
    orient_outward(&v, &mut t, a, b);
    (v, t)
}

/// Turns every triangle of a shape that is convex about the segment `a`–`b`
/// to face away from it: a check that needs no reasoning about the
/// handedness of the parametrisation.
fn orient_outward(v: &[Point3<f64>], t: &mut [[u32; 3]], a: Point3<f64>, b: Point3<f64>) {
    let ab = b - a;
    for tri in t.iter_mut() {
        let [p, q, s] = tri.map(|i| v[i as usize]);
        let centroid = Point3::from((p.coords + q.coords + s.coords) / 3.0);
        let along =
            if ab.norm_squared() > 0.0 { ((centroid - a).dot(&ab) / ab.norm_squared()).clamp(0.0, 1.0) } else { 0.0 };
        let out = centroid - (a + ab * along);
        if (q - p).cross(&(s - p)).dot(&out) < 0.0 {
            tri.swap(1, 2);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_capsule_mesh_is_closed_outward_and_within_the_capsule() {
        let (a, b, r) = (Point3::new(0.1, 0.2, 0.3), Point3::new(-0.2, 0.5, 0.1), 0.05);
        let (v, t) = capsule(a, b, r);
        // Every vertex on the capsule's surface.
        let seg = b - a;
        for p in &v {
            let u = ((p - a).dot(&seg) / seg.norm_squared()).clamp(0.0, 1.0);
            let d = (p - (a + seg * u)).norm();
            assert!((d - r).abs() < 1e-12, "{d}");
        }
        // Closed: every edge used twice, once each way (consistent winding).
        let mut edges = std::collections::HashMap::new();
        for tri in &t {
            for k in 0..3 {
                *edges.entry((tri[k], tri[(k + 1) % 3])).or_insert(0) += 1;
            }
        }
        for (&(i, j), &n) in &edges {
            assert_eq!(n, 1, "edge {i}-{j} used {n} times one way");
            assert_eq!(edges.get(&(j, i)), Some(&1), "edge {i}-{j} has no twin");
        }
        // Outward: the signed volume (divergence theorem) is positive and
        // close to the capsule's, πr²L + 4/3πr³, from below.
        let vol: f64 = t
            .iter()
            .map(|tri| {
                let [p, q, s] = tri.map(|i| v[i as usize].coords);
                p.dot(&q.cross(&s)) / 6.0
            })
            .sum();
        let exact = std::f64::consts::PI * r * r * seg.norm() + 4.0 / 3.0 * std::f64::consts::PI * r.powi(3);
        assert!(vol > 0.9 * exact && vol < exact, "{vol} vs {exact}");
    }

    #[test]
    fn a_zero_length_capsule_is_a_sphere() {
        let c = Point3::new(1.0, 2.0, 3.0);
        let (v, t) = capsule(c, c, 0.1);
        assert!(v.iter().all(|p| ((p - c).norm() - 0.1).abs() < 1e-12));
        // No degenerate triangle (no doubled equator).
        for tri in &t {
            let [p, q, s] = tri.map(|i| v[i as usize]);
            assert!((q - p).cross(&(s - p)).norm() > 1e-6, "{tri:?}");
        }
    }
}
