//! Between the protobuf messages and the JSON contract's types.
//!
//! Requests become the very structs the JSON side deserialises
//! ([`api::PlanRequest`], [`api::MobilityRequest`]), so the same `Engine`
//! validates and plans them and the two sides cannot behave differently.
//! What JSON parsing would have rejected before the engine saw it is
//! rejected here, with the same JSON paths: a missing required message
//! (`obstacles[0].position`), an unset oneof or enum, a tensor without 3
//! rows, and any NaN or infinite number (JSON has none). Answers go the
//! other way, field for field.

use super::proto;
use crate::api::export::ExportFormat;
use crate::api::problem::Problem;
use crate::api::response::{CorrectionOut, Plan, PoseOut, RootOut, RotationsOut, UnresolvedOut, WarningOut};
use crate::api::{self, Convention, MobilityResponse, RootSpec, SkeletonRef};
use crate::core::collision::{ObstacleSpec, ShapeSpec};
use crate::core::error::{Errors, NOT_FINITE};
use crate::core::mobility::{Ellipsoid, TaskPoint};
use crate::core::plan::candidates::Status;
use crate::core::plan::{Interpolation, Reason, Verdict, WarningKind};
use crate::core::skeleton::{ArmSpec, DofSpec, InertiaSpec, JointSpec, LimbSpec, SkeletonSpec};
use std::collections::BTreeMap;

// The field errors of one request gather in the core's accumulator, as the
// JSON side's do; the functions below add what only protobuf needs.

/// `v`, recording a NaN or infinity at `path` as the JSON side records NaN text.
fn num(e: &mut Errors, path: impl FnOnce() -> String, v: f64) -> f64 {
    if !v.is_finite() {
        e.push(path(), NOT_FINITE);
    }
    v
}

/// Each of `vs` must be finite (`path[i]`).
fn nums(e: &mut Errors, path: &str, vs: &[f64]) {
    for (i, &v) in vs.iter().enumerate() {
        num(e, || format!("{path}[{i}]"), v);
    }
}

/// A required `Vec3` message as JSON's `[x, y, z]`.
fn vec3_in(e: &mut Errors, path: &str, v: Option<&proto::Vec3>) -> [f64; 3] {
    match v {
        None => {
            e.push(path, "required: set this Vec3 {x, y, z}");
            [0.0; 3]
        }
        Some(v) => {
            let a = [v.x, v.y, v.z];
            nums(e, path, &a);
            a
        }
    }
}

/// `value`, or every recorded error as a 422.
fn done<T>(e: Errors, value: T) -> Result<T, Problem> {
    e.finish_with(value).map_err(Problem::from)
}

fn join(prefix: &str, field: &str) -> String {
    if prefix.is_empty() {
        field.to_string()
    } else {
        format!("{prefix}.{field}")
    }
}

// ---------------------------------------------------------------------------
// Requests
// ---------------------------------------------------------------------------

/// A plan request, as the JSON side would have parsed it.
///
/// # Errors
/// 422 with the JSON path of each field JSON parsing would have rejected.
pub fn plan_request(r: proto::PlanRequest) -> Result<api::PlanRequest, Problem> {
    let mut e = Errors::default();
    let skeleton = r.skeleton.map(|s| skeleton_ref(&mut e, "skeleton", s));
    let keyframes = r
        .keyframes
        .into_iter()
        .enumerate()
        .map(|(i, k)| api::KeyframeSpec {
            time: num(&mut e, || format!("keyframes[{i}].time"), k.time),
            pose: pose(k.pose),
            root: k.root.map(|r| root(&mut e, &format!("keyframes[{i}].root"), r)),
        })
        .collect();
    let obstacles = r.obstacles.into_iter().enumerate().map(|(i, o)| obstacle(&mut e, i, o)).collect();
    let options = r.options.map(|o| options(&mut e, o));
    let convention = match proto::Convention::try_from(r.convention) {
        Ok(proto::Convention::Unspecified) => None,
        Ok(proto::Convention::Gltf) => Some(Convention::Gltf),
        Ok(proto::Convention::Unity) => Some(Convention::Unity),
        Ok(proto::Convention::Unreal) => Some(Convention::Unreal),
        Err(_) => {
            e.push("convention", "must be CONVENTION_GLTF, CONVENTION_UNITY or CONVENTION_UNREAL");
            None
        }
    };
    done(e, api::PlanRequest { skeleton, keyframes, obstacles, options, convention })
}

