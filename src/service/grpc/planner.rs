//! The `viapoint.v1.Planner` service: the JSON endpoints' twins.
//!
//! Each call does what its HTTP handler does (see `handlers`): it checks
//! the token, takes an admission ticket from the same pool (or answers
//! RESOURCE_EXHAUSTED at once), and runs the conversion from protobuf, the
//! engine and the conversion back on a worker. `Export` writes its file
//! with the HTTP export's own code, so the bytes are the same. Batch items go through the
//! same envelope check and fan-out as HTTP batch items
//! ([`batch`]); stream scenes share the workers alike.

use super::convert;
use super::proto::{self, planner_server::Planner};
use super::status::{Call, Failure};
use crate::api::problem::Problem;
use crate::api::Engine;
use crate::service::app::AppState;
use crate::service::batch;
use crate::service::hooks::{Delay, PanicAt};
use crate::service::metrics::Outcome;
use crate::service::pool::{Panicked, Ticket};
use std::collections::BTreeMap;
use std::pin::Pin;
use std::sync::Arc;
use std::time::{Duration, Instant};
use tokio::sync::{mpsc, watch};
use tokio::task::JoinSet;
use tokio_stream::wrappers::ReceiverStream;
use tonic::{Request, Response, Status, Streaming};
use tracing::{error, Instrument};

/// The service; cheap to clone.
#[derive(Clone)]
pub struct PlannerService {
    state: AppState,
    /// The built-in skeletons, converted once.
    skeletons: Arc<BTreeMap<String, proto::Skeleton>>,
    /// Turns true when shutdown begins: streams stop reading new scenes.
    stop: watch::Receiver<bool>,
}

impl PlannerService {
    /// The service over the HTTP side's state.
    pub fn new(state: AppState, stop: watch::Receiver<bool>) -> Self {
        let skeletons = state.engine.skeletons().iter().map(|s| (s.name.clone(), convert::skeleton_spec(s))).collect();
        Self { state, skeletons: Arc::new(skeletons), stop }
    }

    /// Scenes of one stream planned or waiting at once: enough to keep every
    /// worker busy, and never more than the pool admits, so one stream alone
    /// is never refused for overload.
    fn stream_window(&self) -> usize {
        let (w, q) = (self.state.pool.workers(), self.state.pool.queue());
        (2 * w).min(w + q).max(1)
    }
}

/// Of the time left of a call's gRPC deadline when a worker takes its job,
/// the planner may use this fraction; the rest is for the final check,
/// the conversion and the trip back, so the answer (with reason
/// `DEADLINE` for what it could not correct) reaches the client in time.
pub const GRPC_DEADLINE_SHARE: f64 = 0.75;

