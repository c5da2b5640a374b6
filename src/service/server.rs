//! Connections: the accept loop, per-connection timeouts, and graceful
//! shutdown.
//!
//! axum's own `serve` has no header-read or idle timeouts, so connections
//! are served here with hyper directly (as mini-redis serves its own):
//!
//! - **header timeout** (hyper): a request head must arrive in full within
//!   `--header-timeout-ms` of the connection being ready for it, which
//!   closes slowloris connections and idle keep-alive ones alike;
//! - **body timeout** (the JSON body extractor): 408 when a body trickles;
//! - **idle timeout** (here): a connection that moves no byte for
//!   `--idle-timeout-ms` while none of its requests is being computed is
//!   closed, e.g. a client that stopped reading a large answer. A
//!   streamed batch answer counts as computing while its items do
//!   ([`ConnectionActivity`]), not while it only waits for the client.
//!
//! Each connection speaks HTTP/1.1 or HTTP/2 (h2c with prior knowledge,
//! as gRPC clients do), told apart by the first bytes; a request whose
//! `content-type` is `application/grpc…` goes to the gRPC router, every
//! other one to the JSON router. An HTTP/2 connection has no head to time
//! out: one that sends no byte within `--header-timeout-ms` of being
//! accepted is closed like a silent HTTP/1.1 one, and a gRPC answer counts
//! as in flight until its last byte (an open `PlanStream` is not idle).
//!
//! On shutdown the listener is dropped (no new connections), every
//! connection is asked to finish its in-flight request and close, and the
//! loop waits for them up to the grace period.

use axum::body::Body;
use axum::Router;
use hyper::body::Incoming;
use hyper_util::rt::{TokioExecutor, TokioIo, TokioTimer};
use hyper_util::server::conn::auto;
use std::future::Future;
use std::io;
use std::net::SocketAddr;
use std::pin::Pin;
use std::sync::atomic::{AtomicBool, AtomicU64, AtomicUsize, Ordering};
use std::sync::Arc;
use std::task::{Context, Poll};
use std::time::{Duration, Instant};
use tokio::io::{AsyncRead, AsyncWrite, ReadBuf};
use tokio::net::{TcpListener, TcpStream};
use tokio::sync::{mpsc, watch};
use tower::ServiceExt;
use tracing::{debug, info, warn};

/// Connection-level limits.
#[derive(Debug, Clone, Copy)]
pub struct ConnectionLimits {
    /// See `--header-timeout-ms`.
    pub header_timeout: Duration,
    /// See `--idle-timeout-ms`.
    pub idle_timeout: Duration,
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
/// them for at most `grace`. Returns once every connection closed or the
/// grace period is over.
pub async fn serve(
    listener: TcpListener,
    router: Routers,
    limits: ConnectionLimits,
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
                    let conn = connection(stream, peer, router.clone(), limits, stop_rx.clone(), done_tx.clone());
                    tokio::spawn(conn);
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
    let service = hyper::service::service_fn(move |mut req: hyper::Request<Incoming>| {
        let busy = Busy::begin(&in_flight);
        req.extensions_mut().insert(ConnectionActivity(in_flight.clone()));
        let grpc = routers.grpc.as_ref().filter(|_| crate::service::grpc::is_grpc(req.headers()));
        let streamed = grpc.is_some();
        let answer = grpc.unwrap_or(&routers.http).clone().oneshot(req.map(Body::new));
        async move {
            let res = answer.await;
            if streamed {
                // A gRPC answer may stream for long (PlanStream): in flight until its body ends.
                return res.map(|r| r.map(|body| Body::new(InFlightBody { body, _busy: busy })));
            }
            drop(busy);
            res
        }
    });
    let mut builder = auto::Builder::new(TokioExecutor::new());
    builder.http1().timer(TokioTimer::new()).header_read_timeout(limits.header_timeout).keep_alive(true);
    builder.http2().timer(TokioTimer::new());
    let conn = builder.serve_connection(io, service);
    tokio::pin!(conn);
    // hyper's header timeout starts once the protocol is known, i.e. after
    // the first bytes: a connection that sends none is closed here.
    let first_byte = tokio::time::sleep(limits.header_timeout);
    tokio::pin!(first_byte);
    let mut awaiting_first_byte = true;

    let mut tick = tokio::time::interval((limits.idle_timeout / 4).max(Duration::from_millis(10)));
    tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    let mut closing = false;
    loop {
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
            () = &mut first_byte, if awaiting_first_byte => {
                if !activity.has_read() {
                    debug!(%peer, "no request within the header timeout: closing the connection");
                    return;
                }
                awaiting_first_byte = false;
            }
            _ = tick.tick() => {
                if activity.idle() >= limits.idle_timeout {
                    debug!(%peer, "idle timeout: closing the connection");
                    return;
                }
            }
        }
    }
}

/// When a connection last moved a byte, and how many of its requests are
/// being computed.
#[derive(Debug)]
struct Activity {
    epoch: Instant,
    /// Milliseconds since `epoch` of the last read or write.
    last_ms: AtomicU64,
    /// Requests whose answer is being computed.
    in_flight: AtomicUsize,
    /// Whether any byte arrived.
    read_any: AtomicBool,
}

