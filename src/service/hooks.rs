//! Test-only fault injection, off unless the hidden `--test-hooks` setting
//! (`VIAPOINT_TEST_HOOKS=true`) is on.
//!
//! With hooks on, a request carrying `x-viapoint-test-panic` panics inside
//! its worker, exactly where a bug in the planner would: on `/v1/plan` and
//! `/v1/mobility` any value panics the job; on `/v1/plan/batch` the value is
//! the index of the item that panics. The integration tests use it to show
//! that a panic fails only its own request (500) and the service goes on.
//!
//! A request carrying `x-viapoint-test-delay` holds its worker, as a slow
//! plan would, so that the tests can keep a worker busy for as long as they
//! need whatever the machine's speed or load:
//!
//! - `POST /v1/plan` (the JSON answer, not a glTF or BVH export), the gRPC
//!   `Plan` call (the same name in its metadata) and `POST /v1/mobility`
//!   take `MS`: the request's one job is held `MS` milliseconds;
//! - `POST /v1/plan/batch` takes `I:MS`, or several as `I:MS,J:MS,…`: item
//!   `I` is held `MS` milliseconds (the first entry for an index counts),
//!   so the answer can be seen streaming the items before it.
//!
//! A value not in its endpoint's form holds nothing. The hold sleeps on the
//! worker, inside the request's job on the pool: the worker counts as busy
//! and the request keeps its admission place, as while computing. A plan is
//! held once its request is parsed and validated and its scene built (its
//! compute deadline set), just before planning — a request refused before
//! that (invalid, or after the shutdown's cutoff) is not held — and the
//! hold counts as computation: it is part of `stats.elapsed_ms` and of the
//! plan's compute deadline (`options.deadline_ms`, `--deadline-ms`, the
//! gRPC call's share, the shutdown's cutoff). Like the planner, it stops
//! when that deadline passes; the planner then starts past its deadline and
//! answers as a plan cut short by it does (`unresolved`, reason
//! `deadline`). A mobility request has no deadline: it is held the full
//! `MS` once parsed, before it is computed.
//!
//! Each hold is logged as it begins (`held by the test hook`, at `info`,
//! with `hold_ms`, in the request's span). A test that needs a plan to be
//! computing with its deadline already set waits for that line: a busy
//! worker alone does not say so, as the job may not have validated its
//! request yet — and a shutdown's cutoff lowers the deadline of every plan
//! validated after the shutdown began.
//!
//! With hooks off (the default) both headers are ignored.

use crate::api::problem::Problem;
use crate::api::response::Plan;
use crate::api::{BatchItem, Engine, PlanRequest};
use axum::http::HeaderMap;
use std::time::{Duration, Instant};
use tracing::info;

/// The fault-injection header.
pub const PANIC_HEADER: &str = "x-viapoint-test-panic";

/// The header that holds a plan on its worker: `MS`, or `I:MS,…` on a batch.
pub const DELAY_HEADER: &str = "x-viapoint-test-delay";

/// How long to hold one job on its worker before planning it, if at all.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Delay(Option<Duration>);

impl Delay {
    /// Reads the header of a single-job request (`MS`) when hooks are
    /// `enabled`; any other value holds nothing.
    pub fn from_headers(enabled: bool, headers: &HeaderMap) -> Self {
        if !enabled {
            return Delay(None);
        }
        Delay(header(headers).and_then(millis))
    }

    /// Sleeps on the worker for the hold, or until `deadline` if that
    /// comes first (the planner too stops computing at its deadline);
    /// logs that it holds first.
    pub fn hold(self, deadline: Option<Instant>) {
        let Some(by) = self.0 else { return };
        info!(hold_ms = u64::try_from(by.as_millis()).unwrap_or(u64::MAX), "held by the test hook");
        let now = Instant::now();
        // A hold too long to add to the clock ends at the deadline, if any.
        let until = match (now.checked_add(by), deadline) {
            (Some(end), Some(d)) => end.min(d),
            (Some(end), None) => end,
            (None, Some(d)) => d,
            (None, None) => {
                std::thread::sleep(by);
                return;
            }
        };
        std::thread::sleep(until.saturating_duration_since(now));
    }

