//! The endpoints (docs/contract.md §4, §5, §7).
//!
//! Every computation — parsing and validating a body, planning, mobility,
//! serialising the answer — runs on the worker pool; the handlers only
//! admit, hand over and wrap the bytes. Answers are serialised exactly as
//! the CLI does (`serde_json` compact), so `POST /v1/plan` and
//! `viapoint plan` agree byte for byte except `stats.elapsed_ms`.

use crate::api::export::ExportFormat;
use crate::api::import::PARSE_BYTES_PER_BODY_BYTE;
use crate::api::problem::Problem;
use crate::api::request::parse_batch;
use crate::api::BatchItem;
use crate::service::answer::{held, on_pool, refused, status_value, X_VIAPOINT_STATUS};
use crate::service::batch;
use crate::service::body::JsonBody;
use crate::service::budget::{check_answer_frames, reserve_within, to_json_within, AnswerCap, Hold};
use crate::service::errors::ApiError;
use crate::service::hooks::{Delay, DelayAt, PanicAt};
use crate::service::metrics::Outcome;
use crate::service::negotiate::{self, PlanFormat};
use crate::service::pool::{Panicked, Ticket};
use crate::service::rig::PlanBody;
use crate::service::server::{Computing, ConnectionActivity};
use crate::service::state::AppState;
use crate::service::streamed::{self, StreamedAnswer};
use axum::body::Bytes;
use axum::extract::rejection::PathRejection;
use axum::extract::{Extension, Path, RawQuery, State};
use axum::http::{header, HeaderMap, HeaderValue, StatusCode};
use axum::response::{IntoResponse, Response};
use std::sync::Arc;
use tracing::{error, Instrument};

/// The OpenAPI document, served as shipped at the repository root.
pub const OPENAPI_YAML: &str = include_str!("../../openapi.yaml");

/// A computed answer, the budget it holds, and what it means for the metrics.
struct Answer {
    body: Vec<u8>,
    hold: Hold,
    outcome: Outcome,
}

/// A batch item's answer on its way to the sender ([`send_batch`]).
struct ItemAnswer {
    body: Vec<u8>,
    hold: Hold,
    /// Whether `body` is charged against the answer cap: an answer written
    /// within the bounds is; a problem written outside them (the item too
    /// large on its own, the budget spent, a panic) is not.
    capped: bool,
}

impl ItemAnswer {
    /// A problem written outside the bounds (it is small).
    fn problem(problem: Problem) -> Self {
        Self { body: to_json(&BatchItem::Error(problem)), hold: Hold::default(), capped: false }
    }
}

fn to_json<T: serde::Serialize>(v: &T) -> Vec<u8> {
    // Answers hold only finite numbers and strings: serialising cannot fail.
    serde_json::to_vec(v).expect("answers serialise")
}

/// `POST /v1/plan`: the JSON answer, or by the `Accept` header a glTF or
/// BVH file ([`negotiate`]); a glTF scene as the body is planned as a rig
/// and answered as the same file, corrected ([`crate::service::rig`]).
pub async fn plan(
    State(s): State<AppState>,
    headers: HeaderMap,
    RawQuery(query): RawQuery,
    body: PlanBody,
) -> Result<Response, ApiError> {
    let (body, hold) = match body {
        PlanBody::Json(body, hold) => (body, hold),
        PlanBody::Glb(body, hold) => return crate::service::rig::plan(s, headers, query, body, hold).await,
    };
    let format = negotiate::plan_format(&headers)?;
    let rate = negotiate::rate_hz(query.as_deref(), format)?;
    let PlanFormat::Export(format) = format else {
        return plan_json(s, headers, body, hold).await;
    };
    let (budget, cap) = (s.budget.clone(), s.max_answer_bytes);
    let work = on_pool(&s, &headers, move |engine| -> Result<_, ApiError> {
        let (file, p) = engine.export_bytes(&body, format, rate, "rate_hz")?;
        // A file's size is known once it is written (`--max-output-frames`
        // bounds how large that can be); from then on it is held within
        // the same bounds as a JSON answer until it is sent.
        let file_hold = reserve_within(file.len(), cap, &budget).map_err(refused)?;
        Ok((file, file_hold, Outcome::of_plan(&p), p.status))
    });
    let result = s.shutdown.in_time(work).await??;
    match result {
        Ok(Ok((file, file_hold, outcome, status))) => {
            s.metrics.observe_plan(&outcome);
            let mut hold = hold;
            hold.merge(file_hold);
            let disposition = match format {
                ExportFormat::Gltf => HeaderValue::from_static("attachment; filename=\"plan.glb\""),
                ExportFormat::Bvh => HeaderValue::from_static("attachment; filename=\"plan.bvh\""),
            };
            let headers = [
                (header::CONTENT_TYPE, HeaderValue::from_static(format.media_type())),
                (header::CONTENT_DISPOSITION, disposition),
                (header::VARY, HeaderValue::from_static("accept")),
                (X_VIAPOINT_STATUS, status_value(status)),
            ];
            Ok(held((StatusCode::OK, headers, file).into_response(), hold))
        }
        Ok(Err(e)) => {
            s.metrics.observe_plan(&Outcome::Invalid);
            Err(e)
        }
        Err(panicked) => {
            s.metrics.observe_plan(&Outcome::Failed);
            Err(panicked.into())
        }
    }
}

