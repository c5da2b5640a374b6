//! The endpoints (docs/contract.md §4, §5).
//!
//! Every computation — parsing and validating a body, planning, mobility,
//! serialising the answer — runs on the worker pool; the handlers only
//! admit, hand over and wrap the bytes. Answers are serialised exactly as
//! the CLI does (`serde_json` compact), so `POST /v1/plan` and
//! `viapoint plan` agree byte for byte except `stats.elapsed_ms`.

use crate::api::export::ExportFormat;
use crate::api::problem::Problem;
use crate::api::response::Plan;
use crate::api::{BatchItem, BatchRequest, Engine};
use crate::core::plan::Verdict;
use crate::service::app::AppState;
use crate::service::batch;
use crate::service::body::JsonBody;
use crate::service::errors::ApiError;
use crate::service::hooks::PanicAt;
use crate::service::metrics::Outcome;
use crate::service::negotiate::{self, PlanFormat};
use crate::service::pool::Panicked;
use axum::body::Bytes;
use axum::extract::rejection::PathRejection;
use axum::extract::{Path, RawQuery, State};
use axum::http::{header, HeaderMap, HeaderName, HeaderValue, StatusCode};
use axum::response::{IntoResponse, Response};
use std::collections::BTreeMap;
use tracing::error;

/// The OpenAPI document, served as shipped at the repository root.
pub const OPENAPI_YAML: &str = include_str!("../../openapi.yaml");

/// The built-in skeletons, serialised once at start-up (they never change).
#[derive(Debug)]
pub struct Catalogue {
    /// `{"skeletons":[..]}`.
    list: Bytes,
    /// Each skeleton's JSON by name.
    by_name: BTreeMap<String, Bytes>,
}

impl Catalogue {
    /// Serialises the engine's built-ins.
    pub fn new(engine: &Engine) -> Self {
        let specs = engine.skeletons();
        // Skeleton specs hold finite numbers and strings: serialising cannot fail.
        // A struct, not `json!`, so each skeleton keeps its field order.
        #[derive(serde::Serialize)]
        struct List<'a> {
            skeletons: &'a [crate::core::skeleton::SkeletonSpec],
        }
        let list = serde_json::to_vec(&List { skeletons: &specs }).expect("skeletons serialise");
        let by_name = specs
            .iter()
            .map(|s| (s.name.clone(), Bytes::from(serde_json::to_vec(s).expect("skeletons serialise"))))
            .collect();
        Self { list: Bytes::from(list), by_name }
    }
}

/// A computed answer and what it means for the metrics.
struct Answer {
    body: Vec<u8>,
    outcome: Outcome,
}

impl Answer {
    fn plan(p: &Plan) -> Self {
        Self { body: to_json(p), outcome: Outcome::of_plan(p) }
    }

    fn item(item: &BatchItem) -> Self {
        let outcome = match item {
            BatchItem::Plan(p) => Outcome::of_plan(p),
            BatchItem::Error(_) => Outcome::Invalid,
        };
        Self { body: to_json(item), outcome }
    }
}

fn to_json<T: serde::Serialize>(v: &T) -> Vec<u8> {
    // Answers hold only finite numbers and strings: serialising cannot fail.
    serde_json::to_vec(v).expect("answers serialise")
}

/// Admits a request (503 when the pool is full) and runs `job` on a worker
/// with the engine, arming the test panic hook when enabled.
async fn on_pool<T: Send + 'static>(
    s: &AppState,
    headers: &HeaderMap,
    job: impl FnOnce(&Engine) -> T + Send + 'static,
) -> Result<Result<T, Panicked>, ApiError> {
    let ticket = s.pool.admit()?;
    let engine = s.engine.clone();
    let panic = PanicAt::from_headers(s.test_hooks, headers).job();
    Ok(ticket
        .run(move || {
            PanicAt::trigger(panic);
            job(&engine)
        })
        .await)
}

/// `POST /v1/plan`: the JSON answer, or by the `Accept` header a glTF or
/// BVH file ([`negotiate`]).
pub async fn plan(
    State(s): State<AppState>,
    headers: HeaderMap,
    RawQuery(query): RawQuery,
    JsonBody(body): JsonBody,
) -> Result<Response, ApiError> {
    let format = negotiate::plan_format(&headers)?;
    let rate = negotiate::rate_hz(query.as_deref(), format)?;
    let PlanFormat::Export(format) = format else {
        return plan_json(s, headers, body).await;
    };
    let result = on_pool(&s, &headers, move |engine| {
        engine.export_bytes(&body, format, rate, "rate_hz").map(|(file, p)| (file, Outcome::of_plan(&p), p.status))
    })
    .await?;
    match result {
        Ok(Ok((file, outcome, status))) => {
            s.metrics.observe_plan(&outcome);
            let status = match status {
                Verdict::CollisionFree => HeaderValue::from_static("collision_free"),
                Verdict::Unresolved => HeaderValue::from_static("unresolved"),
            };
            let disposition = match format {
                ExportFormat::Gltf => HeaderValue::from_static("attachment; filename=\"plan.glb\""),
                ExportFormat::Bvh => HeaderValue::from_static("attachment; filename=\"plan.bvh\""),
            };
            let headers = [
                (header::CONTENT_TYPE, HeaderValue::from_static(format.media_type())),
                (header::CONTENT_DISPOSITION, disposition),
                (header::VARY, HeaderValue::from_static("accept")),
                (X_VIAPOINT_STATUS, status),
            ];
            Ok((StatusCode::OK, headers, file).into_response())
        }
        Ok(Err(problem)) => {
            s.metrics.observe_plan(&Outcome::Invalid);
            Err(problem.into())
        }
        Err(panicked) => {
            s.metrics.observe_plan(&Outcome::Failed);
            Err(panicked.into())
        }
    }
}