/// An export request: the plan request as the JSON side would have parsed
/// it, the format and the rate (`rate_hz` of the HTTP query).
///
/// # Errors
/// 422 at `request` when it is missing, at `format` for an unset or
/// unknown format, with the plan request's own paths (as over JSON, not
/// prefixed) for its fields; the rate's bounds are the engine's.
pub fn export_request(r: proto::ExportRequest) -> Result<(api::PlanRequest, ExportFormat, Option<f64>), Problem> {
    let format = match proto::ExportFormat::try_from(r.format) {
        Ok(proto::ExportFormat::Gltf) => Some(ExportFormat::Gltf),
        Ok(proto::ExportFormat::Bvh) => Some(ExportFormat::Bvh),
        Ok(proto::ExportFormat::Unspecified) | Err(_) => None,
    };
    let mut e = Errors::default();
    if format.is_none() {
        e.push("format", "must be EXPORT_FORMAT_GLTF or EXPORT_FORMAT_BVH");
    }
    if r.request.is_none() {
        e.push("request", "required: the scene to plan");
    }
    e.finish().map_err(Problem::from)?;
    match (r.request, format) {
        (Some(request), Some(format)) => Ok((plan_request(request)?, format, r.rate_hz)),
        // Not reached: an unset one was reported above.
        _ => Err(Problem::field("request", "required: the scene to plan")),
    }
}

/// A root transform, as JSON's `{position: [x, y, z], rotation: [x, y, z, w]}`.
fn root(e: &mut Errors, path: &str, r: proto::Root) -> RootSpec {
    let position = vec3_in(e, &format!("{path}.position"), r.position.as_ref());
    let rotation = r.rotation.map(|q| {
        let a = [q.x, q.y, q.z, q.w];
        nums(e, &format!("{path}.rotation"), &a);
        a
    });
    RootSpec { position, rotation }
}

/// A mobility request, as the JSON side would have parsed it.
///
/// # Errors
/// 422 as for [`plan_request`]; an unset `point` is 422 at `point`.
pub fn mobility_request(r: proto::MobilityRequest) -> Result<api::MobilityRequest, Problem> {
    let mut e = Errors::default();
    let skeleton = r.skeleton.map(|s| skeleton_ref(&mut e, "skeleton", s));
    let pose = pose(r.pose);
    let point = match proto::TaskPoint::try_from(r.point) {
        Ok(proto::TaskPoint::Hand) => "hand",
        Ok(proto::TaskPoint::Elbow) => "elbow",
        _ => {
            e.push("point", "required: TASK_POINT_HAND or TASK_POINT_ELBOW");
            ""
        }
    };
    done(e, api::MobilityRequest { skeleton, pose, arm: r.arm, point: point.to_string() })
}

/// Angles are checked by the engine (finite, within limits), with the JSON paths.
fn pose(pose: BTreeMap<String, proto::Angles>) -> BTreeMap<String, Vec<f64>> {
    pose.into_iter().map(|(joint, a)| (joint, a.degrees)).collect()
}

fn skeleton_ref(e: &mut Errors, path: &str, s: proto::SkeletonRef) -> SkeletonRef {
    match s.skeleton {
        Some(proto::skeleton_ref::Skeleton::Name(n)) => SkeletonRef::Name(n),
        Some(proto::skeleton_ref::Skeleton::Definition(d)) => SkeletonRef::Inline(Box::new(skeleton(e, path, d))),
        None => {
            e.push(path, "set `name` (a built-in skeleton) or `definition` (a full skeleton), or leave `skeleton` out");
            SkeletonRef::Name(String::new())
        }
    }
}

