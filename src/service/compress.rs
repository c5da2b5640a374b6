//! Compression both ways (tower-http's layers): answers gzip-, br- or
//! zstd-encoded by the request's `Accept-Encoding`, and request bodies sent
//! with `Content-Encoding: gzip`, `br` or `zstd` inflated as they are read.
//!
//! ## Answers
//!
//! A default Cy answer is 258 KB of JSON, mostly the candidates'
//! diagnostics; gzip-encoded it is 38 KB. Only what gains is compressed:
//!
//! - JSON answers (`application/json`, `application/problem+json`) of at
//!   least [`MIN_BYTES`], BVH files (text) and glTF files (binary, but
//!   their JSON chunk and sampled animation shrink: Cy's 138 KB file to
//!   31 KB by gzip); the viewer's files are left as they are;
//! - the streamed batch answer too: the encoder emits what it has whenever
//!   the answer's next piece is not ready yet (async-compression flushes
//!   its encoder each time its input is pending), so every item that is
//!   done arrives, compressed, while the next one still computes;
//! - never gRPC or gRPC-Web, which have a router of their own without this
//!   layer (gRPC negotiates its own message compression).
//!
//! Of several encodings a client accepts at the same quality, zstd is
//! preferred, then br, then gzip (tower-http's order). Limits count the
//! answer before compression (`--max-answer-bytes`, the memory budget), so
//! a client's `Accept-Encoding` never changes which answers fit.
//!
//! ## Requests
//!
//! [`mark`] reads the request's `Content-Encoding` (case and spaces aside)
//! and [`inflate`] decodes gzip, br and zstd bodies as they arrive, in
//! chunks of a few KiB: the body extractor ([`crate::service::body`]) then
//! counts the *inflated* bytes against `--max-body-bytes` and stops reading
//! at the limit (413), so a small body that inflates to gigabytes costs at
//! most the limit, never its inflated size. Any other coding, or several
//! stacked, is refused by the extractor (415, with `Accept-Encoding`
//! naming the three); `identity` is no coding.
//!
//! A body refused at the limit has compressed bytes left unread. Closed
//! with them unread, the connection would be reset and the client lose the
//! 413 it was sent; so [`mark`] reads and drops what is left of the
//! compressed body (at most `--max-body-bytes` more of it, within the body
//! timeout) before the 413 goes out. Dropped as read: it costs no memory.

use crate::service::streamed::StreamedAnswer;
use axum::body::{Body, Bytes};
use axum::extract::{Request, State};
use axum::http::{header, HeaderValue, Response, StatusCode};
use axum::middleware::Next;
use std::pin::Pin;
use std::sync::{Arc, Mutex};
use std::task::{Context, Poll};
use tokio_stream::StreamExt;
use tower_http::compression::predicate::{Predicate, SizeAbove};
use tower_http::compression::CompressionLayer;
use tower_http::decompression::RequestDecompressionLayer;

/// Answers smaller than this go out as they are: a packet or two either
/// way, and gzip's header and trailer take 18 bytes of what it saves.
pub const MIN_BYTES: u16 = 1024;

/// The content codings of request bodies the service inflates, as
/// `Accept-Encoding` names them in a 415.
pub const REQUEST_ENCODINGS: [&str; 3] = ["gzip", "br", "zstd"];

/// The compression layer of the HTTP router.
pub fn layer() -> CompressionLayer<CompressJson> {
    CompressionLayer::new().compress_when(CompressJson)
}

/// Which answers are compressed; see the module's documentation.
#[derive(Debug, Clone, Copy)]
pub struct CompressJson;

impl Predicate for CompressJson {
    fn should_compress<B>(&self, response: &Response<B>) -> bool
    where
        B: http_body::Body,
    {
        let text = response.headers().get(header::CONTENT_TYPE).and_then(|v| v.to_str().ok()).is_some_and(|v| {
            let media = v.split(';').next().unwrap_or("").trim();
            ["application/json", "application/problem+json", "application/x-bvh", "model/gltf-binary"]
                .iter()
                .any(|t| media.eq_ignore_ascii_case(t))
        });
        // A streamed answer has no length ahead: always large enough.
        let streamed = response.extensions().get::<StreamedAnswer>().is_some();
        text && (streamed || SizeAbove::new(MIN_BYTES).should_compress(response))
    }
}

/// A request whose body is being inflated, and from which coding: set by
/// [`mark`] for the body extractor's messages and memory reservation.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Inflated(pub &'static str);