    /// Plans `req` as [`Engine::plan_request`] does, held first once its
    /// scene is built ([`Delay::hold`] up to the scene's deadline). Without
    /// a hold it is exactly [`Engine::plan_request`].
    ///
    /// # Errors
    /// Those of [`Engine::plan_request`].
    pub fn plan(self, engine: &Engine, req: PlanRequest, started: Instant) -> Result<Plan, Problem> {
        if self.0.is_none() {
            return engine.plan_request(req, started);
        }
        let hold = |scene: &crate::core::scene::Scene| {
            self.hold(scene.options.deadline);
            Ok(())
        };
        engine.plan_and(req, started, hold, |_, _| ()).map(|(plan, ())| plan)
    }

    /// One batch item as [`Engine::plan_item`] plans it, held as
    /// [`Delay::plan`] holds a plan.
    pub fn plan_item(self, engine: &Engine, item: &[u8]) -> BatchItem {
        if self.0.is_none() {
            return engine.plan_item(item);
        }
        let started = Instant::now();
        match engine.parse_plan_item(item).and_then(|r| self.plan(engine, r, started)) {
            Ok(p) => BatchItem::Plan(Box::new(p)),
            Err(p) => BatchItem::Error(p),
        }
    }
}

/// Which batch items to hold on their worker, and for how long.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct DelayAt(Vec<(usize, Duration)>);

impl DelayAt {
    /// Reads the header of a batch (`I:MS`, comma-separated) when hooks
    /// are `enabled`; a value with any entry not `I:MS` holds nothing.
    pub fn from_headers(enabled: bool, headers: &HeaderMap) -> Self {
        if !enabled {
            return DelayAt::default();
        }
        let parsed = header(headers).and_then(|v| {
            v.split(',')
                .map(|entry| {
                    let (item, ms) = entry.split_once(':')?;
                    Some((item.trim().parse().ok()?, millis(ms)?))
                })
                .collect::<Option<Vec<_>>>()
        });
        DelayAt(parsed.unwrap_or_default())
    }

    /// The hold of item `i`.
    pub fn item(&self, i: usize) -> Delay {
        Delay(self.0.iter().find(|(item, _)| *item == i).map(|&(_, by)| by))
    }
}

/// The delay header's value, if it is text.
fn header(headers: &HeaderMap) -> Option<&str> {
    headers.get(DELAY_HEADER).and_then(|v| v.to_str().ok())
}

/// `MS` as a duration.
fn millis(ms: &str) -> Option<Duration> {
    ms.trim().parse().ok().map(Duration::from_millis)
}

/// Which job of a request should panic.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PanicAt {
    /// No fault.
    Nowhere,
    /// The request's single job (plan, mobility) or every batch item.
    Job,
    /// One batch item.
    Item(usize),
}

impl PanicAt {
    /// Reads the header when hooks are `enabled`.
    pub fn from_headers(enabled: bool, headers: &HeaderMap) -> Self {
        if !enabled {
            return PanicAt::Nowhere;
        }
        match headers.get(PANIC_HEADER).and_then(|v| v.to_str().ok()) {
            None => PanicAt::Nowhere,
            Some(v) => v.trim().parse().map_or(PanicAt::Job, PanicAt::Item),
        }
    }

    /// Whether the single job of a request panics.
    pub fn job(self) -> bool {
        self != PanicAt::Nowhere
    }

    /// Whether batch item `i` panics.
    pub fn item(self, i: usize) -> bool {
        match self {
            PanicAt::Nowhere => false,
            PanicAt::Job => true,
            PanicAt::Item(k) => k == i,
        }
    }

