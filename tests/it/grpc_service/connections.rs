//! HTTP/2 connections (see the parent module): keep-alive pings, theirs and
//! the service's own.

use super::*;

/// The connection counters, read over a connection of their own (a new
/// client): reading them opens exactly one connection, open while read.
pub(super) async fn connection_metrics(s: &TestServer) -> (u64, u64) {
    let text = reqwest::Client::new().get(s.url("/metrics")).send().await.unwrap().text().await.unwrap();
    let value = |name: &str| -> u64 {
        text.lines()
            .find_map(|l| l.strip_prefix(name))
            .and_then(|v| v.trim().parse().ok())
            .unwrap_or_else(|| panic!("no {name} in\n{text}"))
    };
    (value("viapoint_connections_accepted_total "), value("viapoint_connections_open "))
}

/// A client that keeps its idle channel open with HTTP/2 pings (tonic's
/// `http2_keep_alive_interval` with `keep_alive_while_idle`, as grpc-go,
/// grpc-java and grpcio clients do) keeps its connection past the
/// keep-alive timeout: its pings are answered and count as activity, and
/// are never a reason to close; its next call goes on the same connection.
/// The service pings too (every second here) without disturbing it.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn keep_alive_pings_hold_an_idle_channel_open() {
    let s = TestServer::start(&["--keep-alive-timeout-ms", "2000", "--http2-keep-alive-interval-ms", "1000"]).await;
    let channel = tonic::transport::Endpoint::from_shared(format!("http://{}", s.addr))
        .unwrap()
        .http2_keep_alive_interval(Duration::from_secs(1))
        .keep_alive_while_idle(true)
        .connect()
        .await
        .expect("gRPC connects");
    let mut grpc = PlannerClient::new(channel);
    grpc.plan(plan_request(&scene(0))).await.expect("the first call");
    let (accepted, _) = connection_metrics(&s).await;
    // Idle for more than twice the keep-alive timeout, a few pings each way.
    tokio::time::sleep(Duration::from_secs(5)).await;
    grpc.plan(plan_request(&scene(0))).await.expect("the call after 5 s idle");
    let (accepted_after, _) = connection_metrics(&s).await;
    assert_eq!(
        accepted_after,
        accepted + 1,
        "a connection other than the metrics' own was accepted: the channel's was closed"
    );
    s.shutdown().await;
}

/// The service pings an HTTP/2 peer that has gone quiet and closes the
/// connection when no answer comes within another interval: a raw HTTP/2
/// client that sends its preface and settings, then only reads, is pinged
/// and closed within about two intervals (500 ms each here), long before
/// the keep-alive timeout (6 s).
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_service_pings_http2_peers_and_closes_one_that_does_not_answer() {
    use tokio::io::{AsyncReadExt, AsyncWriteExt};
    let s = TestServer::start(&["--keep-alive-timeout-ms", "6000", "--http2-keep-alive-interval-ms", "500"]).await;
    let mut tcp = tokio::net::TcpStream::connect(s.addr).await.unwrap();
    let mut hello = b"PRI * HTTP/2.0\r\n\r\nSM\r\n\r\n".to_vec();
    // An empty SETTINGS frame.
    hello.extend_from_slice(&[0, 0, 0, 0x4, 0, 0, 0, 0, 0]);
    tcp.write_all(&hello).await.unwrap();
    let started = Instant::now();
    let mut got = Vec::new();
    let mut buf = [0u8; 4096];
    // Until the service closes (or resets) the connection.
    while let Ok(Ok(n @ 1..)) = tokio::time::timeout(Duration::from_secs(10), tcp.read(&mut buf)).await {
        got.extend_from_slice(&buf[..n]);
    }
    let took = started.elapsed();
    let mut frames = Vec::new();
    let mut rest = &got[..];
    while rest.len() >= 9 {
        let len = u32::from_be_bytes([0, rest[0], rest[1], rest[2]]) as usize;
        frames.push((rest[3], rest[4]));
        rest = &rest[(9 + len).min(rest.len())..];
    }
    assert!(frames.contains(&(0x6, 0)), "no PING came; frames (type, flags): {frames:?}");
    assert!(took < Duration::from_secs(4), "closed only after {took:?}; frames (type, flags): {frames:?}");
    s.shutdown().await;
}

