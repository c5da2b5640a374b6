//! Connections: the accept loop, per-connection timeouts, and graceful
//! shutdown.
//!
//! axum's own `serve` has no header-read or idle timeouts, so connections
//! are served here with hyper directly (as mini-redis serves its own). Each
//! connection is in one of three states, each with its own timeout, all
//! kept by the connection's own timer (`Activity::deadline`):
//!
//! - **waiting for a request** (accepted, or the previous answer sent):
//!   closed after `--keep-alive-timeout-ms` without a byte, so client pools
//!   can reuse an idle connection far longer than the header timeout; HTTP/1.1
//!   answers say so in `Keep-Alive: timeout=…`. A connection that never sent a
//!   byte is closed at `--header-timeout-ms` instead (a connect flood holds
//!   nothing);
//! - **reading a request head** (its first byte arrived): the head must be
//!   complete within `--header-timeout-ms` of that byte, which closes
//!   slowloris connections however slowly they trickle. hyper's own header
//!   timeout is off: it runs from the moment hyper is ready for a head, so
//!   it would close idle kept-alive connections too;
//! - **answering**: the body timeout (the JSON body extractor) answers 408
//!   when a body trickles; a connection that moves no byte for
//!   `--idle-timeout-ms` while none of its requests is being computed is
//!   closed, e.g. a client that stopped reading a large answer. A streamed
//!   batch answer counts as computing while its items do
//!   ([`ConnectionActivity`]), not while it only waits for the client.
//!
//! Each connection speaks HTTP/1.1 or HTTP/2 (h2c with prior knowledge,
//! as gRPC clients do), told apart by the first bytes; a request whose
//! `content-type` is `application/grpc…` goes to the gRPC router, every
//! other one to the JSON router. HTTP/2 has no head to time out: the
//! peer's frames between requests (its keep-alive pings, settings) keep an
//! idle connection open like a request would, up to the keep-alive timeout
//! after the last one; a gRPC answer counts as in flight until its last
//! byte (an open `PlanStream` is not idle). An HTTP/2 connection that times
//! out is sent `GOAWAY` and closed gracefully (within `GOAWAY_WAIT`),
//! as at shutdown, so the peer knows to open a new one for its next call.
//!
//! The service pings HTTP/2 peers itself (`--http2-keep-alive-interval-ms`,
//! hyper's keep-alive) and closes a connection whose peer does not answer
//! in time: a peer gone without a word is found even while a call is open,
//! when no timeout of ours runs. Those pings and their answers are not
//! activity (`tracked` tells them apart frame by frame): a live but idle
//! peer would otherwise answer them forever and never reach the keep-alive
//! timeout.
//!
//! HTTP/1.1 pipelining is served but not timed apart: a head that arrives
//! while the previous answer is still being written is bounded by the idle
//! and keep-alive timeouts, not by the header timeout.
//!
//! On shutdown the listener is dropped (no new connections), every
//! connection is asked to finish its in-flight request and close, and the
//! loop waits for them up to the grace period.

mod tracked;

use crate::service::metrics::Metrics;
use axum::body::Body;
use axum::http::header::CONNECTION;
use axum::http::{HeaderMap, HeaderName, HeaderValue, Version};
use axum::Router;
use hyper::body::Incoming;
use hyper_util::rt::{TokioExecutor, TokioIo, TokioTimer};
use hyper_util::server::conn::auto;
use std::future::Future;
use std::net::SocketAddr;
use std::pin::Pin;
use std::sync::atomic::{AtomicBool, AtomicU64, AtomicUsize, Ordering};
use std::sync::Arc;
use std::task::{Context, Poll};
use std::time::{Duration, Instant};
use tokio::net::{TcpListener, TcpStream};
use tokio::sync::{mpsc, watch, Notify};
use tower::ServiceExt;
use tracing::{debug, info, warn};
use tracked::Tracked;

/// Connection-level limits.
#[derive(Debug, Clone, Copy)]
pub struct ConnectionLimits {
    /// See `--header-timeout-ms`.
    pub header_timeout: Duration,
    /// See `--idle-timeout-ms`.
    pub idle_timeout: Duration,
    /// See `--keep-alive-timeout-ms`.
    pub keep_alive_timeout: Duration,
    /// See `--http2-keep-alive-interval-ms`; `None`: no pings of ours.
    pub http2_keep_alive_interval: Option<Duration>,
}

