//! Oracle for the choice of via posture (paper section 4.2; docs/contract.md §3
//! steps 5–7): for every correction the planner makes on the example
//! scenes against an obstacle, a brute-force search over the corrected
//! arm's four model DOFs finds the most stable valid posture — the smallest
//! divergence θ between the mobility ellipsoid's preferred axis (or plane)
//! at the task point and the direction from it to the obstacle — and the
//! planner's choice must come within 2° of it.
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
//!   re-interpolated motion, sampled at 40 even steps on each side of T up
//!   to its neighbouring keyframes, keeps every limb of A clear of O and
//!   brings no new collision (arm-A limb and another obstacle, or a
//!   self-collision pair) that the motion without q did not have at the
//!   same time.
//!
//! θ(q) is the divergence between the mobility at P and the direction from
//! P to the point of O closest to it.
//!
//! The search: a full grid of every DOF's limits at steps of at most 10°,
//! then refinement (steps halving down to 1°) around the most stable grid
//! cells and around the most stable one whose path is clear; statically
//! valid postures are ranked by θ and path-checked in that order until one
//! passes. Grown to a 5° grid and 20–40 refinement seeds, the answers move
//! by less than 0.2°. Two things keep it inside a minute of a debug build:
//! cheap rejections first (a whole shoulder cell at once where the upper
//! arm collides or the task limb cannot reach O; hull bounds before exact
//! parry distances), and a plain-arithmetic transcription of the mobility
//! equations for ranking (see [`fast_theta`]), spot-checked against the
//! library's; every θ reported or compared is the library's.
//!
//! Asserted, per correction: the planner's selection is valid by the rules
//! above; its reported divergence is within 2° of the oracle's best; and,
//! as self-checks, the oracle's θ of the planner's selection equals the
//! reported one to 1e-9 (the oracle rebuilt the same q*), the oracle's best
//! passes the same full check, and a valid selection of the planner is not
//! more than 1° better than the oracle's best (the search missed nothing).

// Matrix arithmetic reads best with index loops.
#![allow(clippy::needless_range_loop)]

use nalgebra::{Isometry3, Point3, Quaternion, Translation3, UnitQuaternion, Vector3};
use parry3d_f64::query;
use parry3d_f64::shape::{Ball, Capsule, Cuboid, Cylinder, Shape};
use serde_json::Value;
use std::collections::HashMap;
use std::fmt::Write as _;
use std::time::Instant;
use viapoint::api::Engine;
use viapoint::core::kinematics::{forward, forward_subtree, Frames};
use viapoint::core::mobility::{classify, divergence, mobility, Ellipsoid, TaskPoint, PINV_RELATIVE_CUTOFF};
use viapoint::core::scene::{DEFAULT_CLEARANCE, DEFAULT_PROXIMITY};
use viapoint::core::skeleton::{builtin, Arm, Skeleton};
use viapoint::core::spline::Spline;

/// The planner's selection may be this much less stable than the oracle's.
const TOLERANCE_DEG: f64 = 2.0;

/// The oracle's own accuracy: a valid posture of the planner more stable
/// than the oracle's best by more than this means the search missed it.
const ORACLE_ACCURACY_DEG: f64 = 1.0;
/// Coarse grid: at most this many degrees between neighbouring values.
const GRID_STEP_DEG: f64 = 10.0;
/// Refinement halves the step from the grid's down to at most this.
const FINEST_STEP_DEG: f64 = 1.0;
/// Refinement starts from this many of the best grid cells.
const REFINE_SEEDS: usize = 6;
/// Even samples of the path check on each side of T.
const PATH_SAMPLES_PER_SIDE: usize = 40;
/// A keyframe this close to T (as a fraction of the animation's span) is
/// the same instant: the correction replaces its arm DOFs.
const SAME_TIME_FRACTION: f64 = 1e-3;
/// Every this many statically valid postures, the fast θ is compared with
/// the library's.
const FAST_THETA_CHECK: usize = 50;
/// The two θ must agree to this, degrees.
const FAST_THETA_TOLERANCE_DEG: f64 = 1e-6;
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
}

fn limb(sk: &Skeleton, frames: &Frames, l: usize) -> Limb {
    let limb = &sk.limbs[l];
    Limb { a: v3(&frames.point(limb.joint, &limb.start)), b: v3(&frames.point(limb.joint, &limb.end)), r: limb.radius }
}

