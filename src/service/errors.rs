//! Every error answer of the service, in one place: RFC 9457 problem
//! details as `application/problem+json`.
//!
//! Handlers, extractors, middleware and fallbacks all return [`ApiError`];
//! its [`IntoResponse`] is the only code that writes an error body. The
//! Engine's own [`Problem`]s (400 malformed JSON, 422 contract violations
//! with the JSON path and reason of each bad field) pass through unchanged,
//! so the CLI, batch items and HTTP answers share one shape. Internal
//! errors reach the client as a bare 500; their detail rides on a response
//! extension to the request middleware, which logs it once with the
//! request id and removes it.

use crate::api::problem::Problem;
use crate::core::error::did_you_mean;
use axum::http::{header, HeaderValue, Method, StatusCode, Uri};
use axum::response::{IntoResponse, Response};

/// What a 415 adds for the one route that takes a file: a plan's scene as glTF.
const GLB: &str = " (`POST /v1/plan` also takes a glTF scene as `model/gltf-binary`)";

/// `Retry-After` of a 503 other than a full pool's (whose own is computed
/// from the line ahead, [`crate::service::pool::Overloaded`]), seconds: a
/// plan takes from milliseconds to a few seconds, so one second is a fair
/// first back-off.
pub const RETRY_AFTER_SECONDS: u32 = 1;

/// The media type of every error body.
pub const PROBLEM_JSON: &str = "application/problem+json";

/// An error answer; each variant's doc names its status.
#[derive(Debug)]
pub enum ApiError {
    /// 400 or 422 (or any status the Engine chose): the Engine's verdict.
    Problem(Problem),
    /// 400: the body could not be read (the connection broke mid-body).
    UnreadableBody(String),
    /// 401: the bearer token is missing or wrong.
    Unauthorized {
        /// Whether an `Authorization` header was sent at all.
        sent: bool,
    },
    /// 404: no such route.
    NotFound(Uri),
    /// 404: no built-in skeleton of that name.
    UnknownSkeleton {
        /// The name asked for.
        name: String,
        /// The built-in names.
        known: Vec<String>,
    },
    /// 405: the route exists, the method does not (`Allow` lists the ones that do).
    MethodNotAllowed(Method),
    /// 408: the body did not arrive within the body timeout.
    BodyTimeout,
    /// 413: the body (inflated, when it came compressed) is over the
    /// configured limit.
    TooLarge {
        /// The limit, bytes.
        limit: usize,
        /// The content coding the body was inflated from, if any.
        inflated: Option<&'static str>,
    },
    /// 415: the body is not declared as JSON.
    UnsupportedMediaType(Option<String>),
    /// 415: the body comes in a content coding the service does not inflate
    /// (`Accept-Encoding` names those it does).
    UnsupportedEncoding(String),
    /// 503: the worker pool, its queue and the waiting room are full, or no
    /// place came within the longest wait; retry after `retry_after`
    /// seconds (the line ahead's estimated time).
    Overloaded {
        /// `Retry-After`, seconds.
        retry_after: u32,
    },
    /// 503: the memory budget of bodies and answers in flight is spent.
    OverBudget {
        /// The budget, bytes.
        total: usize,
    },
    /// 503: the service is shutting down (readiness).
    Draining,
    /// 503: the service is shutting down and this request could not be
    /// answered before the grace period ends.
    ShutDown,
    /// 500: a bug, e.g. a panic. The text is logged, never sent.
    Internal(String),
}

/// A 500's internal detail, from the error to the logging middleware.
#[derive(Debug, Clone)]
pub struct InternalDetail(pub String);

