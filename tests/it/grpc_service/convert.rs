//! JSON requests into protobuf and protobuf answers back into JSON, written
//! here independently of the service's own conversion (see the parent
//! module), so the tests check it rather than repeat it.

use super::*;

// ---------------------------------------------------------------------------
// JSON request -> protobuf (written here independently of the service's own
// conversion, so the test checks it rather than repeats it)
// ---------------------------------------------------------------------------

pub(super) fn f(v: &Value) -> f64 {
    v.as_f64().unwrap_or_else(|| panic!("a number: {v}"))
}

pub(super) fn v3(v: &Value) -> proto::Vec3 {
    proto::Vec3 { x: f(&v[0]), y: f(&v[1]), z: f(&v[2]) }
}

pub(super) fn pose_in(v: &Value) -> BTreeMap<String, proto::Angles> {
    v.as_object()
        .unwrap()
        .iter()
        .map(|(j, a)| (j.clone(), proto::Angles { degrees: a.as_array().unwrap().iter().map(f).collect() }))
        .collect()
}

pub(super) fn shape_in(s: &Value) -> proto::Shape {
    use proto::shape::Shape;
    let shape = match s["type"].as_str().unwrap() {
        "cylinder" => Shape::Cylinder(proto::Cylinder { radius: f(&s["radius"]), half_height: f(&s["half_height"]) }),
        "capsule" => Shape::Capsule(proto::Capsule { radius: f(&s["radius"]), half_height: f(&s["half_height"]) }),
        "sphere" => Shape::Sphere(proto::Sphere { radius: f(&s["radius"]) }),
        "box" => Shape::Box(proto::Box { half_extents: Some(v3(&s["half_extents"])) }),
        "convex" => Shape::Convex(proto::Convex { points: s["points"].as_array().unwrap().iter().map(v3).collect() }),
        "mesh" => Shape::Mesh(proto::Mesh {
            vertices: s["vertices"].as_array().unwrap().iter().map(v3).collect(),
            indices: s["indices"]
                .as_array()
                .unwrap()
                .iter()
                .map(|t| {
                    let n = |i: usize| t[i].as_u64().unwrap() as u32;
                    proto::Triangle { i: n(0), j: n(1), k: n(2) }
                })
                .collect(),
        }),
        other => panic!("shape {other}"),
    };
    proto::Shape { shape: Some(shape) }
}

pub(super) fn plan_request(r: &Value) -> proto::PlanRequest {
    let o = &r["options"];
    let opt_f = |k: &str| o.get(k).map(f);
    let opt_u = |k: &str| o.get(k).map(|v| v.as_u64().unwrap());
    let opt_b = |k: &str| o.get(k).map(|v| v.as_bool().unwrap());
    proto::PlanRequest {
        skeleton: r.get("skeleton").map(|s| proto::SkeletonRef {
            skeleton: Some(proto::skeleton_ref::Skeleton::Name(s.as_str().expect("examples name a skeleton").into())),
        }),
        keyframes: r["keyframes"]
            .as_array()
            .unwrap()
            .iter()
            .map(|k| proto::Keyframe {
                time: f(&k["time"]),
                pose: pose_in(&k["pose"]),
                root: k.get("root").map(|r| proto::Root {
                    position: Some(v3(&r["position"])),
                    rotation: r.get("rotation").map(quaternion_in),
                }),
            })
            .collect(),
        obstacles: r
            .get("obstacles")
            .and_then(Value::as_array)
            .into_iter()
            .flatten()
            .map(|ob| proto::Obstacle {
                id: ob["id"].as_str().unwrap().into(),
                shape: Some(shape_in(&ob["shape"])),
                position: Some(v3(&ob["position"])),
                rotation: ob.get("rotation").map(quaternion_in),
            })
            .collect(),
        options: o.is_object().then(|| proto::Options {
            frames: opt_u("frames").map(|v| v as u32),
            clearance: opt_f("clearance"),
            proximity: opt_f("proximity"),
            divergence_limit_deg: opt_f("divergence_limit_deg"),
            max_keyframes_inserted: opt_u("max_keyframes_inserted").map(|v| v as u32),
            self_collision: opt_b("self_collision"),
            caution: opt_f("caution"),
            deadline_ms: opt_u("deadline_ms"),
            include_frames: opt_b("include_frames"),
            include_candidates: opt_b("include_candidates"),
            output_rate_hz: opt_f("output_rate_hz"),
            clamp_to_limits: opt_b("clamp_to_limits"),
            include_positions: opt_b("include_positions"),
        }),
        convention: match r.get("convention").and_then(Value::as_str) {
            None => proto::Convention::Unspecified,
            Some("gltf") => proto::Convention::Gltf,
            Some("unity") => proto::Convention::Unity,
            Some("unreal") => proto::Convention::Unreal,
            Some(other) => panic!("convention {other}"),
        } as i32,
    }
}

