//! Obstacles (docs/contract.md §2): the validated shape's distance, point
//! and ray queries, all by parry3d (or a closed form where the shape is
//! round); the JSON form clients send and its validation are in `spec`.

use super::capsule::{aabb_gap, Capsule};
use super::closed_form::Primitive;
use crate::core::error::{Error, Errors};
use crate::core::limits::Limits;
use nalgebra::{Isometry3, Point3, Quaternion, Translation3, UnitQuaternion, Vector3};
use parry3d_f64::bounding_volume::Aabb;
use parry3d_f64::query::{self, Ray, RayCast};
use parry3d_f64::shape::{Segment, SharedShape};
use serde::{Deserialize, Serialize};
use std::collections::HashMap;

mod spec;

pub use spec::{unit_quaternion, ObstacleSpec, ShapeSpec};

/// A validated obstacle, ready for queries.
#[derive(Clone)]
pub struct Obstacle {
    /// Id from the request.
    pub id: String,
    shape: SharedShape,
    iso: Isometry3<f64>,
    aabb: Aabb,
    /// A capsule (world segment and radius) that contains the obstacle: a
    /// cheap, tight lower bound for round shapes (exact for balls and
    /// capsules).
    hull: Capsule,
    /// A closed (watertight) mesh: containment counts as collision.
    closed_mesh: bool,
    /// Cylinders, balls and capsules: the closed-form distance instead of GJK.
    primitive: Option<Primitive>,
}

impl std::fmt::Debug for Obstacle {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Obstacle").field("id", &self.id).field("aabb", &self.aabb).finish()
    }
}

impl Obstacle {
    /// The same obstacle seen from another frame: `by` maps the frame its
    /// coordinates are in to the new one (for the search, which runs in the
    /// figure's own frame; docs/method.md, "Placement").
    pub fn placed(&self, by: &Isometry3<f64>) -> Obstacle {
        let iso = by * self.iso;
        let hull = Capsule { a: by * self.hull.a, b: by * self.hull.b, r: self.hull.r };
        let primitive = self.primitive.as_ref().map(|p| p.placed(by));
        Obstacle {
            id: self.id.clone(),
            shape: self.shape.clone(),
            iso,
            aabb: self.shape.compute_aabb(&iso),
            hull,
            closed_mesh: self.closed_mesh,
            primitive,
        }
    }

    /// Signed distance from a limb capsule to this obstacle.
    pub fn distance(&self, cap: &Capsule) -> f64 {
        let d = self.separation(cap);
        if d > -cap.r {
            return d;
        }
        // The axis touches the obstacle: measure how deep (EPA).
        let seg = Segment::new(cap.a, cap.b);
        match query::contact(&self.iso, &*self.shape, &Isometry3::identity(), &seg, 0.0) {
            Ok(Some(c)) => c.dist.min(0.0) - cap.r,
            _ => -cap.r,
        }
    }

    /// [`Obstacle::distance`] without the penetration depth: exact while the
    /// capsule's axis is clear of the obstacle, `-radius` once it touches.
    /// Enough wherever only "closer than clearance?" matters, and it skips
    /// the costly depth computation.
    pub fn separation(&self, cap: &Capsule) -> f64 {
        if let Some(p) = &self.primitive {
            let d = p.segment_distance(&cap.a, &cap.b);
            return if d > 0.0 { d - cap.r } else { -cap.r };
        }
        self.separation_by_gjk(cap)
    }

    /// [`Obstacle::separation`] by parry's general query, for every shape.
    fn separation_by_gjk(&self, cap: &Capsule) -> f64 {
        let seg = Segment::new(cap.a, cap.b);
        // `distance` supports every shape pair used here; an unsupported
        // pair would be a bug, answered conservatively as contact.
        let d = query::distance(&self.iso, &*self.shape, &Isometry3::identity(), &seg).unwrap_or(0.0);
        if d > 0.0 {
            if self.closed_mesh && self.contains(&cap.a) {
                return -d - cap.r;
            }
            return d - cap.r;
        }
        -cap.r
    }

