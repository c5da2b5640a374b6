//! The bounded worker pool (docs/contract.md §6).
//!
//! Planning is CPU-bound and takes milliseconds to seconds, so it never
//! runs on the async runtime's threads: `workers` long-lived OS threads
//! take jobs from one FIFO queue themselves, so a finished worker starts
//! the next plan at once, without a hop through the runtime. Admission
//! bounds it: a semaphore of `workers + queue` permits, taken with
//! `try_acquire` *before* any work, so when the pool is full the answer is
//! an immediate 503 with `Retry-After`, never a growing backlog.
//!
//! A batch is admitted once and its items then queue with everyone else's
//! jobs (first come, first served), so a 256-scene batch runs in parallel on
//! every worker yet cannot starve later requests for longer than its own
//! items.
//!
//! The admission permit moves into the job: if the client goes away, the
//! job still counts against the pool until it really stops computing (a
//! running thread cannot be cancelled), so the bound holds. A panic in a job
//! is caught on its worker and reported as [`Panicked`]; the thread goes on
//! with the next job and the other jobs never notice.

use crate::service::metrics::Metrics;
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{mpsc, Arc, Mutex};
use tokio::sync::{oneshot, OwnedSemaphorePermit, Semaphore, TryAcquireError};
use tracing::Span;

/// A unit of work for a worker thread.
type Job = Box<dyn FnOnce() + Send + 'static>;

/// The pool; cheap to clone.
#[derive(Debug, Clone)]
pub struct Pool {
    inner: Arc<Inner>,
}

#[derive(Debug)]
struct Inner {
    /// `workers + queue` permits, one per admitted request.
    admission: Arc<Semaphore>,
    /// The workers' shared queue. Admission bounds its length.
    jobs: Mutex<mpsc::Sender<Job>>,
    /// Workers computing right now.
    busy: Arc<AtomicUsize>,
    /// Queue depth and busy-worker gauges live here.
    metrics: Arc<Metrics>,
    workers: usize,
    queue: usize,
}

/// The pool is full: answer 503.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Overloaded;

/// A job panicked; the message is for the log only.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Panicked(pub String);

/// An admitted request: while any clone lives, it holds its admission
/// permit. Run its jobs with [`Ticket::run`].
#[derive(Debug, Clone)]
pub struct Ticket {
    permit: Arc<OwnedSemaphorePermit>,
    pool: Pool,
}

impl Pool {
    /// A pool of `workers` threads and room for `queue` more requests waiting.
    pub fn new(workers: usize, queue: usize, metrics: Arc<Metrics>) -> Self {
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
                jobs: Mutex::new(tx),
                busy: Arc::new(AtomicUsize::new(0)),
                metrics,
                workers,
                queue,
            }),
        }
    }

    /// Admits a request, or refuses at once when `workers + queue` are taken.
    ///
    /// # Errors
    /// [`Overloaded`] when the pool is full.
    pub fn admit(&self) -> Result<Ticket, Overloaded> {
        match self.inner.admission.clone().try_acquire_owned() {
            Ok(permit) => Ok(Ticket { permit: Arc::new(permit), pool: self.clone() }),
            Err(TryAcquireError::NoPermits) => {
                self.inner.metrics.rejected.inc();
                Err(Overloaded)
            }
            Err(TryAcquireError::Closed) => unreachable!("the admission semaphore is never closed"),
        }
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
        let a = p.admit().unwrap();
        let b = p.admit().unwrap();
        assert_eq!(p.admit().unwrap_err(), Overloaded);
        drop(a);
        let _c = p.admit().expect("a freed slot admits again");
        drop(b);
    }

    #[tokio::test]
    async fn a_panic_fails_only_its_job() {
        let p = pool(1, 0);
        let t = p.admit().unwrap();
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
            let t = p.admit().unwrap();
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
