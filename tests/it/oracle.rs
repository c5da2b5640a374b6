//! Oracle for the choice of via posture (paper section 4.2; docs/contract.md
//! §3 steps 5–7): for every correction the planner makes against an
//! obstacle — on the example scenes (`examples/*.json`) and on the
//! generated scenes of `tests/data/oracle_scenes/` (both arms, hand and
//! elbow tasks, every obstacle shape, rotated obstacles, two obstacles,
//! three keyframes, divergence limits, other `frames`, clearance and
//! proximity, and an inline second skeleton; `generate.py` there writes
//! them and says what each covers) — a brute-force search over the
//! corrected arm's four model DOFs finds the most stable valid posture —
//! the smallest divergence θ between the mobility ellipsoid's preferred
//! axis (or plane) at the task point and the direction from it to the
//! obstacle — and the planner's choice must come within 1° of it. With
//! `options.divergence_limit_deg` L the planner may stop at any valid
//! posture at or under L (contract §3 step 7), so there it must come within
//! 1° of the larger of L and the oracle's best.
//!
//! Every generated scene collides at first (it has a correction against an
//! obstacle) and must end `collision_free` within 1° of the oracle, except
//! those listed in [`KNOWN_SHORT`] with their reason. The examples run with
//! every test run; the generated scenes take two minutes and run with
//! `--ignored`. That the scenes are solvable is the
//! oracle's to show, not the planner's: [`oracle_chain`] corrects each with
//! the oracle's own via postures — the planner's detection and continuous
//! verification find the collision (nothing inserted by the planner), the
//! oracle's search the posture, with the planner's 10% path margin so the
//! verification can certify it — and one via keyframe per collision must
//! leave the scene collision-free.
//!
//! The oracle is deliberately independent of the planner's candidate
//! generator (`core::candidates`): it uses only the model — the skeleton,
//! forward kinematics, the spline and the mobility functions — and
//! measures distances with parry shapes built here from the request.
//!
//! Validity of a posture q for correction k at time T on arm A against
//! obstacle O with task point P (the contract the planner follows):
//! - q is q*, the spline of the keyframes in force when the correction was
//!   made (the input keyframes and those inserted by corrections before k)
//!   evaluated at T, with only A's four model DOFs changed;
//! - (limits) each model DOF within its limits;
//! - (static clearance) every limb of A at least `clearance` from every
//!   obstacle and, with `self_collision`, from the other limb of every
//!   self-collision pair it is in (a pair of two arms' limbs is listed once,
//!   from the lower-indexed limb, so both sides count);
//! - (proximity) the task limb (upper arm for the elbow task, hand-point
//!   limb for the hand task) within `proximity` of O;
//! - (path) with q inserted at T (or, where a keyframe already stands
//!   within 1e-3 of the span of T, replacing its arm-A DOFs), the
//!   re-interpolated motion, sampled at 160 even steps on each side of T up
//!   to its neighbouring keyframes, keeps every limb of A clear of O and
//!   brings no new collision (arm-A limb and another obstacle, or a
//!   self-collision pair) that the motion without q did not have at the
//!   same time; and between those keyframes no model DOF of A leaves its
//!   limits by more than it did without q (docs/method.md §5, "Validity",
//!   a rule of the planner's rewrite).
//!
//! θ(q) is the divergence between the mobility at P and the direction from
//! P to the point of O closest to it.
//!
//! The search: a full grid of every DOF's limits at steps of at most 10°,
//! statically valid postures ranked by θ; refinement from 24 of the most
//! stable grid cells whatever their path and 8 of the most stable whose
//! path is clear (each set with task points 2 cm apart), then from up to 12
//! more stable than the best found so far: a 9⁴ lattice at a quarter of the
//! grid step reaching the neighbouring cells, then 3⁴ lattices halving down
//! to 0.5°. Everything weighed is ranked by θ and path-checked in that
//! order until one passes. Valid postures can lie in pockets 2–3° wide
//! between postures that touch O and postures whose path sweeps through it
//! (on l_elbow_cylinder_oblique the optimum, 21.6°, is in one, next to
//! 64° outside): the quarter-step lattice and the seeds spread by task
//! point are there for them (a half-step lattice and the six best cells as
//! seeds missed it, and optima by up to 5° elsewhere). Against a reference
//! run on the same planner build (a 6° grid, 48 + 16 + 24 seeds, steps down
//! to 0.25°: 3.7 times as long), the 47 corrections' answers differ by at
//! most 0.43° and the oracle's own corrections of the 37 generated scenes
//! (below) by at most 0.38°; the reference itself is up to 0.5° worse in
//! places. (Before the second round, two later corrections after a via
//! point whose path crossed the obstacle were 2.3° and 2.7° above it.)
//! Every posture the oracle reports passes the full check, so a miss of
//! the search can only make it lenient, never fail a planner that is right.
//!
//! Cost, inside a few minutes of a debug build: the corrections are
//! searched on two threads; cheap rejections first (a whole shoulder cell
//! at once where the upper arm collides or the task limb cannot reach O;
//! hull bounds before exact parry distances; a path check starts at the
//! samples where the last ones failed); and a plain-arithmetic transcription
//! of the mobility equations for ranking (see [`fast_theta`]), spot-checked
//! against the library's; every θ reported or compared is the library's.
//!
//! Asserted, per correction: the planner's selection is valid by the rules
//! above; its reported divergence is within 1° of the oracle's best (or of
//! the divergence limit, as above); and,
//! as self-checks, the oracle's θ of the planner's selection equals the
//! reported one to 1e-9 (the oracle rebuilt the same q*), the oracle's best
//! passes the same full check, and a valid selection of the planner is not
//! more than 1° better than the oracle's best (the search missed nothing).

// Matrix arithmetic reads best with index loops.
#![allow(clippy::needless_range_loop)]

use nalgebra::{Isometry3, Point3, Quaternion, Translation3, UnitQuaternion, Vector3};
use parry3d_f64::query;
use parry3d_f64::shape::{Ball, Capsule, ConvexPolyhedron, Cuboid, Cylinder, Shape, TriMesh};
use serde_json::Value;
use std::collections::HashMap;
use std::fmt::Write as _;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Instant;
use viapoint::api::Engine;
use viapoint::core::kinematics::{forward, forward_subtree, Frames};
use viapoint::core::limits::Limits;
use viapoint::core::mobility::{classify, divergence, mobility, Ellipsoid, TaskPoint, PINV_RELATIVE_CUTOFF};
use viapoint::core::scene::{DEFAULT_CLEARANCE, DEFAULT_PROXIMITY};
use viapoint::core::skeleton::{builtin, Arm, Skeleton, SkeletonSpec};
use viapoint::core::spline::Spline;

/// The planner's selection may be this much less stable than the oracle's.
const TOLERANCE_DEG: f64 = 1.0;

/// The oracle's own accuracy: a valid posture of the planner more stable
/// than the oracle's best by more than this means the search missed it.
const ORACLE_ACCURACY_DEG: f64 = 1.0;
/// Coarse grid: at most this many degrees between neighbouring values.
const GRID_STEP_DEG: f64 = 10.0;
/// Refinement halves the step from the grid's down to at most this.
const FINEST_STEP_DEG: f64 = 0.5;
/// Refinement's first lattice reaches a grid step either side of its seed
/// at this fraction of it: valid pockets two or three degrees wide between
/// grid points are found there (a half-step lattice missed one of 2.5°).
const FIRST_LATTICE_DIVISIONS: usize = 4;
const FIRST_LATTICE_REACH: usize = 4;
/// Refinement starts from this many of the most stable grid cells, at most
/// one per neighbourhood,
const REFINE_SEEDS: usize = 24;
/// and from this many of the most stable whose path is clear, found among
/// at most this many path-checked cells.
const CLEAR_SEEDS: usize = 8;
const CLEAR_SEED_CHECKS: usize = 4000;
/// Seeds of each kind have their task points at least this far apart.
const SEED_SEPARATION_M: f64 = 0.02;
/// The second round of refinement: at most this many seeds, among the
/// postures at least this much more stable than the first round's best,
/// looked for among this many of the most stable.
const SECOND_ROUND_SEEDS: usize = 12;
const SECOND_ROUND_GAIN_DEG: f64 = 0.25;
const SECOND_ROUND_SCAN: usize = 20_000;
/// Even samples of the path check on each side of T. Between two samples
/// a limb passing an obstacle comes closer than at either by about
/// (v·h)²/(8R) (speed v, sample step h, R the radius of the limb and the
/// obstacle's curve): with 40 samples that was up to a millimetre in the
/// generated scenes, with 160 it is under 0.1 mm.
const PATH_SAMPLES_PER_SIDE: usize = 160;
/// The planner's own margin on the path away from T (docs/method.md §5,
/// "Validity"), for [`oracle_chain`] only.
const PLANNER_PATH_MARGIN: f64 = 0.1;
/// A keyframe this close to T (as a fraction of the animation's span) is
/// the same instant: the correction replaces its arm DOFs.
const SAME_TIME_FRACTION: f64 = 1e-3;
/// Every this many statically valid postures, the fast θ is compared with
/// the library's.
const FAST_THETA_CHECK: usize = 50;
/// The two θ must agree to this, degrees. Near θ = 0 each is the arc
/// cosine of a cosine within an ulp or two of 1, which alone moves it by
/// √(2·2⁻⁵²) rad ≈ 1e-6° (seen: 0 against 1.5e-6°); elsewhere they agree
/// to 1e-8°.
const FAST_THETA_TOLERANCE_DEG: f64 = 1e-5;
/// Slack on DOF limits and on "unchanged" DOFs, degrees (rounding only).
const ANGLE_SLACK_DEG: f64 = 1e-9;