    /// A lower bound of [`Obstacle::distance`] from bounding boxes alone.
    pub fn distance_lower_bound(&self, cap: &Capsule) -> f64 {
        let boxes = aabb_gap(&self.aabb, &cap.aabb());
        if boxes > 0.0 {
            return boxes;
        }
        self.hull.distance(cap).max(0.0)
    }

    /// The point of the obstacle closest to `p` (`p` itself when inside).
    pub fn closest_point(&self, p: &Point3<f64>) -> Point3<f64> {
        if self.closed_mesh && self.contains(p) {
            return *p;
        }
        self.shape.project_point(&self.iso, p, true).point
    }

    /// The point of the obstacle's core (the axis of its bounding capsule:
    /// a cylinder's or capsule's axis, a sphere's centre, a box's long
    /// axis) closest to `p`: a point well inside, from which every direction
    /// leads out through the surface on that side.
    pub fn core_point(&self, p: &Point3<f64>) -> Point3<f64> {
        self.hull.segment_point(p)
    }

    /// First hit of a ray from `origin` along `dir` within `max` metres.
    pub fn cast_ray(&self, origin: &Point3<f64>, dir: &Vector3<f64>, max: f64) -> Option<f64> {
        self.shape.cast_ray(&self.iso, &Ray::new(*origin, *dir), max, true)
    }

    /// How far the obstacle reaches from `from` along the unit vector `u`:
    /// `max (x − from)·u` over its points (its support function). For a
    /// mesh, that of its vertices, i.e. of its convex hull.
    pub fn extent(&self, from: &Point3<f64>, u: &Vector3<f64>) -> f64 {
        if let Some(sm) = self.shape.as_support_map() {
            return (sm.support_point(&self.iso, u) - from).dot(u);
        }
        match self.shape.as_trimesh() {
            Some(mesh) => {
                mesh.vertices().iter().map(|v| (self.iso * v - from).dot(u)).fold(f64::NEG_INFINITY, f64::max)
            }
            // Every shape built here is a support map or a mesh.
            None => (self.aabb.center() - from).dot(u) + self.aabb.half_extents().norm(),
        }
    }

    /// World bounding box: (mins, maxs).
    pub fn bounds(&self) -> (Point3<f64>, Point3<f64>) {
        (self.aabb.mins, self.aabb.maxs)
    }

    /// The obstacle's pose: its local frame in world coordinates.
    pub fn pose(&self) -> Isometry3<f64> {
        self.iso
    }

    /// The obstacle's surface as triangles in its local frame (see
    /// [`Obstacle::pose`]), counter-clockwise seen from outside: for
    /// drawing and export, never for queries. Round shapes are divided into
    /// `segments` around their axis (at least 3) and half as many from pole
    /// to pole, so the facets lie inside the true surface; a convex obstacle
    /// is the hull parry computed, a mesh its own triangles.
    pub fn surface(&self, segments: u32) -> (Vec<Point3<f64>>, Vec<[u32; 3]>) {
        let n = segments.max(3);
        let rings = (n / 2).max(2);
        if let Some(b) = self.shape.as_ball() {
            b.to_trimesh(n, rings)
        } else if let Some(c) = self.shape.as_cylinder() {
            c.to_trimesh(n)
        } else if let Some(c) = self.shape.as_cuboid() {
            c.to_trimesh()
        } else if let Some(c) = self.shape.as_capsule() {
            c.to_trimesh(n, rings)
        } else if let Some(c) = self.shape.as_convex_polyhedron() {
            c.to_trimesh()
        } else if let Some(m) = self.shape.as_trimesh() {
            (m.vertices().to_vec(), m.indices().to_vec())
        } else {
            // Every shape `build_shape` makes is one of the above.
            unreachable!("obstacle shapes are balls, cylinders, boxes, capsules, hulls or meshes")
        }
    }

