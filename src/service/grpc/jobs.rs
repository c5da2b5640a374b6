//! A call's work on the pool, shared by the unary calls of `planner` and
//! the scenes of a `PlanStream` (`stream`): admission within the call's
//! deadline, the plan and export jobs a worker runs, and what became of
//! them, counted. Its own module so that the service and the stream both
//! use it without importing each other.

use super::convert;
use super::proto;
use super::status::Failure;
use crate::api::request::scan::{AnswerShape, Scanned};
use crate::api::Engine;
use crate::service::budget::{check_answer_frames, reserve_within, Hold};
use crate::service::hooks::{Delay, PanicAt};
use crate::service::metrics::Outcome;
use crate::service::pool::{Panicked, Ticket};
use crate::service::state::AppState;
use prost::Message;
use std::time::{Duration, Instant};
use tracing::error;

/// Of the time left of a call's gRPC deadline when a worker takes its job,
/// the planner may use this fraction; the rest is for the final check,
/// the conversion and the trip back, so the answer (with reason
/// `DEADLINE` for what it could not correct) reaches the client in time.
pub const GRPC_DEADLINE_SHARE: f64 = 0.75;

/// Lowers the plan's compute deadline to its share of what is left of the
/// call's gRPC deadline, counted from now (when a worker took the job).
pub(super) fn cap_deadline(
    options: &mut Option<crate::api::OptionsSpec>,
    deadline: Option<Instant>,
) -> Result<(), Failure> {
    let Some(deadline) = deadline else { return Ok(()) };
    let left = deadline.saturating_duration_since(Instant::now()).mul_f64(GRPC_DEADLINE_SHARE);
    if left < Duration::from_millis(1) {
        return Err(Failure::Deadline);
    }
    let left_ms = u64::try_from(left.as_millis()).unwrap_or(u64::MAX);
    let o = options.get_or_insert_with(Default::default);
    o.deadline_ms = Some(o.deadline_ms.map_or(left_ms, |d| d.min(left_ms)));
    Ok(())
}

/// One plan on a worker: protobuf in, protobuf out, the JSON side's engine
/// between; `delay` is the test hook's hold (none outside the tests),
/// within the compute deadline `cap_deadline` sets.
pub(super) fn plan_job(
    engine: &Engine,
    msg: proto::PlanRequest,
    deadline: Option<Instant>,
    panic: bool,
    delay: Delay,
) -> Result<(proto::Plan, Outcome), Failure> {
    PanicAt::trigger(panic);
    let started = Instant::now();
    let mut req = convert::plan_request(msg)?;
    cap_deadline(&mut req.options, deadline)?;
    let plan = delay.plan(engine, req, started)?;
    Ok((convert::plan(&plan), Outcome::of_plan(&plan)))
}

/// One plan on a worker within the JSON answer's bounds, as `Plan` and each
/// `PlanStream` scene answer: too many sampled frames is refused before any
/// planning (and counted as an invalid plan); the answer is sized before
/// tonic encodes it, so one over `cap` is never encoded, and its bytes are
/// reserved from `budget` while held.
pub(super) fn bounded_plan_job(
    engine: &Engine,
    msg: proto::PlanRequest,
    deadline: Option<Instant>,
    panic: bool,
    delay: Delay,
    (cap, max_frames, budget): (usize, u64, &crate::service::budget::MemoryBudget),
) -> Result<((proto::Plan, Hold), Outcome), Failure> {
    let scanned = Scanned { body: answer_shape(&msg), ..Scanned::default() };
    check_answer_frames(engine.answer_frames(&scanned, None), max_frames, "options.frames")?;
    let (plan, outcome) = plan_job(engine, msg, deadline, panic, delay)?;
    let hold = reserve_within(plan.encoded_len(), cap, budget)?;
    Ok(((plan, hold), outcome))
}

/// One export on a worker: the plan request converted, planned and
/// written by the HTTP export's own path ([`Engine::export_request`]).
pub(super) fn export_job(
    engine: &Engine,
    msg: proto::ExportRequest,
    deadline: Option<Instant>,
    panic: bool,
) -> Result<(proto::ExportResponse, Outcome), Failure> {
    PanicAt::trigger(panic);
    let started = Instant::now();
    let (mut req, format, rate) = convert::export_request(msg)?;
    cap_deadline(&mut req.options, deadline)?;
    let mut exports = engine.export_request(req, &[format], rate, "rate_hz", started)?;
    let response = proto::ExportResponse {
        data: exports.files.remove(0),
        media_type: format.media_type().to_owned(),
        status: convert::plan_status(exports.plan.status),
    };
    Ok((response, Outcome::of_plan(&exports.plan)))
}

/// Admits a call to the pool (after a wait in the waiting room, within its
/// gRPC deadline), unless shutdown's answer-by moment comes first.
pub(super) async fn admit(state: &AppState, deadline: Option<Instant>) -> Result<Ticket, Failure> {
    match state.shutdown.in_time(state.pool.admit(deadline)).await {
        Ok(admitted) => Ok(admitted?),
        Err(_) => Err(Failure::ShutDown),
    }
}

/// A unary call's work, answered `UNAVAILABLE` (the JSON side's 503
/// `shutting-down`) if it is still without its answer at shutdown's
/// answer-by moment; its worker finishes in the background.
pub(super) async fn in_time<T>(
    state: &AppState,
    work: impl std::future::Future<Output = Result<T, Failure>>,
) -> Result<T, Failure> {
    state.shutdown.in_time(work).await.unwrap_or(Err(Failure::ShutDown))
}

/// Runs one plan on the pool within the answer's bounds
/// ([`bounded_plan_job`]) and counts its outcome.
pub(super) async fn run_plan(
    state: &AppState,
    ticket: &Ticket,
    msg: proto::PlanRequest,
    deadline: Option<Instant>,
    panic: bool,
    delay: Delay,
) -> Result<(proto::Plan, Hold), Failure> {
    let (engine, budget) = (state.engine.clone(), state.budget.clone());
    let (cap, max_frames) = (state.max_answer_bytes, state.max_answer_frames);
    let job = move || bounded_plan_job(&engine, msg, deadline, panic, delay, (cap, max_frames, &budget));
    settle_plan(state, ticket.run(job).await)
}

/// What became of a plan job (or an export) on the pool: its answer, or
/// why it failed; counts the plan's outcome.
pub(super) fn settle_plan<T>(
    state: &AppState,
    ran: Result<Result<(T, Outcome), Failure>, Panicked>,
) -> Result<T, Failure> {
    let result = ran.unwrap_or_else(|panicked| Err(Failure::from(panicked)));
    match result {
        Ok((plan, outcome)) => {
            state.metrics.observe_plan(&outcome);
            Ok(plan)
        }
        Err(f) => {
            if let Some(o) = f.outcome() {
                state.metrics.observe_plan(&o);
            }
            Err(f)
        }
    }
}

/// What a plan request asks its answer to hold, as far as its size goes:
/// what the JSON side reads from a body's `options` ([`AnswerShape`]).
pub(super) fn answer_shape(msg: &proto::PlanRequest) -> AnswerShape {
    let options = msg.options.as_ref();
    AnswerShape {
        frames: options.and_then(|o| o.frames).map(u64::from),
        include_frames: options.and_then(|o| o.include_frames),
    }
}

/// A batch item or stream scene that failed, as the problem its result carries.
pub(super) fn item_problem(f: &Failure, what: &str) -> proto::Problem {
    if let Failure::Internal(detail) = f {
        error!(%detail, "internal error in {what}");
    }
    convert::problem(&f.problem())
}
