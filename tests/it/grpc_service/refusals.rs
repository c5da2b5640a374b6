//! What gRPC refuses and how (see the parent module): invalid input, the
//! batch envelope, the answer bounds, overload.

use super::*;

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
pub(super) fn result_kind(r: &proto::BatchResult) -> &str {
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

/// `PlanStream` answers are held to a `Plan`'s bounds, scene by scene (before,
/// they had none): one over `--max-answer-bytes` is the `answer-too-large`
/// error result, one over `--max-answer-frames` the 422 at `options.frames`
/// before any planning, and the others are plans. Two workers give a
/// window of four scenes and a channel of four answers: with the one tonic
/// took, nine answers held at most, and the memory budget is that much; a
/// stream of 24 that fit is answered in full, so each answer's bytes are
/// given back once it is sent.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn stream_answers_are_held_to_a_plans_bounds() {
    let mut big = scene(1);
    big["options"]["include_frames"] = true.into();
    big["options"]["frames"] = 1000.into();
    let plan = viapoint::api::Engine::default().plan_bytes(big.to_string().as_bytes()).unwrap();
    let one = prost::Message::encoded_len(&viapoint::service::grpc::convert::plan(&plan));
    // An answer of 1 000 frames fits, one of 1 400 does not.
    let cap = one * 5 / 4;
    assert!(cap >= 64 * 1024, "the cap's least value is 64 KiB; an answer is only {one} bytes");
    let s = TestServer::start(&[
        "--workers",
        "2",
        "--max-answer-bytes",
        &cap.to_string(),
        "--max-inflight-bytes",
        &(9 * one + 64 * 1024).to_string(),
        "--max-answer-frames",
        "1500",
    ])
    .await;
    let mut grpc = client(&s).await;
    let mut bigger = big.clone();
    bigger["options"]["frames"] = 1400.into();
    let mut framed = big.clone();
    framed["options"]["frames"] = 1600.into();
    let mut scenes = vec![("over-cap", plan_request(&bigger)), ("over-frames", plan_request(&framed))];
    scenes.extend((0..24).map(|k| (["fits-a", "fits-b", "fits-c"][k % 3], plan_request(&big))));
    let outbound = tokio_stream::iter(
        scenes.into_iter().map(|(id, request)| proto::PlanStreamRequest { id: id.into(), request: Some(request) }),
    );
    let mut inbound = grpc.plan_stream(outbound).await.unwrap().into_inner();
    let mut kinds = BTreeMap::<String, Vec<String>>::new();
    while let Some(a) = inbound.message().await.expect("the stream ends with OK") {
        let kind = match a.result.unwrap() {
            proto::plan_stream_response::Result::Plan(_) => "plan".to_string(),
            proto::plan_stream_response::Result::Error(p) => {
                format!(
                    "{} {} {}",
                    p.status,
                    p.r#type.rsplit('/').next().unwrap(),
                    p.errors.first().map_or("", |e| &e.path)
                )
            }
        };
        kinds.entry(a.id).or_default().push(kind);
    }
    assert_eq!(kinds["over-cap"], ["422 answer-too-large "]);
    assert_eq!(kinds["over-frames"], ["422 invalid-request options.frames"]);
    for fits in ["fits-a", "fits-b", "fits-c"] {
        assert_eq!(kinds[fits], vec!["plan"; 8], "{kinds:?}");
    }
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
    // No waiting room: refused at once.
    let s = TestServer::start(&["--test-hooks", "--workers", "1", "--queue", "0", "--waiting-room", "0"]).await;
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
async fn an_export_over_the_answer_cap_is_refused_as_over_http() {
    // The Cy glTF file is larger than its plan: with the cap between the
    // two, `Plan` answers and `Export` is refused with the HTTP export's
    // problem, over gRPC as INVALID_ARGUMENT.
    let req = example_value("cy_right");
    let raw = serde_json::to_vec(&req).unwrap();
    let engine = viapoint::api::Engine::default();
    let (glb, _) = engine.export_bytes(&raw, viapoint::api::export::ExportFormat::Gltf, None, "rate_hz").unwrap();
    let cap = glb.len() - 1;
    let s = TestServer::start(&["--max-answer-bytes", &cap.to_string()]).await;
    let mut grpc = client(&s).await;
    grpc.plan(plan_request(&req)).await.expect("the plan fits");
    let msg = proto::ExportRequest {
        request: Some(plan_request(&req)),
        format: proto::ExportFormat::Gltf as i32,
        rate_hz: None,
    };
    let err = grpc.export(msg).await.unwrap_err();
    assert_eq!(err.code(), Code::InvalidArgument, "{err:?}");
    assert!(err.message().contains(&format!("over the limit of {cap} bytes")), "{err:?}");
    // HTTP's export refuses the same file.
    let res = s.json_request("/v1/plan", &req).header("accept", "model/gltf-binary").send().await.unwrap();
    assert_eq!(expect_problem(res, 422).await["type"], "https://viapoint.dev/problems/answer-too-large");
}
