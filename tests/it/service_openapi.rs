//! openapi.yaml against the running service: every route the router
//! serves is described (and nothing else), every example validates
//! against its schema, and real responses — successes and every error —
//! validate against the schema the document gives for their status.

use crate::support::{
    all_example_names, engine_scene, example_value, expect_problem, mobility_request, raw_exchange, scene, until_busy,
    TestServer, HOLD,
};
use serde_json::{json, Value};
use viapoint::service::app::ROUTES;
use viapoint::service::handlers::OPENAPI_YAML;

/// The document, its schemas rewritten for a plain JSON Schema validator.
struct Spec {
    doc: Value,
    /// `components.schemas` as `$defs`, with `#/components/schemas/X` refs as `#/$defs/X`.
    defs: Value,
}

impl Spec {
    fn load() -> Self {
        let doc: Value = serde_norway::from_str(OPENAPI_YAML).expect("openapi.yaml is YAML");
        assert_eq!(doc["openapi"], json!("3.1.0"));
        let defs = rewrite_refs(doc["components"]["schemas"].clone());
        Self { doc, defs }
    }

    /// Follows a `$ref` into `components` (responses, examples).
    fn resolve<'a>(&'a self, v: &'a Value) -> &'a Value {
        match v.get("$ref").and_then(Value::as_str) {
            Some(r) => {
                let pointer = r.strip_prefix('#').expect("local refs only");
                self.resolve(self.doc.pointer(pointer).unwrap_or_else(|| panic!("dangling ref {r}")))
            }
            None => v,
        }
    }

    fn operation(&self, path: &str, method: &str) -> &Value {
        let op = &self.doc["paths"][path][method.to_ascii_lowercase()];
        assert!(op.is_object(), "{method} {path} is not in openapi.yaml");
        op
    }

    fn validator(&self, schema: &Value) -> jsonschema::Validator {
        let mut root = rewrite_refs(schema.clone());
        root["$defs"] = self.defs.clone();
        jsonschema::draft202012::new(&root).expect("a valid JSON Schema")
    }

    fn check(&self, schema: &Value, value: &Value, what: &str) {
        let v = self.validator(schema);
        let errors: Vec<String> =
            v.iter_errors(value).map(|e| format!("{} at {}", e, e.instance_path())).take(5).collect();
        assert!(
            errors.is_empty(),
            "{what} does not match its schema:\n{}\nvalue: {}",
            errors.join("\n"),
            truncate(&value.to_string())
        );
    }

    /// Checks a real answer: its status is documented for the operation,
    /// and its body matches the schema of that status and media type.
    fn check_response(&self, path: &str, method: &str, status: u16, content_type: &str, body: &str) {
        let op = self.operation(path, method);
        let response = self.resolve(&op["responses"][status.to_string()]);
        assert!(response.is_object(), "{method} {path} answered {status}, which openapi.yaml does not list");
        let media = content_type.split(';').next().unwrap().trim();
        let content = &response["content"][media];
        assert!(content.is_object(), "{method} {path} {status}: media type {media} is not documented");
        let value = if media.ends_with("json") {
            serde_json::from_str(body).expect("a JSON body")
        } else {
            Value::String(body.to_string())
        };
        self.check(&content["schema"], &value, &format!("{method} {path} {status}"));
    }
}

fn rewrite_refs(v: Value) -> Value {
    let text = v.to_string().replace("#/components/schemas/", "#/$defs/");
    serde_json::from_str(&text).unwrap()
}

fn truncate(s: &str) -> &str {
    &s[..s.len().min(600)]
}