impl ConnectionLimits {
    /// The `Keep-Alive` header of HTTP/1.1 answers: the keep-alive timeout
    /// in whole seconds, rounded down so that a client that honours it
    /// gives up on the connection no later than the service does.
    fn keep_alive_header(&self) -> HeaderValue {
        let secs = self.keep_alive_timeout.as_secs();
        // Digits and ASCII only: always a valid header value.
        HeaderValue::from_str(&format!("timeout={secs}")).expect("ASCII digits make a header value")
    }
}

/// The routers requests are handed to.
#[derive(Debug, Clone)]
pub struct Routers {
    /// HTTP/JSON.
    pub http: Router,
    /// gRPC (`content-type: application/grpc…`); without it, those go to `http`.
    pub grpc: Option<Router>,
}

/// Accepts and serves connections until `shutdown` resolves, then drains
/// them for at most `grace`, counting them in `metrics`. Returns once every
/// connection closed or the grace period is over.
pub async fn serve(
    listener: TcpListener,
    router: Routers,
    limits: ConnectionLimits,
    metrics: Arc<Metrics>,
    grace: Duration,
    shutdown: impl Future<Output = ()>,
) {
    // Connections watch `stop` to begin their graceful close; each holds a
    // clone of `done_tx`, so `done_rx` yields `None` once all have ended.
    let (stop_tx, stop_rx) = watch::channel(false);
    let (done_tx, mut done_rx) = mpsc::channel::<()>(1);
    tokio::pin!(shutdown);
    loop {
        tokio::select! {
            () = &mut shutdown => break,
            accepted = listener.accept() => match accepted {
                Ok((stream, peer)) => {
                    let open = OpenConnection::count(&metrics);
                    let conn = connection(stream, peer, router.clone(), limits, stop_rx.clone(), done_tx.clone());
                    tokio::spawn(async move {
                        conn.await;
                        drop(open);
                    });
                }
                Err(e) => {
                    // Per-connection failures (reset before accept) and
                    // resource exhaustion (EMFILE) must not end the server:
                    // back off briefly and keep accepting.
                    warn!(error = %e, "accept failed");
                    tokio::time::sleep(Duration::from_millis(50)).await;
                }
            },
        }
    }
    drop(listener);
    info!(grace_ms = grace.as_millis() as u64, "shutting down: no new connections; finishing in-flight requests");
    // Receivers may all be gone already (no connection open): nothing to tell.
    let _ = stop_tx.send(true);
    drop(done_tx);
    match tokio::time::timeout(grace, done_rx.recv()).await {
        Ok(_) => info!("every connection closed"),
        Err(_) => warn!("grace period over; closing the connections still open"),
    }
}

