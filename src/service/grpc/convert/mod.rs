//! Between the protobuf messages and the JSON contract's types.
//!
//! Requests become the very structs the JSON side deserialises
//! ([`api::PlanRequest`], [`api::MobilityRequest`]), so the same `Engine`
//! validates and plans them and the two sides cannot behave differently.
//! What JSON parsing would have rejected before the engine saw it is
//! rejected here, with the same JSON paths: a missing required message
//! (`obstacles[0].position`), an unset oneof or enum, a tensor without 3
//! rows, and any NaN or infinite number (JSON has none). Answers go the
//! other way, field for field, in `answers`.

use super::proto;
use crate::api::export::ExportFormat;
use crate::api::problem::Problem;
use crate::api::response::{CorrectionOut, Plan, PoseOut, RootOut, RotationsOut, UnresolvedOut, WarningOut};
use crate::api::{self, Convention, MobilityResponse, RootSpec, SkeletonRef};
use crate::core::collision::{ObstacleSpec, ShapeSpec};
use crate::core::error::{Errors, NOT_FINITE};
use crate::core::mobility::{Ellipsoid, TaskPoint};
use crate::core::plan::Status;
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
    let convention = convention(&mut e, r.convention);
    done(e, api::PlanRequest { skeleton, keyframes, obstacles, options, convention })
}

/// A request's convention (`None`: unspecified, the default).
fn convention(e: &mut Errors, c: i32) -> Option<Convention> {
    match proto::Convention::try_from(c) {
        Ok(proto::Convention::Unspecified) => None,
        Ok(proto::Convention::Gltf) => Some(Convention::Gltf),
        Ok(proto::Convention::Unity) => Some(Convention::Unity),
        Ok(proto::Convention::Unreal) => Some(Convention::Unreal),
        Err(_) => {
            e.push("convention", "must be CONVENTION_GLTF, CONVENTION_UNITY or CONVENTION_UNREAL");
            None
        }
    }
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
    let convention = convention(&mut e, r.convention);
    done(e, api::MobilityRequest { skeleton, pose, arm: r.arm, point: point.to_string(), convention })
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
        include_positions: o.include_positions,
    }
}

mod answers;

pub use answers::{mobility, plan, plan_status, problem, skeleton_spec};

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
