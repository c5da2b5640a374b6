//! Compression over a real socket, both ways. Answers: a JSON plan answer
//! asked for with `Accept-Encoding: gzip`, `br` or `zstd` comes back so
//! encoded and decodes to the very answer sent without it; a client that
//! accepts none gets it as it was; the streamed batch is compressed and
//! still arrives item by item; what would barely shrink — gRPC-Web, a glTF
//! file, a tiny answer — is never compressed. Requests: a body sent with
//! `Content-Encoding: gzip`, `br` or `zstd` is inflated and planned like
//! the plain one; other codings are a 415, a body that does not inflate a
//! 400; the limit counts the inflated bytes, and a bomb — 100 MiB of zeros
//! in about 100 KB of gzip, far less of br and zstd — is a 413 that costs
//! the service's process (the binary, its memory measured) no more than the
//! limit per body.

use crate::support::{
    example, example_value, expect_problem, mobility_request, reference, scene, sigterm, spawn_binary, zero_elapsed,
    ServiceClient, TestServer, DELAY_HEADER,
};
use serde_json::{json, Value};
use std::time::{Duration, Instant};
use tokio::io::AsyncWriteExt;
use viapoint::api::Engine;

/// The codings offered both ways.
pub const CODINGS: [&str; 3] = ["gzip", "br", "zstd"];

/// `bytes` encoded in `coding`.
pub async fn encode(coding: &str, bytes: &[u8]) -> Vec<u8> {
    use async_compression::tokio::write::{BrotliEncoder, GzipEncoder, ZstdEncoder};
    async fn run<W: tokio::io::AsyncWrite + Unpin>(mut w: W, bytes: &[u8]) -> W {
        w.write_all(bytes).await.unwrap();
        w.shutdown().await.unwrap();
        w
    }
    match coding {
        "gzip" => run(GzipEncoder::new(Vec::new()), bytes).await.into_inner(),
        "br" => run(BrotliEncoder::new(Vec::new()), bytes).await.into_inner(),
        "zstd" => run(ZstdEncoder::new(Vec::new()), bytes).await.into_inner(),
        other => panic!("no coding {other}"),
    }
}

/// A decoder of `coding` fed piece by piece: what the pieces so far decode to.
enum Inflater {
    Gzip(async_compression::tokio::write::GzipDecoder<Vec<u8>>),
    Br(async_compression::tokio::write::BrotliDecoder<Vec<u8>>),
    Zstd(async_compression::tokio::write::ZstdDecoder<Vec<u8>>),
}

impl Inflater {
    fn new(coding: &str) -> Self {
        use async_compression::tokio::write::{BrotliDecoder, GzipDecoder, ZstdDecoder};
        match coding {
            "gzip" => Inflater::Gzip(GzipDecoder::new(Vec::new())),
            "br" => Inflater::Br(BrotliDecoder::new(Vec::new())),
            "zstd" => Inflater::Zstd(ZstdDecoder::new(Vec::new())),
            other => panic!("no coding {other}"),
        }
    }

    /// Feeds `piece`; returns everything decoded so far.
    async fn feed(&mut self, piece: &[u8]) -> &[u8] {
        async fn step<W: tokio::io::AsyncWrite + Unpin>(w: &mut W, piece: &[u8]) {
            w.write_all(piece).await.unwrap();
            w.flush().await.unwrap();
        }
        match self {
            Inflater::Gzip(d) => {
                step(d, piece).await;
                d.get_ref()
            }
            Inflater::Br(d) => {
                step(d, piece).await;
                d.get_ref()
            }
            Inflater::Zstd(d) => {
                step(d, piece).await;
                d.get_ref()
            }
        }
    }

    /// Ends the stream (checking it is whole) and returns its text.
    async fn finish(self) -> String {
        String::from_utf8(self.finish_bytes().await).expect("UTF-8 text")
    }

    /// Ends the stream (checking it is whole) and returns its bytes.
    async fn finish_bytes(self) -> Vec<u8> {
        match self {
            Inflater::Gzip(mut d) => {
                d.shutdown().await.unwrap();
                d.into_inner()
            }
            Inflater::Br(mut d) => {
                d.shutdown().await.unwrap();
                d.into_inner()
            }
            Inflater::Zstd(mut d) => {
                d.shutdown().await.unwrap();
                d.into_inner()
            }
        }
    }
}

/// `bytes` decoded from `coding`, as text.
async fn decode(coding: &str, bytes: &[u8]) -> String {
    let mut d = Inflater::new(coding);
    d.feed(bytes).await;
    d.finish().await
}

