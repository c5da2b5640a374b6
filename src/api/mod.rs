//! The JSON contract (docs/contract.md §2, §4, §5): request shapes, their
//! validation into core types, and the answers of plan, batch, mobility and
//! skeletons. Shared by the CLI and the HTTP service; knows nothing of
//! either (no HTTP, no async).
//!
//! Raw bytes are parsed in [`request`] with JSON paths on every error, so a
//! client learns *where* its request is wrong; the [`Engine`] then checks
//! the rules JSON cannot express (known names, DOF counts, time order,
//! bounds) with the same paths.

pub mod convention;
pub mod export;
pub mod import;
pub mod problem;
pub mod request;
pub mod response;

pub use convention::Convention;
pub use request::{
    parse_json, parse_json_within, BatchRequest, KeyframeSpec, MobilityRequest, OptionsSpec, PlanRequest, RootSpec,
    SkeletonRef,
};

use crate::core::collision::{unit_quaternion, Obstacle};
use crate::core::error::{did_you_mean, Errors};
use crate::core::kinematics::forward;
use crate::core::limits::Limits;
use crate::core::mobility::{mobility, TaskPoint};
use crate::core::placement::{Placement, Reach};
use crate::core::plan::plan;
use crate::core::scene::{self, Keyframe, Options, Scene};
use crate::core::skeleton::{self, Skeleton, SkeletonSpec};
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use problem::{prefixed, Problem};
use response::{Plan, RootOut, RotationsOut, WarningOut};
use serde::de::DeserializeOwned;
use serde::Serialize;
use std::collections::{BTreeMap, HashMap};
use std::sync::{Arc, OnceLock};
use std::time::{Duration, Instant};

/// The default skeleton when a request names none.
pub const DEFAULT_SKELETON: &str = "adult-50th";

/// Joint angles in an input keyframe may exceed a limit by this much
/// (degrees) and still count as within it: exact limit values survive
/// decimal round trips in client code.
const KEYFRAME_LIMIT_SLACK_DEG: f64 = 1e-6;

/// The task points of a mobility request, as JSON names them.
const TASK_POINTS: [&str; 2] = ["hand", "elbow"];

/// Default `options.clamp_to_limits`: off, so an angle beyond a limit is a
/// mistake the client hears about (422) unless it asks for clamping.
pub const DEFAULT_CLAMP_TO_LIMITS: bool = false;

/// Obstacles all smaller than this across (metres, the diagonal of the
/// bounding box) under a centimetre convention suggest a scene in metres:
/// a forearm is 8 cm thick, so a scene of nothing but things smaller than
/// 5 cm is unlikely, while metres read as centimetres shrink anything
/// under 5 m (a wall, a table, a pole) below it.
const IMPLAUSIBLY_SMALL_M: f64 = 0.05;

// ---------------------------------------------------------------------------
// Answers
// ---------------------------------------------------------------------------

/// Answer of `POST /v1/mobility` (docs/contract.md §5).
#[derive(Debug, Clone, Serialize)]
pub struct MobilityResponse {
    /// `joint.dof` names in matrix order.
    pub dofs: Vec<String>,
    /// n×n, kg·m² per rad², rows.
    pub inertia: Vec<Vec<f64>>,
    /// 3×n, metres per radian, rows.
    pub jacobian: Vec<Vec<f64>>,
    /// 3×3, 1/kg, rows.
    pub mobility: Vec<Vec<f64>>,
    /// Ascending.
    pub eigenvalues: [f64; 3],
    /// Unit vectors, `eigenvectors[i]` for `eigenvalues[i]`.
    pub eigenvectors: [[f64; 3]; 3],
    /// `axis`, `plane` or `sphere`.
    pub ellipsoid: crate::core::mobility::Ellipsoid,
    /// v₁, the minor (least mobile) axis.
    pub preferred_axis: [f64; 3],
    /// v₃, only for a plane.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub plane_normal: Option<[f64; 3]>,
    /// World positions, metres.
    pub positions: Positions,
}

/// Arm positions of a mobility answer.
#[derive(Debug, Clone, Serialize)]
pub struct Positions {
    /// Shoulder joint origin.
    pub shoulder: [f64; 3],
    /// Elbow joint origin.
    pub elbow: [f64; 3],
    /// The task point.
    pub point: [f64; 3],
}

/// One batch result: a plan or a problem.
#[derive(Debug, Clone, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum BatchItem {
    /// The plan.
    Plan(Box<Plan>),
    /// Why this scene was rejected.
    Error(Problem),
}

// ---------------------------------------------------------------------------
// The engine
// ---------------------------------------------------------------------------

/// A moment after which no plan may start or compute, set once (by the
/// service when it begins to shut down); shared by every clone of an
/// [`Engine`].
#[derive(Debug, Default)]
pub struct Cutoff(OnceLock<Instant>);

impl Cutoff {
    /// Sets the moment; later calls change nothing.
    pub fn set(&self, at: Instant) {
        let _ = self.0.set(at);
    }

    /// The moment, once set.
    pub fn get(&self) -> Option<Instant> {
        self.0.get().copied()
    }
}

/// Validates requests and runs the core. Cheap to share across threads.
#[derive(Debug, Clone)]
pub struct Engine {
    limits: Limits,
    builtins: HashMap<&'static str, Arc<Skeleton>>,
    /// The server's own cap on a request's compute time.
    max_deadline: Option<Duration>,
    /// No plan computes past it (shutdown).
    cutoff: Arc<Cutoff>,
}

impl Default for Engine {
    fn default() -> Self {
        Self::new(Limits::default(), None)
    }
}

impl Engine {
    /// An engine with the given limits and deadline cap.
    pub fn new(limits: Limits, max_deadline: Option<Duration>) -> Self {
        let builtins = skeleton::BUILTIN_NAMES
            .iter()
            .map(|&n| (n, Arc::new(skeleton::builtin(n).expect("built-ins are valid"))))
            .collect();
        Self { limits, builtins, max_deadline, cutoff: Arc::default() }
    }