/// `POST /v1/plan` answered in JSON: the body read within the limits, the
/// answer within `--max-answer-frames`, `--max-answer-bytes` and the
/// memory budget.
async fn plan_json(s: AppState, headers: HeaderMap, body: Bytes, mut hold: Hold) -> Result<Response, ApiError> {
    let (budget, cap, max_frames) = (s.budget.clone(), s.max_answer_bytes, s.max_answer_frames);
    let delay = Delay::from_headers(s.test_hooks, &headers);
    let work = on_pool(&s, &headers, move |engine| -> Result<Answer, ApiError> {
        let started = std::time::Instant::now();
        let (request, scanned) = engine.parse_plan(&body)?;
        check_answer_frames(engine.answer_frames(&scanned, None), max_frames, "options.frames")?;
        let plan = delay.plan(engine, request, started)?;
        let (body, hold) = to_json_within(&plan, cap, &budget).map_err(refused)?;
        Ok(Answer { body, hold, outcome: Outcome::of_plan(&plan) })
    });
    let result = s.shutdown.in_time(work).await??;
    match result {
        Ok(Ok(answer)) => {
            s.metrics.observe_plan(&answer.outcome);
            hold.merge(answer.hold);
            let mut res = held(json(StatusCode::OK, answer.body), hold);
            res.headers_mut().insert(header::VARY, HeaderValue::from_static("accept"));
            Ok(res)
        }
        Ok(Err(e)) => {
            s.metrics.observe_plan(&Outcome::Invalid);
            Err(e)
        }
        Err(panicked) => {
            s.metrics.observe_plan(&Outcome::Failed);
            Err(panicked.into())
        }
    }
}

/// `POST /v1/plan/batch`: one admission, the envelope checked on a worker
/// (its items kept as byte ranges of the body, not built), then every item
/// parsed and planned on the pool in parallel ([`batch::fan_out`]); the
/// answer within `--max-answer-bytes` and the memory budget, each item a
/// plan or a problem.
///
/// A bad envelope is its own answer (422, 400, 503). Once the envelope is
/// valid the answer is 200 and streams: its head at once, then each item
/// as soon as it and every item before it are done, in request order
/// (docs/service.md "Memory").
pub async fn batch(
    State(s): State<AppState>,
    headers: HeaderMap,
    connection: Option<Extension<ConnectionActivity>>,
    JsonBody(body, hold): JsonBody,
) -> Result<Response, ApiError> {
    // A wait in the waiting room ends at shutdown's answer-by moment too.
    let ticket = s.shutdown.in_time(s.pool.admit(None)).await??;
    let engine = s.engine.clone();
    let max_frames = s.max_answer_frames;
    let whole = body.clone();
    let envelope = ticket.run(move || -> Result<Vec<std::ops::Range<usize>>, Problem> {
        let (ranges, scanned) = parse_batch(&whole, engine.limits())?;
        batch::check_envelope(ranges.len(), engine.limits())?;
        check_answer_frames(engine.answer_frames(&scanned, Some(ranges.len())), max_frames, "requests")?;
        Ok(ranges)
    });
    let ranges = s.shutdown.in_time(envelope).await???;
    let items: Vec<Bytes> = ranges.into_iter().map(|r| body.slice(r)).collect();
    drop(body);
    let computing = connection.map(|Extension(c)| c.computing());
    Ok(stream_batch(&s, &headers, items, hold, ticket, computing))
}

/// Pieces of a batch answer queued ahead of the client at most: the
/// opening, then an item and a comma each.
const BATCH_PIECES: usize = 16;

