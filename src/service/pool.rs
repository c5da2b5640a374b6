//! The bounded worker pool and its admission (docs/contract.md §6,
//! docs/service.md "Capacity, deadline, failures").
//!
//! Planning is CPU-bound and takes milliseconds to seconds, so it never
//! runs on the async runtime's threads: `workers` long-lived OS threads
//! take jobs from one FIFO queue themselves, so a finished worker starts
//! the next plan at once, without a hop through the runtime.
//!
//! Admission bounds it: `workers + queue` places, one per admitted
//! request, taken *before* any work. A request that finds every place taken
//! waits for one in the **waiting room**, in arrival order: at most
//! `waiting_room` requests wait, each at most `max_wait`; past either it is
//! answered 503 with a `Retry-After` computed from the line ahead
//! ([`Overloaded::retry_after`]), never a growing backlog.
//!
//! Why a waiting room rather than a 503 at once: a place that frees went
//! to whoever asked first after it freed, so under sustained overload the
//! clients that resend at once (a closed loop that has just been answered)
//! took every place, and a client that waited its `Retry-After` almost
//! never found one (1 answer in 981 tries at 200 connections). In the room,
//! a freed place goes to the request that has waited longest (the places
//! are a fair semaphore: FIFO, and a request arriving while others wait
//! cannot take a place before them), so a client is served after the ones
//! that came before it, whether it retried or not. BENCHMARKS.md "Retry
//! fairness" measures it.
//!
//! A batch is admitted once and its items then queue with everyone else's
//! jobs (first come, first served), so a 256-scene batch runs in parallel on
//! every worker yet cannot starve later requests for longer than its own
//! items.
//!
//! The admission place moves into the job: if the client goes away, the
//! job still counts against the pool until it really stops computing (a
//! running thread cannot be cancelled), so the bound holds. A panic in a job
//! is caught on its worker and reported as [`Panicked`]; the thread goes on
//! with the next job and the other jobs never notice.

use crate::service::metrics::Metrics;
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering};
use std::sync::{mpsc, Arc, Mutex};
use std::time::{Duration, Instant};
use tokio::sync::{oneshot, OwnedSemaphorePermit, Semaphore, TryAcquireError};
use tracing::Span;

/// The shortest `Retry-After`, seconds: HTTP's unit, and a plan takes from
/// milliseconds to a few seconds.
pub const MIN_RETRY_AFTER: u32 = 1;

/// The longest `Retry-After`, seconds: past a minute an estimate from the
/// line now says little about the line then.
pub const MAX_RETRY_AFTER: u32 = 60;

/// Weight of the newest sample in the mean time a place is held (an
/// exponential moving average over about the last eight requests: quick to
/// follow a change of load, steady against one odd plan).
const HOLD_WEIGHT: f64 = 1.0 / 8.0;

/// A unit of work for a worker thread.
type Job = Box<dyn FnOnce() + Send + 'static>;

/// The pool; cheap to clone.
#[derive(Debug, Clone)]
pub struct Pool {
    inner: Arc<Inner>,
}

#[derive(Debug)]
struct Inner {
    /// `workers + queue` permits, one per admitted request. tokio's
    /// semaphore is fair: waiters get permits in the order they asked, and
    /// `try_acquire` finds none while anyone waits.
    admission: Arc<Semaphore>,
    /// Requests in the waiting room now.
    waiting: AtomicUsize,
    /// Requests the waiting room holds at most (`--waiting-room`).
    room: usize,
    /// The longest wait for a place (`--max-wait-ms`).
    max_wait: Duration,
    /// The mean time a place is held, microseconds (see [`HOLD_WEIGHT`]):
    /// with `workers + queue` places, one frees every `hold / places`.
    hold_us: AtomicU64,
    /// The workers' shared queue. Admission bounds its length.
    jobs: Mutex<mpsc::Sender<Job>>,
    /// Workers computing right now.
    busy: Arc<AtomicUsize>,
    /// Queue depth and busy-worker gauges live here.
    metrics: Arc<Metrics>,
    workers: usize,
    queue: usize,
}

/// No place within the waiting room's bounds: answer 503.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Overloaded {
    /// Seconds after which the line ahead should have gone through
    /// (`Retry-After`): the requests waiting, times the mean time between
    /// two places freeing, rounded up, within [`MIN_RETRY_AFTER`] and
    /// [`MAX_RETRY_AFTER`].
    pub retry_after: u32,
}

/// A job panicked; the message is for the log only.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Panicked(pub String);

/// An admitted request: while any clone lives, it holds its admission
/// place. Run its jobs with [`Ticket::run`].
#[derive(Debug, Clone)]
pub struct Ticket {
    permit: Arc<Place>,
    pool: Pool,
}