    /// Point-in-mesh by ray parity: odd crossings of a ray from `p` mean inside.
    fn contains(&self, p: &Point3<f64>) -> bool {
        if !self.aabb.contains_local_point(p) {
            return false;
        }
        let Some(mesh) = self.shape.as_trimesh() else {
            return false;
        };
        let local = self.iso.inverse_transform_point(p);
        // An irrational-looking direction makes hitting an edge or vertex
        // exactly (double counting) a measure-zero event.
        let dir = Vector3::new(0.577_215_664_9, 0.316_227_766_0, 0.752_688_172_0).normalize();
        let ray = Ray::new(local, dir);
        let crossings =
            mesh.triangles().filter(|t| t.cast_local_ray(&ray, f64::MAX, false).is_some_and(|toi| toi > 0.0)).count();
        crossings % 2 == 1
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    pub(super) fn obstacle(json: &str) -> Obstacle {
        let spec: ObstacleSpec = serde_json::from_str(json).unwrap();
        Obstacle::from_specs(&[spec], &Limits::default()).unwrap().remove(0)
    }

    fn cap(a: [f64; 3], b: [f64; 3], r: f64) -> Capsule {
        Capsule { a: Point3::from(a), b: Point3::from(b), r }
    }

    #[test]
    fn capsule_to_cylinder_distance_closed_form() {
        // Cylinder of radius 0.04 along Y at the origin; a vertical capsule
        // at x = 0.2 with radius 0.05: gap = 0.2 − 0.04 − 0.05.
        let o =
            obstacle(r#"{"id":"c","shape":{"type":"cylinder","radius":0.04,"half_height":0.5},"position":[0,0,0]}"#);
        let d = o.distance(&cap([0.2, -0.1, 0.0], [0.2, 0.1, 0.0], 0.05));
        assert!((d - 0.11).abs() < 1e-9, "{d}");
        // Penetration is negative: capsule axis 0.01 from the surface inside.
        let d = o.distance(&cap([0.03, -0.1, 0.0], [0.03, 0.1, 0.0], 0.05));
        assert!(d < -0.05 && d > -0.1, "{d}");
        let lb = o.distance_lower_bound(&cap([0.2, -0.1, 0.0], [0.2, 0.1, 0.0], 0.05));
        assert!(lb <= 0.11 + 1e-12 && lb > 0.1, "tight for a cylinder's side: {lb}");
    }

    #[test]
    fn lower_bounds_never_exceed_the_distance() {
        let shapes = [
            r#"{"id":"a","shape":{"type":"cylinder","radius":0.04,"half_height":0.3},"position":[0.1,0.2,0.3],"rotation":[0.3,0.1,0.2,0.927]}"#,
            r#"{"id":"a","shape":{"type":"box","half_extents":[0.3,0.05,0.1]},"position":[0,0.1,0],"rotation":[0,0.38268343,0,0.92387953]}"#,
            r#"{"id":"a","shape":{"type":"sphere","radius":0.1},"position":[0,0,0.2]}"#,
            r#"{"id":"a","shape":{"type":"capsule","radius":0.05,"half_height":0.2},"position":[0,0,0]}"#,
            r#"{"id":"a","shape":{"type":"convex","points":[[0,0,0],[0.2,0,0],[0,0.3,0],[0,0,0.1],[0.1,0.1,0.1]]},"position":[0,0,0]}"#,
        ];
        let mut seed = 7u64;
        let mut rnd = || {
            seed ^= seed << 13;
            seed ^= seed >> 7;
            seed ^= seed << 17;
            (seed >> 11) as f64 / (1u64 << 53) as f64 - 0.5
        };
        for json in shapes {
            let o = obstacle(json);
            for _ in 0..500 {
                let c = cap([rnd(), rnd(), rnd()], [rnd(), rnd(), rnd()], 0.03);
                let (lb, d) = (o.distance_lower_bound(&c), o.distance(&c));
                assert!(lb <= d.max(0.0) + 1e-9, "{json}: bound {lb} > distance {d}");
            }
        }
    }

    #[test]
    fn rotated_box_uses_xyzw_quaternion() {
        // 90° about Z turns a box long in X (half 0.5) into one long in Y.
        let h = std::f64::consts::FRAC_PI_4;
        let o = obstacle(&format!(
            r#"{{"id":"b","shape":{{"type":"box","half_extents":[0.5,0.05,0.05]}},"position":[0,0,0],"rotation":[0,0,{},{}]}}"#,
            h.sin(),
            h.cos()
        ));
        // A point-like capsule at y = 0.4 is inside after rotation.
        assert!(o.distance(&cap([0.0, 0.4, 0.0], [0.0, 0.4, 0.0], 0.001)) < 0.0);
        assert!(o.distance(&cap([0.4, 0.0, 0.0], [0.4, 0.0, 0.0], 0.001)) > 0.3);
    }

    #[test]
    fn capsule_capsule_matches_closed_form() {
        let a = cap([0.0, 0.0, 0.0], [1.0, 0.0, 0.0], 0.1);
        let b = cap([0.5, 0.5, -1.0], [0.5, 0.5, 1.0], 0.2);
        assert!((a.distance(&b) - (0.5 - 0.3)).abs() < 1e-12);
    }

    fn cube_mesh() -> String {
        r#"{"id":"m","position":[0,0,0],"shape":{"type":"mesh",
          "vertices":[[-1,-1,-1],[1,-1,-1],[1,1,-1],[-1,1,-1],[-1,-1,1],[1,-1,1],[1,1,1],[-1,1,1]],
          "indices":[[0,2,1],[0,3,2],[4,5,6],[4,6,7],[0,1,5],[0,5,4],[2,3,7],[2,7,6],[1,2,6],[1,6,5],[0,4,7],[0,7,3]]}}"#
            .to_string()
    }

