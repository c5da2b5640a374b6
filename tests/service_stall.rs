//! A client that posts a big batch and never reads its answer stalls only
//! that answer: other clients' plans and batches are answered meanwhile,
//! the process's RSS stays within the bound of docs/service.md "Memory",
//! and once the client reads, its answer arrives whole and in order.
//!
//! One test per file: the peak RSS is the whole process's (server and
//! client alike, as in service_memory.rs).

// The process's peak RSS is this test's alone: it is a binary of its own,
// with the shared support of `tests/it/` of which it uses a part (the main
// binary, which uses all of it, is where unused helpers are caught).
#[path = "memory/rss.rs"]
mod rss;
#[allow(dead_code, unused_imports)]
#[path = "it/support/mod.rs"]
mod support;

use rss::{rss_and_peak, MIB};
use std::time::{Duration, Instant};
use support::{reference, scene, zero_elapsed, TestServer};
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use viapoint::api::Engine;

/// The body of a chunked HTTP/1.1 answer, and its head.
fn dechunk(raw: &[u8]) -> (String, Vec<u8>) {
    let split = raw.windows(4).position(|w| w == b"\r\n\r\n").expect("a head") + 4;
    let head = String::from_utf8_lossy(&raw[..split]).into_owned();
    let (mut rest, mut body) = (&raw[split..], Vec::new());
    loop {
        let eol = rest.windows(2).position(|w| w == b"\r\n").expect("a chunk size line");
        let size = usize::from_str_radix(std::str::from_utf8(&rest[..eol]).unwrap().trim(), 16).unwrap();
        rest = &rest[eol + 2..];
        if size == 0 {
            return (head, body);
        }
        body.extend_from_slice(&rest[..size]);
        rest = &rest[size + 2..];
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_client_that_never_reads_stalls_only_its_own_answer() {
    let s = TestServer::start(&["--workers", "2", "--deadline-ms", "120000", "--idle-timeout-ms", "300000"]).await;
    // 12 scenes baked at 1 kHz, about 830 KB of answer each: a 10 MB
    // answer, far more than the sockets' buffers can take.
    const ITEMS: usize = 12;
    let item = serde_json::json!({
        "keyframes": [
            { "time": 0, "pose": { "r_shoulder": [0, 10, 0], "r_elbow": [10, 0] } },
            { "time": 1, "pose": { "r_shoulder": [90, 10, 0], "r_elbow": [0, 0] } }
        ],
        "options": { "output_rate_hz": 1000 }
    })
    .to_string();
    let body = format!("{{\"requests\":[{}]}}", [item.as_str(); ITEMS].join(","));
    let one = zero_elapsed(&serde_json::to_string(&Engine::default().plan_item(item.as_bytes())).unwrap());
    let want = format!("{{\"results\":[{}]}}", [one.as_str(); ITEMS].join(","));
    assert!(want.len() > 9_000_000, "{}", want.len());

    tokio::time::sleep(Duration::from_millis(100)).await;
    let reset = std::fs::write("/proc/self/clear_refs", "5").is_ok();
    let (before, peak_before) = rss_and_peak();

    // The client that does not read: a small receive window, the request
    // written, then nothing read.
    let socket = tokio::net::TcpSocket::new_v4().unwrap();
    socket.set_recv_buffer_size(4096).unwrap();
    let mut stalled = socket.connect(s.addr).await.unwrap();
    let head = format!(
        "POST /v1/plan/batch HTTP/1.1\r\nhost: t\r\ncontent-type: application/json\r\ncontent-length: {}\r\n\
         connection: close\r\n\r\n",
        body.len()
    );
    stalled.write_all(head.as_bytes()).await.unwrap();
    stalled.write_all(body.as_bytes()).await.unwrap();

    // Meanwhile another client's plans and a batch are answered, each the
    // CLI's answer. They queue behind the big batch's items (first come,
    // first served), so by the last of them those are planned too, and
    // their answer waits for its reader.
    let started = Instant::now();
    for i in 0..4 {
        let res = s.post_json("/v1/plan", &scene(i)).await;
        assert_eq!(res.status().as_u16(), 200);
        assert!(zero_elapsed(&res.text().await.unwrap()) == reference(&scene(i)), "plan {i} differs from the CLI's");
    }
    let small = serde_json::json!({ "requests": [scene(4), scene(5)] });
    let res = s.post_json("/v1/plan/batch", &small).await;
    assert_eq!(res.status().as_u16(), 200);
    let answer: serde_json::Value = serde_json::from_str(&res.text().await.unwrap()).unwrap();
    assert_eq!(answer["results"].as_array().map(Vec::len), Some(2));
    assert!(answer["results"].as_array().unwrap().iter().all(|r| r.get("plan").is_some()), "{answer}");
    let others = started.elapsed();
    // The stalled answer occupies no worker.
    let idle = Instant::now();
    while s.busy().await > 0 {
        assert!(idle.elapsed() < Duration::from_secs(60), "a worker stays busy");
        tokio::time::sleep(Duration::from_millis(20)).await;
    }

    let (_, peak) = rss_and_peak();
    let base = if reset { before } else { before.max(peak_before) };
    let grew = peak.saturating_sub(base);
    // docs/service.md "Memory": the budget, one item's working set per
    // worker, and the allocator's and runtime's slack.
    let bound = 128 * MIB + 2 * 8 * MIB + 32 * MIB;
    eprintln!(
        "other client answered in {others:?}; RSS before {} MiB, peak {} MiB: grew {} MiB (a {} MiB answer \
         held); bound {} MiB",
        base / MIB,
        peak / MIB,
        grew / MIB,
        want.len() as u64 / MIB,
        bound / MIB
    );
    assert!(grew <= bound, "peak RSS grew {} MiB, over the bound of {} MiB", grew / MIB, bound / MIB);

    // Now read: the whole answer, in order, as if it had never stalled.
    let mut raw = Vec::new();
    let read = tokio::time::timeout(Duration::from_secs(120), stalled.read_to_end(&mut raw)).await;
    assert!(read.is_ok(), "the stalled answer did not finish once read");
    let (head, body) = dechunk(&raw);
    assert!(head.starts_with("HTTP/1.1 200"), "{head}");
    assert!(zero_elapsed(&String::from_utf8(body).unwrap()) == want, "the stalled answer differs");
    s.shutdown().await;
}