/// Plans the items of a valid batch and answers 200 with a body streamed
/// from a task: `{"results":[`, each item's JSON as soon as it and every
/// item before it are done, `,` between them, `]}` — byte for byte the
/// answer gathered whole.
///
/// Each item is written within the memory budget and within
/// `--max-answer-bytes` on its own; the cap is then charged in request
/// order as the items are sent ([`send_batch`]), so the same request always
/// gives the same items, whichever finished first.
///
/// Each item's buffer is sent as it is and keeps its share of the budget
/// until hyper takes the next piece ([`streamed`]). A client that stops
/// reading fills the channel and stops the sender, nothing else: its items
/// still compute (their answers held, and charged, until sent), and other
/// requests go on. The request body's share (`body_hold`), the connection's
/// computing mark and the batch's admission place are given back when the
/// last item's job is done, even if the answer is not read yet. At the
/// shutdown's answer-by moment, each item still without its answer is sent
/// as a 503 `shutting-down` item and the answer ends.
fn stream_batch(
    s: &AppState,
    headers: &HeaderMap,
    items: Vec<Bytes>,
    body_hold: Hold,
    ticket: Ticket,
    computing: Option<Computing>,
) -> Response {
    let panic = PanicAt::from_headers(s.test_hooks, headers);
    let delay = DelayAt::from_headers(s.test_hooks, headers);
    let engine = s.engine.clone();
    let (max_bytes, budget) = (s.max_answer_bytes, s.budget.clone());
    // Held by every item's job (each holds a clone of this closure), so
    // given back when the last job is done: the items' bytes are slices of
    // the body, which lives until then.
    let shared = Arc::new((body_hold, computing));
    let job = move |i: usize, item: Bytes| {
        let _shared = &shared;
        let answer = delay.item(i).plan_item(&engine, &item);
        drop(item);
        let outcome = match &answer {
            BatchItem::Plan(p) => Outcome::of_plan(p),
            BatchItem::Error(_) => Outcome::Invalid,
        };
        let answer = match to_json_within(&answer, max_bytes, &budget) {
            Ok((body, hold)) => ItemAnswer { body, hold, capped: true },
            Err(r) => ItemAnswer::problem(refused(r).problem()),
        };
        (answer, outcome)
    };
    let metrics = s.metrics.clone();
    let settle = move |i: usize, result: Result<(ItemAnswer, Outcome), Panicked>| {
        let (answer, outcome) = result.unwrap_or_else(|panicked| {
            error!(item = i, detail = %panicked.0, "internal error in a batch item");
            (ItemAnswer::problem(Problem::internal()), Outcome::Failed)
        });
        metrics.observe_plan(&outcome);
        answer
    };
    let answers = batch::fan_out(&ticket, panic, items, job, settle);
    // The items hold the admission place from here on.
    drop(ticket);
    let (tx, body) = streamed::channel(BATCH_PIECES);
    let late = s.shutdown.answer_by_passed();
    tokio::spawn(send_batch(answers, AnswerCap::new(max_bytes), tx, late).in_current_span());
    let mut res = json(StatusCode::OK, axum::body::Body::new(body));
    res.extensions_mut().insert(StreamedAnswer);
    res
}

/// Sends the batch answer's pieces in order; returns when the answer is
/// complete or the client went away (dropping `answers` then drops the
/// answers still to come).
///
/// Each item's answer is charged against `cap` as it comes up, in request
/// order: one whose bytes would pass what is left of the cap is sent as
/// the `answer-too-large` problem instead, and its bytes and their share
/// of the budget are given back (a later, smaller item may still fit).
async fn send_batch(
    mut answers: batch::InOrder<ItemAnswer>,
    mut cap: AnswerCap,
    tx: streamed::Sender,
    late: impl std::future::Future<Output = ()>,
) {
    let count = answers.count();
    tokio::pin!(late);
    let mut past_answer_by = false;
    let piece = |b: &'static [u8]| (Bytes::from_static(b), Hold::default());
    let mut pieces = vec![piece(b"{\"results\":[")];
    for i in 0..count {
        if i > 0 {
            pieces.push(piece(b","));
        }
        for (bytes, hold) in pieces.drain(..) {
            if tx.send(bytes, hold).await.is_err() {
                return;
            }
        }
        let answer = if past_answer_by {
            answers.next_now()
        } else {
            tokio::select! {
                answer = answers.next() => answer,
                () = &mut late => {
                    past_answer_by = true;
                    answers.next_now()
                }
                () = tx.closed() => return,
            }
        };
        let answer = match answer {
            Some(a) if a.capped => match cap.charge(a.body.len()) {
                Ok(()) => a,
                // Dropping `a` gives its bytes and their budget back.
                Err(r) => ItemAnswer::problem(refused(r).problem()),
            },
            Some(a) => a,
            // Shutdown's answer-by moment passed before this item was done.
            None => ItemAnswer::problem(ApiError::ShutDown.problem()),
        };
        pieces.push((Bytes::from(answer.body), answer.hold));
    }
    pieces.push(piece(b"]}"));
    for (bytes, hold) in pieces {
        if tx.send(bytes, hold).await.is_err() {
            return;
        }
    }
}

