//! The request body of the JSON endpoints, read as raw bytes.
//!
//! axum's `Json` extractor answers its own plain-text errors; this one
//! answers problems instead (415 when the body is not declared JSON or is
//! sent in a content coding the service does not inflate, 413 over the
//! size limit, 408 when it trickles in slower than the body timeout) and
//! leaves the parsing to the Engine, which knows the JSON path of every bad
//! field.
//!
//! A compressed body (gzip, br, zstd: [`crate::service::compress`]) reaches
//! the extractor already being inflated, chunk by chunk: the limit counts
//! the inflated bytes and reading stops as soon as they pass it, so memory
//! never holds more than the limit of a body, whatever it inflates to.

use crate::service::budget::Hold;
use crate::service::compress::Inflated;
use crate::service::errors::ApiError;
use crate::service::state::AppState;
use axum::body::Bytes;
use axum::extract::{FromRequest, Request};
use axum::http::{header, HeaderMap, StatusCode};

/// A JSON request body, not yet parsed, and its bytes' share of the memory
/// budget (reserved before a byte was read; keep it while the body lives).
#[derive(Debug)]
pub struct JsonBody(pub Bytes, pub Hold);

impl FromRequest<AppState> for JsonBody {
    type Rejection = ApiError;

    async fn from_request(req: Request, state: &AppState) -> Result<Self, ApiError> {
        check_content_type(req.headers())?;
        let (bytes, hold) = read_limited(req, state).await?;
        Ok(JsonBody(bytes, hold))
    }
}

/// A request body of any declared type read within the limits: the
/// coding checked, 413 past the size limit (before a byte is read when
/// the length is declared), 408 slower than the body timeout, and its
/// share of the memory budget held.
pub(crate) async fn read_limited(req: Request, state: &AppState) -> Result<(Bytes, Hold), ApiError> {
    check_encoding(req.headers())?;
    let inflated = req.extensions().get::<Inflated>().map(|i| i.0);
    let limit = state.body_limit;
    // (An inflated body's length is unknown: the decompression layer
    // took its compressed `Content-Length` away.)
    if let Some(len) = content_length(req.headers()) {
        // Refuse before reading a byte of what cannot be accepted.
        if len > limit as u64 {
            return Err(ApiError::TooLarge { limit, inflated });
        }
    }
    // Reserved before reading: twice the declared length (or the limit,
    // for a chunked or an inflated body), as the chunks and the whole
    // they are gathered into both live while the last chunk arrives;
    // once read, only the body's own length stays reserved.
    let declared = content_length(req.headers()).map_or(limit, |n| n as usize);
    let mut hold = state.budget.try_reserve(2 * declared).map_err(|e| ApiError::OverBudget { total: e.total })?;
    // `DefaultBodyLimit` (set by the router to the same limit) caps the
    // read for chunked bodies that declare no length.
    match tokio::time::timeout(state.body_timeout, Bytes::from_request(req, state)).await {
        Err(_elapsed) => Err(ApiError::BodyTimeout),
        Ok(Ok(bytes)) => {
            // The exact share first, then the reading share given back
            // (if the exact one does not fit at this moment, the larger
            // one is kept: the bound still holds).
            if let Ok(exact) = state.budget.try_reserve(bytes.len()) {
                hold = exact;
            }
            Ok((bytes, hold))
        }
        Ok(Err(rejection)) if rejection.status() == StatusCode::PAYLOAD_TOO_LARGE => {
            Err(ApiError::TooLarge { limit, inflated })
        }
        Ok(Err(rejection)) => Err(ApiError::UnreadableBody(match inflated {
            Some(coding) => format!("it does not inflate as {coding}: {}", rejection.body_text()),
            None => rejection.body_text(),
        })),
    }
}

/// JSON is `application/json` or any `application/*+json`, parameters
/// (`charset=utf-8`) ignored, case-insensitive as RFC 9110 says.
fn check_content_type(headers: &HeaderMap) -> Result<(), ApiError> {
    let Some(value) = headers.get(header::CONTENT_TYPE) else {
        return Err(ApiError::UnsupportedMediaType(None));
    };
    let text = String::from_utf8_lossy(value.as_bytes()).into_owned();
    let essence = text.split(';').next().unwrap_or("").trim().to_ascii_lowercase();
    let json = essence == "application/json" || (essence.starts_with("application/") && essence.ends_with("+json"));
    if json {
        Ok(())
    } else {
        Err(ApiError::UnsupportedMediaType(Some(text)))
    }
}

/// A `Content-Encoding` still on the request is one the decompression
/// layer did not take off: not a coding the service inflates (or several
/// stacked, which it does not undo).
fn check_encoding(headers: &HeaderMap) -> Result<(), ApiError> {
    match headers.get(header::CONTENT_ENCODING) {
        None => Ok(()),
        Some(v) => Err(ApiError::UnsupportedEncoding(String::from_utf8_lossy(v.as_bytes()).into_owned())),
    }
}

fn content_length(headers: &HeaderMap) -> Option<u64> {
    headers.get(header::CONTENT_LENGTH)?.to_str().ok()?.parse().ok()
}

#[cfg(test)]
mod tests {
    use super::*;
    use axum::http::HeaderValue;

    fn with(ct: &str) -> HeaderMap {
        let mut h = HeaderMap::new();
        h.insert(header::CONTENT_TYPE, HeaderValue::from_str(ct).unwrap());
        h
    }

    #[test]
    fn json_media_types() {
        for ok in ["application/json", "Application/JSON; charset=utf-8", "application/problem+json"] {
            assert!(check_content_type(&with(ok)).is_ok(), "{ok}");
        }
        for bad in ["text/plain", "application/x-www-form-urlencoded", "application/jsonx", "text/json"] {
            assert!(check_content_type(&with(bad)).is_err(), "{bad}");
        }
        assert!(check_content_type(&HeaderMap::new()).is_err());
    }
}
