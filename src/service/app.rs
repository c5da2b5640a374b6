//! The router: every route in one table, and the layers around them (the
//! state they share is [`crate::service::state`]).
//!
//! [`ROUTES`] is the single list of what the service serves; [`app`] builds
//! the router from it and the OpenAPI test checks it against
//! `openapi.yaml`, so the two cannot drift apart. Layers, from the outside
//! in: request id, span, log line and metrics ([`observe`]); compression of
//! answers ([`compress`](crate::service::compress)); CORS (when origins are
//! configured; it answers preflights itself); panic catching; inflation of
//! compressed request bodies; the body-size cap; and, on authenticated
//! routes only, the token check.

use crate::service::auth::require_token;
use crate::service::compress::Drain;
use crate::service::errors::{method_not_allowed, not_found, panic_response};
use crate::service::observe::{observe, X_REQUEST_ID};
use crate::service::state::AppState;
use crate::service::viewer;
use crate::service::{answer, handlers};
use axum::extract::DefaultBodyLimit;
use axum::http::{header, HeaderName, HeaderValue, Method};
use axum::routing::{on, MethodFilter, MethodRouter};
use axum::Router;
use std::time::Duration;
use tower_http::catch_panic::CatchPanicLayer;
use tower_http::cors::{AllowOrigin, CorsLayer};

/// What a route does.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Operation {
    /// `POST /v1/plan`.
    Plan,
    /// `POST /v1/plan/batch`.
    Batch,
    /// `POST /v1/mobility`.
    Mobility,
    /// `POST /v1/import/bvh`.
    ImportBvh,
    /// `GET /v1/skeletons`.
    Skeletons,
    /// `GET /v1/skeletons/{name}`.
    Skeleton,
    /// `GET /healthz`.
    Health,
    /// `GET /readyz`.
    Ready,
    /// `GET /metrics`.
    Metrics,
    /// `GET /openapi.yaml`.
    OpenApi,
}

/// One served route.
#[derive(Debug, Clone)]
pub struct Route {
    /// HTTP method (HEAD is answered for every GET route as well).
    pub method: Method,
    /// Path template, axum and OpenAPI syntax alike (`{name}`).
    pub path: &'static str,
    /// The handler.
    pub operation: Operation,
    /// Whether `--api-token` guards it.
    pub authenticated: bool,
}

/// Every route the service serves.
pub const ROUTES: &[Route] = &[
    Route { method: Method::POST, path: "/v1/plan", operation: Operation::Plan, authenticated: true },
    Route { method: Method::POST, path: "/v1/plan/batch", operation: Operation::Batch, authenticated: true },
    Route { method: Method::POST, path: "/v1/mobility", operation: Operation::Mobility, authenticated: true },
    Route { method: Method::POST, path: "/v1/import/bvh", operation: Operation::ImportBvh, authenticated: true },
    Route { method: Method::GET, path: "/v1/skeletons", operation: Operation::Skeletons, authenticated: true },
    Route { method: Method::GET, path: "/v1/skeletons/{name}", operation: Operation::Skeleton, authenticated: true },
    Route { method: Method::GET, path: "/healthz", operation: Operation::Health, authenticated: false },
    Route { method: Method::GET, path: "/readyz", operation: Operation::Ready, authenticated: false },
    Route { method: Method::GET, path: "/metrics", operation: Operation::Metrics, authenticated: false },
    Route { method: Method::GET, path: "/openapi.yaml", operation: Operation::OpenApi, authenticated: false },
];

/// The router with every route of [`ROUTES`] and every layer.
pub fn app(state: AppState, cors_origins: &[String]) -> Router {
    let mut router = Router::new();
    for route in ROUTES {
        let mut endpoint = endpoint(route);
        if let (true, Some(token)) = (route.authenticated, &state.token) {
            endpoint = endpoint.route_layer(axum::middleware::from_fn_with_state(token.clone(), require_token));
        }
        router = router.route(route.path, endpoint);
    }
    // The viewer's static page and files: open, whatever the token.
    let router = router.merge(viewer::router());
    // Fallbacks before layers, so the layers wrap them too.
    let mut router = router
        .method_not_allowed_fallback(method_not_allowed)
        .fallback(not_found)
        .layer(DefaultBodyLimit::max(state.body_limit))
        .layer(crate::service::compress::inflate())
        .layer(axum::middleware::from_fn_with_state(
            Drain { most: state.body_limit, within: state.body_timeout },
            crate::service::compress::mark,
        ))
        .layer(CatchPanicLayer::custom(panic_response));
    if let Some(cors) = cors(cors_origins) {
        router = router.layer(cors);
    }
    // Inside observe, so that it still sees a streamed answer's mark.
    router
        .layer(crate::service::compress::layer())
        .layer(axum::middleware::from_fn_with_state(state.metrics.clone(), observe))
        .with_state(state)
}

fn endpoint(route: &Route) -> MethodRouter<AppState> {
    // The methods in ROUTES are GET and POST, both valid filters.
    let m = MethodFilter::try_from(route.method.clone()).expect("ROUTES use standard methods");
    match route.operation {
        Operation::Plan => on(m, handlers::plan),
        Operation::Batch => on(m, handlers::batch),
        Operation::Mobility => on(m, handlers::mobility),
        Operation::ImportBvh => on(m, handlers::import_bvh),
        Operation::Skeletons => on(m, handlers::skeletons),
        Operation::Skeleton => on(m, handlers::skeleton),
        Operation::Health => on(m, handlers::healthz),
        Operation::Ready => on(m, handlers::readyz),
        Operation::Metrics => on(m, handlers::metrics),
        Operation::OpenApi => on(m, handlers::openapi),
    }
}

/// CORS for browser clients (VR editors, WebGL): the configured origins
/// may call every route with JSON bodies, the bearer token and a request
/// id, and read the request id and `Retry-After` of the answer; and call
/// the gRPC-Web methods with gRPC-Web's own headers, reading the status a
/// trailers-only answer carries in its headers. `None` without origins.
pub fn cors(origins: &[String]) -> Option<CorsLayer> {
    if origins.is_empty() {
        return None;
    }
    let allow = if origins.iter().any(|o| o == "*") {
        AllowOrigin::any()
    } else {
        // Settings checked each origin is visible ASCII: valid header values.
        AllowOrigin::list(
            origins.iter().map(|o| HeaderValue::from_str(o).expect("origins are checked by the settings")),
        )
    };
    Some(
        CorsLayer::new()
            .allow_origin(allow)
            .allow_methods([Method::GET, Method::POST])
            .allow_headers([
                header::CONTENT_TYPE,
                header::CONTENT_ENCODING,
                header::AUTHORIZATION,
                X_REQUEST_ID.clone(),
                HeaderName::from_static("x-grpc-web"),
                HeaderName::from_static("x-user-agent"),
                HeaderName::from_static("grpc-timeout"),
            ])
            .expose_headers([
                X_REQUEST_ID.clone(),
                header::RETRY_AFTER,
                answer::X_VIAPOINT_STATUS,
                HeaderName::from_static("grpc-status"),
                HeaderName::from_static("grpc-message"),
                HeaderName::from_static("grpc-status-details-bin"),
            ])
            .max_age(Duration::from_secs(600)),
    )
}