/// An admission place, held by a request's ticket and jobs; when the last
/// of them lets go, how long it was held goes into the pool's mean.
#[derive(Debug)]
struct Place {
    _permit: OwnedSemaphorePermit,
    since: Instant,
    inner: Arc<Inner>,
}

impl Drop for Place {
    fn drop(&mut self) {
        let held = self.since.elapsed().as_secs_f64() * 1e6;
        let mean = self.inner.hold_us.load(Ordering::Relaxed) as f64;
        // Two places freed at once may each update from the same mean: an
        // estimate, so a lost sample does not matter.
        let next = if mean == 0.0 { held } else { mean + HOLD_WEIGHT * (held - mean) };
        self.inner.hold_us.store(next.round() as u64, Ordering::Relaxed);
    }
}

impl Pool {
    /// A pool of `workers` threads and room for `queue` more requests
    /// waiting for a worker, and no waiting room: a request that finds
    /// every place taken is refused at once.
    pub fn new(workers: usize, queue: usize, metrics: Arc<Metrics>) -> Self {
        Self::with_waiting_room(workers, queue, 0, Duration::ZERO, metrics)
    }

    /// A pool of `workers` threads, `queue` places for requests waiting for
    /// a worker, and a waiting room of `room` requests waiting at most
    /// `max_wait` each for one of those places.
    pub fn with_waiting_room(
        workers: usize,
        queue: usize,
        room: usize,
        max_wait: Duration,
        metrics: Arc<Metrics>,
    ) -> Self {
        assert!(workers >= 1, "a pool needs a worker");
        let (tx, rx) = mpsc::channel::<Job>();
        let rx = Arc::new(Mutex::new(rx));
        for k in 0..workers {
            let rx = rx.clone();
            std::thread::Builder::new()
                .name(format!("viapoint-worker-{k}"))
                .spawn(move || loop {
                    // The lock is held only while waiting for the next job;
                    // poisoning cannot happen (jobs run outside it, and
                    // `recv` does not panic).
                    let next = rx.lock().expect("the queue lock is never poisoned").recv();
                    match next {
                        Ok(job) => job(),
                        // Every sender is gone: the pool was dropped.
                        Err(_) => return,
                    }
                })
                .expect("the OS starts a worker thread");
        }
        Self {
            inner: Arc::new(Inner {
                admission: Arc::new(Semaphore::new(workers + queue)),
                waiting: AtomicUsize::new(0),
                room,
                max_wait,
                hold_us: AtomicU64::new(0),
                jobs: Mutex::new(tx),
                busy: Arc::new(AtomicUsize::new(0)),
                metrics,
                workers,
                queue,
            }),
        }
    }

    /// Admits a request: a free place at once, else one in arrival order
    /// after waiting in the waiting room, for at most the pool's longest
    /// wait and until `by` (a gRPC call's deadline), whichever is sooner.
    /// Cancel-safe: a request dropped while it waits leaves the room.
    ///
    /// # Errors
    /// [`Overloaded`] when the room is full, or no place came in time.
    pub async fn admit(&self, by: Option<Instant>) -> Result<Ticket, Overloaded> {
        let inner = &self.inner;
        let permit = match inner.admission.clone().try_acquire_owned() {
            Ok(permit) => permit,
            Err(TryAcquireError::Closed) => unreachable!("the admission semaphore is never closed"),
            Err(TryAcquireError::NoPermits) => {
                let Some(_waiting) = Waiting::enter(inner, &self.inner.metrics) else {
                    // The line: the full room, and this request after it.
                    return Err(self.refuse(inner.room + 1));
                };
                let until = Instant::now() + inner.max_wait;
                let until = by.map_or(until, |by| by.min(until));
                match tokio::time::timeout_at(until.into(), inner.admission.clone().acquire_owned()).await {
                    Ok(Ok(permit)) => permit,
                    Ok(Err(_)) => unreachable!("the admission semaphore is never closed"),
                    // The line: this request and those still waiting with it.
                    Err(_elapsed) => return Err(self.refuse(inner.waiting.load(Ordering::SeqCst))),
                }
            }
        };
        let place = Place { _permit: permit, since: Instant::now(), inner: self.inner.clone() };
        Ok(Ticket { permit: Arc::new(place), pool: self.clone() })
    }

    /// Counts a refusal and says when to come back: once a `line` of
    /// requests should have had their places, one every `hold / places`.
    fn refuse(&self, line: usize) -> Overloaded {
        let inner = &self.inner;
        inner.metrics.rejected.inc();
        let places = (inner.workers + inner.queue) as f64;
        let between = inner.hold_us.load(Ordering::Relaxed) as f64 / 1e6 / places;
        Overloaded { retry_after: retry_after(line as f64 * between) }
    }

