//! Answer compression: JSON answers gzip-encoded for clients that send
//! `Accept-Encoding: gzip` (tower-http's compression layer, gzip only).
//!
//! A default Cy answer is 258 KB of JSON, mostly the candidates'
//! diagnostics; gzip-encoded it is 38 KB. Only what gains is compressed:
//!
//! - JSON answers (`application/json`, `application/problem+json`) of at
//!   least [`MIN_BYTES`]: glTF files are binary (their float arrays gain
//!   little); BVH and the viewer's files are left as they are;
//! - not a streamed answer ([`StreamedAnswer`], the batch): gzip holds
//!   output back until its window fills, so a streamed batch would stop
//!   arriving item by item;
//! - never gRPC or gRPC-Web, which have a router of their own without this
//!   layer (gRPC negotiates its own message compression).
//!
//! Limits count the answer before compression (`--max-answer-bytes`, the
//! memory budget), so a client's `Accept-Encoding` never changes which
//! answers fit.

use crate::service::observe::StreamedAnswer;
use axum::http::{header, Response};
use tower_http::compression::predicate::{Predicate, SizeAbove};
use tower_http::compression::CompressionLayer;

/// Answers smaller than this go out as they are: a packet or two either
/// way, and gzip's header and trailer take 18 bytes of what it saves.
pub const MIN_BYTES: u16 = 1024;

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
        let json = response.headers().get(header::CONTENT_TYPE).and_then(|v| v.to_str().ok()).is_some_and(|v| {
            let media = v.split(';').next().unwrap_or("").trim();
            media.eq_ignore_ascii_case("application/json") || media.eq_ignore_ascii_case("application/problem+json")
        });
        let streamed = response.extensions().get::<StreamedAnswer>().is_some();
        json && !streamed && SizeAbove::new(MIN_BYTES).should_compress(response)
    }
}
