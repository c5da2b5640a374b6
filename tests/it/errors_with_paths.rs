//! Every request mistake names its place, through a real server on port 0,
//! over HTTP and over gRPC.
//!
//! Over HTTP: a shape mistake anywhere, even deep inside an inline
//! skeleton, is a 422 whose error names the exact JSON path of the field;
//! malformed JSON (a syntax error, a truncation) is a 400 wherever it is;
//! unknown names suggest the closest valid ones; no message names a Rust
//! type.
//!
//! Over gRPC: the same mistakes are INVALID_ARGUMENT with a
//! `google.rpc.BadRequest` whose field violations name the same paths.
//! Protobuf cannot carry some JSON mistakes at all (a misspelt field, a
//! missing number, a vector of two numbers, text that is not JSON); there
//! the test sends what protobuf can get wrong in the same place (an unset
//! message, an unset oneof, an unknown enum value).

use crate::support::{expect_problem, scene, TestServer};
use serde_json::{json, Value};
use std::collections::BTreeMap;
use tonic::transport::Channel;
use tonic::{Code, Status};
use tonic_types::StatusExt;
use viapoint::service::grpc::proto;
use viapoint::service::grpc::proto::planner_client::PlannerClient;

/// Words that would mean a message leaks the implementation's types.
const RUST_WORDS: &[&str] = &[
    "Spec",
    "SkeletonRef",
    "PlanRequest",
    "struct ",
    "enum ",
    "untagged",
    "variant of",
    "f64",
    "f32",
    "usize",
    "u32",
    "u64",
    "i64",
    "sequence",
    "a map",
    "Vec<",
    "Option<",
    "BTreeMap",
];

fn assert_no_rust_type(text: &str) {
    for w in RUST_WORDS {
        assert!(!text.contains(w), "{text:?} names a Rust type ({w:?})");
    }
}

// ---------------------------------------------------------------------------
// HTTP
// ---------------------------------------------------------------------------

/// POSTs raw text to `/v1/plan` and checks the problem's status; returns it.
async fn plan_problem(s: &TestServer, body: &str, status: u16) -> Value {
    let p = expect_problem(s.post_raw("/v1/plan", "application/json", body.to_string()).await, status).await;
    assert_no_rust_type(&p["detail"].to_string());
    assert_no_rust_type(&p["errors"].to_string());
    p
}

/// A 422 for `body` whose first (and only) error is at `path`; returns its reason.
async fn invalid_at(s: &TestServer, body: &Value, path: &str) -> String {
    let p = plan_problem(s, &body.to_string(), 422).await;
    assert_eq!(p["errors"][0]["path"], json!(path), "{p}");
    assert_eq!(p["errors"].as_array().unwrap().len(), 1, "{p}");
    assert_eq!(p["detail"].as_str().unwrap(), format!("{path}: {}", p["errors"][0]["reason"].as_str().unwrap()));
    p["errors"][0]["reason"].as_str().unwrap().to_string()
}

/// The built-in skeleton as the service serves it.
async fn adult(s: &TestServer) -> Value {
    s.get("/v1/skeletons/adult-50th").await.json().await.unwrap()
}

/// Index of the element named `name` in a JSON array of named objects.
fn index_of(items: &Value, name: &str) -> usize {
    items.as_array().unwrap().iter().position(|i| i["name"] == name).unwrap_or_else(|| panic!("no {name}"))
}