    /// This engine with `cutoff` shared: once it is set, a plan whose
    /// scene is built after it answers 503 `shutting-down` without
    /// computing, and every other plan's deadline is at most the cutoff.
    pub fn with_cutoff(mut self, cutoff: Arc<Cutoff>) -> Self {
        self.cutoff = cutoff;
        self
    }

    /// The limits in force.
    pub fn limits(&self) -> &Limits {
        &self.limits
    }

    /// Parses a raw JSON request body into `T` with the JSON path of any
    /// error (see [`parse_json`]).
    ///
    /// # Errors
    /// 400 for text that is not JSON, wherever the mistake is; 422 for JSON
    /// that is not an object, of the wrong shape, or with NaN, infinite or
    /// out-of-range numbers.
    pub fn parse<T: DeserializeOwned>(&self, body: &[u8]) -> Result<T, Problem> {
        request::parse_json_within(body, &self.limits).map(|(v, _)| v)
    }

    /// Validates a plan request into a scene (in glTF axes and metres,
    /// whatever the request's convention).
    ///
    /// # Errors
    /// 422 with every broken rule's path.
    pub fn scene(&self, req: PlanRequest, started: Instant) -> Result<Scene, Problem> {
        self.prepare(req, started).map(|p| p.scene)
    }

    /// A plan request validated and converted to the core's terms, with the
    /// warnings validation raised (clamped angles, a suspicious unit).
    fn prepare(&self, mut req: PlanRequest, started: Instant) -> Result<Prepared, Problem> {
        let convention = req.convention.unwrap_or_default();
        let mut e = Errors::default();
        convention.check(&req, &self.limits, &mut e);
        e.finish()?;
        convention.request_in(&mut req);
        let sk = self.skeleton(req.skeleton)?;
        let spec = req.options.unwrap_or_default();
        let clamp = spec.clamp_to_limits.unwrap_or(DEFAULT_CLAMP_TO_LIMITS);
        let options = self.options(spec, convention, started)?;
        let mut warnings = Vec::new();
        let (keyframes, placement) = self.keyframes(&sk, &req.keyframes, clamp, &mut warnings)?;
        self.check_output_frames(&options, &keyframes)?;
        let obstacles = Obstacle::from_specs(&req.obstacles, &self.limits).map_err(Problem::from)?;
        warnings.extend(units_suspect(&sk, &placement, &obstacles, convention));
        let scene = Scene { skeleton: sk, keyframes, obstacles, placement, options };
        Ok(Prepared { scene, warnings })
    }

    /// The baked frames an `output_rate_hz` asks for must fit the limit.
    fn check_output_frames(&self, o: &Options, keyframes: &[Keyframe]) -> Result<(), Problem> {
        let Some(rate) = o.output_rate_hz else { return Ok(()) };
        let span = keyframes[keyframes.len() - 1].time - keyframes[0].time;
        let n = crate::core::plan::bake::grid_len(span, rate);
        if n > self.limits.max_output_frames {
            return Err(Problem::field(
                "options.output_rate_hz",
                format!(
                    "{rate} Hz over {span} s is {n} frames; the limit is {} (--max-output-frames): lower the rate \
                     or split the clip",
                    self.limits.max_output_frames
                ),
            ));
        }
        Ok(())
    }

    /// Parses, validates and plans one request body.
    ///
    /// # Errors
    /// See [`Engine::parse`] and [`Engine::scene`].
    pub fn plan_bytes(&self, body: &[u8]) -> Result<Plan, Problem> {
        let started = Instant::now();
        let req: PlanRequest = self.parse(body)?;
        self.plan_request(req, started)
    }

    /// Validates and plans a parsed request, timing it.
    ///
    /// # Errors
    /// See [`Engine::scene`].
    pub fn plan_request(&self, req: PlanRequest, started: Instant) -> Result<Plan, Problem> {
        self.plan_and(req, started, |_| Ok(()), |_, _| ()).map(|(p, ())| p)
    }

    /// Validates and plans a parsed request as [`Engine::plan_request`]
    /// does, with two steps of the caller's: `check` of the validated scene
    /// before planning (a refusal costs no planning), and `also` of the
    /// scene and the planner's outcome after (a file written from them).
    /// The plan is the JSON answer, whatever the steps.
    ///
    /// # Errors
    /// See [`Engine::scene`]; and `check`'s.
    pub(crate) fn plan_and<T>(
        &self,
        req: PlanRequest,
        started: Instant,
        check: impl FnOnce(&Scene) -> Result<(), Problem>,
        also: impl FnOnce(&Scene, &crate::core::plan::Outcome) -> T,
    ) -> Result<(Plan, T), Problem> {
        let convention = req.convention.unwrap_or_default();
        let given_roots: Vec<Option<RootSpec>> = req.keyframes.iter().map(|k| k.root.clone()).collect();
        let Prepared { scene, warnings } = self.prepare(req, started)?;
        check(&scene)?;
        let outcome = plan(&scene);
        let extra = also(&scene, &outcome);
        let mut p = Plan::from_outcome(&scene.skeleton, &scene.obstacles, outcome);
        p.warnings.splice(0..0, warnings);
        place_answer(&mut p, &scene, &given_roots, convention);
        convention.answer_out(&mut p);
        p.stats.elapsed_ms = started.elapsed().as_secs_f64() * 1e3;
        Ok((p, extra))
    }

    /// One batch element: a JSON value that should be a plan request.
    pub fn plan_value(&self, v: serde_json::Value) -> BatchItem {
        let started = Instant::now();
        match request::from_value::<PlanRequest>(v).and_then(|r| self.plan_request(r, started)) {
            Ok(p) => BatchItem::Plan(Box::new(p)),
            Err(p) => BatchItem::Error(p),
        }
    }

    /// One batch element as its bytes (see [`request::parse_batch`]).
    pub fn plan_item(&self, item: &[u8]) -> BatchItem {
        let started = Instant::now();
        match request::parse_item::<PlanRequest>(item).and_then(|r| self.plan_request(r, started)) {
            Ok(p) => BatchItem::Plan(Box::new(p)),
            Err(p) => BatchItem::Error(p),
        }
    }