    #[test]
    fn limb_wholly_inside_a_closed_mesh_collides() {
        let o = obstacle(&cube_mesh());
        assert!(o.closed_mesh);
        let inside = cap([-0.2, 0.0, 0.0], [0.2, 0.0, 0.0], 0.05);
        assert!(o.distance(&inside) < 0.0);
        let outside = cap([2.0, 0.0, 0.0], [2.5, 0.0, 0.0], 0.05);
        assert!((o.distance(&outside) - 0.95).abs() < 1e-9);
    }

    /// How far parry's GJK distance strays from the exact one (metres).
    const GJK_ACCURACY: f64 = 2e-5;

    proptest::proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig { cases: 2000, .. Default::default() })]
        /// The closed forms and parry agree on the separation of a limb
        /// from a cylinder, ball or capsule, rotated and placed at random:
        /// to 1e-12 m for balls (parry's ball query is exact too), and to
        /// [`GJK_ACCURACY`] for the others, the accuracy of parry's GJK
        /// itself — on capsules, where the closed form *is* parry's exact
        /// segment–segment routine, GJK is off by up to 1.1e-5 m (60,000
        /// random cases). Against an exact, independent reference the
        /// cylinder's closed form agrees to 1e-9 m (`closed_form` tests).
        #[test]
        fn closed_form_separation_agrees_with_gjk(
            kind in 0usize..3,
            radius in 0.01..0.4f64,
            half_height in 0.01..0.8f64,
            position in proptest::array::uniform3(-0.5..0.5f64),
            axis in proptest::array::uniform3(-1.0..1.0f64),
            angle in 0.0..3.2f64,
            a in proptest::array::uniform3(-1.2..1.2f64),
            b in proptest::array::uniform3(-1.2..1.2f64),
            r in 0.0..0.1f64,
        ) {
            let shape = match kind {
                0 => format!(r#"{{"type":"cylinder","radius":{radius},"half_height":{half_height}}}"#),
                1 => format!(r#"{{"type":"sphere","radius":{radius}}}"#),
                _ => format!(r#"{{"type":"capsule","radius":{radius},"half_height":{half_height}}}"#),
            };
            let q = UnitQuaternion::from_scaled_axis(Vector3::from(axis).normalize() * angle);
            let q = q.quaternion();
            let json = format!(
                r#"{{"id":"o","shape":{shape},"position":{position:?},"rotation":[{},{},{},{}]}}"#,
                q.i, q.j, q.k, q.w
            );
            let o = obstacle(&json);
            proptest::prop_assert!(o.primitive.is_some());
            let c = cap(a, b, r);
            let closed = o.separation(&c);
            let gjk = o.separation_by_gjk(&c);
            let tolerance = if kind == 1 { 1e-12 } else { GJK_ACCURACY };
            proptest::prop_assert!((closed - gjk).abs() <= tolerance, "closed form {closed} vs GJK {gjk}");
        }
    }
}