impl ApiError {
    /// The problem object sent for this error.
    pub fn problem(&self) -> Problem {
        match self {
            ApiError::Problem(p) => p.clone(),
            ApiError::UnreadableBody(why) => Problem::new(
                400,
                "unreadable-body",
                "Unreadable body",
                format!("the request body could not be read: {why}"),
            ),
            ApiError::Unauthorized { sent: false } => Problem::new(
                401,
                "unauthorized",
                "Unauthorized",
                "this endpoint needs an `Authorization: Bearer <token>` header with the service's API token",
            ),
            ApiError::Unauthorized { sent: true } => {
                Problem::new(401, "unauthorized", "Unauthorized", "the bearer token is not the service's API token")
            }
            ApiError::NotFound(uri) => Problem::new(
                404,
                "not-found",
                "Not found",
                format!("no endpoint at {}; the service's endpoints are described at /openapi.yaml", uri.path()),
            ),
            ApiError::UnknownSkeleton { name, known } => Problem::new(
                404,
                "unknown-skeleton",
                "Unknown skeleton",
                format!(
                    "there is no built-in skeleton '{name}'; built-in: {}{}",
                    known.join(", "),
                    did_you_mean(name, known.iter().map(String::as_str))
                ),
            ),
            ApiError::MethodNotAllowed(m) => Problem::new(
                405,
                "method-not-allowed",
                "Method not allowed",
                format!("{m} is not allowed here; the Allow header lists the methods that are"),
            ),
            ApiError::BodyTimeout => Problem::new(
                408,
                "body-timeout",
                "Request timeout",
                "the request body did not arrive in time; send it in one go",
            ),
            ApiError::TooLarge { limit, inflated: None } => Problem::new(
                413,
                "body-too-large",
                "Body too large",
                format!(
                    "the request body is over the limit of {limit} bytes; split the work (e.g. fewer scenes per batch)"
                ),
            ),
            ApiError::TooLarge { limit, inflated: Some(coding) } => Problem::new(
                413,
                "body-too-large",
                "Body too large",
                format!(
                    "the request body, inflated from {coding}, is over the limit of {limit} bytes (the limit counts \
                     the inflated bytes; reading stopped there); split the work (e.g. fewer scenes per batch)"
                ),
            ),
            ApiError::UnsupportedEncoding(coding) => Problem::new(
                415,
                "unsupported-encoding",
                "Unsupported content encoding",
                format!(
                    "the body's Content-Encoding `{coding}` is not one the service inflates; send it as {}, one \
                     coding only, or uncompressed without a Content-Encoding",
                    crate::service::compress::REQUEST_ENCODINGS.join(", ")
                ),
            ),
            ApiError::UnsupportedMediaType(got) => Problem::new(
                415,
                "unsupported-media-type",
                "Unsupported media type",
                match got {
                    Some(t) => {
                        format!("the body must be JSON, sent with `Content-Type: application/json`{GLB}; got `{t}`")
                    }
                    None => {
                        format!(
                            "the body must be JSON, sent with `Content-Type: application/json`{GLB}; no Content-Type \
                             was given"
                        )
                    }
                },
            ),
            ApiError::Overloaded { retry_after } => Problem::new(
                503,
                "overloaded",
                "Overloaded",
                format!(
                    "every worker is busy and the queue and waiting room are full, or no place came within the \
                     longest wait; retry after {retry_after} s"
                ),
            ),
            ApiError::OverBudget { total } => Problem::new(
                503,
                "overloaded",
                "Overloaded",
                format!(
                    "the requests in flight hold the whole memory budget ({total} bytes of bodies and answers); \
                     retry after {RETRY_AFTER_SECONDS} s"
                ),
            ),
            ApiError::Draining => Problem::new(
                503,
                "shutting-down",
                "Shutting down",
                "the service is shutting down and takes no new work",
            ),
            ApiError::ShutDown => Problem::new(
                503,
                "shutting-down",
                "Shutting down",
                "the service is shutting down and could not finish this request within the shutdown grace period; \
                 send it to another instance",
            ),
            ApiError::Internal(_) => Problem::internal(),
        }
    }
}

impl From<Problem> for ApiError {
    fn from(p: Problem) -> Self {
        ApiError::Problem(p)
    }
}