#[test]
fn every_route_is_described_and_every_described_route_is_served() {
    let spec = Spec::load();
    let mut described = Vec::new();
    for (path, item) in spec.doc["paths"].as_object().unwrap() {
        for method in item.as_object().unwrap().keys() {
            described.push((method.to_ascii_uppercase(), path.clone()));
        }
    }
    let served: Vec<(String, String)> = ROUTES.iter().map(|r| (r.method.to_string(), r.path.to_string())).collect();
    for r in &served {
        assert!(described.contains(r), "{} {} is served but not described", r.0, r.1);
    }
    for d in &described {
        assert!(served.contains(d), "{} {} is described but not served", d.0, d.1);
    }
    // The security of each operation says what the router enforces.
    for r in ROUTES {
        let security = &spec.operation(r.path, r.method.as_str())["security"];
        let bearer = security.as_array().unwrap().iter().any(|s| s.get("bearer").is_some());
        assert_eq!(
            bearer, r.authenticated,
            "{} {}: security in openapi.yaml disagrees with the router",
            r.method, r.path
        );
    }
}

#[test]
fn examples_validate_against_their_schemas() {
    let spec = Spec::load();
    let mut checked = 0;
    for (path, item) in spec.doc["paths"].as_object().unwrap() {
        for (method, op) in item.as_object().unwrap() {
            let mut media: Vec<(String, &Value)> = Vec::new();
            if let Some(content) = op["requestBody"]["content"].as_object() {
                media.extend(content.values().map(|c| (format!("{method} {path} request"), c)));
            }
            for (status, r) in op["responses"].as_object().unwrap() {
                if let Some(content) = spec.resolve(r)["content"].as_object() {
                    media.extend(content.values().map(|c| (format!("{method} {path} {status}"), c)));
                }
            }
            for (what, c) in media {
                if let Some(e) = c.get("example") {
                    spec.check(&c["schema"], e, &what);
                    checked += 1;
                }
                for (name, e) in c["examples"].as_object().into_iter().flatten() {
                    spec.check(&c["schema"], &spec.resolve(e)["value"], &format!("{what} example {name}"));
                    checked += 1;
                }
            }
        }
    }
    assert!(checked > 40, "only {checked} examples");
}