/// `POST /v1/mobility`.
pub async fn mobility(
    State(s): State<AppState>,
    headers: HeaderMap,
    JsonBody(body, _hold): JsonBody,
) -> Result<Response, ApiError> {
    let delay = Delay::from_headers(s.test_hooks, &headers);
    let work = on_pool(&s, &headers, move |engine| {
        let request = engine.parse(&body)?;
        // Mobility has no compute deadline: the test hook holds its full time.
        delay.hold(None);
        engine.mobility(request).map(|m| to_json(&m))
    });
    let answer = s.shutdown.in_time(work).await????;
    Ok(json(StatusCode::OK, answer))
}

/// `POST /v1/import/bvh`: keyframes from a BVH clip, parsed and mapped on
/// a worker. Besides the body's own share, the parsed clip's is reserved
/// in the memory budget before it is parsed (a clip's numbers take up to
/// [`PARSE_BYTES_PER_BODY_BYTE`] times its text), so a large clip is
/// refused with 503 rather than parsed past the budget.
pub async fn import_bvh(
    State(s): State<AppState>,
    headers: HeaderMap,
    JsonBody(body, _hold): JsonBody,
) -> Result<Response, ApiError> {
    let parsing = s
        .budget
        .try_reserve(PARSE_BYTES_PER_BODY_BYTE.saturating_mul(body.len()))
        .map_err(|e| ApiError::OverBudget { total: e.total })?;
    let work = on_pool(&s, &headers, move |engine| {
        let answer = engine.import_bvh_bytes(&body).map(|a| to_json(&a));
        drop(parsing);
        answer
    });
    let answer = s.shutdown.in_time(work).await????;
    Ok(json(StatusCode::OK, answer))
}

/// `GET /v1/skeletons`.
pub async fn skeletons(State(s): State<AppState>) -> Response {
    json(StatusCode::OK, s.catalogue.list())
}

/// `GET /v1/skeletons/{name}`.
pub async fn skeleton(
    State(s): State<AppState>,
    name: Result<Path<String>, PathRejection>,
) -> Result<Response, ApiError> {
    let Path(name) = name.map_err(|e| Problem::new(400, "bad-path", "Bad path", e.body_text()))?;
    match s.catalogue.get(&name) {
        Some(body) => Ok(json(StatusCode::OK, body)),
        None => Err(ApiError::UnknownSkeleton { name, known: s.catalogue.names() }),
    }
}

/// `GET /healthz`: the process is up and answering.
pub async fn healthz() -> Response {
    json(StatusCode::OK, &br#"{"status":"ok"}"#[..])
}

/// `GET /readyz`: ready for work unless shutting down; reports the pool.
pub async fn readyz(State(s): State<AppState>) -> Result<Response, ApiError> {
    if s.is_draining() {
        return Err(ApiError::Draining);
    }
    #[derive(serde::Serialize)]
    struct Ready {
        status: &'static str,
        workers: usize,
        busy: usize,
        queue: usize,
    }
    let body = Ready { status: "ready", workers: s.pool.workers(), busy: s.pool.busy(), queue: s.pool.queue() };
    Ok(json(StatusCode::OK, to_json(&body)))
}

/// `GET /metrics`.
pub async fn metrics(State(s): State<AppState>) -> Response {
    let ct = HeaderValue::from_static("application/openmetrics-text; version=1.0.0; charset=utf-8");
    ([(header::CONTENT_TYPE, ct)], s.metrics.encode()).into_response()
}

/// `GET /openapi.yaml`.
pub async fn openapi() -> Response {
    ([(header::CONTENT_TYPE, HeaderValue::from_static("application/yaml"))], OPENAPI_YAML).into_response()
}

fn json(status: StatusCode, body: impl Into<axum::body::Body>) -> Response {
    (status, [(header::CONTENT_TYPE, HeaderValue::from_static("application/json"))], body.into()).into_response()
}
