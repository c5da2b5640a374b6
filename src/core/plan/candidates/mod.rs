//! Step 5, candidate intermediate postures, with their mobility (step 6)
//! (paper section 4.2; docs/contract.md §3; docs/method.md, "Candidate search").
//!
//! The paper takes its candidate set from an earlier paper we cannot read;
//! this is our design. A via posture is described by four numbers:
//! - where the task extremity passes: a direction `φ` on the circle about
//!   the obstacle's core perpendicular to the extremity's interpolated
//!   velocity (so every side: beyond it, between it and the body, above,
//!   below), its tilt `τ` out of that plane along the velocity (so the
//!   directions cover the sphere about the core), and the gap `g` from the
//!   obstacle's surface, inside `proximity`;
//! - the arm's redundancy there, the *swivel* `ψ`: for the hand task the
//!   elbow's angle about the shoulder–hand line, for the elbow task the
//!   forearm's about the upper arm.
//!
//! Each description is solved in closed form ([`crate::core::ik`]), so the
//! whole arm, not only its extremity, moves round the obstacle. The search
//! is coarse to fine and bounded: a grid of [`DIRECTIONS`] × [`GAPS`] ×
//! [`SWIVELS`] nearest the interpolated posture first, then a compass
//! search (halving steps) from the [`REFINE_CENTERS`] most stable valid
//! postures and a joint-space polish, at most [`CANDIDATE_BUDGET`]
//! candidates in all. With a divergence limit every stage stops at the
//! first acceptable candidate (valid, at or under the limit, its path
//! clear), so a loose limit ends in the coarse grid and a tight one
//! searches as far as it must.
//!
//! Each candidate is checked, cheapest test first: DOF limits, collisions of
//! the whole arm (all obstacles, and the body when self-collision is on,
//! with clearance), proximity to the obstacle; then its mobility and
//! divergence; then, for those that could be chosen, the path its insertion
//! makes (`path`).
//!
//! Arms the closed form cannot solve (custom skeletons with other shoulder
//! shapes) get the ring of targets reached by damped least squares, with the
//! swivel left to the solver.

mod certify;
mod descent;
mod evaluate;
use descent::Descended;
mod search;

use crate::core::collision::{
    capsules_into, pair_distance_lower_bound, pair_separation, Capsule, Obstacle, Other, Pair, Target,
};
use crate::core::ik::{any_perpendicular, solve_ik, ArmAngles, ArmIk};
use crate::core::kinematics::{forward, forward_subtree, Frames};
use crate::core::mobility::{divergence_of, preference, task_point, Ellipsoid, TaskPoint};
use crate::core::plan::path::{PathJudge, PathVerdict, Watch};
use crate::core::skeleton::{Arm, DofId, LimbId, Skeleton, LIMIT_SLACK_DEG};
use nalgebra::{Point3, Vector3};
use serde::Serialize;
use std::collections::HashMap;
use std::f64::consts::{PI, TAU};
use std::time::Instant;

/// Directions on the circle about the obstacle in the coarse grid: every 30°.
pub const DIRECTIONS: usize = 12;

/// Gaps of the coarse grid from the obstacle surface, as fractions of the
/// band between `clearance` and `proximity`: a near and a wide pass.
pub const GAPS: [f64; 2] = [0.25, 0.6];

/// Swivel angles of the coarse grid, evenly about the full turn from the
/// interpolated posture's own: every 60°.
pub const SWIVELS: usize = 6;

/// The compass search starts from this many of the most stable valid
/// postures of the grid (distinct ones: different sides of the obstacle).
pub const REFINE_CENTERS: usize = 6;

/// First steps of the compass search in (φ, gap fraction, ψ, tilt);
/// halved [`REFINE_LEVELS`] times: the last steps are under 2°, 2% of the
/// band, 4° and 2°.
const REFINE_STEPS: [f64; 4] = [15.0 * PI / 180.0, 0.15, 30.0 * PI / 180.0, 15.0 * PI / 180.0];

/// Directions tilt at most this far out of the circle's plane (radians,
/// 75°): beyond, the direction runs along the extremity's own path.
const MAX_TILT: f64 = 75.0 * PI / 180.0;

/// The joint-space polish starts from this many postures…
const POLISH_CENTRES: usize = 4;

/// …with steps of this many degrees on each model DOF, halved down to
/// [`POLISH_MIN_STEP_DEG`]: the oracle's grid resolution is a degree.
const POLISH_STEP_DEG: f64 = 16.0;

