//! The `viapoint.v1.Planner` service: the JSON endpoints' twins.
//!
//! Each call does what its HTTP handler does (see `handlers`): it checks
//! the token, takes an admission ticket from the same pool (or answers
//! RESOURCE_EXHAUSTED at once), and runs the conversion from protobuf, the
//! engine and the conversion back on a worker (the jobs of `jobs`). `Export` writes its file
//! with the HTTP export's own code, so the bytes are the same. Batch items go through the
//! same envelope check and fan-out as HTTP batch items
//! ([`batch`]); stream scenes share the workers alike.
//!
//! `Plan`, `PlanBatch` and `PlanStream` answers have the JSON answers'
//! bounds ([`budget`](crate::service::budget)): the sampled frames they
//! would hold are checked before any planning (`--max-answer-frames`), and
//! their encoded bytes are held within `--max-answer-bytes` (a batch's
//! items charged in request order, each stream scene's answer on its own)
//! and reserved from the memory budget until the answer is sent
//! ([`HeldAnswer`], `HeldStream`).

use super::convert;
pub use super::jobs::GRPC_DEADLINE_SHARE;
use super::jobs::{admit, answer_shape, export_job, in_time, item_problem, plan_job, run_plan, settle_plan};
use super::proto::{self, planner_server::Planner};
use super::status::{Call, Failure};
use super::stream::{HeldStream, StreamDriver};
use crate::api::request::scan::Scanned;
use crate::service::batch;
use crate::service::budget::{check_answer_frames, reserve_within, AnswerCap, AnswerRefused, Hold};
use crate::service::hooks::{Delay, DelayAt, PanicAt};
use crate::service::metrics::Outcome;
use crate::service::pool::Panicked;
use crate::service::state::AppState;
use prost::Message;
use std::collections::BTreeMap;
use std::pin::Pin;
use std::sync::{Arc, Mutex};
use tokio::sync::{mpsc, watch};
use tonic::{Request, Response, Status, Streaming};
use tracing::Instrument;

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

/// An answer's share of the memory budget, as a response extension: the
/// gRPC router's middleware ([`observe`](super::observe)) moves it onto the
/// answer's body, which gives it back once the body is sent or dropped
/// (tonic encodes the message only as the body is sent, so the bytes are
/// held until then). An extension must be `Clone`: hence the shared slot.
#[derive(Debug, Clone)]
pub struct HeldAnswer(Arc<Mutex<Option<Hold>>>);

impl HeldAnswer {
    /// The hold, taken out (once; `None` after).
    pub fn take(&self) -> Option<Hold> {
        self.0.lock().ok().and_then(|mut h| h.take())
    }
}

/// Turns a call's answer and its hold into the call's result, the hold
/// riding on the response ([`HeldAnswer`]).
fn finish_held<T>(call: &Call, state: &AppState, result: Result<(T, Hold), Failure>) -> Result<Response<T>, Status> {
    let (result, hold) = match result {
        Ok((answer, hold)) => (Ok(answer), hold),
        Err(f) => (Err(f), Hold::default()),
    };
    call.finish(state, result).map(|mut res| {
        res.extensions_mut().insert(HeldAnswer(Arc::new(Mutex::new(Some(hold)))));
        res
    })
}

/// The bytes a result adds to its `BatchResponse`: the message, its
/// length and its field's key (`results = 1`, one byte).
fn item_bytes(result: &proto::BatchResult) -> usize {
    let len = result.encoded_len();
    1 + prost::length_delimiter_len(len) + len
}

/// A batch item's result on its way into the answer, with its share of
/// the memory budget. As on the JSON side, a result the item's job wrote
/// (a plan, or the item's own problem) is charged against the answer cap
/// (`capped`); a refusal made outside the bounds (too large on its own, the
/// budget spent, a panic) is small and is not.
struct ItemResult {
    result: proto::BatchResult,
    bytes: usize,
    hold: Hold,
    capped: bool,
}