    /// Workers of the pool.
    pub fn workers(&self) -> usize {
        self.inner.workers
    }

    /// Jobs admitted beyond the busy workers.
    pub fn queue(&self) -> usize {
        self.inner.queue
    }

    /// Workers computing right now.
    pub fn busy(&self) -> usize {
        self.inner.busy.load(Ordering::SeqCst)
    }

    /// Requests in the waiting room right now.
    pub fn waiting(&self) -> usize {
        self.inner.waiting.load(Ordering::SeqCst)
    }
}

/// `Retry-After` for a wait of `secs`: whole seconds, rounded up, within
/// [`MIN_RETRY_AFTER`] and [`MAX_RETRY_AFTER`].
fn retry_after(secs: f64) -> u32 {
    let (min, max) = (f64::from(MIN_RETRY_AFTER), f64::from(MAX_RETRY_AFTER));
    // The pool's figures give no NaN (places are at least one); kept out
    // all the same, as `clamp` would pass one on.
    if secs.is_nan() {
        return MIN_RETRY_AFTER;
    }
    secs.ceil().clamp(min, max) as u32
}

/// A request counted in the waiting room until dropped.
struct Waiting<'a>(&'a Inner, prometheus_client::metrics::gauge::Gauge);

impl<'a> Waiting<'a> {
    /// Enters the room, or `None` when it is full.
    fn enter(inner: &'a Inner, metrics: &Metrics) -> Option<Self> {
        let entered = inner
            .waiting
            .fetch_update(Ordering::SeqCst, Ordering::SeqCst, |n| (n < inner.room).then_some(n + 1))
            .is_ok();
        entered.then(|| {
            metrics.waiting.inc();
            Self(inner, metrics.waiting.clone())
        })
    }
}

impl Drop for Waiting<'_> {
    fn drop(&mut self) {
        self.0.waiting.fetch_sub(1, Ordering::SeqCst);
        self.1.dec();
    }
}

impl Ticket {
    /// Runs `job` on a worker thread once one is free, inside the caller's
    /// tracing span.
    ///
    /// # Errors
    /// [`Panicked`] with the panic message when the job panics.
    pub async fn run<T, F>(&self, job: F) -> Result<T, Panicked>
    where
        F: FnOnce() -> T + Send + 'static,
        T: Send + 'static,
    {
        let metrics = self.pool.inner.metrics.clone();
        let busy = self.pool.inner.busy.clone();
        let waiting = GaugeGuard::inc(&metrics.queue_depth);
        let admission = self.permit.clone();
        let span = Span::current();
        let (tx, rx) = oneshot::channel();
        let work: Job = Box::new(move || {
            // Held until the job returns or unwinds, whoever awaits it.
            let admission = admission;
            drop(waiting);
            let busy_gauge = GaugeGuard::inc(&metrics.busy_workers);
            busy.fetch_add(1, Ordering::SeqCst);
            let result = catch_unwind(AssertUnwindSafe(|| span.in_scope(job)));
            busy.fetch_sub(1, Ordering::SeqCst);
            // Before the answer leaves: whoever reads the gauge after the
            // answer sees this worker idle again.
            drop(busy_gauge);
            // The place too: a client that sends its next request the
            // moment this answer reaches it must find it free.
            drop(admission);
            // The caller may have gone away; its answer is then dropped.
            let _ = tx.send(result.map_err(|p| Panicked(panic_message(p))));
        });
        // The workers live as long as the pool, which outlives this call.
        self.pool
            .inner
            .jobs
            .lock()
            .expect("the sender lock is never poisoned")
            .send(work)
            .expect("workers are running");
        match rx.await {
            Ok(result) => result,
            // Only if a worker died outside `catch_unwind`, which it does not.
            Err(_) => Err(Panicked("the worker went away".into())),
        }
    }
}

/// Increments a gauge now and decrements it on drop (also while unwinding).
struct GaugeGuard(prometheus_client::metrics::gauge::Gauge);

impl GaugeGuard {
    fn inc(g: &prometheus_client::metrics::gauge::Gauge) -> Self {
        g.inc();
        Self(g.clone())
    }
}

impl Drop for GaugeGuard {
    fn drop(&mut self) {
        self.0.dec();
    }
}

