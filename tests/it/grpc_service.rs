//! The gRPC side against a real server on port 0, with a tonic client on
//! the HTTP port: every example scene plans over gRPC exactly as over
//! JSON; `Export` answers the HTTP export's bytes; a stream of 100 scenes
//! is answered completely; invalid input, overload, auth, deadlines and
//! panics give the right status codes; health checking and reflection
//! answer. What must be slow (a busy worker, a plan computing past its
//! deadline) is held on its worker by the delay test hook, not computed.

use crate::support::{
    engine_scene, example_names, example_value, expect_problem, mobility_request, scene, until_busy,
    zero_elapsed_value, TestServer, DELAY_HEADER, HOLD,
};
use serde_json::{json, Map, Value};
use std::collections::BTreeMap;
use std::time::{Duration, Instant};
use tonic::transport::Channel;
use tonic::{Code, Request};
use tonic_types::StatusExt;
use viapoint::service::grpc::proto;
use viapoint::service::grpc::proto::planner_client::PlannerClient;

async fn channel(s: &TestServer) -> Channel {
    Channel::from_shared(format!("http://{}", s.addr)).unwrap().connect().await.expect("gRPC connects to the HTTP port")
}

async fn client(s: &TestServer) -> PlannerClient<Channel> {
    PlannerClient::new(channel(s).await)
}

/// `msg` with the delay test hook's metadata: its plan is held `hold` on
/// its worker (the server needs `--test-hooks`), as computing.
fn held<T>(msg: T, hold: Duration) -> Request<T> {
    let mut req = Request::new(msg);
    req.metadata_mut().insert(DELAY_HEADER, hold.as_millis().to_string().parse().unwrap());
    req
}

// ---------------------------------------------------------------------------
// JSON request -> protobuf (written here independently of the service's own
// conversion, so the test checks it rather than repeats it)
// ---------------------------------------------------------------------------

fn f(v: &Value) -> f64 {
    v.as_f64().unwrap_or_else(|| panic!("a number: {v}"))
}

fn v3(v: &Value) -> proto::Vec3 {
    proto::Vec3 { x: f(&v[0]), y: f(&v[1]), z: f(&v[2]) }
}

fn pose_in(v: &Value) -> BTreeMap<String, proto::Angles> {
    v.as_object()
        .unwrap()
        .iter()
        .map(|(j, a)| (j.clone(), proto::Angles { degrees: a.as_array().unwrap().iter().map(f).collect() }))
        .collect()
}

