//! Every gRPC call logged and counted, whoever answers it: our methods, and
//! tonic's own refusals before them (a message that does not decode, one
//! over the size cap, an unknown method), health and reflection. The JSON
//! routes have [`crate::service::observe`]; a gRPC answer is an HTTP 200
//! whose outcome is its `grpc-status`, in the headers of a trailers-only
//! answer or in the trailers after its messages, so it is read there.
//!
//! It also moves an answer's share of the memory budget
//! ([`HeldAnswer`]) onto its body, so that the
//! bytes stay reserved until the answer is sent.

use super::planner::HeldAnswer;
use crate::service::answer::held;
use crate::service::observe::{BodyWatch, Watched};
use crate::service::state::AppState;
use axum::body::Body;
use axum::extract::{Request, State};
use axum::http::HeaderMap;
use axum::middleware::Next;
use axum::response::Response;
use std::time::Instant;
use tonic::Code;
use tracing::info;

/// The methods served, as their paths: a label takes one of these or
/// `unknown`, so a client calling made-up methods cannot grow the series.
const METHODS: [&str; 11] = [
    "/viapoint.v1.Planner/Plan",
    "/viapoint.v1.Planner/PlanBatch",
    "/viapoint.v1.Planner/PlanStream",
    "/viapoint.v1.Planner/Mobility",
    "/viapoint.v1.Planner/Export",
    "/viapoint.v1.Planner/ListSkeletons",
    "/viapoint.v1.Planner/GetSkeleton",
    "/grpc.health.v1.Health/Check",
    "/grpc.health.v1.Health/Watch",
    "/grpc.reflection.v1.ServerReflection/ServerReflectionInfo",
    "/grpc.reflection.v1alpha.ServerReflection/ServerReflectionInfo",
];

/// The middleware around the gRPC services (inside gRPC-Web's translation,
/// so that a gRPC-Web call's status is still a header or a trailer).
pub async fn observe_grpc(State(state): State<AppState>, req: Request, next: Next) -> Response {
    let started = Instant::now();
    let path = req.uri().path();
    let method = METHODS.iter().find(|&&m| m == path).copied().unwrap_or("unknown");
    let mut res = next.run(req).await;
    if let Some(hold) = res.extensions_mut().remove::<HeldAnswer>().and_then(|h| h.take()) {
        res = held(res, hold);
    }
    let call = Call { state, method, started, code: None };
    match status_in(res.headers()) {
        Some(code) => {
            call.record(code);
            res
        }
        None => res.map(|body| Body::new(Watched::new(body, call))),
    }
}

/// The status a header map carries, if any.
fn status_in(headers: &HeaderMap) -> Option<Code> {
    let v = headers.get("grpc-status")?;
    Some(v.to_str().ok().and_then(|s| s.parse::<i32>().ok()).map_or(Code::Unknown, Code::from_i32))
}

/// What is logged and counted of a call once its status is known.
struct Call {
    state: AppState,
    method: &'static str,
    started: Instant,
    /// The status its trailers carried.
    code: Option<Code>,
}

impl Call {
    fn record(self, code: Code) {
        let elapsed = self.started.elapsed();
        info!(method = self.method, code = ?code, elapsed_ms = elapsed.as_secs_f64() * 1e3, "grpc call answered");
        self.state.metrics.observe_grpc(self.method, code_name(code));
    }
}

/// The status code's name as the gRPC specification spells it.
fn code_name(code: Code) -> &'static str {
    match code {
        Code::Ok => "OK",
        Code::Cancelled => "CANCELLED",
        Code::Unknown => "UNKNOWN",
        Code::InvalidArgument => "INVALID_ARGUMENT",
        Code::DeadlineExceeded => "DEADLINE_EXCEEDED",
        Code::NotFound => "NOT_FOUND",
        Code::AlreadyExists => "ALREADY_EXISTS",
        Code::PermissionDenied => "PERMISSION_DENIED",
        Code::ResourceExhausted => "RESOURCE_EXHAUSTED",
        Code::FailedPrecondition => "FAILED_PRECONDITION",
        Code::Aborted => "ABORTED",
        Code::OutOfRange => "OUT_OF_RANGE",
        Code::Unimplemented => "UNIMPLEMENTED",
        Code::Internal => "INTERNAL",
        Code::Unavailable => "UNAVAILABLE",
        Code::DataLoss => "DATA_LOSS",
        Code::Unauthenticated => "UNAUTHENTICATED",
    }
}

/// An answer whose status comes in its trailers is recorded when they
/// pass, or as `CANCELLED` when the answer is dropped before them (the
/// client went away).
impl BodyWatch for Call {
    fn trailers(&mut self, trailers: &HeaderMap) -> bool {
        self.code = Some(status_in(trailers).unwrap_or(Code::Unknown));
        true
    }

    fn finish(self, ended: bool) {
        let code = self.code.unwrap_or(if ended { Code::Unknown } else { Code::Cancelled });
        self.record(code);
    }
}