/// Serves one connection until it closes, idles out, or shutdown ends it.
async fn connection(
    stream: TcpStream,
    peer: SocketAddr,
    routers: Routers,
    limits: ConnectionLimits,
    mut stop: watch::Receiver<bool>,
    _done: mpsc::Sender<()>,
) {
    // Small JSON answers should leave at once, not wait for Nagle.
    let _ = stream.set_nodelay(true);
    let activity = Arc::new(Activity::new());
    let io = TokioIo::new(Tracked::new(stream, activity.clone()));
    let in_flight = activity.clone();
    let keep_alive = limits.keep_alive_header();
    let service = hyper::service::service_fn(move |mut req: hyper::Request<Incoming>| {
        let open = Open::begin(&in_flight);
        let busy = Busy::begin(&in_flight);
        req.extensions_mut().insert(ConnectionActivity(in_flight.clone()));
        let grpc = routers.grpc.as_ref().filter(|_| crate::service::grpc::is_grpc(req.headers()));
        let streamed = grpc.is_some();
        let advertise = req.version() == Version::HTTP_11 && !says_close(req.headers());
        let keep_alive = keep_alive.clone();
        let answer = grpc.unwrap_or(&routers.http).clone().oneshot(req.map(Body::new));
        async move {
            let mut res = answer.await;
            if let Ok(r) = res.as_mut() {
                if advertise && !says_close(r.headers()) {
                    r.headers_mut().insert(KEEP_ALIVE, keep_alive);
                }
            }
            // A gRPC answer may stream for long (PlanStream): computing
            // until its body ends. Any other answer computed once its head
            // is ready; writing it is bounded by the idle timeout.
            let busy = if streamed { Some(busy) } else { None };
            res.map(|r| r.map(|body| Body::new(Answer { body, _open: open, _busy: busy })))
        }
    });
    let mut builder = auto::Builder::new(TokioExecutor::new());
    // hyper's header timeout is off (None): it would run from the previous
    // answer on, closing idle kept-alive connections; ours runs from the
    // head's first byte (see the module's documentation).
    builder.http1().timer(TokioTimer::new()).header_read_timeout(None).keep_alive(true);
    let mut http2 = builder.http2();
    http2.timer(TokioTimer::new());
    if let Some(every) = limits.http2_keep_alive_interval {
        // A peer that does not answer within another interval is gone.
        http2.keep_alive_interval(every).keep_alive_timeout(every);
    }
    let conn = builder.serve_connection(io, service);
    tokio::pin!(conn);
    let mut closing = false;
    // Once an HTTP/2 connection timed out: when it is closed if its peer
    // has not let it close gracefully by then.
    let mut close_by: Option<Instant> = None;
    loop {
        // Created before the deadline is read, so that no change between
        // the two is missed (a stored permit wakes it at once).
        let moved = activity.changed.notified();
        let deadline = close_by.map(|at| (at, "GOAWAY")).or_else(|| activity.deadline(&limits));
        tokio::select! {
            res = conn.as_mut() => {
                if let Err(e) = res {
                    debug!(%peer, error = %e, "connection ended with an error");
                }
                return;
            }
            changed = stop.changed(), if !closing => {
                // A dropped sender also means shutdown.
                if changed.is_err() || *stop.borrow() {
                    closing = true;
                    conn.as_mut().graceful_shutdown();
                }
            }
            // A deadline may have come sooner (a head began, an answer was
            // sent, a computation ended): read it again.
            () = moved => {}
            () = until(deadline.map(|(at, _)| at)) => {
                if let Some(at) = close_by {
                    if at <= Instant::now() {
                        debug!(%peer, "no graceful close after GOAWAY: closing the connection");
                        return;
                    }
                    continue;
                }
                // Bytes that moved meanwhile put the deadline later: only a
                // deadline still passed closes the connection.
                if let Some((at, timeout)) = activity.deadline(&limits) {
                    if at <= Instant::now() {
                        // HTTP/2 says goodbye with GOAWAY, so that the peer
                        // knows no stream of it was lost and opens a new
                        // connection for its next call instead of sending
                        // it into a closed one. hyper sends it, with a ping,
                        // and closes once the peer has answered and no
                        // stream is open; a peer that does not, within
                        // `GOAWAY_WAIT`, is closed on. HTTP/1.1 has no such
                        // word: closing is how an idle one is told.
                        if activity.http2.load(Ordering::Relaxed) && !closing {
                            debug!(%peer, timeout, "connection timed out: GOAWAY");
                            closing = true;
                            conn.as_mut().graceful_shutdown();
                            close_by = Some(Instant::now() + GOAWAY_WAIT);
                            continue;
                        }
                        debug!(%peer, timeout, "connection timed out: closing it");
                        return;
                    }
                }
            }
        }
    }
}

/// A connection counted open in the metrics until dropped.
struct OpenConnection(Arc<Metrics>);

impl OpenConnection {
    fn count(metrics: &Arc<Metrics>) -> Self {
        metrics.connections.inc();
        metrics.open_connections.inc();
        Self(metrics.clone())
    }
}

impl Drop for OpenConnection {
    fn drop(&mut self) {
        self.0.open_connections.dec();
    }
}

/// How long an HTTP/2 connection that timed out is given to close after its
/// `GOAWAY`: hyper closes it once the peer has answered the ping sent with
/// it, a round trip; a peer that has not answered within a second is gone,
/// or holds a stream it will not finish.
const GOAWAY_WAIT: Duration = Duration::from_secs(1);

/// `Keep-Alive` (RFC 2068 §19.7.1.1), which the `http` crate has no constant for.
const KEEP_ALIVE: HeaderName = HeaderName::from_static("keep-alive");

/// Resolves at `at`; never without one.
async fn until(at: Option<Instant>) {
    match at {
        Some(at) => tokio::time::sleep_until(at.into()).await,
        None => std::future::pending().await,
    }
}