/// The polish's finest step, degrees.
const POLISH_MIN_STEP_DEG: f64 = 0.5;

/// Halvings of the compass search's steps.
const REFINE_LEVELS: usize = 3;

/// Most candidates weighed for one correction: the coarse grid (at most
/// 12 × 2 × 6 × 2 elbow branches), the refinement and the polish together.
/// Below about 600 the polish is cut short on the paper's scenes (Cy ends
/// 2.9° rather than 0.1° from the optimum).
pub const CANDIDATE_BUDGET: usize = 800;

/// Most path checks of each search stage (each re-interpolates the arm
/// over the animation and certifies it): the refinement's centres and
/// improvements, then the polish's.
const PATH_CHECK_BUDGET: usize = 120;

/// Two postures whose model DOFs round to the same multiple of this
/// (degrees) are one: far below what a viewer or the divergence can tell.
const SAME_POSTURE_DEG: f64 = 0.01;

/// How far outside the obstacle's reach the surface-finding rays start (metres).
const RAY_MARGIN: f64 = 0.01;

/// Fallback ring (no closed form): gaps as fractions of the band.
const FALLBACK_RINGS: [f64; 3] = [0.25, 0.5, 0.8];

/// Why a candidate was kept or discarded.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Status {
    /// Clear, within limits, within proximity, and (when checked) its path clears.
    Valid,
    /// The arm touches an obstacle or the body (closer than clearance).
    Collides,
    /// A model DOF is outside its limits.
    JointLimit,
    /// The task limb does not pass within `proximity` of the obstacle.
    TooFar,
    /// Inserted, it leaves the arm hitting the obstacle between its
    /// neighbouring keyframes, or makes a new collision.
    PathCollides,
}

/// Where a candidate's path check stands.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PathState {
    /// Not checked (its status is about the posture alone).
    Unchecked,
    /// Passed the search's quick check; the full check is still to come.
    Promising,
    /// Checked: the path clears.
    Clear,
    /// Checked: it collides; `reduces` when it still shortens the contact
    /// and makes no new one.
    Collides {
        /// A partial correction.
        reduces: bool,
    },
}

/// One weighed posture and its diagnostics.
#[derive(Debug, Clone)]
pub struct Candidate {
    /// Full pose, degrees (only the arm's model DOFs differ from q*).
    pub pose: Vec<f64>,
    /// Verdict.
    pub status: Status,
    /// Human-readable detail of a discard (which limit, which contact).
    pub reason: Option<String>,
    /// Signed distance of the task limb to the obstacle, metres (a limb
    /// whose axis enters the obstacle reports minus its radius).
    pub distance: f64,
    /// Divergence from the preferred axis or plane, degrees (once the
    /// posture alone is valid).
    pub divergence_deg: Option<f64>,
    /// Ellipsoid class (with the divergence).
    pub ellipsoid: Option<Ellipsoid>,
    /// Eigenvalues of W, ascending (with the divergence).
    pub eigenvalues: Option<[f64; 3]>,
    /// The extremity target aimed at, world frame.
    pub target: Point3<f64>,
    /// Euclidean distance to q* over the model DOFs, radians.
    pub deviation: f64,
    /// The path check.
    pub path: PathState,
    /// How far the posture misses being valid by itself, metres: for
    /// `collides` how far inside clearance its worst contact is, for
    /// `too_far` how far beyond proximity; 0 otherwise. It steers the
    /// refinement towards validity when the grid found nothing valid.
    pub shortfall: f64,
}

/// Divergence of the worst kind (degrees), counted for a valid candidate
/// that has none recorded: a line's angle to a line is at most 90°.
pub const WORST_DIVERGENCE_DEG: f64 = 90.0;

impl Candidate {
    /// θ, the divergence by which candidates are weighed (degrees): the
    /// recorded one, else the worst.
    pub fn theta(&self) -> f64 {
        self.divergence_deg.unwrap_or(WORST_DIVERGENCE_DEG)
    }
}

