//! The memory budget, measured: concurrent worst-case bodies — a batch
//! whose one item has 210 000 keyframes, the 256-scene batch asking for
//! 2 000 frames each (a 198 MB answer), and a full 7 MB batch of 256
//! items of 256 keyframes each that is parsed in full — keep the peak RSS
//! of the process (server and client alike: the server runs in this test's
//! process) under the bound of docs/service.md "Memory"; and a request the
//! budget cannot hold is a 503.
//!
//! One test per file: the peak is the whole process's. (Run unoptimised,
//! reading 7 MB bodies takes seconds: three of each keeps it short.)

// The process's peak RSS is this test's alone: it is a binary of its own,
// with the shared support of `tests/it/` of which it uses a part (the main
// binary, which uses all of it, is where unused helpers are caught).
#[path = "memory/rss.rs"]
mod rss;
#[allow(dead_code, unused_imports)]
#[path = "it/support/mod.rs"]
mod support;

use rss::{rss_and_peak, MIB};
use serde_json::{json, Value};
use std::time::Duration;
use support::{example_value, expect_problem, TestServer};

/// `{"requests":[{"keyframes":[n keyframes]}]}`.
fn hostile_batch(n: usize) -> Vec<u8> {
    let kf = r#"{"time":0,"pose":{"r_elbow":[1,0]}}"#;
    let mut s = String::with_capacity(n * (kf.len() + 1) + 32);
    s.push_str(r#"{"requests":[{"keyframes":["#);
    for i in 0..n {
        if i > 0 {
            s.push(',');
        }
        s.push_str(kf);
    }
    s.push_str("]}]}");
    s.into_bytes()
}

/// 256 copies of `cx_right` with 2 000 frames returned each.
fn frames_batch() -> Vec<u8> {
    let mut scene = example_value("cx_right");
    scene["options"]["frames"] = json!(2000);
    scene["options"]["include_frames"] = json!(true);
    serde_json::to_vec(&json!({ "requests": vec![scene; 256] })).unwrap()
}

/// 256 items of 256 keyframes with full poses, each naming an unknown
/// skeleton: read in full, then refused item by item without planning.
fn parsed_batch() -> Vec<u8> {
    let keyframes: Vec<Value> = (0..256)
        .map(|i| {
            json!({ "time": i, "pose": {
                "r_shoulder": [10.5, 20.25, 5.125], "r_elbow": [30.5, 0.0],
                "l_shoulder": [10.5, 20.25, 5.125], "l_elbow": [30.5, 0.0] } })
        })
        .collect();
    let item = json!({ "skeleton": "nobody", "keyframes": keyframes });
    serde_json::to_vec(&json!({ "requests": vec![item; 256] })).unwrap()
}

async fn post(s: &TestServer, body: &axum::body::Bytes) -> (u16, Value) {
    let res = s
        .client
        .post(s.url("/v1/plan/batch"))
        .header("content-type", "application/json")
        .body(body.clone())
        .send()
        .await
        .expect("answered");
    let status = res.status().as_u16();
    (status, res.json().await.expect("JSON"))
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn concurrent_worst_case_bodies_stay_within_the_budget() {
    const BUDGET: u64 = 128 * MIB;
    const WORKERS: u64 = 2;
    let s = TestServer::start(&["--workers", "2", "--queue", "32"]).await;
    let hostile = axum::body::Bytes::from(hostile_batch(210_000));
    let frames = axum::body::Bytes::from(frames_batch());
    let parsed = axum::body::Bytes::from(parsed_batch());
    assert!(hostile.len() > 7_500_000 && hostile.len() < 8 * MIB as usize, "{}", hostile.len());
    assert!(parsed.len() > 6_000_000 && parsed.len() < 8 * MIB as usize, "{}", parsed.len());

    // Each refused as the contract says, before anything is built.
    let (status, p) = post(&s, &hostile).await;
    assert_eq!((status, p["errors"][0]["path"].as_str()), (422, Some("requests[0].keyframes")), "{p}");
    assert_eq!(p["errors"][0]["reason"], "210000 keyframes; the limit is 256");
    let (status, p) = post(&s, &frames).await;
    assert_eq!((status, p["errors"][0]["path"].as_str()), (422, Some("requests")), "{p}");
    assert!(p["errors"][0]["reason"].as_str().unwrap().starts_with("the answer would hold 512000 sampled frames"));
    let (status, answer) = post(&s, &parsed).await;
    assert_eq!(status, 200);
    let results = answer["results"].as_array().unwrap();
    assert_eq!(results.len(), 256);
    assert!(results.iter().all(|r| r["error"]["errors"][0]["path"] == "skeleton"), "{}", results[0]);
    drop(answer);

    // Now three of each at once, measured.
    tokio::time::sleep(Duration::from_millis(100)).await;
    let reset = std::fs::write("/proc/self/clear_refs", "5").is_ok();
    let (before, peak_before) = rss_and_peak();
    let mut tasks = Vec::new();
    for _ in 0..3 {
        for body in [&hostile, &frames, &parsed] {
            let (client, url, body) = (s.client.clone(), s.url("/v1/plan/batch"), body.clone());
            tasks.push(tokio::spawn(async move {
                let res = client.post(url).header("content-type", "application/json").body(body).send().await.unwrap();
                let status = res.status().as_u16();
                // Read and dropped chunk by chunk: the client holds no answer whole.
                let mut res = res;
                let mut len = 0;
                while let Some(chunk) = res.chunk().await.unwrap() {
                    len += chunk.len();
                }
                (status, len)
            }));
        }
    }
    for t in tasks {
        let (status, len) = t.await.unwrap();
        assert!(status == 200 || status == 422 || status == 503, "status {status}");
        assert!(len > 0);
    }
    let (_, peak) = rss_and_peak();
    let base = if reset { before } else { before.max(peak_before) };
    let grew = peak.saturating_sub(base);
    // docs/service.md "Memory": the budget, one item's working set per
    // worker, and the allocator's and runtime's slack.
    let bound = BUDGET + WORKERS * 8 * MIB + 32 * MIB;
    eprintln!(
        "RSS before {} MiB, peak {} MiB: grew {} MiB; bound {} MiB",
        base / MIB,
        peak / MIB,
        grew / MIB,
        bound / MIB
    );
    assert!(grew <= bound, "peak RSS grew {} MiB, over the bound of {} MiB", grew / MIB, bound / MIB);
    s.shutdown().await;

    // A request the budget cannot hold is refused before its body is read.
    let small = TestServer::start(&["--max-inflight-bytes", "65536"]).await;
    let res = small
        .client
        .post(small.url("/v1/plan/batch"))
        .header("content-type", "application/json")
        .body(vec![b' '; 40_000])
        .send()
        .await
        .unwrap();
    let p = expect_problem(res, 503).await;
    assert!(p["detail"].as_str().unwrap().contains("memory budget (65536 bytes"), "{p}");
    small.shutdown().await;
}