fn skeleton(e: &mut Errors, path: &str, s: proto::Skeleton) -> SkeletonSpec {
    let joints = s
        .joints
        .into_iter()
        .enumerate()
        .map(|(i, j)| {
            let p = format!("{path}.joints[{i}]");
            JointSpec {
                offset: vec3_in(e, &format!("{p}.offset"), j.offset.as_ref()),
                dofs: j
                    .dofs
                    .into_iter()
                    .enumerate()
                    .map(|(k, d)| {
                        let p = format!("{p}.dofs[{k}]");
                        DofSpec {
                            axis: vec3_in(e, &format!("{p}.axis"), d.axis.as_ref()),
                            min: num(e, || format!("{p}.min"), d.min),
                            max: num(e, || format!("{p}.max"), d.max),
                            name: d.name,
                        }
                    })
                    .collect(),
                name: j.name,
                parent: j.parent,
                note: j.note,
            }
        })
        .collect();
    let limbs = s
        .limbs
        .into_iter()
        .enumerate()
        .map(|(i, l)| {
            let p = format!("{path}.limbs[{i}]");
            LimbSpec {
                start: vec3_in(e, &format!("{p}.start"), l.start.as_ref()),
                end: vec3_in(e, &format!("{p}.end"), l.end.as_ref()),
                radius: num(e, || format!("{p}.radius"), l.radius),
                mass: num(e, || format!("{p}.mass"), l.mass),
                com: num(e, || format!("{p}.com"), l.com),
                inertia: inertia(e, &format!("{p}.inertia"), l.inertia),
                name: l.name,
                joint: l.joint,
                note: l.note,
            }
        })
        .collect();
    let arms = s
        .arms
        .into_iter()
        .map(|a| ArmSpec {
            name: a.name,
            shoulder: a.shoulder,
            elbow: a.elbow,
            wrist: a.wrist,
            upper: a.upper,
            lower: a.lower,
            hand: a.hand,
        })
        .collect();
    SkeletonSpec { name: s.name, note: s.note, joints, limbs, arms }
}

fn inertia(e: &mut Errors, path: &str, i: Option<proto::Inertia>) -> InertiaSpec {
    use proto::inertia::Inertia;
    let model = |m: &str| InertiaSpec::Model(m.to_string());
    match i.and_then(|i| i.inertia) {
        // Absent: the JSON default.
        None => model("rod"),
        Some(Inertia::Model(m)) => match proto::InertiaModel::try_from(m) {
            Ok(proto::InertiaModel::Rod) => model("rod"),
            Ok(proto::InertiaModel::Cylinder) => model("cylinder"),
            Ok(proto::InertiaModel::Point) => model("point"),
            _ => {
                e.push(path, "model must be INERTIA_MODEL_ROD, INERTIA_MODEL_CYLINDER or INERTIA_MODEL_POINT");
                model("rod")
            }
        },
        Some(Inertia::Tensor(t)) => {
            if t.rows.len() != 3 {
                e.push(path, format!("a tensor needs exactly 3 rows, got {}", t.rows.len()));
                return model("rod");
            }
            let mut m = [[0.0; 3]; 3];
            for (r, row) in t.rows.iter().enumerate() {
                m[r] = vec3_in(e, &format!("{path}[{r}]"), Some(row));
            }
            InertiaSpec::Tensor(m)
        }
    }
}

fn obstacle(e: &mut Errors, i: usize, o: proto::Obstacle) -> ObstacleSpec {
    use proto::shape::Shape;
    let p = format!("obstacles[{i}]");
    let position = vec3_in(e, &format!("{p}.position"), o.position.as_ref());
    let rotation = o.rotation.map(|q| {
        let a = [q.x, q.y, q.z, q.w];
        nums(e, &format!("{p}.rotation"), &a);
        a
    });
    let sp = format!("{p}.shape");
    let shape = match o.shape.and_then(|s| s.shape) {
        None => {
            e.push(&sp, "required: set one of cylinder, sphere, box, capsule, convex, mesh");
            ShapeSpec::Sphere { radius: 0.0 }
        }
        Some(Shape::Cylinder(c)) => ShapeSpec::Cylinder {
            radius: num(e, || format!("{sp}.radius"), c.radius),
            half_height: num(e, || format!("{sp}.half_height"), c.half_height),
        },
        Some(Shape::Sphere(s)) => ShapeSpec::Sphere { radius: num(e, || format!("{sp}.radius"), s.radius) },
        Some(Shape::Box(b)) => {
            ShapeSpec::Box { half_extents: vec3_in(e, &format!("{sp}.half_extents"), b.half_extents.as_ref()) }
        }
        Some(Shape::Capsule(c)) => ShapeSpec::Capsule {
            radius: num(e, || format!("{sp}.radius"), c.radius),
            half_height: num(e, || format!("{sp}.half_height"), c.half_height),
        },
        Some(Shape::Convex(c)) => ShapeSpec::Convex {
            points: c
                .points
                .iter()
                .enumerate()
                .map(|(k, v)| vec3_in(e, &format!("{sp}.points[{k}]"), Some(v)))
                .collect(),
        },
        Some(Shape::Mesh(m)) => ShapeSpec::Mesh {
            vertices: m
                .vertices
                .iter()
                .enumerate()
                .map(|(k, v)| vec3_in(e, &format!("{sp}.vertices[{k}]"), Some(v)))
                .collect(),
            indices: m.indices.iter().map(|t| [t.i, t.j, t.k]).collect(),
        },
    };
    ObstacleSpec { id: o.id, shape, position, rotation }
}

