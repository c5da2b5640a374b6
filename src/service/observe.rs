//! Per-request observability: the request id, the tracing span, the log
//! line, the request metrics, and the one place internal errors are logged.
//!
//! The request id is the client's `x-request-id` when it sends one (so a
//! game server can follow its own ids through our logs), otherwise a fresh
//! UUID; either way it is echoed in the response. On `/v1/*`, whose
//! operations declare the header, an id the schema does not allow (empty,
//! over 128 bytes, not visible ASCII) is a 400 `bad-request-id`, answered
//! with a generated id; elsewhere (the operations routes, gRPC) it is
//! replaced by a generated one. Every log line of
//! the request, including the core's `debug!` lines on the worker thread,
//! carries it through the `request` span.
//!
//! A request is logged (`answered`) and counted in the request metrics when
//! its answer is complete: at once for an answer whose body is ready with
//! its head, and when the last byte is handed over (or the client goes away)
//! for one marked [`StreamedAnswer`], whose body is still being made.

use crate::api::problem::Problem;
use crate::service::errors::{ApiError, InternalDetail};
use crate::service::metrics::Metrics;
use crate::service::streamed::StreamedAnswer;
use axum::body::Body;
use axum::extract::{MatchedPath, Request, State};
use axum::http::{HeaderMap, HeaderName, HeaderValue};
use axum::middleware::Next;
use axum::response::{IntoResponse, Response};
use std::pin::Pin;
use std::sync::Arc;
use std::task::{Context, Poll};
use std::time::Instant;
use tracing::{error, info, info_span, Instrument, Span};

/// The request id header, in and out.
pub static X_REQUEST_ID: HeaderName = HeaderName::from_static("x-request-id");

/// Longest client-chosen request id accepted; a longer one is a 400 over
/// HTTP (replaced over gRPC), so a client cannot make every log line of its
/// request kilobytes long.
pub const MAX_REQUEST_ID_LEN: usize = 128;

/// The id of one request, available to handlers as an extension.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RequestId(pub String);

impl RequestId {
    /// Why the client's `x-request-id` is not one the contract accepts (not
    /// 1–128 visible ASCII characters); `None` when it is, or when none was sent.
    pub fn refused(headers: &HeaderMap) -> Option<String> {
        let v = headers.get(&X_REQUEST_ID)?.as_bytes();
        if v.is_empty() || v.len() > MAX_REQUEST_ID_LEN {
            return Some(format!(
                "x-request-id must be 1 to {MAX_REQUEST_ID_LEN} visible ASCII characters; got {} bytes",
                v.len()
            ));
        }
        if !v.iter().all(u8::is_ascii_graphic) {
            return Some(format!(
                "x-request-id must be 1 to {MAX_REQUEST_ID_LEN} visible ASCII characters, without spaces or \
                 control characters"
            ));
        }
        None
    }

    /// The client's id when it is 1–128 visible ASCII characters, else a new UUID.
    pub fn from_headers(headers: &HeaderMap) -> Self {
        headers
            .get(&X_REQUEST_ID)
            .map(HeaderValue::as_bytes)
            .filter(|v| (1..=MAX_REQUEST_ID_LEN).contains(&v.len()) && v.iter().all(u8::is_ascii_graphic))
            .map(|v| RequestId(String::from_utf8_lossy(v).into_owned()))
            .unwrap_or_else(|| RequestId(uuid::Uuid::new_v4().to_string()))
    }
}

/// The middleware around every route and fallback.
pub async fn observe(State(metrics): State<Arc<Metrics>>, mut req: Request, next: Next) -> Response {
    let started = Instant::now();
    let id = RequestId::from_headers(req.headers());
    // Path templates, not raw paths: bounded label values (see metrics).
    let route =
        req.extensions().get::<MatchedPath>().map_or_else(|| "unmatched".to_string(), |m| m.as_str().to_string());
    let method = req.method().clone();
    let span = info_span!("request", id = %id.0, method = %method, route = %route);
    req.extensions_mut().insert(id.clone());

    // On the routes that declare it (`/v1/*`), an id outside the schema is
    // refused before any other work (the answer carries a generated id);
    // the operations routes and gRPC calls replace it instead.
    let refused = if route.starts_with("/v1/") { RequestId::refused(req.headers()) } else { None };
    let mut res = match refused {
        Some(why) => ApiError::Problem(Problem::new(400, "bad-request-id", "Bad request id", why)).into_response(),
        None => next.run(req).instrument(span.clone()).await,
    };

    let status = res.status().as_u16();
    if let Some(InternalDetail(detail)) = res.extensions_mut().remove::<InternalDetail>() {
        let _entered = span.enter();
        error!(%detail, "internal error");
    }
    // The id is visible ASCII (checked, or a UUID): always a valid header value.
    res.headers_mut()
        .insert(X_REQUEST_ID.clone(), HeaderValue::from_str(&id.0).expect("request ids are visible ASCII"));
    let done = Answered { metrics, method: method.as_str().to_string(), route, status, started, span };
    if res.extensions_mut().remove::<StreamedAnswer>().is_some() {
        return res.map(|body| Body::new(Watched::new(body, done)));
    }
    done.record();
    res
}

