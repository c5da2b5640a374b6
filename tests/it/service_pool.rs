//! The worker pool under pressure: without a waiting room, overload answers
//! 503 at once with Retry-After while every admitted request is still
//! answered correctly; with one, requests that wait are served in arrival
//! order, a wait is bounded, and a client that honours `Retry-After` is
//! served on its first try while others resend without pause;
//! the compute deadline reaches the planner; a panic fails only its own
//! request; batch items run in parallel.
//!
//! What must be slow is held on its worker by the delay test hook
//! (`--test-hooks`), not computed, so no verdict depends on how fast or
//! loaded the machine is.

use crate::support::{
    expect_problem, mobility_request, reference, scene, until_busy, until_queued, until_waiting, zero_elapsed,
    TestServer, DELAY_HEADER, HOLD,
};
use serde_json::{json, Value};
use std::time::{Duration, Instant};

/// Sends `post` from a task; its status and body.
fn answer(post: reqwest::RequestBuilder) -> tokio::task::JoinHandle<(u16, String)> {
    tokio::spawn(async move {
        let res = post.send().await.unwrap();
        (res.status().as_u16(), res.text().await.unwrap())
    })
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn overload_is_refused_at_once_and_admitted_work_completes() {
    // A generous deadline, so that the held plan is not cut short by it.
    // No waiting room: a request that finds no place is refused at once.
    let s = TestServer::start(&[
        "--test-hooks",
        "--workers",
        "1",
        "--queue",
        "1",
        "--waiting-room",
        "0",
        "--deadline-ms",
        "120000",
    ])
    .await;
    let req = scene(3);
    let expected = reference(&req);
    // The pool full: one plan held on the worker, one queued behind it.
    let sent = Instant::now();
    let computing = answer(s.held_request("/v1/plan", &req, HOLD));
    until_busy(&s).await;
    let queued = answer(s.json_request("/v1/plan", &req));
    until_queued(&s, 1).await;
    // A burst beyond it: every request refused.
    let burst: Vec<_> = (0..4)
        .map(|_| {
            let post = s.json_request("/v1/plan", &req);
            tokio::spawn(async move {
                let res = post.send().await.unwrap();
                let retry_after = res.headers().get("retry-after").map(|v| v.to_str().unwrap().to_string());
                (res.status().as_u16(), retry_after, res.text().await.unwrap())
            })
        })
        .collect();
    for t in burst {
        let (status, retry_after, text) = t.await.unwrap();
        assert_eq!(status, 503, "{text}");
        assert_eq!(retry_after.as_deref(), Some("1"));
        let p: Value = serde_json::from_str(&text).unwrap();
        assert_eq!(p["type"], json!("https://viapoint.dev/problems/overloaded"));
    }
    // At once: the refusals came before the held plan could be done (it
    // is held HOLD from after it was sent), let alone the queued one.
    assert!(sent.elapsed() < HOLD, "refused only {:?} after the held plan was sent", sent.elapsed());
    for admitted in [computing, queued] {
        let (status, text) = admitted.await.unwrap();
        assert_eq!(status, 200, "{text}");
        assert!(zero_elapsed(&text) == expected, "an admitted plan differs from the CLI's answer");
    }
    let metrics = s.get("/metrics").await.text().await.unwrap();
    assert!(metrics.contains("viapoint_pool_rejected_total 4"), "{metrics}");
    assert!(
        metrics.contains(r#"viapoint_http_requests_total{method="POST",route="/v1/plan",status="503"} 4"#),
        "{metrics}"
    );
    // Once the burst is over the service takes work again.
    assert_eq!(s.post_json("/v1/plan", &scene(5)).await.status(), 200);
    s.shutdown().await;
}

/// How long each waiting request is held once it has its worker, so that
/// the answers of requests served one after the other on one worker arrive
/// at least this far apart, whatever the machine's speed.
const STEP: Duration = Duration::from_millis(300);

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn requests_that_wait_are_served_in_arrival_order_within_the_rooms_bounds() {
    // Waits longer than the held plan's HOLD.
    let s = TestServer::start(&[
        "--test-hooks",
        "--workers",
        "1",
        "--queue",
        "0",
        "--waiting-room",
        "3",
        "--max-wait-ms",
        "60000",
    ])
    .await;
    let req = scene(3);
    let expected = reference(&req);
    // The one place taken by a held plan; three more wait, each sent once
    // the one before it is seen waiting (so their arrival order is known).
    let first = answer(s.held_request("/v1/plan", &req, HOLD));
    until_busy(&s).await;
    let mut waiting = Vec::new();
    for k in 0..3u64 {
        let post = s.held_request("/v1/plan", &req, STEP);
        waiting.push(tokio::spawn(async move {
            let res = post.send().await.unwrap();
            (Instant::now(), res.status().as_u16(), res.text().await.unwrap())
        }));
        until_waiting(&s, k + 1).await;
    }
    // The room full: the next is refused at once, with a Retry-After.
    let sent = Instant::now();
    let res = s.json_request("/v1/plan", &req).send().await.unwrap();
    assert!(sent.elapsed() < HOLD, "refused only after {:?}", sent.elapsed());
    let retry_after: u64 = res.headers()["retry-after"].to_str().unwrap().parse().unwrap();
    assert!((1..=60).contains(&retry_after), "Retry-After {retry_after}");
    assert_eq!(expect_problem(res, 503).await["type"], json!("https://viapoint.dev/problems/overloaded"));
    // Served in the order they came: one worker, each held STEP.
    let (status, text) = first.await.unwrap();
    assert_eq!(status, 200, "{text}");
    let mut done = Vec::new();
    for w in waiting {
        let (at, status, text) = w.await.unwrap();
        assert_eq!(status, 200, "{text}");
        assert!(zero_elapsed(&text) == expected, "a plan that waited differs from the CLI's answer");
        done.push(at);
    }
    for pair in done.windows(2) {
        assert!(pair[1] >= pair[0] + STEP / 2, "answered out of arrival order: {done:?}");
    }
    let metrics = s.get("/metrics").await.text().await.unwrap();
    assert!(metrics.contains("viapoint_pool_rejected_total 1"), "{metrics}");
    assert!(metrics.contains("viapoint_pool_waiting 0"), "{metrics}");
    s.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_wait_is_bounded_and_answered_with_a_retry_after() {
    let s = TestServer::start(&["--test-hooks", "--workers", "1", "--queue", "0", "--max-wait-ms", "200"]).await;
    let held = answer(s.held_request("/v1/plan", &scene(3), HOLD));
    until_busy(&s).await;
    let sent = Instant::now();
    let res = s.json_request("/v1/plan", &scene(4)).send().await.unwrap();
    let waited = sent.elapsed();
    assert!(waited >= Duration::from_millis(200) && waited < HOLD, "answered after {waited:?}");
    assert!(res.headers().contains_key("retry-after"));
    expect_problem(res, 503).await;
    assert_eq!(held.await.unwrap().0, 200);
    s.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_client_that_honours_retry_after_is_served_while_others_resend_at_once() {
    // One worker, no queue: four clients that resend the moment they are
    // answered (each plan held STEP on the worker) keep it busy for good.
    let s = TestServer::start(&["--test-hooks", "--workers", "1", "--queue", "0", "--waiting-room", "8"]).await;
    let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let mut greedy = Vec::new();
    for _ in 0..4 {
        let (post, stop) = (s.held_request("/v1/plan", &scene(3), STEP), stop.clone());
        greedy.push(tokio::spawn(async move {
            let mut statuses = Vec::new();
            while !stop.load(std::sync::atomic::Ordering::SeqCst) {
                statuses.push(post.try_clone().unwrap().send().await.unwrap().status().as_u16());
            }
            statuses
        }));
    }
    until_waiting(&s, 3).await;
    // A patient client: waits Retry-After after each 503. In line behind
    // the others, it is served on its first try.
    let mut tries = 0;
    let plan = loop {
        tries += 1;
        let res = s.json_request("/v1/plan", &scene(4)).send().await.unwrap();
        if res.status() == 200 {
            break res.text().await.unwrap();
        }
        assert_eq!(res.status(), 503);
        assert!(tries < 5, "still refused after {tries} tries");
        let secs: u64 = res.headers()["retry-after"].to_str().unwrap().parse().unwrap();
        tokio::time::sleep(Duration::from_secs(secs)).await;
    };
    assert_eq!(tries, 1, "served on its first try");
    assert!(zero_elapsed(&plan) == reference(&scene(4)));
    stop.store(true, std::sync::atomic::Ordering::SeqCst);
    for g in greedy {
        assert!(g.await.unwrap().iter().all(|&status| status == 200), "every greedy request was served too");
    }
    s.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_deadline_reaches_the_planner() {
    fn deadline_reasons(plan: &Value) -> usize {
        plan["unresolved"].as_array().unwrap().iter().filter(|u| u["reason"] == "deadline").count()
    }
    // A plan held on its worker past its deadline is a plan still computing
    // when the deadline passes; the hold ends then, and the planner must
    // stop and say why. Held half the server's 10 s cap: only the request's
    // own deadline can stop it (else it plans in full after the hold).
    let hold = Duration::from_secs(5);
    let s = TestServer::start(&["--test-hooks"]).await;
    let mut req = scene(4);
    req["options"]["deadline_ms"] = json!(50);
    let res = s.held_request("/v1/plan", &req, hold).send().await.unwrap();
    assert_eq!(res.status(), 200, "a deadline is an answer, not an error");
    let plan: Value = res.json().await.unwrap();
    assert_eq!(plan["status"], json!("unresolved"), "{plan}");
    assert!(deadline_reasons(&plan) > 0, "{}", plan["unresolved"]);
    let metrics = s.get("/metrics").await.text().await.unwrap();
    assert!(metrics.contains(r#"viapoint_plan_unresolved_total{reason="deadline"}"#), "{metrics}");
    s.shutdown().await;

    // The server's cap, which a request cannot raise.
    let s = TestServer::start(&["--test-hooks", "--deadline-ms", "50"]).await;
    req["options"]["deadline_ms"] = json!(60_000);
    let plan: Value = s.held_request("/v1/plan", &req, hold).send().await.unwrap().json().await.unwrap();
    assert!(deadline_reasons(&plan) > 0, "{}", plan["unresolved"]);
    s.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_delay_hook_holds_a_plan_only_with_hooks_on() {
    let hold = Duration::from_millis(300);
    let s = TestServer::start(&["--test-hooks"]).await;
    // Held at least its time, which counts as the plan's computing time;
    // the plan itself is the CLI's.
    let started = Instant::now();
    let (status, text) = answer(s.held_request("/v1/plan", &scene(2), hold)).await.unwrap();
    assert!(started.elapsed() >= hold, "answered after {:?}", started.elapsed());
    assert_eq!(status, 200, "{text}");
    let plan: Value = serde_json::from_str(&text).unwrap();
    assert!(plan["stats"]["elapsed_ms"].as_f64().unwrap() >= 300.0, "{}", plan["stats"]);
    assert!(zero_elapsed(&text) == reference(&scene(2)), "a held plan differs from the CLI's answer");
    // A mobility request too.
    let started = Instant::now();
    assert_eq!(s.held_request("/v1/mobility", &mobility_request(), hold).send().await.unwrap().status(), 200);
    assert!(started.elapsed() >= hold, "answered after {:?}", started.elapsed());
    // A value not in the form holds nothing (a batch's I:MS on a plan).
    let res = s.json_request("/v1/plan", &scene(2)).header(DELAY_HEADER, "0:600000").send().await.unwrap();
    assert_eq!(res.status(), 200);
    s.shutdown().await;

    // Without --test-hooks the header is ignored: a ten-minute hold would
    // outlast the client's two-minute timeout.
    let s = TestServer::start(&[]).await;
    let long = Duration::from_secs(600);
    let plan: Value = s.held_request("/v1/plan", &scene(2), long).send().await.unwrap().json().await.unwrap();
    assert!(plan["stats"]["elapsed_ms"].as_f64().unwrap() < 600_000.0, "{}", plan["stats"]);
    let res = s.held_request("/v1/mobility", &mobility_request(), long).send().await.unwrap();
    assert_eq!(res.status(), 200);
    s.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_panic_fails_only_its_own_request() {
    let s = TestServer::start(&["--test-hooks", "--workers", "2"]).await;
    let send = |panic: Option<&'static str>| {
        let mut r = s.json_request("/v1/plan", &scene(6));
        if let Some(v) = panic {
            r = r.header("x-viapoint-test-panic", v);
        }
        r.send()
    };
    // Panicking and healthy requests side by side.
    let (bad, good1, good2) = tokio::join!(send(Some("1")), send(None), send(None));
    let p = expect_problem(bad.unwrap(), 500).await;
    assert_eq!(p["type"], json!("https://viapoint.dev/problems/internal"));
    assert!(!p["detail"].as_str().unwrap().contains("fault injected"), "no internal detail leaks: {p}");
    let expected = reference(&scene(6));
    for good in [good1, good2] {
        let good = good.unwrap();
        assert_eq!(good.status(), 200);
        assert!(zero_elapsed(&good.text().await.unwrap()) == expected, "differs from the CLI's answer");
    }
    // The pool is whole afterwards: both workers free, the next plans fine.
    for _ in 0..3 {
        assert_eq!(send(None).await.unwrap().status(), 200);
    }
    assert_eq!(s.busy().await, 0);

    // In a batch, the panicking item is a 500 problem; the others are plans.
    let batch = json!({ "requests": [scene(7), scene(8), scene(9)] });
    let res = s.json_request("/v1/plan/batch", &batch).header("x-viapoint-test-panic", "1").send().await.unwrap();
    assert_eq!(res.status(), 200);
    let out: Value = res.json().await.unwrap();
    assert!(out["results"][0]["plan"].is_object() && out["results"][2]["plan"].is_object(), "{out}");
    assert_eq!(out["results"][1]["error"]["status"], json!(500));
    let metrics = s.get("/metrics").await.text().await.unwrap();
    assert!(metrics.contains(r#"viapoint_plans_total{outcome="failed"} 2"#), "{metrics}");
    s.shutdown().await;

    // Without --test-hooks the header is ignored.
    let s = TestServer::start(&[]).await;
    let res = s.json_request("/v1/plan", &scene(6)).header("x-viapoint-test-panic", "1").send().await.unwrap();
    assert_eq!(res.status(), 200);
    s.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn batch_items_run_in_parallel_and_answer_in_order() {
    // A generous deadline, so that no item is cut short by it and each is
    // the CLI's answer.
    let s = TestServer::start(&["--test-hooks", "--workers", "2", "--deadline-ms", "120000"]).await;
    let requests: Vec<Value> = (10..16).map(scene).collect();
    let expected: Vec<String> = requests.iter().map(reference).collect();
    // Items 0 and 1 held on the two workers at once (item 1 starts while
    // item 0 is held, whatever ran before it), item 0 the longest: every
    // later item is done before it.
    let post = s.json_request("/v1/plan/batch", &json!({ "requests": requests })).header(DELAY_HEADER, "0:4000,1:2000");
    let call = tokio::spawn(async move { post.send().await.unwrap().text().await.unwrap() });
    // While it runs, both workers are seen busy at once.
    let mut peak = 0;
    while peak < 2 && !call.is_finished() {
        peak = peak.max(s.busy().await);
        tokio::time::sleep(Duration::from_millis(2)).await;
    }
    assert_eq!(peak, 2, "batch items share every worker");
    // Byte for byte what the items planned one by one give, in request order.
    let items: Vec<String> = expected.iter().map(|e| format!("{{\"plan\":{e}}}")).collect();
    let want = format!("{{\"results\":[{}]}}", items.join(","));
    assert!(zero_elapsed(&call.await.unwrap()) == want, "the batch differs from its items planned alone");
    s.shutdown().await;
}