fn options(e: &mut Errors, o: proto::Options) -> api::OptionsSpec {
    let mut f = |name: &str, v: Option<f64>| v.map(|v| num(e, || join("options", name), v));
    api::OptionsSpec {
        frames: o.frames.map(|v| v as usize),
        clearance: f("clearance", o.clearance),
        proximity: f("proximity", o.proximity),
        divergence_limit_deg: f("divergence_limit_deg", o.divergence_limit_deg),
        max_keyframes_inserted: o.max_keyframes_inserted.map(|v| v as usize),
        self_collision: o.self_collision,
        caution: f("caution", o.caution),
        deadline_ms: o.deadline_ms,
        include_frames: o.include_frames,
        include_candidates: o.include_candidates,
        output_rate_hz: f("output_rate_hz", o.output_rate_hz),
        clamp_to_limits: o.clamp_to_limits,
    }
}

// ---------------------------------------------------------------------------
// Answers
// ---------------------------------------------------------------------------

fn vec3(a: [f64; 3]) -> proto::Vec3 {
    proto::Vec3 { x: a[0], y: a[1], z: a[2] }
}

fn interval(a: [f64; 2]) -> Option<proto::Interval> {
    Some(proto::Interval { start: a[0], end: a[1] })
}

fn quaternion(q: [f64; 4]) -> proto::Quaternion {
    proto::Quaternion { x: q[0], y: q[1], z: q[2], w: q[3] }
}

fn root_out(r: &RootOut) -> proto::Root {
    proto::Root { position: Some(vec3(r.position)), rotation: Some(quaternion(r.rotation)) }
}

fn rotations_out(r: Option<&RotationsOut>) -> BTreeMap<String, proto::Quaternion> {
    r.iter().flat_map(|r| r.0.iter()).map(|(j, q)| (j.clone(), quaternion(*q))).collect()
}

fn warning(w: &WarningOut) -> proto::Warning {
    proto::Warning {
        kind: match w.kind {
            WarningKind::LimitOvershoot => proto::WarningKind::LimitOvershoot,
            WarningKind::ClampedToLimits => proto::WarningKind::ClampedToLimits,
            WarningKind::UnitsSuspect => proto::WarningKind::UnitsSuspect,
            WarningKind::PlaybackClearance => proto::WarningKind::PlaybackClearance,
        } as i32,
        message: w.message.clone(),
        joint: w.joint.clone().unwrap_or_default(),
        dof: w.dof.clone().unwrap_or_default(),
        interval: w.interval.and_then(interval),
        angle: w.angle,
        keyframe: w.keyframe.map(index),
        limit: w.limit,
        obstacle: w.obstacle.clone().unwrap_or_default(),
        factor: w.factor,
        limb: w.limb.clone().unwrap_or_default(),
        interpolation: match w.interpolation {
            None => proto::Interpolation::Unspecified,
            Some(Interpolation::Linear) => proto::Interpolation::Linear,
            Some(Interpolation::Slerp) => proto::Interpolation::Slerp,
        } as i32,
        distance: w.distance,
    }
}

fn pose_out(p: &PoseOut) -> BTreeMap<String, proto::Angles> {
    p.0.iter().map(|(j, a)| (j.clone(), proto::Angles { degrees: a.clone() })).collect()
}

fn ellipsoid(e: Ellipsoid) -> proto::Ellipsoid {
    match e {
        Ellipsoid::Axis => proto::Ellipsoid::Axis,
        Ellipsoid::Plane => proto::Ellipsoid::Plane,
        Ellipsoid::Sphere => proto::Ellipsoid::Sphere,
    }
}

fn index(i: usize) -> u32 {
    // Indices are bounded by the limits (candidates, corrections): far below u32::MAX.
    u32::try_from(i).unwrap_or(u32::MAX)
}

/// A plan's status.
pub fn plan_status(v: Verdict) -> i32 {
    let status = match v {
        Verdict::CollisionFree => proto::PlanStatus::CollisionFree,
        Verdict::Unresolved => proto::PlanStatus::Unresolved,
    };
    status as i32
}

