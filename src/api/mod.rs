//! The JSON contract (SPEC sections 2, 4, 5): request shapes, their
//! validation into core types, and the answers of plan, batch, mobility and
//! skeletons. Shared by the CLI and the HTTP service; knows nothing of
//! either (no HTTP, no async).
//!
//! Raw bytes are parsed here with JSON paths on every error
//! (`serde_path_to_error`), so a client learns *where* its request is wrong.

pub mod problem;
pub mod response;

use crate::core::collision::{Obstacle, ObstacleSpec};
use crate::core::kinematics::forward;
use crate::core::limits::Limits;
use crate::core::mobility::{mobility, TaskPoint};
use crate::core::plan::plan;
use crate::core::scene::{self, Keyframe, Options, Scene};
use crate::core::skeleton::{self, Skeleton, SkeletonSpec};
use problem::{prefixed, Problem};
use response::Plan;
use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};
use std::collections::{BTreeMap, HashMap};
use std::sync::Arc;
use std::time::{Duration, Instant};

/// The default skeleton when a request names none.
pub const DEFAULT_SKELETON: &str = "adult-50th";

/// Joint angles in an input keyframe may exceed a limit by this much
/// (degrees) and still count as within it: exact limit values survive
/// decimal round trips in client code.
const KEYFRAME_LIMIT_SLACK_DEG: f64 = 1e-6;

// ---------------------------------------------------------------------------
// Request shapes
// ---------------------------------------------------------------------------

/// `POST /v1/plan` body.
#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct PlanRequest {
    /// A built-in name or a full skeleton; `adult-50th` when absent.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub skeleton: Option<SkeletonRef>,
    /// At least two keyframes, times strictly increasing.
    pub keyframes: Vec<KeyframeSpec>,
    /// The obstacle scene.
    #[serde(default)]
    pub obstacles: Vec<ObstacleSpec>,
    /// Planner options.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub options: Option<OptionsSpec>,
}

/// A skeleton by name or inline.
#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(untagged)]
pub enum SkeletonRef {
    /// A built-in skeleton's name.
    Name(String),
    /// A full skeleton object.
    Inline(Box<SkeletonSpec>),
}

/// A keyframe in JSON form: angles in degrees, one array per joint.
#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct KeyframeSpec {
    /// Seconds.
    pub time: f64,
    /// `{ joint: [angle per DOF] }`; missing joints are at rest.
    pub pose: BTreeMap<String, Vec<f64>>,
}

/// Planner options in JSON form (SPEC section 2); every field optional.
#[derive(Debug, Clone, Default, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct OptionsSpec {
    /// Samples over the animation (default 20).
    pub frames: Option<usize>,
    /// Metres (default 0.005).
    pub clearance: Option<f64>,
    /// Metres (default 0.10).
    pub proximity: Option<f64>,
    /// Degrees; absent = the most stable candidate.
    pub divergence_limit_deg: Option<f64>,
    /// Default 8.
    pub max_keyframes_inserted: Option<usize>,
    /// Default true.
    pub self_collision: Option<bool>,
    /// 0..1, default 1.
    pub caution: Option<f64>,
    /// Milliseconds, capped by the server's limit.
    pub deadline_ms: Option<u64>,
    /// Default false.
    pub include_frames: Option<bool>,
    /// Default true.
    pub include_candidates: Option<bool>,
}

/// `POST /v1/mobility` body.
#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct MobilityRequest {
    /// Skeleton (default `adult-50th`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub skeleton: Option<SkeletonRef>,
    /// Pose, degrees.
    #[serde(default)]
    pub pose: BTreeMap<String, Vec<f64>>,
    /// Arm name.
    pub arm: String,
    /// `hand` or `elbow`.
    pub point: String,
}

/// `POST /v1/plan/batch` body.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BatchRequest {
    /// Plan requests, kept as raw JSON so each is validated on its own:
    /// one bad scene does not fail the others.
    pub requests: Vec<serde_json::Value>,
}

// ---------------------------------------------------------------------------
// Answers
// ---------------------------------------------------------------------------

