//! Start-up, connection timeouts and graceful shutdown: the binary starts
//! with no arguments (settings from the environment), exits 0 on SIGTERM
//! after finishing the plan in flight; readiness fails first while the
//! listener still serves; every admitted request is answered before the
//! grace period ends, whatever its length; slow clients cannot hold a
//! connection, while kept-alive ones waiting for their next request stay
//! open past the header timeout; long plans are not mistaken for idleness.
//!
//! A plan in flight is one held on its worker by the delay test hook
//! (`--test-hooks`): it computes for as long as the test needs, whatever
//! the machine's speed or load.

use crate::support;

use crate::support::{
    raw_exchange, read_answer, reference, scene, sigterm, spawn_binary, until_busy, until_queued, until_refused,
    zero_elapsed, ServiceClient, TestServer, DELAY_HEADER, HOLD,
};
use serde_json::Value;
use std::time::{Duration, Instant};
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::TcpStream;
use tower::ServiceExt;
use viapoint::service::{app, state, Settings};

/// Polls `/readyz` until it is not 200 — as soon as the service has seen
/// the shutdown signal, which depends on the machine's load — and returns
/// that answer. Only during a drain: the listener must still be open.
async fn until_not_ready(s: &ServiceClient) -> reqwest::Response {
    loop {
        let res = s.get("/readyz").await;
        if res.status() != 200 {
            return res;
        }
        tokio::time::sleep(Duration::from_millis(5)).await;
    }
}

