//! Start-up, connection timeouts and graceful shutdown: the binary starts
//! with no arguments (settings from the environment), exits 0 on SIGTERM
//! after finishing the plan in flight; readiness fails first while the
//! listener still serves; every admitted request is answered before the
//! grace period ends, whatever its length; slow clients cannot hold a
//! connection; long plans are not mistaken for idleness.

use crate::support;

use crate::support::{
    raw_exchange, reference, scene_taking, slow_scene, time_to_plan, until_busy, zero_elapsed, ServiceClient,
    TestServer,
};
use serde_json::Value;
use std::io::BufRead;
use std::time::{Duration, Instant};
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::TcpStream;
use tower::ServiceExt;
use viapoint::service::{app, Settings};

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
    // Deadline and grace far beyond the plan, so a loaded machine cannot trip them.
    let mut s =
        TestServer::start(&["--workers", "1", "--deadline-ms", "300000", "--shutdown-grace-ms", "300000"]).await;
    let slow = slow_scene();
    let expected = reference(&slow);
    let post = s.json_request("/v1/plan", &slow);
    let in_flight = tokio::spawn(async move {
        let res = post.send().await.unwrap();
        (res.status().as_u16(), res.text().await.unwrap())
    });
    until_busy(&s).await;
    let stopped = s.begin_shutdown();
    // New connections are refused once shutdown began.
    tokio::time::sleep(Duration::from_millis(50)).await;
    assert!(TcpStream::connect(s.addr).await.is_err(), "the listener is closed");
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
    let mut s = TestServer::start(&["--workers", "1", "--shutdown-grace-ms", "100"]).await;
    let _in_flight = tokio::spawn(s.json_request("/v1/plan", &slow_scene()).send());
    until_busy(&s).await;
    let started = Instant::now();
    tokio::time::timeout(Duration::from_secs(5), s.begin_shutdown())
        .await
        .expect("run returns after the grace period")
        .unwrap();
    assert!(started.elapsed() < Duration::from_secs(1), "{:?}", started.elapsed());
}