/// Answer of `POST /v1/mobility` (SPEC section 5).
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
    pub ellipsoid: &'static str,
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

/// Validates requests and runs the core. Cheap to share across threads.
#[derive(Debug, Clone)]
pub struct Engine {
    limits: Limits,
    builtins: HashMap<&'static str, Arc<Skeleton>>,
    /// The server's own cap on a request's compute time.
    max_deadline: Option<Duration>,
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
        Self { limits, builtins, max_deadline }
    }

    /// The limits in force.
    pub fn limits(&self) -> &Limits {
        &self.limits
    }

    /// Parses raw JSON into `T` with the JSON path of any error.
    ///
    /// # Errors
    /// 400 for text that is not JSON; 422 for JSON of the wrong shape or
    /// with NaN, infinite or out-of-range numbers.
    pub fn parse<T: DeserializeOwned>(&self, body: &[u8]) -> Result<T, Problem> {
        parse_json(body)
    }

    /// Validates a plan request into a scene.
    ///
    /// # Errors
    /// 422 with every broken rule's path.
    pub fn scene(&self, req: PlanRequest, started: Instant) -> Result<Scene, Problem> {
        let sk = self.skeleton(req.skeleton)?;
        let options = self.options(req.options.unwrap_or_default(), started)?;
        let keyframes = self.keyframes(&sk, &req.keyframes)?;
        let obstacles = Obstacle::from_specs(&req.obstacles, &self.limits).map_err(|e| prefixed(e, ""))?;
        Ok(Scene { skeleton: sk, keyframes, obstacles, options })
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
        let scene = self.scene(req, started)?;
        let mut p = Plan::from_outcome(&scene.skeleton, &scene.obstacles, plan(&scene));
        p.stats.elapsed_ms = started.elapsed().as_secs_f64() * 1e3;
        Ok(p)
    }

    /// One batch element: a JSON value that should be a plan request.
    pub fn plan_value(&self, v: serde_json::Value) -> BatchItem {
        let started = Instant::now();
        let parsed: Result<PlanRequest, Problem> = serde_path_to_error::deserialize(v)
            .map_err(|e| Problem::field(path_or_root(e.path().to_string()), clean(e.inner().to_string())));
        match parsed.and_then(|r| self.plan_request(r, started)) {
            Ok(p) => BatchItem::Plan(Box::new(p)),
            Err(p) => BatchItem::Error(p),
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
                return Err(Problem::field("point", format!("unknown point '{other}'; use \"hand\" or \"elbow\"")))
            }
        };
        let Some(a) = sk.arm_index(&req.arm) else {
            let known: Vec<&str> = sk.arms.iter().map(|a| a.name.as_str()).collect();
            return Err(Problem::field(
                "arm",
                format!("unknown arm '{}'; this skeleton has: {}", req.arm, known.join(", ")),
            ));
        };
        let mut e = Vec::new();
        let (pose, _) = pose_vector(&sk, &req.pose, "pose", &mut e);
        if !e.is_empty() {
            return Err(Problem::invalid(e));
        }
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
            ellipsoid: m.ellipsoid.as_str(),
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
                        "unknown skeleton '{n}'; built-in: {} (or send a skeleton object)",
                        skeleton::BUILTIN_NAMES.join(", ")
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

    fn options(&self, o: OptionsSpec, started: Instant) -> Result<Options, Problem> {
        let l = &self.limits;
        let d = Options::default();
        let mut e = Vec::new();
        let mut bad = |p: &str, r: String| e.push(crate::core::error::FieldError::new(format!("options.{p}"), r));
        let frames = o.frames.unwrap_or(scene::DEFAULT_FRAMES);
        if !(2..=l.max_frames).contains(&frames) {
            bad("frames", format!("must be 2 to {}, got {frames}", l.max_frames));
        }
        let clearance = o.clearance.unwrap_or(d.clearance);
        if !(clearance.is_finite() && (0.0..=1.0).contains(&clearance)) {
            bad("clearance", format!("must be 0 to 1 metres, got {clearance}"));
        }
        let proximity = o.proximity.unwrap_or(d.proximity);
        if !(proximity.is_finite() && proximity > clearance && proximity <= 2.0) {
            bad("proximity", format!("must exceed clearance ({clearance}) and be at most 2 metres, got {proximity}"));
        }
        if let Some(t) = o.divergence_limit_deg {
            if !(t.is_finite() && (0.0..=90.0).contains(&t)) {
                bad("divergence_limit_deg", format!("must be 0 to 90 degrees, got {t}"));
            }
        }
        let max_ins = o.max_keyframes_inserted.unwrap_or(d.max_keyframes_inserted);
        if max_ins > l.max_inserted {
            bad("max_keyframes_inserted", format!("must be at most {}, got {max_ins}", l.max_inserted));
        }
        let caution = o.caution.unwrap_or(1.0);
        if !(caution.is_finite() && (0.0..=1.0).contains(&caution)) {
            bad("caution", format!("must be 0 to 1, got {caution}"));
        }
        if o.deadline_ms == Some(0) {
            bad("deadline_ms", "must be at least 1 millisecond".into());
        }
        if !e.is_empty() {
            return Err(Problem::invalid(e));
        }
        let asked = o.deadline_ms.map(Duration::from_millis);
        let budget = match (asked, self.max_deadline) {
            (Some(a), Some(m)) => Some(a.min(m)),
            (a, m) => a.or(m),
        };
        Ok(Options {
            frames,
            clearance,
            proximity,
            divergence_limit_deg: o.divergence_limit_deg,
            max_keyframes_inserted: max_ins,
            self_collision: o.self_collision.unwrap_or(true),
            caution,
            deadline: budget.and_then(|b| started.checked_add(b)),
            include_frames: o.include_frames.unwrap_or(false),
            include_candidates: o.include_candidates.unwrap_or(true),
        })
    }

    fn keyframes(&self, sk: &Skeleton, specs: &[KeyframeSpec]) -> Result<Vec<Keyframe>, Problem> {
        let mut e = Vec::new();
        if specs.len() < 2 {
            return Err(Problem::field("keyframes", format!("at least two keyframes are needed, got {}", specs.len())));
        }
        if specs.len() > self.limits.max_keyframes {
            return Err(Problem::field(
                "keyframes",
                format!("{} keyframes; the limit is {}", specs.len(), self.limits.max_keyframes),
            ));
        }
        let mut out = Vec::with_capacity(specs.len());
        for (i, k) in specs.iter().enumerate() {
            if !k.time.is_finite() || k.time.abs() > self.limits.max_abs_coordinate {
                e.push(crate::core::error::FieldError::new(
                    format!("keyframes[{i}].time"),
                    format!("must be a finite number of seconds within ±{}", self.limits.max_abs_coordinate),
                ));
            } else if i > 0 && specs[i - 1].time.is_finite() && k.time <= specs[i - 1].time {
                e.push(crate::core::error::FieldError::new(
                    format!("keyframes[{i}].time"),
                    format!("times must strictly increase: {} follows {}", k.time, specs[i - 1].time),
                ));
            }
            let (pose, given) = pose_vector(sk, &k.pose, &format!("keyframes[{i}].pose"), &mut e);
            out.push(Keyframe { time: k.time, pose, given });
        }
        if !e.is_empty() {
            e.truncate(crate::core::error::MAX_REPORTED_ERRORS);
            return Err(Problem::invalid(e));
        }
        Ok(out)
    }
}