fn examples_dir() -> String {
    format!("{}/examples", env!("CARGO_MANIFEST_DIR"))
}

// ---------------------------------------------------------------------------
// Geometry: obstacles as parry shapes, limbs as capsules
// ---------------------------------------------------------------------------
//
// The hot loops run millions of small vector operations in a debug build,
// so points are plain `[f64; 3]` here; parry answers the exact questions.

type V3 = [f64; 3];

fn sub(a: &V3, b: &V3) -> V3 {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

fn dot(a: &V3, b: &V3) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

fn norm(a: &V3) -> f64 {
    dot(a, a).sqrt()
}

fn along(p: &V3, d: &V3, s: f64) -> V3 {
    [p[0] + d[0] * s, p[1] + d[1] * s, p[2] + d[2] * s]
}

fn v3(p: &Point3<f64>) -> V3 {
    [p.x, p.y, p.z]
}

fn point(p: &V3) -> Point3<f64> {
    Point3::new(p[0], p[1], p[2])
}

/// Closest points of segments `p1q1` and `p2q2`: their distance and the
/// parameter `s` of the closest point on the first (clamped; Ericson,
/// Real-Time Collision Detection, 5.1.9).
fn segment_closest(p1: &V3, q1: &V3, p2: &V3, q2: &V3) -> (f64, f64) {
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
struct Limb {
    a: V3,
    b: V3,
    r: f64,
    /// Half the segment's length: with the radius, the reach of its
    /// bounding sphere about the segment's middle.
    h: f64,
}

fn limb(sk: &Skeleton, frames: &Frames, l: usize) -> Limb {
    let limb = &sk.limbs[l];
    let (a, b) = (v3(&frames.point(limb.joint, &limb.start)), v3(&frames.point(limb.joint, &limb.end)));
    Limb { a, b, r: limb.radius, h: 0.5 * norm(&sub(&b, &a)) }
}

/// Capsule distance of two limbs: that of their segments less both radii.
fn limbs_distance(x: &Limb, y: &Limb) -> f64 {
    segment_closest(&x.a, &x.b, &y.a, &y.b).0 - x.r - y.r
}

/// Whether two limbs keep `clearance` apart (touching never does).
fn limbs_clear(x: &Limb, y: &Limb, clearance: f64) -> bool {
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

struct Obstacle {
    id: String,
    shape: Box<dyn Shape>,
    iso: Isometry3<f64>,
    /// A world segment and radius whose capsule contains the obstacle:
    /// cheap lower bounds on distances.
    hull: (V3, V3, f64),
    /// A closed (watertight) triangle mesh, as triangles in world
    /// coordinates: a limb wholly inside it collides (docs/contract.md
    /// §2.5), which parry's distance to its surface does not say.
    closed_mesh: Option<Vec<[V3; 3]>>,
}

impl Obstacle {
    /// Exact distance from a limb (0 when they intersect), by parry.
    fn distance(&self, c: &Limb) -> f64 {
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
    fn inside(&self, p: &V3) -> bool {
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
    fn distance_bounds(&self, c: &Limb) -> (f64, f64) {
        let (d, s) = segment_closest(&c.a, &c.b, &self.hull.0, &self.hull.1);
        let x = along(&c.a, &sub(&c.b, &c.a), s);
        let y = v3(&self.closest_point(&x));
        (d - c.r - self.hull.2, norm(&sub(&x, &y)) - c.r)
    }

    /// The point of the obstacle closest to `p` (`p` itself when inside).
    fn closest_point(&self, p: &V3) -> Point3<f64> {
        if self.inside(p) {
            return point(p);
        }
        self.shape.project_point(&self.iso, &point(p), true).point
    }

    /// Whether a limb keeps `clearance` from the obstacle (touching never does).
    fn clear(&self, c: &Limb, clearance: f64) -> bool {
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
    fn within(&self, c: &Limb, proximity: f64) -> bool {
        let (lo, hi) = self.distance_bounds(c);
        if lo > proximity {
            return false;
        }
        hi <= proximity || self.distance(c) <= proximity
    }
}

fn obstacles(req: &Value) -> Vec<Obstacle> {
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
fn bounding_ball(points: &[V3]) -> (V3, f64) {
    let n = points.len() as f64;
    let c = points.iter().fold([0.0; 3], |acc, p| [acc[0] + p[0] / n, acc[1] + p[1] / n, acc[2] + p[2] / n]);
    let r = points.iter().map(|p| norm(&sub(p, &c))).fold(0.0, f64::max);
    (c, r * (1.0 + 1e-12) + 1e-12)
}

/// Whether every edge of the triangles is shared by exactly two of them.
fn is_closed(indices: &[[u32; 3]]) -> bool {
    let mut edges: HashMap<(u32, u32), usize> = HashMap::new();
    for t in indices {
        for k in 0..3 {
            let (a, b) = (t[k], t[(k + 1) % 3]);
            *edges.entry((a.min(b), a.max(b))).or_default() += 1;
        }
    }
    edges.values().all(|&n| n == 2)
}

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
fn symmetric_eigen<const N: usize>(mut a: [[f64; N]; N]) -> ([f64; N], [[f64; N]; N]) {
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

fn cross(a: &V3, b: &V3) -> V3 {
    [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
}

/// `p` turned by `angle` radians about the line through `o` along the unit `u`
/// (Rodrigues).
fn rotate_about(p: &V3, o: &V3, u: &V3, angle: f64) -> V3 {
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
struct FastModel {
    /// Per model DOF: the joint that owns it.
    owners: [usize; 4],
    limbs: Vec<FastLimb>,
    /// Which model DOFs move the task point.
    moves_point: [bool; 4],
}

impl FastModel {
    fn new(sk: &Skeleton, arm: &Arm, dofs: &[usize; 4], task: TaskPoint) -> Self {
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
struct FastLimb {
    /// Carrying joint.
    joint: usize,
    mass: f64,
    /// Centre of mass and inertia tensor about it, carrying joint's frame.
    com: Point3<f64>,
    inertia: [[f64; 3]; 3],
    /// Which model DOFs move it.
    moved: [bool; 4],
}

/// The rotation matrix of a unit quaternion.
fn rotation_matrix(q: &UnitQuaternion<f64>) -> [[f64; 3]; 3] {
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
fn well_conditioned_inverse(a: &[[f64; 4]; 4]) -> Option<[[f64; 4]; 4]> {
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
fn fast_theta(p: &Problem, f: &Frames) -> f64 {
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

// ---------------------------------------------------------------------------
// Poses and keyframes from the JSON
// ---------------------------------------------------------------------------

/// Writes a pose object `{joint: [deg, ..]}` into a pose vector.
fn write_pose(sk: &Skeleton, pose: &Value, q: &mut [f64]) {
    for (name, angles) in pose.as_object().expect("pose object") {
        let j = &sk.joints[sk.joint_index(name).unwrap_or_else(|| panic!("unknown joint {name}"))];
        for (i, a) in angles.as_array().expect("angles").iter().enumerate() {
            q[j.first_dof + i] = a.as_f64().expect("angle");
        }
    }
}

fn keyframe(sk: &Skeleton, k: &Value) -> (f64, Vec<f64>) {
    let mut q = vec![0.0; sk.dof_count];
    write_pose(sk, &k["pose"], &mut q);
    (k["time"].as_f64().expect("time"), q)
}

fn spline(keys: &[(f64, Vec<f64>)]) -> Spline {
    let times: Vec<f64> = keys.iter().map(|k| k.0).collect();
    let poses: Vec<&[f64]> = keys.iter().map(|k| k.1.as_slice()).collect();
    Spline::interpolate(&times, &poses)
}

// ---------------------------------------------------------------------------
// One correction's search problem
// ---------------------------------------------------------------------------

struct Problem<'a> {
    sk: &'a Skeleton,
    arm: &'a Arm,
    obstacles: &'a [Obstacle],
    /// Index of the correction's obstacle O.
    o: usize,
    task: TaskPoint,
    /// The limb whose distance to O `proximity` bounds.
    task_limb: usize,
    clearance: f64,
    proximity: f64,
    /// Self-collision pairs that involve a limb of the arm (none when
    /// self-collision is off).
    self_pairs: Vec<(usize, usize)>,
    /// Pose-vector indices of the arm's four model DOFs, and their limits.
    dofs: [usize; 4],
    limits: [(f64, f64); 4],
    /// The arm's joints that the elbow flexion moves, parents first.
    below_elbow: Vec<usize>,
    /// T, and the keyframes in force when the correction was made.
    t: f64,
    keys: Vec<(f64, Vec<f64>)>,
    q_star: Vec<f64>,
    frames_star: Frames,
    /// Every limb's capsule at q*: off the arm, those of any posture tried.
    caps_star: Vec<Limb>,
    fast: FastModel,
    path: PathCheck,
    /// The path keeps this fraction of `clearance` to spare from O away
    /// from T: 0 for the oracle (the contract's rule), the planner's 10%
    /// for [`oracle_chain`], whose via postures must pass its verification.
    path_margin: f64,
    /// `caps_star` with the arm's limbs of the posture being weighed.
    scratch: std::cell::RefCell<Vec<Limb>>,
}

/// The fixed part of the path check: where it samples, and the motion
/// without the new posture there.
struct PathCheck {
    /// Index of the keyframe already standing at T, if any.
    replace: Option<usize>,
    samples: Vec<f64>,
    /// Sample indices in checking order: every 16th, then every 8th, …
    order: Vec<usize>,
    /// Per sample: the pose, frames and limb capsules without the new
    /// posture, and which watched pairs (see [`Problem::watched`]) are then
    /// below clearance.
    poses: Vec<Vec<f64>>,
    frames: Vec<Frames>,
    caps: Vec<Vec<Limb>>,
    before: Vec<Vec<bool>>,
    /// T's neighbouring keyframe times, and how far each model DOF of the
    /// motion without the new posture leaves its limits between them.
    span: (f64, f64),
    overshoot_before: [f64; 4],
}

/// A pair watched for new collisions along the path: an arm limb and an
/// obstacle other than O, or a self-collision pair.
#[derive(Clone, Copy)]
enum Watched {
    Obstacle(usize, usize),
    Limbs(usize, usize),
}

impl<'a> Problem<'a> {
    #[allow(clippy::too_many_arguments)]
    fn new(
        sk: &'a Skeleton,
        arm: &'a Arm,
        obstacles: &'a [Obstacle],
        o: usize,
        task: TaskPoint,
        clearance: f64,
        proximity: f64,
        self_collision: bool,
        keys: Vec<(f64, Vec<f64>)>,
        t: f64,
    ) -> Self {
        let task_limb = match task {
            TaskPoint::Elbow => arm.upper,
            TaskPoint::Hand => arm.hand_point_limb,
        };
        // A pair of two arms' limbs is listed once, from the lower-indexed
        // limb: every pair involving this arm counts, on either side.
        let self_pairs = if self_collision {
            sk.self_pairs.iter().copied().filter(|(a, b)| arm.limbs.contains(a) || arm.limbs.contains(b)).collect()
        } else {
            Vec::new()
        };
        let dofs: [usize; 4] = arm.dofs.clone().try_into().expect("four model DOFs");
        let limits = dofs.map(|d| {
            let (j, k) = sk.dof_owner(d);
            (sk.joints[j].dofs[k].min_deg, sk.joints[j].dofs[k].max_deg)
        });
        let below_elbow = arm.joints.iter().copied().filter(|&j| sk.is_ancestor_or_self(arm.elbow, j)).collect();
        let q_star = spline(&keys).eval(t);
        let frames_star = forward(sk, &q_star);
        let caps_star = (0..sk.limbs.len()).map(|l| limb(sk, &frames_star, l)).collect();
        let mut p = Problem {
            sk,
            arm,
            obstacles,
            o,
            task,
            task_limb,
            clearance,
            proximity,
            self_pairs,
            dofs,
            limits,
            below_elbow,
            t,
            keys,
            q_star,
            frames_star,
            caps_star,
            fast: FastModel::new(sk, arm, &dofs, task),
            path: PathCheck {
                replace: None,
                samples: Vec::new(),
                order: Vec::new(),
                poses: Vec::new(),
                frames: Vec::new(),
                caps: Vec::new(),
                before: Vec::new(),
                span: (0.0, 0.0),
                overshoot_before: [0.0; 4],
            },
            path_margin: 0.0,
            scratch: std::cell::RefCell::new(Vec::new()),
        };
        p.scratch = std::cell::RefCell::new(p.caps_star.clone());
        p.path = p.path_setup();
        p
    }

    /// q* with the four model DOFs set.
    fn pose(&self, q4: &[f64; 4]) -> Vec<f64> {
        let mut q = self.q_star.clone();
        for k in 0..4 {
            q[self.dofs[k]] = q4[k];
        }
        q
    }

    fn model_dofs(&self, q: &[f64]) -> [f64; 4] {
        self.dofs.map(|d| q[d])
    }

    /// Frames of a pose that differs from q* only on the arm: those of q*
    /// with the arm's joints recomputed.
    fn frames(&self, q: &[f64]) -> Frames {
        let mut f = self.frames_star.clone();
        forward_subtree(self.sk, q, &mut f, &self.arm.joints);
        f
    }

    /// `base` with the arm's limbs taken from `f`.
    fn arm_caps(&self, f: &Frames, base: &[Limb]) -> Vec<Limb> {
        let mut caps = base.to_vec();
        for &l in &self.arm.limbs {
            caps[l] = limb(self.sk, f, l);
        }
        caps
    }

    fn all_caps(&self, f: &Frames) -> Vec<Limb> {
        (0..self.sk.limbs.len()).map(|l| limb(self.sk, f, l)).collect()
    }

    fn proximity_ok(&self, caps: &[Limb]) -> bool {
        self.obstacles[self.o].within(&caps[self.task_limb], self.proximity)
    }

    /// Limb `l` clear of every obstacle and of the body limbs it is paired
    /// with; with `outside_arm_only`, only the pairs whose other limb is off
    /// the arm (those do not depend on the elbow).
    fn limb_clear(&self, caps: &[Limb], l: usize, outside_arm_only: bool) -> bool {
        if !self.obstacles.iter().all(|o| o.clear(&caps[l], self.clearance)) {
            return false;
        }
        for &(a, b) in &self.self_pairs {
            let other = if a == l {
                b
            } else if b == l {
                a
            } else {
                continue;
            };
            if outside_arm_only && self.arm.limbs.contains(&other) {
                continue;
            }
            if !limbs_clear(&caps[l], &caps[other], self.clearance) {
                return false;
            }
        }
        true
    }

    fn static_clear(&self, caps: &[Limb]) -> bool {
        self.arm.limbs.iter().all(|&l| self.limb_clear(caps, l, false))
    }

    /// θ at these frames: the divergence of the mobility at the task point
    /// from the direction to the point of O closest to it.
    fn theta(&self, f: &Frames) -> f64 {
        let m = mobility(self.sk, self.arm, f, self.task);
        let closest = self.obstacles[self.o].closest_point(&v3(&m.point));
        divergence(&m, &(closest - m.point))
    }

    /// θ (fast) of a posture that passes every rule but the path, else
    /// `None`; cheapest rejection first (the limits hold by construction).
    /// With `shoulder_checked`, the upper arm's own checks against the
    /// obstacles and the body off the arm are known to pass.
    fn statically_valid(&self, f: &Frames, shoulder_checked: bool, stats: &mut Stats) -> Option<f64> {
        if self.gimbal_locked(f) {
            stats.gimbal_locked += 1;
            return None;
        }
        let mut scratch = self.scratch.borrow_mut();
        for &l in &self.arm.limbs {
            scratch[l] = limb(self.sk, f, l);
        }
        let caps: &[Limb] = &scratch;
        // The elbow task's proximity is the upper arm's: checked with it.
        let proximity_checked = shoulder_checked && self.task == TaskPoint::Elbow;
        if !proximity_checked && !self.proximity_ok(caps) {
            return None;
        }
        let clear = self
            .arm
            .limbs
            .iter()
            .all(|&l| (shoulder_checked && l == self.arm.upper) || self.limb_clear(caps, l, false));
        if !clear {
            return None;
        }
        let theta = fast_theta(self, f);
        stats.valid_seen += 1;
        if stats.valid_seen.is_multiple_of(FAST_THETA_CHECK) {
            stats.note_fast_theta(theta, self.theta(f));
        }
        Some(theta)
    }

    /// Whether two of one joint's DOF axes line up (a gimbal lock of its
    /// Euler angles: for the shoulder, abduction at exactly 90°). There the
    /// inertia loses a direction, the pseudo-inverse drops it, and W loses
    /// rank at that exact angle only: θ jumps (e.g. from 39° to 0°) to a
    /// value that is not the limit of θ around it. The search leaves these
    /// measure-zero postures out; no grid or refinement value of today's
    /// limits lands on one anyway.
    fn gimbal_locked(&self, f: &Frames) -> bool {
        for i in 0..4 {
            for j in i + 1..4 {
                if self.fast.owners[i] == self.fast.owners[j] {
                    let (a, b) = (f.dof_axis[self.dofs[i]], f.dof_axis[self.dofs[j]]);
                    if a.cross(&b).norm() < 1e-9 {
                        return true;
                    }
                }
            }
        }
        false
    }

    fn within_limits(&self, q4: &[f64; 4]) -> bool {
        q4.iter().zip(&self.limits).all(|(&a, &(lo, hi))| a >= lo - ANGLE_SLACK_DEG && a <= hi + ANGLE_SLACK_DEG)
    }

    // --- the path check ----------------------------------------------------

    /// The keyframes with q placed at T, and its index among them.
    fn trial_keys(&self, q: &[f64], replace: Option<usize>) -> (Vec<(f64, Vec<f64>)>, usize) {
        let mut keys = self.keys.clone();
        match replace {
            Some(k) => {
                for &j in &self.arm.joints {
                    let joint = &self.sk.joints[j];
                    let r = joint.first_dof..joint.first_dof + joint.dofs.len();
                    keys[k].1[r.clone()].copy_from_slice(&q[r]);
                }
                (keys, k)
            }
            None => {
                let at = keys.partition_point(|k| k.0 < self.t);
                keys.insert(at, (self.t, q.to_vec()));
                (keys, at)
            }
        }
    }

    fn watched(&self) -> Vec<Watched> {
        let mut w = Vec::new();
        for &l in &self.arm.limbs {
            for o in (0..self.obstacles.len()).filter(|&o| o != self.o) {
                w.push(Watched::Obstacle(l, o));
            }
        }
        w.extend(self.self_pairs.iter().map(|&(a, b)| Watched::Limbs(a, b)));
        w
    }

    fn collided(&self, caps: &[Limb], w: Watched) -> bool {
        match w {
            Watched::Obstacle(l, o) => !self.obstacles[o].clear(&caps[l], self.clearance),
            Watched::Limbs(a, b) => !limbs_clear(&caps[a], &caps[b], self.clearance),
        }
    }

    fn path_setup(&self) -> PathCheck {
        let span = self.keys[self.keys.len() - 1].0 - self.keys[0].0;
        let replace = self.keys.iter().position(|k| (k.0 - self.t).abs() <= SAME_TIME_FRACTION * span);
        // T's neighbouring keyframes once q stands at T.
        let (keys, at) = self.trial_keys(&self.q_star, replace);
        let lo = keys[at.saturating_sub(1)].0;
        let hi = keys[(at + 1).min(keys.len() - 1)].0;
        let n = PATH_SAMPLES_PER_SIDE;
        let mut samples: Vec<f64> = (0..=n).map(|i| lo + (self.t - lo) * i as f64 / n as f64).collect();
        samples.extend((1..=n).map(|i| if i == n { hi } else { self.t + (hi - self.t) * i as f64 / n as f64 }));
        let without = spline(&self.keys);
        let watched = self.watched();
        let mut order: Vec<usize> = Vec::new();
        for stride in [64, 32, 16, 8, 4, 2, 1] {
            let more: Vec<usize> = (0..samples.len()).filter(|i| i % stride == 0 && !order.contains(i)).collect();
            order.extend(more);
        }
        let mut path = PathCheck {
            replace,
            order,
            samples: samples.clone(),
            poses: Vec::new(),
            frames: Vec::new(),
            caps: Vec::new(),
            before: Vec::new(),
            span: (lo, hi),
            overshoot_before: [0, 1, 2, 3].map(|k| self.overshoot(&without, k, lo, hi)),
        };
        for &s in &samples {
            let pose = without.eval(s);
            let f = forward(self.sk, &pose);
            let caps = self.all_caps(&f);
            path.before.push(watched.iter().map(|&w| self.collided(&caps, w)).collect());
            path.poses.push(pose);
            path.frames.push(f);
            path.caps.push(caps);
        }
        path
    }

    /// How far model DOF `k` of `spline` leaves its limits over the keyframe
    /// intervals within `[lo, hi]`, degrees (0 inside): at the spline's
    /// interior extremes (at keyframes the angles are within the limits).
    fn overshoot(&self, spline: &Spline, k: usize, lo: f64, hi: f64) -> f64 {
        let (min, max) = self.limits[k];
        let times = spline.times();
        let mut worst: f64 = 0.0;
        for seg in 0..spline.segments() {
            if times[seg + 1] <= lo || times[seg] >= hi {
                continue;
            }
            for (_, v) in spline.interior_extremes(seg, self.dofs[k]) {
                worst = worst.max(v - max).max(min - v);
            }
        }
        worst
    }

    /// The first broken rule of the path (inserting q at T must keep the
    /// arm clear of O between T's neighbouring keyframes, within its limits,
    /// and bring no new collision there), described.
    fn path_violation(&self, q: &[f64]) -> Option<String> {
        self.path_failure(q, &[], true).map(|(_, why)| why)
    }

    /// The first sample where the path breaks a rule, and the rule (when
    /// `describe`). The samples in `hot` come first (where the last
    /// postures tried failed: neighbours fail at much the same time), then
    /// the rest coarsest first (most failing postures fail on a wide
    /// stretch, so few samples settle them).
    fn path_failure(&self, q: &[f64], hot: &[usize], describe: bool) -> Option<(usize, String)> {
        let (keys, _) = self.trial_keys(q, self.path.replace);
        let trial = spline(&keys);
        let (lo, hi) = self.path.span;
        for k in 0..4 {
            let over = self.overshoot(&trial, k, lo, hi);
            if over > self.path.overshoot_before[k] + LIMIT_OVERSHOOT_DEG {
                let why = if describe {
                    let (j, i) = self.sk.dof_owner(self.dofs[k]);
                    format!(
                        "{}.{} leaves its limits by {over:.2}° between t = {lo:.4} and {hi:.4}",
                        self.sk.joints[j].name, self.sk.joints[j].dofs[i].name
                    )
                } else {
                    String::new()
                };
                return Some((usize::MAX, why));
            }
        }
        let watched = self.watched();
        let o = &self.obstacles[self.o];
        let on_arm: Vec<bool> =
            (0..self.sk.dof_count).map(|d| self.arm.joints.contains(&self.sk.dof_owner(d).0)).collect();
        for &s in hot.iter().chain(self.path.order.iter().filter(|s| !hot.contains(s))) {
            let t = self.path.samples[s];
            let pose = trial.eval(t);
            // Off the arm the motion is the one without q (q keeps q* there,
            // and the interpolant through points of a spline is that spline):
            // reuse its frames unless rounding says otherwise.
            let same_elsewhere =
                (0..pose.len()).all(|d| on_arm[d] || (pose[d] - self.path.poses[s][d]).abs() <= ANGLE_SLACK_DEG);
            let caps = if same_elsewhere {
                let mut f = self.path.frames[s].clone();
                forward_subtree(self.sk, &pose, &mut f, &self.arm.joints);
                self.arm_caps(&f, &self.path.caps[s])
            } else {
                self.all_caps(&forward(self.sk, &pose))
            };
            let clearance = if t == self.t { self.clearance } else { self.clearance * (1.0 + self.path_margin) };
            if let Some(&l) = self.arm.limbs.iter().find(|&&l| !o.clear(&caps[l], clearance)) {
                let why = if describe {
                    format!("{} within clearance of {} at t = {t:.4}", self.sk.limbs[l].name, o.id)
                } else {
                    String::new()
                };
                return Some((s, why));
            }
            for (i, &w) in watched.iter().enumerate() {
                if !self.path.before[s][i] && self.collided(&caps, w) {
                    let (a, b) = match w {
                        Watched::Obstacle(l, o) => (self.sk.limbs[l].name.as_str(), self.obstacles[o].id.as_str()),
                        Watched::Limbs(a, b) => (self.sk.limbs[a].name.as_str(), self.sk.limbs[b].name.as_str()),
                    };
                    return Some((
                        s,
                        if describe { format!("new collision {a} – {b} at t = {t:.4}") } else { String::new() },
                    ));
                }
            }
        }
        None
    }

    /// Every rule, for a full pose: the first one broken.
    fn check(&self, q: &[f64]) -> Result<(), String> {
        for d in 0..q.len() {
            let (j, _) = self.sk.dof_owner(d);
            if !self.dofs.contains(&d) && (q[d] - self.q_star[d]).abs() > ANGLE_SLACK_DEG {
                return Err(format!(
                    "changes {} DOF {d} from q* {} to {}",
                    self.sk.joints[j].name, self.q_star[d], q[d]
                ));
            }
        }
        if !self.within_limits(&self.model_dofs(q)) {
            return Err("outside the DOF limits".into());
        }
        let caps = self.all_caps(&forward(self.sk, q));
        if !self.proximity_ok(&caps) {
            return Err("the task limb is farther than proximity from the obstacle".into());
        }
        if !self.static_clear(&caps) {
            return Err("collides at T".into());
        }
        if let Some(why) = self.path_violation(q) {
            return Err(format!("the path around T breaks: {why}"));
        }
        Ok(())
    }

    // --- the search --------------------------------------------------------

    /// The most stable valid posture: a full grid over the DOF limits, then
    /// refinement around the best cells; the path check runs on statically
    /// valid postures in increasing θ until one passes.
    fn search(&self) -> Search {
        let mut stats = Stats::default();
        let mut cache = PathCache::default();
        let started = Instant::now();
        let mut pool = self.grid(&mut stats);
        stats.grid_s = started.elapsed().as_secs_f64();
        self.rank(&mut pool);
        let mut grid_best = self.first_passing(&pool, &mut cache, &mut stats).map(|i| pool[i].clone());
        // Refinement seeds: the most stable grid cells whatever their path,
        // then the most stable ones whose path is clear, each kind at most
        // one per neighbourhood of the task point. Valid postures come in
        // pockets a few degrees wide, cut out by the path rule between
        // postures that touch O and postures whose path sweeps through it:
        // seeds from one pocket only miss the others. The neighbourhood is
        // the task point's, not the angles', since many postures share a
        // task point (and, for the elbow, often θ): the swivel of the hand
        // task, the shoulder rotation and elbow of the elbow task.
        let point = |q4: &[f64; 4]| -> V3 {
            let f = self.frames(&self.pose(q4));
            match self.task {
                TaskPoint::Elbow => v3(&f.origin(self.arm.elbow)),
                TaskPoint::Hand => {
                    let l = &self.sk.limbs[self.arm.hand_point_limb];
                    v3(&f.point(l.joint, &l.end))
                }
            }
        };
        let mut seeds: Vec<[f64; 4]> = Vec::new();
        let mut taken: Vec<V3> = Vec::new();
        for c in &pool {
            if seeds.len() >= REFINE_SEEDS {
                break;
            }
            let x = point(&c.q4);
            if taken.iter().all(|y| norm(&sub(&x, y)) > SEED_SEPARATION_M) {
                seeds.push(c.q4);
                taken.push(x);
            }
        }
        let mut taken: Vec<V3> = Vec::new();
        let mut tried = 0;
        for c in &pool {
            if taken.len() >= CLEAR_SEEDS || tried >= CLEAR_SEED_CHECKS {
                break;
            }
            let x = point(&c.q4);
            if taken.iter().any(|y| norm(&sub(&x, y)) <= SEED_SEPARATION_M) {
                continue;
            }
            tried += 1;
            if self.first_passing(std::slice::from_ref(c), &mut cache, &mut stats).is_some() {
                taken.push(x);
                if !seeds.contains(&c.q4) {
                    seeds.push(c.q4);
                }
            }
        }
        let started = Instant::now();
        let mut seeded: Vec<V3> = seeds.iter().map(&point).collect();
        for seed in seeds {
            self.refine(seed, &mut pool, &mut cache, &mut stats);
        }
        // A second round from what the first found: the most stable
        // postures more stable than its best, valid but for their path, away
        // from every seed so far — the edges of pockets the first round's
        // lattices came near.
        self.rank(&mut pool);
        if let Some(b) = self.first_passing(&pool, &mut cache, &mut stats).map(|i| pool[i].theta) {
            let mut more = Vec::new();
            for c in pool.iter().take(SECOND_ROUND_SCAN) {
                if c.theta >= b - SECOND_ROUND_GAIN_DEG || more.len() >= SECOND_ROUND_SEEDS {
                    break;
                }
                let x = point(&c.q4);
                if seeded.iter().all(|y| norm(&sub(&x, y)) > SEED_SEPARATION_M) {
                    more.push(c.q4);
                    seeded.push(x);
                }
            }
            for seed in more {
                self.refine(seed, &mut pool, &mut cache, &mut stats);
            }
        }
        stats.refine_s = started.elapsed().as_secs_f64();
        self.rank(&mut pool);
        let mut best = self.first_passing(&pool, &mut cache, &mut stats).map(|i| pool[i].clone());
        // What is reported is the library's θ.
        for b in best.iter_mut().chain(grid_best.iter_mut()) {
            let library = self.theta(&self.frames(&self.pose(&b.q4)));
            stats.note_fast_theta(b.theta, library);
            b.theta = library;
        }
        Search { best, grid_best, stats }
    }

    /// Grid values of each DOF: its limits split evenly into steps of at
    /// most [`GRID_STEP_DEG`], both limits included.
    fn grid_values(&self) -> [Vec<f64>; 4] {
        self.limits.map(|(lo, hi)| {
            let n = ((hi - lo) / GRID_STEP_DEG).ceil().max(1.0) as usize;
            (0..=n).map(|i| if i == n { hi } else { lo + (hi - lo) * i as f64 / n as f64 }).collect()
        })
    }

    /// The full grid: every combination of the four DOFs' grid values, as
    /// four plain nested loops. The limits hold by construction; the rest
    /// is rejected cheapest first.
    fn grid(&self, stats: &mut Stats) -> Vec<Found> {
        let [flexion, abduction, rotation, elbow] = self.grid_values();
        let mut pool = Vec::new();
        let mut q = self.q_star.clone();
        let mut f = self.frames_star.clone();
        // How far any point of the hand-point limb can be from the elbow: the
        // elbow flexion turns it about an axis through the elbow, so this
        // does not depend on the flexion.
        let reach = {
            let c = &self.caps_star[self.arm.hand_point_limb];
            let e = v3(&self.frames_star.origin(self.arm.elbow));
            norm(&sub(&c.a, &e)).max(norm(&sub(&c.b, &e))) + c.r
        };
        let o = &self.obstacles[self.o];
        for &shoulder_flexion in &flexion {
            for &shoulder_abduction in &abduction {
                for &shoulder_rotation in &rotation {
                    // The shoulder's three DOFs place the upper arm and the elbow.
                    q[self.dofs[0]] = shoulder_flexion;
                    q[self.dofs[1]] = shoulder_abduction;
                    q[self.dofs[2]] = shoulder_rotation;
                    q[self.dofs[3]] = elbow[0];
                    forward_subtree(self.sk, &q, &mut f, &self.arm.joints);
                    stats.shoulder_cells += 1;
                    let caps = self.arm_caps(&f, &self.caps_star);
                    // Rejections that hold for every elbow flexion: the upper
                    // arm hits an obstacle or the body off the arm,
                    if !self.limb_clear(&caps, self.arm.upper, true) {
                        continue;
                    }
                    // or the task limb cannot come within proximity of O.
                    match self.task {
                        TaskPoint::Elbow => {
                            if !self.proximity_ok(&caps) {
                                continue;
                            }
                        }
                        TaskPoint::Hand => {
                            let e = v3(&f.origin(self.arm.elbow));
                            if norm(&sub(&v3(&o.closest_point(&e)), &e)) - reach > self.proximity {
                                continue;
                            }
                        }
                    }
                    // The elbow flexion turns the hand-point limb about the
                    // flexion's world axis through the elbow: where it goes,
                    // without kinematics, to skip flexions that leave it out
                    // of reach of O (by the obstacle's hull: a lower bound).
                    let hinge = v3(&f.origin(self.arm.elbow));
                    let axis = {
                        let a = f.dof_axis[self.dofs[3]];
                        [a.x, a.y, a.z]
                    };
                    let hand = caps[self.arm.hand_point_limb];
                    for &elbow_flexion in &elbow {
                        if self.task == TaskPoint::Hand {
                            let turn = (elbow_flexion - elbow[0]).to_radians();
                            let moved = Limb {
                                a: rotate_about(&hand.a, &hinge, &axis, turn),
                                b: rotate_about(&hand.b, &hinge, &axis, turn),
                                r: hand.r,
                                h: hand.h,
                            };
                            if o.distance_bounds(&moved).0 > self.proximity + 1e-9 {
                                stats.skipped_by_hinge += 1;
                                continue;
                            }
                        }
                        q[self.dofs[3]] = elbow_flexion;
                        forward_subtree(self.sk, &q, &mut f, &self.below_elbow);
                        stats.evaluated += 1;
                        if let Some(theta) = self.statically_valid(&f, true, stats) {
                            pool.push(Found {
                                q4: [shoulder_flexion, shoulder_abduction, shoulder_rotation, elbow_flexion],
                                theta,
                            });
                        }
                    }
                }
            }
        }
        stats.grid_valid = pool.len();
        pool
    }

    /// Refinement from a grid cell, step halving down to at most
    /// [`FINEST_STEP_DEG`]: first a 9×9×9×9 lattice at a quarter of the
    /// grid step (reaching the neighbouring cells), then 3×3×3×3 lattices at each
    /// halved step around the current centre. The centre moves to the
    /// lattice's most stable posture that passes the path check (while none
    /// has, to its most stable static one).
    fn refine(&self, seed: [f64; 4], pool: &mut Vec<Found>, cache: &mut PathCache, stats: &mut Stats) {
        let g = self.grid_values();
        let mut step = [0, 1, 2, 3].map(|k| g[k][1] - g[k][0]);
        let mut centre = seed;
        let mut chain_best = f64::INFINITY;
        let mut first = true;
        while step.iter().any(|&s| s > FINEST_STEP_DEG) {
            let offsets: Vec<f64> = if first {
                step = step.map(|s| (s / FIRST_LATTICE_DIVISIONS as f64).max(FINEST_STEP_DEG));
                let r = FIRST_LATTICE_REACH as i32;
                (-r..=r).map(f64::from).collect()
            } else {
                step = step.map(|s| (s / 2.0).max(FINEST_STEP_DEG));
                vec![-1.0, 0.0, 1.0]
            };
            first = false;
            let mut level = Vec::new();
            for &a in &offsets {
                for &b in &offsets {
                    for &c in &offsets {
                        for &d in &offsets {
                            let q4 = [
                                centre[0] + a * step[0],
                                centre[1] + b * step[1],
                                centre[2] + c * step[2],
                                centre[3] + d * step[3],
                            ];
                            if !self.within_limits(&q4) {
                                continue;
                            }
                            stats.evaluated += 1;
                            if let Some(theta) = self.statically_valid(&self.frames(&self.pose(&q4)), false, stats) {
                                level.push(Found { q4, theta });
                            }
                        }
                    }
                }
            }
            self.rank(&mut level);
            // Only postures more stable than the chain's best can move it.
            let better: Vec<Found> = level.iter().filter(|c| c.theta < chain_best).cloned().collect();
            match self.first_passing(&better, cache, stats) {
                Some(i) => {
                    chain_best = better[i].theta;
                    centre = better[i].q4;
                }
                None if chain_best.is_infinite() => {
                    if let Some(c) = level.first() {
                        centre = c.q4;
                    }
                }
                None => {}
            }
            pool.extend(level);
        }
    }

    /// Sorts by θ; equal θ (to 1e-9°: the elbow task's θ, for one, does not
    /// depend on the shoulder rotation or the elbow) by the distance from q*.
    fn rank(&self, postures: &mut [Found]) {
        let star = self.model_dofs(&self.q_star);
        let key = |c: &Found| {
            let deviation: f64 = (0..4).map(|k| (c.q4[k] - star[k]).powi(2)).sum();
            ((c.theta * 1e9).round() as i64, deviation)
        };
        postures.sort_by(|a, b| {
            let (ka, kb) = (key(a), key(b));
            ka.0.cmp(&kb.0).then(ka.1.total_cmp(&kb.1))
        });
    }

    /// Index of the first posture of `sorted` whose path is clear.
    fn first_passing(&self, sorted: &[Found], cache: &mut PathCache, stats: &mut Stats) -> Option<usize> {
        sorted.iter().position(|c| {
            let key = c.q4.map(f64::to_bits);
            if let Some(&ok) = cache.verdicts.get(&key) {
                return ok;
            }
            stats.path_checks += 1;
            let failure = self.path_failure(&self.pose(&c.q4), &cache.hot, false);
            if let Some((s, _)) = failure.as_ref().filter(|(s, _)| *s != usize::MAX) {
                let s = *s;
                cache.hot.retain(|&h| h != s);
                cache.hot.insert(0, s);
                cache.hot.truncate(HOT_SAMPLES);
            }
            cache.verdicts.insert(key, failure.is_none());
            failure.is_none()
        })
    }
}

/// Path-check results by posture (the bits of its four angles), and the
/// samples where the latest failures were found.
#[derive(Default)]
struct PathCache {
    verdicts: HashMap<[u64; 4], bool>,
    hot: Vec<usize>,
}

/// How many recent failing samples the path check tries first.
const HOT_SAMPLES: usize = 4;

/// A re-interpolated model DOF may leave its limits by this much more than
/// the motion before the correction did (rounding of an extreme at a limit).
const LIMIT_OVERSHOOT_DEG: f64 = 1e-6;

#[derive(Clone, Debug)]
struct Found {
    q4: [f64; 4],
    theta: f64,
}

#[derive(Default, Debug)]
struct Stats {
    shoulder_cells: usize,
    skipped_by_hinge: usize,
    gimbal_locked: usize,
    evaluated: usize,
    grid_valid: usize,
    valid_seen: usize,
    path_checks: usize,
    grid_s: f64,
    refine_s: f64,
    /// Fast θ against the library's: how many compared, the largest
    /// difference, and the postures where they differ beyond rounding.
    fast_checked: usize,
    fast_worst: f64,
    fast_mismatches: Vec<(f64, f64)>,
}

impl Stats {
    fn note_fast_theta(&mut self, fast: f64, library: f64) {
        self.fast_checked += 1;
        let d = (fast - library).abs();
        self.fast_worst = self.fast_worst.max(d);
        if d > FAST_THETA_TOLERANCE_DEG {
            self.fast_mismatches.push((fast, library));
        }
    }
}

struct Search {
    best: Option<Found>,
    grid_best: Option<Found>,
    stats: Stats,
}

fn posture(q4: &[f64; 4]) -> String {
    format!("[{:7.2} {:7.2} {:7.2} {:7.2}]", q4[0], q4[1], q4[2], q4[3])
}

// ---------------------------------------------------------------------------
// The test
// ---------------------------------------------------------------------------

/// Generated scenes (tests/data/oracle_scenes/) where the planner is known
/// to fall short of the oracle (a correction more than 1° less stable, a
/// selection the oracle's finer path rule refuses, or no correction), each
/// with the reason; a failure in any other scene fails the test, and one
/// listed here that now passes is noted. The descents (docs/method.md §5)
/// miss these where the grid has no valid posture in the optimum's basin or
/// the path bounds the optimum on a side the watched instants do not reach.
const KNOWN_SHORT: &[(&str, &str)] = &[
    ("l_elbow_capsule_oblique", "57.8° against 29.2°: the oracle's basin (abduction 120°) has no valid grid posture"),
    ("l_elbow_cylinder_oblique", "the selection's path breaks at t 0.379 under the oracle's 160-sample rule"),
    ("l_hand_box_oblique", "23.2° against 0.15°: another basin than the grid's valid postures"),
    ("l_hand_cylinder_oblique", "6.3° against 0.45°, and the path breaks at t 0.900 under the oracle's rule"),
    ("r_elbow_capsule_oblique", "20.3° against 3.4°: the oracle's basin (abduction 179°) has no valid grid posture"),
    ("r_elbow_cylinder", "32.1° against 31.0°: the path bounds the descent 1.1° short"),
    (
        "r_hand_cylinder_oblique",
        "21.4° against 0.05°: the descents' optima fail their paths, the bisection ends far back",
    ),
    ("r_hand_three_keys_box", "35.6° against 0.10°: the oracle's basin (abduction 134°) has no valid grid posture"),
];

/// Worker threads for planning the scenes and for the searches (the test
/// machine has two cores).
const THREADS: usize = 2;

fn scenes_dir() -> String {
    format!("{}/tests/data/oracle_scenes", env!("CARGO_MANIFEST_DIR"))
}

/// One scene, planned: an example or a generated one.
struct Case {
    /// `examples/…` or `scenes/…`, without `.json`.
    name: String,
    generated: bool,
    req: Value,
    sk: Skeleton,
    obs: Vec<Obstacle>,
    plan: Value,
    /// Why the planner gave no answer (its panic), if it did not.
    failed: Option<String>,
}

/// The planner's answer to a request body, as JSON; a rejection or a panic
/// as text (a panic of the planner fails its scene, not the whole test).
fn plan_value(body: &[u8]) -> Result<Value, String> {
    let answer = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| Engine::default().plan_bytes(body)))
        .map_err(|panic| {
            let text = panic
                .downcast_ref::<&str>()
                .map(|s| s.to_string())
                .or_else(|| panic.downcast_ref::<String>().cloned())
                .unwrap_or_default();
            format!("the planner panicked: {text}")
        })?;
    let plan = answer.map_err(|e| format!("the request was rejected: {e:?}"))?;
    Ok(serde_json::to_value(plan).expect("serialises"))
}

/// The request's skeleton: a built-in by name (`adult-50th` when absent),
/// or an inline one validated as the service validates it.
fn skeleton_of(req: &Value, name: &str) -> Skeleton {
    match &req["skeleton"] {
        Value::Null => builtin("adult-50th").expect("the default skeleton"),
        Value::String(n) => builtin(n).unwrap_or_else(|| panic!("{name}: built-in skeleton {n}")),
        inline => {
            let spec: SkeletonSpec = serde_json::from_value(inline.clone()).expect("an inline skeleton");
            Skeleton::from_spec(spec, &Limits::default()).unwrap_or_else(|e| panic!("{name}: skeleton: {e:?}"))
        }
    }
}

fn load(dir: &str, prefix: &str, generated: bool) -> Vec<(String, bool, String)> {
    let mut names: Vec<String> = std::fs::read_dir(dir)
        .unwrap_or_else(|e| panic!("{dir}: {e}"))
        .map(|e| e.expect("entry").file_name().to_string_lossy().into_owned())
        .filter(|n| n.ends_with(".json") && n != "mobility_right_hand.json")
        .collect();
    names.sort();
    names
        .into_iter()
        .map(|n| {
            let body = std::fs::read_to_string(format!("{dir}/{n}")).expect("scene file");
            (format!("{prefix}/{}", n.trim_end_matches(".json")), generated, body)
        })
        .collect()
}

/// `f` of every item on [`THREADS`] threads, answers in the items' order.
fn parallel_map<T: Sync, R: Send>(items: &[T], f: impl Fn(&T) -> R + Sync) -> Vec<R> {
    let next = AtomicUsize::new(0);
    let mut out: Vec<Option<R>> = (0..items.len()).map(|_| None).collect();
    std::thread::scope(|s| {
        let workers: Vec<_> = (0..THREADS)
            .map(|_| {
                s.spawn(|| {
                    let mut mine = Vec::new();
                    loop {
                        let i = next.fetch_add(1, Ordering::Relaxed);
                        if i >= items.len() {
                            break;
                        }
                        mine.push((i, f(&items[i])));
                    }
                    mine
                })
            })
            .collect();
        for w in workers {
            for (i, r) in w.join().expect("a worker panicked") {
                out[i] = Some(r);
            }
        }
    });
    out.into_iter().map(|r| r.expect("every item done")).collect()
}

/// What one correction's check found.
struct Checked {
    row: String,
    failures: Vec<String>,
    /// Planner θ less what it had to reach (the oracle's best, or with a
    /// divergence limit the larger of it and the limit).
    excess: Option<f64>,
}

/// The oracle's check of correction `k` of a planned scene (against an
/// obstacle).
fn check_correction(case: &Case, k: usize) -> Checked {
    let (sk, req, plan) = (&case.sk, &case.req, &case.plan);
    let c = &plan["corrections"][k];
    let mut failures = Vec::new();
    let tag = format!("{} correction {k}", case.name);
    let opts = &req["options"];
    let clearance = opts["clearance"].as_f64().unwrap_or(DEFAULT_CLEARANCE);
    let proximity = opts["proximity"].as_f64().unwrap_or(DEFAULT_PROXIMITY);
    let self_collision = opts["self_collision"].as_bool().unwrap_or(true);
    let limit = opts["divergence_limit_deg"].as_f64();
    let o = case.obs.iter().position(|x| x.id == c["obstacle"]).expect("an obstacle correction");
    let arm = &sk.arms[sk.arm_index(c["arm"].as_str().expect("arm")).expect("known arm")];
    let task = match c["task"].as_str().expect("task") {
        "hand" => TaskPoint::Hand,
        "elbow" => TaskPoint::Elbow,
        other => panic!("{tag}: unknown task {other}"),
    };
    // The keyframes in force when correction k was made.
    let mut keys: Vec<(f64, Vec<f64>)> =
        req["keyframes"].as_array().expect("keyframes").iter().map(|kf| keyframe(sk, kf)).collect();
    for kf in plan["keyframes"].as_array().expect("keyframes") {
        if kf["inserted"] == true && kf["correction"].as_u64().is_some_and(|i| (i as usize) < k) {
            keys.push(keyframe(sk, kf));
        }
    }
    keys.sort_by(|a, b| a.0.total_cmp(&b.0));
    let t = c["time"].as_f64().expect("time");
    let p = Problem::new(sk, arm, &case.obs, o, task, clearance, proximity, self_collision, keys, t);

    // The planner's selection: q* with its candidate's arm joints.
    let sel = &c["candidates"][c["selected"].as_u64().expect("selected") as usize];
    let mut q_planner = p.q_star.clone();
    write_pose(sk, &sel["pose"], &mut q_planner);
    let planner_theta = c["divergence_deg"].as_f64().expect("divergence");
    let own_theta = p.theta(&forward(sk, &q_planner));
    if (own_theta - planner_theta).abs() > 1e-9 {
        failures.push(format!(
            "{tag}: the oracle's θ of the planner's selection is {own_theta}, the planner reports {planner_theta} \
             (the oracle's q* or geometry differs from the planner's)"
        ));
    }
    let verdict = p.check(&q_planner);
    if let Err(why) = &verdict {
        failures.push(format!("{tag}: the planner's selection is not valid: {why}"));
    }

    let search_started = Instant::now();
    let mut s = p.search();
    let elapsed = search_started.elapsed().as_secs_f64();
    s.stats.note_fast_theta(fast_theta(&p, &forward(sk, &q_planner)), own_theta);
    eprintln!(
        "{tag}: {} shoulder cells, {} postures evaluated ({} skipped by the elbow hinge, {} at a gimbal lock), {} \
         statically valid on the grid, {} path checks, grid best {:.3}°; fast θ checked {} times, worst difference \
         {:.1e}°; grid {:.2} s, refinement {:.2} s, in all {elapsed:.2} s",
        s.stats.shoulder_cells,
        s.stats.evaluated,
        s.stats.skipped_by_hinge,
        s.stats.gimbal_locked,
        s.stats.grid_valid,
        s.stats.path_checks,
        s.grid_best.as_ref().map_or(f64::NAN, |b| b.theta),
        s.stats.fast_checked,
        s.stats.fast_worst,
        s.stats.grid_s,
        s.stats.refine_s,
    );
    if !s.stats.fast_mismatches.is_empty() {
        failures.push(format!(
            "{tag}: the search's fast θ and the library's differ (fast, library): {:?}",
            s.stats.fast_mismatches
        ));
    }
    let planner_q4 = p.model_dofs(&q_planner);
    let (oracle_theta, oracle_posture) = match &s.best {
        Some(b) => (b.theta, posture(&b.q4)),
        None => (f64::NAN, "none valid".to_string()),
    };
    let mut excess = None;
    match &s.best {
        None => failures.push(format!("{tag}: the oracle found no valid posture")),
        Some(b) => {
            // The oracle's answer passes the same full check as the
            // planner's (with the kinematics of the whole body).
            if let Err(why) = p.check(&p.pose(&b.q4)) {
                failures.push(format!("{tag}: the oracle's own best posture fails the rules: {why}"));
            }
            // With a limit the planner may stop at any valid posture at or
            // under it (docs/contract.md §3 step 7): it must reach the
            // limit, or the optimum where the optimum lies above it.
            let target = limit.map_or(b.theta, |l| b.theta.max(l));
            excess = Some(planner_theta - target);
            if planner_theta > target + TOLERANCE_DEG {
                failures.push(format!(
                    "{tag} ({}): planner θ {planner_theta:.3}° > {} {target:.3}° + {TOLERANCE_DEG}° (oracle \
                     posture {}, θ {:.3}°; planner posture {})",
                    c["task"].as_str().unwrap_or("?"),
                    if target > b.theta { "the divergence limit" } else { "the oracle's best" },
                    posture(&b.q4),
                    b.theta,
                    posture(&planner_q4)
                ));
            }
            if verdict.is_ok() && planner_theta < b.theta - ORACLE_ACCURACY_DEG {
                failures.push(format!(
                    "{tag}: the planner's valid selection (θ {planner_theta:.3}°) beats the oracle's best ({:.3}°) \
                     by more than {ORACLE_ACCURACY_DEG}°: the search missed it",
                    b.theta
                ));
            }
        }
    }
    let row = format!(
        "{:<34} {:>2} {:<5} {:>9.3} {:>9.3} {:>7.3}  {:<35}  {:<35}  {}{}",
        case.name,
        k,
        c["task"].as_str().unwrap_or("?"),
        planner_theta,
        oracle_theta,
        excess.unwrap_or(f64::NAN),
        oracle_posture,
        posture(&planner_q4),
        match (&verdict, sel["status"].as_str().unwrap_or("?")) {
            (Ok(()), "valid") => "valid".to_string(),
            (Ok(()), own) => format!("valid (the planner calls it {own})"),
            (Err(w), "valid") => format!("INVALID (the planner calls it valid): {w}"),
            (Err(w), own) => format!("INVALID (the planner calls it {own} too): {w}"),
        },
        limit.map_or(String::new(), |l| format!(" (limit {l}°)")),
    );
    Checked { row, failures, excess }
}

/// What the planner's detection (steps 1–3 and 9, with no keyframe
/// inserted) finds on these keyframes: `None` when the motion is
/// collision-free, else the longest interval of an arm limb against an
/// obstacle (arm, limb, obstacle index, start, end), or `Err` with what
/// else stands in the way.
#[allow(clippy::type_complexity)]
fn first_collision(case: &Case, keys: &[(f64, Vec<f64>)]) -> Result<Option<(usize, usize, usize, f64, f64)>, String> {
    let sk = &case.sk;
    let keyframes: Vec<Value> = keys
        .iter()
        .map(|(t, q)| {
            let pose: serde_json::Map<String, Value> = sk
                .joints
                .iter()
                .filter(|j| !j.dofs.is_empty())
                .map(|j| (j.name.clone(), q[j.first_dof..j.first_dof + j.dofs.len()].to_vec().into()))
                .collect();
            serde_json::json!({ "time": t, "pose": pose })
        })
        .collect();
    let mut req = case.req.clone();
    req["keyframes"] = Value::Array(keyframes);
    if req["options"].is_null() {
        req["options"] = serde_json::json!({});
    }
    // Only detection and verification: the planner inserts nothing.
    req["options"]["max_keyframes_inserted"] = 0.into();
    req["options"]["include_candidates"] = false.into();
    // A spline through more keyframes may carry a DOF the oracle does not
    // set (another arm, the trunk) a hair past a limit at a via point.
    req["options"]["clamp_to_limits"] = true.into();
    let plan = plan_value(req.to_string().as_bytes())?;
    if plan["status"] == "collision_free" {
        return Ok(None);
    }
    let mut longest: Option<(usize, usize, usize, f64, f64)> = None;
    let mut other = Vec::new();
    for u in plan["unresolved"].as_array().expect("unresolved") {
        let (start, end) = (u["interval"][0].as_f64().expect("start"), u["interval"][1].as_f64().expect("end"));
        let limb = sk.limb_index(u["limb"].as_str().expect("limb")).expect("a limb");
        match (case.obs.iter().position(|o| o.id == u["obstacle"]), sk.arm_of_limb(limb)) {
            (Some(o), Some(arm)) => {
                if longest.is_none_or(|l| end - start > l.4 - l.3 + 1e-12) {
                    longest = Some((arm, limb, o, start, end));
                }
            }
            _ => other.push(format!("{} – {}", u["limb"], u["obstacle"]).replace('"', "")),
        }
    }
    match longest {
        Some(l) => Ok(Some(l)),
        None => Err(format!("not against an obstacle: {}", other.join(", "))),
    }
}

/// The task at T (docs/contract.md §3 step 4): of the arm's limbs touching
/// obstacle `o`, the one whose distal extremity — the elbow for the upper
/// arm, the hand point for the forearm and the hand — is closest to it;
/// `colliding` (the detected limb) when none touches at T itself.
fn task_at(sk: &Skeleton, arm: &Arm, o: &Obstacle, f: &Frames, clearance: f64, colliding: usize) -> TaskPoint {
    let hand = {
        let l = &sk.limbs[arm.hand_point_limb];
        v3(&f.point(l.joint, &l.end))
    };
    let elbow = v3(&f.origin(arm.elbow));
    let gap = |p: &V3| norm(&sub(&v3(&o.closest_point(p)), p));
    let touching: Vec<usize> = arm.limbs.iter().copied().filter(|&l| !o.clear(&limb(sk, f, l), clearance)).collect();
    let candidates = if touching.is_empty() { vec![colliding] } else { touching };
    let best = candidates
        .iter()
        .map(|&l| (l, if l == arm.upper { gap(&elbow) } else { gap(&hand) }))
        .min_by(|a, b| a.1.total_cmp(&b.1))
        .expect("a limb");
    if best.0 == arm.upper {
        TaskPoint::Elbow
    } else {
        TaskPoint::Hand
    }
}

/// The scene corrected by the oracle alone: the planner's detection finds
/// the longest collision, the oracle's search its best via posture, which
/// is inserted as a keyframe at the interval's centre; repeated until the
/// planner's continuous verification finds the motion collision-free (or
/// four times). The oracle's own evidence that the scene is solvable with
/// one via keyframe per collision, independent of the planner's candidate
/// search. Answers the outcome and the number of via keyframes.
fn oracle_chain(case: &Case) -> (Result<(), String>, usize, String) {
    let sk = &case.sk;
    let opts = &case.req["options"];
    let clearance = opts["clearance"].as_f64().unwrap_or(DEFAULT_CLEARANCE);
    let proximity = opts["proximity"].as_f64().unwrap_or(DEFAULT_PROXIMITY);
    let self_collision = opts["self_collision"].as_bool().unwrap_or(true);
    let mut keys: Vec<(f64, Vec<f64>)> =
        case.req["keyframes"].as_array().expect("keyframes").iter().map(|kf| keyframe(sk, kf)).collect();
    let mut vias = Vec::new();
    for _ in 0..4 {
        let (arm, limb, o, start, end) = match first_collision(case, &keys) {
            Ok(None) => return (Ok(()), vias.len(), vias.join(", ")),
            Ok(Some(c)) => c,
            Err(why) => return (Err(why), vias.len(), vias.join(", ")),
        };
        let arm = &sk.arms[arm];
        let t = 0.5 * (start + end);
        let task = task_at(sk, arm, &case.obs[o], &forward(sk, &spline(&keys).eval(t)), clearance, limb);
        let mut p = Problem::new(sk, arm, &case.obs, o, task, clearance, proximity, self_collision, keys.clone(), t);
        p.path_margin = PLANNER_PATH_MARGIN;
        let Some(best) = p.search().best else {
            return (
                Err(format!("no valid posture for {} – {} at t {t:.3}", sk.limbs[limb].name, case.obs[o].id)),
                vias.len(),
                vias.join(", "),
            );
        };
        let theta = p.theta(&p.frames(&p.pose(&best.q4)));
        vias.push(format!(
            "{} at {t:.3} ({}, θ {theta:.2}°)",
            case.obs[o].id,
            if task == TaskPoint::Hand { "hand" } else { "elbow" }
        ));
        let (new_keys, _) = p.trial_keys(&p.pose(&best.q4), p.path.replace);
        keys = new_keys;
    }
    (Err("still colliding after four via keyframes".into()), vias.len(), vias.join(", "))
}

/// How many (limb, obstacle) pairs of the input motion collide, by the
/// planner's detection with nothing inserted (one obstacle met by two
/// limbs of an arm counts once per arm).
fn first_collisions(case: &Case) -> usize {
    let mut req = case.req.clone();
    if req["options"].is_null() {
        req["options"] = serde_json::json!({});
    }
    req["options"]["max_keyframes_inserted"] = 0.into();
    req["options"]["include_candidates"] = false.into();
    let Ok(plan) = plan_value(req.to_string().as_bytes()) else {
        return 0;
    };
    let mut seen: Vec<(String, String)> = Vec::new();
    for u in plan["unresolved"].as_array().expect("unresolved") {
        if case.obs.iter().any(|o| o.id == u["obstacle"]) {
            let key = (u["arm"].to_string(), u["obstacle"].to_string());
            if !seen.contains(&key) {
                seen.push(key);
            }
        }
    }
    seen.len()
}

#[test]
fn on_the_examples_the_planner_picks_the_most_stable_valid_via_posture_within_one_degree() {
    run(false);
}

/// About two minutes of a test build on two cores, so not in the default
/// run: `cargo test --test it oracle:: -- --ignored --nocapture`.
#[test]
#[ignore = "two minutes; run with --ignored (docs/method.md §5)"]
fn on_generated_scenes_the_planner_comes_within_one_degree_of_brute_force_or_is_known_short() {
    run(true);
}

fn run(with_scenes: bool) {
    let started = Instant::now();
    let mut files = load(&examples_dir(), "examples", false);
    if with_scenes {
        files.extend(load(&scenes_dir(), "scenes", true));
    }
    let cases: Vec<Case> = parallel_map(&files, |(name, generated, body)| {
        let req: Value = serde_json::from_str(body).unwrap_or_else(|e| panic!("{name}: {e}"));
        let sk = skeleton_of(&req, name);
        let (plan, failed) = match plan_value(body.as_bytes()) {
            Ok(plan) => (plan, None),
            Err(why) => (
                serde_json::json!({ "status": "no answer", "keyframes": [], "corrections": [], "unresolved": [] }),
                Some(why),
            ),
        };
        let obs = obstacles(&req);
        Case { name: name.clone(), generated: *generated, req, sk, obs, plan, failed }
    });
    let planned_s = started.elapsed().as_secs_f64();
    let generated = cases.iter().filter(|c| c.generated).count();
    eprintln!("planned {} scenes ({generated} generated) in {planned_s:.1} s", cases.len());
    let mut failures: Vec<String> = Vec::new();
    for c in &cases {
        if let Some(why) = &c.failed {
            failures.push(format!("{}: {why}", c.name));
        }
    }

    // Every correction against an obstacle (a self-collision is not this
    // test's subject), elbow tasks first: they take longest.
    let mut jobs: Vec<(usize, usize)> = Vec::new();
    for (i, case) in cases.iter().enumerate() {
        for (k, c) in case.plan["corrections"].as_array().expect("corrections").iter().enumerate() {
            if case.obs.iter().any(|o| o.id == c["obstacle"]) {
                jobs.push((i, k));
            }
        }
    }
    let elbow = |&(i, k): &(usize, usize)| cases[i].plan["corrections"][k]["task"] == "elbow";
    let mut order: Vec<usize> = (0..jobs.len()).collect();
    order.sort_by_key(|&j| !elbow(&jobs[j]));
    let done = parallel_map(&order, |&j| check_correction(&cases[jobs[j].0], jobs[j].1));
    let mut checked: Vec<Option<Checked>> = (0..jobs.len()).map(|_| None).collect();
    for (j, c) in order.into_iter().zip(done) {
        checked[j] = Some(c);
    }
    let checked: Vec<Checked> = checked.into_iter().map(|c| c.expect("checked")).collect();

    let mut excesses: Vec<f64> = Vec::new();
    let mut table = String::new();
    let _ = writeln!(
        table,
        "{:<34} {:>2} {:<5} {:>9} {:>9} {:>7}  {:<35}  {:<35}  planner selection",
        "scene",
        "k",
        "task",
        "planner θ",
        "oracle θ",
        "excess",
        "oracle posture (flex abd rot elbow)",
        "planner posture",
    );
    for c in &checked {
        let _ = writeln!(table, "{}", c.row);
        failures.extend(c.failures.iter().cloned());
        excesses.extend(c.excess);
    }

    // The generated scenes: each collides at first, and ends collision-free
    // unless listed as known to fail; and the oracle alone corrects it with
    // one via keyframe per collision.
    let generated_cases: Vec<&Case> = cases.iter().filter(|c| c.generated).collect();
    let chains = parallel_map(&generated_cases, |c| {
        let collisions = first_collisions(c);
        (collisions, oracle_chain(c))
    });
    let mut scenes = String::new();
    let _ = writeln!(
        scenes,
        "{:<34} {:<15} {:>5}  {:<44}  the oracle's own correction (its via postures, planner's detection)",
        "scene", "planner status", "corr.", "unresolved by the planner"
    );
    for (case, (collisions, (chain, vias, chain_log))) in generated_cases.iter().zip(&chains) {
        let status = case.plan["status"].as_str().unwrap_or("?");
        let corrections = case.plan["corrections"].as_array().expect("corrections");
        let against_obstacles = corrections.iter().filter(|c| case.obs.iter().any(|o| o.id == c["obstacle"])).count();
        let unresolved: Vec<String> = case.plan["unresolved"]
            .as_array()
            .expect("unresolved")
            .iter()
            .map(|u| format!("{} – {}: {}", u["limb"], u["obstacle"], u["reason"]).replace('"', ""))
            .collect();
        let _ = writeln!(
            scenes,
            "{:<34} {status:<15} {:>5}  {:<44}  {}: {vias} via(s) for {collisions} collision(s): {chain_log}",
            case.name,
            corrections.len(),
            unresolved.join(", "),
            match chain {
                Ok(()) => "collision_free".to_string(),
                Err(why) => format!("FAILS ({why})"),
            },
        );
        if *collisions == 0 {
            failures.push(format!("{}: collision-free as given: the scene tests nothing", case.name));
        }
        match chain {
            Err(why) => failures.push(format!("{}: the oracle cannot correct the scene: {why}", case.name)),
            Ok(()) if vias > collisions => failures
                .push(format!("{}: the oracle needed {vias} via keyframes for {collisions} collision(s)", case.name)),
            Ok(()) => {}
        }
        if against_obstacles == 0 {
            failures.push(format!("{}: the planner made no correction against an obstacle", case.name));
        }
        if status != "collision_free" {
            failures.push(format!("{}: ends {status}, not collision_free ({})", case.name, unresolved.join(", ")));
        }
    }
    // Known shortfalls are notes, not failures; one that no longer fails is noted too.
    let mut notes: Vec<String> = Vec::new();
    if with_scenes {
        for (n, why) in KNOWN_SHORT {
            let name = format!("scenes/{n}");
            assert!(cases.iter().any(|c| c.name == name), "KNOWN_SHORT names no scene {n}");
            let prefix = |f: &String| f.starts_with(&format!("{name} ")) || f.starts_with(&format!("{name}:"));
            let (known, rest): (Vec<String>, Vec<String>) = failures.drain(..).partition(prefix);
            failures = rest;
            if known.is_empty() {
                notes.push(format!("{n} is listed as known to fall short ({why}) but now passes"));
            }
            notes.extend(known.into_iter().map(|f| format!("known ({why}): {f}")));
        }
    }
    if !notes.is_empty() {
        eprintln!("\n{} note(s):\n{}", notes.len(), notes.join("\n"));
    }

    excesses.sort_by(f64::total_cmp);
    let median = if excesses.is_empty() { f64::NAN } else { excesses[excesses.len() / 2] };
    let within = excesses.iter().filter(|&&e| e <= TOLERANCE_DEG).count();
    // Failures first, the tables after them and the summary last: the end
    // of the output is what a reader sees.
    if !failures.is_empty() {
        eprintln!("\n{} failure(s):\n{}", failures.len(), failures.join("\n"));
    }
    eprintln!("\n{scenes}");
    eprintln!("{table}");
    eprintln!(
        "{} corrections against obstacles in {} scenes ({generated} generated); excess, planner θ − oracle θ (with \
         a divergence limit L, − max(oracle θ, L)): median {median:.3}°, max {:.3}°, {within} within \
         {TOLERANCE_DEG}°; planning {planned_s:.1} s, in all {:.1} s",
        checked.len(),
        cases.len(),
        excesses.last().copied().unwrap_or(f64::NAN),
        started.elapsed().as_secs_f64()
    );
    assert!(!with_scenes || generated >= 30, "only {generated} generated scenes");
    assert!(!checked.is_empty(), "no correction against an obstacle");
    assert!(failures.is_empty(), "{} failure(s), listed above the tables", failures.len());
}