/// What is logged and counted of a request once its answer is complete.
struct Answered {
    metrics: Arc<Metrics>,
    method: String,
    route: String,
    status: u16,
    started: Instant,
    span: Span,
}

impl Answered {
    fn record(self) {
        let elapsed = self.started.elapsed();
        let _entered = self.span.enter();
        info!(status = self.status, elapsed_ms = elapsed.as_secs_f64() * 1e3, "answered");
        self.metrics.observe_request(&self.method, &self.route, self.status, elapsed);
    }
}

/// What a [`Watched`] answer body tells as it is sent.
pub trait BodyWatch: Sized {
    /// A trailers frame is passing; `true` when that settles it, and
    /// [`BodyWatch::finish`] is called at once.
    fn trailers(&mut self, _trailers: &HeaderMap) -> bool {
        false
    }
    /// The body ended (`ended`), or was dropped before its end: the client
    /// went away. Called once.
    fn finish(self, ended: bool);
}

/// An answer's body that tells `W` how it went: its trailers, its end, or
/// its being dropped.
pub struct Watched<W: BodyWatch> {
    body: Body,
    watch: Option<W>,
}

impl<W: BodyWatch> Watched<W> {
    /// `body`, watched by `watch`.
    pub fn new(body: Body, watch: W) -> Self {
        Self { body, watch: Some(watch) }
    }
}

impl<W: BodyWatch + Send + Unpin + 'static> http_body::Body for Watched<W> {
    type Data = axum::body::Bytes;
    type Error = axum::Error;

    fn poll_frame(
        mut self: Pin<&mut Self>,
        cx: &mut Context<'_>,
    ) -> Poll<Option<Result<http_body::Frame<Self::Data>, Self::Error>>> {
        let polled = Pin::new(&mut self.body).poll_frame(cx);
        let settled = match &polled {
            Poll::Ready(Some(Ok(frame))) => match (frame.trailers_ref(), self.watch.as_mut()) {
                (Some(trailers), Some(watch)) => watch.trailers(trailers),
                _ => false,
            },
            Poll::Ready(None) => true,
            _ => false,
        };
        if settled {
            if let Some(watch) = self.watch.take() {
                watch.finish(true);
            }
        }
        polled
    }

    fn is_end_stream(&self) -> bool {
        self.body.is_end_stream()
    }

    fn size_hint(&self) -> http_body::SizeHint {
        self.body.size_hint()
    }
}

impl<W: BodyWatch> Drop for Watched<W> {
    fn drop(&mut self) {
        if let Some(watch) = self.watch.take() {
            watch.finish(false);
        }
    }
}

/// A streamed answer's request is recorded when its body ends or is
/// dropped (the client went away).
impl BodyWatch for Answered {
    fn finish(self, _ended: bool) {
        self.record();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn honours_sane_client_ids_only() {
        let mut h = HeaderMap::new();
        h.insert(&X_REQUEST_ID, HeaderValue::from_static("tick-42/npc-7"));
        assert_eq!(RequestId::from_headers(&h).0, "tick-42/npc-7");
        h.insert(&X_REQUEST_ID, HeaderValue::from_str(&"x".repeat(129)).unwrap());
        assert_eq!(RequestId::from_headers(&h).0.len(), 36, "too long: replaced by a UUID");
        h.insert(&X_REQUEST_ID, HeaderValue::from_static("has space"));
        assert_ne!(RequestId::from_headers(&h).0, "has space");
        assert_eq!(RequestId::from_headers(&HeaderMap::new()).0.len(), 36);
    }

    #[test]
    fn refuses_ids_outside_the_schema() {
        let mut h = HeaderMap::new();
        assert_eq!(RequestId::refused(&h), None, "none sent");
        h.insert(&X_REQUEST_ID, HeaderValue::from_str(&"x".repeat(128)).unwrap());
        assert_eq!(RequestId::refused(&h), None);
        h.insert(&X_REQUEST_ID, HeaderValue::from_str(&"x".repeat(129)).unwrap());
        assert_eq!(
            RequestId::refused(&h).as_deref(),
            Some("x-request-id must be 1 to 128 visible ASCII characters; got 129 bytes")
        );
        h.insert(&X_REQUEST_ID, HeaderValue::from_static(""));
        assert!(RequestId::refused(&h).is_some());
        h.insert(&X_REQUEST_ID, HeaderValue::from_static("has space"));
        assert!(RequestId::refused(&h).is_some());
    }
}