/// A pose object into a pose vector (degrees) and the joints it gave, in
/// skeleton order; every angle must be finite and within its DOF's limits.
fn pose_vector(
    sk: &Skeleton,
    pose: &BTreeMap<String, Vec<f64>>,
    path: &str,
    e: &mut Vec<crate::core::error::FieldError>,
) -> (Vec<f64>, Vec<usize>) {
    use crate::core::error::FieldError;
    let mut q = vec![0.0; sk.dof_count];
    let mut given = Vec::with_capacity(pose.len());
    for (name, angles) in pose {
        let p = format!("{path}.{name}");
        let Some(j) = sk.joint_index(name) else {
            e.push(FieldError::new(p, format!("unknown joint '{name}' in skeleton '{}'", sk.name)));
            continue;
        };
        let joint = &sk.joints[j];
        if angles.len() != joint.dofs.len() {
            let names: Vec<&str> = joint.dofs.iter().map(|d| d.name.as_str()).collect();
            e.push(FieldError::new(
                p,
                format!(
                    "joint '{name}' has {} DOFs ({}), so it needs {} angles; got {}",
                    joint.dofs.len(),
                    names.join(", "),
                    joint.dofs.len(),
                    angles.len()
                ),
            ));
            continue;
        }
        given.push(j);
        for (k, (&a, dof)) in angles.iter().zip(&joint.dofs).enumerate() {
            if !a.is_finite() {
                e.push(FieldError::new(format!("{p}[{k}]"), "must be a finite number of degrees"));
            } else if a < dof.min_deg - KEYFRAME_LIMIT_SLACK_DEG || a > dof.max_deg + KEYFRAME_LIMIT_SLACK_DEG {
                e.push(FieldError::new(
                    format!("{p}[{k}]"),
                    format!("{a}° is outside the limits [{}, {}] of {name}.{}", dof.min_deg, dof.max_deg, dof.name),
                ));
            }
            q[joint.first_dof + k] = a;
        }
    }
    given.sort_unstable();
    (q, given)
}