impl Activity {
    fn new() -> Self {
        Self {
            epoch: Instant::now(),
            last_ms: AtomicU64::new(0),
            in_flight: AtomicUsize::new(0),
            read_any: AtomicBool::new(false),
        }
    }

    fn touch(&self) {
        let now = self.epoch.elapsed().as_millis() as u64;
        self.last_ms.store(now, Ordering::Relaxed);
    }

    fn has_read(&self) -> bool {
        self.read_any.load(Ordering::Relaxed)
    }

    /// How long the connection has been idle; zero while a request computes.
    fn idle(&self) -> Duration {
        if self.in_flight.load(Ordering::SeqCst) > 0 {
            return Duration::ZERO;
        }
        let last = Duration::from_millis(self.last_ms.load(Ordering::Relaxed));
        self.epoch.elapsed().saturating_sub(last)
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

/// A response body that keeps its request in flight until it is done.
struct InFlightBody {
    body: Body,
    _busy: Busy,
}

impl http_body::Body for InFlightBody {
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

/// A TCP stream that records when bytes move, and sends hyper's automatic
/// error answers with a problem body ([`protocol`](crate::service::protocol)).
struct Tracked {
    inner: TcpStream,
    activity: Arc<Activity>,
    /// A rewritten answer still to be written, and how much of it was.
    pending: Option<(Vec<u8>, usize)>,
}

impl Tracked {
    fn new(inner: TcpStream, activity: Arc<Activity>) -> Self {
        Self { inner, activity, pending: None }
    }

    /// Writes what is left of a rewritten answer; ready once none is.
    fn poll_pending(&mut self, cx: &mut Context<'_>) -> Poll<io::Result<()>> {
        while let Some((bytes, done)) = self.pending.as_mut() {
            if *done == bytes.len() {
                self.pending = None;
                break;
            }
            match Pin::new(&mut self.inner).poll_write(cx, &bytes[*done..]) {
                Poll::Ready(Ok(0)) => return Poll::Ready(Err(io::ErrorKind::WriteZero.into())),
                Poll::Ready(Ok(n)) => {
                    *done += n;
                    self.activity.touch();
                }
                Poll::Ready(Err(e)) => return Poll::Ready(Err(e)),
                Poll::Pending => return Poll::Pending,
            }
        }
        Poll::Ready(Ok(()))
    }

    /// Takes `data` as an automatic error answer to rewrite, if it is one;
    /// returns how many of its bytes that consumed.
    fn take_automatic_error(&mut self, data: &[u8]) -> Option<usize> {
        let (used, answer) = crate::service::protocol::rewrite_automatic_error(data)?;
        self.pending = Some((answer, 0));
        Some(used)
    }
}

impl AsyncRead for Tracked {
    fn poll_read(mut self: Pin<&mut Self>, cx: &mut Context<'_>, buf: &mut ReadBuf<'_>) -> Poll<io::Result<()>> {
        let before = buf.filled().len();
        let res = Pin::new(&mut self.inner).poll_read(cx, buf);
        if matches!(res, Poll::Ready(Ok(()))) && buf.filled().len() > before {
            self.activity.read_any.store(true, Ordering::Relaxed);
            self.activity.touch();
        }
        res
    }
}

impl AsyncWrite for Tracked {
    fn poll_write(mut self: Pin<&mut Self>, cx: &mut Context<'_>, data: &[u8]) -> Poll<io::Result<usize>> {
        std::task::ready!(self.poll_pending(cx))?;
        if let Some(used) = self.take_automatic_error(data) {
            std::task::ready!(self.poll_pending(cx))?;
            return Poll::Ready(Ok(used));
        }
        let res = Pin::new(&mut self.inner).poll_write(cx, data);
        if matches!(res, Poll::Ready(Ok(n)) if n > 0) {
            self.activity.touch();
        }
        res
    }

    fn poll_write_vectored(
        mut self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        bufs: &[io::IoSlice<'_>],
    ) -> Poll<io::Result<usize>> {
        std::task::ready!(self.poll_pending(cx))?;
        if let Some(first) = bufs.iter().find(|b| !b.is_empty()) {
            if let Some(used) = self.take_automatic_error(first) {
                std::task::ready!(self.poll_pending(cx))?;
                return Poll::Ready(Ok(used));
            }
        }
        let res = Pin::new(&mut self.inner).poll_write_vectored(cx, bufs);
        if matches!(res, Poll::Ready(Ok(n)) if n > 0) {
            self.activity.touch();
        }
        res
    }

    fn is_write_vectored(&self) -> bool {
        self.inner.is_write_vectored()
    }

    fn poll_flush(mut self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<io::Result<()>> {
        std::task::ready!(self.poll_pending(cx))?;
        Pin::new(&mut self.inner).poll_flush(cx)
    }

    fn poll_shutdown(mut self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<io::Result<()>> {
        std::task::ready!(self.poll_pending(cx))?;
        Pin::new(&mut self.inner).poll_shutdown(cx)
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