/// The text of a panic payload (`panic!` gives `&str` or `String`).
pub fn panic_message(payload: Box<dyn std::any::Any + Send>) -> String {
    match payload.downcast::<String>() {
        Ok(s) => *s,
        Err(payload) => match payload.downcast::<&'static str>() {
            Ok(s) => (*s).to_string(),
            Err(_) => "a panic with a non-string payload".to_string(),
        },
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::time::Duration;

    fn pool(workers: usize, queue: usize) -> Pool {
        Pool::new(workers, queue, Arc::new(Metrics::new(workers, queue)))
    }

    #[tokio::test]
    async fn admits_workers_plus_queue_then_refuses() {
        let p = pool(1, 1);
        let a = p.admit(None).await.unwrap();
        let b = p.admit(None).await.unwrap();
        assert_eq!(p.admit(None).await.unwrap_err(), Overloaded { retry_after: MIN_RETRY_AFTER });
        drop(a);
        let _c = p.admit(None).await.expect("a freed slot admits again");
        drop(b);
    }

    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    async fn the_waiting_room_serves_in_arrival_order_within_its_bounds() {
        let metrics = Arc::new(Metrics::new(1, 0));
        let p = Pool::with_waiting_room(1, 0, 3, Duration::from_secs(30), metrics);
        let first = p.admit(None).await.unwrap();
        // Three wait, in the order they came; a fourth finds the room full.
        let (tx, mut order) = tokio::sync::mpsc::unbounded_channel();
        let mut waiting = Vec::new();
        for k in 0..3 {
            let (pool, tx) = (p.clone(), tx.clone());
            waiting.push(tokio::spawn(async move {
                let t = pool.admit(None).await.unwrap();
                tx.send(k).unwrap();
                // Held a moment, so that the next one waits for it.
                tokio::time::sleep(Duration::from_millis(5)).await;
                drop(t);
            }));
            while p.waiting() != k + 1 {
                tokio::task::yield_now().await;
            }
        }
        assert!(p.admit(None).await.is_err(), "a fourth finds the room full");
        // The place that frees goes to the one that waited longest, not to
        // one asking just then (which, not waiting, is refused).
        drop(first);
        assert!(p.admit(Some(Instant::now())).await.is_err(), "a late request took the freed place");
        for w in waiting {
            w.await.unwrap();
        }
        drop(tx);
        let mut got = Vec::new();
        while let Some(k) = order.recv().await {
            got.push(k);
        }
        assert_eq!(got, [0, 1, 2], "served in arrival order");
        assert_eq!(p.waiting(), 0);
    }

    #[tokio::test]
    async fn a_wait_ends_at_its_bound_with_a_retry_after_from_the_line() {
        let metrics = Arc::new(Metrics::new(1, 0));
        let p = Pool::with_waiting_room(1, 0, 8, Duration::from_millis(50), metrics);
        let t = p.admit(None).await.unwrap();
        let started = Instant::now();
        let refused = p.admit(None).await.unwrap_err();
        assert!(started.elapsed() >= Duration::from_millis(50));
        assert_eq!(refused.retry_after, MIN_RETRY_AFTER, "no place freed yet: no estimate, the shortest");
        // A call's own deadline ends the wait sooner.
        let started = Instant::now();
        assert!(p.admit(Some(Instant::now() + Duration::from_millis(10))).await.is_err());
        assert!(started.elapsed() < Duration::from_millis(50));
        assert_eq!(p.waiting(), 0);
        drop(t);
        // A place held 3 s on average, one place: a line of 2 is 6 s away.
        p.inner.hold_us.store(3_000_000, Ordering::Relaxed);
        assert_eq!(p.refuse(2).retry_after, 6);
        assert_eq!(p.refuse(1000).retry_after, MAX_RETRY_AFTER);
        assert_eq!(retry_after(0.2), 1);
        assert_eq!(retry_after(f64::NAN), MIN_RETRY_AFTER);
    }

    #[tokio::test]
    async fn a_panic_fails_only_its_job() {
        let p = pool(1, 0);
        let t = p.admit(None).await.unwrap();
        let err = t.run(|| -> u32 { panic!("boom") }).await.unwrap_err();
        assert_eq!(err, Panicked("boom".into()));
        assert_eq!(t.run(|| 7).await, Ok(7));
        assert_eq!(p.busy(), 0);
    }

    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    async fn at_most_workers_compute_at_once() {
        let p = pool(2, 8);
        let running = Arc::new(std::sync::atomic::AtomicUsize::new(0));
        let peak = Arc::new(std::sync::atomic::AtomicUsize::new(0));
        let mut tasks = Vec::new();
        for _ in 0..8 {
            let t = p.admit(None).await.unwrap();
            let (running, peak) = (running.clone(), peak.clone());
            tasks.push(tokio::spawn(async move {
                t.run(move || {
                    use std::sync::atomic::Ordering::SeqCst;
                    let now = running.fetch_add(1, SeqCst) + 1;
                    peak.fetch_max(now, SeqCst);
                    std::thread::sleep(Duration::from_millis(20));
                    running.fetch_sub(1, SeqCst);
                })
                .await
            }));
        }
        for t in tasks {
            t.await.unwrap().unwrap();
        }
        assert_eq!(peak.load(std::sync::atomic::Ordering::SeqCst), 2);
    }
}
