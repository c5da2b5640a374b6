//! Every call answers over gRPC what its JSON twin answers (see the parent
//! module): plans, exports, gRPC-Web, mobility, skeletons, streams.

use super::*;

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
    // with an extra frame, world positions: every new field both ways. No deadline, so that
    // a slow machine cannot make the two answers differ.
    let s = TestServer::start(&["--deadline-ms", "600000"]).await;
    let mut grpc = client(&s).await;
    let mut req = engine_scene();
    req["options"]["output_rate_hz"] = json!(4);
    req["options"]["include_positions"] = json!(true);
    let http: Value = s.post_json("/v1/plan", &req).await.json().await.unwrap();
    assert!(http["frames"][0]["positions"]["joints"]["pelvis"].is_array(), "{}", http["frames"][0]);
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
pub(super) fn grpc_web_body(msg: &impl prost::Message) -> Vec<u8> {
    let bytes = msg.encode_to_vec();
    let mut body = vec![0u8];
    body.extend_from_slice(&(bytes.len() as u32).to_be_bytes());
    body.extend_from_slice(&bytes);
    body
}

/// A gRPC-Web answer body split into its messages and its trailers (the
/// frame flagged 0x80, `name: value` lines).
pub(super) fn grpc_web_frames(mut body: &[u8]) -> (Vec<Vec<u8>>, BTreeMap<String, String>) {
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
    // The default convention, and Unreal's (every world-space number converted).
    for (convention, proto_convention) in
        [(None, proto::Convention::Unspecified), (Some("unreal"), proto::Convention::Unreal)]
    {
        let mut req = mobility_request();
        if let Some(c) = convention {
            req["convention"] = json!(c);
        }
        let http: Value = s.post_json("/v1/mobility", &req).await.json().await.unwrap();
        let m = grpc
            .mobility(proto::MobilityRequest {
                skeleton: None,
                pose: pose_in(&req["pose"]),
                arm: "right".into(),
                point: proto::TaskPoint::Hand as i32,
                convention: proto_convention as i32,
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
        assert_eq!(p3(&pos.shoulder).unwrap(), http["positions"]["shoulder"]);
    }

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
