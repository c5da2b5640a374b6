//! The worker pool under pressure: overload answers 503 at once with
//! Retry-After while every admitted request is still answered correctly;
//! the compute deadline reaches the planner; a panic fails only its own
//! request; batch items run in parallel.

use crate::support::{expect_problem, reference, scene, slow_scene, zero_elapsed, TestServer};
use serde_json::{json, Value};
use std::time::{Duration, Instant};

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn overload_is_refused_at_once_and_admitted_work_completes() {
    // A generous deadline: on a loaded machine the queued plan of a debug
    // build must still finish, so that both admitted answers equal the CLI's.
    let s = TestServer::start(&["--workers", "1", "--queue", "1", "--deadline-ms", "120000"]).await;
    let slow = slow_scene();
    let expected = reference(&slow);
    let burst: Vec<_> = (0..6)
        .map(|_| {
            let post = s.json_request("/v1/plan", &slow);
            tokio::spawn(async move {
                let started = Instant::now();
                let res = post.send().await.unwrap();
                let status = res.status().as_u16();
                let retry_after = res.headers().get("retry-after").map(|v| v.to_str().unwrap().to_string());
                let text = res.text().await.unwrap();
                (status, retry_after, text, started.elapsed())
            })
        })
        .collect();
    let mut answers = Vec::new();
    for t in burst {
        answers.push(t.await.unwrap());
    }
    let admitted: Vec<_> = answers.iter().filter(|a| a.0 == 200).collect();
    let refused: Vec<_> = answers.iter().filter(|a| a.0 == 503).collect();
    assert_eq!(
        admitted.len() + refused.len(),
        6,
        "only 200s and 503s: {:?}",
        answers.iter().map(|a| a.0).collect::<Vec<_>>()
    );
    assert_eq!(admitted.len(), 2, "one computing, one queued");
    for (_, retry_after, text, elapsed) in &refused {
        assert_eq!(retry_after.as_deref(), Some("1"));
        let p: Value = serde_json::from_str(text).unwrap();
        assert_eq!(p["type"], json!("https://viapoint.dev/problems/overloaded"));
        // At once: well before the admitted plans (each ~1 s or more) finish.
        let slowest = admitted.iter().map(|a| a.3).max().unwrap();
        assert!(*elapsed < slowest, "refused after {elapsed:?}, the plans took {slowest:?}");
    }
    for (_, _, text, _) in &admitted {
        assert!(zero_elapsed(text) == expected, "an admitted plan differs from the CLI's answer");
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

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_deadline_reaches_the_planner() {
    fn deadline_reasons(plan: &Value) -> usize {
        plan["unresolved"].as_array().unwrap().iter().filter(|u| u["reason"] == "deadline").count()
    }
    // The request's own deadline.
    let s = TestServer::start(&[]).await;
    let mut req = slow_scene();
    req["options"]["deadline_ms"] = json!(1);
    let res = s.post_json("/v1/plan", &req).await;
    assert_eq!(res.status(), 200, "a deadline is an answer, not an error");
    let plan: Value = res.json().await.unwrap();
    assert_eq!(plan["status"], json!("unresolved"), "{plan}");
    assert!(deadline_reasons(&plan) > 0, "{}", plan["unresolved"]);
    let metrics = s.get("/metrics").await.text().await.unwrap();
    assert!(metrics.contains(r#"viapoint_plan_unresolved_total{reason="deadline"}"#), "{metrics}");
    s.shutdown().await;

    // The server's cap, which a request cannot raise.
    let s = TestServer::start(&["--deadline-ms", "1"]).await;
    let mut req = slow_scene();
    req["options"]["deadline_ms"] = json!(60_000);
    let plan: Value = s.post_json("/v1/plan", &req).await.json().await.unwrap();
    assert!(deadline_reasons(&plan) > 0, "{}", plan["unresolved"]);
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
    // A generous deadline, as above: on a loaded machine the slow items of
    // a debug build must not stop at the 10 s default and differ from the
    // CLI's answers.
    let s = TestServer::start(&["--workers", "2", "--deadline-ms", "120000"]).await;
    let requests: Vec<Value> = (10..16)
        .map(|i| {
            let mut r = slow_scene();
            r["obstacles"][0]["position"][0] = json!(-0.30 + 0.005 * i as f64);
            r["options"]["frames"] = json!(200);
            r
        })
        .collect();
    let expected: Vec<String> = requests.iter().map(reference).collect();
    let post = s.json_request("/v1/plan/batch", &json!({ "requests": requests }));
    let call = tokio::spawn(async move { post.send().await.unwrap().text().await.unwrap() });
    // While it runs, both workers are seen busy at once.
    let mut peak = 0;
    while !call.is_finished() {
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
