//! Every endpoint over real HTTP, and every error status from a real bad
//! request: the problem+json shape, the JSON paths of contract
//! violations, request ids, auth on and off, CORS, metrics.

use crate::support::{cylinder_scene, expect_problem, mobility_request, raw_exchange, scene, TestServer};
use serde_json::{json, Value};

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn plan_batch_mobility_and_skeletons_answer() {
    let s = TestServer::start(&[]).await;

    let res = s.post_json("/v1/plan", &cylinder_scene()).await;
    assert_eq!(res.status(), 200);
    assert_eq!(res.headers()["content-type"], "application/json");
    let plan: Value = res.json().await.unwrap();
    assert!(matches!(plan["status"].as_str(), Some("collision_free" | "unresolved")), "{plan}");
    assert_eq!(plan["keyframes"][0]["inserted"], json!(false));
    assert!(plan["stats"]["elapsed_ms"].as_f64().unwrap() >= 0.0);

    // A batch answers in order, one bad scene failing only itself.
    let bad = json!({ "keyframes": [{ "time": 0, "pose": { "r_knuckle": [1] } }, { "time": 1, "pose": {} }] });
    let batch = json!({ "requests": [scene(1), bad, scene(2)] });
    let res = s.post_json("/v1/plan/batch", &batch).await;
    assert_eq!(res.status(), 200);
    let out: Value = res.json().await.unwrap();
    let results = out["results"].as_array().unwrap();
    assert_eq!(results.len(), 3);
    assert!(results[0]["plan"].is_object() && results[2]["plan"].is_object(), "{out}");
    assert_eq!(results[1]["error"]["status"], json!(422));
    assert_eq!(results[1]["error"]["errors"][0]["path"], json!("keyframes[0].pose.r_knuckle"));

    let res = s.post_json("/v1/mobility", &mobility_request()).await;
    assert_eq!(res.status(), 200);
    let m: Value = res.json().await.unwrap();
    assert_eq!(m["dofs"].as_array().unwrap().len(), 4, "{m}");
    assert_eq!(m["mobility"].as_array().unwrap().len(), 3);
    let ev: Vec<f64> = m["eigenvalues"].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect();
    assert!(ev[0] <= ev[1] && ev[1] <= ev[2], "ascending: {ev:?}");

    let list: Value = s.get("/v1/skeletons").await.json().await.unwrap();
    let names: Vec<&str> = list["skeletons"].as_array().unwrap().iter().map(|k| k["name"].as_str().unwrap()).collect();
    assert!(names.contains(&"adult-50th"), "{names:?}");
    let res = s.get("/v1/skeletons/adult-50th").await;
    assert_eq!(res.status(), 200);
    let sk: Value = res.json().await.unwrap();
    assert_eq!(sk["name"], json!("adult-50th"));
    assert_eq!(sk["joints"].as_array().unwrap().len(), 15);
    assert_eq!(sk["limbs"].as_array().unwrap().len(), 19);
    // The answer is in the request format: it plans when sent back.
    let mut custom = cylinder_scene();
    custom["skeleton"] = sk;
    assert_eq!(s.post_json("/v1/plan", &custom).await.status(), 200);
    let p = expect_problem(s.get("/v1/skeletons/giant").await, 404).await;
    assert!(p["detail"].as_str().unwrap().contains("adult-50th"), "{p}");
    s.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn operations_endpoints_answer() {
    let s = TestServer::start(&["--workers", "3", "--queue", "5"]).await;
    let health: Value = s.get("/healthz").await.json().await.unwrap();
    assert_eq!(health, json!({ "status": "ok" }));
    let ready: Value = s.get("/readyz").await.json().await.unwrap();
    assert_eq!(ready, json!({ "status": "ready", "workers": 3, "busy": 0, "queue": 5 }));

    let res = s.get("/openapi.yaml").await;
    assert_eq!(res.status(), 200);
    assert_eq!(res.headers()["content-type"], "application/yaml");
    let served = res.text().await.unwrap();
    let file = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/openapi.yaml")).unwrap();
    assert_eq!(served, file, "served from the repository's file");

    // Traffic of each kind, then the metrics that describe it.
    assert_eq!(s.post_json("/v1/plan", &scene(3)).await.status(), 200);
    expect_problem(s.post_raw("/v1/plan", "application/json", "{").await, 400).await;
    expect_problem(s.get("/v1/skeletons/nobody").await, 404).await;
    let res = s.get("/metrics").await;
    assert_eq!(res.status(), 200);
    assert!(res.headers()["content-type"].to_str().unwrap().starts_with("application/openmetrics-text"));
    let text = res.text().await.unwrap();
    for needle in [
        r#"viapoint_http_requests_total{method="POST",route="/v1/plan",status="200"} 1"#,
        r#"viapoint_http_requests_total{method="POST",route="/v1/plan",status="400"} 1"#,
        r#"viapoint_http_requests_total{method="GET",route="/v1/skeletons/{name}",status="404"} 1"#,
        r#"viapoint_http_request_duration_seconds_count{route="/v1/plan"} 2"#,
        r#"viapoint_plans_total{outcome="invalid"} 1"#,
        "viapoint_pool_workers 3",
        "viapoint_pool_queue_capacity 5",
        "viapoint_pool_queue_depth 0",
        "viapoint_pool_busy_workers 0",
        "viapoint_pool_rejected_total 0",
        "viapoint_plan_candidates_evaluated_total",
        "# EOF",
    ] {
        assert!(text.contains(needle), "metrics lack {needle}:\n{text}");
    }
    assert!(
        text.contains(r#"viapoint_plans_total{outcome="collision_free"} 1"#)
            || text.contains(r#"viapoint_plans_total{outcome="unresolved"} 1"#),
        "{text}"
    );
    s.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn every_error_status_is_a_problem() {
    let s = TestServer::start(&["--max-body-bytes", "4096"]).await;
    let kf = |k0: Value, k1: Value| json!({ "keyframes": [k0, k1] });

    // 400: not JSON.
    let p = expect_problem(s.post_raw("/v1/plan", "application/json", r#"{"keyframes": ["#).await, 400).await;
    assert!(p["detail"].as_str().unwrap().contains("not valid JSON"), "{p}");

    // 422: valid JSON that breaks the contract, each with its field's path.
    let nan = r#"{"keyframes":[{"time":0,"pose":{"r_elbow":[NaN,0]}},{"time":1,"pose":{}}]}"#;
    let p = expect_problem(s.post_raw("/v1/plan", "application/json", nan).await, 422).await;
    assert!(p["errors"][0]["path"].as_str().unwrap().starts_with("keyframes[0]"), "{p}");
    assert!(p["errors"][0]["reason"].as_str().unwrap().contains("finite"), "{p}");
    let cases = [
        (
            kf(json!({ "time": 0, "pose": { "r_knuckle": [1] } }), json!({ "time": 1, "pose": {} })),
            "keyframes[0].pose.r_knuckle",
            "unknown joint",
        ),
        (
            kf(json!({ "time": 0, "pose": { "r_elbow": [10] } }), json!({ "time": 1, "pose": {} })),
            "keyframes[0].pose.r_elbow",
            "needs 2 angles",
        ),
        (
            kf(json!({ "time": 1, "pose": {} }), json!({ "time": 0.5, "pose": {} })),
            "keyframes[1].time",
            "strictly increase",
        ),
        (
            json!({ "keyframes": [{ "time": 0, "pose": {} }, { "time": 1, "pose": {} }], "optionz": {} }),
            "optionz",
            "unknown field",
        ),
    ];
    for (body, path, reason) in cases {
        let p = expect_problem(s.post_json("/v1/plan", &body).await, 422).await;
        assert_eq!(p["errors"][0]["path"], json!(path), "{p}");
        assert!(p["errors"][0]["reason"].as_str().unwrap().contains(reason), "{p}");
    }

    // 422: a custom skeleton whose parents form a cycle.
    let mut sk: Value = s.get("/v1/skeletons/adult-50th").await.json().await.unwrap();
    let joints = sk["joints"].as_array_mut().unwrap();
    let thorax = joints.iter().position(|j| j["name"] == "thorax").unwrap();
    joints[thorax]["parent"] = json!("neck");
    let body = json!({ "skeleton": sk, "keyframes": [{ "time": 0, "pose": {} }, { "time": 1, "pose": {} }] });
    // The skeleton alone is over 4 KiB: this server's body limit is for the 413 below.
    let big = TestServer::start(&[]).await;
    let p = expect_problem(big.post_json("/v1/plan", &body).await, 422).await;
    assert_eq!(p["errors"][0]["path"], json!(format!("skeleton.joints[{thorax}].parent")), "{p}");
    assert!(p["errors"][0]["reason"].as_str().unwrap().contains("cycle"), "{p}");
    big.shutdown().await;

    // 413: over --max-body-bytes, with or without a declared length.
    let p = expect_problem(s.post_json("/v1/plan", &body).await, 413).await;
    assert!(p["detail"].as_str().unwrap().contains("4096"), "{p}");
    let mut chunked = b"POST /v1/plan HTTP/1.1\r\nhost: test\r\ncontent-type: application/json\r\ntransfer-encoding: chunked\r\nconnection: close\r\n\r\n".to_vec();
    for _ in 0..8 {
        chunked.extend_from_slice(b"400\r\n");
        chunked.extend_from_slice(&[b' '; 1024]);
        chunked.extend_from_slice(b"\r\n");
    }
    chunked.extend_from_slice(b"0\r\n\r\n");
    let answer = raw_exchange(s.addr, &chunked).await;
    assert!(answer.starts_with("HTTP/1.1 413"), "{answer}");
    assert!(answer.contains("application/problem+json"), "{answer}");

    // 415: not declared as JSON.
    let p = expect_problem(s.post_raw("/v1/plan", "text/plain", "{}").await, 415).await;
    assert!(p["detail"].as_str().unwrap().contains("text/plain"), "{p}");
    let res = s.client.post(s.url("/v1/mobility")).body("{}").send().await.unwrap();
    expect_problem(res, 415).await;

    // 404 and 405.
    expect_problem(s.get("/v2/plan").await, 404).await;
    let res = s.client.delete(s.url("/v1/plan")).send().await.unwrap();
    assert_eq!(res.headers()["allow"], "POST");
    expect_problem(res, 405).await;
    let res = s.client.post(s.url("/healthz")).send().await.unwrap();
    expect_problem(res, 405).await;

    // 422 from the batch envelope itself.
    let p = expect_problem(s.post_json("/v1/plan/batch", &json!({ "requests": [] })).await, 422).await;
    assert_eq!(p["errors"][0]["path"], json!("requests"));
    // 422 from mobility.
    let p = expect_problem(s.post_json("/v1/mobility", &json!({ "arm": "tail", "point": "hand" })).await, 422).await;
    assert_eq!(p["errors"][0]["path"], json!("arm"));
    s.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn request_ids_are_honoured_or_generated() {
    let s = TestServer::start(&[]).await;
    let res = s.client.get(s.url("/healthz")).header("x-request-id", "tick-42/npc-7").send().await.unwrap();
    assert_eq!(res.headers()["x-request-id"], "tick-42/npc-7");
    let res = s.get("/healthz").await;
    let id = res.headers()["x-request-id"].to_str().unwrap().to_string();
    assert_eq!(id.len(), 36, "a UUID: {id}");
    // Errors carry it too.
    let res = s.client.get(s.url("/nowhere")).header("x-request-id", "e-1").send().await.unwrap();
    assert_eq!(res.headers()["x-request-id"], "e-1");
    s.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn auth_guards_v1_only_when_a_token_is_set() {
    const TOKEN: &str = "0123456789abcdef-test";
    let s = TestServer::start(&["--api-token", TOKEN]).await;
    let plan = |auth: Option<&str>| {
        let mut r = s.json_request("/v1/plan", &scene(4));
        if let Some(a) = auth {
            r = r.header("authorization", a);
        }
        r.send()
    };
    let res = plan(None).await.unwrap();
    assert_eq!(res.headers()["www-authenticate"], "Bearer");
    let p = expect_problem(res, 401).await;
    assert!(p["detail"].as_str().unwrap().contains("Authorization: Bearer"), "{p}");
    expect_problem(plan(Some("Bearer 0123456789abcdef-tesT")).await.unwrap(), 401).await;
    expect_problem(plan(Some(&format!("Basic {TOKEN}"))).await.unwrap(), 401).await;
    assert_eq!(plan(Some(&format!("Bearer {TOKEN}"))).await.unwrap().status(), 200);
    let res = s.get("/v1/skeletons").await;
    expect_problem(res, 401).await;
    // Probes, scrapers and the contract stay open.
    for open in ["/healthz", "/readyz", "/metrics", "/openapi.yaml"] {
        assert_eq!(s.get(open).await.status(), 200, "{open}");
    }
    // Unknown routes are 404 whatever the token.
    expect_problem(s.get("/v1/nothing").await, 404).await;
    s.shutdown().await;

    // Off by default: no header needed.
    let s = TestServer::start(&[]).await;
    assert_eq!(s.post_json("/v1/plan", &scene(4)).await.status(), 200);
    assert_eq!(s.get("/v1/skeletons").await.status(), 200);
    s.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn cors_preflight_for_allowed_origins() {
    let s = TestServer::start(&[
        "--cors-origin",
        "https://editor.example,http://localhost:3000",
        "--api-token",
        "0123456789abcdef-test",
    ])
    .await;
    let preflight = |origin: &'static str| {
        s.client
            .request(reqwest::Method::OPTIONS, s.url("/v1/plan"))
            .header("origin", origin)
            .header("access-control-request-method", "POST")
            .header("access-control-request-headers", "content-type,authorization")
            .send()
    };
    let res = preflight("https://editor.example").await.unwrap();
    assert_eq!(res.status(), 200, "a preflight is answered before auth");
    let h = res.headers();
    assert_eq!(h["access-control-allow-origin"], "https://editor.example");
    assert!(h["access-control-allow-methods"].to_str().unwrap().contains("POST"));
    let allowed = h["access-control-allow-headers"].to_str().unwrap().to_ascii_lowercase();
    assert!(allowed.contains("content-type") && allowed.contains("authorization"), "{allowed}");
    let res = preflight("https://evil.example").await.unwrap();
    assert!(res.headers().get("access-control-allow-origin").is_none());
    // A simple request from an allowed origin exposes the request id.
    let res = s.client.get(s.url("/healthz")).header("origin", "http://localhost:3000").send().await.unwrap();
    assert_eq!(res.headers()["access-control-allow-origin"], "http://localhost:3000");
    assert!(res.headers()["access-control-expose-headers"].to_str().unwrap().contains("x-request-id"));
    s.shutdown().await;

    // Without --cors-origin, no CORS headers at all.
    let s = TestServer::start(&[]).await;
    let res = s.client.get(s.url("/healthz")).header("origin", "https://editor.example").send().await.unwrap();
    assert!(res.headers().get("access-control-allow-origin").is_none());
    s.shutdown().await;
}
