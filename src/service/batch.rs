//! What a batch is on both transports — `POST /v1/plan/batch` and
//! `viapoint.v1.Planner/PlanBatch` (docs/contract.md §4, §6): the envelope's
//! rules, and the fan-out of its items onto the worker pool.
//!
//! Each transport parses its own envelope (JSON values, protobuf messages),
//! admits the batch once, and then hands its items here: every item runs as
//! its own job on the pool under the batch's one ticket, in parallel with
//! the others and first come, first served with everyone else's jobs
//! (see [`pool`](crate::service::pool)). The answers come back in request
//! order, whatever order they finish in.

use crate::api::problem::Problem;
use crate::core::limits::Limits;
use crate::service::hooks::PanicAt;
use crate::service::pool::{Panicked, Ticket};
use tokio::task::JoinSet;
use tracing::Instrument;

/// The envelope's rules, in the same words on both transports: at least one
/// request, at most `max_batch`.
///
/// # Errors
/// 422 on `requests` when the batch is empty or over the limit.
pub fn check_envelope(count: usize, limits: &Limits) -> Result<(), Problem> {
    if count == 0 {
        return Err(Problem::field("requests", "a batch needs at least one request"));
    }
    if count > limits.max_batch {
        return Err(Problem::field("requests", format!("{count} requests; the limit is {}", limits.max_batch)));
    }
    Ok(())
}

/// Runs `job` on every item (with its index), each as its own job on the
/// pool under the batch's `ticket`, all at once; item `i` panics first
/// thing on its worker when `panic` arms it (the test hook). As each item's
/// job returns (or panics), `settle` turns the result into the item's
/// answer, with its index; [`InOrder`] hands the answers out in item order.
///
/// Every item task holds a clone of `ticket`, so the batch's admission
/// place is taken until its last item is done, whether or not the caller
/// keeps its own. Dropping the [`InOrder`] (the client went away) drops
/// the items' tasks and so their answers; a job already handed to the pool
/// still runs to its end (a thread cannot be cancelled), holding its place.
pub fn fan_out<I, T, O, J, S>(ticket: &Ticket, panic: PanicAt, items: Vec<I>, job: J, settle: S) -> InOrder<O>
where
    I: Send + 'static,
    T: Send + 'static,
    O: Send + 'static,
    J: Fn(usize, I) -> T + Clone + Send + 'static,
    S: Fn(usize, Result<T, Panicked>) -> O + Clone + Send + 'static,
{
    let count = items.len();
    let mut set = JoinSet::new();
    for (i, item) in items.into_iter().enumerate() {
        let (ticket, job, settle, armed) = (ticket.clone(), job.clone(), settle.clone(), panic.item(i));
        let work = move || {
            PanicAt::trigger(armed);
            job(i, item)
        };
        set.spawn(
            async move {
                let ran = ticket.run(work).await;
                (i, settle(i, ran))
            }
            .in_current_span(),
        );
    }
    InOrder { set, ready: std::iter::repeat_with(|| None).take(count).collect(), next: 0 }
}

/// The answers of a batch's items, in item order, each as soon as it and
/// every item before it are done.
#[derive(Debug)]
pub struct InOrder<O> {
    /// The items still running.
    set: JoinSet<(usize, O)>,
    /// Answers done but not handed out yet, by index.
    ready: Vec<Option<O>>,
    /// The index of the next answer to hand out.
    next: usize,
}