fn path_or_root(p: String) -> String {
    if p == "." || p.is_empty() {
        "$".into()
    } else {
        p
    }
}

/// serde's messages end with " at line L column C"; the path says more.
fn clean(msg: String) -> String {
    match msg.find(" at line ") {
        Some(i) => msg[..i].to_string(),
        None => msg,
    }
}

/// Parses JSON bytes into `T`, classifying failures (see [`Engine::parse`]).
pub fn parse_json<T: DeserializeOwned>(body: &[u8]) -> Result<T, Problem> {
    let de = &mut serde_json::Deserializer::from_slice(body);
    let result: Result<T, _> = serde_path_to_error::deserialize(de);
    match result {
        Ok(v) => Ok(v),
        Err(err) => {
            let path = path_or_root(err.path().to_string());
            let inner = err.into_inner();
            let msg = inner.to_string();
            use serde_json::error::Category;
            match inner.classify() {
                Category::Data => Err(Problem::field(path, clean(msg))),
                Category::Syntax | Category::Eof | Category::Io => {
                    // JSON has no NaN or Infinity; some encoders emit them
                    // anyway, and numbers beyond f64 overflow. Both are valid
                    // intent with an invalid number: say so, as a 422.
                    if msg.starts_with("number out of range") {
                        return Err(Problem::field(path, "number out of range: numbers must be finite"));
                    }
                    let at = offset_of(body, inner.line(), inner.column());
                    let rest = &body[at.min(body.len())..];
                    let rest = rest.trim_ascii_start();
                    for token in [&b"NaN"[..], b"Infinity", b"-Infinity", b"+Infinity", b"-NaN"] {
                        if rest.starts_with(token) || (at > 0 && body[at - 1..].starts_with(token)) {
                            return Err(Problem::field(
                                path,
                                "NaN and infinite numbers are not allowed: every number must be finite",
                            ));
                        }
                    }
                    Err(Problem::malformed(format!("the body is not valid JSON: {msg}")))
                }
            }
        }
    }
}

/// Byte offset of a 1-based line and column, as serde_json reports them.
fn offset_of(body: &[u8], line: usize, column: usize) -> usize {
    let mut l = 1;
    let mut start = 0;
    for (i, &b) in body.iter().enumerate() {
        if l == line {
            break;
        }
        if b == b'\n' {
            l += 1;
            start = i + 1;
        }
    }
    (start + column).saturating_sub(1)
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
    fn a_valid_request_plans() {
        let p = Engine::default().plan_bytes(format!("{{{KF}}}").as_bytes()).unwrap();
        assert_eq!(p.status, crate::core::plan::Verdict::CollisionFree);
        assert_eq!(p.keyframes.len(), 2);
    }
}
