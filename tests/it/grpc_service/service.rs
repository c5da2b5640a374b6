//! The service around the calls (see the parent module): auth, health and
//! reflection, deadlines, panics, shutdown, bytes that are not protobuf.

use super::*;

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

pub(super) async fn reflected_services(s: &TestServer) -> Vec<String> {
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

/// At shutdown's answer-by moment a `PlanBatch` answers as the HTTP batch
/// does: the items done are in the message, each one still computing is
/// the error result 503 `shutting-down`, and the call ends within the
/// grace (before, it waited for every item, past the grace, until the
/// connection was closed). As in the HTTP batch's test, the held item must
/// be computing with its own deadline before the signal, which the hold's
/// log line tells: hence the binary, in a process of its own.
#[test]
fn at_shutdown_a_batch_item_still_computing_is_a_503_result_and_the_call_ends_in_time() {
    let grace = Duration::from_secs(2);
    let (mut child, addr, logs) = crate::support::spawn_binary(&[
        ("VIAPOINT_TEST_HOOKS", "true"),
        ("VIAPOINT_WORKERS", "2"),
        ("VIAPOINT_DEADLINE_MS", "120000"),
        ("VIAPOINT_SHUTDOWN_DRAIN_MS", "0"),
        ("VIAPOINT_SHUTDOWN_GRACE_MS", &grace.as_millis().to_string()),
    ]);
    let runtime = tokio::runtime::Runtime::new().unwrap();
    let (results, took) = runtime.block_on(async {
        let channel = Channel::from_shared(format!("http://{addr}")).unwrap().connect().await.unwrap();
        let mut grpc = PlannerClient::new(channel);
        let mut req =
            Request::new(proto::BatchRequest { requests: vec![plan_request(&scene(1)), plan_request(&scene(2))] });
        req.metadata_mut().insert(DELAY_HEADER, "1:30000".parse().unwrap());
        let call = tokio::spawn(async move { grpc.plan_batch(req).await });
        // Item 1 held on its worker with its deadline set, item 0 planned;
        // then shutdown begins.
        let held = logs.until("held by the test hook");
        assert_eq!(held["fields"]["hold_ms"], 30000, "{held}");
        let service = crate::support::ServiceClient::at(addr);
        let started = Instant::now();
        while !service.get("/metrics").await.text().await.unwrap().contains("viapoint_plans_total{") {
            assert!(started.elapsed() < Duration::from_secs(30), "item 0 was never planned");
            tokio::time::sleep(Duration::from_millis(5)).await;
        }
        crate::support::sigterm(&child);
        let signalled = Instant::now();
        let answer = tokio::time::timeout(grace + Duration::from_secs(1), call)
            .await
            .expect("the call ends within the grace period")
            .unwrap()
            .expect("the batch is answered, not failed");
        (answer.into_inner().results, signalled.elapsed())
    });
    assert!(took < grace, "the call ended {took:?} after the signal, past the grace of {grace:?}");
    assert_eq!(results.len(), 2, "{results:?}");
    assert!(matches!(results[0].result, Some(proto::batch_result::Result::Plan(_))), "{results:?}");
    let Some(proto::batch_result::Result::Error(p)) = &results[1].result else { panic!("{results:?}") };
    assert_eq!((p.status, p.r#type.as_str()), (503, "https://viapoint.dev/problems/shutting-down"), "{p:?}");
    assert_eq!(child.wait().unwrap().code(), Some(0), "graceful shutdown exits 0");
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

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn messages_compress_either_way_and_a_compressed_bomb_is_refused() {
    use tonic::codec::CompressionEncoding;
    let s = TestServer::start(&["--max-body-bytes", "65536"]).await;
    let zero = |mut a: proto::Plan| {
        if let Some(stats) = a.stats.as_mut() {
            stats.elapsed_ms = 0.0;
        }
        a
    };
    let plain = zero(client(&s).await.plan(plan_request(&scene(0))).await.unwrap().into_inner());
    for (coding, name) in [(CompressionEncoding::Gzip, "gzip"), (CompressionEncoding::Zstd, "zstd")] {
        let mut grpc = client(&s).await.send_compressed(coding).accept_compressed(coding);
        let res = grpc.plan(plan_request(&scene(0))).await.expect("a compressed call is planned");
        assert_eq!(res.metadata().get("grpc-encoding").and_then(|v| v.to_str().ok()), Some(name), "answered in {name}");
        assert_eq!(zero(res.into_inner()), plain, "{name}: the same answer");
        // 4 MiB of one character inflates past the 64 KiB cap: refused
        // while inflating, before it is held.
        let mut bomb = plan_request(&scene(0));
        bomb.skeleton =
            Some(proto::SkeletonRef { skeleton: Some(proto::skeleton_ref::Skeleton::Name("0".repeat(4 << 20))) });
        let err = grpc.plan(bomb).await.expect_err("a bomb is refused");
        assert_eq!(err.code(), Code::ResourceExhausted, "{name}: {err:?}");
    }
    s.shutdown().await;
}
