//! `PlanStream`'s two halves (see `planner`): the driver that reads a
//! stream's scenes and plans each on the pool as it is admitted, and the
//! answers as tonic reads them, each holding its share of the memory
//! budget until encoded.

use super::jobs::{admit, in_time, item_problem, run_plan};
use super::proto;
use super::status::Failure;
use crate::api::problem::Problem;
use crate::service::budget::Hold;
use crate::service::hooks::{Delay, PanicAt};
use crate::service::state::AppState;
use std::pin::Pin;
use std::time::Instant;
use tokio::sync::{mpsc, watch};
use tokio::task::JoinSet;
use tonic::{Status, Streaming};
use tracing::Instrument;

/// Reads the scenes of one stream, plans each on the pool as soon as it
/// is admitted, and sends each answer as soon as it is ready.
pub(super) struct StreamDriver {
    pub(super) state: AppState,
    pub(super) inbound: Streaming<proto::PlanStreamRequest>,
    pub(super) tx: mpsc::Sender<(Result<proto::PlanStreamResponse, Status>, Hold)>,
    /// Scenes planned or waiting at once; past it the stream is not read,
    /// so HTTP/2 flow control holds the client back.
    pub(super) window: usize,
    pub(super) deadline: Option<Instant>,
    pub(super) panic: PanicAt,
    pub(super) stop: watch::Receiver<bool>,
}

impl StreamDriver {
    /// Runs until the client closes its side and every answer is sent, the
    /// client goes away, or shutdown; returns the stream's final status.
    pub(super) async fn run(mut self) -> Result<(), Failure> {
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
                    let (answer, hold): (proto::PlanStreamResponse, Hold) =
                        joined.expect("stream tasks do not panic and are not aborted");
                    if self.tx.send((Ok(answer), hold)).await.is_err() {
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
            let _ = self.tx.send((Err(f.status()), Hold::default())).await;
            return Err(f);
        }
        if stopping && !inbound_done {
            let f = Failure::Draining;
            let _ = self.tx.send((Err(f.status()), Hold::default())).await;
            return Err(f);
        }
        Ok(())
    }
}

/// One scene of a stream: admitted on its own, then planned within a
/// `Plan`'s bounds ([`bounded_plan_job`]): its answer, and the share of the
/// memory budget it holds until sent ([`HeldStream`]). A scene over a bound
/// is an error result with the problem `Plan` would fail with: 422
/// (`options.frames`, `answer-too-large`), 503 when the budget is spent.
async fn scene_answer(
    state: &AppState,
    index: u64,
    scene: proto::PlanStreamRequest,
    deadline: Option<Instant>,
    panic: bool,
) -> (proto::PlanStreamResponse, Hold) {
    use proto::plan_stream_response::Result as R;
    let id = scene.id;
    let result = async {
        let msg =
            scene.request.ok_or_else(|| Failure::from(Problem::field("request", "required: the scene to plan")))?;
        let ticket = admit(state, deadline).await?;
        run_plan(state, &ticket, msg, deadline, panic, Delay::default()).await
    };
    let result = in_time(state, result).await;
    let (result, hold) = match result {
        Ok((plan, hold)) => (R::Plan(plan), hold),
        Err(f) => (R::Error(item_problem(&f, "a stream scene")), Hold::default()),
    };
    (proto::PlanStreamResponse { id, index, result: Some(result) }, hold)
}

/// The answers of a stream as tonic reads them: each keeps its share of
/// the memory budget until tonic asks for the next, by when it has been
/// encoded into tonic's send buffer (as a streamed batch's pieces are kept
/// until hyper asks for the next, `streamed`). What a stream holds at once
/// is bounded by its window of scenes and the channel's as many answers,
/// each within the cap.
pub(super) struct HeldStream {
    pub(super) rx: mpsc::Receiver<(Result<proto::PlanStreamResponse, Status>, Hold)>,
    /// The share of the answer tonic took last.
    pub(super) taken: Hold,
}

impl tokio_stream::Stream for HeldStream {
    type Item = Result<proto::PlanStreamResponse, Status>;

    fn poll_next(mut self: Pin<&mut Self>, cx: &mut std::task::Context<'_>) -> std::task::Poll<Option<Self::Item>> {
        // tonic asks for more: the answer it took before is encoded.
        self.taken = Hold::default();
        match self.rx.poll_recv(cx) {
            std::task::Poll::Ready(Some((answer, hold))) => {
                self.taken = hold;
                std::task::Poll::Ready(Some(answer))
            }
            std::task::Poll::Ready(None) => std::task::Poll::Ready(None),
            std::task::Poll::Pending => std::task::Poll::Pending,
        }
    }
}