/// Reads until the peer closes (Ok(0) or a reset); panics after `within`.
async fn closed_within(stream: &mut TcpStream, within: Duration) -> Duration {
    let started = Instant::now();
    let mut buf = [0u8; 4096];
    loop {
        match tokio::time::timeout(within, stream.read(&mut buf)).await {
            Err(_) => panic!("the connection was still open after {within:?}"),
            Ok(Ok(0)) | Ok(Err(_)) => return started.elapsed(),
            Ok(Ok(_)) => continue,
        }
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn graceful_shutdown_finishes_the_plan_in_flight() {
    // Deadline and grace far beyond the plan's hold, so that neither ends it.
    let mut s = TestServer::start(&[
        "--test-hooks",
        "--workers",
        "1",
        "--deadline-ms",
        "300000",
        "--shutdown-grace-ms",
        "300000",
    ])
    .await;
    let req = scene(2);
    let expected = reference(&req);
    let sent = Instant::now();
    let post = s.held_request("/v1/plan", &req, HOLD);
    let in_flight = tokio::spawn(async move {
        let res = post.send().await.unwrap();
        (res.status().as_u16(), res.text().await.unwrap())
    });
    until_busy(&s).await;
    let stopped = s.begin_shutdown();
    // New connections are refused once shutdown began (no drain)...
    until_refused(s.addr).await;
    // ... while the plan was still held: it was in flight throughout.
    assert!(sent.elapsed() < HOLD, "the listener closed only {:?} after the plan was sent", sent.elapsed());
    let (status, text) = in_flight.await.unwrap();
    assert_eq!(status, 200);
    assert!(zero_elapsed(&text) == expected, "the in-flight plan completed with the CLI's answer");
    tokio::time::timeout(Duration::from_secs(10), stopped)
        .await
        .expect("run returns once the last connection closed")
        .unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_grace_period_bounds_shutdown() {
    // A plan held (its deadline far off) four times longer than the test
    // waits for shutdown, which the 100 ms grace bounds: run returns long
    // before the plan could be done. (Its worker sleeps on in the
    // background; threads cannot be cancelled.)
    let mut s =
        TestServer::start(&["--test-hooks", "--workers", "1", "--deadline-ms", "300000", "--shutdown-grace-ms", "100"])
            .await;
    let _in_flight = tokio::spawn(s.held_request("/v1/plan", &scene(3), Duration::from_secs(120)).send());
    until_busy(&s).await;
    tokio::time::timeout(Duration::from_secs(30), s.begin_shutdown())
        .await
        .expect("run returns after the grace period, not after the plan")
        .unwrap();
}

#[tokio::test]
async fn readiness_turns_503_while_draining() {
    // The router alone, without a socket.
    let settings = Settings::from_args(["viapoint"]).unwrap();
    let state = state::AppState::new(&settings);
    let router = app::app(state.clone(), &[]);
    let get = |path: &str| axum::http::Request::get(path).body(axum::body::Body::empty()).unwrap();
    assert_eq!(router.clone().oneshot(get("/readyz")).await.unwrap().status(), 200);
    state.drain();
    let res = router.clone().oneshot(get("/readyz")).await.unwrap();
    assert_eq!(res.status(), 503);
    assert_eq!(res.headers()["content-type"], "application/problem+json");
    assert!(res.headers().contains_key("retry-after"));
    // Liveness is unaffected.
    assert_eq!(router.oneshot(get("/healthz")).await.unwrap().status(), 200);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_slow_request_head_is_cut_off() {
    let s = TestServer::start(&["--header-timeout-ms", "300"]).await;
    let mut stream = TcpStream::connect(s.addr).await.unwrap();
    stream.write_all(b"POST /v1/plan HTTP/1.1\r\nhost: test\r\n").await.unwrap();
    let after = closed_within(&mut stream, Duration::from_secs(5)).await;
    assert!(after >= Duration::from_millis(250), "closed after {after:?}");
    // A client that connects and sends nothing is cut off too.
    let mut silent = TcpStream::connect(s.addr).await.unwrap();
    closed_within(&mut silent, Duration::from_secs(5)).await;
    s.shutdown().await;
}

/// Writes a plan of `body` on a kept-alive connection and reads its answer.
async fn plan_on(stream: &mut TcpStream, body: &[u8]) -> (String, String) {
    let mut request = format!(
        "POST /v1/plan HTTP/1.1\r\nhost: test\r\ncontent-type: application/json\r\ncontent-length: {}\r\n\r\n",
        body.len()
    )
    .into_bytes();
    request.extend_from_slice(body);
    stream.write_all(&request).await.unwrap();
    let (head, body) = read_answer(stream).await;
    (head, String::from_utf8(body).unwrap())
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_kept_alive_connection_serves_again_after_15_s_of_quiet() {
    // Issue 21's case with the default settings: 15 s is past the header
    // timeout (10 s), which used to close the waiting connection, so that
    // the second POST found it broken. Client pools keep idle connections
    // 60–90 s; the keep-alive timeout (120 s) outlasts them and says so.
    let s = TestServer::start(&[]).await;
    let req = scene(30);
    let body = serde_json::to_vec(&req).unwrap();
    let expected = reference(&req);
    let mut stream = TcpStream::connect(s.addr).await.unwrap();
    let (head, first) = plan_on(&mut stream, &body).await;
    assert!(head.starts_with("http/1.1 200"), "{head}");
    assert!(head.contains("\r\nkeep-alive: timeout=120\r\n"), "{head}");
    tokio::time::sleep(Duration::from_secs(15)).await;
    let (head, again) = plan_on(&mut stream, &body).await;
    assert!(head.starts_with("http/1.1 200"), "{head}");
    assert!(zero_elapsed(&first) == expected && zero_elapsed(&again) == expected, "both answers are the CLI's");
    s.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_kept_alive_connection_outlasts_the_header_and_idle_timeouts() {
    // The long quiet of a pooled connection (issue 21: 60 s, past the
    // default idle timeout too), scaled down: header and idle timeouts of
    // 2 s, 5 s of quiet. Neither applies while the connection waits for
    // its next request; only the keep-alive timeout (default 120 s) does.
    let s = TestServer::start(&["--header-timeout-ms", "2000", "--idle-timeout-ms", "2000"]).await;
    let mut stream = TcpStream::connect(s.addr).await.unwrap();
    for round in 0..2 {
        stream
            .write_all(b"POST /v1/mobility HTTP/1.1\r\nhost: test\r\ncontent-type: application/json\r\n")
            .await
            .unwrap();
        let body = serde_json::to_vec(&support::mobility_request()).unwrap();
        stream.write_all(format!("content-length: {}\r\n\r\n", body.len()).as_bytes()).await.unwrap();
        stream.write_all(&body).await.unwrap();
        let (head, answer) = read_answer(&mut stream).await;
        assert!(head.starts_with("http/1.1 200"), "round {round}: {head}");
        assert!(serde_json::from_slice::<Value>(&answer).unwrap()["mobility"].is_array(), "round {round}");
        if round == 0 {
            tokio::time::sleep(Duration::from_secs(5)).await;
        }
    }
    s.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_request_line_that_stalls_is_closed_at_the_header_timeout() {
    let s = TestServer::start(&["--header-timeout-ms", "2000"]).await;
    // On a kept-alive connection quiet for longer than the header timeout:
    // only a timer started by the head's first bytes closes it on time.
    let mut stream = TcpStream::connect(s.addr).await.unwrap();
    stream.write_all(b"GET /healthz HTTP/1.1\r\nhost: test\r\n\r\n").await.unwrap();
    let (head, _) = read_answer(&mut stream).await;
    assert!(head.starts_with("http/1.1 200"), "{head}");
    tokio::time::sleep(Duration::from_secs(3)).await;
    stream.write_all(b"POST /v1/pl").await.unwrap();
    let after = closed_within(&mut stream, Duration::from_secs(10)).await;
    assert!(after >= Duration::from_millis(1900), "closed {after:?} after the first bytes");
    // On a new connection too.
    let mut fresh = TcpStream::connect(s.addr).await.unwrap();
    fresh.write_all(b"POST /v1/pl").await.unwrap();
    let after = closed_within(&mut fresh, Duration::from_secs(10)).await;
    assert!(after >= Duration::from_millis(1900), "closed {after:?} after the first bytes");
    s.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_idle_kept_alive_connection_is_closed_at_the_keep_alive_timeout() {
    let s = TestServer::start(&[
        "--keep-alive-timeout-ms",
        "1500",
        "--idle-timeout-ms",
        "60000",
        "--header-timeout-ms",
        "60000",
    ])
    .await;
    let mut stream = TcpStream::connect(s.addr).await.unwrap();
    stream.write_all(b"GET /healthz HTTP/1.1\r\nhost: test\r\n\r\n").await.unwrap();
    let (head, _) = read_answer(&mut stream).await;
    assert!(head.starts_with("http/1.1 200"), "{head}");
    // Whole seconds, rounded down: a client that honours it leaves first.
    assert!(head.contains("\r\nkeep-alive: timeout=1\r\n"), "{head}");
    // Kept alive, then quiet: closed by the keep-alive timeout, long before the others.
    let after = closed_within(&mut stream, Duration::from_secs(10)).await;
    assert!(after >= Duration::from_millis(1400), "closed after {after:?}");
    // An exchange that closes says nothing of keeping alive.
    let text = raw_exchange(s.addr, b"GET /healthz HTTP/1.1\r\nhost: test\r\nconnection: close\r\n\r\n").await;
    assert!(text.starts_with("HTTP/1.1 200") && !text.to_lowercase().contains("keep-alive:"), "{text}");
    s.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_trickling_body_is_408() {
    let s = TestServer::start(&["--body-timeout-ms", "300"]).await;
    let text = raw_exchange(
        s.addr,
        b"POST /v1/plan HTTP/1.1\r\nhost: test\r\ncontent-type: application/json\r\ncontent-length: 100\r\nconnection: close\r\n\r\n{\"keyframes\"",
    )
    .await;
    assert!(text.starts_with("HTTP/1.1 408"), "{text}");
    assert!(text.contains("body-timeout"), "{text}");
    s.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn long_plans_outlive_the_connection_timeouts() {
    // A plan computing longer than the header and idle timeouts is not
    // idle: held on its worker four times as long as they are.
    let body = serde_json::to_vec(&scene(6)).unwrap();
    let s = TestServer::start(&["--test-hooks", "--header-timeout-ms", "1000", "--idle-timeout-ms", "1000"]).await;
    let mut request = format!(
        "POST /v1/plan HTTP/1.1\r\nhost: test\r\ncontent-type: application/json\r\ncontent-length: {}\r\n{DELAY_HEADER}: 4000\r\nconnection: close\r\n\r\n",
        body.len()
    )
    .into_bytes();
    request.extend_from_slice(&body);
    let answer = raw_exchange(s.addr, &request).await;
    assert!(answer.starts_with("HTTP/1.1 200"), "{}", &answer[..answer.len().min(300)]);
    s.shutdown().await;
}

/// The binary with no arguments: settings from the environment twins only.
/// SIGTERM with a plan in flight (held on its worker by the delay test
/// hook): the plan completes, the process exits 0.
#[test]
fn the_binary_serves_without_arguments_and_exits_0_on_sigterm() {
    let (mut child, addr, _logs) = spawn_binary(&[
        ("VIAPOINT_WORKERS", "1"),
        ("VIAPOINT_SHUTDOWN_DRAIN_MS", "300"),
        ("VIAPOINT_TEST_HOOKS", "true"),
        // Far beyond the plan's hold, so that neither ends it.
        ("VIAPOINT_DEADLINE_MS", "300000"),
        ("VIAPOINT_SHUTDOWN_GRACE_MS", "300000"),
    ]);
    let runtime = tokio::runtime::Runtime::new().unwrap();
    let (status, text) = runtime.block_on(async {
        let service = ServiceClient::at(addr);
        let sent = Instant::now();
        let post = service.held_request("/v1/plan", &scene(4), HOLD);
        let plan = tokio::spawn(async move {
            let res = post.send().await.unwrap();
            (res.status().as_u16(), res.text().await.unwrap())
        });
        // Wait for the plan to be on the worker, then SIGTERM while it is held.
        until_busy(&service).await;
        sigterm(&child);
        assert!(sent.elapsed() < HOLD, "SIGTERM only {:?} after the plan was sent", sent.elapsed());
        plan.await.unwrap()
    });
    assert_eq!(status, 200, "the plan in flight completes");
    assert!(zero_elapsed(&text) == reference(&scene(4)));
    let exit = child.wait().unwrap();
    assert_eq!(exit.code(), Some(0), "graceful shutdown exits 0");
}

/// Waits until the process `pid` has taken SIGTERM off its pending set:
/// `kill` returns when the signal is queued, and a thread of the process
/// takes it (running its handler) only when the kernel next schedules one.
fn until_taken(pid: u32) {
    let started = std::time::Instant::now();
    loop {
        let status = std::fs::read_to_string(format!("/proc/{pid}/status")).unwrap_or_default();
        let pending = |field: &str| {
            status
                .lines()
                .find_map(|l| l.strip_prefix(field))
                .and_then(|v| u64::from_str_radix(v.trim(), 16).ok())
                .is_some_and(|mask| mask & (1 << (15 - 1)) != 0)
        };
        if !pending("ShdPnd:") && !pending("SigPnd:") {
            return;
        }
        assert!(started.elapsed() < Duration::from_secs(10), "SIGTERM still pending after 10 s");
        std::thread::sleep(Duration::from_millis(1));
    }
}

/// `/readyz` asked as soon as the process has taken SIGTERM, on a
/// connection already open: 503 every time, never the 200 that a check
/// racing the runtime's signal task used to get (the signal handler itself
/// marks the service draining). Ten processes, each asked once. (Asked as
/// soon as `kill` returns, the check can still be answered before any
/// thread of a busy machine's process has taken the signal.)
#[test]
fn readiness_is_503_for_a_check_sent_right_after_sigterm() {
    let runtime = tokio::runtime::Runtime::new().unwrap();
    for round in 0..10 {
        let (mut child, addr, _logs) = spawn_binary(&[("VIAPOINT_SHUTDOWN_DRAIN_MS", "300")]);
        let status = runtime.block_on(async {
            let mut stream = TcpStream::connect(addr).await.unwrap();
            let ask = b"GET /readyz HTTP/1.1\r\nhost: t\r\n\r\n";
            stream.write_all(ask).await.unwrap();
            let (first, _) = read_answer(&mut stream).await;
            assert!(first.starts_with("http/1.1 200"), "ready before the signal: {first}");
            sigterm(&child);
            until_taken(child.id());
            stream.write_all(ask).await.unwrap();
            read_answer(&mut stream).await.0
        });
        assert!(status.starts_with("http/1.1 503"), "round {round}: /readyz right after SIGTERM answered {status}");
        assert_eq!(child.wait().unwrap().code(), Some(0));
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn readiness_fails_first_while_the_listener_still_serves() {
    let mut s = TestServer::start(&["--shutdown-drain-ms", "3000", "--shutdown-grace-ms", "2000"]).await;
    assert_eq!(s.get("/readyz").await.status(), 200);
    let signalled = Instant::now();
    let stopped = s.begin_shutdown();
    let res = until_not_ready(&s).await;
    assert_eq!(res.status(), 503, "not ready once shutdown began");
    assert_eq!(res.headers()["content-type"], "application/problem+json");
    // New connections are still accepted and served during the drain.
    let text = raw_exchange(s.addr, b"GET /healthz HTTP/1.1\r\nhost: t\r\nconnection: close\r\n\r\n").await;
    assert!(text.starts_with("HTTP/1.1 200"), "{text}");
    // (A mobility request: work on the pool, quick even on a loaded machine.)
    let res = s.post_json("/v1/mobility", &support::mobility_request()).await;
    assert_eq!(res.status(), 200, "work is still served during the drain");
    // Then the listener closes, not before the drain is over.
    until_refused(s.addr).await;
    assert!(signalled.elapsed() >= Duration::from_millis(3000), "closed {:?} after the signal", signalled.elapsed());
    tokio::time::timeout(Duration::from_secs(10), stopped).await.expect("run returns").unwrap();
}

/// One worker, three queued: four plans admitted in order — the first
/// computing (held `holds[0]`), then three queued behind it, each held its
/// own time once it has the worker — then shutdown with grace `grace_ms`.
/// Returns each request's status and answer, in the order sent.
async fn shutdown_with_four_admitted(grace_ms: u64, holds: [Duration; 4]) -> Vec<(u16, String)> {
    let grace = grace_ms.to_string();
    let mut s =
        TestServer::start(&["--test-hooks", "--workers", "1", "--queue", "3", "--shutdown-grace-ms", &grace]).await;
    let mut sent = Vec::new();
    for (i, hold) in holds.into_iter().enumerate() {
        let post = s.held_request("/v1/plan", &scene(20 + i), hold);
        sent.push(tokio::spawn(async move {
            let res = post.send().await.map_err(|e| e.to_string())?;
            let status = res.status().as_u16();
            Ok::<_, String>((status, res.text().await.map_err(|e| e.to_string())?))
        }));
        // In order: the first on the worker, the others queued behind it.
        if i == 0 {
            until_busy(&s).await;
        } else {
            until_queued(&s, i as u64).await;
        }
    }
    let stopped = s.begin_shutdown();
    let mut answers = Vec::new();
    for (i, a) in sent.into_iter().enumerate() {
        // An answer at all is one sent before the grace period's end, when
        // the connections still open are closed.
        let answer = a.await.unwrap();
        answers.push(answer.unwrap_or_else(|e| panic!("grace {grace_ms} ms: admitted request {i} got no answer: {e}")));
    }
    tokio::time::timeout(Duration::from_secs(10), stopped).await.expect("run returns").unwrap();
    answers
}

/// Whether an answer is a plan cut short by its deadline.
fn cut_short((status, text): &(u16, String)) -> bool {
    let Ok(plan) = serde_json::from_str::<Value>(text) else { return false };
    let deadline = plan["unresolved"].as_array().is_some_and(|u| u.iter().any(|u| u["reason"] == "deadline"));
    *status == 200 && plan["status"] == "unresolved" && deadline
}

/// Whether an answer is the 503 of a request the shutdown could not wait for.
fn shut_out((status, text): &(u16, String)) -> bool {
    let problem: Value = serde_json::from_str(text).unwrap_or(Value::Null);
    *status == 503 && problem["type"] == "https://viapoint.dev/problems/shutting-down"
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn every_admitted_request_is_answered_before_the_grace_ends() {
    // The first plan is held HOLD, so that the other three queue behind it.
    let (short, long) = (Duration::from_millis(300), Duration::from_secs(600));
    // A grace far longer than the four plans' holds: every one is planned.
    let answers = shutdown_with_four_admitted(20_000, [HOLD, short, short, short]).await;
    for (i, (status, text)) in answers.iter().enumerate() {
        assert_eq!(*status, 200, "grace 20 s, plan {i}: {text}");
        assert!(zero_elapsed(text) == reference(&scene(20 + i)), "plan {i} differs from the CLI's answer");
    }
    // A grace the plan in flight fits in (8 s: its cutoff is 6 s after the
    // signal, its answer-by moment 7 s), the next ones held far past it:
    // the first is planned; the second, started after the signal, has the
    // cutoff as its deadline, so its hold ends there and it is cut short
    // (or, had it started before the signal, it is a 503); the last two
    // start after the cutoff, or never, and are 503s.
    let answers = shutdown_with_four_admitted(8000, [HOLD, long, long, long]).await;
    assert_eq!(answers[0].0, 200, "grace 8 s: {}", answers[0].1);
    assert!(zero_elapsed(&answers[0].1) == reference(&scene(20)), "the plan in flight differs from the CLI's");
    assert!(cut_short(&answers[1]) || shut_out(&answers[1]), "grace 8 s: {answers:?}");
    assert!(shut_out(&answers[2]) && shut_out(&answers[3]), "grace 8 s: {answers:?}");
    // A grace far shorter than the plan in flight: nothing is planned, every
    // request is answered 503 in time.
    let answers = shutdown_with_four_admitted(1000, [long; 4]).await;
    assert!(answers.iter().all(shut_out), "grace 1 s: {answers:?}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_plan_started_during_the_drain_answers_deadline_within_the_grace() {
    // Drain 2 s (time enough to send the plan in), grace 3 s: the margin is
    // 0.6 s, the plans' cutoff 3.8 s after the signal, the answer-by moment
    // 4.4 s, the end 5 s.
    let mut s =
        TestServer::start(&["--test-hooks", "--shutdown-drain-ms", "2000", "--shutdown-grace-ms", "3000"]).await;
    // Held far past the grace, and the default 10 s deadline too: only the
    // cutoff, its deadline since shutdown began, ends the hold in time; a
    // plan still held at the answer-by moment would be a 503.
    let stopped = s.begin_shutdown();
    // Sent once the service has seen the signal, so that the plan starts
    // after it.
    assert_eq!(until_not_ready(&s).await.status(), 503);
    let res = s.held_request("/v1/plan", &scene(8), Duration::from_secs(600)).send().await.unwrap();
    let answer = (res.status().as_u16(), res.text().await.unwrap());
    assert!(cut_short(&answer), "{answer:?}");
    tokio::time::timeout(Duration::from_secs(10), stopped).await.expect("run returns").unwrap();
}
