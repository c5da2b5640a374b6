//! Prometheus metrics (`GET /metrics`, OpenMetrics text).
//!
//! What an operator of a planning service watches: traffic and latency per
//! route and status, how full the worker pool is (busy workers, queue
//! depth, rejections), and what the planner concluded (outcomes, unresolved
//! reasons, candidates evaluated). Route labels are the router's path
//! templates (`/v1/skeletons/{name}`), never raw paths, so a scanner
//! probing random URLs cannot blow up the series count.

use crate::api::response::Plan;
use crate::core::plan::{Reason, Verdict};
use prometheus_client::encoding::EncodeLabelSet;
use prometheus_client::metrics::counter::Counter;
use prometheus_client::metrics::family::Family;
use prometheus_client::metrics::gauge::Gauge;
use prometheus_client::metrics::histogram::{exponential_buckets, Histogram};
use prometheus_client::registry::Registry;
use std::time::Duration;

/// Labels of one request count.
#[derive(Debug, Clone, Hash, PartialEq, Eq, EncodeLabelSet)]
pub struct RequestLabels {
    /// HTTP method.
    pub method: String,
    /// Path template, or `unmatched`.
    pub route: String,
    /// Response status code.
    pub status: u16,
}

/// Labels of one gRPC call count.
#[derive(Debug, Clone, Hash, PartialEq, Eq, EncodeLabelSet)]
pub struct GrpcLabels {
    /// The method's path (`/viapoint.v1.Planner/Plan`), or `unknown`.
    pub method: &'static str,
    /// The call's status code name (`OK`, `INVALID_ARGUMENT`, ...).
    pub code: &'static str,
}

/// Labels of the latency histogram.
#[derive(Debug, Clone, Hash, PartialEq, Eq, EncodeLabelSet)]
pub struct RouteLabels {
    /// Path template, or `unmatched`.
    pub route: String,
}

/// Labels of a plan outcome.
#[derive(Debug, Clone, Hash, PartialEq, Eq, EncodeLabelSet)]
pub struct OutcomeLabels {
    /// `collision_free`, `unresolved`, `invalid` (400/422) or `failed` (500).
    pub outcome: &'static str,
}

/// Labels of an unresolved collision.
#[derive(Debug, Clone, Hash, PartialEq, Eq, EncodeLabelSet)]
pub struct ReasonLabels {
    /// The contract's reason (`deadline`, `no_valid_candidate`, ...).
    pub reason: &'static str,
}

/// What one plan concluded, for the counters.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Outcome {
    /// A plan was computed.
    Planned {
        /// `collision_free` or `unresolved`.
        status: &'static str,
        /// Reasons of the collisions left.
        unresolved: Vec<&'static str>,
        /// Candidate postures evaluated.
        candidates: u64,
    },
    /// The request broke the contract.
    Invalid,
    /// The plan panicked.
    Failed,
}

impl Outcome {
    /// What a computed plan counts as: its verdict, the reasons of what it
    /// left unresolved, the candidates it weighed. Label values are the
    /// contract's names (docs/contract.md §4), matched exhaustively.
    pub fn of_plan(p: &Plan) -> Self {
        Outcome::Planned {
            status: match p.status {
                Verdict::CollisionFree => "collision_free",
                Verdict::Unresolved => "unresolved",
            },
            unresolved: p
                .unresolved
                .iter()
                .map(|u| match u.reason {
                    Reason::NoValidCandidate => "no_valid_candidate",
                    Reason::KeyframeCollides => "keyframe_collides",
                    Reason::NotCorrectable => "not_correctable",
                    Reason::LimitReached => "limit_reached",
                    Reason::Deadline => "deadline",
                })
                .collect(),
            candidates: p.stats.candidates_evaluated,
        }
    }
}

/// Seconds; 5 ms to ~41 s in doublings: a small scene plans in
/// milliseconds, a 2 000-frame mesh scene near the default deadline.
fn latency_histogram() -> Histogram {
    Histogram::new(exponential_buckets(0.005, 2.0, 14))
}

/// The service's metrics and the registry that encodes them.
#[derive(Debug)]
pub struct Metrics {
    registry: Registry,
    /// Requests answered, by method, route and status.
    pub requests: Family<RequestLabels, Counter>,
    /// Time from request head to answer, by route.
    pub latency: Family<RouteLabels, Histogram, fn() -> Histogram>,
    /// Admitted jobs (plans, batch items, mobility) waiting for a worker.
    pub queue_depth: Gauge,
    /// Workers computing right now.
    pub busy_workers: Gauge,
    /// Requests refused with 503 because the pool was full: the waiting
    /// room full, or no place within the longest wait.
    pub rejected: Counter,
    /// Requests in the waiting room, waiting for an admission place.
    pub waiting: Gauge,
    /// Plans by outcome (batch items count one each).
    pub plans: Family<OutcomeLabels, Counter>,
    /// Collisions left unresolved, by reason.
    pub unresolved: Family<ReasonLabels, Counter>,
    /// Candidate postures the planner evaluated.
    pub candidates: Counter,
    /// gRPC calls answered, by method and status code.
    pub grpc: Family<GrpcLabels, Counter>,
    /// Connections accepted.
    pub connections: Counter,
    /// Connections open right now.
    pub open_connections: Gauge,
}

