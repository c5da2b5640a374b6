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
/// thing on its worker when `panic` arms it (the test hook). As each item's job returns (or
/// panics), `settle` turns the result into the item's answer, with its
/// index; the answers are returned in item order.
///
/// Dropping the returned future (the client went away) cancels the items
/// still waiting for a worker.
pub async fn fan_out<I, T, O, J, S>(ticket: &Ticket, panic: PanicAt, items: Vec<I>, job: J, settle: S) -> Vec<O>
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
    let mut answers: Vec<Option<O>> = std::iter::repeat_with(|| None).take(count).collect();
    while let Some(joined) = set.join_next().await {
        // The task only awaits the pool, which turns a job's panic into a
        // value, and `settle` does not panic; the set is not aborted while
        // joined.
        let (i, answer) = joined.expect("batch tasks do not panic and are not aborted");
        answers[i] = Some(answer);
    }
    answers.into_iter().map(|a| a.expect("every item is answered once")).collect()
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
        let ticket = pool.admit().unwrap();
        // Later items finish first.
        let job = |_, ms: u64| {
            std::thread::sleep(Duration::from_millis(ms));
            ms
        };
        let settle = |i: usize, r: Result<u64, Panicked>| (i, r.ok());
        let got = fan_out(&ticket, PanicAt::Item(1), vec![40, 30, 20, 10], job, settle).await;
        assert_eq!(got, [(0, Some(40)), (1, None), (2, Some(20)), (3, Some(10))]);
        assert_eq!(pool.busy(), 0);
    }
}