pub(super) fn quaternion_in(q: &Value) -> proto::Quaternion {
    proto::Quaternion { x: f(&q[0]), y: f(&q[1]), z: f(&q[2]), w: f(&q[3]) }
}

// ---------------------------------------------------------------------------
// protobuf answer -> JSON, the contract's shape
// ---------------------------------------------------------------------------

pub(super) fn pose_out(p: &BTreeMap<String, proto::Angles>) -> Value {
    Value::Object(p.iter().map(|(j, a)| (j.clone(), json!(a.degrees))).collect())
}

pub(super) fn quaternion(q: &proto::Quaternion) -> Value {
    json!([q.x, q.y, q.z, q.w])
}

pub(super) fn root_out(r: &proto::Root) -> Value {
    let p = r.position.as_ref().expect("a root has a position");
    json!({ "position": [p.x, p.y, p.z], "rotation": quaternion(r.rotation.as_ref().expect("and a rotation")) })
}

pub(super) fn rotations_out(r: &BTreeMap<String, proto::Quaternion>) -> Value {
    Value::Object(r.iter().map(|(j, q)| (j.clone(), quaternion(q))).collect())
}

pub(super) fn positions_out(p: &proto::WorldPositions) -> Value {
    let v = |v: &Option<proto::Vec3>| {
        let v = v.as_ref().expect("points are set");
        json!([v.x, v.y, v.z])
    };
    json!({
        "joints": Value::Object(p.joints.iter().map(|(j, p)| (j.clone(), v(&Some(*p)))).collect()),
        "arms": Value::Object(
            p.arms.iter().map(|(a, pts)| (a.clone(), json!({ "hand": v(&pts.hand), "elbow": v(&pts.elbow) }))).collect()
        ),
    })
}

pub(super) fn interval(i: &Option<proto::Interval>) -> Value {
    let i = i.as_ref().expect("intervals are set");
    json!([i.start, i.end])
}

pub(super) fn name<E: std::fmt::Debug>(e: Result<E, prost::UnknownEnumValue>, prefix: &str) -> Value {
    // PLAN_STATUS_COLLISION_FREE -> collision_free, via the enum's proto name.
    let debug = format!("{:?}", e.expect("a known enum value"));
    let mut snake = String::new();
    for (i, c) in debug.chars().enumerate() {
        if c.is_uppercase() && i > 0 {
            snake.push('_');
        }
        snake.push(c.to_ascii_lowercase());
    }
    assert!(!snake.starts_with("unspecified"), "{prefix}: unspecified");
    json!(snake)
}