/// Everything the generator needs about one correction.
pub struct Setup<'a> {
    /// The skeleton.
    pub sk: &'a Skeleton,
    /// The arm being corrected.
    pub arm: &'a Arm,
    /// The request's obstacles.
    pub obstacles: &'a [Obstacle],
    /// What to keep clear of.
    pub other: Other,
    /// The task extremity.
    pub point: TaskPoint,
    /// The limb that ends at the task point (upper arm for the elbow, the
    /// hand-point limb for the hand): its gap is what `proximity` bounds.
    pub limb: LimbId,
    /// Interpolated pose at TCol, degrees.
    pub q_star: &'a [f64],
    /// World velocity of the task extremity at TCol, m/s.
    pub velocity: Vector3<f64>,
    /// Pairs that involve this arm (obstacles and, optionally, the body).
    pub pairs: &'a [Pair],
    /// Minimum gap, metres.
    pub clearance: f64,
    /// Maximum gap of the task limb to the obstacle, metres.
    pub proximity: f64,
    /// Accept the first candidate at or under this divergence.
    pub divergence_limit_deg: Option<f64>,
    /// Stop early past this instant.
    pub deadline: Option<Instant>,
}

/// Counters for the response's stats.
#[derive(Debug, Default, Clone, Copy)]
pub struct Counters {
    /// Candidates built and checked.
    pub candidates: u64,
    /// Exact distance queries made.
    pub queries: u64,
}

/// The candidates of one correction.
#[derive(Debug, Clone)]
pub struct Search {
    /// In generation order.
    pub candidates: Vec<Candidate>,
    /// With a divergence limit: the index of the first acceptable
    /// candidate, where generation stopped.
    pub accepted: Option<usize>,
}

impl Setup<'_> {
    fn target<'t>(&'t self, caps: &[Capsule]) -> Target<'t> {
        match self.other {
            Other::Obstacle(o) => Target::Obstacle(&self.obstacles[o]),
            Other::Limb(l) => Target::Limb(caps[l]),
        }
    }

    fn expired(&self) -> bool {
        self.deadline.is_some_and(|d| Instant::now() >= d)
    }
}

/// A description of a via posture (see the module docs).
#[derive(Debug, Clone, Copy)]
struct Params {
    /// Angle on the circle from the side of the interpolated extremity, radians.
    phi: f64,
    /// Gap as a fraction of the band `clearance..proximity`.
    gap: f64,
    /// Swivel, radians (absolute: the reference is the downward vertical).
    swivel: f64,
    /// Tilt of the direction out of the circle's plane, towards the
    /// extremity's velocity, radians: with `φ` a direction on the sphere
    /// about the obstacle's core.
    tilt: f64,
}

/// The circle of targets about the obstacle.
struct Ring {
    /// The point of the obstacle's core nearest the interpolated extremity.
    centre: Point3<f64>,
    /// The circle's normal: the extremity's direction of travel.
    normal: Vector3<f64>,
    /// In-plane axes; `u0` points from the obstacle to the extremity.
    u0: Vector3<f64>,
    u1: Vector3<f64>,
    /// The extremity's own radius (the limb ending there).
    radius: f64,
}

/// Builds and checks the candidates of one correction. `path` judges the
/// path a candidate's insertion makes: with `false` the quick check (see
/// `PathCheck::quick`), called only for
/// candidates valid by themselves, at most `PATH_CHECK_BUDGET` (120) times
/// a stage; with `true` the full one, called with a divergence limit for a
/// candidate about to be accepted, so that the search goes on when its path
/// does not clear after all.
pub fn generate(setup: &Setup, counters: &mut Counters, path: &mut dyn PathJudge) -> Search {
    let mut g = Generator::new(setup, counters, path);
    match ArmIk::new(setup.sk, setup.arm, &g.frames, setup.q_star) {
        Some(ik) => {
            g.coarse(&ik);
            // Descents from the grid's best; the compass refinement and the
            // joint-space polish only where they certify nothing, the
            // polish alone where the path stopped them short. With a
            // divergence limit they run too until one candidate is
            // acceptable (each stage stops at the first).
            if g.accepted.is_none() {
                // What the grid's postures were before the descents
                // certified some of them: a fallback starts from that.
                let grid: Vec<(Status, Option<String>, PathState)> =
                    g.out.iter().map(|c| (c.status, c.reason.clone(), c.path)).collect();
                match g.descend() {
                    Descended::Optimum => {}
                    Descended::Bisected => g.polish(),
                    Descended::Nothing if !g.cut && g.accepted.is_none() => {
                        // The enumeration as it would have run without the
                        // descents, with a budget of its own.
                        for (c, (status, reason, path)) in g.out.iter_mut().zip(grid) {
                            (c.status, c.reason, c.path) = (status, reason, path);
                        }
                        g.path_checks = 0;
                        g.budget_from = g.out.len();
                        g.refine(&ik);
                        g.polish();
                    }
                    Descended::Nothing => {}
                }
            }
        }
        None => g.fallback(),
    }
    for (i, verdict) in std::mem::take(&mut g.uncertified) {
        mark_path(&mut g.out[i], verdict);
    }
    Search { candidates: g.out, accepted: g.accepted }
}