/// The service's pings and their answers are not activity: an idle
/// channel that does not ping itself (tonic's default) answers them and is
/// still closed at the keep-alive timeout, not held open for ever; its next
/// call connects again.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_services_own_pings_do_not_hold_an_idle_connection_open() {
    let s = TestServer::start(&["--keep-alive-timeout-ms", "2000", "--http2-keep-alive-interval-ms", "500"]).await;
    let mut grpc = client(&s).await;
    grpc.plan(plan_request(&scene(0))).await.expect("the first call");
    tokio::time::sleep(Duration::from_millis(3500)).await;
    let (_, open) = connection_metrics(&s).await;
    assert_eq!(open, 1, "the idle channel's connection is still open besides the metrics' own");
    grpc.plan(plan_request(&scene(0))).await.expect("the channel connects again");
    s.shutdown().await;
}

/// An idle HTTP/2 connection is told goodbye at the keep-alive timeout: a
/// raw HTTP/2 client that answers the service's SETTINGS and pings, then
/// sends nothing, is sent `GOAWAY` (`NO_ERROR`) before the connection
/// closes, so a client knows that no call of it was lost and connects
/// again (before, the connection was closed without a word).
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_idle_http2_connection_is_sent_goaway_before_it_is_closed() {
    use tokio::io::{AsyncReadExt, AsyncWriteExt};
    let s = TestServer::start(&["--keep-alive-timeout-ms", "1000", "--http2-keep-alive-interval-ms", "0"]).await;
    let mut tcp = tokio::net::TcpStream::connect(s.addr).await.unwrap();
    let mut hello = b"PRI * HTTP/2.0\r\n\r\nSM\r\n\r\n".to_vec();
    // An empty SETTINGS frame.
    hello.extend_from_slice(&[0, 0, 0, 0x4, 0, 0, 0, 0, 0]);
    tcp.write_all(&hello).await.unwrap();
    let started = Instant::now();
    let (mut got, mut frames) = (Vec::new(), Vec::new());
    let mut buf = [0u8; 4096];
    // Until the service closes the connection; each whole frame read is
    // answered as a live peer would: SETTINGS and PING acknowledged.
    while let Ok(Ok(n @ 1..)) = tokio::time::timeout(Duration::from_secs(10), tcp.read(&mut buf)).await {
        got.extend_from_slice(&buf[..n]);
        while got.len() >= 9 {
            let len = u32::from_be_bytes([0, got[0], got[1], got[2]]) as usize;
            if got.len() < 9 + len {
                break;
            }
            let frame: Vec<u8> = got.drain(..9 + len).collect();
            let (kind, flags, payload) = (frame[3], frame[4], frame[9..].to_vec());
            match (kind, flags & 1) {
                (0x4, 0) => tcp.write_all(&[0, 0, 0, 0x4, 1, 0, 0, 0, 0]).await.unwrap(),
                (0x6, 0) => {
                    let mut ack = vec![0, 0, 8, 0x6, 1, 0, 0, 0, 0];
                    ack.extend_from_slice(&payload);
                    tcp.write_all(&ack).await.unwrap();
                }
                _ => {}
            }
            frames.push((kind, flags, payload, started.elapsed()));
        }
    }
    let took = started.elapsed();
    let kinds: Vec<(u8, u8)> = frames.iter().map(|f| (f.0, f.1)).collect();
    let goaway =
        frames.iter().find(|f| f.0 == 0x7).unwrap_or_else(|| panic!("no GOAWAY; frames (type, flags): {kinds:?}"));
    // Last stream id (none), then the error code: NO_ERROR.
    assert_eq!(&goaway.2[4..8], &[0, 0, 0, 0], "GOAWAY's error code; frames: {kinds:?}");
    assert!(goaway.3 >= Duration::from_millis(1000), "GOAWAY before the keep-alive timeout: {:?}", goaway.3);
    assert!(took < Duration::from_secs(5), "closed only after {took:?}; frames (type, flags): {kinds:?}");
    s.shutdown().await;
}