/// A protobuf plan in the JSON contract's shape.
pub(super) fn proto_plan_json(p: &proto::Plan) -> Value {
    let mut out = Map::new();
    out.insert("status".into(), name(proto::PlanStatus::try_from(p.status), "status"));
    out.insert(
        "keyframes".into(),
        p.keyframes
            .iter()
            .map(|k| {
                let mut m = Map::new();
                m.insert("time".into(), json!(k.time));
                m.insert("pose".into(), pose_out(&k.pose));
                m.insert("inserted".into(), json!(k.inserted));
                if let Some(c) = k.correction {
                    m.insert("correction".into(), json!(c));
                }
                if let Some(r) = &k.root {
                    m.insert("root".into(), root_out(r));
                }
                if !k.rotations.is_empty() {
                    m.insert("rotations".into(), rotations_out(&k.rotations));
                }
                if let Some(p) = &k.positions {
                    m.insert("positions".into(), positions_out(p));
                }
                Value::Object(m)
            })
            .collect(),
    );
    out.insert(
        "corrections".into(),
        p.corrections
            .iter()
            .map(|c| {
                json!({
                    "time": c.time, "arm": c.arm, "limb": c.limb, "obstacle": c.obstacle,
                    "task": name(proto::Task::try_from(c.task), "task"),
                    "interval": interval(&c.interval), "selected": c.selected, "divergence_deg": c.divergence_deg, "candidates_evaluated": c.candidates_evaluated,
                    "candidates": c.candidates.iter().map(|k| {
                        let mut m = Map::new();
                        m.insert("pose".into(), pose_out(&k.pose));
                        m.insert("status".into(), name(proto::CandidateStatus::try_from(k.status), "candidate"));
                        if let Some(r) = &k.reason {
                            m.insert("reason".into(), json!(r));
                        }
                        m.insert("divergence_deg".into(), json!(k.divergence_deg));
                        let ell = proto::Ellipsoid::try_from(k.ellipsoid).unwrap();
                        m.insert("ellipsoid".into(), if ell == proto::Ellipsoid::Unspecified { Value::Null } else { name(Ok(ell), "ellipsoid") });
                        m.insert("eigenvalues".into(), if k.eigenvalues.is_empty() { Value::Null } else { json!(k.eigenvalues) });
                        m.insert("distance".into(), json!(k.distance));
                        Value::Object(m)
                    }).collect::<Vec<_>>(),
                })
            })
            .collect(),
    );
    out.insert(
        "unresolved".into(),
        p.unresolved
            .iter()
            .map(|u| {
                json!({ "arm": u.arm, "limb": u.limb, "obstacle": u.obstacle, "interval": interval(&u.interval),
                        "reason": name(proto::UnresolvedReason::try_from(u.reason), "reason") })
            })
            .collect(),
    );
    out.insert(
        "warnings".into(),
        p.warnings
            .iter()
            .map(|w| {
                let mut m = Map::new();
                m.insert("kind".into(), name(proto::WarningKind::try_from(w.kind), "kind"));
                m.insert("message".into(), json!(w.message));
                for (k, v) in [("joint", &w.joint), ("dof", &w.dof), ("obstacle", &w.obstacle), ("limb", &w.limb)] {
                    if !v.is_empty() {
                        m.insert(k.into(), json!(v));
                    }
                }
                if w.interval.is_some() {
                    m.insert("interval".into(), interval(&w.interval));
                }
                for (k, v) in [("angle", w.angle), ("limit", w.limit), ("factor", w.factor), ("distance", w.distance)] {
                    if let Some(v) = v {
                        m.insert(k.into(), json!(v));
                    }
                }
                if let Some(k) = w.keyframe {
                    m.insert("keyframe".into(), json!(k));
                }
                let interpolation = proto::Interpolation::try_from(w.interpolation).unwrap();
                if interpolation != proto::Interpolation::Unspecified {
                    m.insert("interpolation".into(), name(Ok(interpolation), "interpolation"));
                }
                Value::Object(m)
            })
            .collect(),
    );
    if !p.frames.is_empty() {
        out.insert(
            "frames".into(),
            p.frames
                .iter()
                .map(|fr| {
                    let mut m = Map::new();
                    m.insert("time".into(), json!(fr.time));
                    m.insert("pose".into(), pose_out(&fr.pose));
                    if !fr.rotations.is_empty() {
                        m.insert("rotations".into(), rotations_out(&fr.rotations));
                    }
                    if let Some(r) = &fr.root {
                        m.insert("root".into(), root_out(r));
                    }
                    if fr.extra {
                        m.insert("extra".into(), json!(true));
                    }
                    if let Some(p) = &fr.positions {
                        m.insert("positions".into(), positions_out(p));
                    }
                    Value::Object(m)
                })
                .collect(),
        );
    }
    let s = p.stats.as_ref().expect("stats are set");
    out.insert(
        "stats".into(),
        json!({ "elapsed_ms": s.elapsed_ms, "candidates_evaluated": s.candidates_evaluated,
                "collision_queries": s.collision_queries, "iterations": s.iterations }),
    );
    Value::Object(out)
}

/// Every number as an f64 (JSON text keeps `20.0` and `20` apart; the
/// contract does not) and `stats.elapsed_ms` zeroed.
pub(super) fn normalised(v: &Value) -> Value {
    fn walk(v: &Value) -> Value {
        match v {
            Value::Number(n) => json!(n.as_f64().unwrap()),
            Value::Array(a) => Value::Array(a.iter().map(walk).collect()),
            Value::Object(o) => Value::Object(o.iter().map(|(k, v)| (k.clone(), walk(v))).collect()),
            other => other.clone(),
        }
    }
    let mut v = walk(v);
    zero_elapsed_value(&mut v);
    v
}