/// A plan, field for field.
pub fn plan(p: &Plan) -> proto::Plan {
    proto::Plan {
        status: plan_status(p.status),
        keyframes: p
            .keyframes
            .iter()
            .map(|k| proto::PlanKeyframe {
                time: k.time,
                pose: pose_out(&k.pose),
                inserted: k.inserted,
                correction: k.correction.map(index),
                root: k.root.as_ref().map(root_out),
                rotations: rotations_out(k.rotations.as_ref()),
            })
            .collect(),
        corrections: p.corrections.iter().map(correction).collect(),
        unresolved: p.unresolved.iter().map(unresolved).collect(),
        warnings: p.warnings.iter().map(warning).collect(),
        frames: p
            .frames
            .iter()
            .flatten()
            .map(|f| proto::Frame {
                time: f.time,
                pose: pose_out(&f.pose),
                rotations: rotations_out(f.rotations.as_ref()),
                root: f.root.as_ref().map(root_out),
                extra: f.extra,
            })
            .collect(),
        stats: Some(proto::Stats {
            elapsed_ms: p.stats.elapsed_ms,
            candidates_evaluated: p.stats.candidates_evaluated,
            collision_queries: p.stats.collision_queries,
            iterations: p.stats.iterations,
        }),
    }
}

fn correction(c: &CorrectionOut) -> proto::Correction {
    proto::Correction {
        time: c.time,
        arm: c.arm.clone(),
        limb: c.limb.clone(),
        obstacle: c.obstacle.clone(),
        task: match c.task {
            TaskPoint::Hand => proto::Task::Hand,
            TaskPoint::Elbow => proto::Task::Elbow,
        } as i32,
        interval: interval(c.interval),
        selected: index(c.selected),
        divergence_deg: c.divergence_deg,
        candidates_evaluated: index(c.candidates_evaluated),
        candidates: c
            .candidates
            .iter()
            .map(|k| proto::Candidate {
                pose: pose_out(&k.pose),
                status: match k.status {
                    Status::Valid => proto::CandidateStatus::Valid,
                    Status::Collides => proto::CandidateStatus::Collides,
                    Status::JointLimit => proto::CandidateStatus::JointLimit,
                    Status::TooFar => proto::CandidateStatus::TooFar,
                    Status::PathCollides => proto::CandidateStatus::PathCollides,
                } as i32,
                reason: k.reason.clone(),
                divergence_deg: k.divergence_deg,
                ellipsoid: k.ellipsoid.map_or(proto::Ellipsoid::Unspecified, ellipsoid) as i32,
                eigenvalues: k.eigenvalues.map(|e| e.to_vec()).unwrap_or_default(),
                distance: k.distance,
            })
            .collect(),
    }
}

fn unresolved(u: &UnresolvedOut) -> proto::Unresolved {
    use proto::UnresolvedReason as R;
    proto::Unresolved {
        arm: u.arm.clone(),
        limb: u.limb.clone(),
        obstacle: u.obstacle.clone(),
        interval: interval(u.interval),
        reason: match u.reason {
            Reason::NoValidCandidate => R::NoValidCandidate,
            Reason::KeyframeCollides => R::KeyframeCollides,
            Reason::NotCorrectable => R::NotCorrectable,
            Reason::LimitReached => R::LimitReached,
            Reason::Deadline => R::Deadline,
        } as i32,
    }
}

/// A mobility answer, field for field.
pub fn mobility(m: &MobilityResponse) -> proto::MobilityResponse {
    let rows = |m: &[Vec<f64>]| m.iter().map(|r| proto::Row { values: r.clone() }).collect();
    proto::MobilityResponse {
        dofs: m.dofs.clone(),
        inertia: rows(&m.inertia),
        jacobian: rows(&m.jacobian),
        mobility: rows(&m.mobility),
        eigenvalues: m.eigenvalues.to_vec(),
        eigenvectors: m.eigenvectors.iter().map(|&v| vec3(v)).collect(),
        ellipsoid: ellipsoid(m.ellipsoid) as i32,
        preferred_axis: Some(vec3(m.preferred_axis)),
        plane_normal: m.plane_normal.map(vec3),
        positions: Some(proto::Positions {
            shoulder: Some(vec3(m.positions.shoulder)),
            elbow: Some(vec3(m.positions.elbow)),
            point: Some(vec3(m.positions.point)),
        }),
    }
}

