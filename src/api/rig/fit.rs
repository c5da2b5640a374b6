//! Fitted primitives for a rig's obstacle meshes: where the convex hull of
//! a mesh's vertices is a sphere, a box, a cylinder or a capsule to within
//! [`FIT_TOLERANCE`], the obstacle is planned as that primitive — the
//! closed-form distances of the round shapes, and the shape the user
//! modelled rather than its faceted hull (docs/engines.md, "Your own rig").
//!
//! # Behavior
//! The fit works in the obstacle node's own frame (its world rotation), so
//! a box or a pole turned in the scene is fitted along its own axes, as a
//! modeller builds one. Each candidate is built around the vertices so that
//! it contains every one of them, hence their hull: the sphere about the
//! centre of their bounding box through the farthest vertex, the bounding
//! box itself, and along each axis the cylinder and the capsule through
//! the vertex farthest from the axis. A candidate is taken when it stands
//! off the hull by at most the tolerance: for convex bodies `H ⊆ P` the
//! Hausdorff distance is `max_d h_P(d) − h_H(d)` over unit directions `d`
//! (`h` the support function, `h_H(d) = max_i p_i·d`), measured here over
//! a fixed set of [`DIRECTIONS`] directions. Of the candidates within the
//! tolerance the closest is taken; none within it, the hull stays.
//!
//! Because a fitted primitive contains the hull, an answer clear of the
//! primitive by the clearance is clear of the hull by as much; it gives
//! away at most the tolerance.

use crate::core::collision::ShapeSpec;
use nalgebra::{UnitQuaternion, Vector3};

/// How far a fitted primitive may stand off the mesh's hull, as a share of
/// its smallest half-size (a pole's radius, a board's half-thickness):
/// 2% takes Blender's default UV sphere (32 segments, 16 rings, whose
/// facets sag 1% of the radius inside the sphere) and any cylinder of 16
/// segments or more (a sag of `1 − cos(π/16)` = 1.9% of the radius), and
/// refuses an octagonal prism (7.6%) or a cube for a ball.
pub const FIT_TOLERANCE: f64 = 0.02;

/// Meshes with more vertices keep their hull: a modelled primitive has a
/// few hundred (Blender's UV sphere 482), and the fit costs
/// [`DIRECTIONS`] dot products per vertex.
pub const FIT_MAX_VERTICES: usize = 4096;

/// Directions over which the hull and a candidate are compared: a
/// Fibonacci lattice this dense is within about 0.06 rad of every
/// direction, so a deviation it misses is a few parts in a thousand of the
/// shape's size, well under the tolerance; the 26 axis, edge and corner
/// directions, where a box and a cylinder differ most, are added to it.
pub const DIRECTIONS: usize = 1024;

/// A mesh this thin along an axis (metres) is a sheet, not a solid: it
/// keeps its hull.
const MIN_HALF_SIZE: f64 = 1e-6;

/// A primitive fitted to a mesh, in the node's frame.
#[derive(Debug, Clone, PartialEq)]
pub struct Fit {
    /// The primitive, as the request format takes it (round shapes along its local Y).
    pub shape: ShapeSpec,
    /// Its centre.
    pub center: Vector3<f64>,
    /// The turn from the primitive's local frame to the node's (its axis to local Y).
    pub turn: UnitQuaternion<f64>,
    /// How far it stands off the hull (the sampled Hausdorff distance), metres.
    pub deviation: f64,
}

/// The directions [`fit`] compares in.
fn directions() -> Vec<Vector3<f64>> {
    let golden = std::f64::consts::PI * (3.0 - 5f64.sqrt());
    let mut out: Vec<Vector3<f64>> = (0..DIRECTIONS)
        .map(|i| {
            let y = 1.0 - 2.0 * (i as f64 + 0.5) / DIRECTIONS as f64;
            let r = (1.0 - y * y).max(0.0).sqrt();
            let a = golden * i as f64;
            Vector3::new(r * a.cos(), y, r * a.sin())
        })
        .collect();
    for x in -1i32..=1 {
        for y in -1i32..=1 {
            for z in -1i32..=1 {
                if (x, y, z) != (0, 0, 0) {
                    out.push(Vector3::new(f64::from(x), f64::from(y), f64::from(z)).normalize());
                }
            }
        }
    }
    out
}

/// A candidate's support function, around centre `m`.
#[derive(Debug, Clone, Copy)]
enum Candidate {
    Sphere { r: f64 },
    Box { h: Vector3<f64> },
    Cylinder { axis: usize, r: f64, hh: f64 },
    Capsule { axis: usize, r: f64, hh: f64 },
}