    /// Panics when asked to; called first thing inside a worker job.
    pub fn trigger(armed: bool) {
        if armed {
            panic!("fault injected by the {PANIC_HEADER} test hook");
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use axum::http::HeaderValue;

    fn with_delay(v: &'static str) -> HeaderMap {
        let mut h = HeaderMap::new();
        h.insert(DELAY_HEADER, HeaderValue::from_static(v));
        h
    }

    const MS_250: Duration = Duration::from_millis(250);

    #[test]
    fn a_delay_is_read_only_with_hooks_on_and_in_its_endpoints_form() {
        let h = with_delay("250");
        assert_eq!(Delay::from_headers(true, &h), Delay(Some(MS_250)));
        assert_eq!(Delay::from_headers(false, &h), Delay::default());
        assert_eq!(DelayAt::from_headers(true, &h), DelayAt::default(), "a batch takes I:MS");
        for bad in ["1:250", "soon", "-5", ""] {
            assert_eq!(Delay::from_headers(true, &with_delay(bad)), Delay::default(), "{bad:?}");
        }
        let h = with_delay("1:250");
        assert_eq!(DelayAt::from_headers(true, &h).item(1), Delay(Some(MS_250)));
        assert_eq!(DelayAt::from_headers(true, &h).item(0), Delay::default());
        assert_eq!(DelayAt::from_headers(false, &h), DelayAt::default());
        let several = DelayAt::from_headers(true, &with_delay("0:100, 2:250,2:9"));
        let holds: Vec<Delay> = (0..4).map(|i| several.item(i)).collect();
        let ms = |n| Delay(Some(Duration::from_millis(n)));
        assert_eq!(holds, [ms(100), Delay::default(), ms(250), Delay::default()], "the first entry of an index");
        assert_eq!(DelayAt::from_headers(true, &with_delay("0:100,x")), DelayAt::default(), "one bad entry: none");
    }

    #[test]
    fn a_hold_ends_at_the_deadline_if_that_comes_first() {
        let long = Delay(Some(Duration::from_secs(600)));
        let started = Instant::now();
        long.hold(Some(started + Duration::from_millis(20)));
        let took = started.elapsed();
        assert!(took >= Duration::from_millis(20) && took < Duration::from_secs(600), "{took:?}");
        // A hold too long for the clock ends at the deadline too (here past: at once).
        Delay(Some(Duration::MAX)).hold(Some(Instant::now()));
        let started = Instant::now();
        Delay(Some(Duration::from_millis(30))).hold(None);
        assert!(started.elapsed() >= Duration::from_millis(30), "the full hold without a deadline");
        Delay::default().hold(None);
    }

    /// A reach past a ball (one correction), as a request body.
    fn body(deadline_ms: Option<u64>) -> Vec<u8> {
        let mut v = serde_json::json!({
            "keyframes": [
                { "time": 0, "pose": { "r_shoulder": [0, 10, 0], "r_elbow": [20, 0] } },
                { "time": 1, "pose": { "r_shoulder": [70, 10, 0], "r_elbow": [30, 0] } }
            ],
            "obstacles": [{ "id": "Ball", "shape": { "type": "sphere", "radius": 0.05 }, "position": [-0.30, 1.05, 0.45] }],
            "options": { "max_keyframes_inserted": 2 }
        });
        if let Some(ms) = deadline_ms {
            v["options"]["deadline_ms"] = ms.into();
        }
        serde_json::to_vec(&v).unwrap()
    }

    fn request(deadline_ms: Option<u64>) -> PlanRequest {
        Engine::default().parse(&body(deadline_ms)).unwrap()
    }

    fn zeroed(mut plan: Plan) -> serde_json::Value {
        plan.stats.elapsed_ms = 0.0;
        serde_json::to_value(plan).unwrap()
    }

    #[test]
    fn a_held_plan_is_the_plan_unless_its_deadline_passes_while_held() {
        let engine = Engine::default();
        let plain = engine.plan_request(request(None), Instant::now()).unwrap();
        let held = Delay(Some(Duration::from_millis(30))).plan(&engine, request(None), Instant::now()).unwrap();
        assert!(held.stats.elapsed_ms >= 30.0, "the hold is computing time: {}", held.stats.elapsed_ms);
        assert_eq!(zeroed(held), zeroed(plain));
        // Held past its deadline: cut short by it, like a slow plan.
        let long = Delay(Some(Duration::from_secs(600)));
        let cut_short = |plan: Plan| {
            let plan = serde_json::to_value(plan).unwrap();
            let unresolved = plan["unresolved"].as_array().unwrap();
            assert_eq!(plan["status"], "unresolved", "{plan}");
            assert!(!unresolved.is_empty() && unresolved.iter().all(|u| u["reason"] == "deadline"), "{plan}");
        };
        cut_short(long.plan(&engine, request(Some(20)), Instant::now()).unwrap());
        // A batch item alike; a bad one is its problem, not held.
        match long.plan_item(&engine, &body(Some(20))) {
            BatchItem::Plan(plan) => cut_short(*plan),
            BatchItem::Error(p) => panic!("{p:?}"),
        }
        assert!(matches!(Delay(Some(Duration::from_secs(600))).plan_item(&engine, b"{}"), BatchItem::Error(_)));
    }
}
