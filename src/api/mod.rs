//! The JSON contract (docs/contract.md §2, §4, §5): request shapes, their
//! validation into core types, and the answers of plan, batch, mobility and
//! skeletons. Shared by the CLI and the HTTP service; knows nothing of
//! either (no HTTP, no async).
//!
//! Raw bytes are parsed in [`request`] with JSON paths on every error, so a
//! client learns *where* its request is wrong; the [`Engine`] then checks
//! the rules JSON cannot express (known names, DOF counts, time order,
//! bounds) with the same paths, all in `validate` (a plan request into a
//! scene, in one place), and plans.

pub mod convention;
pub mod export;
pub mod import;
pub mod positions;
pub mod problem;
mod read;
pub mod request;
pub mod response;
pub mod rig;
mod validate;

use validate::{pose_vector, Prepared};

pub use convention::Convention;
pub use request::{
    parse_json, parse_json_within, BatchRequest, KeyframeSpec, MobilityRequest, OptionsSpec, PlanRequest, RootSpec,
    SkeletonRef,
};
pub use validate::{DEFAULT_CLAMP_TO_LIMITS, DEFAULT_INCLUDE_POSITIONS};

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

/// The task points of a mobility request, as JSON names them.
const TASK_POINTS: [&str; 2] = ["hand", "elbow"];

// ---------------------------------------------------------------------------
// Answers
// ---------------------------------------------------------------------------

/// Answer of `POST /v1/mobility` (docs/contract.md §5), its world-space
/// numbers in the request's convention: axes as the convention's, lengths
/// in its unit (`L`: metres, or centimetres for `unreal`).
#[derive(Debug, Clone, Serialize)]
pub struct MobilityResponse {
    /// `joint.dof` names in matrix order.
    pub dofs: Vec<String>,
    /// n×n, kg·L² per rad², rows.
    pub inertia: Vec<Vec<f64>>,
    /// 3×n, L per radian, rows (world axes).
    pub jacobian: Vec<Vec<f64>>,
    /// 3×3, 1/kg, rows (world axes): `jacobian · inertia⁻¹ · jacobianᵀ`.
    pub mobility: Vec<Vec<f64>>,
    /// Ascending, 1/kg.
    pub eigenvalues: [f64; 3],
    /// Unit vectors, `eigenvectors[i]` for `eigenvalues[i]`, each signed
    /// so that its largest-magnitude component is positive.
    pub eigenvectors: [[f64; 3]; 3],
    /// `axis`, `plane` or `sphere`.
    pub ellipsoid: crate::core::mobility::Ellipsoid,
    /// v₁, the minor (least mobile) axis.
    pub preferred_axis: [f64; 3],
    /// v₃, only for a plane.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub plane_normal: Option<[f64; 3]>,
    /// World positions, L.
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

    /// Parses, validates and plans one request body.
    ///
    /// # Errors
    /// See [`Engine::parse`] and [`Engine::scene`].
    pub fn plan_bytes(&self, body: &[u8]) -> Result<Plan, Problem> {
        let started = Instant::now();
        let (req, _) = self.parse_plan(body)?;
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
        let Prepared { scene, warnings, include_positions } = self.prepare(req, started)?;
        check(&scene)?;
        let outcome = plan(&scene);
        let extra = also(&scene, &outcome);
        let mut p = Plan::from_outcome(&scene.skeleton, &scene.obstacles, outcome);
        p.warnings.splice(0..0, warnings);
        place_answer(&mut p, &scene, &given_roots, convention);
        if include_positions {
            p.attach_positions(&scene, convention);
        }
        p.convert_to(convention);
        p.stats.elapsed_ms = started.elapsed().as_secs_f64() * 1e3;
        Ok((p, extra))
    }

    /// One batch element: a JSON value that should be a plan request, read
    /// as its text is (see [`Engine::plan_item`]), mistakes and all.
    pub fn plan_value(&self, v: serde_json::Value) -> BatchItem {
        // A value of finite numbers and strings always writes.
        self.plan_item(&serde_json::to_vec(&v).expect("a JSON value writes"))
    }

