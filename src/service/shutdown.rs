//! The shutdown sequence and its clock (docs/service.md "Shutdown").
//!
//! On SIGTERM or Ctrl-C, at moment `S`:
//!
//! 1. **Drain** (`--shutdown-drain-ms`, D): `/readyz` and the gRPC health
//!    service turn 503 / `NOT_SERVING` at once, while the listener keeps
//!    accepting and every request is served as usual — the time a load
//!    balancer needs to see the readiness change and stop sending.
//! 2. **Grace** (`--shutdown-grace-ms`, G): at `S + D` the listener
//!    closes and every connection is asked to close after its request in
//!    flight; at `T = S + D + G` the connections still open are closed.
//!
//! Every admitted request is answered before `T`. With the margin
//! `m = min(G / 5, 1 s)`:
//!
//! - from `S` on, every plan's deadline is at most `T − 2m` (the
//!   [`Cutoff`]), so a plan started during the drain answers `unresolved` /
//!   `deadline` in time rather than computing on;
//! - a plan that would start on a worker at or after `T − 2m` answers 503
//!   `shutting-down` without computing;
//! - a request still without its answer at `T − m` — a plan that began
//!   before `S` with a longer deadline, or one still waiting in the queue —
//!   is answered 503 `shutting-down` then (its worker finishes the
//!   computation in the background; threads cannot be cancelled). A batch
//!   whose answer is already streaming sends each item still without its
//!   answer as a 503 `shutting-down` item then, and ends.

use crate::api::Cutoff;
use crate::service::errors::ApiError;
use std::future::Future;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, LazyLock};
use std::time::{Duration, Instant};
use tokio::sync::watch;

/// Set by the signal handler itself on SIGTERM or Ctrl-C, before any task
/// of the runtime has seen the signal: every request handled after the
/// signal reaches the process finds the service draining, with no window
/// in which `/readyz` still answers 200 (the drain proper begins when the
/// runtime's own signal future resolves, a moment later).
static SIGNALLED: LazyLock<Arc<AtomicBool>> = LazyLock::new(|| Arc::new(AtomicBool::new(false)));

/// Registers `SIGNALLED` for SIGTERM and SIGINT: once, by the binary,
/// before it serves (an in-process server of the tests is not signalled).
pub fn flag_signals() {
    #[cfg(unix)]
    for signal in [signal_hook::consts::SIGTERM, signal_hook::consts::SIGINT] {
        if let Err(e) = signal_hook::flag::register(signal, Arc::clone(&SIGNALLED)) {
            tracing::warn!(error = %e, signal, "cannot flag the signal for readiness; it turns when the drain begins");
        }
    }
}

/// Whether SIGTERM or Ctrl-C has reached the process (see [`flag_signals`]).
pub fn signalled() -> bool {
    SIGNALLED.load(Ordering::SeqCst)
}

/// The clock of the shutdown sequence; cheap to share.
#[derive(Debug)]
pub struct ShutdownClock {
    /// When every answer must have been given (`T − m`), once shutdown began.
    answer_by: watch::Sender<Option<Instant>>,
    /// No plan computes past `T − 2m`.
    cutoff: Arc<Cutoff>,
}

impl Default for ShutdownClock {
    fn default() -> Self {
        Self { answer_by: watch::Sender::new(None), cutoff: Arc::default() }
    }
}

/// The moments of one shutdown.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Timeline {
    /// The listener closes (`S + D`).
    pub close: Instant,
    /// No plan computes past it (`T − 2m`).
    pub cutoff: Instant,
    /// Every answer is given by then (`T − m`).
    pub answer_by: Instant,
    /// Connections still open are closed (`T`).
    pub end: Instant,
}

impl Timeline {
    /// The moments of a shutdown signalled at `signal`.
    pub fn new(signal: Instant, drain: Duration, grace: Duration) -> Self {
        let margin = (grace / 5).min(Duration::from_secs(1));
        let close = signal + drain;
        let end = close + grace;
        Self { close, cutoff: end - 2 * margin, answer_by: end - margin, end }
    }
}

impl ShutdownClock {
    /// The cutoff the engine obeys ([`crate::api::Engine::with_cutoff`]).
    pub fn cutoff(&self) -> Arc<Cutoff> {
        self.cutoff.clone()
    }

    /// Shutdown began: from now on plans obey `t`.
    pub fn begin(&self, t: &Timeline) {
        self.cutoff.set(t.cutoff);
        self.answer_by.send_replace(Some(t.answer_by));
    }

    /// Resolves once shutdown has begun and its answer-by moment (`T − m`)
    /// has passed; never before. Owns what it needs: it can outlive the
    /// handler that asked (a streamed answer's sender).
    pub fn answer_by_passed(&self) -> impl Future<Output = ()> + Send + 'static {
        let mut rx = self.answer_by.subscribe();
        async move {
            loop {
                // Copied out: the borrow must not live across an await.
                let set = *rx.borrow_and_update();
                if let Some(at) = set {
                    tokio::time::sleep_until(at.into()).await;
                    return;
                }
                if rx.changed().await.is_err() {
                    std::future::pending::<()>().await;
                }
            }
        }
    }

    /// `work`'s output, or — if shutdown begins and its answer-by moment
    /// passes first — a 503 `shutting-down`.
    ///
    /// # Errors
    /// [`ApiError::ShutDown`] when the answer-by moment came first.
    pub async fn in_time<F: Future>(&self, work: F) -> Result<F::Output, ApiError> {
        tokio::select! {
            out = work => Ok(out),
            () = self.answer_by_passed() => Err(ApiError::ShutDown),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_timeline_keeps_its_order_and_margins() {
        let s = Instant::now();
        let t = Timeline::new(s, Duration::from_millis(300), Duration::from_millis(1000));
        assert_eq!(t.close - s, Duration::from_millis(300));
        assert_eq!(t.end - s, Duration::from_millis(1300));
        assert_eq!(t.end - t.answer_by, Duration::from_millis(200));
        assert_eq!(t.answer_by - t.cutoff, Duration::from_millis(200));
        let long = Timeline::new(s, Duration::ZERO, Duration::from_secs(20));
        assert_eq!(long.end - long.answer_by, Duration::from_secs(1), "the margin is at most a second");
    }

    #[tokio::test]
    async fn work_in_time_is_answered_else_a_503() {
        let clock = ShutdownClock::default();
        assert_eq!(clock.in_time(async { 7 }).await.unwrap(), 7);
        let slow = tokio::time::sleep(Duration::from_secs(30));
        let started = Instant::now();
        let (res, ()) = tokio::join!(clock.in_time(slow), async {
            tokio::time::sleep(Duration::from_millis(20)).await;
            clock.begin(&Timeline::new(Instant::now(), Duration::ZERO, Duration::from_millis(100)));
        });
        assert!(matches!(res, Err(ApiError::ShutDown)));
        let took = started.elapsed();
        assert!(took >= Duration::from_millis(100) && took < Duration::from_secs(5), "{took:?}");
        assert!(clock.cutoff().get().is_some());
    }
}