/// Whether headers ask for the connection to close after this exchange.
fn says_close(headers: &HeaderMap) -> bool {
    headers
        .get_all(CONNECTION)
        .iter()
        .any(|v| v.to_str().is_ok_and(|v| v.split(',').any(|token| token.trim().eq_ignore_ascii_case("close"))))
}

/// What a connection is doing, for its timeouts: when it last moved a
/// byte, which of its requests are open or computing, whether a request
/// head is being read.
#[derive(Debug)]
struct Activity {
    epoch: Instant,
    /// Milliseconds since `epoch` of the last read or write.
    last_ms: AtomicU64,
    /// Requests whose answer is being computed.
    in_flight: AtomicUsize,
    /// Requests whose head was read and whose answer is not yet all handed
    /// to the connection; none: the connection waits for a request.
    open: AtomicUsize,
    /// Whether any byte arrived.
    read_any: AtomicBool,
    /// Whether the last write found the socket full: the client is not
    /// reading what was sent, whatever is left of it in hyper's buffers.
    write_blocked: AtomicBool,
    /// Milliseconds since `epoch` of the first byte of a request head not
    /// yet complete, or [`NO_HEAD`].
    head_since_ms: AtomicU64,
    /// Whether the connection speaks HTTP/2: its bytes between requests are
    /// frames, not the start of a head.
    http2: AtomicBool,
    /// Told whenever a deadline may have come sooner, so that the
    /// connection's timer reads it again.
    changed: Notify,
}

/// [`Activity::head_since_ms`] when no head is being read.
const NO_HEAD: u64 = u64::MAX;

impl Activity {
    fn new() -> Self {
        Self {
            epoch: Instant::now(),
            last_ms: AtomicU64::new(0),
            in_flight: AtomicUsize::new(0),
            open: AtomicUsize::new(0),
            read_any: AtomicBool::new(false),
            write_blocked: AtomicBool::new(false),
            head_since_ms: AtomicU64::new(NO_HEAD),
            http2: AtomicBool::new(false),
            changed: Notify::new(),
        }
    }

    fn now_ms(&self) -> u64 {
        self.epoch.elapsed().as_millis() as u64
    }

    fn touch(&self) {
        self.last_ms.store(self.now_ms(), Ordering::Relaxed);
    }

    /// A write went out (`sent`), or found the socket full; `counts`:
    /// whether what went out is activity (not only the service's own
    /// HTTP/2 pings).
    fn on_write(&self, sent: bool, counts: bool) {
        if sent && counts {
            self.touch();
        }
        // Blocked: the idle timeout may come sooner than the keep-alive one.
        let was_blocked = self.write_blocked.swap(!sent, Ordering::Relaxed);
        if !sent && !was_blocked {
            self.changed.notify_one();
        }
    }

    fn at(&self, ms: u64) -> Instant {
        self.epoch + Duration::from_millis(ms)
    }

    /// Bytes arrived; `counts`: whether they are activity (not only the
    /// answers to the service's own HTTP/2 pings). On an HTTP/1 connection
    /// waiting for a request, they are the first of a head: the header
    /// timeout starts.
    fn on_read(&self, counts: bool) {
        self.read_any.store(true, Ordering::Relaxed);
        if !counts {
            return;
        }
        let now = self.now_ms();
        self.last_ms.store(now, Ordering::Relaxed);
        let waiting = self.open.load(Ordering::SeqCst) == 0 && !self.http2.load(Ordering::Relaxed);
        if waiting && self.head_since_ms.compare_exchange(NO_HEAD, now, Ordering::SeqCst, Ordering::SeqCst).is_ok() {
            self.changed.notify_one();
        }
    }

    /// The connection's first bytes were HTTP/2's preface: no head to time.
    fn is_http2(&self) {
        self.http2.store(true, Ordering::Relaxed);
        self.head_since_ms.store(NO_HEAD, Ordering::SeqCst);
        self.changed.notify_one();
    }