    /// One batch element as its bytes (see [`request::parse_batch`]).
    pub fn plan_item(&self, item: &[u8]) -> BatchItem {
        let started = Instant::now();
        match self.parse_plan_item(item).and_then(|r| self.plan_request(r, started)) {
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
        // In the request's convention: a world vector turns by the axes
        // (`A`) and a length scales by the unit (`u`): J' = u·A·J,
        // I' = u²·I (its DOFs' lever arms are lengths), W' = A·W·Aᵀ (1/kg,
        // so that W' = J'·I'⁻¹·J'ᵀ still holds), eigenvectors A·v signed
        // again by the contract's rule, positions u·A·p.
        let c = req.convention.unwrap_or_default();
        let u = c.units_per_metre();
        let n = arm.dofs.len();
        let column = |mat: &dyn Fn(usize, usize) -> f64, k: usize| [0, 1, 2].map(|i| mat(i, k));
        let jacobian: Vec<[f64; 3]> = (0..n).map(|k| c.point_out(column(&|i, k| m.jacobian[(i, k)], k))).collect();
        let aw: Vec<[f64; 3]> = (0..3).map(|k| c.direction_out(column(&|i, k| m.w[(i, k)], k))).collect();
        // Rows of A·W turned by A: the columns of (A·W)·Aᵀ's transpose.
        let w: Vec<[f64; 3]> = (0..3).map(|i| c.direction_out([0, 1, 2].map(|k| aw[k][i]))).collect();
        let rows = |m: &dyn Fn(usize, usize) -> f64, r: usize, cols: usize| {
            (0..r).map(|i| (0..cols).map(|k| m(i, k)).collect()).collect()
        };
        let vector = |v: &nalgebra::Vector3<f64>| signed(c.direction_out([v.x, v.y, v.z]));
        let pt = |p: nalgebra::Point3<f64>| c.point_out([p.x, p.y, p.z]);
        Ok(MobilityResponse {
            dofs: arm
                .dofs
                .iter()
                .map(|&d| {
                    let (j, k) = sk.dof_owner(d);
                    format!("{}.{}", sk.joints[j].name, sk.joints[j].dofs[k].name)
                })
                .collect(),
            inertia: rows(&|i, k| m.inertia[(i, k)] * u * u, n, n),
            jacobian: rows(&|i, k| jacobian[k][i], 3, n),
            mobility: rows(&|i, k| w[k][i], 3, 3),
            eigenvalues: m.eigenvalues,
            eigenvectors: m.eigenvectors.map(|v| vector(&v)),
            ellipsoid: m.ellipsoid,
            preferred_axis: vector(&m.eigenvectors[0]),
            plane_normal: (m.ellipsoid == crate::core::mobility::Ellipsoid::Plane).then(|| vector(&m.eigenvectors[2])),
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
}

/// A unit vector signed as the contract signs eigenvectors: its
/// largest-magnitude component (the last of equal ones) positive.
fn signed(v: [f64; 3]) -> [f64; 3] {
    let big = (0..3).max_by(|&a, &b| v[a].abs().total_cmp(&v[b].abs())).unwrap_or(0);
    if v[big] < 0.0 {
        v.map(|x| -x)
    } else {
        v
    }
}

/// Roots and rotations on the answer (still in glTF terms, except roots
/// echoed as given): with roots in the request, every keyframe and frame
/// carries one — an input keyframe its own, as given, an inserted keyframe
/// or a frame the one interpolated at its time (converted to the request's
/// convention here, the rest of the answer by [`Plan::convert_to`]).
/// With `output_rate_hz`, keyframes and frames carry the local rotation of
/// each joint of their pose.
fn place_answer(p: &mut Plan, scene: &Scene, given: &[Option<RootSpec>], convention: Convention) {
    let sk = &scene.skeleton;
    let placed = given.iter().any(Option::is_some);
    let engine = scene.options.output_rate_hz.is_some();
    let root_at = |t: f64| RootOut::from(&scene.placement.at(t)).into_convention(convention);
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

#[cfg(test)]
mod tests;