/// The plan's status on a glTF or BVH answer, which has no JSON to carry it.
pub const X_VIAPOINT_STATUS: HeaderName = HeaderName::from_static("x-viapoint-status");

/// `POST /v1/plan` answered in JSON.
async fn plan_json(s: AppState, headers: HeaderMap, body: Bytes) -> Result<Response, ApiError> {
    let result = on_pool(&s, &headers, move |engine| engine.plan_bytes(&body).map(|p| Answer::plan(&p))).await?;
    match result {
        Ok(Ok(answer)) => {
            s.metrics.observe_plan(&answer.outcome);
            let mut res = json(StatusCode::OK, answer.body);
            res.headers_mut().insert(header::VARY, HeaderValue::from_static("accept"));
            Ok(res)
        }
        Ok(Err(problem)) => {
            s.metrics.observe_plan(&Outcome::Invalid);
            Err(problem.into())
        }
        Err(panicked) => {
            s.metrics.observe_plan(&Outcome::Failed);
            Err(panicked.into())
        }
    }
}

/// `POST /v1/plan/batch`: one admission, the envelope parsed and checked
/// on a worker, then every item on the pool in parallel ([`batch::fan_out`]);
/// answered in request order, each item a plan or a problem.
pub async fn batch(
    State(s): State<AppState>,
    headers: HeaderMap,
    JsonBody(body): JsonBody,
) -> Result<Response, ApiError> {
    let ticket = s.pool.admit()?;
    let panic = PanicAt::from_headers(s.test_hooks, &headers);
    let engine = s.engine.clone();
    let envelope = ticket
        .run(move || -> Result<BatchRequest, Problem> {
            let envelope: BatchRequest = engine.parse(&body)?;
            batch::check_envelope(envelope.requests.len(), engine.limits())?;
            Ok(envelope)
        })
        .await??;

    let engine = s.engine.clone();
    let job = move |request| Answer::item(&engine.plan_value(request));
    let metrics = s.metrics.clone();
    let settle = move |i: usize, result: Result<Answer, Panicked>| {
        let answer = result.unwrap_or_else(|panicked| {
            error!(item = i, detail = %panicked.0, "internal error in a batch item");
            Answer { body: to_json(&BatchItem::Error(Problem::internal())), outcome: Outcome::Failed }
        });
        metrics.observe_plan(&answer.outcome);
        answer.body
    };
    let results = batch::fan_out(&ticket, panic, envelope.requests, job, settle).await;
    let mut out = Vec::with_capacity(16 + results.iter().map(|r| r.len() + 1).sum::<usize>());
    out.extend_from_slice(b"{\"results\":[");
    for (i, r) in results.iter().enumerate() {
        if i > 0 {
            out.push(b',');
        }
        out.extend_from_slice(r);
    }
    out.extend_from_slice(b"]}");
    Ok(json(StatusCode::OK, out))
}

/// `POST /v1/mobility`.
pub async fn mobility(
    State(s): State<AppState>,
    headers: HeaderMap,
    JsonBody(body): JsonBody,
) -> Result<Response, ApiError> {
    let answer = on_pool(&s, &headers, move |engine| engine.mobility_bytes(&body).map(|m| to_json(&m))).await???;
    Ok(json(StatusCode::OK, answer))
}

/// `GET /v1/skeletons`.
pub async fn skeletons(State(s): State<AppState>) -> Response {
    json(StatusCode::OK, s.catalogue.list.clone())
}

/// `GET /v1/skeletons/{name}`.
pub async fn skeleton(
    State(s): State<AppState>,
    name: Result<Path<String>, PathRejection>,
) -> Result<Response, ApiError> {
    let Path(name) = name.map_err(|e| Problem::new(400, "bad-path", "Bad path", e.body_text()))?;
    match s.catalogue.by_name.get(&name) {
        Some(body) => Ok(json(StatusCode::OK, body.clone())),
        None => Err(ApiError::UnknownSkeleton { name, known: s.catalogue.by_name.keys().cloned().collect() }),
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
