//! What a gRPC call shares with an HTTP request — the request id and its
//! span, the token check, the log line and the request metrics — and how
//! every failure becomes a gRPC status.
//!
//! | Failure | gRPC code | The JSON side's status |
//! | --- | --- | --- |
//! | the request breaks the contract | `INVALID_ARGUMENT` + `google.rpc.BadRequest` | 422 (400) |
//! | every worker busy, the queue full; the memory budget spent | `RESOURCE_EXHAUSTED` + `google.rpc.RetryInfo` (1 s) | 503 |
//! | missing or wrong bearer token | `UNAUTHENTICATED` | 401 |
//! | no built-in skeleton of that name | `NOT_FOUND` | 404 |
//! | the call's deadline passed before a worker took it | `DEADLINE_EXCEEDED` | (504) |
//! | shutting down (an open stream; no answer by the grace's answer-by moment) | `UNAVAILABLE` | 503 |
//! | a bug (a panic) | `INTERNAL`, nothing internal sent | 500 |

use crate::api::problem::Problem;
use crate::service::budget::AnswerRefused;
use crate::service::errors::{ApiError, RETRY_AFTER_SECONDS};
use crate::service::hooks::PanicAt;
use crate::service::metrics::Outcome;
use crate::service::observe::{RequestId, X_REQUEST_ID};
use crate::service::pool::{Overloaded, Panicked};
use crate::service::state::AppState;
use std::time::{Duration, Instant};
use tonic::metadata::MetadataValue;
use tonic::{Code, Request, Response, Status};
use tonic_types::{ErrorDetails, FieldViolation, StatusExt};
use tracing::{error, info, info_span, Span};

/// Why a call, a batch item or a stream scene failed.
#[derive(Debug)]
pub enum Failure {
    /// The engine's verdict (422, 400).
    Problem(Problem),
    /// The pool is full.
    Overloaded {
        /// When to retry, seconds (`Retry-After`).
        retry_after: u32,
    },
    /// The memory budget cannot hold the answer.
    OverBudget {
        /// The budget, bytes.
        total: usize,
    },
    /// The bearer token is missing (`sent: false`) or wrong.
    Unauthorized {
        /// Whether an `authorization` entry was sent at all.
        sent: bool,
    },
    /// No built-in skeleton of that name.
    UnknownSkeleton {
        /// The name asked for.
        name: String,
        /// The built-in names.
        known: Vec<String>,
    },
    /// The call's gRPC deadline passed before a worker took the job.
    Deadline,
    /// Shutdown began while a stream was open.
    Draining,
    /// Shutdown's answer-by moment came before this call (or batch item) had
    /// its answer.
    ShutDown,
    /// A bug; the text is logged, never sent.
    Internal(String),
    /// The client went away.
    Cancelled,
    /// The request stream broke (a reset, a message over the size limit).
    Stream(Status),
}

impl From<Problem> for Failure {
    fn from(p: Problem) -> Self {
        Failure::Problem(p)
    }
}

impl From<Overloaded> for Failure {
    fn from(o: Overloaded) -> Self {
        Failure::Overloaded { retry_after: o.retry_after }
    }
}

impl From<AnswerRefused> for Failure {
    fn from(r: AnswerRefused) -> Self {
        match r {
            AnswerRefused::TooLarge(max) => Failure::Problem(AnswerRefused::too_large(max)),
            AnswerRefused::Budget(e) => Failure::OverBudget { total: e.total },
        }
    }
}

impl From<Panicked> for Failure {
    fn from(p: Panicked) -> Self {
        Failure::Internal(format!("worker panicked: {}", p.0))
    }
}

impl Failure {
    /// The problem the JSON side would answer (batch items and stream
    /// scenes carry it as their `error`).
    pub fn problem(&self) -> Problem {
        match self {
            Failure::Problem(p) => p.clone(),
            Failure::Overloaded { retry_after } => ApiError::Overloaded { retry_after: *retry_after }.problem(),
            Failure::OverBudget { total } => ApiError::OverBudget { total: *total }.problem(),
            Failure::Unauthorized { sent } => ApiError::Unauthorized { sent: *sent }.problem(),
            Failure::UnknownSkeleton { name, known } => {
                ApiError::UnknownSkeleton { name: name.clone(), known: known.clone() }.problem()
            }
            Failure::Deadline => Problem::new(
                504,
                "deadline-exceeded",
                "Deadline exceeded",
                "the call's deadline passed before a worker could take this plan",
            ),
            Failure::Draining => ApiError::Draining.problem(),
            Failure::ShutDown => ApiError::ShutDown.problem(),
            Failure::Internal(_) => Problem::internal(),
            Failure::Cancelled => Problem::new(499, "cancelled", "Cancelled", "the client went away"),
            Failure::Stream(s) => Problem::new(400, "bad-stream", "Bad stream", s.message().to_string()),
        }
    }