impl Metrics {
    /// Registers every metric; `workers` and `queue` are published as gauges
    /// so dashboards can show how full the pool is.
    pub fn new(workers: usize, queue: usize) -> Self {
        let mut registry = Registry::with_prefix("viapoint");
        let requests = Family::<RequestLabels, Counter>::default();
        let latency = Family::<RouteLabels, Histogram, fn() -> Histogram>::new_with_constructor(
            latency_histogram as fn() -> Histogram,
        );
        let (queue_depth, busy_workers) = (Gauge::default(), Gauge::default());
        let (rejected, candidates) = (Counter::default(), Counter::default());
        let waiting = Gauge::default();
        let plans = Family::<OutcomeLabels, Counter>::default();
        let unresolved = Family::<ReasonLabels, Counter>::default();
        let capacity_workers: Gauge = Gauge::default();
        let capacity_queue: Gauge = Gauge::default();
        capacity_workers.set(i64::try_from(workers).unwrap_or(i64::MAX));
        capacity_queue.set(i64::try_from(queue).unwrap_or(i64::MAX));

        registry.register("http_requests", "HTTP requests answered, by method, route and status", requests.clone());
        let grpc = Family::<GrpcLabels, Counter>::default();
        registry.register("grpc_requests", "gRPC calls answered, by method and status code", grpc.clone());
        registry.register(
            "http_request_duration_seconds",
            "Time from request head to answer, by route",
            latency.clone(),
        );
        registry.register("pool_workers", "Workers of the planning pool", capacity_workers);
        registry.register(
            "pool_queue_capacity",
            "Jobs the admission queue holds beyond the busy workers",
            capacity_queue,
        );
        registry.register("pool_queue_depth", "Admitted jobs waiting for a worker", queue_depth.clone());
        registry.register("pool_busy_workers", "Workers computing right now", busy_workers.clone());
        registry.register("pool_rejected", "Requests answered 503 because the pool was full", rejected.clone());
        registry.register(
            "pool_waiting",
            "Requests in the waiting room, in arrival order, for an admission place",
            waiting.clone(),
        );
        registry.register("plans", "Plans by outcome: collision_free, unresolved, invalid, failed", plans.clone());
        registry.register(
            "plan_unresolved",
            "Collisions left unresolved in answered plans, by reason",
            unresolved.clone(),
        );
        registry.register(
            "plan_candidates_evaluated",
            "Candidate postures evaluated by the planner",
            candidates.clone(),
        );
        let (connections, open_connections) = (Counter::default(), Gauge::default());
        registry.register("connections_accepted", "TCP connections accepted", connections.clone());
        registry.register("connections_open", "TCP connections open right now", open_connections.clone());
        Self {
            registry,
            requests,
            latency,
            queue_depth,
            busy_workers,
            rejected,
            waiting,
            plans,
            unresolved,
            candidates,
            grpc,
            connections,
            open_connections,
        }
    }

    /// Counts one answered request.
    pub fn observe_request(&self, method: &str, route: &str, status: u16, elapsed: Duration) {
        self.requests
            .get_or_create(&RequestLabels { method: method.to_string(), route: route.to_string(), status })
            .inc();
        self.latency.get_or_create(&RouteLabels { route: route.to_string() }).observe(elapsed.as_secs_f64());
    }

    /// Counts one answered gRPC call.
    pub fn observe_grpc(&self, method: &'static str, code: &'static str) {
        self.grpc.get_or_create(&GrpcLabels { method, code }).inc();
    }

    /// Counts one plan's outcome.
    pub fn observe_plan(&self, outcome: &Outcome) {
        let label = match outcome {
            Outcome::Planned { status, unresolved, candidates } => {
                self.candidates.inc_by(*candidates);
                for &reason in unresolved {
                    self.unresolved.get_or_create(&ReasonLabels { reason }).inc();
                }
                status
            }
            Outcome::Invalid => "invalid",
            Outcome::Failed => "failed",
        };
        self.plans.get_or_create(&OutcomeLabels { outcome: label }).inc();
    }

    /// The OpenMetrics text of every metric.
    pub fn encode(&self) -> String {
        let mut out = String::new();
        // Writing into a String cannot fail.
        prometheus_client::encoding::text::encode(&mut out, &self.registry)
            .expect("encoding into a String cannot fail");
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn encodes_counters_gauges_and_histograms() {
        let m = Metrics::new(2, 8);
        m.observe_request("POST", "/v1/plan", 200, Duration::from_millis(12));
        m.observe_plan(&Outcome::Planned { status: "unresolved", unresolved: vec!["deadline"], candidates: 36 });
        m.observe_grpc("/viapoint.v1.Planner/Plan", "INVALID_ARGUMENT");
        let text = m.encode();
        for line in [
            r#"viapoint_http_requests_total{method="POST",route="/v1/plan",status="200"} 1"#,
            r#"viapoint_plans_total{outcome="unresolved"} 1"#,
            r#"viapoint_plan_unresolved_total{reason="deadline"} 1"#,
            "viapoint_plan_candidates_evaluated_total 36",
            "viapoint_pool_workers 2",
            "viapoint_pool_queue_depth 0",
            "viapoint_connections_accepted_total 0",
            "viapoint_connections_open 0",
            r#"viapoint_grpc_requests_total{method="/viapoint.v1.Planner/Plan",code="INVALID_ARGUMENT"} 1"#,
        ] {
            assert!(text.contains(line), "missing {line} in\n{text}");
        }
        assert!(text.contains("viapoint_http_request_duration_seconds_bucket{le="), "{text}");
    }
}