    /// Sampled frames an answer will hold: `frames` of the body, or of each
    /// batch item, that asks for `include_frames` (the option's defaults
    /// where absent). `items` is the number of batch items (`None` for a
    /// plan body).
    pub fn answer_frames(&self, scanned: &request::scan::Scanned, items: Option<usize>) -> u64 {
        let d = Options::default();
        let frames = |s: &request::scan::AnswerShape| {
            if s.include_frames.unwrap_or(d.include_frames) {
                s.frames.unwrap_or(d.frames as u64)
            } else {
                0
            }
        };
        match items {
            None => frames(&scanned.body),
            Some(n) => {
                let default = request::scan::AnswerShape::default();
                (0..n).map(|i| frames(scanned.items.get(&i).unwrap_or(&default))).sum()
            }
        }
    }

    /// Validates a batch's envelope.
    ///
    /// # Errors
    /// 422 when the batch is empty or over the limit.
    pub fn batch(&self, body: &[u8]) -> Result<BatchRequest, Problem> {
        let b: BatchRequest = self.parse(body)?;
        if b.requests.is_empty() {
            return Err(Problem::field("requests", "a batch needs at least one request"));
        }
        if b.requests.len() > self.limits.max_batch {
            return Err(Problem::field(
                "requests",
                format!("{} requests; the limit is {}", b.requests.len(), self.limits.max_batch),
            ));
        }
        Ok(b)
    }

    /// Answers a mobility request.
    ///
    /// # Errors
    /// 400/422 as for plans; unknown arms and points are 422.
    pub fn mobility_bytes(&self, body: &[u8]) -> Result<MobilityResponse, Problem> {
        let req: MobilityRequest = self.parse(body)?;
        self.mobility(req)
    }

    /// Answers a parsed mobility request.
    ///
    /// # Errors
    /// 422 for unknown skeletons, arms, joints or points and bad angles.
    pub fn mobility(&self, req: MobilityRequest) -> Result<MobilityResponse, Problem> {
        let sk = self.skeleton(req.skeleton)?;
        let point = match req.point.as_str() {
            "hand" => TaskPoint::Hand,
            "elbow" => TaskPoint::Elbow,
            other => {
                return Err(Problem::field(
                    "point",
                    format!("unknown point '{other}'; use \"hand\" or \"elbow\"{}", did_you_mean(other, TASK_POINTS)),
                ))
            }
        };
        let Some(a) = sk.arm_index(&req.arm) else {
            let known: Vec<&str> = sk.arm_names().names().collect();
            return Err(Problem::field(
                "arm",
                format!(
                    "unknown arm '{}'; this skeleton has: {}{}",
                    req.arm,
                    known.join(", "),
                    sk.arm_names().suggestion(&req.arm)
                ),
            ));
        };
        let mut e = Errors::default();
        let (pose, _) = pose_vector(&sk, &req.pose, "pose", &mut e, None);
        e.finish()?;
        let arm = &sk.arms[a];
        let frames = forward(&sk, &pose);
        let m = mobility(&sk, arm, &frames, point);
        let rows = |m: &dyn Fn(usize, usize) -> f64, r: usize, c: usize| {
            (0..r).map(|i| (0..c).map(|k| m(i, k)).collect()).collect()
        };
        let n = arm.dofs.len();
        let arr = |v: &nalgebra::Vector3<f64>| [v.x, v.y, v.z];
        let pt = |p: nalgebra::Point3<f64>| [p.x, p.y, p.z];
        Ok(MobilityResponse {
            dofs: arm
                .dofs
                .iter()
                .map(|&d| {
                    let (j, k) = sk.dof_owner(d);
                    format!("{}.{}", sk.joints[j].name, sk.joints[j].dofs[k].name)
                })
                .collect(),
            inertia: rows(&|i, k| m.inertia[(i, k)], n, n),
            jacobian: rows(&|i, k| m.jacobian[(i, k)], 3, n),
            mobility: rows(&|i, k| m.w[(i, k)], 3, 3),
            eigenvalues: m.eigenvalues,
            eigenvectors: m.eigenvectors.map(|v| arr(&v)),
            ellipsoid: m.ellipsoid,
            preferred_axis: arr(&m.eigenvectors[0]),
            plane_normal: (m.ellipsoid == crate::core::mobility::Ellipsoid::Plane).then(|| arr(&m.eigenvectors[2])),
            positions: Positions {
                shoulder: pt(frames.origin(arm.shoulder)),
                elbow: pt(frames.origin(arm.elbow)),
                point: pt(m.point),
            },
        })
    }

    /// The built-in skeletons in request format.
    pub fn skeletons(&self) -> Vec<SkeletonSpec> {
        skeleton::BUILTIN_NAMES.iter().map(|n| self.builtins[n].spec.clone()).collect()
    }

    /// One built-in skeleton in request format.
    pub fn skeleton_spec(&self, name: &str) -> Option<SkeletonSpec> {
        self.builtins.get(name).map(|s| s.spec.clone())
    }

    fn skeleton(&self, r: Option<SkeletonRef>) -> Result<Arc<Skeleton>, Problem> {
        match r {
            None => Ok(self.builtins[DEFAULT_SKELETON].clone()),
            Some(SkeletonRef::Name(n)) => self.builtins.get(n.as_str()).cloned().ok_or_else(|| {
                Problem::field(
                    "skeleton",
                    format!(
                        "unknown skeleton '{n}'; built-in: {} (or send a skeleton object){}",
                        skeleton::BUILTIN_NAMES.join(", "),
                        did_you_mean(&n, skeleton::BUILTIN_NAMES.iter().copied())
                    ),
                )
            }),
            Some(SkeletonRef::Inline(spec)) => {
                let sk = Skeleton::from_spec(*spec, &self.limits).map_err(|e| prefixed(e, "skeleton"))?;
                if sk.arms.is_empty() {
                    return Err(Problem::field("skeleton.arms", "a skeleton needs at least one arm to plan for"));
                }
                Ok(Arc::new(sk))
            }
        }
    }