/// Lowers the plan's compute deadline to its share of what is left of the
/// call's gRPC deadline, counted from now (when a worker took the job).
fn cap_deadline(options: &mut Option<crate::api::OptionsSpec>, deadline: Option<Instant>) -> Result<(), Failure> {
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
fn plan_job(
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

/// One export on a worker: the plan request converted, planned and
/// written by the HTTP export's own path ([`Engine::export_request`]).
fn export_job(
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

/// Runs one plan on the pool and counts its outcome.
async fn run_plan(
    state: &AppState,
    ticket: &Ticket,
    msg: proto::PlanRequest,
    deadline: Option<Instant>,
    panic: bool,
    delay: Delay,
) -> Result<proto::Plan, Failure> {
    let engine = state.engine.clone();
    settle_plan(state, ticket.run(move || plan_job(&engine, msg, deadline, panic, delay)).await)
}

/// What became of a plan job (or an export) on the pool: its answer, or
/// why it failed; counts the plan's outcome.
fn settle_plan<T>(state: &AppState, ran: Result<Result<(T, Outcome), Failure>, Panicked>) -> Result<T, Failure> {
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

/// A batch item or stream scene that failed, as the problem its result carries.
fn item_problem(f: &Failure, what: &str) -> proto::Problem {
    if let Failure::Internal(detail) = f {
        error!(%detail, "internal error in {what}");
    }
    convert::problem(&f.problem())
}

type PlanStreamOut = Pin<Box<dyn tokio_stream::Stream<Item = Result<proto::PlanStreamResponse, Status>> + Send>>;

#[tonic::async_trait]
impl Planner for PlannerService {
    async fn plan(&self, req: Request<proto::PlanRequest>) -> Result<Response<proto::Plan>, Status> {
        let call = Call::begin(&self.state, &req, "Plan");
        // The test hook's hold, from the metadata as from an HTTP header.
        let delay = Delay::from_headers(self.state.test_hooks, req.metadata().as_ref());
        let work = async {
            call.authorize()?;
            let ticket = self.state.pool.admit()?;
            run_plan(&self.state, &ticket, req.into_inner(), call.deadline, call.panic.job(), delay).await
        };
        let result = work.instrument(call.span.clone()).await;
        call.finish(&self.state, result)
    }

    async fn plan_batch(&self, req: Request<proto::BatchRequest>) -> Result<Response<proto::BatchResponse>, Status> {
        let call = Call::begin(&self.state, &req, "PlanBatch");
        let work = async {
            call.authorize()?;
            let ticket = self.state.pool.admit()?;
            let requests = req.into_inner().requests;
            batch::check_envelope(requests.len(), self.state.engine.limits())?;
            let (engine, deadline) = (self.state.engine.clone(), call.deadline);
            // The hook is armed by the fan-out, per item.
            let job = move |_, msg| plan_job(&engine, msg, deadline, false, Delay::default());
            let state = self.state.clone();
            let settle = move |_: usize, ran| {
                let result = Some(match settle_plan(&state, ran) {
                    Ok(plan) => proto::batch_result::Result::Plan(plan),
                    Err(f) => proto::batch_result::Result::Error(item_problem(&f, "a batch item")),
                });
                proto::BatchResult { result }
            };
            let results = batch::fan_out(&ticket, call.panic, requests, job, settle).collect().await;
            Ok(proto::BatchResponse { results })
        };
        let result = work.instrument(call.span.clone()).await;
        call.finish(&self.state, result)
    }

    type PlanStreamStream = PlanStreamOut;

    async fn plan_stream(
        &self,
        req: Request<Streaming<proto::PlanStreamRequest>>,
    ) -> Result<Response<Self::PlanStreamStream>, Status> {
        let call = Call::begin(&self.state, &req, "PlanStream");
        if let Err(f) = call.authorize() {
            return call.finish(&self.state, Err(f));
        }
        let window = self.stream_window();
        let (tx, rx) = mpsc::channel(window);
        let driver = StreamDriver {
            state: self.state.clone(),
            inbound: req.into_inner(),
            tx,
            window,
            deadline: call.deadline,
            panic: call.panic,
            stop: self.stop.clone(),
        };
        let mut res = Response::new(Box::pin(ReceiverStream::new(rx)) as PlanStreamOut);
        call.tag(res.metadata_mut());
        let (span, state) = (call.span.clone(), self.state.clone());
        tokio::spawn(
            async move {
                let status = driver.run().await;
                call.finish_stream(&state, &status);
            }
            .instrument(span),
        );
        Ok(res)
    }

    async fn mobility(
        &self,
        req: Request<proto::MobilityRequest>,
    ) -> Result<Response<proto::MobilityResponse>, Status> {
        let call = Call::begin(&self.state, &req, "Mobility");
        let work = async {
            call.authorize()?;
            let ticket = self.state.pool.admit()?;
            let (engine, msg, panic) = (self.state.engine.clone(), req.into_inner(), call.panic.job());
            let job = move || -> Result<proto::MobilityResponse, Failure> {
                PanicAt::trigger(panic);
                let m = engine.mobility(convert::mobility_request(msg)?)?;
                Ok(convert::mobility(&m))
            };
            ticket.run(job).await?
        };
        let result = work.instrument(call.span.clone()).await;
        call.finish(&self.state, result)
    }

    async fn export(&self, req: Request<proto::ExportRequest>) -> Result<Response<proto::ExportResponse>, Status> {
        let call = Call::begin(&self.state, &req, "Export");
        let work = async {
            call.authorize()?;
            let ticket = self.state.pool.admit()?;
            let (engine, msg, deadline, panic) =
                (self.state.engine.clone(), req.into_inner(), call.deadline, call.panic.job());
            settle_plan(&self.state, ticket.run(move || export_job(&engine, msg, deadline, panic)).await)
        };
        let result = work.instrument(call.span.clone()).await;
        call.finish(&self.state, result)
    }

    async fn list_skeletons(
        &self,
        req: Request<proto::ListSkeletonsRequest>,
    ) -> Result<Response<proto::SkeletonList>, Status> {
        let call = Call::begin(&self.state, &req, "ListSkeletons");
        let result =
            call.authorize().map(|()| proto::SkeletonList { skeletons: self.skeletons.values().cloned().collect() });
        call.finish(&self.state, result)
    }

    async fn get_skeleton(&self, req: Request<proto::GetSkeletonRequest>) -> Result<Response<proto::Skeleton>, Status> {
        let call = Call::begin(&self.state, &req, "GetSkeleton");
        let result = call.authorize().and_then(|()| {
            let name = &req.get_ref().name;
            self.skeletons.get(name).cloned().ok_or_else(|| Failure::UnknownSkeleton {
                name: name.clone(),
                known: self.skeletons.keys().cloned().collect(),
            })
        });
        call.finish(&self.state, result)
    }
}

/// Reads the scenes of one stream, plans each on the pool as soon as it
/// is admitted, and sends each answer as soon as it is ready.
struct StreamDriver {
    state: AppState,
    inbound: Streaming<proto::PlanStreamRequest>,
    tx: mpsc::Sender<Result<proto::PlanStreamResponse, Status>>,
    /// Scenes planned or waiting at once; past it the stream is not read,
    /// so HTTP/2 flow control holds the client back.
    window: usize,
    deadline: Option<Instant>,
    panic: PanicAt,
    stop: watch::Receiver<bool>,
}

impl StreamDriver {
    /// Runs until the client closes its side and every answer is sent, the
    /// client goes away, or shutdown; returns the stream's final status.
    async fn run(mut self) -> Result<(), Failure> {
        let mut in_flight = JoinSet::new();
        let mut index: u64 = 0;
        let mut inbound_done = false;
        let mut stopping = *self.stop.borrow_and_update();
        let mut failure = None;
        loop {
            if in_flight.is_empty() && (inbound_done || stopping) {
                break;
            }
            tokio::select! {
                Some(joined) = in_flight.join_next(), if !in_flight.is_empty() => {
                    let answer: proto::PlanStreamResponse =
                        joined.expect("stream tasks do not panic and are not aborted");
                    if self.tx.send(Ok(answer)).await.is_err() {
                        // The client went away: dropping the set cancels what still waits.
                        return Err(Failure::Cancelled);
                    }
                }
                msg = self.inbound.message(), if !inbound_done && !stopping && in_flight.len() < self.window => {
                    match msg {
                        Ok(Some(scene)) => {
                            let i = index;
                            index += 1;
                            let armed = self.panic.item(usize::try_from(i).unwrap_or(usize::MAX));
                            let (state, deadline) = (self.state.clone(), self.deadline);
                            in_flight.spawn(async move { scene_answer(&state, i, scene, deadline, armed).await }.in_current_span());
                        }
                        Ok(None) => inbound_done = true,
                        Err(status) => {
                            // A broken request stream (reset, bad frame, a message over the size limit).
                            inbound_done = true;
                            failure = Some(Failure::Stream(status));
                        }
                    }
                }
                changed = self.stop.changed(), if !stopping => {
                    stopping = changed.is_err() || *self.stop.borrow();
                }
            }
        }
        if let Some(f) = failure {
            let _ = self.tx.send(Err(f.status())).await;
            return Err(f);
        }
        if stopping && !inbound_done {
            let f = Failure::Draining;
            let _ = self.tx.send(Err(f.status())).await;
            return Err(f);
        }
        Ok(())
    }
}

/// One scene of a stream: admitted on its own, then planned.
async fn scene_answer(
    state: &AppState,
    index: u64,
    scene: proto::PlanStreamRequest,
    deadline: Option<Instant>,
    panic: bool,
) -> proto::PlanStreamResponse {
    use proto::plan_stream_response::Result as R;
    let id = scene.id;
    let result = async {
        let msg =
            scene.request.ok_or_else(|| Failure::from(Problem::field("request", "required: the scene to plan")))?;
        let ticket = state.pool.admit()?;
        run_plan(state, &ticket, msg, deadline, panic, Delay::default()).await
    }
    .await;
    let result = match result {
        Ok(plan) => R::Plan(plan),
        Err(f) => R::Error(item_problem(&f, "a stream scene")),
    };
    proto::PlanStreamResponse { id, index, result: Some(result) }
}