fn shape_in(s: &Value) -> proto::Shape {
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

fn plan_request(r: &Value) -> proto::PlanRequest {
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

fn quaternion_in(q: &Value) -> proto::Quaternion {
    proto::Quaternion { x: f(&q[0]), y: f(&q[1]), z: f(&q[2]), w: f(&q[3]) }
}

// ---------------------------------------------------------------------------
// protobuf answer -> JSON, the contract's shape
// ---------------------------------------------------------------------------

fn pose_out(p: &BTreeMap<String, proto::Angles>) -> Value {
    Value::Object(p.iter().map(|(j, a)| (j.clone(), json!(a.degrees))).collect())
}

fn quaternion(q: &proto::Quaternion) -> Value {
    json!([q.x, q.y, q.z, q.w])
}

fn root_out(r: &proto::Root) -> Value {
    let p = r.position.as_ref().expect("a root has a position");
    json!({ "position": [p.x, p.y, p.z], "rotation": quaternion(r.rotation.as_ref().expect("and a rotation")) })
}

fn rotations_out(r: &BTreeMap<String, proto::Quaternion>) -> Value {
    Value::Object(r.iter().map(|(j, q)| (j.clone(), quaternion(q))).collect())
}

fn interval(i: &Option<proto::Interval>) -> Value {
    let i = i.as_ref().expect("intervals are set");
    json!([i.start, i.end])
}

fn name<E: std::fmt::Debug>(e: Result<E, prost::UnknownEnumValue>, prefix: &str) -> Value {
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
fn proto_plan_json(p: &proto::Plan) -> Value {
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
fn normalised(v: &Value) -> Value {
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

// ---------------------------------------------------------------------------
// Tests
// ---------------------------------------------------------------------------

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn every_example_plans_over_grpc_as_over_json() {
    // A generous deadline: on a loaded machine a debug build's plan must not
    // stop at the 10 s default on one side and not the other.
    let s = TestServer::start(&["--deadline-ms", "120000"]).await;
    let mut grpc = client(&s).await;
    let names = example_names();
    assert!(names.len() >= 8, "the example scenes: {names:?}");
    for file in &names {
        let req = example_value(file);
        let http: Value = s.post_json("/v1/plan", &req).await.json().await.unwrap();
        let mut with_frames = req.clone();
        with_frames["options"]["include_frames"] = json!(true);
        let plan = grpc.plan(plan_request(&req)).await.unwrap_or_else(|e| panic!("{file}: {e}")).into_inner();
        assert_eq!(normalised(&proto_plan_json(&plan)), normalised(&http), "{file}: gRPC and JSON plans differ");
        // Frames too.
        let http: Value = s.post_json("/v1/plan", &with_frames).await.json().await.unwrap();
        let plan = grpc.plan(plan_request(&with_frames)).await.unwrap().into_inner();
        assert!(!plan.frames.is_empty());
        assert_eq!(normalised(&proto_plan_json(&plan)), normalised(&http), "{file} with frames");
    }
    // The same through PlanBatch, in order.
    let all: Vec<Value> = names.iter().map(|n| example_value(n)).collect();
    let http: Value = s.post_json("/v1/plan/batch", &json!({ "requests": all })).await.json().await.unwrap();
    let batch = grpc
        .plan_batch(proto::BatchRequest { requests: all.iter().map(plan_request).collect() })
        .await
        .unwrap()
        .into_inner();
    assert_eq!(batch.results.len(), all.len());
    for (i, r) in batch.results.iter().enumerate() {
        let Some(proto::batch_result::Result::Plan(p)) = &r.result else { panic!("item {i}: {r:?}") };
        assert_eq!(normalised(&proto_plan_json(p)), normalised(&http["results"][i]["plan"]), "batch item {i}");
    }
    s.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn engine_fields_plan_over_grpc_as_over_json() {
    // Unreal's convention, roots, a clamped angle and frames baked at 4 Hz,
    // with an extra frame: every new field both ways. No deadline, so that
    // a slow machine cannot make the two answers differ.
    let s = TestServer::start(&["--deadline-ms", "600000"]).await;
    let mut grpc = client(&s).await;
    let mut req = engine_scene();
    req["options"]["output_rate_hz"] = json!(4);
    let http: Value = s.post_json("/v1/plan", &req).await.json().await.unwrap();
    assert_eq!(http["status"], "collision_free", "{http}");
    assert!(http["keyframes"][0]["root"].is_object() && http["frames"][0]["rotations"].is_object());
    assert!(http["frames"].as_array().unwrap().iter().any(|f| f["extra"] == true), "4 Hz needs an extra frame");
    assert_eq!(http["warnings"][0]["kind"], "clamped_to_limits");
    let plan = grpc.plan(plan_request(&req)).await.unwrap().into_inner();
    assert_eq!(normalised(&proto_plan_json(&plan)), normalised(&http), "gRPC and JSON plans differ");
    s.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn export_answers_the_http_file_byte_for_byte() {
    use prost::Message;
    let s = TestServer::start(&["--deadline-ms", "600000"]).await;
    let mut grpc = client(&s).await;
    let req = example_value("cy_right");
    for (format, accept, rate) in [
        (proto::ExportFormat::Gltf, "model/gltf-binary", None),
        (proto::ExportFormat::Bvh, "application/x-bvh", Some(60.0)),
    ] {
        let path = rate.map_or("/v1/plan".to_string(), |r| format!("/v1/plan?rate_hz={r}"));
        let res = s.json_request(&path, &req).header("accept", accept).send().await.unwrap();
        assert_eq!(res.status(), 200);
        let status = res.headers()["x-viapoint-status"].to_str().unwrap().to_string();
        let http = res.bytes().await.unwrap();
        let msg = proto::ExportRequest { request: Some(plan_request(&req)), format: format as i32, rate_hz: rate };
        let got = grpc.export(msg.clone()).await.unwrap().into_inner();
        assert_eq!(got.data, &http[..], "{accept}: gRPC and HTTP files differ");
        assert_eq!(got.media_type, accept);
        assert_eq!(got.status, proto::PlanStatus::CollisionFree as i32);
        assert_eq!(status, "collision_free");
        // gRPC-Web shares the router: the same bytes over HTTP/1.1.
        let res = s
            .client
            .post(s.url("/viapoint.v1.Planner/Export"))
            .header("content-type", "application/grpc-web+proto")
            .body(grpc_web_body(&msg))
            .send()
            .await
            .unwrap();
        let (messages, trailers) = grpc_web_frames(&res.bytes().await.unwrap());
        assert_eq!(trailers.get("grpc-status").map(String::as_str), Some("0"), "{trailers:?}");
        assert_eq!(proto::ExportResponse::decode(messages[0].as_slice()).unwrap().data, &http[..]);
    }
    // Errors: the paths of the JSON side (the rate's is the query's name).
    let export = |request: Option<proto::PlanRequest>, format: proto::ExportFormat, rate_hz: Option<f64>| {
        proto::ExportRequest { request, format: format as i32, rate_hz }
    };
    let field = |e: &tonic::Status| {
        let details = e.get_error_details();
        details.bad_request().unwrap().field_violations.iter().map(|v| v.field.clone()).collect::<Vec<_>>()
    };
    let err = grpc.export(export(None, proto::ExportFormat::Unspecified, None)).await.unwrap_err();
    assert_eq!(err.code(), Code::InvalidArgument);
    assert_eq!(field(&err), ["format", "request"]);
    for rate in [0.0, 5000.0, f64::NAN] {
        let err =
            grpc.export(export(Some(plan_request(&req)), proto::ExportFormat::Gltf, Some(rate))).await.unwrap_err();
        assert_eq!((err.code(), field(&err)), (Code::InvalidArgument, vec!["rate_hz".to_string()]), "{rate}");
    }
    let mut bad = plan_request(&req);
    bad.keyframes[0].pose.insert("r_knuckle".into(), proto::Angles { degrees: vec![1.0] });
    let err = grpc.export(export(Some(bad), proto::ExportFormat::Bvh, None)).await.unwrap_err();
    assert_eq!(field(&err), ["keyframes[0].pose.r_knuckle"]);
    s.shutdown().await;

    // Authenticated like Plan.
    let s = TestServer::start(&["--api-token", "0123456789abcdef-test"]).await;
    let err =
        client(&s).await.export(export(Some(plan_request(&req)), proto::ExportFormat::Gltf, None)).await.unwrap_err();
    assert_eq!(err.code(), Code::Unauthenticated);
    s.shutdown().await;
}

/// A gRPC-Web request body: one frame — flag 0, the length (4 bytes, big
/// endian), the message.
fn grpc_web_body(msg: &impl prost::Message) -> Vec<u8> {
    let bytes = msg.encode_to_vec();
    let mut body = vec![0u8];
    body.extend_from_slice(&(bytes.len() as u32).to_be_bytes());
    body.extend_from_slice(&bytes);
    body
}

/// A gRPC-Web answer body split into its messages and its trailers (the
/// frame flagged 0x80, `name: value` lines).
fn grpc_web_frames(mut body: &[u8]) -> (Vec<Vec<u8>>, BTreeMap<String, String>) {
    let (mut messages, mut trailers) = (Vec::new(), BTreeMap::new());
    while body.len() >= 5 {
        let len = u32::from_be_bytes([body[1], body[2], body[3], body[4]]) as usize;
        let payload = &body[5..5 + len];
        if body[0] & 0x80 != 0 {
            for line in String::from_utf8_lossy(payload).split("\r\n").filter(|l| !l.is_empty()) {
                let (k, v) = line.split_once(':').expect("a trailer line");
                trailers.insert(k.trim().to_ascii_lowercase(), v.trim().to_string());
            }
        } else {
            messages.push(payload.to_vec());
        }
        body = &body[5 + len..];
    }
    assert!(body.is_empty(), "no bytes after the last frame");
    (messages, trailers)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn grpc_web_over_http1_is_answered_on_the_same_port() {
    use prost::Message;
    let s = TestServer::start(&["--cors-origin", "https://editor.example", "--deadline-ms", "600000"]).await;
    let call = |method: &str, body: Vec<u8>| {
        s.client
            .post(s.url(&format!("/viapoint.v1.Planner/{method}")))
            .header("content-type", "application/grpc-web+proto")
            .header("x-grpc-web", "1")
            .header("origin", "https://editor.example")
            .body(body)
    };
    // A plan over gRPC-Web is the JSON plan (reqwest speaks HTTP/1.1 here).
    let req = example_value("cy_right");
    let res = call("Plan", grpc_web_body(&plan_request(&req))).send().await.unwrap();
    assert_eq!(res.version(), reqwest::Version::HTTP_11);
    assert_eq!(res.status(), 200);
    assert!(res.headers()["content-type"].to_str().unwrap().starts_with("application/grpc-web"));
    assert_eq!(res.headers()["access-control-allow-origin"], "https://editor.example", "CORS for browsers");
    let (messages, trailers) = grpc_web_frames(&res.bytes().await.unwrap());
    assert_eq!(trailers.get("grpc-status").map(String::as_str), Some("0"), "{trailers:?}");
    let plan = proto::Plan::decode(messages[0].as_slice()).unwrap();
    let http: Value = s.post_json("/v1/plan", &req).await.json().await.unwrap();
    assert_eq!(normalised(&proto_plan_json(&plan)), normalised(&http), "gRPC-Web and JSON plans differ");
    // A bad request: INVALID_ARGUMENT (3) with the JSON path, in the trailers.
    let mut bad = plan_request(&req);
    bad.keyframes[0].pose.insert("r_knuckle".into(), proto::Angles { degrees: vec![1.0] });
    // An error without messages is "trailers-only": its status travels in
    // the headers (which CORS exposes to the page), not in a body frame.
    let res = call("Plan", grpc_web_body(&bad)).send().await.unwrap();
    let header = |k: &str| res.headers().get(k).map(|v| v.to_str().unwrap().to_string());
    let (status, message) = (header("grpc-status"), header("grpc-message"));
    let exposed = header("access-control-expose-headers").unwrap_or_default();
    let (messages, trailers) = grpc_web_frames(&res.bytes().await.unwrap());
    assert!(messages.is_empty());
    let status = status.or_else(|| trailers.get("grpc-status").cloned());
    let message = message.or_else(|| trailers.get("grpc-message").cloned()).unwrap_or_default();
    assert_eq!(status.as_deref(), Some("3"), "INVALID_ARGUMENT");
    assert!(
        message.contains("keyframes%5B0%5D.pose.r_knuckle") || message.contains("keyframes[0].pose.r_knuckle"),
        "{message}"
    );
    assert!(exposed.contains("grpc-status") && exposed.contains("grpc-message"), "{exposed}");
    // A browser's preflight names gRPC-Web's headers.
    let pre = s
        .client
        .request(reqwest::Method::OPTIONS, s.url("/viapoint.v1.Planner/Plan"))
        .header("origin", "https://editor.example")
        .header("access-control-request-method", "POST")
        .header("access-control-request-headers", "content-type,x-grpc-web,x-user-agent,grpc-timeout")
        .send()
        .await
        .unwrap();
    assert!(pre.status().is_success(), "{}", pre.status());
    let allowed = pre.headers()["access-control-allow-headers"].to_str().unwrap().to_ascii_lowercase();
    for h in ["x-grpc-web", "x-user-agent", "grpc-timeout", "content-type"] {
        assert!(allowed.contains(h), "{h} in {allowed}");
    }
    s.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn mobility_and_skeletons_match_json() {
    let s = TestServer::start(&[]).await;
    let mut grpc = client(&s).await;
    let req = mobility_request();
    let http: Value = s.post_json("/v1/mobility", &req).await.json().await.unwrap();
    let m = grpc
        .mobility(proto::MobilityRequest {
            skeleton: None,
            pose: pose_in(&req["pose"]),
            arm: "right".into(),
            point: proto::TaskPoint::Hand as i32,
        })
        .await
        .unwrap()
        .into_inner();
    let rows = |r: &[proto::Row]| json!(r.iter().map(|r| r.values.clone()).collect::<Vec<_>>());
    let p3 = |v: &Option<proto::Vec3>| v.as_ref().map(|v| json!([v.x, v.y, v.z]));
    assert_eq!(json!(m.dofs), http["dofs"]);
    assert_eq!(rows(&m.inertia), http["inertia"]);
    assert_eq!(rows(&m.jacobian), http["jacobian"]);
    assert_eq!(rows(&m.mobility), http["mobility"]);
    assert_eq!(json!(m.eigenvalues), http["eigenvalues"]);
    assert_eq!(json!(m.eigenvectors.iter().map(|v| [v.x, v.y, v.z]).collect::<Vec<_>>()), http["eigenvectors"]);
    assert_eq!(name(proto::Ellipsoid::try_from(m.ellipsoid), "ellipsoid"), http["ellipsoid"]);
    assert_eq!(p3(&m.preferred_axis).unwrap(), http["preferred_axis"]);
    assert_eq!(p3(&m.plane_normal), http.get("plane_normal").cloned());
    let pos = m.positions.unwrap();
    assert_eq!(p3(&pos.point).unwrap(), http["positions"]["point"]);

    let list = grpc.list_skeletons(proto::ListSkeletonsRequest {}).await.unwrap().into_inner();
    let http: Value = s.get("/v1/skeletons").await.json().await.unwrap();
    assert_eq!(list.skeletons.len(), http["skeletons"].as_array().unwrap().len());
    let adult = grpc.get_skeleton(proto::GetSkeletonRequest { name: "adult-50th".into() }).await.unwrap().into_inner();
    assert_eq!(adult, list.skeletons[0]);
    assert_eq!(adult.joints.len(), http["skeletons"][0]["joints"].as_array().unwrap().len());
    assert_eq!(adult.limbs.len(), 19);
    let missing = grpc.get_skeleton(proto::GetSkeletonRequest { name: "giant".into() }).await.unwrap_err();
    assert_eq!(missing.code(), Code::NotFound, "{missing:?}");
    s.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_stream_of_100_scenes_is_answered_completely() {
    const N: usize = 100;
    let scenes: Vec<Value> = (0..N).map(scene).collect();
    let s = TestServer::start(&[]).await;
    let mut grpc = client(&s).await;
    let outbound = tokio_stream::iter(
        scenes
            .iter()
            .enumerate()
            .map(|(i, sc)| proto::PlanStreamRequest { id: format!("npc-{i}"), request: Some(plan_request(sc)) })
            .collect::<Vec<_>>(),
    );
    let mut inbound = grpc.plan_stream(outbound).await.unwrap().into_inner();
    let mut answers: Vec<Option<proto::Plan>> = vec![None; N];
    let mut order = Vec::new();
    while let Some(answer) = inbound.message().await.expect("the stream ends cleanly") {
        let i = usize::try_from(answer.index).unwrap();
        assert_eq!(answer.id, format!("npc-{i}"));
        let Some(proto::plan_stream_response::Result::Plan(plan)) = answer.result else {
            panic!("scene {i}: {:?}", answer.result)
        };
        assert!(answers[i].replace(plan).is_none(), "scene {i} answered twice");
        order.push(i);
    }
    assert_eq!(order.len(), N, "every scene answered");
    // Each equals the JSON plan of the same scene (100 plans of a debug
    // build on a loaded machine may take longer than the client's default
    // 120 s).
    let batch = s.json_request("/v1/plan/batch", &json!({ "requests": scenes })).timeout(Duration::from_secs(600));
    let http: Value = batch.send().await.unwrap().json().await.unwrap();
    for (i, plan) in answers.iter().enumerate() {
        let plan = plan.as_ref().unwrap();
        assert_eq!(normalised(&proto_plan_json(plan)), normalised(&http["results"][i]["plan"]), "scene {i}");
    }
    s.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn invalid_input_is_invalid_argument_with_the_field_paths() {
    let s = TestServer::start(&[]).await;
    let mut grpc = client(&s).await;
    let mut bad = plan_request(&scene(0));
    bad.keyframes[0].pose.insert("r_knuckle".into(), proto::Angles { degrees: vec![1.0] });
    bad.keyframes[1].time = -1.0;
    bad.obstacles[0].position = None;
    let err = grpc.plan(bad.clone()).await.unwrap_err();
    assert_eq!(err.code(), Code::InvalidArgument, "{err:?}");
    // JSON parsing would have stopped at the missing position: so does gRPC.
    assert_eq!(err.message(), "obstacles[0].position: required: set this Vec3 {x, y, z}");
    bad.obstacles[0].position = Some(proto::Vec3 { x: -0.3, y: 1.05, z: 0.45 });
    let err = grpc.plan(bad.clone()).await.unwrap_err();
    assert_eq!(err.code(), Code::InvalidArgument);
    assert!(err.message().contains("keyframes[0].pose.r_knuckle: unknown joint 'r_knuckle'"), "{}", err.message());
    assert!(err.message().contains("keyframes[1].time: times must strictly increase"), "{}", err.message());
    let details = err.get_error_details();
    let fields: Vec<&str> =
        details.bad_request().expect("BadRequest details").field_violations.iter().map(|v| v.field.as_str()).collect();
    assert_eq!(fields, ["keyframes[0].pose.r_knuckle", "keyframes[1].time"]);
    // The same paths as the JSON side.
    let mut json_bad = scene(0);
    json_bad["keyframes"][0]["pose"]["r_knuckle"] = json!([1]);
    json_bad["keyframes"][1]["time"] = json!(-1);
    let p: Value = s.post_json("/v1/plan", &json_bad).await.json().await.unwrap();
    let json_fields: Vec<&str> = p["errors"].as_array().unwrap().iter().map(|e| e["path"].as_str().unwrap()).collect();
    assert_eq!(fields, json_fields);

    // NaN, which JSON cannot carry, is refused as the JSON side refuses NaN text.
    let mut nan = plan_request(&scene(0));
    nan.options.as_mut().unwrap().clearance = Some(f64::NAN);
    let err = grpc.plan(nan).await.unwrap_err();
    assert_eq!(err.code(), Code::InvalidArgument);
    assert!(
        err.message().starts_with("options.clearance: NaN and infinite numbers are not allowed"),
        "{}",
        err.message()
    );
    // Unset enums.
    let err = grpc.mobility(proto::MobilityRequest { arm: "right".into(), ..Default::default() }).await.unwrap_err();
    assert_eq!(
        (err.code(), err.message()),
        (Code::InvalidArgument, "point: required: TASK_POINT_HAND or TASK_POINT_ELBOW")
    );

    // A bad batch item is an error result; the others are planned.
    let batch = grpc
        .plan_batch(proto::BatchRequest {
            requests: vec![plan_request(&scene(1)), bad.clone(), plan_request(&scene(2))],
        })
        .await
        .unwrap()
        .into_inner();
    assert!(matches!(batch.results[0].result, Some(proto::batch_result::Result::Plan(_))));
    assert!(matches!(batch.results[2].result, Some(proto::batch_result::Result::Plan(_))));
    let Some(proto::batch_result::Result::Error(p)) = &batch.results[1].result else {
        panic!("{:?}", batch.results[1])
    };
    assert_eq!(p.status, 422);
    assert_eq!(p.r#type, "https://viapoint.dev/problems/invalid-request");
    assert_eq!(p.errors.iter().map(|e| e.path.as_str()).collect::<Vec<_>>(), fields);
    // An empty batch breaks the envelope.
    let err = grpc.plan_batch(proto::BatchRequest { requests: vec![] }).await.unwrap_err();
    assert_eq!((err.code(), err.message()), (Code::InvalidArgument, "requests: a batch needs at least one request"));

    // In a stream too: the bad scene is an error, the stream goes on.
    let outbound = tokio_stream::iter(vec![
        proto::PlanStreamRequest { id: "ok".into(), request: Some(plan_request(&scene(3))) },
        proto::PlanStreamRequest { id: "bad".into(), request: Some(bad) },
        proto::PlanStreamRequest { id: "empty".into(), request: None },
        proto::PlanStreamRequest { id: "ok2".into(), request: Some(plan_request(&scene(4))) },
    ]);
    let mut inbound = grpc.plan_stream(outbound).await.unwrap().into_inner();
    let mut got = BTreeMap::new();
    while let Some(a) = inbound.message().await.unwrap() {
        got.insert(a.id.clone(), a.result.unwrap());
    }
    assert_eq!(got.len(), 4);
    assert!(matches!(got["ok"], proto::plan_stream_response::Result::Plan(_)));
    assert!(matches!(got["ok2"], proto::plan_stream_response::Result::Plan(_)));
    assert!(matches!(&got["bad"], proto::plan_stream_response::Result::Error(p) if p.status == 422));
    assert!(matches!(&got["empty"], proto::plan_stream_response::Result::Error(p) if p.errors[0].path == "request"));
    s.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_batch_envelope_refuses_alike_over_grpc_and_json() {
    let s = TestServer::start(&["--max-batch", "2"]).await;
    let mut grpc = client(&s).await;
    for n in [0, 3] {
        let scenes: Vec<Value> = (0..n).map(scene).collect();
        let p = expect_problem(s.post_json("/v1/plan/batch", &json!({ "requests": scenes })).await, 422).await;
        let requests = scenes.iter().map(plan_request).collect();
        let err = grpc.plan_batch(proto::BatchRequest { requests }).await.unwrap_err();
        assert_eq!(err.code(), Code::InvalidArgument, "{n} requests: {err:?}");
        let field = &p["errors"][0];
        assert_eq!(
            err.message(),
            format!("{}: {}", field["path"].as_str().unwrap(), field["reason"].as_str().unwrap())
        );
    }
    // Within the limit, both plan.
    let two = json!({ "requests": [scene(0), scene(1)] });
    assert_eq!(s.post_json("/v1/plan/batch", &two).await.status(), 200);
    let requests = vec![plan_request(&scene(0)), plan_request(&scene(1))];
    assert_eq!(grpc.plan_batch(proto::BatchRequest { requests }).await.unwrap().into_inner().results.len(), 2);
    s.shutdown().await;
}

/// The result's kind: `plan`, or its problem's type (`answer-too-large`).
fn result_kind(r: &proto::BatchResult) -> &str {
    match &r.result {
        Some(proto::batch_result::Result::Plan(_)) => "plan",
        Some(proto::batch_result::Result::Error(p)) => p.r#type.rsplit('/').next().unwrap_or(&p.r#type),
        None => "neither",
    }
}

/// Identical scenes whose answers do not all fit in `--max-answer-bytes`:
/// the first in request order is planned and the others are the same
/// `answer-too-large` problem on every run of the same `PlanBatch`, also
/// when the first is held so that it finishes last (the JSON batch's rule;
/// before, gRPC had no cap at all). The memory budget is four answers: a
/// batch that did not give its bytes back once sent would starve the next
/// rounds of it. A single `Plan` over the cap is refused with the problem.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn batch_items_are_charged_against_the_answer_cap_in_request_order() {
    let mut big = scene(1);
    big["options"]["include_frames"] = true.into();
    big["options"]["frames"] = 1000.into();
    let plan = viapoint::api::Engine::default().plan_bytes(big.to_string().as_bytes()).unwrap();
    let one = prost::Message::encoded_len(&viapoint::service::grpc::convert::plan(&plan));
    // One fits in one and a half of them, two do not.
    let cap = one * 3 / 2;
    assert!(cap >= 64 * 1024, "the cap's least value is 64 KiB; an answer is only {one} bytes");
    let budget = (4 * one).to_string();
    let s = TestServer::start(&[
        "--test-hooks",
        "--workers",
        "2",
        "--deadline-ms",
        "120000",
        "--max-answer-bytes",
        &cap.to_string(),
        "--max-inflight-bytes",
        &budget,
    ])
    .await;
    let mut grpc = client(&s).await;
    let requests = vec![plan_request(&big); 3];
    let mut refusal = None;
    for round in 0..10 {
        // Items finishing in every order: as they come, the first last, the second last.
        let delay = ["", "0:300", "1:300"][round % 3];
        let mut req = Request::new(proto::BatchRequest { requests: requests.clone() });
        if !delay.is_empty() {
            req.metadata_mut().insert(DELAY_HEADER, delay.parse().unwrap());
        }
        let run = format!("round {round}, delay {delay:?}, cap {cap} bytes, {one} bytes an answer");
        let results = grpc.plan_batch(req).await.unwrap_or_else(|e| panic!("{run}: {e:?}")).into_inner().results;
        let kinds: Vec<&str> = results.iter().map(result_kind).collect();
        assert_eq!(kinds, ["plan", "answer-too-large", "answer-too-large"], "{run}");
        // The same problem for both, on every round: the JSON side's 422.
        assert_eq!(results[1], results[2], "{run}");
        let first = refusal.get_or_insert_with(|| results[1].clone());
        assert_eq!(&results[1], first, "{run}");
    }
    match &refusal.unwrap().result {
        Some(proto::batch_result::Result::Error(p)) => {
            assert_eq!(p.status, 422);
            assert!(p.detail.contains(&format!("over the limit of {cap} bytes")), "{p:?}");
        }
        other => panic!("{other:?}"),
    }
    // A plan of twice the frames is over the cap on its own: refused whole.
    let mut bigger = big.clone();
    bigger["options"]["frames"] = 2000.into();
    let err = grpc.plan(plan_request(&bigger)).await.unwrap_err();
    assert_eq!(err.code(), Code::InvalidArgument, "{err:?}");
    assert!(err.message().contains(&format!("over the limit of {cap} bytes")), "{err:?}");
    grpc.plan(plan_request(&big)).await.expect("one answer fits");
    s.shutdown().await;
}

/// Frames × scenes over `--max-answer-frames` is refused before any
/// planning, over gRPC as over JSON and in the same words: `PlanBatch` at
/// `requests` (its items, each held 5 s by the test hook if planned, are
/// refused at once and no plan is counted), `Plan` at `options.frames`.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn answer_frames_over_the_limit_are_refused_before_planning() {
    let s = TestServer::start(&["--test-hooks", "--max-answer-frames", "100"]).await;
    let mut grpc = client(&s).await;
    let mut framed = scene(0);
    framed["options"]["include_frames"] = true.into();
    framed["options"]["frames"] = 50.into();
    let scenes = vec![framed.clone(); 3];
    let p = expect_problem(s.post_json("/v1/plan/batch", &json!({ "requests": scenes })).await, 422).await;
    let expected = |p: &Value| {
        let field = &p["errors"][0];
        format!("{}: {}", field["path"].as_str().unwrap(), field["reason"].as_str().unwrap())
    };
    let ms = HOLD.as_millis();
    let mut req = Request::new(proto::BatchRequest { requests: scenes.iter().map(plan_request).collect() });
    req.metadata_mut().insert(DELAY_HEADER, format!("0:{ms},1:{ms},2:{ms}").parse().unwrap());
    let sent = Instant::now();
    let err = grpc.plan_batch(req).await.unwrap_err();
    assert!(sent.elapsed() < HOLD, "refused only after {:?}: its items were planned", sent.elapsed());
    assert_eq!(err.code(), Code::InvalidArgument, "{err:?}");
    assert_eq!(err.message(), expected(&p));
    assert!(err.message().starts_with("requests: the answer would hold 150 sampled frames"), "{err:?}");
    // The single plan, at its own path.
    let mut one = framed.clone();
    one["options"]["frames"] = 150.into();
    let p = expect_problem(s.post_json("/v1/plan", &one).await, 422).await;
    let err = grpc.plan(plan_request(&one)).await.unwrap_err();
    assert_eq!(err.code(), Code::InvalidArgument, "{err:?}");
    assert_eq!(err.message(), expected(&p));
    assert!(err.message().starts_with("options.frames: "), "{err:?}");
    // Refused plans count as invalid on both sides; none was computed.
    let metrics = s.get("/metrics").await.text().await.unwrap();
    for computed in ["collision_free", "unresolved"] {
        let line = format!(r#"viapoint_plans_total{{outcome="{computed}"}}"#);
        assert!(!metrics.contains(&line), "a plan was computed:\n{metrics}");
    }
    // At the limit, both plan.
    let results = grpc
        .plan_batch(proto::BatchRequest { requests: vec![plan_request(&framed); 2] })
        .await
        .expect("100 frames are within the limit")
        .into_inner()
        .results;
    assert_eq!(results.iter().map(result_kind).collect::<Vec<_>>(), ["plan", "plan"]);
    s.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn overload_is_resource_exhausted_at_once() {
    let s = TestServer::start(&["--test-hooks", "--workers", "1", "--queue", "0"]).await;
    let mut grpc = client(&s).await;
    // The one worker holds a plan sent over gRPC.
    let mut busy_client = grpc.clone();
    let sent = Instant::now();
    let admitted = tokio::spawn(async move { busy_client.plan(held(plan_request(&scene(0)), HOLD)).await });
    until_busy(&s).await;
    let err = grpc.plan(plan_request(&scene(0))).await.unwrap_err();
    assert_eq!(err.code(), Code::ResourceExhausted, "{err:?}");
    assert_eq!(err.get_error_details().retry_info().and_then(|r| r.retry_delay), Some(Duration::from_secs(1)));
    // The HTTP side sees the same full pool, and batches are refused alike.
    assert_eq!(s.post_json("/v1/plan", &scene(0)).await.status(), 503);
    let err = grpc.plan_batch(proto::BatchRequest { requests: vec![plan_request(&scene(0))] }).await.unwrap_err();
    assert_eq!(err.code(), Code::ResourceExhausted);
    // A stream scene refused for overload is an error result (retry it); the stream goes on.
    let mut inbound = grpc
        .plan_stream(tokio_stream::iter(vec![proto::PlanStreamRequest {
            id: "late".into(),
            request: Some(plan_request(&scene(0))),
        }]))
        .await
        .unwrap()
        .into_inner();
    let a = inbound.message().await.unwrap().unwrap();
    assert!(matches!(&a.result, Some(proto::plan_stream_response::Result::Error(p)) if p.status == 503), "{a:?}");
    assert!(inbound.message().await.unwrap().is_none());
    // At once: all refused before the held plan could be done.
    assert!(sent.elapsed() < HOLD, "refused only {:?} after the held plan was sent", sent.elapsed());
    // The admitted plan completes.
    let plan = admitted.await.unwrap().expect("the admitted plan completes").into_inner();
    assert!(plan.keyframes.len() >= 2);
    // Free again, at once: the pool gives the place back before the answer
    // leaves the worker, so a call the moment it arrives is admitted.
    grpc.plan(plan_request(&scene(0))).await.expect("admitted once the worker is free");
    s.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn auth_guards_the_planner_and_leaves_health_and_reflection_open() {
    const TOKEN: &str = "grpc-test-token-0123456789";
    let s = TestServer::start(&["--api-token", TOKEN]).await;
    let mut grpc = client(&s).await;
    let err = grpc.plan(plan_request(&scene(0))).await.unwrap_err();
    assert_eq!(err.code(), Code::Unauthenticated, "{err:?}");
    let err = grpc.list_skeletons(proto::ListSkeletonsRequest {}).await.unwrap_err();
    assert_eq!(err.code(), Code::Unauthenticated);
    let mut wrong = Request::new(plan_request(&scene(0)));
    wrong.metadata_mut().insert("authorization", "Bearer not-the-token-at-all".parse().unwrap());
    assert_eq!(grpc.plan(wrong).await.unwrap_err().code(), Code::Unauthenticated);
    let err = grpc
        .plan_stream(tokio_stream::iter(vec![proto::PlanStreamRequest::default()]))
        .await
        .expect_err("a stream without the token is refused");
    assert_eq!(err.code(), Code::Unauthenticated);

    let mut right = Request::new(plan_request(&scene(0)));
    right.metadata_mut().insert("authorization", format!("Bearer {TOKEN}").parse().unwrap());
    right.metadata_mut().insert("x-request-id", "tick-7/npc-1".parse().unwrap());
    let res = grpc.plan(right).await.expect("the right token is accepted");
    assert_eq!(res.metadata().get("x-request-id").unwrap(), "tick-7/npc-1");

    // No token needed for health and reflection.
    let mut health = tonic_health::pb::health_client::HealthClient::new(channel(&s).await);
    let r = health.check(tonic_health::pb::HealthCheckRequest { service: String::new() }).await.unwrap();
    assert_eq!(r.into_inner().status, tonic_health::pb::health_check_response::ServingStatus::Serving as i32);
    assert!(reflected_services(&s).await.contains(&"viapoint.v1.Planner".to_string()));
    s.shutdown().await;
}

async fn reflected_services(s: &TestServer) -> Vec<String> {
    use tonic_reflection::pb::v1::server_reflection_client::ServerReflectionClient;
    use tonic_reflection::pb::v1::server_reflection_request::MessageRequest;
    use tonic_reflection::pb::v1::server_reflection_response::MessageResponse;
    use tonic_reflection::pb::v1::ServerReflectionRequest;
    let mut r = ServerReflectionClient::new(channel(s).await);
    let req = ServerReflectionRequest {
        host: String::new(),
        message_request: Some(MessageRequest::ListServices(String::new())),
    };
    let mut answers = r.server_reflection_info(tokio_stream::iter(vec![req])).await.unwrap().into_inner();
    let answer = answers.message().await.unwrap().unwrap();
    let Some(MessageResponse::ListServicesResponse(list)) = answer.message_response else { panic!("{answer:?}") };
    list.service.into_iter().map(|s| s.name).collect()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn health_and_reflection_answer() {
    use prost::Message;
    use tonic_health::pb::health_check_response::ServingStatus;
    use tonic_health::pb::HealthCheckRequest;
    let s = TestServer::start(&[]).await;
    let mut health = tonic_health::pb::health_client::HealthClient::new(channel(&s).await);
    for service in ["", "viapoint.v1.Planner"] {
        let r = health.check(HealthCheckRequest { service: service.into() }).await.unwrap().into_inner();
        assert_eq!(r.status, ServingStatus::Serving as i32, "{service:?}");
    }
    let err = health.check(HealthCheckRequest { service: "nope".into() }).await.unwrap_err();
    assert_eq!(err.code(), Code::NotFound);

    let services = reflected_services(&s).await;
    for want in ["viapoint.v1.Planner", "grpc.health.v1.Health", "grpc.reflection.v1.ServerReflection"] {
        assert!(services.iter().any(|s| s == want), "{want} in {services:?}");
    }
    // The Planner's file, with its comments (units) for `grpcurl describe`.
    use tonic_reflection::pb::v1::server_reflection_client::ServerReflectionClient;
    use tonic_reflection::pb::v1::server_reflection_request::MessageRequest;
    use tonic_reflection::pb::v1::server_reflection_response::MessageResponse;
    use tonic_reflection::pb::v1::ServerReflectionRequest;
    let mut r = ServerReflectionClient::new(channel(&s).await);
    let req = ServerReflectionRequest {
        host: String::new(),
        message_request: Some(MessageRequest::FileContainingSymbol("viapoint.v1.Planner".into())),
    };
    let answer = r
        .server_reflection_info(tokio_stream::iter(vec![req]))
        .await
        .unwrap()
        .into_inner()
        .message()
        .await
        .unwrap()
        .unwrap();
    let Some(MessageResponse::FileDescriptorResponse(files)) = answer.message_response else { panic!("{answer:?}") };
    let names: Vec<String> = files
        .file_descriptor_proto
        .iter()
        .map(|b| prost_types::FileDescriptorProto::decode(b.as_slice()).unwrap().name.unwrap_or_default())
        .collect();
    assert!(names.contains(&"viapoint/v1/planner.proto".to_string()), "{names:?}");
    // Unknown methods are UNIMPLEMENTED, not an HTTP 404.
    let mut raw = tonic::client::Grpc::new(channel(&s).await);
    raw.ready().await.unwrap();
    let codec = tonic_prost::ProstCodec::<proto::ListSkeletonsRequest, proto::SkeletonList>::default();
    let path = tonic::codegen::http::uri::PathAndQuery::from_static("/viapoint.v1.Planner/Nope");
    let err = raw.unary(Request::new(proto::ListSkeletonsRequest {}), path, codec).await.unwrap_err();
    assert_eq!(err.code(), Code::Unimplemented);
    // And the JSON side still answers on the same port.
    assert_eq!(s.get("/healthz").await.status(), 200);
    s.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_grpc_deadline_reaches_the_planner() {
    let s = TestServer::start(&["--test-hooks"]).await;
    let mut grpc = client(&s).await;
    // A plan held on its worker far past the call's deadline, as a plan
    // still computing: no options.deadline_ms, and the server's 10 s cap is
    // past the call's, so only the call's deadline can end the hold in
    // time. It becomes the planner's (a share of what is left of it), the
    // hold ends there, and the planner stops and answers in time.
    let mut req = held(plan_request(&scene(1)), Duration::from_secs(600));
    req.set_timeout(Duration::from_secs(4));
    let plan = grpc.plan(req).await.expect("answered within the call's deadline").into_inner();
    assert_eq!(plan.status, proto::PlanStatus::Unresolved as i32);
    assert!(
        plan.unresolved.iter().any(|u| u.reason == proto::UnresolvedReason::Deadline as i32),
        "{:?}",
        plan.unresolved
    );
    s.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_panic_is_internal_and_fails_only_its_call() {
    let s = TestServer::start(&["--test-hooks"]).await;
    let mut grpc = client(&s).await;
    let mut req = Request::new(plan_request(&scene(5)));
    req.metadata_mut().insert("x-viapoint-test-panic", "1".parse().unwrap());
    let err = grpc.plan(req).await.unwrap_err();
    assert_eq!(err.code(), Code::Internal);
    assert!(!err.message().contains("fault injected"), "nothing internal leaks: {}", err.message());
    grpc.plan(plan_request(&scene(5))).await.expect("the next call is fine");
    let metrics = s.get("/metrics").await.text().await.unwrap();
    assert!(metrics.contains(r#"route="/viapoint.v1.Planner/Plan",status="500""#), "{metrics}");
    s.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn shutdown_ends_open_streams_with_unavailable_after_answering_what_was_read() {
    let mut s = TestServer::start(&[]).await;
    let mut grpc = client(&s).await;
    let (tx, rx) = tokio::sync::mpsc::channel(4);
    let mut inbound = grpc.plan_stream(tokio_stream::wrappers::ReceiverStream::new(rx)).await.unwrap().into_inner();
    tx.send(proto::PlanStreamRequest { id: "a".into(), request: Some(plan_request(&scene(0))) }).await.unwrap();
    let a = inbound.message().await.unwrap().unwrap();
    assert_eq!(a.id, "a");
    // The client keeps its side open; shutdown must not wait for it.
    let stopped = s.begin_shutdown();
    let err =
        tokio::time::timeout(Duration::from_secs(10), inbound.message()).await.expect("the stream ends").unwrap_err();
    assert_eq!(err.code(), Code::Unavailable, "{err:?}");
    tokio::time::timeout(Duration::from_secs(10), stopped)
        .await
        .expect("shutdown does not wait for the grace period")
        .unwrap();
    drop(tx);
}

/// A Plan whose message is not protobuf (30 bytes of 0xff, framed as
/// gRPC-Web) is the client's mistake: `INVALID_ARGUMENT` saying so, not the
/// `INTERNAL` that docs/grpc.md keeps for our bugs; the next call is
/// answered as usual.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_message_that_is_not_protobuf_is_invalid_argument() {
    let s = TestServer::start(&[]).await;
    let mut body = vec![0u8];
    body.extend_from_slice(&30u32.to_be_bytes());
    body.extend_from_slice(&[0xff; 30]);
    let res = s
        .client
        .post(s.url("/viapoint.v1.Planner/Plan"))
        .header("content-type", "application/grpc-web+proto")
        .body(body)
        .send()
        .await
        .unwrap();
    // A trailers-only answer carries its status in the headers.
    let headers = res.headers().clone();
    let (messages, trailers) = grpc_web_frames(&res.bytes().await.unwrap());
    assert!(messages.is_empty());
    let field =
        |name: &str| trailers.get(name).cloned().or_else(|| headers.get(name).map(|v| v.to_str().unwrap().to_string()));
    assert_eq!(field("grpc-status").as_deref(), Some("3"), "{headers:?} {trailers:?}");
    let message = field("grpc-message").unwrap_or_default();
    assert!(message.contains("protobuf"), "{message}");
    let mut grpc = client(&s).await;
    grpc.plan(plan_request(&example_value("cy_right"))).await.expect("the next call is fine");
    // A made-up method: UNIMPLEMENTED, counted under `unknown`.
    let res = s
        .client
        .post(s.url("/viapoint.v1.Planner/Nope"))
        .header("content-type", "application/grpc-web+proto")
        .body(vec![0u8, 0, 0, 0, 0])
        .send()
        .await
        .unwrap();
    assert_eq!(res.headers().get("grpc-status").map(|v| v.to_str().unwrap().to_string()).as_deref(), Some("12"));
    // Each call is counted by method and code: the refusal tonic made
    // before our handler ran too, and the status carried in trailers.
    let metrics = s.get("/metrics").await.text().await.unwrap();
    for line in [
        r#"viapoint_grpc_requests_total{method="/viapoint.v1.Planner/Plan",code="INVALID_ARGUMENT"} 1"#,
        r#"viapoint_grpc_requests_total{method="/viapoint.v1.Planner/Plan",code="OK"} 1"#,
        r#"viapoint_grpc_requests_total{method="unknown",code="UNIMPLEMENTED"} 1"#,
    ] {
        assert!(metrics.contains(line), "missing {line} in\n{metrics}");
    }
    s.shutdown().await;
}

/// The connection counters, read over a connection of their own (a new
/// client): reading them opens exactly one connection, open while read.
async fn connection_metrics(s: &TestServer) -> (u64, u64) {
    let text = reqwest::Client::new().get(s.url("/metrics")).send().await.unwrap().text().await.unwrap();
    let value = |name: &str| -> u64 {
        text.lines()
            .find_map(|l| l.strip_prefix(name))
            .and_then(|v| v.trim().parse().ok())
            .unwrap_or_else(|| panic!("no {name} in\n{text}"))
    };
    (value("viapoint_connections_accepted_total "), value("viapoint_connections_open "))
}

/// A client that keeps its idle channel open with HTTP/2 pings (tonic's
/// `http2_keep_alive_interval` with `keep_alive_while_idle`, as grpc-go,
/// grpc-java and grpcio clients do) keeps its connection past the
/// keep-alive timeout: its pings are answered and count as activity, and
/// are never a reason to close; its next call goes on the same connection.
/// The service pings too (every second here) without disturbing it.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn keep_alive_pings_hold_an_idle_channel_open() {
    let s = TestServer::start(&["--keep-alive-timeout-ms", "2000", "--http2-keep-alive-interval-ms", "1000"]).await;
    let channel = tonic::transport::Endpoint::from_shared(format!("http://{}", s.addr))
        .unwrap()
        .http2_keep_alive_interval(Duration::from_secs(1))
        .keep_alive_while_idle(true)
        .connect()
        .await
        .expect("gRPC connects");
    let mut grpc = PlannerClient::new(channel);
    grpc.plan(plan_request(&scene(0))).await.expect("the first call");
    let (accepted, _) = connection_metrics(&s).await;
    // Idle for more than twice the keep-alive timeout, a few pings each way.
    tokio::time::sleep(Duration::from_secs(5)).await;
    grpc.plan(plan_request(&scene(0))).await.expect("the call after 5 s idle");
    let (accepted_after, _) = connection_metrics(&s).await;
    assert_eq!(
        accepted_after,
        accepted + 1,
        "a connection other than the metrics' own was accepted: the channel's was closed"
    );
    s.shutdown().await;
}

/// The service pings an HTTP/2 peer that has gone quiet and closes the
/// connection when no answer comes within another interval: a raw HTTP/2
/// client that sends its preface and settings, then only reads, is pinged
/// and closed within about two intervals (500 ms each here), long before
/// the keep-alive timeout (6 s).
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_service_pings_http2_peers_and_closes_one_that_does_not_answer() {
    use tokio::io::{AsyncReadExt, AsyncWriteExt};
    let s = TestServer::start(&["--keep-alive-timeout-ms", "6000", "--http2-keep-alive-interval-ms", "500"]).await;
    let mut tcp = tokio::net::TcpStream::connect(s.addr).await.unwrap();
    let mut hello = b"PRI * HTTP/2.0\r\n\r\nSM\r\n\r\n".to_vec();
    // An empty SETTINGS frame.
    hello.extend_from_slice(&[0, 0, 0, 0x4, 0, 0, 0, 0, 0]);
    tcp.write_all(&hello).await.unwrap();
    let started = Instant::now();
    let mut got = Vec::new();
    let mut buf = [0u8; 4096];
    // Until the service closes (or resets) the connection.
    while let Ok(Ok(n @ 1..)) = tokio::time::timeout(Duration::from_secs(10), tcp.read(&mut buf)).await {
        got.extend_from_slice(&buf[..n]);
    }
    let took = started.elapsed();
    let mut frames = Vec::new();
    let mut rest = &got[..];
    while rest.len() >= 9 {
        let len = u32::from_be_bytes([0, rest[0], rest[1], rest[2]]) as usize;
        frames.push((rest[3], rest[4]));
        rest = &rest[(9 + len).min(rest.len())..];
    }
    assert!(frames.contains(&(0x6, 0)), "no PING came; frames (type, flags): {frames:?}");
    assert!(took < Duration::from_secs(4), "closed only after {took:?}; frames (type, flags): {frames:?}");
    s.shutdown().await;
}

/// The service's pings and their answers are not activity: an idle
/// channel that does not ping itself (tonic's default) answers them and is
/// still closed at the keep-alive timeout, not held open for ever; its next
/// call connects again.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_services_own_pings_do_not_hold_an_idle_connection_open() {
    let s = TestServer::start(&["--keep-alive-timeout-ms", "2000", "--http2-keep-alive-interval-ms", "500"]).await;
    let mut grpc = client(&s).await;
    grpc.plan(plan_request(&scene(0))).await.expect("the first call");
    tokio::time::sleep(Duration::from_millis(3500)).await;
    let (_, open) = connection_metrics(&s).await;
    assert_eq!(open, 1, "the idle channel's connection is still open besides the metrics' own");
    grpc.plan(plan_request(&scene(0))).await.expect("the channel connects again");
    s.shutdown().await;
}