/// A plan request for `scene(0)` with this inline skeleton.
fn with_skeleton(sk: Value) -> Value {
    let mut body = scene(0);
    body["skeleton"] = sk;
    body
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn inline_skeleton_mistakes_name_their_field() {
    let s = TestServer::start(&[]).await;
    let sk = adult(&s).await;
    let limb = index_of(&sk["limbs"], "r_forearm");
    let joint = index_of(&sk["joints"], "r_elbow");

    // `mas` for `mass`.
    let mut bad = sk.clone();
    let mass = bad["limbs"][limb].as_object_mut().unwrap().remove("mass").unwrap();
    bad["limbs"][limb]["mas"] = mass;
    let reason = invalid_at(&s, &with_skeleton(bad), &format!("skeleton.limbs[{limb}].mas")).await;
    assert_eq!(
        reason,
        "unknown field `mas`, expected one of `name`, `joint`, `start`, `end`, `radius`, `mass`, `com`, `inertia`, \
         `note`"
    );

    // A missing `com`: reported at the field that is missing.
    let mut bad = sk.clone();
    bad["limbs"][limb].as_object_mut().unwrap().remove("com");
    let reason = invalid_at(&s, &with_skeleton(bad), &format!("skeleton.limbs[{limb}].com")).await;
    assert_eq!(reason, "missing field `com`");

    // An offset of two numbers, and of four.
    let mut bad = sk.clone();
    bad["joints"][joint]["offset"] = json!([0, -0.365]);
    let reason = invalid_at(&s, &with_skeleton(bad), &format!("skeleton.joints[{joint}].offset")).await;
    assert_eq!(reason, "invalid length 2, expected an array of length 3");
    let mut bad = sk.clone();
    bad["joints"][joint]["offset"] = json!([0, -0.365, 0, 1]);
    let reason = invalid_at(&s, &with_skeleton(bad), &format!("skeleton.joints[{joint}].offset")).await;
    assert!(reason.starts_with("too many elements"), "{reason}");

    // A field joints do not have.
    let mut bad = sk.clone();
    bad["joints"][joint]["rotation"] = json!([0, 0, 0, 1]);
    let reason = invalid_at(&s, &with_skeleton(bad), &format!("skeleton.joints[{joint}].rotation")).await;
    assert!(reason.starts_with("unknown field `rotation`, expected one of `name`, `parent`, `offset`"), "{reason}");

    // A wrong type deep inside: a DOF limit as text, an inertia as an object,
    // a tensor row of two numbers.
    let mut bad = sk.clone();
    bad["joints"][joint]["dofs"][1]["max"] = json!("80");
    let reason = invalid_at(&s, &with_skeleton(bad), &format!("skeleton.joints[{joint}].dofs[1].max")).await;
    assert_eq!(reason, "invalid type: string \"80\", expected a number");
    let mut bad = sk.clone();
    bad["limbs"][limb]["inertia"] = json!({ "model": "rod" });
    let reason = invalid_at(&s, &with_skeleton(bad), &format!("skeleton.limbs[{limb}].inertia")).await;
    assert!(reason.starts_with("invalid type: object, expected \"rod\", \"cylinder\", \"point\" or a 3x3 tensor"));
    let mut bad = sk.clone();
    bad["limbs"][limb]["inertia"] = json!([[1, 0, 0], [0, 1], [0, 0, 1]]);
    let reason = invalid_at(&s, &with_skeleton(bad), &format!("skeleton.limbs[{limb}].inertia[1]")).await;
    assert_eq!(reason, "invalid length 2, expected an array of length 3");

    // Neither a name nor an object.
    let reason = invalid_at(&s, &with_skeleton(json!(5)), "skeleton").await;
    assert_eq!(
        reason,
        "invalid type: integer `5`, expected a built-in skeleton's name (a string) or a skeleton object"
    );
    s.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn obstacle_mistakes_name_their_field() {
    let s = TestServer::start(&[]).await;
    let with = |field: &str, v: Value| {
        let mut body = scene(0);
        body["obstacles"][0][field] = v;
        body
    };
    let reason = invalid_at(&s, &with("rotation", json!("identity")), "obstacles[0].rotation").await;
    assert_eq!(reason, "invalid type: string \"identity\", expected an array of length 4");
    let reason = invalid_at(&s, &with("rotation", json!([0, 0, 1])), "obstacles[0].rotation").await;
    assert_eq!(reason, "invalid length 3, expected an array of length 4");
    let reason = invalid_at(&s, &with("rotate", json!([0, 0, 0, 1])), "obstacles[0].rotate").await;
    assert_eq!(reason, "unknown field `rotate`, expected one of `id`, `shape`, `position`, `rotation`");

    // Inside the shape, whatever its type, each field keeps its path.
    let shape = |v: Value| with("shape", v);
    // serde_json writes keys in order, so `colour` comes before `type`: not
    // a field of any shape.
    let colour = shape(json!({ "type": "sphere", "radius": 0.05, "colour": "red" }));
    let reason = invalid_at(&s, &colour, "obstacles[0].shape.colour").await;
    assert_eq!(
        reason,
        "unknown field `colour`, expected one of `type`, `radius`, `half_height`, `half_extents`, `points`, \
         `vertices`, `indices`"
    );
    // With the `type` first, the fields of that type.
    let text = scene(0).to_string().replacen(
        r#"{"radius":0.05,"type":"sphere"}"#,
        r#"{"type":"sphere","radius":0.05,"colour":"red"}"#,
        1,
    );
    let p = plan_problem(&s, &text, 422).await;
    assert_eq!(p["errors"][0]["path"], json!("obstacles[0].shape.colour"), "{text}");
    assert_eq!(p["errors"][0]["reason"], json!("unknown field `colour`, expected `radius`"));
    let text = scene(0).to_string().replacen(
        r#"{"radius":0.05,"type":"sphere"}"#,
        r#"{"type":"sphere","half_height":0.05}"#,
        1,
    );
    let p = plan_problem(&s, &text, 422).await;
    assert_eq!(p["errors"][0]["path"], json!("obstacles[0].shape.half_height"), "{text}");
    let reason =
        invalid_at(&s, &shape(json!({ "type": "sphere", "radius": "big" })), "obstacles[0].shape.radius").await;
    assert_eq!(reason, "invalid type: string \"big\", expected a number");
    let reason =
        invalid_at(&s, &shape(json!({ "type": "capsule", "radius": 0.05 })), "obstacles[0].shape.half_height").await;
    assert_eq!(reason, "missing field `half_height`");
    let reason = invalid_at(&s, &shape(json!({ "type": "spher", "radius": 0.05 })), "obstacles[0].shape.type").await;
    assert!(reason.ends_with("; did you mean 'sphere'?"), "{reason}");
    let mesh = json!({ "type": "mesh", "vertices": [[0, 0, 0], [1, 0, 0], [0, 1, 0]], "indices": [[0, 1, -2]] });
    let reason = invalid_at(&s, &shape(mesh), "obstacles[0].shape.indices[0][2]").await;
    assert_eq!(reason, "invalid value: integer `-2`, expected an integer from 0 to 4294967295");
    s.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn one_answer_lists_a_wrong_option_beside_a_wrong_time_and_a_wrong_obstacle() {
    // A mistake of shape (an option of the wrong type) no longer hides the
    // broken rules of the fields that read, and each field's mistakes are
    // listed, in one 422, on a plan, a batch item and an export alike.
    let s = TestServer::start(&[]).await;
    let mut body = scene(0);
    body["options"] = json!({ "clearance": "5 mm" });
    body["keyframes"][1]["time"] = json!(-1.0);
    body["obstacles"][0]["shape"]["radius"] = json!(-0.04);
    let want = ["options.clearance", "keyframes[1].time", "obstacles[0].shape.radius"];
    let paths = |p: &Value| -> Vec<String> {
        p["errors"].as_array().unwrap().iter().map(|e| e["path"].as_str().unwrap().to_string()).collect()
    };
    let p = plan_problem(&s, &body.to_string(), 422).await;
    assert_eq!(paths(&p), want, "{p}");
    assert_eq!(p["detail"], json!("3 fields break the contract; see errors"), "{p}");
    let batch: Value =
        s.post_json("/v1/plan/batch", &json!({ "requests": [scene(1), body.clone()] })).await.json().await.unwrap();
    assert!(batch["results"][0].get("plan").is_some(), "{batch}");
    assert_eq!(paths(&batch["results"][1]["error"]), want, "{batch}");
    let res = s.json_request("/v1/plan", &body).header("accept", "model/gltf-binary").send().await.unwrap();
    let export = expect_problem(res, 422).await;
    assert_eq!(paths(&export), want, "{export}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn malformed_json_is_400_wherever_it_is() {
    let s = TestServer::start(&[]).await;
    let text = scene(0).to_string();
    let cases = [
        // A trailing comma inside a keyframe's angles.
        text.replacen("[0,10,0]", "[0,10,0,]", 1),
        // The keyframes themselves as `[1,2,]`: a wrong shape and a syntax
        // error; the syntax error wins.
        r#"{"keyframes":[1,2,]}"#.to_string(),
        // A shape mistake before the syntax error.
        text.replacen(r#""time":0"#, r#""time":"zero""#, 1).replacen("}]", "},]", 1),
        // Truncated, at a few places.
        text[..text.len() / 2].to_string(),
        text[..text.len() - 1].to_string(),
        r#"{"keyframes":[{"time":0,"pose":"#.to_string(),
        // Text after the object.
        format!("{text} x"),
    ];
    for body in cases {
        let p = plan_problem(&s, &body, 400).await;
        assert_eq!(p["type"], json!("https://viapoint.dev/problems/malformed-json"), "{body}: {p}");
        assert!(p["detail"].as_str().unwrap().starts_with("the body is not valid JSON: "), "{body}: {p}");
        assert!(p.get("errors").is_none(), "{p}");
    }
    // The same for the other JSON endpoints.
    for path in ["/v1/mobility", "/v1/plan/batch"] {
        let p = expect_problem(s.post_raw(path, "application/json", r#"{"arm":"right","#).await, 400).await;
        assert_no_rust_type(&p["detail"].to_string());
    }
    // Valid JSON that is not an object is a shape mistake at the root.
    let p = plan_problem(&s, "[1,2]", 422).await;
    assert_eq!(p["errors"][0]["path"], json!("$"));
    assert_eq!(p["errors"][0]["reason"], json!("the body must be a JSON object, got an array"));
    s.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn unknown_names_suggest_the_closest_valid_ones() {
    let s = TestServer::start(&[]).await;

    // A joint in a pose.
    let mut body = scene(0);
    let angles = body["keyframes"][0]["pose"].as_object_mut().unwrap().remove("r_shoulder").unwrap();
    body["keyframes"][0]["pose"]["r_sholder"] = angles;
    let reason = invalid_at(&s, &body, "keyframes[0].pose.r_sholder").await;
    assert_eq!(reason, "unknown joint 'r_sholder' in skeleton 'adult-50th'; did you mean 'r_shoulder'?");

    // A skeleton name.
    let mut body = scene(0);
    body["skeleton"] = json!("adult-50");
    let reason = invalid_at(&s, &body, "skeleton").await;
    assert_eq!(
        reason,
        "unknown skeleton 'adult-50'; built-in: adult-50th (or send a skeleton object); did you mean 'adult-50th'?"
    );
    let p = expect_problem(s.get("/v1/skeletons/adult50th").await, 404).await;
    assert_eq!(
        p["detail"],
        json!("there is no built-in skeleton 'adult50th'; built-in: adult-50th; did you mean 'adult-50th'?")
    );

    // A joint as a parent, and in an arm, of an inline skeleton.
    let sk = adult(&s).await;
    let elbow = index_of(&sk["joints"], "r_elbow");
    let mut bad = sk.clone();
    bad["joints"][elbow]["parent"] = json!("r_shouldr");
    let reason = invalid_at(&s, &with_skeleton(bad), &format!("skeleton.joints[{elbow}].parent")).await;
    assert_eq!(reason, "unknown joint 'r_shouldr'; did you mean 'r_shoulder'?");
    let right = index_of(&sk["arms"], "right");
    let mut bad = sk.clone();
    bad["arms"][right]["elbow"] = json!("r_elbw");
    let reason = invalid_at(&s, &with_skeleton(bad), &format!("skeleton.arms[{right}].elbow")).await;
    assert_eq!(reason, "unknown joint 'r_elbw'; did you mean 'r_elbow'?");

    // An arm of a mobility request.
    let p = expect_problem(s.post_json("/v1/mobility", &json!({ "arm": "rigth", "point": "hand" })).await, 422).await;
    assert_eq!(p["errors"][0]["path"], json!("arm"));
    assert_eq!(
        p["errors"][0]["reason"],
        json!("unknown arm 'rigth'; this skeleton has: right, left; did you mean 'right'?")
    );
    s.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_wrong_dof_count_names_the_joint() {
    let s = TestServer::start(&[]).await;
    let mut body = scene(0);
    body["keyframes"][1]["pose"]["r_elbow"] = json!([30]);
    let reason = invalid_at(&s, &body, "keyframes[1].pose.r_elbow").await;
    assert_eq!(reason, "joint 'r_elbow' has 2 DOFs (flexion, pronation), so it needs 2 angles; got 1");
    let req = json!({ "pose": { "r_shoulder": [40, 20] }, "arm": "right", "point": "hand" });
    let p = expect_problem(s.post_json("/v1/mobility", &req).await, 422).await;
    assert_eq!(p["errors"][0]["path"], json!("pose.r_shoulder"));
    assert!(p["errors"][0]["reason"].as_str().unwrap().ends_with("so it needs 3 angles; got 2"), "{p}");
    s.shutdown().await;
}

// ---------------------------------------------------------------------------
// gRPC
// ---------------------------------------------------------------------------

async fn grpc(s: &TestServer) -> PlannerClient<Channel> {
    let channel = Channel::from_shared(format!("http://{}", s.addr)).unwrap().connect().await.expect("gRPC connects");
    PlannerClient::new(channel)
}

fn angles(a: &[f64]) -> proto::Angles {
    proto::Angles { degrees: a.to_vec() }
}

fn vec3(x: f64, y: f64, z: f64) -> Option<proto::Vec3> {
    Some(proto::Vec3 { x, y, z })
}

/// `scene(0)` in protobuf.
fn grpc_scene() -> proto::PlanRequest {
    let pose = |sh: [f64; 3], el: [f64; 2]| {
        BTreeMap::from([("r_shoulder".to_string(), angles(&sh)), ("r_elbow".to_string(), angles(&el))])
    };
    proto::PlanRequest {
        skeleton: None,
        keyframes: vec![
            proto::Keyframe { time: 0.0, pose: pose([0.0, 10.0, 0.0], [20.0, 0.0]), root: None },
            proto::Keyframe { time: 1.0, pose: pose([70.0, 10.0, 0.0], [30.0, 0.0]), root: None },
        ],
        obstacles: vec![proto::Obstacle {
            id: "Ball".into(),
            shape: Some(proto::Shape { shape: Some(proto::shape::Shape::Sphere(proto::Sphere { radius: 0.05 })) }),
            position: vec3(-0.30, 1.05, 0.45),
            rotation: None,
        }],
        options: Some(proto::Options { max_keyframes_inserted: Some(2), ..Default::default() }),
        convention: 0,
    }
}

/// INVALID_ARGUMENT whose single field violation is at `path`; returns its description.
fn violation_at(err: &Status, path: &str) -> String {
    assert_eq!(err.code(), Code::InvalidArgument, "{err:?}");
    assert_no_rust_type(err.message());
    let details = err.get_error_details();
    let bad = details.bad_request().expect("a google.rpc.BadRequest");
    let fields: Vec<&str> = bad.field_violations.iter().map(|v| v.field.as_str()).collect();
    assert_eq!(fields, [path], "{err:?}");
    let description = bad.field_violations[0].description.clone();
    assert_no_rust_type(&description);
    assert_eq!(err.message(), format!("{path}: {description}"));
    description
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn grpc_mistakes_are_invalid_argument_with_the_json_paths() {
    let s = TestServer::start(&[]).await;
    let mut client = grpc(&s).await;
    // The HTTP reason of a JSON body's single error at `path`.
    let http = |body: Value, path: &'static str| {
        let s = &s;
        async move { invalid_at(s, &body, path).await }
    };

    // An unknown joint in a pose: the same path and the same words.
    let mut req = grpc_scene();
    let a = req.keyframes[0].pose.remove("r_shoulder").unwrap();
    req.keyframes[0].pose.insert("r_sholder".into(), a);
    let err = client.plan(req).await.unwrap_err();
    let grpc_reason = violation_at(&err, "keyframes[0].pose.r_sholder");
    let mut body = scene(0);
    let a = body["keyframes"][0]["pose"].as_object_mut().unwrap().remove("r_shoulder").unwrap();
    body["keyframes"][0]["pose"]["r_sholder"] = a;
    assert_eq!(grpc_reason, http(body, "keyframes[0].pose.r_sholder").await);
    assert!(grpc_reason.ends_with("did you mean 'r_shoulder'?"), "{grpc_reason}");

    // A wrong DOF count.
    let mut req = grpc_scene();
    req.keyframes[1].pose.insert("r_elbow".into(), angles(&[30.0]));
    let err = client.plan(req).await.unwrap_err();
    let grpc_reason = violation_at(&err, "keyframes[1].pose.r_elbow");
    let mut body = scene(0);
    body["keyframes"][1]["pose"]["r_elbow"] = json!([30]);
    assert_eq!(grpc_reason, http(body, "keyframes[1].pose.r_elbow").await);

    // An unknown skeleton name.
    let mut req = grpc_scene();
    req.skeleton = Some(proto::SkeletonRef { skeleton: Some(proto::skeleton_ref::Skeleton::Name("adult-50".into())) });
    let err = client.plan(req).await.unwrap_err();
    let grpc_reason = violation_at(&err, "skeleton");
    let mut body = scene(0);
    body["skeleton"] = json!("adult-50");
    assert_eq!(grpc_reason, http(body, "skeleton").await);
    assert!(grpc_reason.ends_with("did you mean 'adult-50th'?"), "{grpc_reason}");
    let err = client.get_skeleton(proto::GetSkeletonRequest { name: "adult50th".into() }).await.unwrap_err();
    assert_eq!(err.code(), Code::NotFound);
    assert!(err.message().ends_with("did you mean 'adult-50th'?"), "{}", err.message());

    // Inside an inline skeleton. The JSON side gets the built-in's JSON, the
    // gRPC side the same skeleton as a message.
    let adult_json = adult(&s).await;
    let adult_msg =
        client.get_skeleton(proto::GetSkeletonRequest { name: "adult-50th".into() }).await.unwrap().into_inner();
    let elbow = index_of(&adult_json["joints"], "r_elbow");
    let limb = index_of(&adult_json["limbs"], "r_forearm");
    assert_eq!(adult_msg.joints[elbow].name, "r_elbow");
    assert_eq!(adult_msg.limbs[limb].name, "r_forearm");
    let inline = |sk: proto::Skeleton| {
        let mut req = grpc_scene();
        req.skeleton = Some(proto::SkeletonRef { skeleton: Some(proto::skeleton_ref::Skeleton::Definition(sk)) });
        req
    };

    // A missing offset: an unset Vec3 over gRPC, a missing field in JSON.
    let path = format!("skeleton.joints[{elbow}].offset");
    let mut sk = adult_msg.clone();
    sk.joints[elbow].offset = None;
    let err = client.plan(inline(sk)).await.unwrap_err();
    assert_eq!(violation_at(&err, &path), "required: set this Vec3 {x, y, z}");
    let mut sk = adult_json.clone();
    sk["joints"][elbow].as_object_mut().unwrap().remove("offset");
    let p = plan_problem(&s, &with_skeleton(sk).to_string(), 422).await;
    assert_eq!(p["errors"][0]["path"], json!(path));

    // An unknown parent: the same words on both sides.
    let path = format!("skeleton.joints[{elbow}].parent");
    let mut sk = adult_msg.clone();
    sk.joints[elbow].parent = Some("r_shouldr".into());
    let err = client.plan(inline(sk)).await.unwrap_err();
    let grpc_reason = violation_at(&err, &path);
    assert_eq!(grpc_reason, "unknown joint 'r_shouldr'; did you mean 'r_shoulder'?");
    let mut sk = adult_json.clone();
    sk["joints"][elbow]["parent"] = json!("r_shouldr");
    let p = plan_problem(&s, &with_skeleton(sk).to_string(), 422).await;
    assert_eq!(
        (p["errors"][0]["path"].as_str(), p["errors"][0]["reason"].as_str()),
        (Some(path.as_str()), Some(grpc_reason.as_str()))
    );

    // A bad inertia: an unknown enum value over gRPC, an unknown model name
    // in JSON; a tensor of two rows on both.
    let path = format!("skeleton.limbs[{limb}].inertia");
    let mut sk = adult_msg.clone();
    sk.limbs[limb].inertia = Some(proto::Inertia { inertia: Some(proto::inertia::Inertia::Model(9)) });
    let err = client.plan(inline(sk)).await.unwrap_err();
    violation_at(&err, &path);
    let mut sk = adult_json.clone();
    sk["limbs"][limb]["inertia"] = json!("rodd");
    let p = plan_problem(&s, &with_skeleton(sk).to_string(), 422).await;
    assert_eq!(p["errors"][0]["path"], json!(path));
    let mut sk = adult_msg.clone();
    let row = proto::Vec3 { x: 1.0, y: 0.0, z: 0.0 };
    let tensor = proto::InertiaTensor { rows: vec![row, row] };
    sk.limbs[limb].inertia = Some(proto::Inertia { inertia: Some(proto::inertia::Inertia::Tensor(tensor)) });
    let err = client.plan(inline(sk)).await.unwrap_err();
    assert_eq!(violation_at(&err, &path), "a tensor needs exactly 3 rows, got 2");
    let mut sk = adult_json.clone();
    sk["limbs"][limb]["inertia"] = json!([[1, 0, 0], [1, 0, 0]]);
    let p = plan_problem(&s, &with_skeleton(sk).to_string(), 422).await;
    assert_eq!(p["errors"][0]["path"], json!(path));

    // A NaN mass, which JSON cannot carry, reads as NaN text does.
    let mut sk = adult_msg.clone();
    sk.limbs[limb].mass = f64::NAN;
    let err = client.plan(inline(sk)).await.unwrap_err();
    let grpc_reason = violation_at(&err, &format!("skeleton.limbs[{limb}].mass"));
    let mut sk = adult_json.clone();
    sk["limbs"][limb]["mass"] = json!(987654.5);
    let text = with_skeleton(sk).to_string().replacen("987654.5", "NaN", 1);
    let p = plan_problem(&s, &text, 422).await;
    assert_eq!(
        (p["errors"][0]["path"].as_str(), p["errors"][0]["reason"].as_str()),
        (Some(format!("skeleton.limbs[{limb}].mass").as_str()), Some(grpc_reason.as_str()))
    );

    // An obstacle without a shape: an unset oneof, a missing field.
    let mut req = grpc_scene();
    req.obstacles[0].shape = None;
    let err = client.plan(req).await.unwrap_err();
    violation_at(&err, "obstacles[0].shape");
    let mut body = scene(0);
    body["obstacles"][0].as_object_mut().unwrap().remove("shape");
    assert_eq!(http(body, "obstacles[0].shape").await, "missing field `shape`");

    // An unknown arm of a mobility request.
    let req =
        proto::MobilityRequest { arm: "rigth".into(), point: proto::TaskPoint::Hand as i32, ..Default::default() };
    let err = client.mobility(req).await.unwrap_err();
    assert_eq!(violation_at(&err, "arm"), "unknown arm 'rigth'; this skeleton has: right, left; did you mean 'right'?");
    s.shutdown().await;
}