impl From<crate::service::pool::Overloaded> for ApiError {
    fn from(o: crate::service::pool::Overloaded) -> Self {
        ApiError::Overloaded { retry_after: o.retry_after }
    }
}

impl From<crate::service::pool::Panicked> for ApiError {
    fn from(p: crate::service::pool::Panicked) -> Self {
        ApiError::Internal(format!("worker panicked: {}", p.0))
    }
}

impl IntoResponse for ApiError {
    fn into_response(self) -> Response {
        let problem = self.problem();
        let mut res = problem_response(&problem);
        match self {
            ApiError::Unauthorized { .. } => {
                res.headers_mut().insert(header::WWW_AUTHENTICATE, HeaderValue::from_static("Bearer"));
            }
            ApiError::Overloaded { retry_after } => {
                res.headers_mut().insert(header::RETRY_AFTER, HeaderValue::from(retry_after));
            }
            ApiError::OverBudget { .. } | ApiError::Draining | ApiError::ShutDown => {
                res.headers_mut().insert(header::RETRY_AFTER, HeaderValue::from(RETRY_AFTER_SECONDS));
            }
            ApiError::Problem(p) if p.status == 503 => {
                res.headers_mut().insert(header::RETRY_AFTER, HeaderValue::from(RETRY_AFTER_SECONDS));
            }
            ApiError::Internal(detail) => {
                res.extensions_mut().insert(InternalDetail(detail));
            }
            ApiError::UnsupportedEncoding(_) => {
                // RFC 9110 §12.5.3: a 415 for a content coding names those accepted.
                let accepted = crate::service::compress::REQUEST_ENCODINGS.join(", ");
                // Three ASCII tokens and commas: a valid header value.
                if let Ok(v) = HeaderValue::from_str(&accepted) {
                    res.headers_mut().insert(header::ACCEPT_ENCODING, v);
                }
            }
            _ => {}
        }
        res
    }
}

/// A problem as an HTTP response with its own status.
pub fn problem_response(p: &Problem) -> Response {
    // Problems are built by this crate with statuses 400-599.
    let status = StatusCode::from_u16(p.status).unwrap_or(StatusCode::INTERNAL_SERVER_ERROR);
    (status, [(header::CONTENT_TYPE, HeaderValue::from_static(PROBLEM_JSON))], p.to_json()).into_response()
}

/// Router fallback: 404.
pub async fn not_found(uri: Uri) -> ApiError {
    ApiError::NotFound(uri)
}

/// Method fallback of every route: 405 (axum adds `Allow`).
pub async fn method_not_allowed(method: Method) -> ApiError {
    ApiError::MethodNotAllowed(method)
}

/// A panic outside the pool (in a handler or middleware): 500, detail logged.
pub fn panic_response(payload: Box<dyn std::any::Any + Send + 'static>) -> Response {
    ApiError::Internal(format!("handler panicked: {}", crate::service::pool::panic_message(payload))).into_response()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_unknown_skeleton_suggests_the_closest_built_in() {
        let known = vec!["adult-50th".to_string()];
        let p = ApiError::UnknownSkeleton { name: "adult-50".into(), known: known.clone() }.problem();
        assert_eq!(p.status, 404);
        assert_eq!(
            p.detail,
            "there is no built-in skeleton 'adult-50'; built-in: adult-50th; did you mean 'adult-50th'?"
        );
        let p = ApiError::UnknownSkeleton { name: "giant".into(), known }.problem();
        assert_eq!(p.detail, "there is no built-in skeleton 'giant'; built-in: adult-50th");
    }

    #[test]
    fn problems_pass_through_with_their_status() {
        let p = Problem::malformed("the body is not valid JSON: trailing comma at line 1 column 19");
        let res = ApiError::Problem(p).into_response();
        assert_eq!(res.status(), StatusCode::BAD_REQUEST);
        assert_eq!(res.headers()[header::CONTENT_TYPE], PROBLEM_JSON);
    }
}