impl Candidate {
    /// `h_P(d) − m·d`.
    fn support(&self, d: &Vector3<f64>) -> f64 {
        match *self {
            Candidate::Sphere { r } => r,
            Candidate::Box { h } => h.x * d.x.abs() + h.y * d.y.abs() + h.z * d.z.abs(),
            Candidate::Cylinder { axis, r, hh } => hh * d[axis].abs() + r * (1.0 - d[axis] * d[axis]).max(0.0).sqrt(),
            Candidate::Capsule { axis, hh, r } => hh * d[axis].abs() + r,
        }
    }

    fn shape(&self) -> (ShapeSpec, UnitQuaternion<f64>) {
        // The round shapes lie along local Y: turn Y onto the fitted axis.
        let along = |axis: usize| match axis {
            0 => UnitQuaternion::from_axis_angle(&Vector3::z_axis(), -std::f64::consts::FRAC_PI_2),
            2 => UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::FRAC_PI_2),
            _ => UnitQuaternion::identity(),
        };
        match *self {
            Candidate::Sphere { r } => (ShapeSpec::Sphere { radius: r }, UnitQuaternion::identity()),
            Candidate::Box { h } => (ShapeSpec::Box { half_extents: [h.x, h.y, h.z] }, UnitQuaternion::identity()),
            Candidate::Cylinder { axis, r, hh } => (ShapeSpec::Cylinder { radius: r, half_height: hh }, along(axis)),
            Candidate::Capsule { axis, r, hh } => (ShapeSpec::Capsule { radius: r, half_height: hh }, along(axis)),
        }
    }
}