    /// The options of a request: each one given is checked against its
    /// bounds, each one left out is [`Options::default`]'s. Lengths are
    /// read, and their messages worded, in the convention's unit.
    fn options(&self, o: OptionsSpec, convention: Convention, started: Instant) -> Result<Options, Problem> {
        use scene::{MAX_CLEARANCE_M, MAX_DIVERGENCE_LIMIT_DEG, MAX_OUTPUT_RATE_HZ, MAX_PROXIMITY_M, MIN_FRAMES};
        let (unit, per_m) = (convention.unit(), convention.units_per_metre());
        let l = &self.limits;
        let d = Options::default();
        let mut e = Errors::default();
        let frames = o.frames.unwrap_or(d.frames);
        if !(MIN_FRAMES..=l.max_frames).contains(&frames) {
            e.push("options.frames", format!("must be {MIN_FRAMES} to {}, got {frames}", l.max_frames));
        }
        // Checked in client units (messages in its terms), used in metres.
        let clearance = o.clearance.unwrap_or(convention.length_out(d.clearance));
        let max_clearance = MAX_CLEARANCE_M * per_m;
        if !(clearance.is_finite() && (0.0..=max_clearance).contains(&clearance)) {
            e.push("options.clearance", format!("must be 0 to {max_clearance} {unit}, got {clearance}"));
        }
        let proximity = o.proximity.unwrap_or(convention.length_out(d.proximity));
        let max_proximity = MAX_PROXIMITY_M * per_m;
        if !(proximity.is_finite() && proximity > clearance && proximity <= max_proximity) {
            e.push(
                "options.proximity",
                format!("must exceed clearance ({clearance}) and be at most {max_proximity} {unit}, got {proximity}"),
            );
        }
        // An option left out is the default in metres exactly.
        let clearance = o.clearance.map_or(d.clearance, |c| convention.length_in(c));
        let proximity = o.proximity.map_or(d.proximity, |p| convention.length_in(p));
        if let Some(r) = o.output_rate_hz {
            if !(r.is_finite() && r > 0.0 && r <= MAX_OUTPUT_RATE_HZ) {
                e.push(
                    "options.output_rate_hz",
                    format!("must be above 0 and at most {MAX_OUTPUT_RATE_HZ} frames per second, got {r}"),
                );
            }
        }
        let divergence_limit_deg = o.divergence_limit_deg.or(d.divergence_limit_deg);
        if let Some(t) = divergence_limit_deg {
            if !(t.is_finite() && (0.0..=MAX_DIVERGENCE_LIMIT_DEG).contains(&t)) {
                e.push(
                    "options.divergence_limit_deg",
                    format!("must be 0 to {MAX_DIVERGENCE_LIMIT_DEG} degrees, got {t}"),
                );
            }
        }
        let max_ins = o.max_keyframes_inserted.unwrap_or(d.max_keyframes_inserted);
        if max_ins > l.max_inserted {
            e.push("options.max_keyframes_inserted", format!("must be at most {}, got {max_ins}", l.max_inserted));
        }
        let caution = o.caution.unwrap_or(d.caution);
        if !(caution.is_finite() && (0.0..=1.0).contains(&caution)) {
            e.push("options.caution", format!("must be 0 to 1, got {caution}"));
        }
        if o.deadline_ms == Some(0) {
            e.push("options.deadline_ms", "must be at least 1 millisecond");
        }
        e.finish()?;
        let cutoff = self.cutoff.get();
        if cutoff.is_some_and(|c| Instant::now() >= c) {
            return Err(Problem::new(
                503,
                "shutting-down",
                "Shutting down",
                "the service is shutting down and this plan could not start within the shutdown grace period; \
                 send it to another instance",
            ));
        }
        let asked = o.deadline_ms.map(Duration::from_millis);
        let budget = match (asked, self.max_deadline) {
            (Some(a), Some(m)) => Some(a.min(m)),
            (a, m) => a.or(m),
        };
        let deadline = budget.and_then(|b| started.checked_add(b)).or(d.deadline);
        let deadline = match (deadline, cutoff) {
            (Some(d), Some(c)) => Some(d.min(c)),
            (d, c) => d.or(c),
        };
        Ok(Options {
            frames,
            clearance,
            proximity,
            divergence_limit_deg,
            max_keyframes_inserted: max_ins,
            self_collision: o.self_collision.unwrap_or(d.self_collision),
            caution,
            deadline,
            include_frames: o.include_frames.unwrap_or(d.include_frames),
            include_candidates: o.include_candidates.unwrap_or(d.include_candidates),
            output_rate_hz: o.output_rate_hz.or(d.output_rate_hz),
        })
    }

    /// The keyframes of a request and the figure's placement (keyed at
    /// their roots, or the origin when none has one). With `clamp`, angles
    /// beyond a limit are clamped, each with a warning in `warnings`.
    fn keyframes(
        &self,
        sk: &Skeleton,
        specs: &[KeyframeSpec],
        clamp: bool,
        warnings: &mut Vec<WarningOut>,
    ) -> Result<(Vec<Keyframe>, Placement), Problem> {
        if specs.len() < 2 {
            return Err(Problem::field("keyframes", format!("at least two keyframes are needed, got {}", specs.len())));
        }
        if specs.len() > self.limits.max_keyframes {
            return Err(Problem::field(
                "keyframes",
                format!("{} keyframes; the limit is {}", specs.len(), self.limits.max_keyframes),
            ));
        }
        let mut e = Errors::default();
        let mut out = Vec::with_capacity(specs.len());
        for (i, k) in specs.iter().enumerate() {
            if !k.time.is_finite() || k.time.abs() > self.limits.max_abs_coordinate {
                e.push(
                    format!("keyframes[{i}].time"),
                    format!("must be a finite number of seconds within ±{}", self.limits.max_abs_coordinate),
                );
            } else if i > 0 && specs[i - 1].time.is_finite() && k.time <= specs[i - 1].time {
                e.push(
                    format!("keyframes[{i}].time"),
                    format!("times must strictly increase: {} follows {}", k.time, specs[i - 1].time),
                );
            }
            let clamped = clamp.then_some((i, &mut *warnings));
            let (pose, given) = pose_vector(sk, &k.pose, &format!("keyframes[{i}].pose"), &mut e, clamped);
            out.push(Keyframe { time: k.time, pose, given });
        }
        let placement = self.placement(specs, &mut e);
        e.finish_with((out, placement)).map_err(Problem::from)
    }