struct Generator<'s, 'c, 'p> {
    setup: &'s Setup<'s>,
    counters: &'c mut Counters,
    path: &'p mut dyn PathJudge,
    path_checks: usize,
    /// Frames at q* outside the arm; the arm's joints are recomputed per candidate.
    frames: Frames,
    base_caps: Vec<Capsule>,
    caps: Vec<Capsule>,
    ring: Ring,
    /// +1 for an arm on the −X side of the root (the figure's right), −1 on
    /// the other: swivel steps turn the mirrored way on mirrored arms.
    side: f64,
    /// The description each candidate came from (closed form only).
    params: Vec<Option<Params>>,
    out: Vec<Candidate>,
    /// Postures already weighed, by their angles in [`SAME_POSTURE_DEG`] steps.
    seen: HashMap<[i64; 4], usize>,
    /// With a divergence limit: acceptable candidates whose full path check
    /// failed, with its verdict, recorded on them when the search ends.
    uncertified: Vec<(usize, PathVerdict)>,
    cut: bool,
    accepted: Option<usize>,
    /// Candidates before this index do not count against the budget: the
    /// enumeration that follows descents which certified nothing has a
    /// budget of its own.
    budget_from: usize,
    /// Where the path of a candidate failed, when the check said.
    failed_at: HashMap<usize, Watch>,
}

impl<'s, 'c, 'p> Generator<'s, 'c, 'p> {
    fn new(setup: &'s Setup<'s>, counters: &'c mut Counters, path: &'p mut dyn PathJudge) -> Self {
        let sk = setup.sk;
        let frames = forward(sk, setup.q_star);
        let mut base_caps = Vec::with_capacity(sk.limbs.len());
        capsules_into(sk, &frames, &mut base_caps);
        let target = setup.target(&base_caps);
        let (e_star, _) = task_point(sk, setup.arm, &frames, setup.point);
        // The circle's centre is inside the obstacle, on its core: rays from
        // it leave through the surface on every side, ends included.
        let c = target.core_point(&e_star);
        let (lo, hi) = target.bounds();
        let centre = Point3::from((lo.coords + hi.coords) * 0.5);
        // Up, forwards and left are the figure's, so a figure turned in the
        // world, in a scene turned with it, is searched in the same order.
        let up_axis = frames.figure_direction(Vector3::y());
        let normal = unit_or(setup.velocity, || fallback_normal(&(e_star - c), &up_axis));
        // The first direction points from the obstacle towards the extremity,
        // so the first candidates are those nearest the interpolated path.
        let toward = if (e_star - c).norm() > 1e-9 { e_star - c } else { e_star - centre };
        let u0 = unit_or(toward - normal * toward.dot(&normal), || any_perpendicular(&normal));
        // The circle's sense, and the swivel's, must not depend on the
        // handedness of the cross product: mirrored arms in mirrored scenes
        // must be searched in mirrored order. The circle turns upwards
        // first (else forwards); swivels turn by the arm's side.
        let mut u1 = normal.cross(&u0);
        let (up, forwards) = (u1.dot(&up_axis), u1.dot(&frames.figure_direction(Vector3::z())));
        let up = if up.abs() > 1e-9 { up } else { forwards };
        if up < 0.0 {
            u1 = -u1;
        }
        let radius = match setup.point {
            TaskPoint::Elbow => sk.limbs[setup.arm.upper].radius.max(sk.limbs[setup.arm.lower].radius),
            TaskPoint::Hand => sk.limbs[setup.arm.hand_point_limb].radius,
        };
        let root = sk.root();
        let left = frames.figure_direction(Vector3::x());
        let side = if (frames.origin(setup.arm.shoulder) - frames.origin(root)).dot(&left) <= 0.0 { 1.0 } else { -1.0 };
        Self {
            setup,
            counters,
            path,
            path_checks: 0,
            frames,
            caps: base_caps.clone(),
            base_caps,
            ring: Ring { centre: c, normal, u0, u1, radius },
            side,
            params: Vec::new(),
            out: Vec::new(),
            seen: HashMap::new(),
            uncertified: Vec::new(),
            cut: false,
            accepted: None,
            budget_from: 0,
            failed_at: HashMap::new(),
        }
    }

    fn full(&self) -> bool {
        self.out.len() - self.budget_from >= CANDIDATE_BUDGET || self.accepted.is_some() || self.cut
    }