    /// What it means for the plan counters; `None` when no plan was tried.
    pub fn outcome(&self) -> Option<Outcome> {
        match self {
            // A plan refused for its answer's size counts as the JSON side counts it.
            Failure::Problem(_) | Failure::OverBudget { .. } => Some(Outcome::Invalid),
            Failure::Internal(_) => Some(Outcome::Failed),
            _ => None,
        }
    }

    /// The gRPC status.
    pub fn status(&self) -> Status {
        let p = self.problem();
        match self {
            Failure::Problem(p) if p.status == 400 || p.status == 422 => invalid_argument(p),
            Failure::Problem(p) if p.status == 503 => Status::unavailable(p.detail.clone()),
            Failure::Problem(p) => Status::unknown(p.detail.clone()),
            Failure::Overloaded { retry_after } => Status::with_error_details(
                Code::ResourceExhausted,
                p.detail,
                ErrorDetails::with_retry_info(Some(Duration::from_secs(u64::from(*retry_after)))),
            ),
            Failure::OverBudget { .. } => Status::with_error_details(
                Code::ResourceExhausted,
                p.detail,
                ErrorDetails::with_retry_info(Some(Duration::from_secs(u64::from(RETRY_AFTER_SECONDS)))),
            ),
            Failure::Unauthorized { .. } => Status::unauthenticated(p.detail),
            Failure::UnknownSkeleton { .. } => Status::not_found(p.detail),
            Failure::Deadline => Status::deadline_exceeded(p.detail),
            Failure::Draining => Status::unavailable(
                "the service is shutting down: every scene read was answered; send the rest to another instance",
            ),
            Failure::ShutDown => Status::unavailable(p.detail),
            Failure::Internal(_) => Status::internal(p.detail),
            Failure::Cancelled => Status::cancelled(p.detail),
            Failure::Stream(s) => s.clone(),
        }
    }
}

/// INVALID_ARGUMENT: the message lists every bad field as `path: reason`
/// (`; `-separated), and the details carry the same as a
/// `google.rpc.BadRequest` (one field violation per bad field).
fn invalid_argument(p: &Problem) -> Status {
    let message = if p.errors.is_empty() {
        p.detail.clone()
    } else {
        p.errors.iter().map(ToString::to_string).collect::<Vec<_>>().join("; ")
    };
    let violations: Vec<FieldViolation> =
        p.errors.iter().map(|e| FieldViolation::new(e.path.clone(), e.reason.clone())).collect();
    Status::with_error_details(Code::InvalidArgument, message, ErrorDetails::with_bad_request(violations))
}

/// One call: its id, span, deadline and token verdict.
#[derive(Debug)]
pub struct Call {
    /// The client's `x-request-id` or a new UUID.
    pub id: RequestId,
    /// The `request` span, as HTTP requests have.
    pub span: Span,
    /// From the call's `grpc-timeout`, when the client set a deadline.
    pub deadline: Option<Instant>,
    /// Test-only fault injection (`x-viapoint-test-panic` metadata).
    pub panic: PanicAt,
    route: String,
    started: Instant,
    auth: Result<(), bool>,
}

impl Call {
    /// Begins a call of `method` of the Planner service.
    pub fn begin<T>(state: &AppState, req: &Request<T>, method: &str) -> Self {
        let started = Instant::now();
        let headers = req.metadata().as_ref();
        let id = RequestId::from_headers(headers);
        let route = format!("/{}/{method}", super::PLANNER_SERVICE);
        let span = info_span!("request", id = %id.0, method = "POST", route = %route);
        let deadline = headers
            .get("grpc-timeout")
            .and_then(|v| v.to_str().ok())
            .and_then(parse_grpc_timeout)
            .and_then(|t| started.checked_add(t));
        let auth = match &state.token {
            None => Ok(()),
            Some(token) => token.verify(headers).map_err(|e| matches!(e, ApiError::Unauthorized { sent: true })),
        };
        Self { id, span, deadline, panic: PanicAt::from_headers(state.test_hooks, headers), route, started, auth }
    }

