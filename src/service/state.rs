//! The state every handler, middleware and gRPC call shares, built once
//! from the settings. It knows the pieces it holds and nothing that reads
//! it: handlers, extractors and the router import it, never the other way.

use crate::api::Engine;
use crate::service::auth::ApiToken;
use crate::service::budget::MemoryBudget;
use crate::service::metrics::Metrics;
use crate::service::pool::Pool;
use crate::service::settings::Settings;
use crate::service::shutdown::ShutdownClock;
use axum::body::Bytes;
use std::collections::BTreeMap;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Duration;

/// State shared by every handler; cheap to clone.
#[derive(Debug, Clone)]
pub struct AppState {
    /// Validation and planning (the contract layer).
    pub engine: Arc<Engine>,
    /// The bounded worker pool every computation runs on.
    pub pool: Pool,
    /// Counters, gauges, histograms.
    pub metrics: Arc<Metrics>,
    /// `--api-token`, when set.
    pub token: Option<ApiToken>,
    /// Body size limit, bytes.
    pub body_limit: usize,
    /// Time a body may take to arrive.
    pub body_timeout: Duration,
    /// Set when shutdown begins: readiness turns 503.
    pub draining: Arc<AtomicBool>,
    /// Whether the test-only fault injection header is honoured.
    pub test_hooks: bool,
    /// Built-in skeletons, serialised once at start-up.
    pub catalogue: Arc<Catalogue>,
    /// The shutdown sequence's clock: answers before the grace period ends.
    pub shutdown: Arc<ShutdownClock>,
    /// Bytes of bodies and answers in flight.
    pub budget: MemoryBudget,
    /// Largest answer, bytes.
    pub max_answer_bytes: usize,
    /// Sampled frames one answer may hold.
    pub max_answer_frames: u64,
}

impl AppState {
    /// The state for `settings`.
    pub fn new(settings: &Settings) -> Self {
        let metrics = Arc::new(Metrics::new(settings.workers, settings.queue));
        let shutdown = Arc::new(ShutdownClock::default());
        let engine = Arc::new(Engine::new(settings.limits(), Some(settings.deadline())).with_cutoff(shutdown.cutoff()));
        Self {
            shutdown,
            budget: MemoryBudget::new(settings.max_inflight_bytes),
            max_answer_bytes: settings.max_answer_bytes,
            max_answer_frames: settings.max_answer_frames as u64,
            catalogue: Arc::new(Catalogue::new(&engine)),
            engine,
            pool: Pool::with_waiting_room(
                settings.workers,
                settings.queue,
                settings.waiting_room,
                settings.max_wait(),
                metrics.clone(),
            ),
            metrics,
            token: settings.api_token.as_deref().map(ApiToken::new),
            body_limit: settings.max_body_bytes,
            body_timeout: settings.body_timeout(),
            draining: Arc::new(AtomicBool::new(false)),
            test_hooks: settings.test_hooks,
        }
    }

    /// Marks the service as shutting down.
    pub fn drain(&self) {
        self.draining.store(true, Ordering::SeqCst);
    }

    /// Whether shutdown has begun: the drain, or the signal that starts it
    /// already delivered (see [`crate::service::shutdown::signalled`]).
    pub fn is_draining(&self) -> bool {
        self.draining.load(Ordering::SeqCst) || crate::service::shutdown::signalled()
    }
}

/// The built-in skeletons, serialised once at start-up (they never change).
#[derive(Debug)]
pub struct Catalogue {
    /// `{"skeletons":[..]}`.
    list: Bytes,
    /// Each skeleton's JSON by name.
    by_name: BTreeMap<String, Bytes>,
}

impl Catalogue {
    /// Serialises the engine's built-ins.
    pub fn new(engine: &Engine) -> Self {
        let specs = engine.skeletons();
        // Skeleton specs hold finite numbers and strings: serialising cannot fail.
        // A struct, not `json!`, so each skeleton keeps its field order.
        #[derive(serde::Serialize)]
        struct List<'a> {
            skeletons: &'a [crate::core::skeleton::SkeletonSpec],
        }
        let list = serde_json::to_vec(&List { skeletons: &specs }).expect("skeletons serialise");
        let by_name = specs
            .iter()
            .map(|s| (s.name.clone(), Bytes::from(serde_json::to_vec(s).expect("skeletons serialise"))))
            .collect();
        Self { list: Bytes::from(list), by_name }
    }

    /// `{"skeletons":[..]}`, as `GET /v1/skeletons` answers.
    pub fn list(&self) -> Bytes {
        self.list.clone()
    }

    /// One skeleton's JSON, as `GET /v1/skeletons/{name}` answers.
    pub fn get(&self, name: &str) -> Option<Bytes> {
        self.by_name.get(name).cloned()
    }

    /// Every built-in's name, in order.
    pub fn names(&self) -> Vec<String> {
        self.by_name.keys().cloned().collect()
    }
}