    /// When the connection is to be closed if nothing moves meanwhile, and
    /// which timeout that is; `None` while a request computes.
    fn deadline(&self, limits: &ConnectionLimits) -> Option<(Instant, &'static str)> {
        if !self.read_any.load(Ordering::Relaxed) {
            return Some((self.epoch + limits.header_timeout, "header (no request)"));
        }
        let head = self.head_since_ms.load(Ordering::SeqCst);
        let head = (head != NO_HEAD).then(|| (self.at(head) + limits.header_timeout, "header"));
        if self.in_flight.load(Ordering::SeqCst) > 0 {
            return head;
        }
        let last = self.at(self.last_ms.load(Ordering::Relaxed));
        // An answer's last bytes may wait in hyper's buffers after its body
        // ended: a full socket still means a client not reading it.
        let waiting = self.open.load(Ordering::SeqCst) == 0 && !self.write_blocked.load(Ordering::Relaxed);
        let idle = if waiting {
            (last + limits.keep_alive_timeout, "keep-alive")
        } else {
            (last + limits.idle_timeout, "idle")
        };
        Some(head.map_or(idle, |head| if head.0 <= idle.0 { head } else { idle }))
    }
}

/// A request whose head was read, until its answer is all handed to the
/// connection: the connection is not waiting for a request meanwhile.
#[derive(Debug)]
struct Open(Arc<Activity>);

impl Open {
    fn begin(a: &Arc<Activity>) -> Self {
        a.open.fetch_add(1, Ordering::SeqCst);
        // The head is complete: the header timeout is over.
        a.head_since_ms.store(NO_HEAD, Ordering::SeqCst);
        a.changed.notify_one();
        Self(a.clone())
    }
}

impl Drop for Open {
    fn drop(&mut self) {
        self.0.touch();
        self.0.open.fetch_sub(1, Ordering::SeqCst);
        self.0.changed.notify_one();
    }
}

/// A request being computed on a connection, for the idle timeout.
#[derive(Debug)]
struct Busy(Arc<Activity>);

impl Busy {
    fn begin(a: &Arc<Activity>) -> Self {
        a.in_flight.fetch_add(1, Ordering::SeqCst);
        Self(a.clone())
    }
}

impl Drop for Busy {
    fn drop(&mut self) {
        self.0.touch();
        self.0.in_flight.fetch_sub(1, Ordering::SeqCst);
        // The idle timeout applies again.
        self.0.changed.notify_one();
    }
}

/// The connection a request came on, as a request extension: a handler
/// whose work goes on after its answer's head (a streamed batch) keeps the
/// connection from idling out while that work computes.
#[derive(Debug, Clone)]
pub struct ConnectionActivity(Arc<Activity>);

impl ConnectionActivity {
    /// The request computes until the returned guard is dropped: the idle
    /// timeout does not close its connection meanwhile.
    pub fn computing(&self) -> Computing {
        Computing { _busy: Busy::begin(&self.0) }
    }
}

/// Work of a request still computing; see [`ConnectionActivity::computing`].
#[derive(Debug)]
pub struct Computing {
    _busy: Busy,
}

/// An answer's body, which keeps its request open until it is all sent (or
/// dropped), and a gRPC one also computing.
struct Answer {
    body: Body,
    _open: Open,
    _busy: Option<Busy>,
}

impl http_body::Body for Answer {
    type Data = axum::body::Bytes;
    type Error = axum::Error;

    fn poll_frame(
        mut self: Pin<&mut Self>,
        cx: &mut Context<'_>,
    ) -> Poll<Option<Result<http_body::Frame<Self::Data>, Self::Error>>> {
        Pin::new(&mut self.body).poll_frame(cx)
    }

    fn is_end_stream(&self) -> bool {
        self.body.is_end_stream()
    }

    fn size_hint(&self) -> http_body::SizeHint {
        self.body.size_hint()
    }
}

/// Resolves on SIGTERM or Ctrl-C (SIGINT).
pub async fn shutdown_signal() {
    let ctrl_c = async {
        if let Err(e) = tokio::signal::ctrl_c().await {
            // Without the handler the process still dies on Ctrl-C, just
            // not gracefully; SIGTERM may still work.
            warn!(error = %e, "cannot listen for Ctrl-C");
            std::future::pending::<()>().await;
        }
    };
    #[cfg(unix)]
    let terminate = async {
        match tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate()) {
            Ok(mut s) => {
                s.recv().await;
            }
            Err(e) => {
                warn!(error = %e, "cannot listen for SIGTERM");
                std::future::pending::<()>().await;
            }
        }
    };
    #[cfg(not(unix))]
    let terminate = std::future::pending::<()>();
    tokio::select! {
        () = ctrl_c => info!("Ctrl-C received"),
        () = terminate => info!("SIGTERM received"),
    }
}