impl<O: Send + 'static> InOrder<O> {
    /// Items of the batch.
    pub fn count(&self) -> usize {
        self.ready.len()
    }

    /// The next item's answer once it is done; `None` after the last.
    /// Cancel-safe: dropped while waiting, no answer is lost.
    pub async fn next(&mut self) -> Option<O> {
        while self.next < self.ready.len() {
            if let Some(answer) = self.ready[self.next].take() {
                self.next += 1;
                return Some(answer);
            }
            let joined = self.set.join_next().await.expect("an item not handed out yet is done or still running");
            self.store(joined);
        }
        None
    }

    /// The next item's answer if it is done by now, without waiting; the
    /// item is passed over either way (`None`: not done, or no item left).
    pub fn next_now(&mut self) -> Option<O> {
        while let Some(joined) = self.set.try_join_next() {
            self.store(joined);
        }
        let answer = self.ready.get_mut(self.next)?.take();
        self.next += 1;
        answer
    }

    /// Every answer, in item order.
    pub async fn collect(mut self) -> Vec<O> {
        let mut all = Vec::with_capacity(self.count());
        while let Some(answer) = self.next().await {
            all.push(answer);
        }
        all
    }

    fn store(&mut self, joined: Result<(usize, O), tokio::task::JoinError>) {
        // The task only awaits the pool, which turns a job's panic into a
        // value, and `settle` does not panic; the set is aborted only when
        // dropped.
        let (i, answer) = joined.expect("batch tasks do not panic and are not aborted");
        self.ready[i] = Some(answer);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::service::metrics::Metrics;
    use crate::service::pool::Pool;
    use std::sync::Arc;
    use std::time::Duration;

    #[test]
    fn the_envelope_needs_one_to_max_batch_requests() {
        let limits = Limits { max_batch: 3, ..Limits::default() };
        let p = check_envelope(0, &limits).unwrap_err();
        assert_eq!((p.status, p.errors[0].path.as_str()), (422, "requests"));
        assert_eq!(p.errors[0].reason, "a batch needs at least one request");
        assert!(check_envelope(1, &limits).is_ok() && check_envelope(3, &limits).is_ok());
        let p = check_envelope(4, &limits).unwrap_err();
        assert_eq!(p.errors[0].reason, "4 requests; the limit is 3");
    }

    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    async fn answers_come_back_in_item_order_and_a_panic_fails_only_its_item() {
        let pool = Pool::new(2, 8, Arc::new(Metrics::new(2, 8)));
        let ticket = pool.admit(None).await.unwrap();
        // Later items finish first.
        let job = |_, ms: u64| {
            std::thread::sleep(Duration::from_millis(ms));
            ms
        };
        let settle = |i: usize, r: Result<u64, Panicked>| (i, r.ok());
        let got = fan_out(&ticket, PanicAt::Item(1), vec![40, 30, 20, 10], job, settle).collect().await;
        assert_eq!(got, [(0, Some(40)), (1, None), (2, Some(20)), (3, Some(10))]);
        assert_eq!(pool.busy(), 0);
    }

    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    async fn an_answer_is_handed_out_while_a_later_item_still_runs() {
        let pool = Pool::new(2, 8, Arc::new(Metrics::new(2, 8)));
        let ticket = pool.admit(None).await.unwrap();
        // Item 1 runs until the test lets it go.
        let (release, wait) = std::sync::mpsc::channel::<()>();
        let wait = Arc::new(std::sync::Mutex::new(wait));
        let job = move |i: usize, v: u32| {
            if i == 1 {
                wait.lock().unwrap().recv().unwrap();
            }
            v
        };
        let settle = |_: usize, r: Result<u32, Panicked>| r.unwrap();
        let mut answers = fan_out(&ticket, PanicAt::Nowhere, vec![7, 8, 9], job, settle);
        drop(ticket);
        let first = tokio::time::timeout(Duration::from_secs(10), answers.next()).await;
        assert_eq!(first.expect("item 0 while item 1 runs"), Some(7));
        // Item 2 is done too, but waits for item 1: it is not handed out
        // now, and passing over item 1 gives it up.
        tokio::time::sleep(Duration::from_millis(50)).await;
        let waiting = tokio::time::timeout(Duration::from_millis(50), answers.next()).await;
        assert!(waiting.is_err(), "item 1 is still running");
        assert_eq!(answers.next_now(), None, "item 1 is not done: passed over");
        assert_eq!(answers.next_now(), Some(9));
        assert_eq!(answers.next_now(), None);
        release.send(()).unwrap();
        assert_eq!(answers.next().await, None);
    }
}