    /// The figure's placement from the keyframes' roots (already in glTF
    /// axes and metres): every keyframe has one, or none has.
    fn placement(&self, specs: &[KeyframeSpec], e: &mut Errors) -> Placement {
        let Some(first) = specs.iter().position(|k| k.root.is_some()) else { return Placement::origin() };
        let max = self.limits.max_abs_coordinate;
        let mut keys = Vec::with_capacity(specs.len());
        for (i, k) in specs.iter().enumerate() {
            let Some(r) = &k.root else {
                e.push(
                    format!("keyframes[{i}].root"),
                    format!("every keyframe needs a root once one has one (keyframes[{first}] has)"),
                );
                continue;
            };
            for (c, x) in r.position.iter().enumerate() {
                if !x.is_finite() || x.abs() > max {
                    e.push(
                        format!("keyframes[{i}].root.position[{c}]"),
                        format!("must be a finite number of metres within ±{max}, got {x}"),
                    );
                }
            }
            let rotation = match r.rotation {
                None => UnitQuaternion::identity(),
                Some(q) => unit_quaternion(q).unwrap_or_else(|m| {
                    e.push(format!("keyframes[{i}].root.rotation"), m);
                    UnitQuaternion::identity()
                }),
            };
            keys.push(Isometry3::from_parts(Translation3::from(Vector3::from(r.position)), rotation));
        }
        if keys.len() != specs.len() {
            return Placement::origin();
        }
        Placement::keyed(specs.iter().map(|k| k.time).collect(), keys)
    }
}

/// Roots and rotations on the answer (still in glTF terms, except roots
/// echoed as given): with roots in the request, every keyframe and frame
/// carries one — an input keyframe its own, as given, an inserted keyframe
/// or a frame the one interpolated at its time (converted to the request's
/// convention here, the rest of the answer by [`Convention::answer_out`]).
/// With `output_rate_hz`, keyframes and frames carry the local rotation of
/// each joint of their pose.
fn place_answer(p: &mut Plan, scene: &Scene, given: &[Option<RootSpec>], convention: Convention) {
    let sk = &scene.skeleton;
    let placed = given.iter().any(Option::is_some);
    let engine = scene.options.output_rate_hz.is_some();
    let root_at = |t: f64| convention.root_out(RootOut::from(&scene.placement.at(t)));
    let mut input = given.iter();
    for k in &mut p.keyframes {
        let echoed = if k.inserted { None } else { input.next().cloned().flatten() };
        if placed {
            k.root = Some(match echoed {
                Some(r) => RootOut { position: r.position, rotation: r.rotation.unwrap_or([0.0, 0.0, 0.0, 1.0]) },
                None => root_at(k.time),
            });
        }
        if engine {
            k.rotations = Some(RotationsOut::of(sk, &k.pose));
        }
    }
    // Baked frames carry the rotations playback was checked with.
    for f in p.frames.iter_mut().flatten() {
        if placed {
            f.root = Some(root_at(f.time));
        }
    }
}

/// The guard against a scene in the wrong unit (docs/contract.md §2.7): a
/// `units_suspect` warning when no obstacle lies within reach of the
/// figure's arms but one would if the request's lengths were read in the
/// other unit (centimetres under a metres convention, metres under
/// `unreal`), or, under `unreal`, when every obstacle is under 5 cm
/// across ([`IMPLAUSIBLY_SMALL_M`]). Silence is not proof of the right unit, only the
/// absence of these two signs.
fn units_suspect(sk: &Skeleton, placement: &Placement, obstacles: &[Obstacle], c: Convention) -> Option<WarningOut> {
    use crate::core::plan::WarningKind;
    if obstacles.is_empty() {
        return None;
    }
    let reach = Reach::of(sk);
    // What one of the request's length units would be, in metres, if the
    // other reading were right, relative to the convention's own.
    let (factor, other, convention_hint) = match c {
        Convention::Unreal => (100.0, "metres", "\"convention\": \"gltf\" or \"unity\""),
        _ => (0.01, "centimetres", "\"convention\": \"unreal\""),
    };
    let gaps: Vec<f64> = obstacles.iter().map(|o| reach.gap(placement, o.bounds(), 1.0)).collect();
    if gaps.iter().all(|&g| g > 0.0) {
        let reachable = obstacles.iter().position(|o| reach.gap(placement, o.bounds(), factor) == 0.0);
        if let Some(o) = reachable {
            let (near, gap) =
                gaps.iter().enumerate().fold((0, f64::INFINITY), |b, (i, &g)| if g < b.1 { (i, g) } else { b });
            return Some(WarningOut {
                kind: WarningKind::UnitsSuspect,
                message: format!(
                    "no obstacle is within reach of the figure's arms (the nearest, '{}', lies {:.3} {} beyond \
                     it), yet with every length read in {other} '{}' would be: is the scene in {other}? Send {} \
                     or set {convention_hint}",
                    obstacles[near].id,
                    c.length_out(gap),
                    c.unit(),
                    obstacles[o].id,
                    c.unit(),
                ),
                obstacle: Some(obstacles[o].id.clone()),
                factor: Some(factor),
                ..WarningOut::default()
            });
        }
    }
    let across = |o: &Obstacle| {
        let (lo, hi) = o.bounds();
        (hi - lo).norm()
    };
    if c == Convention::Unreal && obstacles.iter().all(|o| across(o) < IMPLAUSIBLY_SMALL_M) {
        return Some(WarningOut {
            kind: WarningKind::UnitsSuspect,
            message: format!(
                "every obstacle is under {} {} across: is the scene in metres? Send centimetres or set \
                 {convention_hint}",
                c.length_out(IMPLAUSIBLY_SMALL_M),
                c.unit()
            ),
            obstacle: Some(obstacles[0].id.clone()),
            factor: Some(factor),
            ..WarningOut::default()
        });
    }
    None
}