    /// The token check's verdict (always fine without `--api-token`).
    ///
    /// # Errors
    /// [`Failure::Unauthorized`].
    pub fn authorize(&self) -> Result<(), Failure> {
        self.auth.map_err(|sent| Failure::Unauthorized { sent })
    }

    /// Logs and counts the answer and turns it into the call's result.
    ///
    /// # Errors
    /// The failure's status.
    pub fn finish<T>(&self, state: &AppState, result: Result<T, Failure>) -> Result<Response<T>, Status> {
        self.record(state, result.as_ref().err());
        match result {
            Ok(v) => {
                let mut res = Response::new(v);
                self.tag(res.metadata_mut());
                Ok(res)
            }
            Err(f) => {
                let mut status = f.status();
                self.tag(status.metadata_mut());
                Err(status)
            }
        }
    }

    /// Logs and counts the end of a stream.
    pub fn finish_stream(&self, state: &AppState, result: &Result<(), Failure>) {
        self.record(state, result.as_ref().err());
    }

    /// Adds the request id to the answer's metadata.
    pub fn tag(&self, md: &mut tonic::metadata::MetadataMap) {
        // Request ids are visible ASCII (checked, or a UUID).
        if let Ok(v) = MetadataValue::try_from(self.id.0.as_str()) {
            md.insert(X_REQUEST_ID.as_str(), v);
        }
    }

    fn record(&self, state: &AppState, failure: Option<&Failure>) {
        let elapsed = self.started.elapsed();
        let _entered = self.span.enter();
        let (code, http) = match failure {
            None => (Code::Ok, 200),
            Some(f) => {
                if let Failure::Internal(detail) = f {
                    error!(%detail, "internal error");
                }
                (f.status().code(), f.problem().status)
            }
        };
        info!(status = http, grpc_status = code as i32, elapsed_ms = elapsed.as_secs_f64() * 1e3, "answered");
        state.metrics.observe_request("POST", &self.route, http, elapsed);
    }
}

/// A `grpc-timeout` value: 1 to 8 digits and a unit (`H`, `M`, `S`, `m`,
/// `u`, `n`), as the gRPC over HTTP/2 protocol defines it.
pub fn parse_grpc_timeout(v: &str) -> Option<Duration> {
    let (digits, unit) = v.split_at(v.len().checked_sub(1)?);
    if digits.is_empty() || digits.len() > 8 || !digits.bytes().all(|b| b.is_ascii_digit()) {
        return None;
    }
    let n: u64 = digits.parse().ok()?;
    Some(match unit {
        "H" => Duration::from_secs(n * 3600),
        "M" => Duration::from_secs(n * 60),
        "S" => Duration::from_secs(n),
        "m" => Duration::from_millis(n),
        "u" => Duration::from_micros(n),
        "n" => Duration::from_nanos(n),
        _ => return None,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn grpc_timeouts() {
        assert_eq!(parse_grpc_timeout("250m"), Some(Duration::from_millis(250)));
        assert_eq!(parse_grpc_timeout("3S"), Some(Duration::from_secs(3)));
        assert_eq!(parse_grpc_timeout("1H"), Some(Duration::from_secs(3600)));
        assert_eq!(parse_grpc_timeout("99999999n"), Some(Duration::from_nanos(99_999_999)));
        for bad in ["", "m", "123456789m", "12x", "-1S", "1.5S"] {
            assert_eq!(parse_grpc_timeout(bad), None, "{bad}");
        }
    }

    #[test]
    fn invalid_argument_lists_every_path() {
        use crate::core::error::FieldError;
        let p = Problem::invalid(vec![
            FieldError::new("keyframes[0].pose.r_knuckle", "unknown joint"),
            FieldError::new("keyframes[1].time", "times must strictly increase"),
        ]);
        let s = Failure::Problem(p).status();
        assert_eq!(s.code(), Code::InvalidArgument);
        assert_eq!(
            s.message(),
            "keyframes[0].pose.r_knuckle: unknown joint; keyframes[1].time: times must strictly increase"
        );
        let details = s.get_error_details();
        let bad = details.bad_request().expect("a BadRequest detail");
        assert_eq!(bad.field_violations[1].field, "keyframes[1].time");
    }

    #[test]
    fn overload_is_resource_exhausted_with_retry_info() {
        let s = Failure::Overloaded { retry_after: 1 }.status();
        assert_eq!(s.code(), Code::ResourceExhausted);
        assert_eq!(s.get_error_details().retry_info().and_then(|r| r.retry_delay), Some(Duration::from_secs(1)));
    }
}
