//! The oracle's geometry (see the parent module): obstacles as parry
//! shapes, limbs as capsules.

use super::*;

// ---------------------------------------------------------------------------
// Geometry: obstacles as parry shapes, limbs as capsules
// ---------------------------------------------------------------------------
//
// The hot loops run millions of small vector operations in a debug build,
// so points are plain `[f64; 3]` here; parry answers the exact questions.

pub(super) type V3 = [f64; 3];

pub(super) fn sub(a: &V3, b: &V3) -> V3 {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

pub(super) fn dot(a: &V3, b: &V3) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

pub(super) fn norm(a: &V3) -> f64 {
    dot(a, a).sqrt()
}

pub(super) fn along(p: &V3, d: &V3, s: f64) -> V3 {
    [p[0] + d[0] * s, p[1] + d[1] * s, p[2] + d[2] * s]
}

pub(super) fn v3(p: &Point3<f64>) -> V3 {
    [p.x, p.y, p.z]
}

pub(super) fn point(p: &V3) -> Point3<f64> {
    Point3::new(p[0], p[1], p[2])
}

/// Closest points of segments `p1q1` and `p2q2`: their distance and the
/// parameter `s` of the closest point on the first (clamped; Ericson,
/// Real-Time Collision Detection, 5.1.9).
pub(super) fn segment_closest(p1: &V3, q1: &V3, p2: &V3, q2: &V3) -> (f64, f64) {
    let (d1, d2, r) = (sub(q1, p1), sub(q2, p2), sub(p1, p2));
    let (a, e, f) = (dot(&d1, &d1), dot(&d2, &d2), dot(&d2, &r));
    let tiny = 1e-18;
    let (s, t);
    if a <= tiny && e <= tiny {
        return (norm(&r), 0.0);
    }
    if a <= tiny {
        s = 0.0;
        t = (f / e).clamp(0.0, 1.0);
    } else {
        let c = dot(&d1, &r);
        if e <= tiny {
            t = 0.0;
            s = (-c / a).clamp(0.0, 1.0);
        } else {
            let b = dot(&d1, &d2);
            let denom = a * e - b * b;
            let s0 = if denom > 1e-12 * a * e { ((b * f - c * e) / denom).clamp(0.0, 1.0) } else { 0.0 };
            let t0 = (b * s0 + f) / e;
            if t0 < 0.0 {
                t = 0.0;
                s = (-c / a).clamp(0.0, 1.0);
            } else if t0 > 1.0 {
                t = 1.0;
                s = ((b - c) / a).clamp(0.0, 1.0);
            } else {
                t = t0;
                s = s0;
            }
        }
    }
    (norm(&sub(&along(p1, &d1, s), &along(p2, &d2, t))), s)
}

/// A limb's capsule in world coordinates: the segment `start → end` of its
/// carrying joint's frame, and its radius.
#[derive(Clone, Copy, Debug)]
pub(super) struct Limb {
    pub(super) a: V3,
    pub(super) b: V3,
    pub(super) r: f64,
    /// Half the segment's length: with the radius, the reach of its
    /// bounding sphere about the segment's middle.
    pub(super) h: f64,
}

pub(super) fn limb(sk: &Skeleton, frames: &Frames, l: LimbId) -> Limb {
    let limb = &sk.limbs[l];
    let (a, b) = (v3(&frames.point(limb.joint, &limb.start)), v3(&frames.point(limb.joint, &limb.end)));
    Limb { a, b, r: limb.radius, h: 0.5 * norm(&sub(&b, &a)) }
}

/// Capsule distance of two limbs: that of their segments less both radii.
pub(super) fn limbs_distance(x: &Limb, y: &Limb) -> f64 {
    segment_closest(&x.a, &x.b, &y.a, &y.b).0 - x.r - y.r
}

/// Whether two limbs keep `clearance` apart (touching never does).
pub(super) fn limbs_clear(x: &Limb, y: &Limb, clearance: f64) -> bool {
    // Bounding spheres first: most pairs are far apart.
    let (cx, cy) = (along(&x.a, &sub(&x.b, &x.a), 0.5), along(&y.a, &sub(&y.b, &y.a), 0.5));
    let reach = x.h + x.r + y.h + y.r + clearance.max(1e-12);
    let gap = sub(&cx, &cy);
    if dot(&gap, &gap) >= reach * reach {
        return true;
    }
    let d = limbs_distance(x, y);
    d > 0.0 && d >= clearance
}

pub(super) struct Obstacle {
    pub(super) id: String,
    pub(super) shape: Box<dyn Shape>,
    pub(super) iso: Isometry3<f64>,
    /// A world segment and radius whose capsule contains the obstacle:
    /// cheap lower bounds on distances.
    pub(super) hull: (V3, V3, f64),
    /// A closed (watertight) triangle mesh, as triangles in world
    /// coordinates: a limb wholly inside it collides (docs/contract.md
    /// §2.5), which parry's distance to its surface does not say.
    pub(super) closed_mesh: Option<Vec<[V3; 3]>>,
}

impl Obstacle {
    /// Exact distance from a limb (0 when they intersect), by parry.
    pub(super) fn distance(&self, c: &Limb) -> f64 {
        let cap = Capsule::new(point(&c.a), point(&c.b), c.r);
        let d = query::distance(&Isometry3::identity(), &cap, &self.iso, self.shape.as_ref())
            .expect("supported shape pair");
        // Clear of a closed mesh's surface, the limb is wholly outside or
        // wholly inside; inside is a collision.
        if d > 0.0 && self.inside(&c.a) {
            return 0.0;
        }
        d
    }

    /// Whether `p` is inside the closed mesh (never for other shapes): odd
    /// crossings of a ray from it (Möller–Trumbore against every triangle),
    /// along a direction no face or edge of a test mesh lines up with.
    pub(super) fn inside(&self, p: &V3) -> bool {
        let Some(tris) = &self.closed_mesh else {
            return false;
        };
        let dir = [0.371_390_676, 0.557_086_014, 0.742_781_353];
        let mut crossings = 0;
        for [v0, v1, v2] in tris {
            let (e1, e2) = (sub(v1, v0), sub(v2, v0));
            let h = cross(&dir, &e2);
            let det = dot(&e1, &h);
            if det.abs() < 1e-15 {
                continue;
            }
            let s = sub(p, v0);
            let u = dot(&s, &h) / det;
            let q = cross(&s, &e1);
            let v = dot(&dir, &q) / det;
            let t = dot(&e2, &q) / det;
            if (0.0..=1.0).contains(&u) && v >= 0.0 && u + v <= 1.0 && t > 0.0 {
                crossings += 1;
            }
        }
        crossings % 2 == 1
    }

    /// A lower and an upper bound of [`Obstacle::distance`] (the upper one
    /// negative when they surely intersect): the distance to the hull, and
    /// the distance to one point of the obstacle.
    pub(super) fn distance_bounds(&self, c: &Limb) -> (f64, f64) {
        let (d, s) = segment_closest(&c.a, &c.b, &self.hull.0, &self.hull.1);
        let x = along(&c.a, &sub(&c.b, &c.a), s);
        let y = v3(&self.closest_point(&x));
        (d - c.r - self.hull.2, norm(&sub(&x, &y)) - c.r)
    }

    /// The point of the obstacle closest to `p` (`p` itself when inside).
    pub(super) fn closest_point(&self, p: &V3) -> Point3<f64> {
        if self.inside(p) {
            return point(p);
        }
        self.shape.project_point(&self.iso, &point(p), true).point
    }

    /// Whether a limb keeps `clearance` from the obstacle (touching never does).
    pub(super) fn clear(&self, c: &Limb, clearance: f64) -> bool {
        let (lo, hi) = self.distance_bounds(c);
        if lo >= clearance.max(1e-12) {
            return true;
        }
        if hi < clearance {
            return false;
        }
        let d = self.distance(c);
        d > 0.0 && d >= clearance
    }

    /// Whether a limb comes within `proximity` of the obstacle.
    pub(super) fn within(&self, c: &Limb, proximity: f64) -> bool {
        let (lo, hi) = self.distance_bounds(c);
        if lo > proximity {
            return false;
        }
        hi <= proximity || self.distance(c) <= proximity
    }
}

pub(super) fn obstacles(req: &Value) -> Vec<Obstacle> {
    let mut out = Vec::new();
    for o in req["obstacles"].as_array().map(|a| a.as_slice()).unwrap_or(&[]) {
        let f = |v: &Value| v.as_f64().expect("a number");
        let p = &o["position"];
        let position = Translation3::new(f(&p[0]), f(&p[1]), f(&p[2]));
        let rotation = match o.get("rotation") {
            Some(r) if !r.is_null() => {
                UnitQuaternion::from_quaternion(Quaternion::new(f(&r[3]), f(&r[0]), f(&r[1]), f(&r[2])))
            }
            _ => UnitQuaternion::identity(),
        };
        let iso = Isometry3::from_parts(position, rotation);
        let s = &o["shape"];
        let axis = |h: f64| (v3(&(iso * Point3::new(0.0, -h, 0.0))), v3(&(iso * Point3::new(0.0, h, 0.0))));
        let centre = v3(&(iso * Point3::origin()));
        let local = |p: &Value| Point3::new(f(&p[0]), f(&p[1]), f(&p[2]));
        let mut closed_mesh = None;
        let (shape, hull): (Box<dyn Shape>, _) = match s["type"].as_str().expect("shape type") {
            "cylinder" => {
                let (r, h) = (f(&s["radius"]), f(&s["half_height"]));
                let (a, b) = axis(h);
                (Box::new(Cylinder::new(h, r)), (a, b, r))
            }
            "capsule" => {
                let (r, h) = (f(&s["radius"]), f(&s["half_height"]));
                let (a, b) = axis(h);
                (Box::new(Capsule::new_y(h, r)), (a, b, r))
            }
            "sphere" => {
                let r = f(&s["radius"]);
                (Box::new(Ball::new(r)), (centre, centre, r))
            }
            "box" => {
                let h = &s["half_extents"];
                let he = Vector3::new(f(&h[0]), f(&h[1]), f(&h[2]));
                (Box::new(Cuboid::new(he)), (centre, centre, he.norm()))
            }
            "convex" => {
                let pts: Vec<Point3<f64>> = s["points"].as_array().expect("points").iter().map(local).collect();
                let (c, r) = bounding_ball(&pts.iter().map(|p| v3(&(iso * p))).collect::<Vec<_>>());
                let hull = ConvexPolyhedron::from_convex_hull(&pts).expect("a convex hull with volume");
                (Box::new(hull), (c, c, r))
            }
            "mesh" => {
                let vertices: Vec<Point3<f64>> =
                    s["vertices"].as_array().expect("vertices").iter().map(local).collect();
                let indices: Vec<[u32; 3]> = s["indices"]
                    .as_array()
                    .expect("indices")
                    .iter()
                    .map(|t| [0, 1, 2].map(|k| t[k].as_u64().expect("an index") as u32))
                    .collect();
                let world: Vec<V3> = vertices.iter().map(|p| v3(&(iso * p))).collect();
                let (c, r) = bounding_ball(&world);
                closed_mesh = is_closed(&indices)
                    .then(|| indices.iter().map(|t| t.map(|i| world[i as usize])).collect::<Vec<_>>());
                (Box::new(TriMesh::new(vertices, indices).expect("a valid mesh")), (c, c, r))
            }
            other => panic!("the oracle does not model obstacle shape '{other}'"),
        };
        out.push(Obstacle { id: o["id"].as_str().expect("id").to_string(), shape, iso, hull, closed_mesh });
    }
    out
}

/// A ball containing the points: their centroid, and the largest distance
/// from it.
pub(super) fn bounding_ball(points: &[V3]) -> (V3, f64) {
    let n = points.len() as f64;
    let c = points.iter().fold([0.0; 3], |acc, p| [acc[0] + p[0] / n, acc[1] + p[1] / n, acc[2] + p[2] / n]);
    let r = points.iter().map(|p| norm(&sub(p, &c))).fold(0.0, f64::max);
    (c, r * (1.0 + 1e-12) + 1e-12)
}

/// Whether every edge of the triangles is shared by exactly two of them.
pub(super) fn is_closed(indices: &[[u32; 3]]) -> bool {
    let mut edges: HashMap<(u32, u32), usize> = HashMap::new();
    for t in indices {
        for k in 0..3 {
            let (a, b) = (t[k], t[(k + 1) % 3]);
            *edges.entry((a.min(b), a.max(b))).or_default() += 1;
        }
    }
    edges.values().all(|&n| n == 2)
}
