//! `POST /v1/plan` by content negotiation over a real socket: `Accept:
//! model/gltf-binary` and `application/x-bvh` answer the same file as
//! `viapoint plan --gltf/--bvh`, byte for byte; `rate_hz` sets the frame
//! rate; an unacceptable `Accept` is a 406 and a misused query a 422.

use crate::support;

use crate::support::{expect_problem, TestServer};
use serde_json::Value;
use viapoint::api::export::ExportFormat;
use viapoint::api::Engine;

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_file_over_the_answer_cap_is_refused_like_a_json_answer() {
    // The Cy glTF file is larger than its JSON answer: with the cap
    // between the two, the plan answers and the file is 422
    // `answer-too-large`, as a JSON answer over the cap is.
    let body = support::example_value("cy_right");
    let raw = serde_json::to_vec(&body).unwrap();
    let engine = Engine::default();
    let (glb, _) = engine.export_bytes(&raw, ExportFormat::Gltf, None, "rate_hz").unwrap();
    let json_len = serde_json::to_vec(&engine.plan_bytes(&raw).unwrap()).unwrap().len();
    assert!(glb.len() > json_len + 1000, "{} vs {json_len}", glb.len());
    let cap = (json_len + glb.len()) / 2;
    let s = TestServer::start(&["--max-answer-bytes", &cap.to_string()]).await;
    assert_eq!(s.json_request("/v1/plan", &body).send().await.unwrap().status(), 200);
    let res = s.json_request("/v1/plan", &body).header("accept", "model/gltf-binary").send().await.unwrap();
    let p = expect_problem(res, 422).await;
    assert_eq!(p["type"], "https://viapoint.dev/problems/answer-too-large", "{p}");
    // Within the cap it is the same file as ever.
    let s = TestServer::start(&["--max-answer-bytes", &glb.len().to_string()]).await;
    let res = s.json_request("/v1/plan", &body).header("accept", "model/gltf-binary").send().await.unwrap();
    assert_eq!(res.status(), 200);
    assert_eq!(&res.bytes().await.unwrap()[..], &glb[..]);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn accept_chooses_json_gltf_or_bvh() {
    let s = TestServer::start(&[]).await;
    let body = support::example_value("cy_right");
    let engine = Engine::default();
    let raw = serde_json::to_vec(&body).unwrap();

    let res = s.json_request("/v1/plan", &body).header("accept", "model/gltf-binary").send().await.unwrap();
    assert_eq!(res.status(), 200);
    assert_eq!(res.headers()["content-type"], "model/gltf-binary");
    assert_eq!(res.headers()["x-viapoint-status"], "collision_free");
    assert_eq!(res.headers()["vary"], "accept");
    assert!(res.headers()["content-disposition"].to_str().unwrap().contains("plan.glb"));
    let glb = res.bytes().await.unwrap();
    let (expected, _) = engine.export_bytes(&raw, ExportFormat::Gltf, None, "rate_hz").unwrap();
    assert_eq!(&glb[..], &expected[..], "the service's file is the CLI's");

    // BVH at 60 Hz: 61 frames over the 1 s motion.
    let res = s.json_request("/v1/plan?rate_hz=60", &body).header("accept", "application/x-bvh").send().await.unwrap();
    assert_eq!(res.status(), 200);
    assert_eq!(res.headers()["content-type"], "application/x-bvh");
    let text = res.text().await.unwrap();
    assert!(text.starts_with("HIERARCHY\nROOT pelvis\n"), "{}", &text[..40]);
    assert!(text.contains("\nFrames: 61\nFrame Time: 0.016666666666666666\n"));
    let (expected, _) = engine.export_bytes(&raw, ExportFormat::Bvh, Some(60.0), "rate_hz").unwrap();
    assert_eq!(text.as_bytes(), &expected[..]);

    // JSON stays the answer without Accept, with */* and with a browser's header.
    for accept in [None, Some("*/*"), Some("text/html,application/xhtml+xml,*/*;q=0.8")] {
        let mut req = s.json_request("/v1/plan", &body);
        if let Some(a) = accept {
            req = req.header("accept", a);
        }
        let res = req.send().await.unwrap();
        assert_eq!(res.headers()["content-type"], "application/json", "{accept:?}");
        let plan: Value = res.json().await.unwrap();
        assert_eq!(plan["status"], "collision_free");
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn unacceptable_types_and_misused_queries_are_problems() {
    let s = TestServer::start(&[]).await;
    let body = support::example_value("cy_right");
    let res = s.json_request("/v1/plan", &body).header("accept", "text/html").send().await.unwrap();
    let p = expect_problem(res, 406).await;
    assert!(p["detail"].as_str().unwrap().contains("model/gltf-binary"), "{p}");

    let cases = [
        ("/v1/plan?rate_hz=60", "application/json", "rate_hz", "glTF and BVH"),
        ("/v1/plan?rate_hz=0", "model/gltf-binary", "rate_hz", "above 0"),
        ("/v1/plan?rate_hz=5000", "application/x-bvh", "rate_hz", "at most 1000"),
        ("/v1/plan?rate_hz=fast", "model/gltf-binary", "rate_hz", "number of Hz"),
        // A BVH Frame Time of 1/5e-324 would be inf: under one frame interval.
        ("/v1/plan?rate_hz=5e-324", "application/x-bvh", "rate_hz", "less than one frame interval"),
        ("/v1/plan?rate_hz=0.5", "model/gltf-binary", "rate_hz", "less than one frame interval"),
        ("/v1/plan?fps=30", "model/gltf-binary", "fps", "unknown query parameter"),
    ];
    for (path, accept, field, reason) in cases {
        let res = s.json_request(path, &body).header("accept", accept).send().await.unwrap();
        let p = expect_problem(res, 422).await;
        assert_eq!(p["errors"][0]["path"], field, "{path}: {p}");
        assert!(p["errors"][0]["reason"].as_str().unwrap().contains(reason), "{path}: {p}");
    }
    // A baked JSON answer likewise: a rate under one frame interval is a 422, not `frames: []`.
    let mut tiny = body.clone();
    tiny["options"] = serde_json::json!({ "output_rate_hz": 0.000001 });
    let p = expect_problem(s.json_request("/v1/plan", &tiny).send().await.unwrap(), 422).await;
    assert_eq!(p["errors"][0]["path"], "options.output_rate_hz", "{p}");
    // A bad request is the same problem whatever the format asked.
    let bad =
        serde_json::json!({ "keyframes": [{ "time": 0, "pose": { "r_knuckle": [1] } }, { "time": 1, "pose": {} }] });
    let res = s.json_request("/v1/plan", &bad).header("accept", "model/gltf-binary").send().await.unwrap();
    let p = expect_problem(res, 422).await;
    assert_eq!(p["errors"][0]["path"], "keyframes[0].pose.r_knuckle");
}