/// The primitive the hull of `points` (the node's frame, metres) is, if
/// any (see the module documentation); `None` for fewer than four points,
/// more than [`FIT_MAX_VERTICES`], a mesh thinner than a sheet along an
/// axis, or no primitive within [`FIT_TOLERANCE`].
pub fn fit(points: &[Vector3<f64>]) -> Option<Fit> {
    if points.len() < 4 || points.len() > FIT_MAX_VERTICES || points.iter().any(|p| !p.iter().all(|x| x.is_finite())) {
        return None;
    }
    let (mut lo, mut hi) = (points[0], points[0]);
    for p in points {
        lo = lo.inf(p);
        hi = hi.sup(p);
    }
    let m = (lo + hi) / 2.0;
    let h = (hi - lo) / 2.0;
    if h.min() < MIN_HALF_SIZE {
        return None;
    }
    let q: Vec<Vector3<f64>> = points.iter().map(|p| p - m).collect();
    let mut candidates =
        vec![Candidate::Sphere { r: q.iter().map(|v| v.norm()).fold(0.0, f64::max) }, Candidate::Box { h }];
    for axis in 0..3 {
        let radial = |v: &Vector3<f64>| (v.norm_squared() - v[axis] * v[axis]).max(0.0).sqrt();
        let r = q.iter().map(radial).fold(0.0, f64::max);
        candidates.push(Candidate::Cylinder { axis, r, hh: h[axis] });
        let hh = h[axis] - r;
        // A capsule needs its inner segment, and every vertex within its
        // radius of that segment (the cylinder's rim corners are not).
        let inside = |v: &Vector3<f64>| {
            let along = v[axis].clamp(-hh, hh);
            let mut w = *v;
            w[axis] -= along;
            w.norm() <= r * (1.0 + 1e-9) + 1e-12
        };
        if hh > MIN_HALF_SIZE && q.iter().all(inside) {
            candidates.push(Candidate::Capsule { axis, r, hh });
        }
    }
    let dirs = directions();
    let hull: Vec<f64> = dirs.iter().map(|d| q.iter().map(|v| v.dot(d)).fold(f64::MIN, f64::max)).collect();
    let tolerance = FIT_TOLERANCE * h.min();
    candidates
        .iter()
        .map(|c| {
            let off = dirs.iter().zip(&hull).map(|(d, hd)| c.support(d) - hd).fold(0.0, f64::max);
            (c, off)
        })
        .filter(|(_, off)| *off <= tolerance)
        .min_by(|a, b| a.1.total_cmp(&b.1))
        .map(|(c, off)| {
            let (shape, turn) = c.shape();
            Fit { shape, center: m, turn, deviation: off }
        })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A UV sphere as Blender makes one: `segments` around, `rings` from pole to pole.
    fn uv_sphere(r: f64, segments: usize, rings: usize) -> Vec<Vector3<f64>> {
        let mut v = vec![Vector3::new(0.0, r, 0.0), Vector3::new(0.0, -r, 0.0)];
        for i in 1..rings {
            let polar = std::f64::consts::PI * i as f64 / rings as f64;
            for j in 0..segments {
                let a = std::f64::consts::TAU * j as f64 / segments as f64;
                v.push(Vector3::new(r * polar.sin() * a.cos(), r * polar.cos(), r * polar.sin() * a.sin()));
            }
        }
        v
    }

    fn cylinder(r: f64, half: f64, segments: usize, axis: usize) -> Vec<Vector3<f64>> {
        let mut v = Vec::new();
        for end in [-half, half] {
            for j in 0..segments {
                let a = std::f64::consts::TAU * j as f64 / segments as f64;
                let mut p = Vector3::new(r * a.cos(), r * a.sin(), 0.0);
                // The circle across `axis`, the ends along it.
                p = match axis {
                    0 => Vector3::new(end, p.x, p.y),
                    1 => Vector3::new(p.x, end, p.y),
                    _ => Vector3::new(p.x, p.y, end),
                };
                v.push(p);
            }
        }
        v
    }

    fn shifted(v: Vec<Vector3<f64>>, by: Vector3<f64>) -> Vec<Vector3<f64>> {
        v.into_iter().map(|p| p + by).collect()
    }

    #[test]
    fn a_uv_sphere_is_a_sphere_through_its_vertices() {
        let f = fit(&shifted(uv_sphere(0.25, 32, 16), Vector3::new(1.0, 2.0, 3.0))).unwrap();
        match f.shape {
            ShapeSpec::Sphere { radius } => assert!((radius - 0.25).abs() < 1e-12, "{f:?}"),
            ref other => panic!("{other:?}"),
        }
        assert!((f.center - Vector3::new(1.0, 2.0, 3.0)).norm() < 1e-12);
        // Its facets sag about 1% inside it, which is what it gives away.
        assert!(f.deviation > 0.001 && f.deviation < 0.02 * 0.25, "{}", f.deviation);
    }

    #[test]
    fn a_cube_is_a_box_and_a_board_a_box_of_its_own_sizes() {
        let mut cube = Vec::new();
        for x in [-1.0, 1.0] {
            for y in [-1.0, 1.0] {
                for z in [-1.0, 1.0] {
                    // Split normals: each corner three times, as exporters write a cube.
                    for _ in 0..3 {
                        cube.push(Vector3::new(0.3 * x, 0.02 * y, 0.5 * z));
                    }
                }
            }
        }
        let f = fit(&cube).unwrap();
        assert_eq!(f.shape, ShapeSpec::Box { half_extents: [0.3, 0.02, 0.5] });
        assert!(f.deviation < 1e-12);
    }

    #[test]
    fn a_pole_is_a_cylinder_along_its_own_axis_and_a_pill_a_capsule() {
        for axis in 0..3 {
            let f = fit(&cylinder(0.03, 0.3, 32, axis)).unwrap();
            match f.shape {
                ShapeSpec::Cylinder { radius, half_height } => {
                    assert!((radius - 0.03).abs() < 1e-12 && (half_height - 0.3).abs() < 1e-12, "{f:?}");
                }
                ref other => panic!("axis {axis}: {other:?}"),
            }
            // The primitive's local Y is the pole's axis.
            let mut e = Vector3::zeros();
            e[axis] = 1.0;
            assert!((f.turn * Vector3::y() - e).norm() < 1e-12, "axis {axis}");
        }
        // A capsule: a cylinder with a hemisphere at each end.
        let mut pill = cylinder(0.05, 0.2, 32, 1);
        for p in uv_sphere(0.05, 32, 16) {
            pill.push(p + Vector3::new(0.0, p.y.signum() * 0.2, 0.0));
        }
        let f = fit(&pill).unwrap();
        match f.shape {
            ShapeSpec::Capsule { radius, half_height } => {
                assert!((radius - 0.05).abs() < 1e-12 && (half_height - 0.2).abs() < 1e-12, "{f:?}");
            }
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn coarse_or_irregular_meshes_keep_their_hull() {
        // An octagonal prism: 7.6% of its radius off a cylinder.
        assert_eq!(fit(&cylinder(0.03, 0.3, 8, 1)), None);
        // An octahedron: its vertices on a sphere, its faces far inside it.
        let octahedron: Vec<Vector3<f64>> =
            [Vector3::x(), -Vector3::x(), Vector3::y(), -Vector3::y(), Vector3::z(), -Vector3::z()].to_vec();
        assert_eq!(fit(&octahedron), None);
        // A rock: points at irregular distances.
        let rock: Vec<Vector3<f64>> = uv_sphere(1.0, 12, 6)
            .into_iter()
            .enumerate()
            .map(|(i, p)| p * (1.0 + 0.3 * ((i * 7919 % 13) as f64 / 13.0)))
            .collect();
        assert_eq!(fit(&rock), None);
        // A flat sheet and too few points.
        let sheet = vec![Vector3::new(0.0, 0.0, 0.0), Vector3::x(), Vector3::z(), Vector3::new(1.0, 0.0, 1.0)];
        assert_eq!(fit(&sheet), None);
        assert_eq!(fit(&octahedron[..3]), None);
    }
}
