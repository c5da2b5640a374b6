//! The batch answer is streamed: the envelope's opening, then each item's
//! JSON as soon as it and every item before it are planned, then the
//! closing — the same bytes as an answer gathered whole, sent sooner —
//! with its items charged against `--max-answer-bytes` in request order.

use crate::support::{
    example, example_names, example_value, scene, sigterm, spawn_binary, time_to_plan, zero_elapsed, ServiceClient,
    TestServer, DELAY_HEADER,
};
use serde_json::Value;
use std::time::{Duration, Instant};
use viapoint::api::Engine;

/// The batch answer as one buffer, built from each item planned alone:
/// `{"results":[` + the items' JSON joined by `,` + `]}`, `elapsed_ms` zeroed.
fn gathered(items: &[String]) -> String {
    let engine = Engine::default();
    let answers: Vec<String> =
        items.iter().map(|i| serde_json::to_string(&engine.plan_item(i.as_bytes())).unwrap()).collect();
    zero_elapsed(&format!("{{\"results\":[{}]}}", answers.join(",")))
}

/// `{"requests":[..]}` of these item texts, each as given.
fn batch_body(items: &[String]) -> String {
    format!("{{\"requests\":[{}]}}", items.join(","))
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_streamed_answer_is_the_gathered_one_byte_for_byte() {
    let s = TestServer::start(&["--deadline-ms", "120000"]).await;
    // Every example and a bad item: plans and an error, finishing in any order.
    let mut items: Vec<String> = example_names().iter().map(|n| example(n)).collect();
    items.insert(2, r#"{"keyframes":[{"time":0,"pose":{"r_knuckle":[1]}}]}"#.to_string());
    // The items planned alone, meanwhile.
    let alone = {
        let items = items.clone();
        tokio::task::spawn_blocking(move || gathered(&items))
    };
    let res = s.post_raw("/v1/plan/batch", "application/json", batch_body(&items)).await;
    assert_eq!(res.status().as_u16(), 200);
    assert_eq!(res.headers()["content-type"], "application/json");
    assert!(res.headers().get("content-length").is_none(), "streamed, so no length ahead: {:?}", res.headers());
    let text = res.text().await.unwrap();
    assert!(zero_elapsed(&text) == alone.await.unwrap(), "the streamed answer differs from the gathered one");
    s.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_item_is_sent_while_a_later_one_still_computes() {
    let s = TestServer::start(&["--test-hooks", "--workers", "2", "--deadline-ms", "120000"]).await;
    let items = vec![example("cy_right"), example("cy_left"), example("cx_right")];
    // Item 1 is held on its worker far longer than item 0 takes to plan.
    let plan = time_to_plan(&example_value("cy_right"));
    let delay = (plan * 6).max(Duration::from_secs(10));
    let want = gathered(&items);
    // Up to and with the comma after item 0.
    let item0_end = want.find(r#"},{"plan""#).expect("two plans") + 2;
    // Item 0 whole (and its comma) must arrive well before item 1's worker
    // is done sleeping, counted from the request; an answer gathered whole
    // would only come after it.
    let by = delay * 4 / 5;
    let started = Instant::now();
    let request = s
        .client
        .post(s.url("/v1/plan/batch"))
        .header("content-type", "application/json")
        .header("x-viapoint-test-delay", format!("1:{}", delay.as_millis()))
        .body(batch_body(&items));
    let mut got = Vec::new();
    let first = tokio::time::timeout(by, async {
        let mut res = request.send().await.unwrap();
        assert_eq!(res.status().as_u16(), 200);
        while zero_elapsed(&String::from_utf8_lossy(&got)).len() < item0_end {
            let chunk = res.chunk().await.unwrap().expect("the answer goes on");
            got.extend_from_slice(&chunk);
        }
        res
    })
    .await;
    let Ok(mut res) = first else {
        panic!("item 0 did not arrive within {by:?} of the request while item 1 was delayed {delay:?}");
    };
    let at = started.elapsed();
    let text = String::from_utf8(got.clone()).unwrap();
    assert!(zero_elapsed(&text).starts_with(&want[..item0_end]), "{text}");
    // The rest comes once item 1 is done, in order.
    while let Some(chunk) = res.chunk().await.unwrap() {
        got.extend_from_slice(&chunk);
    }
    let total = started.elapsed();
    assert!(total >= delay, "the whole answer came after {total:?}, before item 1's delay of {delay:?}");
    assert!(zero_elapsed(&String::from_utf8(got).unwrap()) == want, "the streamed answer differs");
    eprintln!("item 0 after {at:?}, the whole answer after {total:?} (item 1 delayed {delay:?})");

    // The request is logged and counted when its last byte is sent, not
    // when its head is: its duration covers item 1's delay.
    let metrics = s.get("/metrics").await.text().await.unwrap();
    let sum: f64 = metrics
        .lines()
        .find(|l| l.starts_with(r#"viapoint_http_request_duration_seconds_sum{route="/v1/plan/batch"}"#))
        .and_then(|l| l.split_whitespace().last()?.parse().ok())
        .unwrap_or_else(|| panic!("no duration of the batch route in {metrics}"));
    assert!(sum >= delay.as_secs_f64(), "the batch's duration is {sum} s, less than item 1's delay");
    let counted = r#"viapoint_http_requests_total{method="POST",route="/v1/plan/batch",status="200"} 1"#;
    assert!(metrics.contains(counted), "{metrics}");
    s.shutdown().await;
}

/// Identical scenes whose answers do not all fit in `--max-answer-bytes`:
/// the first in request order fits and the others are the same
/// `answer-too-large` problem, on every run of the same request — also when
/// the first item is held so that it finishes last (it used to lose the cap
/// to the items that finished before it).
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn batch_items_are_charged_against_the_answer_cap_in_request_order() {
    // About 210 KB of answer each: one fits in one and a half of them, two do not.
    let mut big = scene(1);
    big["options"]["include_frames"] = true.into();
    big["options"]["frames"] = 500.into();
    let item = big.to_string();
    let one = serde_json::to_vec(&Engine::default().plan_item(item.as_bytes())).unwrap().len();
    let cap = (one * 3 / 2).to_string();
    let s =
        TestServer::start(&["--test-hooks", "--workers", "2", "--deadline-ms", "120000", "--max-answer-bytes", &cap])
            .await;
    let items = vec![item; 3];
    let mut refusal = None;
    for round in 0..10 {
        // Items finishing in every order: as they come, the first last, the second last.
        let delay = ["", "0:300", "1:300"][round % 3];
        let mut post =
            s.client.post(s.url("/v1/plan/batch")).header("content-type", "application/json").body(batch_body(&items));
        if !delay.is_empty() {
            post = post.header(DELAY_HEADER, delay);
        }
        let res = post.send().await.unwrap();
        assert_eq!(res.status().as_u16(), 200);
        let answer: Value = res.json().await.unwrap();
        let results = answer["results"].as_array().expect("results");
        let kinds: Vec<&str> = results
            .iter()
            .map(|r| match (&r["plan"], r["error"]["type"].as_str()) {
                (Value::Object(_), _) => "plan",
                (_, Some(t)) => t.rsplit('/').next().unwrap_or(t),
                _ => "neither",
            })
            .collect();
        let run = format!("round {round}, delay {delay:?}, cap {cap} bytes, {one} bytes an answer");
        assert_eq!(kinds, ["plan", "answer-too-large", "answer-too-large"], "{run}");
        assert_eq!(results[1]["error"]["status"], 422, "{run}");
        // The same problem for both, and on every round.
        assert_eq!(results[1], results[2], "{run}");
        let first = refusal.get_or_insert_with(|| results[1].clone());
        assert_eq!(&results[1], first, "{run}");
    }
    s.shutdown().await;
}

/// An item still computing at the shutdown's answer-by moment is sent as
/// a 503 `shutting-down` item and the answer ends within the grace. The
/// item must be computing with its own deadline (far past the grace)
/// before the signal: a plan validated once shutdown has begun gets the
/// cutoff as its deadline and answers `deadline` in time instead
/// (docs/service.md "Shutdown"). A busy worker does not tell that its plan
/// was validated, so the test waits for the hold's log line, which comes
/// after; hence the binary, in a process of its own, with its log.
#[test]
fn at_shutdown_an_item_still_computing_is_a_503_item_and_the_answer_ends_in_time() {
    let grace = Duration::from_secs(2);
    let (mut child, addr, logs) = spawn_binary(&[
        ("VIAPOINT_TEST_HOOKS", "true"),
        ("VIAPOINT_WORKERS", "2"),
        ("VIAPOINT_DEADLINE_MS", "120000"),
        ("VIAPOINT_SHUTDOWN_DRAIN_MS", "0"),
        ("VIAPOINT_SHUTDOWN_GRACE_MS", &grace.as_millis().to_string()),
    ]);
    let items = vec![scene(1).to_string(), scene(2).to_string()];
    let runtime = tokio::runtime::Runtime::new().unwrap();
    let (got, took) = runtime.block_on(async {
        let service = ServiceClient::at(addr);
        let mut res = service
            .client
            .post(service.url("/v1/plan/batch"))
            .header("content-type", "application/json")
            .header(DELAY_HEADER, "1:30000")
            .body(batch_body(&items))
            .send()
            .await
            .unwrap();
        assert_eq!(res.status().as_u16(), 200);
        // Item 0 arrives; item 1 is held on its worker, its deadline set;
        // then shutdown begins.
        let mut got = res.chunk().await.unwrap().unwrap().to_vec();
        while !String::from_utf8_lossy(&got).contains("},") {
            got.extend_from_slice(&res.chunk().await.unwrap().expect("item 0 comes"));
        }
        let held = logs.until("held by the test hook");
        assert_eq!(held["fields"]["hold_ms"], 30000, "{held}");
        sigterm(&child);
        // The process takes the signal after `kill` returns: its grace ends
        // later than `grace` from now.
        let signalled = Instant::now();
        let rest = tokio::time::timeout(grace + Duration::from_secs(1), async {
            // The grace's end closes the connection: an answer not ended by then breaks off.
            while let Some(chunk) = res.chunk().await.expect("the answer ends before the connection is closed") {
                got.extend_from_slice(&chunk);
            }
        })
        .await;
        assert!(rest.is_ok(), "the answer did not end within the grace period");
        (got, signalled.elapsed())
    });
    assert!(took < grace, "the answer ended {took:?} after the signal, past the grace of {grace:?}");
    let answer: Value = serde_json::from_slice(&got).expect("a whole JSON answer");
    let results = answer["results"].as_array().unwrap();
    assert_eq!(results.len(), 2, "{answer}");
    assert!(results[0].get("plan").is_some(), "{answer}");
    assert_eq!(results[1]["error"]["status"], 503, "{answer}");
    assert_eq!(results[1]["error"]["type"], "https://viapoint.dev/problems/shutting-down", "{answer}");
    let exit = child.wait().unwrap();
    assert_eq!(exit.code(), Some(0), "graceful shutdown exits 0");
}