/// `bytes` decoded from `coding`.
async fn decode_bytes(coding: &str, bytes: &[u8]) -> Vec<u8> {
    let mut d = Inflater::new(coding);
    d.feed(bytes).await;
    d.finish_bytes().await
}

fn header<'a>(res: &'a reqwest::Response, name: &str) -> Vec<&'a str> {
    res.headers().get_all(name).iter().map(|v| v.to_str().unwrap()).collect()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_plan_answer_is_encoded_as_the_client_accepts() {
    let s = TestServer::start(&[]).await;
    let req = example_value("cy_right");
    let plain = s.json_request("/v1/plan", &req).send().await.unwrap();
    assert_eq!(plain.status(), 200);
    assert!(header(&plain, "content-encoding").is_empty(), "no Accept-Encoding, no compression");
    let plain = plain.text().await.unwrap();
    assert!(zero_elapsed(&plain) == reference(&req), "the plain answer is the CLI's");

    // Each coding alone, and the preferred one of several: the highest
    // quality, then zstd over br over gzip.
    for (accept, coding) in [
        ("gzip", "gzip"),
        ("br", "br"),
        ("zstd", "zstd"),
        ("gzip, br;q=0.5", "gzip"),
        ("gzip;q=0.2, br;q=0.9", "br"),
        ("gzip, br, zstd", "zstd"),
        ("deflate, gzip", "gzip"),
    ] {
        let res = s.json_request("/v1/plan", &req).header("accept-encoding", accept).send().await.unwrap();
        assert_eq!(res.status(), 200);
        assert_eq!(header(&res, "content-encoding"), [coding], "{accept}");
        assert_eq!(header(&res, "content-type"), ["application/json"]);
        let vary = header(&res, "vary").join(",");
        assert!(vary.contains("accept") && vary.contains("accept-encoding"), "{vary}");
        let encoded = res.bytes().await.unwrap();
        let decoded = decode(coding, &encoded).await;
        assert!(zero_elapsed(&decoded) == zero_elapsed(&plain), "{accept}: the decoded answer is the plain one");
        assert!(encoded.len() * 4 < decoded.len(), "{accept}: {} bytes encoded to {}", decoded.len(), encoded.len());
    }

    // Encodings the service does not offer, or every one refused: as it was.
    for accept in ["deflate", "compress", "gzip;q=0, br;q=0, zstd;q=0", "identity"] {
        let res = s.json_request("/v1/plan", &req).header("accept-encoding", accept).send().await.unwrap();
        assert!(header(&res, "content-encoding").is_empty(), "{accept}");
        assert!(zero_elapsed(&res.text().await.unwrap()) == zero_elapsed(&plain), "{accept}");
    }
    s.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn bvh_and_gltf_are_compressed_and_grpc_web_and_tiny_answers_are_not() {
    let s = TestServer::start(&[]).await;
    let req = example_value("cy_right");
    // A BVH file is text: compressed.
    let bvh = |coding: Option<&str>| {
        let mut r = s.json_request("/v1/plan", &req).header("accept", "application/x-bvh");
        if let Some(c) = coding {
            r = r.header("accept-encoding", c);
        }
        r.send()
    };
    let plain = bvh(None).await.unwrap().text().await.unwrap();
    assert!(plain.starts_with("HIERARCHY"));
    let res = bvh(Some("zstd")).await.unwrap();
    assert_eq!(res.status(), 200);
    assert_eq!(header(&res, "content-encoding"), ["zstd"]);
    assert_eq!(decode("zstd", &res.bytes().await.unwrap()).await, plain);

    // A glTF file: compressed too, and whole once decoded (its header's
    // length is the file's).
    for coding in ["gzip", "br", "zstd"] {
        let res = s
            .json_request("/v1/plan", &req)
            .header("accept", "model/gltf-binary")
            .header("accept-encoding", coding)
            .send()
            .await
            .unwrap();
        assert_eq!(res.status(), 200);
        assert_eq!(header(&res, "content-encoding"), [coding]);
        let sent = res.bytes().await.unwrap();
        let glb = decode_bytes(coding, &sent).await;
        assert_eq!(&glb[..4], b"glTF", "{coding}");
        assert_eq!(u32::from_le_bytes(glb[8..12].try_into().unwrap()) as usize, glb.len(), "{coding}");
        assert!(sent.len() * 2 < glb.len(), "{coding}: {} bytes sent for {}", sent.len(), glb.len());
    }

    // Tiny answers gain nothing.
    let res = s.client.get(s.url("/healthz")).header("accept-encoding", "gzip").send().await.unwrap();
    assert!(header(&res, "content-encoding").is_empty());

    // gRPC-Web (HTTP/1.1, the gRPC router): an empty ListSkeletons message,
    // answered in gRPC-Web frames, not compressed.
    let res = s
        .client
        .post(s.url("/viapoint.v1.Planner/ListSkeletons"))
        .header("content-type", "application/grpc-web+proto")
        .header("accept-encoding", "gzip, br, zstd")
        .body(vec![0u8; 5])
        .send()
        .await
        .unwrap();
    assert_eq!(res.status(), 200);
    assert!(header(&res, "content-encoding").is_empty());
    let body = res.bytes().await.unwrap();
    assert_eq!(body[0], 0, "a gRPC-Web data frame first");
    s.shutdown().await;
}

/// The batch answer of `items`, gathered whole from each planned alone.
fn gathered(items: &[String]) -> String {
    let engine = Engine::default();
    let answers: Vec<String> =
        items.iter().map(|i| serde_json::to_string(&engine.plan_item(i.as_bytes())).unwrap()).collect();
    zero_elapsed(&format!("{{\"results\":[{}]}}", answers.join(",")))
}

/// A batch of three whose item 1 is held `delay` on its worker, asked for
/// in `coding`: item 0 and its comma decode from what arrived well before
/// item 1 is done, and the whole decodes to the gathered answer.
async fn streams_compressed(coding: &'static str, delay: Duration) {
    let s = TestServer::start(&["--test-hooks", "--workers", "2", "--deadline-ms", "120000"]).await;
    let items: Vec<String> = (1..=3).map(|i| scene(i).to_string()).collect();
    let want = gathered(&items);
    let item0_end = want.find(r#"},{"plan""#).expect("two plans") + 2;
    let by = delay * 4 / 5;
    let started = Instant::now();
    let mut res = s
        .client
        .post(s.url("/v1/plan/batch"))
        .header("content-type", "application/json")
        .header("accept-encoding", coding)
        .header(DELAY_HEADER, format!("1:{}", delay.as_millis()))
        .body(format!("{{\"requests\":[{}]}}", items.join(",")))
        .send()
        .await
        .unwrap();
    assert_eq!(res.status(), 200);
    assert_eq!(header(&res, "content-encoding"), [coding]);
    assert!(res.headers().get("content-length").is_none(), "streamed: {:?}", res.headers());
    let mut inflater = Inflater::new(coding);
    let first = tokio::time::timeout(by, async {
        loop {
            let chunk = res.chunk().await.unwrap().expect("the answer goes on");
            let so_far = String::from_utf8_lossy(inflater.feed(&chunk).await).into_owned();
            if zero_elapsed(&so_far).len() >= item0_end {
                return so_far;
            }
        }
    })
    .await;
    let Ok(so_far) = first else {
        panic!("{coding}: item 0 did not decode within {by:?} while item 1 was held {delay:?}");
    };
    let at = started.elapsed();
    assert!(zero_elapsed(&so_far).starts_with(&want[..item0_end]), "{coding}: {so_far}");
    while let Some(chunk) = res.chunk().await.unwrap() {
        inflater.feed(&chunk).await;
    }
    let total = started.elapsed();
    assert!(total >= delay, "{coding}: the answer ended after {total:?}, before item 1's hold of {delay:?}");
    assert!(zero_elapsed(&inflater.finish().await) == want, "{coding}: the decoded answer differs");
    eprintln!("{coding}: item 0 decoded after {at:?}, the whole answer after {total:?}");
    s.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_compressed_batch_still_arrives_item_by_item() {
    // One server per coding, side by side: the held item sleeps, it does not compute.
    let plan = crate::support::time_to_plan(&scene(1));
    let delay = (plan * 20).max(Duration::from_secs(6));
    tokio::join!(streams_compressed("gzip", delay), streams_compressed("br", delay), streams_compressed("zstd", delay));
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn compressed_requests_are_inflated_and_planned() {
    let s = TestServer::start(&[]).await;
    let body = example("cy_right").into_bytes();
    let want = reference(&example_value("cy_right"));
    let batch = serde_json::to_vec(&json!({ "requests": [scene(1), scene(2)] })).unwrap();
    let mobility = serde_json::to_vec(&mobility_request()).unwrap();
    let plain_mobility = s.post_raw("/v1/mobility", "application/json", mobility.clone()).await.text().await.unwrap();
    let bvh = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/tests/data/mixamo_reach.bvh")).unwrap();
    let import = serde_json::to_vec(&json!({ "bvh": bvh, "map": "mixamo", "times": [0, 0.5] })).unwrap();
    let plain_import = s.post_raw("/v1/import/bvh", "application/json", import.clone()).await;
    assert_eq!(plain_import.status(), 200);
    let plain_import = plain_import.text().await.unwrap();
    let send = |path: &'static str, coding: &'static str, bytes: Vec<u8>| {
        s.client
            .post(s.url(path))
            .header("content-type", "application/json")
            .header("content-encoding", coding)
            .body(bytes)
            .send()
    };
    // Case and spaces aside, as RFC 9110 says.
    for coding in ["gzip", "br", "zstd", " GZip ", "ZSTD"] {
        let c: &'static str = CODINGS.iter().find(|c| c.eq_ignore_ascii_case(coding.trim())).unwrap();
        let res = send("/v1/plan", coding, encode(c, &body).await).await.unwrap();
        assert_eq!(res.status(), 200, "{coding}");
        assert!(zero_elapsed(&res.text().await.unwrap()) == want, "{coding}: planned as the plain body is");
        let res = send("/v1/plan/batch", coding, encode(c, &batch).await).await.unwrap();
        assert_eq!(res.status(), 200, "{coding}");
        let answer: Value = res.json().await.unwrap();
        assert!(answer["results"].as_array().unwrap().iter().all(|r| r.get("plan").is_some()), "{coding}: {answer}");
        let res = send("/v1/mobility", coding, encode(c, &mobility).await).await.unwrap();
        assert_eq!(res.text().await.unwrap(), plain_mobility, "{coding}");
        let res = send("/v1/import/bvh", coding, encode(c, &import).await).await.unwrap();
        assert_eq!(res.text().await.unwrap(), plain_import, "{coding}");
    }
    // `identity` is no coding.
    let res = send("/v1/plan", "identity", body.clone()).await.unwrap();
    assert_eq!(res.status(), 200);

    // Codings the service does not inflate, or several stacked: 415, naming the three it does.
    for coding in ["deflate", "compress", "x-gzip", "gzip, br", "br, gzip"] {
        let res = send("/v1/plan", coding, encode("gzip", &body).await).await.unwrap();
        assert_eq!(header(&res, "accept-encoding"), ["gzip, br, zstd"], "{coding}");
        let p = expect_problem(res, 415).await;
        assert_eq!(p["type"], "https://viapoint.dev/problems/unsupported-encoding", "{p}");
        let detail = p["detail"].as_str().unwrap();
        assert!(detail.contains(&format!("`{coding}`")) && detail.contains("gzip, br, zstd"), "{detail}");
    }
    // A body that is not what its coding says: 400, saying so.
    for coding in CODINGS {
        let p = expect_problem(send("/v1/plan", coding, body.clone()).await.unwrap(), 400).await;
        assert_eq!(p["type"], "https://viapoint.dev/problems/unreadable-body", "{p}");
        assert!(p["detail"].as_str().unwrap().contains(&format!("does not inflate as {coding}")), "{p}");
    }
    // A truncated stream is not a body either.
    let gz = encode("gzip", &body).await;
    let p = expect_problem(send("/v1/plan", "gzip", gz[..gz.len() / 2].to_vec()).await.unwrap(), 400).await;
    assert!(p["detail"].as_str().unwrap().contains("does not inflate as gzip"), "{p}");
    s.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_body_limit_counts_the_inflated_bytes() {
    let s = TestServer::start(&["--max-body-bytes", "65536"]).await;
    // A plan padded with spaces to just under the limit, and to just over it.
    let padded = |n: usize| {
        let mut body = example("cy_right").into_bytes();
        body.resize(n, b' ');
        body
    };
    let post = |coding: &'static str, body: Vec<u8>| {
        s.client
            .post(s.url("/v1/plan"))
            .header("content-type", "application/json")
            .header("content-encoding", coding)
            .body(body)
            .send()
    };
    for coding in CODINGS {
        let under = encode(coding, &padded(65536)).await;
        assert!(under.len() < 16 * 1024, "{coding}: {} bytes", under.len());
        let res = post(coding, under).await.unwrap();
        assert_eq!(res.status(), 200, "{coding}: 65536 bytes inflated are within the limit");
        let over = encode(coding, &padded(65537)).await;
        let res = post(coding, over).await.unwrap();
        let p = expect_problem(res, 413).await;
        assert_eq!(p["type"], "https://viapoint.dev/problems/body-too-large", "{p}");
        let detail = p["detail"].as_str().unwrap();
        assert!(detail.contains(&format!("inflated from {coding}")) && detail.contains("65536 bytes"), "{detail}");
    }
    s.shutdown().await;
}

/// `VmRSS` and `VmHWM` of process `pid`, bytes.
fn memory_of(pid: u32) -> (u64, u64) {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).expect("the service's /proc status");
    let field = |name: &str| -> u64 {
        let line = status.lines().find(|l| l.starts_with(name)).unwrap_or_else(|| panic!("no {name}"));
        line.split_whitespace().nth(1).unwrap().parse::<u64>().unwrap() * 1024
    };
    (field("VmRSS:"), field("VmHWM:"))
}

#[test]
fn a_decompression_bomb_is_a_413_within_the_memory_bound() {
    const MIB: u64 = 1024 * 1024;
    const LIMIT: u64 = 8 * MIB;
    const AT_ONCE: u64 = 4;
    let (mut child, addr, _logs) = spawn_binary(&[("VIAPOINT_WORKERS", "2")]);
    let pid = child.id();
    let runtime = tokio::runtime::Runtime::new().unwrap();
    runtime.block_on(async {
        let service = ServiceClient::at(addr);
        // 100 MiB of zeros, encoded once per coding (in pieces, as a stream).
        let mut bombs = Vec::new();
        for coding in CODINGS {
            use async_compression::tokio::write::{BrotliEncoder, GzipEncoder, ZstdEncoder};
            use async_compression::Level;
            async fn zeros<W: tokio::io::AsyncWrite + Unpin>(mut w: W) -> W {
                let piece = vec![0u8; 1 << 20];
                for _ in 0..100 {
                    w.write_all(&piece).await.unwrap();
                }
                w.shutdown().await.unwrap();
                w
            }
            let bomb = match coding {
                "gzip" => zeros(GzipEncoder::with_quality(Vec::new(), Level::Best)).await.into_inner(),
                "br" => zeros(BrotliEncoder::with_quality(Vec::new(), Level::Fastest)).await.into_inner(),
                _ => zeros(ZstdEncoder::with_quality(Vec::new(), Level::Fastest)).await.into_inner(),
            };
            assert!(bomb.len() < 200 * 1024, "{coding}: {} bytes", bomb.len());
            eprintln!("{coding}: 100 MiB of zeros in {} bytes", bomb.len());
            bombs.push((coding, axum::body::Bytes::from(bomb)));
        }
        // Warm: a plan, so the pool and allocator are as a running service's.
        let res = service.post_json("/v1/plan", &scene(1)).await;
        assert_eq!(res.status(), 200);
        tokio::time::sleep(Duration::from_millis(100)).await;
        let reset = std::fs::write(format!("/proc/{pid}/clear_refs"), "5").is_ok();
        let (before, peak_before) = memory_of(pid);
        for (coding, bomb) in &bombs {
            let sends = (0..AT_ONCE).map(|_| {
                service
                    .client
                    .post(service.url("/v1/plan"))
                    .header("content-type", "application/json")
                    .header("content-encoding", *coding)
                    .body(bomb.clone())
                    .send()
            });
            for res in futures_join(sends).await {
                let p = expect_problem(res.unwrap(), 413).await;
                let detail = p["detail"].as_str().unwrap();
                assert!(detail.contains(&format!("inflated from {coding}")) && detail.contains("8388608"), "{p}");
            }
        }
        let (_, peak) = memory_of(pid);
        let base = if reset { before } else { before.max(peak_before) };
        let grew = peak.saturating_sub(base);
        // Each body reads at most the limit, gathered (twice that while
        // its buffer grows); and the allocator's slack. One bomb inflated
        // whole would be 100 MiB alone.
        let bound = AT_ONCE * 2 * LIMIT + 32 * MIB;
        eprintln!(
            "service RSS {} MiB, peak {} MiB: grew {} MiB; bound {} MiB",
            base / MIB,
            peak / MIB,
            grew / MIB,
            bound / MIB
        );
        assert!(grew <= bound, "the service's peak RSS grew {} MiB, over {} MiB", grew / MIB, bound / MIB);
        // And it still plans.
        assert_eq!(service.post_json("/v1/plan", &scene(2)).await.status(), 200);
    });
    sigterm(&child);
    assert_eq!(child.wait().unwrap().code(), Some(0));
}

/// Runs the futures concurrently and returns their outputs in order.
async fn futures_join<F: std::future::Future + Send + 'static>(futures: impl Iterator<Item = F>) -> Vec<F::Output>
where
    F::Output: Send + 'static,
{
    let tasks: Vec<_> = futures.map(tokio::spawn).collect();
    let mut out = Vec::with_capacity(tasks.len());
    for t in tasks {
        out.push(t.await.unwrap());
    }
    out
}