/// Capsule distance of two limbs: that of their segments less both radii.
fn limbs_distance(x: &Limb, y: &Limb) -> f64 {
    segment_closest(&x.a, &x.b, &y.a, &y.b).0 - x.r - y.r
}

/// Whether two limbs keep `clearance` apart (touching never does).
fn limbs_clear(x: &Limb, y: &Limb, clearance: f64) -> bool {
    // Bounding spheres first: most pairs are far apart.
    let (cx, cy) = (along(&x.a, &sub(&x.b, &x.a), 0.5), along(&y.a, &sub(&y.b, &y.a), 0.5));
    let reach = 0.5 * norm(&sub(&x.b, &x.a)) + x.r + 0.5 * norm(&sub(&y.b, &y.a)) + y.r;
    if norm(&sub(&cx, &cy)) - reach >= clearance.max(1e-12) {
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
}

impl Obstacle {
    /// Exact distance from a limb (0 when they intersect), by parry.
    fn distance(&self, c: &Limb) -> f64 {
        let cap = Capsule::new(point(&c.a), point(&c.b), c.r);
        query::distance(&Isometry3::identity(), &cap, &self.iso, self.shape.as_ref()).expect("supported shape pair")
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
            other => panic!("the oracle does not model obstacle shape '{other}'"),
        };
        out.push(Obstacle { id: o["id"].as_str().expect("id").to_string(), shape, iso, hull });
    }
    out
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
    // Pseudo-inverse with the library's relative cut-off.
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
            },
        };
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
        let caps = self.arm_caps(f, &self.caps_star);
        // The elbow task's proximity is the upper arm's: checked with it.
        let proximity_checked = shoulder_checked && self.task == TaskPoint::Elbow;
        if !proximity_checked && !self.proximity_ok(&caps) {
            return None;
        }
        let clear = self
            .arm
            .limbs
            .iter()
            .all(|&l| (shoulder_checked && l == self.arm.upper) || self.limb_clear(&caps, l, false));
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
        for stride in [16, 8, 4, 2, 1] {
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

    /// Whether inserting q at T keeps the arm clear of O between T's
    /// neighbouring keyframes and brings no new collision there.
    fn path_ok(&self, q: &[f64]) -> bool {
        self.path_violation(q).is_none()
    }

    /// The first sample (coarsest first: most failing postures fail on a
    /// wide stretch, so few samples settle them) where the path breaks a rule.
    fn path_violation(&self, q: &[f64]) -> Option<String> {
        let (keys, _) = self.trial_keys(q, self.path.replace);
        let trial = spline(&keys);
        let watched = self.watched();
        let o = &self.obstacles[self.o];
        let on_arm: Vec<bool> =
            (0..self.sk.dof_count).map(|d| self.arm.joints.contains(&self.sk.dof_owner(d).0)).collect();
        for &s in &self.path.order {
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
            if let Some(&l) = self.arm.limbs.iter().find(|&&l| !o.clear(&caps[l], self.clearance)) {
                return Some(format!("{} within clearance of {} at t = {t:.4}", self.sk.limbs[l].name, o.id));
            }
            for (i, &w) in watched.iter().enumerate() {
                if !self.path.before[s][i] && self.collided(&caps, w) {
                    let (a, b) = match w {
                        Watched::Obstacle(l, o) => (self.sk.limbs[l].name.as_str(), self.obstacles[o].id.as_str()),
                        Watched::Limbs(a, b) => (self.sk.limbs[a].name.as_str(), self.sk.limbs[b].name.as_str()),
                    };
                    return Some(format!("new collision {a} – {b} at t = {t:.4}"));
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
        // Refinement seeds: the most stable grid cells, whatever their path,
        // and the most stable one whose path is clear.
        let mut seeds: Vec<[f64; 4]> = pool.iter().take(REFINE_SEEDS).map(|c| c.q4).collect();
        if let Some(b) = &grid_best {
            if !seeds.contains(&b.q4) {
                seeds.push(b.q4);
            }
        }
        let started = Instant::now();
        for seed in seeds {
            self.refine(seed, &mut pool, &mut cache, &mut stats);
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
    /// [`FINEST_STEP_DEG`]: first a 5×5×5×5 lattice at half the grid step
    /// (reaching the neighbouring cells), then 3×3×3×3 lattices at each
    /// halved step around the current centre. The centre moves to the
    /// lattice's most stable posture that passes the path check (while none
    /// has, to its most stable static one).
    fn refine(&self, seed: [f64; 4], pool: &mut Vec<Found>, cache: &mut PathCache, stats: &mut Stats) {
        let g = self.grid_values();
        let mut step = [0, 1, 2, 3].map(|k| g[k][1] - g[k][0]);
        let mut centre = seed;
        let mut chain_best = f64::INFINITY;
        let mut reach = 2.0;
        while step.iter().any(|&s| s > FINEST_STEP_DEG) {
            step = step.map(|s| (s / 2.0).max(FINEST_STEP_DEG));
            let offsets: Vec<f64> = if reach == 2.0 { vec![-2.0, -1.0, 0.0, 1.0, 2.0] } else { vec![-1.0, 0.0, 1.0] };
            reach = 1.0;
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
            if let Some(&ok) = cache.0.get(&key) {
                return ok;
            }
            stats.path_checks += 1;
            let ok = self.path_ok(&self.pose(&c.q4));
            cache.0.insert(key, ok);
            ok
        })
    }
}

/// Path-check results by posture (the bits of its four angles).
#[derive(Default)]
struct PathCache(HashMap<[u64; 4], bool>);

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

#[test]
fn the_planner_picks_the_most_stable_valid_via_posture_within_two_degrees() {
    let started = Instant::now();
    let mut names: Vec<String> = std::fs::read_dir(examples_dir())
        .expect("examples folder")
        .map(|e| e.expect("entry").file_name().to_string_lossy().into_owned())
        .filter(|n| n.ends_with(".json") && n != "mobility_right_hand.json")
        .collect();
    names.sort();
    let mut table = String::new();
    let _ = writeln!(
        table,
        "{:<14} {:>2} {:<5} {:>9} {:>9} {:>7}  {:<35}  {:<35}  planner selection",
        "example",
        "k",
        "task",
        "planner θ",
        "oracle θ",
        "excess",
        "oracle posture (flex abd rot elbow)",
        "planner posture",
    );
    let mut failures: Vec<String> = Vec::new();
    let mut excesses: Vec<f64> = Vec::new();
    let mut checked = 0;
    for name in &names {
        let body = std::fs::read_to_string(format!("{}/{name}", examples_dir())).expect("example");
        let req: Value = serde_json::from_str(&body).expect("example JSON");
        let skeleton_name = req["skeleton"].as_str().unwrap_or("adult-50th");
        let sk = builtin(skeleton_name).unwrap_or_else(|| panic!("{name}: built-in skeleton {skeleton_name}"));
        let plan = serde_json::to_value(Engine::default().plan_bytes(body.as_bytes()).expect("a valid request"))
            .expect("serialises");
        let opts = &req["options"];
        let clearance = opts["clearance"].as_f64().unwrap_or(DEFAULT_CLEARANCE);
        let proximity = opts["proximity"].as_f64().unwrap_or(DEFAULT_PROXIMITY);
        let self_collision = opts["self_collision"].as_bool().unwrap_or(true);
        let obs = obstacles(&req);
        let input: Vec<(f64, Vec<f64>)> =
            req["keyframes"].as_array().expect("keyframes").iter().map(|k| keyframe(&sk, k)).collect();
        let answer = plan["keyframes"].as_array().expect("keyframes");
        let corrections = plan["corrections"].as_array().expect("corrections");
        for (k, c) in corrections.iter().enumerate() {
            let obstacle = c["obstacle"].as_str().expect("obstacle");
            let Some(o) = obs.iter().position(|x| x.id == obstacle) else {
                continue; // a self-collision: not this test's subject
            };
            checked += 1;
            let tag = format!("{name} correction {k}");
            let arm = &sk.arms[sk.arm_index(c["arm"].as_str().expect("arm")).expect("known arm")];
            let task = match c["task"].as_str().expect("task") {
                "hand" => TaskPoint::Hand,
                "elbow" => TaskPoint::Elbow,
                other => panic!("{tag}: unknown task {other}"),
            };
            // The keyframes in force when correction k was made.
            let mut keys = input.clone();
            for kf in answer {
                if kf["inserted"] == true && kf["correction"].as_u64().is_some_and(|i| (i as usize) < k) {
                    keys.push(keyframe(&sk, kf));
                }
            }
            keys.sort_by(|a, b| a.0.total_cmp(&b.0));
            let t = c["time"].as_f64().expect("time");
            let p = Problem::new(&sk, arm, &obs, o, task, clearance, proximity, self_collision, keys, t);

            // The planner's selection: q* with its candidate's arm joints.
            let sel = &c["candidates"][c["selected"].as_u64().expect("selected") as usize];
            let mut q_planner = p.q_star.clone();
            write_pose(&sk, &sel["pose"], &mut q_planner);
            let planner_theta = c["divergence_deg"].as_f64().expect("divergence");
            let own_theta = p.theta(&forward(&sk, &q_planner));
            if (own_theta - planner_theta).abs() > 1e-9 {
                failures.push(format!(
                    "{tag}: the oracle's θ of the planner's selection is {own_theta}, the planner reports \
                     {planner_theta} (the oracle's q* or geometry differs from the planner's)"
                ));
            }
            let verdict = p.check(&q_planner);
            if let Err(why) = &verdict {
                failures.push(format!("{tag}: the planner's selection is not valid: {why}"));
            }

            let search_started = Instant::now();
            let mut s = p.search();
            let elapsed = search_started.elapsed().as_secs_f64();
            s.stats.note_fast_theta(fast_theta(&p, &forward(&sk, &q_planner)), own_theta);
            eprintln!(
                "{tag}: {} shoulder cells, {} postures evaluated ({} skipped by the elbow hinge, {} at a gimbal \
                 lock), {} statically valid on the grid, {} path checks, grid best {:.3}°; fast θ checked {} times, worst difference \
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
            match &s.best {
                None => failures.push(format!("{tag}: the oracle found no valid posture")),
                Some(b) => {
                    // The oracle's answer passes the same full check as the
                    // planner's (with the kinematics of the whole body).
                    if let Err(why) = p.check(&p.pose(&b.q4)) {
                        failures.push(format!("{tag}: the oracle's own best posture fails the rules: {why}"));
                    }
                    excesses.push(planner_theta - b.theta);
                    if planner_theta > b.theta + TOLERANCE_DEG {
                        failures.push(format!(
                            "{tag} ({}): planner θ {planner_theta:.3}° > oracle best {:.3}° + {TOLERANCE_DEG}° \
                             (oracle posture {}, planner posture {})",
                            c["task"].as_str().unwrap_or("?"),
                            b.theta,
                            posture(&b.q4),
                            posture(&planner_q4)
                        ));
                    }
                    if verdict.is_ok() && planner_theta < b.theta - ORACLE_ACCURACY_DEG {
                        failures.push(format!(
                            "{tag}: the planner's valid selection (θ {planner_theta:.3}°) beats the oracle's best \
                             ({:.3}°) by more than {ORACLE_ACCURACY_DEG}°: the search missed it",
                            b.theta
                        ));
                    }
                }
            }
            let _ = writeln!(
                table,
                "{:<14} {:>2} {:<5} {:>9.3} {:>9.3} {:>7.3}  {:<35}  {:<35}  {}",
                name.trim_end_matches(".json"),
                k,
                c["task"].as_str().unwrap_or("?"),
                planner_theta,
                oracle_theta,
                planner_theta - oracle_theta,
                oracle_posture,
                posture(&planner_q4),
                match &verdict {
                    Ok(()) => "valid".to_string(),
                    Err(w) => format!("INVALID: {w}"),
                }
            );
        }
    }
    excesses.sort_by(f64::total_cmp);
    let median = if excesses.is_empty() { f64::NAN } else { excesses[excesses.len() / 2] };
    eprintln!("\n{table}");
    eprintln!(
        "{checked} corrections against obstacles; planner θ − oracle θ: median {median:.3}°, max {:.3}°; {:.1} s",
        excesses.last().copied().unwrap_or(f64::NAN),
        started.elapsed().as_secs_f64()
    );
    assert!(checked > 0, "no correction against an obstacle in the examples");
    assert!(failures.is_empty(), "{} failure(s):\n{}", failures.len(), failures.join("\n"));
}