#[tokio::test]
async fn readiness_turns_503_while_draining() {
    // The router alone, without a socket.
    let settings = Settings::from_args(["viapoint"]).unwrap();
    let state = app::AppState::new(&settings);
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

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_idle_connection_is_closed() {
    let s = TestServer::start(&["--idle-timeout-ms", "300", "--header-timeout-ms", "60000"]).await;
    let mut stream = TcpStream::connect(s.addr).await.unwrap();
    stream.write_all(b"GET /healthz HTTP/1.1\r\nhost: test\r\n\r\n").await.unwrap();
    let mut buf = vec![0u8; 4096];
    let n = stream.read(&mut buf).await.unwrap();
    assert!(String::from_utf8_lossy(&buf[..n]).starts_with("HTTP/1.1 200"));
    // Kept alive, then idle: closed by the idle timeout, long before the header timeout.
    let after = closed_within(&mut stream, Duration::from_secs(5)).await;
    assert!(after >= Duration::from_millis(200), "closed after {after:?}");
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
    // idle. The timeouts are a quarter of what the plan takes on this
    // build, so the test holds in debug and release alike.
    let body = serde_json::to_vec(&slow_scene()).unwrap();
    let quarter = (time_to_plan(&slow_scene()) / 4).max(Duration::from_millis(10)).as_millis().to_string();
    let s = TestServer::start(&["--header-timeout-ms", &quarter, "--idle-timeout-ms", &quarter]).await;
    let mut request = format!(
        "POST /v1/plan HTTP/1.1\r\nhost: test\r\ncontent-type: application/json\r\ncontent-length: {}\r\nconnection: close\r\n\r\n",
        body.len()
    )
    .into_bytes();
    request.extend_from_slice(&body);
    let answer = raw_exchange(s.addr, &request).await;
    assert!(answer.starts_with("HTTP/1.1 200"), "{}", &answer[..answer.len().min(300)]);
    s.shutdown().await;
}

/// The binary with no arguments: settings from the environment twins only.
/// SIGTERM with a plan in flight: the plan completes, the process exits 0.
#[test]
fn the_binary_serves_without_arguments_and_exits_0_on_sigterm() {
    let mut child = std::process::Command::new(env!("CARGO_BIN_EXE_viapoint"))
        .env("VIAPOINT_BIND", "127.0.0.1:0")
        .env("VIAPOINT_LOG_FORMAT", "json")
        .env("VIAPOINT_WORKERS", "1")
        .env("VIAPOINT_SHUTDOWN_DRAIN_MS", "300")
        // Far beyond the plan, so a loaded machine cannot trip them.
        .env("VIAPOINT_DEADLINE_MS", "300000")
        .env("VIAPOINT_SHUTDOWN_GRACE_MS", "300000")
        .stderr(std::process::Stdio::piped())
        .stdout(std::process::Stdio::null())
        .spawn()
        .expect("the binary starts");
    let stderr = child.stderr.take().unwrap();
    let (tx, rx) = std::sync::mpsc::channel::<Value>();
    // Drain stderr for the child's whole life so it never blocks on a full pipe.
    std::thread::spawn(move || {
        for line in std::io::BufReader::new(stderr).lines().map_while(Result::ok) {
            if let Ok(v) = serde_json::from_str::<Value>(&line) {
                let _ = tx.send(v);
            }
        }
    });
    let addr = loop {
        let v = rx.recv_timeout(Duration::from_secs(30)).expect("a 'listening' log line");
        if v["fields"]["message"] == "listening" {
            break v["fields"]["addr"].as_str().unwrap().parse().expect("a socket address");
        }
    };
    let runtime = tokio::runtime::Runtime::new().unwrap();
    let (status, text) = runtime.block_on(async {
        let service = ServiceClient::at(addr);
        let post = service.json_request("/v1/plan", &slow_scene());
        let plan = tokio::spawn(async move {
            let res = post.send().await.unwrap();
            (res.status().as_u16(), res.text().await.unwrap())
        });
        // Wait for the plan to be on the worker, then SIGTERM.
        until_busy(&service).await;
        let killed = std::process::Command::new("kill").args(["-TERM", &child.id().to_string()]).status().unwrap();
        assert!(killed.success());
        plan.await.unwrap()
    });
    assert_eq!(status, 200, "the plan in flight completes");
    assert!(zero_elapsed(&text) == reference(&slow_scene()));
    let exit = child.wait().unwrap();
    assert_eq!(exit.code(), Some(0), "graceful shutdown exits 0");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn readiness_fails_first_while_the_listener_still_serves() {
    let mut s = TestServer::start(&["--shutdown-drain-ms", "3000", "--shutdown-grace-ms", "2000"]).await;
    assert_eq!(s.get("/readyz").await.status(), 200);
    let signalled = Instant::now();
    let stopped = s.begin_shutdown();
    tokio::time::sleep(Duration::from_millis(50)).await;
    let res = s.get("/readyz").await;
    assert_eq!(res.status(), 503, "not ready at once");
    assert_eq!(res.headers()["content-type"], "application/problem+json");
    // New connections are still accepted and served during the drain.
    let text = raw_exchange(s.addr, b"GET /healthz HTTP/1.1\r\nhost: t\r\nconnection: close\r\n\r\n").await;
    assert!(text.starts_with("HTTP/1.1 200"), "{text}");
    // (A mobility request: work on the pool, quick even on a loaded machine.)
    let res = s.post_json("/v1/mobility", &support::mobility_request()).await;
    assert_eq!(res.status(), 200, "work is still served during the drain");
    assert!(signalled.elapsed() < Duration::from_millis(3000), "the checks ran within the drain");
    // Then the listener closes.
    tokio::time::sleep(Duration::from_millis(3000).saturating_sub(signalled.elapsed()) + Duration::from_millis(300))
        .await;
    assert!(TcpStream::connect(s.addr).await.is_err(), "the listener is closed after the drain");
    tokio::time::timeout(Duration::from_secs(5), stopped).await.expect("run returns").unwrap();
}

/// One worker, three queued: four plans of `scene` admitted, then shutdown with
/// grace `grace_ms`. Returns each request's status and when it was
/// answered, from the signal.
async fn shutdown_with_four_admitted(grace_ms: u64, scene: &Value) -> Vec<(u16, Value, Duration)> {
    let grace = grace_ms.to_string();
    let mut s = TestServer::start(&["--workers", "1", "--queue", "3", "--shutdown-grace-ms", &grace]).await;
    let (tx, mut rx) = tokio::sync::mpsc::unbounded_channel();
    for _ in 0..4 {
        let post = s.json_request("/v1/plan", scene);
        let tx = tx.clone();
        tokio::spawn(async move {
            let answer = match post.send().await {
                Ok(res) => {
                    let status = res.status().as_u16();
                    let at = Instant::now();
                    let body: Value = res.json().await.unwrap_or(Value::Null);
                    Ok((status, body, at))
                }
                Err(e) => Err(e.to_string()),
            };
            let _ = tx.send(answer);
        });
    }
    drop(tx);
    until_busy(&s).await;
    // The other three are admitted (queued) once the queue gauge says so.
    let started = Instant::now();
    loop {
        let m = s.get("/metrics").await.text().await.unwrap();
        if m.contains("viapoint_pool_queue_depth 3") {
            break;
        }
        assert!(started.elapsed() < Duration::from_secs(30), "three requests never queued:\n{m}");
        tokio::time::sleep(Duration::from_millis(5)).await;
    }
    let signalled = Instant::now();
    let stopped = s.begin_shutdown();
    let mut answers = Vec::new();
    while let Some(a) = rx.recv().await {
        let (status, body, at) =
            a.unwrap_or_else(|e| panic!("grace {grace_ms} ms: an admitted request got no answer: {e}"));
        answers.push((status, body, at - signalled));
    }
    tokio::time::timeout(Duration::from_secs(10), stopped).await.expect("run returns").unwrap();
    answers
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn every_admitted_request_is_answered_before_the_grace_ends() {
    // A plan long enough that 50 ms is far less than one in any build.
    let (work, full) = scene_taking(Duration::from_millis(150));
    // Four plans, one plan, far less than one (capped, so a loaded machine
    // does not make the test long).
    let full_ms = full.as_millis() as u64;
    // Longest first: a shorter one leaves its abandoned plan computing.
    let graces = [(full_ms * 4).clamp(1000, 8000), full_ms.clamp(300, 3000), 50];
    for grace_ms in graces {
        let answers = shutdown_with_four_admitted(grace_ms, &work).await;
        let summary: Vec<(u16, Duration)> = answers.iter().map(|a| (a.0, a.2)).collect();
        eprintln!("grace {grace_ms} ms, one plan {full:?}: (status, answered after the signal) {summary:?}");
        assert_eq!(answers.len(), 4, "grace {grace_ms} ms");
        for (status, body, at) in &answers {
            match status {
                200 => assert!(body["status"] == "collision_free" || body["status"] == "unresolved", "{body}"),
                503 => assert_eq!(body["type"], "https://viapoint.dev/problems/shutting-down", "{body}"),
                other => panic!("grace {grace_ms} ms: status {other}: {body}"),
            }
            // An answer at all proves it left before the connections were
            // closed; the bound allows for the client's own delivery delay.
            assert!(
                *at <= Duration::from_millis(grace_ms + 500),
                "grace {grace_ms} ms: answered {at:?} after the signal, past the grace period"
            );
        }
        let ok = answers.iter().filter(|a| a.0 == 200).count();
        if grace_ms < full_ms / 2 {
            assert_eq!(ok, 0, "no plan fits in {grace_ms} ms on this build ({full:?})");
        } else if grace_ms >= 3 * full_ms {
            assert!(ok >= 1, "grace {grace_ms} ms: the plan in flight ({full:?}) finished: {answers:?}");
        }
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_plan_started_during_the_drain_answers_deadline_within_the_grace() {
    let (work, full) = scene_taking(Duration::from_millis(1200));
    // The plan's deadline becomes the cutoff, drain + grace - 2 margins =
    // drain + 0.6 grace: a third of what it needs, at least 150 ms of grace.
    let drain_ms = 100u64;
    let grace_ms = ((full.as_millis() as u64 / 3).saturating_sub(drain_ms) * 5 / 3).max(150);
    let (drain, grace) = (drain_ms.to_string(), grace_ms.to_string());
    let mut s = TestServer::start(&["--shutdown-drain-ms", &drain, "--shutdown-grace-ms", &grace]).await;
    let post = s.json_request("/v1/plan", &work);
    let signalled = Instant::now();
    let stopped = s.begin_shutdown();
    let res = post.send().await.unwrap();
    let at = signalled.elapsed();
    assert_eq!(res.status(), 200);
    let plan: Value = res.json().await.unwrap();
    assert_eq!(plan["status"], "unresolved", "{}", plan["unresolved"]);
    assert!(plan["unresolved"].as_array().unwrap().iter().any(|u| u["reason"] == "deadline"), "{}", plan["unresolved"]);
    assert!(at < Duration::from_millis(drain_ms + grace_ms), "answered {at:?} after the signal ({full:?} to plan)");
    tokio::time::timeout(Duration::from_secs(10), stopped).await.expect("run returns").unwrap();
}
