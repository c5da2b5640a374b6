//! The JSON contract (docs/contract.md §2, §4, §5): request shapes, their
//! validation into core types, and the answers of plan, batch, mobility and
//! skeletons. Shared by the CLI and the HTTP service; knows nothing of
//! either (no HTTP, no async).
//!
//! Raw bytes are parsed in [`request`] with JSON paths on every error, so a
//! client learns *where* its request is wrong; the [`Engine`] then checks
//! the rules JSON cannot express (known names, DOF counts, time order,
//! bounds) with the same paths.

pub mod problem;
pub mod request;
pub mod response;

pub use request::{parse_json, BatchRequest, KeyframeSpec, MobilityRequest, OptionsSpec, PlanRequest, SkeletonRef};

use crate::core::collision::Obstacle;
use crate::core::error::{did_you_mean, Errors};
use crate::core::kinematics::forward;
use crate::core::limits::Limits;
use crate::core::mobility::{mobility, TaskPoint};
use crate::core::plan::plan;
use crate::core::scene::{self, Keyframe, Options, Scene};
use crate::core::skeleton::{self, Skeleton, SkeletonSpec};
use problem::{prefixed, Problem};
use response::Plan;
use serde::de::DeserializeOwned;
use serde::Serialize;
use std::collections::{BTreeMap, HashMap};
use std::sync::Arc;
use std::time::{Duration, Instant};

/// The default skeleton when a request names none.
pub const DEFAULT_SKELETON: &str = "adult-50th";

/// Joint angles in an input keyframe may exceed a limit by this much
/// (degrees) and still count as within it: exact limit values survive
/// decimal round trips in client code.
const KEYFRAME_LIMIT_SLACK_DEG: f64 = 1e-6;

/// The task points of a mobility request, as JSON names them.
const TASK_POINTS: [&str; 2] = ["hand", "elbow"];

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

    /// Parses a raw JSON request body into `T` with the JSON path of any
    /// error (see [`parse_json`]).
    ///
    /// # Errors
    /// 400 for text that is not JSON, wherever the mistake is; 422 for JSON
    /// that is not an object, of the wrong shape, or with NaN, infinite or
    /// out-of-range numbers.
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
        let obstacles = Obstacle::from_specs(&req.obstacles, &self.limits).map_err(Problem::from)?;
        Ok(Scene {
            skeleton: sk,
            keyframes,
            obstacles,
            placement: crate::core::placement::Placement::origin(),
            options,
        })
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
        match request::from_value::<PlanRequest>(v).and_then(|r| self.plan_request(r, started)) {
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
        let (pose, _) = pose_vector(&sk, &req.pose, "pose", &mut e);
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
    /// bounds, each one left out is [`Options::default`]'s.
    fn options(&self, o: OptionsSpec, started: Instant) -> Result<Options, Problem> {
        use scene::{MAX_CLEARANCE_M, MAX_DIVERGENCE_LIMIT_DEG, MAX_PROXIMITY_M, MIN_FRAMES};
        let l = &self.limits;
        let d = Options::default();
        let mut e = Errors::default();
        let frames = o.frames.unwrap_or(d.frames);
        if !(MIN_FRAMES..=l.max_frames).contains(&frames) {
            e.push("options.frames", format!("must be {MIN_FRAMES} to {}, got {frames}", l.max_frames));
        }
        let clearance = o.clearance.unwrap_or(d.clearance);
        if !(clearance.is_finite() && (0.0..=MAX_CLEARANCE_M).contains(&clearance)) {
            e.push("options.clearance", format!("must be 0 to {MAX_CLEARANCE_M} metres, got {clearance}"));
        }
        let proximity = o.proximity.unwrap_or(d.proximity);
        if !(proximity.is_finite() && proximity > clearance && proximity <= MAX_PROXIMITY_M) {
            e.push(
                "options.proximity",
                format!("must exceed clearance ({clearance}) and be at most {MAX_PROXIMITY_M} metres, got {proximity}"),
            );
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
        let asked = o.deadline_ms.map(Duration::from_millis);
        let budget = match (asked, self.max_deadline) {
            (Some(a), Some(m)) => Some(a.min(m)),
            (a, m) => a.or(m),
        };
        Ok(Options {
            frames,
            clearance,
            proximity,
            divergence_limit_deg,
            max_keyframes_inserted: max_ins,
            self_collision: o.self_collision.unwrap_or(d.self_collision),
            caution,
            deadline: budget.and_then(|b| started.checked_add(b)).or(d.deadline),
            include_frames: o.include_frames.unwrap_or(d.include_frames),
            include_candidates: o.include_candidates.unwrap_or(d.include_candidates),
        })
    }

    fn keyframes(&self, sk: &Skeleton, specs: &[KeyframeSpec]) -> Result<Vec<Keyframe>, Problem> {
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
            let (pose, given) = pose_vector(sk, &k.pose, &format!("keyframes[{i}].pose"), &mut e);
            out.push(Keyframe { time: k.time, pose, given });
        }
        e.finish_with(out).map_err(Problem::from)
    }
}

/// A pose object into a pose vector (degrees) and the joints it gave, in
/// skeleton order; every joint must exist (an unknown one is reported with
/// the closest names), have one angle per DOF, each finite and within its
/// DOF's limits.
fn pose_vector(sk: &Skeleton, pose: &BTreeMap<String, Vec<f64>>, path: &str, e: &mut Errors) -> (Vec<f64>, Vec<usize>) {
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
            if !a.is_finite() {
                e.push(format!("{p}[{k}]"), "must be a finite number of degrees");
            } else if a < dof.min_deg - KEYFRAME_LIMIT_SLACK_DEG || a > dof.max_deg + KEYFRAME_LIMIT_SLACK_DEG {
                e.push(
                    format!("{p}[{k}]"),
                    format!("{a}° is outside the limits [{}, {}] of {name}.{}", dof.min_deg, dof.max_deg, dof.name),
                );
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
        let o = engine.options(OptionsSpec::default(), Instant::now()).unwrap();
        assert_eq!(format!("{o:?}"), format!("{:?}", Options::default()));
    }

    #[test]
    fn a_valid_request_plans() {
        let p = Engine::default().plan_bytes(format!("{{{KF}}}").as_bytes()).unwrap();
        assert_eq!(p.status, crate::core::plan::Verdict::CollisionFree);
        assert_eq!(p.keyframes.len(), 2);
    }
}
