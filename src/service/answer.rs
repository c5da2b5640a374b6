//! What every endpoint does with its work and its answer: the work handed
//! to the pool (`on_pool`), an answer that could not be written within
//! its bounds as a problem (`refused`), a file answer's plan status in
//! its header ([`X_VIAPOINT_STATUS`]), and the answer's body holding its
//! share of the memory budget until it is sent (`held`).
//!
//! Its own module so that the endpoints of [`crate::service::handlers`],
//! the glTF scene plan of [`crate::service::rig`] and the gRPC calls share
//! it without importing each other.

use crate::api::Engine;
use crate::core::plan::Verdict;
use crate::service::budget::{AnswerRefused, Hold};
use crate::service::errors::ApiError;
use crate::service::hooks::PanicAt;
use crate::service::pool::Panicked;
use crate::service::state::AppState;
use axum::body::Bytes;
use axum::http::{HeaderMap, HeaderName, HeaderValue};
use axum::response::Response;

/// Admits a request (after a wait in the waiting room, or 503 when there
/// is no place within its bounds) and runs `job` on a worker
/// with the engine, arming the test panic hook when enabled. (The test
/// delay hook is the job's to apply, where its computing begins:
/// [`Delay`](crate::service::hooks::Delay).)
pub(crate) async fn on_pool<T: Send + 'static>(
    s: &AppState,
    headers: &HeaderMap,
    job: impl FnOnce(&Engine) -> T + Send + 'static,
) -> Result<Result<T, Panicked>, ApiError> {
    let ticket = s.pool.admit(None).await?;
    let engine = s.engine.clone();
    let panic = PanicAt::from_headers(s.test_hooks, headers).job();
    Ok(ticket
        .run(move || {
            PanicAt::trigger(panic);
            job(&engine)
        })
        .await)
}

/// The problem of an answer that could not be written within its bounds.
pub(crate) fn refused(r: AnswerRefused) -> ApiError {
    match r {
        AnswerRefused::TooLarge(max) => ApiError::Problem(AnswerRefused::too_large(max)),
        AnswerRefused::Budget(e) => ApiError::OverBudget { total: e.total },
    }
}

/// The plan's status on a glTF or BVH answer, which has no JSON to carry it.
pub const X_VIAPOINT_STATUS: HeaderName = HeaderName::from_static("x-viapoint-status");

/// The value of [`X_VIAPOINT_STATUS`] for a plan's verdict, spelt as the
/// JSON answer's `status`.
pub(crate) fn status_value(status: Verdict) -> HeaderValue {
    match status {
        Verdict::CollisionFree => HeaderValue::from_static("collision_free"),
        Verdict::Unresolved => HeaderValue::from_static("unresolved"),
    }
}

/// `res` with its body holding `hold` until the body is sent or dropped.
pub(crate) fn held(res: Response, hold: Hold) -> Response {
    res.map(|body| axum::body::Body::new(HeldBody { body, _hold: hold }))
}

/// A response body that holds its share of the memory budget.
struct HeldBody {
    body: axum::body::Body,
    /// Released when the body is dropped, that is once it is sent or the
    /// connection is gone.
    _hold: Hold,
}

impl http_body::Body for HeldBody {
    type Data = Bytes;
    type Error = axum::Error;

    fn poll_frame(
        mut self: std::pin::Pin<&mut Self>,
        cx: &mut std::task::Context<'_>,
    ) -> std::task::Poll<Option<Result<http_body::Frame<Bytes>, axum::Error>>> {
        std::pin::Pin::new(&mut self.body).poll_frame(cx)
    }

    fn is_end_stream(&self) -> bool {
        self.body.is_end_stream()
    }

    fn size_hint(&self) -> http_body::SizeHint {
        self.body.size_hint()
    }
}