    /// Whether the search must stop: the budget is spent, the first
    /// acceptable candidate is found, or the deadline has passed (noted in
    /// `cut`).
    fn stop(&mut self) -> bool {
        if self.setup.expired() {
            self.cut = true;
        }
        self.full()
    }

    /// The extremity target a description names: on the circle (shifted by
    /// `shift`) in direction `φ`, `gap` beyond the obstacle's surface.
    fn goal(&self, p: &Params) -> Point3<f64> {
        self.goal_beyond(self.surface(p), p)
    }

    /// Where the direction of `p` (its `φ` and tilt) leaves the obstacle's
    /// surface, with the direction: what every gap and swivel of that
    /// direction shares.
    fn surface(&self, p: &Params) -> (Point3<f64>, Vector3<f64>) {
        let r = &self.ring;
        let c = r.centre;
        let u = (r.u0 * p.phi.cos() + r.u1 * p.phi.sin()) * p.tilt.cos() + r.normal * p.tilt.sin();
        let target = self.setup.target(&self.base_caps);
        // Walk a ray from outside back towards c: the first hit is the
        // surface on the side u points to. It starts just beyond the
        // obstacle's reach along u (its support function), which keeps it short.
        let reach = target.extent(&c, &u).max(0.0) + RAY_MARGIN;
        let origin = c + u * reach;
        let surface = match target.cast_ray(&origin, &(-u), reach) {
            Some(toi) => origin - u * toi,
            None => c,
        };
        (surface, u)
    }

    /// The target `p`'s gap beyond where its direction leaves the surface
    /// (see [`Generator::surface`]).
    fn goal_beyond(&self, (surface, u): (Point3<f64>, Vector3<f64>), p: &Params) -> Point3<f64> {
        let band = self.setup.proximity - self.setup.clearance;
        surface + u * (self.ring.radius + self.setup.clearance + p.gap.clamp(0.0, 1.0) * band)
    }

    /// The postures a description names (up to two elbow branches for the hand).
    fn solve(&self, ik: &ArmIk, p: &Params) -> (Point3<f64>, Vec<ArmAngles>) {
        self.solve_for(ik, self.goal(p), p)
    }

    /// [`Generator::solve`] with the target `goal` that `p` names.
    fn solve_for(&self, ik: &ArmIk, goal: Point3<f64>, p: &Params) -> (Point3<f64>, Vec<ArmAngles>) {
        let sols = match self.setup.point {
            TaskPoint::Hand => ik
                .flexions_for_reach((goal - ik.shoulder()).norm())
                .into_iter()
                .filter_map(|flex| ik.reach_hand(&goal, p.swivel, flex))
                .collect(),
            TaskPoint::Elbow => ik.place_elbow(&goal, p.swivel, ik.q_star()[3]).into_iter().collect(),
        };
        (goal, sols)
    }
}

/// Records a path verdict on a candidate; whether the path clears.
pub fn mark_path(c: &mut Candidate, verdict: PathVerdict) -> bool {
    match verdict {
        PathVerdict::Clear => {
            c.path = PathState::Clear;
            true
        }
        PathVerdict::Collides { reason, reduces, .. } => {
            c.path = PathState::Collides { reduces };
            c.status = Status::PathCollides;
            c.reason = Some(reason);
            false
        }
    }
}

/// The refinement's order of merit, smaller better: a valid posture by
/// its divergence (degrees, 0–90); one whose path collides after it; then
/// collisions by how deep, postures too far by how far (millimetres, offset
/// past every valid one); limit breaks last.
fn objective(c: &Candidate) -> f64 {
    let theta = c.theta();
    match c.status {
        Status::Valid => theta,
        Status::PathCollides => 100.0 + theta,
        Status::Collides => 200.0 + 1e3 * c.shortfall,
        Status::TooFar => 300.0 + 1e3 * c.shortfall,
        Status::JointLimit => 1e6,
    }
}

fn unit_or(v: Vector3<f64>, f: impl FnOnce() -> Vector3<f64>) -> Vector3<f64> {
    let n = v.norm();
    if n > 1e-9 {
        v / n
    } else {
        f()
    }
}

/// A circle normal when the extremity stands still: perpendicular to the
/// approach direction, preferring the figure's vertical `up`.
fn fallback_normal(approach: &Vector3<f64>, up: &Vector3<f64>) -> Vector3<f64> {
    let a = unit_or(*approach, Vector3::z);
    unit_or(up - a * a.dot(up), || any_perpendicular(&a))
}
