//! The contract enforced exactly, over a real socket: `null` only where the
//! schema says nullable, a duplicate key in any object a 422 at its path,
//! an `x-request-id` outside its schema a 400, and the protocol-level
//! errors hyper answers by itself sent as problems.

use crate::support::{expect_problem, raw_exchange, scene, TestServer};
use serde_json::{json, Value};

/// POSTs raw JSON text.
async fn post(s: &TestServer, path: &str, body: &str) -> reqwest::Response {
    s.post_raw(path, "application/json", body.to_string()).await
}

/// `(path, reason)` of each entry of a 422.
async fn invalid(res: reqwest::Response) -> Vec<(String, String)> {
    let p = expect_problem(res, 422).await;
    p["errors"]
        .as_array()
        .unwrap()
        .iter()
        .map(|e| (e["path"].as_str().unwrap().to_string(), e["reason"].as_str().unwrap().to_string()))
        .collect()
}

const NO_NULL: &str = "null is not allowed here: leave the field out to take its default";

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn null_is_refused_where_the_schema_has_none() {
    let s = TestServer::start(&[]).await;
    let base = scene(0);
    let with = |path: &[&str], v: Value| {
        let mut b = base.clone();
        let mut at = &mut b;
        for (i, k) in path.iter().enumerate() {
            if i + 1 == path.len() {
                at[*k] = v.clone();
            } else if let Ok(n) = k.parse::<usize>() {
                at = &mut at[n];
            } else {
                at = &mut at[*k];
            }
        }
        b.to_string()
    };
    for (path, field) in [
        (&["skeleton"][..], "skeleton"),
        (&["options"], "options"),
        (&["obstacles"], "obstacles"),
        (&["options", "include_candidates"], "options.include_candidates"),
        (&["options", "divergence_limit_deg"], "options.divergence_limit_deg"),
        (&["obstacles", "0", "rotation"], "obstacles[0].rotation"),
    ] {
        let got = invalid(post(&s, "/v1/plan", &with(path, Value::Null)).await).await;
        assert_eq!(got, [(field.to_string(), NO_NULL.to_string())], "{field}");
    }
    // In an array element, in a batch item, in a mobility request.
    let got =
        invalid(post(&s, "/v1/plan", &with(&["keyframes", "0", "pose", "r_elbow"], json!([20, null]))).await).await;
    assert_eq!(got, [("keyframes[0].pose.r_elbow[1]".to_string(), "null is not allowed here".to_string())]);
    let batch = json!({ "requests": [base, { "keyframes": null }] }).to_string();
    assert_eq!(invalid(post(&s, "/v1/plan/batch", &batch).await).await[0].0, "requests[1].keyframes");
    let mobility = r#"{"arm":"right","point":"hand","skeleton":null}"#;
    assert_eq!(invalid(post(&s, "/v1/mobility", mobility).await).await[0].0, "skeleton");
    // The one nullable field: a joint's parent, in an inline skeleton.
    let mut sk: Value = s.get("/v1/skeletons/adult-50th").await.json().await.unwrap();
    assert!(sk["joints"][0]["parent"].is_null(), "the root joint has a null parent");
    let mut b = base.clone();
    b["skeleton"] = sk.take();
    let res = post(&s, "/v1/plan", &b.to_string()).await;
    assert_eq!(res.status(), 200, "{}", res.text().await.unwrap());
    s.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_duplicate_key_in_any_object_is_named() {
    let s = TestServer::start(&[]).await;
    let pose = r#"{"keyframes":[{"time":0,"pose":{"r_elbow":[20,0],"r_elbow":[30,0]}},{"time":1,"pose":{}}]}"#;
    assert_eq!(
        invalid(post(&s, "/v1/plan", pose).await).await,
        [(
            "keyframes[0].pose.r_elbow".to_string(),
            "duplicate key `r_elbow`: each key may appear only once in an object".to_string()
        )]
    );
    let top = r#"{"keyframes":[],"keyframes":[]}"#;
    assert_eq!(invalid(post(&s, "/v1/plan", top).await).await[0].0, "keyframes");
    let batch = format!(r#"{{"requests":[{},{{"keyframes":[],"options":{{"frames":3,"frames":3}}}}]}}"#, scene(1));
    assert_eq!(invalid(post(&s, "/v1/plan/batch", &batch).await).await[0].0, "requests[1].options.frames");
    let mobility = r#"{"arm":"right","point":"hand","pose":{"r_elbow":[1,0],"r_elbow":[1,0]}}"#;
    assert_eq!(invalid(post(&s, "/v1/mobility", mobility).await).await[0].0, "pose.r_elbow");
    s.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_overlong_request_id_is_refused_on_v1() {
    let s = TestServer::start(&[]).await;
    let long = "x".repeat(129);
    let res = s.json_request("/v1/plan", &scene(0)).header("x-request-id", &long).send().await.unwrap();
    let echoed = res.headers()["x-request-id"].to_str().unwrap().to_string();
    assert_eq!(echoed.len(), 36, "answered with a generated id: {echoed}");
    let p = expect_problem(res, 400).await;
    assert_eq!(p["type"], "https://viapoint.dev/problems/bad-request-id");
    assert_eq!(p["detail"], "x-request-id must be 1 to 128 visible ASCII characters; got 129 bytes");
    let res = s.client.get(s.url("/v1/skeletons")).header("x-request-id", &long).send().await.unwrap();
    expect_problem(res, 400).await;
    // 128 characters are within the schema and echoed.
    let ok = "y".repeat(128);
    let res = s.json_request("/v1/plan", &scene(0)).header("x-request-id", &ok).send().await.unwrap();
    assert_eq!((res.status().as_u16(), res.headers()["x-request-id"].to_str().unwrap()), (200, ok.as_str()));
    // The operations routes do not declare it: replaced, not refused.
    let res = s.client.get(s.url("/healthz")).header("x-request-id", &long).send().await.unwrap();
    assert_eq!(res.status(), 200);
    assert_eq!(res.headers()["x-request-id"].len(), 36);
    s.shutdown().await;
}

/// The status line, the content type and the problem of a raw answer.
fn raw_problem(text: &str) -> (String, String, Value) {
    let (head, body) = text.split_once("\r\n\r\n").unwrap_or_else(|| panic!("no head in {text:?}"));
    let status = head.lines().next().unwrap().to_string();
    let ct = head
        .lines()
        .find_map(|l| l.strip_prefix("content-type: "))
        .unwrap_or_else(|| panic!("no content type in {head}"))
        .to_string();
    let len: usize =
        head.lines().find_map(|l| l.strip_prefix("content-length: ")).expect("a content length").parse().unwrap();
    assert_eq!(len, body.len(), "{text}");
    (status, ct, serde_json::from_str(body).unwrap_or_else(|e| panic!("{e}: {body}")))
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn protocol_errors_are_problems() {
    let s = TestServer::start(&[]).await;
    let many: String = (0..500).map(|i| format!("x-h{i}: v\r\n")).collect();
    let cases = [
        (b"GARBAGE\r\n\r\n".to_vec(), "HTTP/1.1 400 Bad Request", "bad-http-request"),
        (
            b"POST /v1/plan HTTP/1.1\r\nhost: t\r\ncontent-type: application/json\r\ncontent-length: 2\r\ncontent-length: 3\r\n\r\n{}"
                .to_vec(),
            "HTTP/1.1 400 Bad Request",
            "bad-http-request",
        ),
        (b"GET /healthz HTTP/1.1\r\nhost: t\r\nbad header\r\n\r\n".to_vec(), "HTTP/1.1 400 Bad Request", "bad-http-request"),
        (
            format!("GET /healthz HTTP/1.1\r\nhost: t\r\n{many}\r\n").into_bytes(),
            "HTTP/1.1 431 Request Header Fields Too Large",
            "headers-too-large",
        ),
    ];
    for (request, status, slug) in cases {
        let text = raw_exchange(s.addr, &request).await;
        let (line, ct, p) = raw_problem(&text);
        assert_eq!((line.as_str(), ct.as_str()), (status, "application/problem+json"), "{text}");
        assert_eq!(p["type"], format!("https://viapoint.dev/problems/{slug}"), "{p}");
        assert_eq!(p["status"].as_u64().unwrap().to_string(), status[9..12], "{p}");
    }
    // The service's own answers are untouched, on a kept-alive connection too.
    let text = raw_exchange(
        s.addr,
        b"GET /healthz HTTP/1.1\r\nhost: t\r\n\r\nGET /nowhere HTTP/1.1\r\nhost: t\r\nconnection: close\r\n\r\n",
    )
    .await;
    assert!(text.starts_with("HTTP/1.1 200 OK"), "{text}");
    assert!(text.contains("HTTP/1.1 404 Not Found") && text.contains("not-found"), "{text}");
    s.shutdown().await;
}