impl ItemResult {
    /// The item's result is `f`'s problem, outside the bounds.
    fn refused(f: &Failure) -> Self {
        let result =
            proto::BatchResult { result: Some(proto::batch_result::Result::Error(item_problem(f, "a batch item"))) };
        Self { result, bytes: 0, hold: Hold::default(), capped: false }
    }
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
            let ticket = admit(&self.state, call.deadline).await?;
            run_plan(&self.state, &ticket, req.into_inner(), call.deadline, call.panic.job(), delay).await
        };
        let result = in_time(&self.state, work.instrument(call.span.clone())).await;
        finish_held(&call, &self.state, result)
    }

    async fn plan_batch(&self, req: Request<proto::BatchRequest>) -> Result<Response<proto::BatchResponse>, Status> {
        let call = Call::begin(&self.state, &req, "PlanBatch");
        // The test hook's holds, per item, as from an HTTP header.
        let delay = DelayAt::from_headers(self.state.test_hooks, req.metadata().as_ref());
        let work = async {
            call.authorize()?;
            let ticket = admit(&self.state, call.deadline).await?;
            let requests = req.into_inner().requests;
            batch::check_envelope(requests.len(), self.state.engine.limits())?;
            // Frames × scenes is refused before any planning, as over JSON.
            let scanned =
                Scanned { items: requests.iter().map(answer_shape).enumerate().collect(), ..Scanned::default() };
            let frames = self.state.engine.answer_frames(&scanned, Some(requests.len()));
            check_answer_frames(frames, self.state.max_answer_frames, "requests")?;
            let (engine, deadline) = (self.state.engine.clone(), call.deadline);
            let (budget, max) = (self.state.budget.clone(), self.state.max_answer_bytes);
            // The panic hook is armed by the fan-out, per item.
            let job = move |i: usize, msg| {
                let ran = plan_job(&engine, msg, deadline, false, delay.item(i));
                let outcome = match &ran {
                    Ok((_, outcome)) => Some(outcome.clone()),
                    Err(f) => f.outcome(),
                };
                let result = proto::BatchResult {
                    result: Some(match ran {
                        Ok((plan, _)) => proto::batch_result::Result::Plan(plan),
                        Err(f) => proto::batch_result::Result::Error(item_problem(&f, "a batch item")),
                    }),
                };
                // Each item within the cap on its own and the budget, here
                // on its worker; the cap is shared in request order below.
                let bytes = item_bytes(&result);
                let answer = match reserve_within(bytes, max, &budget) {
                    Ok(hold) => ItemResult { result, bytes, hold, capped: true },
                    Err(r) => ItemResult::refused(&Failure::from(r)),
                };
                (answer, outcome)
            };
            let metrics = self.state.metrics.clone();
            let settle = move |_: usize, ran: Result<(ItemResult, Option<Outcome>), Panicked>| match ran {
                Ok((answer, outcome)) => {
                    if let Some(o) = outcome {
                        metrics.observe_plan(&o);
                    }
                    answer
                }
                Err(panicked) => {
                    metrics.observe_plan(&Outcome::Failed);
                    ItemResult::refused(&Failure::from(panicked))
                }
            };
            let mut answers = batch::fan_out(&ticket, call.panic, requests, job, settle);
            // The items hold the admission place from here on.
            drop(ticket);
            // The cap is charged in request order, whichever item finished
            // first, so the same request always gives the same items: one
            // that does not fit in what is left is the `answer-too-large`
            // problem, its bytes given back (a later, smaller one may fit).
            // At shutdown's answer-by moment, each item still without its
            // answer is the 503 `shutting-down` problem, and the message
            // goes with what is done, as the HTTP batch ends its answer.
            let (mut cap, mut hold) = (AnswerCap::new(max), Hold::default());
            let count = answers.count();
            let mut results = Vec::with_capacity(count);
            let late = self.state.shutdown.answer_by_passed();
            tokio::pin!(late);
            let mut past_answer_by = false;
            for _ in 0..count {
                let answer = if past_answer_by {
                    answers.next_now()
                } else {
                    tokio::select! {
                        answer = answers.next() => answer,
                        () = &mut late => {
                            past_answer_by = true;
                            answers.next_now()
                        }
                    }
                };
                let Some(answer) = answer else {
                    results.push(ItemResult::refused(&Failure::ShutDown).result);
                    continue;
                };
                if answer.capped && cap.charge(answer.bytes).is_err() {
                    results.push(ItemResult::refused(&Failure::from(AnswerRefused::TooLarge(max))).result);
                    continue;
                }
                hold.merge(answer.hold);
                results.push(answer.result);
            }
            Ok((proto::BatchResponse { results }, hold))
        };
        let result = work.instrument(call.span.clone()).await;
        finish_held(&call, &self.state, result)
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
        let answers = HeldStream { rx, taken: Hold::default() };
        let driver = StreamDriver {
            state: self.state.clone(),
            inbound: req.into_inner(),
            tx,
            window,
            deadline: call.deadline,
            panic: call.panic,
            stop: self.stop.clone(),
        };
        let mut res = Response::new(Box::pin(answers) as PlanStreamOut);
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
            let ticket = admit(&self.state, call.deadline).await?;
            let (engine, msg, panic) = (self.state.engine.clone(), req.into_inner(), call.panic.job());
            let job = move || -> Result<proto::MobilityResponse, Failure> {
                PanicAt::trigger(panic);
                let m = engine.mobility(convert::mobility_request(msg)?)?;
                Ok(convert::mobility(&m))
            };
            ticket.run(job).await?
        };
        let result = in_time(&self.state, work.instrument(call.span.clone())).await;
        call.finish(&self.state, result)
    }

    async fn export(&self, req: Request<proto::ExportRequest>) -> Result<Response<proto::ExportResponse>, Status> {
        let call = Call::begin(&self.state, &req, "Export");
        let work = async {
            call.authorize()?;
            let ticket = admit(&self.state, call.deadline).await?;
            let (engine, msg, deadline, panic) =
                (self.state.engine.clone(), req.into_inner(), call.deadline, call.panic.job());
            let (budget, cap) = (self.state.budget.clone(), self.state.max_answer_bytes);
            let job = move || {
                let (response, outcome) = export_job(&engine, msg, deadline, panic)?;
                // The file within the same bounds as the HTTP export's,
                // its bytes reserved while held.
                let hold = reserve_within(response.encoded_len(), cap, &budget)?;
                Ok(((response, hold), outcome))
            };
            settle_plan(&self.state, ticket.run(job).await)
        };
        let result = in_time(&self.state, work.instrument(call.span.clone())).await;
        finish_held(&call, &self.state, result)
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