/// A validated plan request: the scene, and the warnings its validation raised.
struct Prepared {
    scene: Scene,
    warnings: Vec<WarningOut>,
}

/// A pose object into a pose vector (degrees) and the joints it gave, in
/// skeleton order; every joint must exist (an unknown one is reported with
/// the closest names), have one angle per DOF, each finite and within its
/// DOF's limits — or, with `clamp` (the keyframe's index and where to warn),
/// clamped to them.
fn pose_vector(
    sk: &Skeleton,
    pose: &BTreeMap<String, Vec<f64>>,
    path: &str,
    e: &mut Errors,
    mut clamp: Option<(usize, &mut Vec<WarningOut>)>,
) -> (Vec<f64>, Vec<usize>) {
    let mut q = vec![0.0; sk.dof_count];
    let mut given = Vec::with_capacity(pose.len());
    for (name, angles) in pose {
        let p = format!("{path}.{name}");
        let Some(j) = sk.joint_index(name) else {
            let hint = sk.joint_names().suggestion(name);
            e.push(p, format!("unknown joint '{name}' in skeleton '{}'{hint}", sk.name));
            continue;
        };
        let joint = &sk.joints[j];
        if angles.len() != joint.dofs.len() {
            let names: Vec<&str> = joint.dofs.iter().map(|d| d.name.as_str()).collect();
            e.push(
                p,
                format!(
                    "joint '{name}' has {} DOFs ({}), so it needs {} angles; got {}",
                    joint.dofs.len(),
                    names.join(", "),
                    joint.dofs.len(),
                    angles.len()
                ),
            );
            continue;
        }
        given.push(j);
        for (k, (&a, dof)) in angles.iter().zip(&joint.dofs).enumerate() {
            let mut a = a;
            if !a.is_finite() {
                e.push(format!("{p}[{k}]"), "must be a finite number of degrees");
            } else if a < dof.min_deg - KEYFRAME_LIMIT_SLACK_DEG || a > dof.max_deg + KEYFRAME_LIMIT_SLACK_DEG {
                match clamp.as_mut() {
                    Some((keyframe, warnings)) => {
                        let limit = a.clamp(dof.min_deg, dof.max_deg);
                        let side = if a < dof.min_deg { "lower" } else { "upper" };
                        warnings.push(WarningOut {
                            kind: crate::core::plan::WarningKind::ClampedToLimits,
                            message: format!(
                                "{p}[{k}]: {a}° is outside the limits [{}, {}] of {name}.{}; clamped to the {side} \
                                 limit {limit}°",
                                dof.min_deg, dof.max_deg, dof.name
                            ),
                            keyframe: Some(*keyframe),
                            joint: Some(name.clone()),
                            dof: Some(dof.name.clone()),
                            angle: Some(a),
                            limit: Some(limit),
                            ..WarningOut::default()
                        });
                        a = limit;
                    }
                    None => e.push(
                        format!("{p}[{k}]"),
                        format!(
                            "{a}° is outside the limits [{}, {}] of {name}.{} (or set options.clamp_to_limits)",
                            dof.min_deg, dof.max_deg, dof.name
                        ),
                    ),
                }
            }
            q[joint.first_dof + k] = a;
        }
    }
    given.sort_unstable();
    (q, given)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn problem(body: &str) -> Problem {
        Engine::default().plan_bytes(body.as_bytes()).unwrap_err()
    }

    const KF: &str = r#""keyframes":[{"time":0,"pose":{"r_elbow":[10,0]}},{"time":1,"pose":{}}]"#;

    #[test]
    fn malformed_json_is_400() {
        assert_eq!(problem("{\"keyframes\": [").status, 400);
        assert_eq!(problem("not json").status, 400);
    }

    #[test]
    fn nan_and_infinity_are_422_with_a_path() {
        let p = problem(r#"{"keyframes":[{"time":NaN,"pose":{}},{"time":1,"pose":{}}]}"#);
        assert_eq!(p.status, 422, "{p:?}");
        assert!(p.errors[0].path.starts_with("keyframes[0]"), "{p:?}");
        let p = problem(r#"{"keyframes":[{"time":0,"pose":{"r_elbow":[1e999,0]}},{"time":1,"pose":{}}]}"#);
        assert_eq!(p.status, 422, "{p:?}");
        let p = problem(r#"{"keyframes":[{"time":0,"pose":{"r_elbow":[-Infinity,0]}},{"time":1,"pose":{}}]}"#);
        assert_eq!(p.status, 422, "{p:?}");
    }

    #[test]
    fn contract_violations_name_the_field() {
        let cases = [
            (
                r#"{"keyframes":[{"time":0,"pose":{"r_knuckle":[1]}},{"time":1,"pose":{}}]}"#,
                "keyframes[0].pose.r_knuckle",
                "unknown joint",
            ),
            (
                r#"{"keyframes":[{"time":0,"pose":{"r_elbow":[1]}},{"time":1,"pose":{}}]}"#,
                "keyframes[0].pose.r_elbow",
                "needs 2 angles",
            ),
            (
                r#"{"keyframes":[{"time":1,"pose":{}},{"time":0.5,"pose":{}}]}"#,
                "keyframes[1].time",
                "strictly increase",
            ),
            (
                r#"{"keyframes":[{"time":0,"pose":{"r_elbow":[170,0]}},{"time":1,"pose":{}}]}"#,
                "keyframes[0].pose.r_elbow[0]",
                "outside the limits",
            ),
            (&format!(r#"{{{KF},"options":{{"caution":2}}}}"#), "options.caution", "0 to 1"),
            (&format!(r#"{{{KF},"optionz":{{}}}}"#), "optionz", "unknown field `optionz`"),
            (&format!(r#"{{{KF},"options":{{"frams":3}}}}"#), "options.frams", "unknown field `frams`"),
            (&format!(r#"{{{KF},"skeleton":"giant"}}"#), "skeleton", "unknown skeleton"),
            (
                &format!(
                    r#"{{{KF},"obstacles":[{{"id":"a","shape":{{"type":"cone","radius":1}},"position":[0,0,0]}}]}}"#
                ),
                "obstacles[0].shape.type",
                "unknown variant",
            ),
        ];
        for (body, path, reason) in cases {
            let p = problem(body);
            assert_eq!(p.status, 422, "{body}: {p:?}");
            assert_eq!(p.errors[0].path, path, "{body}: {p:?}");
            assert!(p.errors[0].reason.contains(reason), "{body}: {p:?}");
        }
    }

    #[test]
    fn unknown_names_suggest_the_closest() {
        let cases = [
            (
                r#"{"keyframes":[{"time":0,"pose":{"r_sholder":[1,2,3]}},{"time":1,"pose":{}}]}"#.to_string(),
                "keyframes[0].pose.r_sholder",
                "unknown joint 'r_sholder' in skeleton 'adult-50th'; did you mean 'r_shoulder'?",
            ),
            (
                format!(r#"{{{KF},"skeleton":"adult-50"}}"#),
                "skeleton",
                "unknown skeleton 'adult-50'; built-in: adult-50th (or send a skeleton object); did you mean \
                 'adult-50th'?",
            ),
            (
                format!(r#"{{{KF},"skeleton":"giant"}}"#),
                "skeleton",
                "unknown skeleton 'giant'; built-in: adult-50th (or send a skeleton object)",
            ),
        ];
        for (body, path, reason) in cases {
            let p = problem(&body);
            assert_eq!((p.status, p.errors[0].path.as_str(), p.errors[0].reason.as_str()), (422, path, reason));
        }
        let engine = Engine::default();
        let mobility = |body: &str| engine.mobility_bytes(body.as_bytes()).unwrap_err().errors[0].reason.clone();
        assert_eq!(
            mobility(r#"{"arm":"rigth","point":"hand"}"#),
            "unknown arm 'rigth'; this skeleton has: right, left; did you mean 'right'?"
        );
        assert_eq!(
            mobility(r#"{"arm":"right","point":"hnd"}"#),
            "unknown point 'hnd'; use \"hand\" or \"elbow\"; did you mean 'hand'?"
        );
    }

    #[test]
    fn absent_options_are_the_core_defaults() {
        let engine = Engine::default();
        let o = engine.options(OptionsSpec::default(), Convention::Gltf, Instant::now()).unwrap();
        assert_eq!(format!("{o:?}"), format!("{:?}", Options::default()));
    }

    #[test]
    fn a_cutoff_caps_the_deadline_then_refuses() {
        let cutoff = Arc::new(Cutoff::default());
        let engine = Engine::new(Limits::default(), Some(Duration::from_secs(10))).with_cutoff(cutoff.clone());
        let now = Instant::now();
        let free = engine.options(OptionsSpec::default(), Convention::Gltf, now).unwrap();
        assert_eq!(free.deadline, Some(now + Duration::from_secs(10)));
        cutoff.set(now + Duration::from_secs(3));
        cutoff.set(now + Duration::from_secs(60));
        let capped = engine.clone().options(OptionsSpec::default(), Convention::Gltf, now).unwrap();
        assert_eq!(capped.deadline, Some(now + Duration::from_secs(3)), "the first cutoff holds, for every clone");
        let short = OptionsSpec { deadline_ms: Some(5), ..OptionsSpec::default() };
        assert_eq!(
            engine.options(short, Convention::Gltf, now).unwrap().deadline,
            Some(now + Duration::from_millis(5))
        );
        let late = Engine::default().with_cutoff(Arc::new(Cutoff::default()));
        late.cutoff.set(Instant::now());
        let p = late.plan_bytes(format!("{{{KF}}}").as_bytes()).unwrap_err();
        assert_eq!((p.status, p.title.as_str()), (503, "Shutting down"));
    }

    #[test]
    fn angles_beyond_a_limit_are_clamped_on_request_with_a_warning_each() {
        let body = |clamp: &str| {
            format!(
                r#"{{"keyframes":[{{"time":0,"pose":{{"r_elbow":[-10,0]}}}},{{"time":1,"pose":{{"r_elbow":[30,95]}}}}]{clamp}}}"#
            )
        };
        // Without the option: a 422 that names the option.
        let p = problem(&body(""));
        assert_eq!(p.errors[0].path, "keyframes[0].pose.r_elbow[0]");
        assert!(p.errors[0].reason.contains("clamp_to_limits"), "{p:?}");
        let plan = Engine::default().plan_bytes(body(r#","options":{"clamp_to_limits":true}"#).as_bytes()).unwrap();
        // Echoed at the limits used: flexion 0 (of −10), pronation 80 (of 95).
        assert_eq!(plan.keyframes[0].pose.0, vec![("r_elbow".to_string(), vec![0.0, 0.0])]);
        assert_eq!(plan.keyframes[1].pose.0, vec![("r_elbow".to_string(), vec![30.0, 80.0])]);
        let w: Vec<_> =
            plan.warnings.iter().filter(|w| w.kind == crate::core::plan::WarningKind::ClampedToLimits).collect();
        assert_eq!(w.len(), 2, "{:?}", plan.warnings);
        assert_eq!(
            (w[0].keyframe, w[0].joint.as_deref(), w[0].dof.as_deref()),
            (Some(0), Some("r_elbow"), Some("flexion"))
        );
        assert_eq!((w[0].angle, w[0].limit), (Some(-10.0), Some(0.0)));
        assert_eq!(
            (w[1].keyframe, w[1].dof.as_deref(), w[1].angle, w[1].limit),
            (Some(1), Some("pronation"), Some(95.0), Some(80.0))
        );
        assert!(w[0].message.starts_with("keyframes[0].pose.r_elbow[0]: -10°"), "{}", w[0].message);
        // The same plan as the clamped angles sent outright.
        let outright = Engine::default()
            .plan_bytes(br#"{"keyframes":[{"time":0,"pose":{"r_elbow":[0,0]}},{"time":1,"pose":{"r_elbow":[30,80]}}]}"#)
            .unwrap();
        assert_eq!(serde_json::to_value(&plan.keyframes).unwrap(), serde_json::to_value(&outright.keyframes).unwrap());
        // Non-finite angles are still errors, clamping or not.
        let p = Engine::default()
            .plan_bytes(
                br#"{"keyframes":[{"time":0,"pose":{"r_elbow":[1e999,0]}},{"time":1,"pose":{}}],"options":{"clamp_to_limits":true}}"#,
            )
            .unwrap_err();
        assert_eq!(p.status, 422);
    }

    #[test]
    fn roots_are_all_or_none_and_validated() {
        let kf =
            |a: &str, b: &str| format!(r#"{{"keyframes":[{{"time":0,"pose":{{}}{a}}},{{"time":1,"pose":{{}}{b}}}]}}"#);
        let p = problem(&kf(r#","root":{"position":[0,0,0]}"#, ""));
        assert_eq!(p.errors[0].path, "keyframes[1].root");
        assert!(p.errors[0].reason.contains("keyframes[0] has"), "{p:?}");
        let p =
            problem(&kf(r#","root":{"position":[0,2e4,0]}"#, r#","root":{"position":[0,0,0],"rotation":[0,0,0,2]}"#));
        let paths: Vec<&str> = p.errors.iter().map(|e| e.path.as_str()).collect();
        assert_eq!(paths, ["keyframes[0].root.position[1]", "keyframes[1].root.rotation"]);
        assert!(p.errors[1].reason.contains("unit norm"), "{p:?}");
        let p = problem(&kf(r#","root":{"position":[0,0,0],"scale":1}"#, ""));
        assert_eq!(p.errors[0].path, "keyframes[0].root.scale");
        // Given: echoed on input keyframes exactly, as sent.
        let plan = Engine::default()
            .plan_bytes(
                kf(r#","root":{"position":[1,0,2]}"#, r#","root":{"position":[3,0,2],"rotation":[0,0.01,0,1]}"#)
                    .as_bytes(),
            )
            .unwrap();
        let roots: Vec<_> = plan.keyframes.iter().map(|k| k.root.unwrap()).collect();
        assert_eq!(roots[0], RootOut { position: [1.0, 0.0, 2.0], rotation: [0.0, 0.0, 0.0, 1.0] });
        assert_eq!(roots[1], RootOut { position: [3.0, 0.0, 2.0], rotation: [0.0, 0.01, 0.0, 1.0] });
    }

    #[test]
    fn a_convention_checks_numbers_in_its_own_terms() {
        let obstacle = r#"{"id":"box","shape":{"type":"box","half_extents":[10,-5,20]},"position":[0,1e7,0]}"#;
        let body = format!(
            r#"{{"convention":"unreal","keyframes":[{{"time":0,"pose":{{}},"root":{{"position":[0,0,"x"]}}}},{{"time":1,"pose":{{}}}}],"obstacles":[{obstacle}]}}"#
        );
        assert_eq!(problem(&body).errors[0].path, "keyframes[0].root.position[2]", "shapes first");
        let body = format!(
            r#"{{"convention":"unreal","keyframes":[{{"time":0,"pose":{{}}}},{{"time":1,"pose":{{}}}}],"obstacles":[{obstacle}],"options":{{"clearance":150}}}}"#
        );
        let p = problem(&body);
        let got: Vec<(&str, &str)> = p.errors.iter().map(|e| (e.path.as_str(), e.reason.as_str())).collect();
        // The client's own component indices, unit and values.
        assert_eq!(
            got,
            [
                ("obstacles[0].position[1]", "must be a finite number of centimetres within ±1000000, got 10000000"),
                (
                    "obstacles[0].shape.half_extents[1]",
                    "must be a finite size in centimetres > 0 and ≤ 1000000, got -5"
                ),
            ]
        );
        let body = r#"{"convention":"unreal","keyframes":[{"time":0,"pose":{}},{"time":1,"pose":{}}],"options":{"clearance":150}}"#;
        assert_eq!(problem(body).errors[0].reason, "must be 0 to 100 centimetres, got 150");
        let body = r#"{"convention":"maya","keyframes":[{"time":0,"pose":{}},{"time":1,"pose":{}}]}"#;
        let p = problem(body);
        assert_eq!(p.errors[0].path, "convention");
        assert!(p.errors[0].reason.contains("`gltf`, `unity`, `unreal`"), "{p:?}");
    }

    #[test]
    fn an_output_rate_has_its_bounds_and_its_own_frame_limit() {
        let body = |rate: &str, t1: f64| {
            format!(
                r#"{{"keyframes":[{{"time":0,"pose":{{}}}},{{"time":{t1},"pose":{{}}}}],"options":{{"output_rate_hz":{rate}}}}}"#
            )
        };
        assert_eq!(problem(&body("0", 1.0)).errors[0].path, "options.output_rate_hz");
        assert_eq!(problem(&body("5000", 1.0)).errors[0].path, "options.output_rate_hz");
        // 30 s at 90 Hz: 2701 frames, over the 2000 of `frames` but within the output limit.
        let engine = Engine::default();
        let scene = engine.scene(parse_json(body("90", 30.0).as_bytes()).unwrap(), Instant::now()).unwrap();
        assert_eq!(scene.options.output_rate_hz, Some(90.0));
        let p = problem(&body("1000", 30.0));
        assert!(p.errors[0].reason.contains("30001 frames; the limit is 20000"), "{p:?}");
    }

    #[test]
    fn a_valid_request_plans() {
        let p = Engine::default().plan_bytes(format!("{{{KF}}}").as_bytes()).unwrap();
        assert_eq!(p.status, crate::core::plan::Verdict::CollisionFree);
        assert_eq!(p.keyframes.len(), 2);
    }
}