/// The layer that inflates request bodies (the codings of
/// [`REQUEST_ENCODINGS`]; any other passes through with its
/// `Content-Encoding` still set, for the body extractor to refuse).
pub fn inflate() -> RequestDecompressionLayer {
    RequestDecompressionLayer::new().gzip(true).br(true).zstd(true).no_deflate().pass_through_unaccepted(true)
}

/// How much of a refused inflated body [`mark`] reads before the 413 is
/// sent: the body limit and the time a body may take to arrive.
#[derive(Debug, Clone, Copy)]
pub struct Drain {
    /// Bytes, at most.
    pub most: usize,
    /// Time, at most.
    pub within: std::time::Duration,
}

/// Middleware in front of [`inflate`]: one of [`REQUEST_ENCODINGS`], in
/// any case and with spaces around, is written as [`inflate`] recognises
/// it and the request marked [`Inflated`]; `identity` is removed (no
/// coding); anything else — another coding, or a list of several — is left
/// as one header value that [`inflate`] passes by. An inflated body
/// refused at the limit is drained before its 413 is sent (see the module's
/// documentation).
pub async fn mark(State(bounds): State<Drain>, req: Request, next: Next) -> axum::response::Response {
    let (req, inflated) = normalise(req);
    if inflated.is_none() {
        return next.run(req).await;
    }
    let (parts, body) = req.into_parts();
    let slot = Arc::new(Mutex::new(Some(body)));
    let res = next.run(Request::from_parts(parts, Body::new(Shared(slot.clone())))).await;
    if res.status() == StatusCode::PAYLOAD_TOO_LARGE {
        // The handler is done with the body: what is left of it is ours.
        let rest = slot.lock().ok().and_then(|mut b| b.take());
        if let Some(rest) = rest {
            drain(rest, bounds.most, bounds.within).await;
        }
    }
    res
}

/// Reads and drops up to `most` bytes of `body`, for at most `within`.
async fn drain(body: Body, most: usize, within: std::time::Duration) {
    let mut data = body.into_data_stream();
    let _ = tokio::time::timeout(within, async {
        let mut read = 0usize;
        while let Some(Ok(bytes)) = data.next().await {
            read = read.saturating_add(bytes.len());
            if read > most {
                break;
            }
        }
    })
    .await;
}

/// A request body the handler reads while [`mark`] keeps a hold of it.
struct Shared(Arc<Mutex<Option<Body>>>);

impl http_body::Body for Shared {
    type Data = Bytes;
    type Error = axum::Error;

    fn poll_frame(
        self: Pin<&mut Self>,
        cx: &mut Context<'_>,
    ) -> Poll<Option<Result<http_body::Frame<Bytes>, axum::Error>>> {
        // Only the handler polls it (the middleware takes the body once the
        // handler is done): the lock is never contended, nor poisoned but
        // by a panic in the body itself, which ends the body.
        let Ok(mut body) = self.0.lock() else { return Poll::Ready(None) };
        match body.as_mut() {
            Some(b) => Pin::new(b).poll_frame(cx),
            None => Poll::Ready(None),
        }
    }
}

/// The request with its `Content-Encoding` normalised (see [`mark`]), and
/// the coding its body will be inflated from, if any.
fn normalise(mut req: Request) -> (Request, Option<&'static str>) {
    let values: Vec<String> = req
        .headers()
        .get_all(header::CONTENT_ENCODING)
        .iter()
        .map(|v| String::from_utf8_lossy(v.as_bytes()).trim().to_ascii_lowercase())
        .collect();
    if !values.is_empty() {
        let coding = values.join(", ");
        let headers = req.headers_mut();
        if let Some(&known) = REQUEST_ENCODINGS.iter().find(|&&e| e == coding) {
            headers.insert(header::CONTENT_ENCODING, HeaderValue::from_static(known));
            req.extensions_mut().insert(Inflated(known));
            return (req, Some(known));
        } else if coding == "identity" || coding.is_empty() {
            headers.remove(header::CONTENT_ENCODING);
        } else {
            // Visible ASCII in, visible ASCII out (lossy text of a header
            // value, trimmed and lower-cased); a value that would not
            // convert is named by a placeholder.
            let value = HeaderValue::from_str(&coding).unwrap_or(HeaderValue::from_static("unreadable"));
            headers.insert(header::CONTENT_ENCODING, value);
        }
    }
    (req, None)
}