#[test]
fn the_schemas_reject_what_they_should() {
    // Guards the checks above: refs resolve and mistakes are caught.
    let spec = Spec::load();
    let plan = |v: Value| spec.validator(&json!({ "$ref": "#/components/schemas/Plan" })).is_valid(&v);
    let ok = json!({ "status": "unresolved", "keyframes": [], "corrections": [], "unresolved": [], "warnings": [],
                     "stats": { "elapsed_ms": 1.5, "candidates_evaluated": 0, "collision_queries": 0, "iterations": 0 } });
    assert!(plan(ok.clone()));
    let mut bad = ok.clone();
    bad["status"] = json!("maybe");
    assert!(!plan(bad));
    let mut bad = ok.clone();
    bad["surprise"] = json!(1);
    assert!(!plan(bad), "undocumented fields are caught");
    let mut bad = ok;
    bad["stats"]["iterations"] = json!(-1);
    assert!(!plan(bad), "nested schemas are checked");
    let problem = spec.validator(&json!({ "$ref": "#/components/schemas/Problem" }));
    assert!(!problem.is_valid(&json!({ "type": "x", "title": "t", "status": 422 })), "detail is required");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn request_examples_are_accepted_by_the_service() {
    let spec = Spec::load();
    let s = TestServer::start(&[]).await;
    for path in ["/v1/plan", "/v1/plan/batch", "/v1/mobility", "/v1/import/bvh"] {
        let content = &spec.operation(path, "post")["requestBody"]["content"]["application/json"];
        for (name, e) in content["examples"].as_object().unwrap() {
            let res = s.post_json(path, &spec.resolve(e)["value"]).await;
            assert_eq!(res.status(), 200, "the {name} example of {path}");
            let ct = res.headers()["content-type"].to_str().unwrap().to_string();
            spec.check_response(path, "post", 200, &ct, &res.text().await.unwrap());
        }
    }
    s.shutdown().await;
}

/// Sends a request and checks the answer against the document's
/// operation `template` (POST for the /v1 computations, GET otherwise);
/// returns the status.
async fn exchange(spec: &Spec, template: &str, req: reqwest::RequestBuilder) -> u16 {
    let res = req.send().await.unwrap();
    let status = res.status().as_u16();
    let ct = res.headers().get("content-type").map(|v| v.to_str().unwrap().to_string()).unwrap_or_default();
    let body = res.text().await.unwrap();
    let method = if ["/v1/plan", "/v1/plan/batch", "/v1/mobility", "/v1/import/bvh"].contains(&template) {
        "post"
    } else {
        "get"
    };
    spec.check_response(template, method, status, &ct, &body);
    status
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn real_responses_validate_against_the_schemas() {
    let spec = Spec::load();
    let s = TestServer::start(&["--test-hooks", "--max-body-bytes", "65536"]).await;

    // Successes, with every optional part of a plan present.
    let mut full = scene(11);
    full["options"]["include_frames"] = json!(true);
    assert_eq!(exchange(&spec, "/v1/plan", s.json_request("/v1/plan", &full)).await, 200);
    // Every engine field: roots, rotations, baked frames, new warning kinds.
    assert_eq!(exchange(&spec, "/v1/plan", s.json_request("/v1/plan", &engine_scene())).await, 200);
    let mut sparse = engine_scene();
    sparse["options"]["output_rate_hz"] = json!(4);
    assert_eq!(exchange(&spec, "/v1/plan", s.json_request("/v1/plan", &sparse)).await, 200);
    // World positions on keyframes and baked frames.
    sparse["options"]["include_positions"] = json!(true);
    assert_eq!(exchange(&spec, "/v1/plan", s.json_request("/v1/plan", &sparse)).await, 200);
    let mut centimetres = scene(17);
    centimetres["obstacles"][0]["position"] = json!([-30.0, 105.0, 45.0]);
    assert_eq!(exchange(&spec, "/v1/plan", s.json_request("/v1/plan", &centimetres)).await, 200);
    let batch = json!({ "requests": [scene(12), { "keyframes": [] }, scene(13)] });
    assert_eq!(exchange(&spec, "/v1/plan/batch", s.json_request("/v1/plan/batch", &batch)).await, 200);
    assert_eq!(exchange(&spec, "/v1/mobility", s.json_request("/v1/mobility", &mobility_request())).await, 200);
    let mut elbow = mobility_request();
    elbow["point"] = json!("elbow");
    elbow["convention"] = json!("unreal");
    assert_eq!(exchange(&spec, "/v1/mobility", s.json_request("/v1/mobility", &elbow)).await, 200);
    // A content coding the service does not inflate.
    let deflated = s.json_request("/v1/mobility", &elbow).header("content-encoding", "deflate");
    assert_eq!(exchange(&spec, "/v1/mobility", deflated).await, 415);
    // A BVH import with the root and clamps (the document's own example).
    let import = spec.operation("/v1/import/bvh", "post")["requestBody"]["content"]["application/json"]["examples"]
        ["with_root"]["value"]
        .clone();
    assert_eq!(exchange(&spec, "/v1/import/bvh", s.json_request("/v1/import/bvh", &import)).await, 200);
    for (template, path) in [
        ("/v1/skeletons", "/v1/skeletons"),
        ("/v1/skeletons/{name}", "/v1/skeletons/adult-50th"),
        ("/healthz", "/healthz"),
        ("/readyz", "/readyz"),
        ("/metrics", "/metrics"),
        ("/openapi.yaml", "/openapi.yaml"),
    ] {
        assert_eq!(exchange(&spec, template, s.client.get(s.url(path))).await, 200, "{path}");
    }

    // The examples shipped with the project plan and match the schemas.
    let mut shipped = 0;
    for name in all_example_names() {
        let body = example_value(&name);
        let path = if body.get("keyframes").is_some() {
            "/v1/plan"
        } else if body.get("arm").is_some() {
            "/v1/mobility"
        } else {
            continue;
        };
        assert_eq!(exchange(&spec, path, s.json_request(path, &body)).await, 200, "examples/{name}.json");
        shipped += 1;
    }
    assert!(shipped > 0, "no example in examples/ was checked");

    // Every error the service produces.
    let plan_raw = |ct: &str, body: Vec<u8>| s.client.post(s.url("/v1/plan")).header("content-type", ct).body(body);
    assert_eq!(exchange(&spec, "/v1/plan", plan_raw("application/json", b"{".to_vec())).await, 400);
    assert_eq!(exchange(&spec, "/v1/plan", plan_raw("text/plain", b"{}".to_vec())).await, 415);
    assert_eq!(exchange(&spec, "/v1/plan", plan_raw("application/json", vec![b' '; 70_000])).await, 413);
    let bad = json!({ "keyframes": [{ "time": 1, "pose": { "r_knuckle": [1] } }, { "time": 0, "pose": {} }] });
    assert_eq!(exchange(&spec, "/v1/plan", s.json_request("/v1/plan", &bad)).await, 422);
    assert_eq!(
        exchange(&spec, "/v1/plan/batch", s.json_request("/v1/plan/batch", &json!({ "requests": [] }))).await,
        422
    );
    assert_eq!(
        exchange(&spec, "/v1/mobility", s.json_request("/v1/mobility", &json!({ "arm": "right", "point": "knee" })))
            .await,
        422
    );
    let mut bad_clip = import.clone();
    bad_clip["bvh"] = json!("HIERARCHY\nROOT Hips\n{\n  CHANNELS 1 Wrotation\n}\n");
    assert_eq!(exchange(&spec, "/v1/import/bvh", s.json_request("/v1/import/bvh", &bad_clip)).await, 422);
    let panic = s.json_request("/v1/plan", &scene(14)).header("x-viapoint-test-panic", "1");
    assert_eq!(exchange(&spec, "/v1/plan", panic).await, 500);
    assert_eq!(exchange(&spec, "/v1/skeletons/{name}", s.client.get(s.url("/v1/skeletons/giant"))).await, 404);
    for (template, path) in [("/v1/plan", "/v1/plan"), ("/healthz", "/healthz")] {
        let res = s.client.put(s.url(path)).send().await.unwrap();
        assert_eq!(res.status(), 405);
        let ct = res.headers()["content-type"].to_str().unwrap().to_string();
        let op = if template == "/v1/plan" { "post" } else { "get" };
        spec.check_response(template, op, 405, &ct, &res.text().await.unwrap());
    }
    // 404 on no route at all: the shape of every problem.
    let p = expect_problem(s.get("/nowhere").await, 404).await;
    spec.check(&json!({ "$ref": "#/components/schemas/Problem" }), &p, "404");
    s.shutdown().await;

    // 401 with auth on.
    let s = TestServer::start(&["--api-token", "0123456789abcdef-test"]).await;
    assert_eq!(exchange(&spec, "/v1/plan", s.json_request("/v1/plan", &scene(15))).await, 401);
    assert_eq!(exchange(&spec, "/v1/skeletons", s.client.get(s.url("/v1/skeletons"))).await, 401);
    s.shutdown().await;

    // 408: a body that trickles.
    let s = TestServer::start(&["--body-timeout-ms", "200"]).await;
    let answer = raw_exchange(
        s.addr,
        b"POST /v1/plan HTTP/1.1\r\nhost: t\r\ncontent-type: application/json\r\ncontent-length: 50\r\nconnection: close\r\n\r\n{",
    )
    .await;
    let (head, body) = answer.split_once("\r\n\r\n").expect("an HTTP answer");
    assert!(head.starts_with("HTTP/1.1 408"), "{head}");
    spec.check_response("/v1/plan", "post", 408, "application/problem+json", body);
    s.shutdown().await;

    // 503: one worker, no queue, its plan held on it by the delay test hook.
    let s = TestServer::start(&["--test-hooks", "--workers", "1", "--queue", "0", "--waiting-room", "0"]).await;
    let post = s.held_request("/v1/plan", &scene(17), HOLD);
    let busy = tokio::spawn(async move { post.send().await.unwrap().status() });
    until_busy(&s).await;
    assert_eq!(exchange(&spec, "/v1/plan", s.json_request("/v1/plan", &scene(16))).await, 503);
    assert_eq!(busy.await.unwrap(), 200);
    s.shutdown().await;
}