/// A skeleton in the request format, field for field.
pub fn skeleton_spec(s: &SkeletonSpec) -> proto::Skeleton {
    proto::Skeleton {
        name: s.name.clone(),
        note: s.note.clone(),
        joints: s
            .joints
            .iter()
            .map(|j| proto::Joint {
                name: j.name.clone(),
                parent: j.parent.clone(),
                offset: Some(vec3(j.offset)),
                dofs: j
                    .dofs
                    .iter()
                    .map(|d| proto::Dof { name: d.name.clone(), axis: Some(vec3(d.axis)), min: d.min, max: d.max })
                    .collect(),
                note: j.note.clone(),
            })
            .collect(),
        limbs: s
            .limbs
            .iter()
            .map(|l| proto::Limb {
                name: l.name.clone(),
                joint: l.joint.clone(),
                start: Some(vec3(l.start)),
                end: Some(vec3(l.end)),
                radius: l.radius,
                mass: l.mass,
                com: l.com,
                inertia: Some(proto::Inertia {
                    inertia: Some(match &l.inertia {
                        InertiaSpec::Model(m) => proto::inertia::Inertia::Model(match m.as_str() {
                            "rod" => proto::InertiaModel::Rod,
                            "cylinder" => proto::InertiaModel::Cylinder,
                            "point" => proto::InertiaModel::Point,
                            _ => proto::InertiaModel::Unspecified,
                        } as i32),
                        InertiaSpec::Tensor(t) => proto::inertia::Inertia::Tensor(proto::InertiaTensor {
                            rows: t.iter().map(|&r| vec3(r)).collect(),
                        }),
                    }),
                }),
                note: l.note.clone(),
            })
            .collect(),
        arms: s
            .arms
            .iter()
            .map(|a| proto::Arm {
                name: a.name.clone(),
                shoulder: a.shoulder.clone(),
                elbow: a.elbow.clone(),
                wrist: a.wrist.clone(),
                upper: a.upper.clone(),
                lower: a.lower.clone(),
                hand: a.hand.clone(),
            })
            .collect(),
    }
}

/// A problem, field for field.
pub fn problem(p: &Problem) -> proto::Problem {
    proto::Problem {
        r#type: p.kind.clone(),
        title: p.title.clone(),
        status: u32::from(p.status),
        detail: p.detail.clone(),
        errors: p.errors.iter().map(|f| proto::FieldError { path: f.path.clone(), reason: f.reason.clone() }).collect(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn v(x: f64, y: f64, z: f64) -> Option<proto::Vec3> {
        Some(proto::Vec3 { x, y, z })
    }

    #[test]
    fn missing_messages_and_non_finite_numbers_name_their_json_path() {
        let req = proto::PlanRequest {
            keyframes: vec![proto::Keyframe { time: f64::NAN, pose: BTreeMap::new(), root: None }],
            obstacles: vec![
                proto::Obstacle { id: "a".into(), shape: None, position: v(0.0, f64::INFINITY, 0.0), rotation: None },
                proto::Obstacle {
                    id: "b".into(),
                    shape: Some(proto::Shape {
                        shape: Some(proto::shape::Shape::Sphere(proto::Sphere { radius: f64::NAN })),
                    }),
                    position: None,
                    rotation: None,
                },
            ],
            options: Some(proto::Options { caution: Some(f64::NAN), ..Default::default() }),
            skeleton: Some(proto::SkeletonRef { skeleton: None }),
            convention: 0,
        };
        let p = plan_request(req).unwrap_err();
        assert_eq!(p.status, 422);
        let paths: Vec<&str> = p.errors.iter().map(|e| e.path.as_str()).collect();
        assert_eq!(
            paths,
            [
                "skeleton",
                "keyframes[0].time",
                "obstacles[0].position[1]",
                "obstacles[0].shape",
                "obstacles[1].position",
                "obstacles[1].shape.radius",
                "options.caution"
            ]
        );
    }

    #[test]
    fn unset_enums_are_invalid() {
        let req = proto::MobilityRequest { arm: "right".into(), ..Default::default() };
        let p = mobility_request(req).unwrap_err();
        assert_eq!(p.errors[0].path, "point");
    }

    #[test]
    fn skeletons_round_trip() {
        let engine = crate::api::Engine::default();
        for spec in engine.skeletons() {
            let mut e = Errors::default();
            let back = skeleton(&mut e, "skeleton", skeleton_spec(&spec));
            assert!(e.0.is_empty());
            assert_eq!(back, spec);
        }
    }
}
