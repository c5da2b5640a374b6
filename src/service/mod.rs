//! The HTTP/JSON service (docs/contract.md §4–6): the planning pipeline behind
//! axum, on a bounded blocking worker pool. The only module of the crate
//! that knows HTTP, axum or tokio.
//!
//! ## Map
//! - [`settings`] — flags of `viapoint serve` and their environment twins.
//! - [`state`] — what every handler shares ([`state::AppState`]), built from the settings.
//! - [`app`] — the route table and layers ([`app::app`]).
//! - [`handlers`] — the endpoints.
//! - [`answer`] — what every endpoint does with its work and answer: the pool hand-over, the held body, the status header.
//! - [`batch`] — the batch envelope's rules and the fan-out of its items
//!   onto the pool, shared by the HTTP and gRPC batch calls.
//! - [`body`] — the JSON body extractor (415, 413, 408), its bytes reserved first.
//! - [`budget`] — the process-wide memory budget of bodies and answers in flight.
//! - [`streamed`] — a response body sent piece by piece (the batch answer), each piece charged until sent.
//! - [`compress`] — answers gzip-, br- or zstd-encoded by `Accept-Encoding` (not gRPC); compressed request bodies inflated.
//! - [`negotiate`] — the answer format of `POST /v1/plan` by `Accept` (JSON, glTF, BVH; 406).
//! - [`pool`] — admission queue and worker pool (503, panics).
//! - [`errors`] — every error answer, as RFC 9457 problems.
//! - [`auth`] — optional bearer token.
//! - [`observe`] — request ids, spans, request metrics, internal-error logs.
//! - [`metrics`] — the Prometheus registry.
//! - [`protocol`] — hyper's automatic answers to unparsable requests, as problems.
//! - [`shutdown`] — the shutdown sequence: drain, grace, every request answered.
//! - [`server`] — connections (HTTP/1.1 and HTTP/2), timeouts, graceful shutdown, signals.
//! - [`grpc`] — the gRPC services on the same port (see docs/grpc.md).
//! - [`hooks`] — test-only fault injection (off by default).
//! - [`viewer`] — the browser viewer's page and files at `/viewer`, embedded.
//!
//! [`run`] takes a bound listener and a shutdown future, so tests start the
//! service on port 0 and stop it when they like; [`serve`] is what the
//! binary calls.

pub mod answer;
pub mod app;
pub mod auth;
pub mod batch;
pub mod body;
pub mod budget;
pub mod compress;
pub mod errors;
pub mod grpc;
pub mod handlers;
pub mod hooks;
pub mod metrics;
pub mod negotiate;
pub mod observe;
pub mod pool;
pub mod protocol;
pub mod rig;
pub mod server;
pub mod settings;
pub mod shutdown;
pub mod state;
pub mod streamed;
pub mod viewer;

pub use settings::{LogFormat, Settings};

use std::future::Future;
use std::io::IsTerminal;
use std::process::ExitCode;
use std::time::Duration;
use tokio::net::TcpListener;
use tracing::{error, info};

/// Plans still computing after the grace period are abandoned after this
/// much more time when the runtime shuts down (their threads cannot be
/// cancelled; the process exits without them).
const RUNTIME_SHUTDOWN_WAIT: Duration = Duration::from_millis(200);

/// Installs the tracing subscriber for the service's logs (standard error).
/// Does nothing if one is installed already.
pub fn init_tracing(settings: &Settings) {
    // The filter was checked while parsing the settings.
    let filter = tracing_subscriber::EnvFilter::try_new(&settings.log)
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info"));
    let fmt = tracing_subscriber::fmt().with_env_filter(filter).with_writer(std::io::stderr);
    let _ = match settings.log_format {
        LogFormat::Pretty => fmt.with_ansi(std::io::stderr().is_terminal()).try_init(),
        LogFormat::Json => {
            // Panics (caught by the pool, answered 500) would otherwise
            // print a plain-text line into a JSON log stream; log them as
            // events instead, with where they happened, inside the
            // request's span.
            std::panic::set_hook(Box::new(|info| tracing::error!(panic = %info, "panic")));
            fmt.json().with_current_span(true).with_span_list(false).try_init()
        }
    };
}

/// Runs the service until SIGTERM or Ctrl-C; exit code 0 after a graceful
/// shutdown, 1 when it cannot start (e.g. the address is taken).
pub fn serve(settings: Settings) -> ExitCode {
    let runtime = match tokio::runtime::Builder::new_multi_thread().enable_all().build() {
        Ok(rt) => rt,
        Err(e) => {
            error!(error = %e, "cannot start the async runtime");
            return ExitCode::FAILURE;
        }
    };
    shutdown::flag_signals();
    let result = runtime.block_on(async {
        let listener = TcpListener::bind(settings.bind).await?;
        run(listener, settings, server::shutdown_signal()).await;
        Ok::<(), std::io::Error>(())
    });
    runtime.shutdown_timeout(RUNTIME_SHUTDOWN_WAIT);
    match result {
        Ok(()) => {
            info!("stopped");
            ExitCode::SUCCESS
        }
        Err(e) => {
            error!(error = %e, "cannot listen");
            eprintln!("viapoint: cannot listen: {e}");
            ExitCode::FAILURE
        }
    }
}

/// Serves on `listener` until `shutdown` resolves, then stops accepting,
/// lets in-flight requests finish within the grace period, and returns.
pub async fn run(listener: TcpListener, settings: Settings, shutdown: impl Future<Output = ()>) {
    let state = state::AppState::new(&settings);
    let router = app::app(state.clone(), &settings.cors_origins);
    let addr = listener.local_addr().map_or_else(|_| "?".to_string(), |a| a.to_string());
    info!(
        %addr,
        workers = settings.workers,
        queue = settings.queue,
        deadline_ms = settings.deadline_ms,
        auth = settings.api_token.is_some(),
        "listening"
    );
    let limits = server::ConnectionLimits {
        header_timeout: settings.header_timeout(),
        idle_timeout: settings.idle_timeout(),
        keep_alive_timeout: settings.keep_alive_timeout(),
        http2_keep_alive_interval: settings.http2_keep_alive_interval(),
    };
    let mut grpc = grpc::Grpc::new(&state, &settings).await;
    // Browsers call gRPC-Web across origins too: the same CORS answers.
    let grpc_router = match app::cors(&settings.cors_origins) {
        Some(cors) => grpc.router().layer(cors),
        None => grpc.router(),
    };
    let routers = server::Routers { http: router, grpc: Some(grpc_router) };
    let draining = state.clone();
    let (drain, grace) = (settings.shutdown_drain(), settings.shutdown_grace());
    let shutdown = async move {
        shutdown.await;
        let timeline = shutdown::Timeline::new(std::time::Instant::now(), drain, grace);
        draining.drain();
        draining.shutdown.begin(&timeline);
        grpc.drain().await;
        info!(
            drain_ms = drain.as_millis() as u64,
            grace_ms = grace.as_millis() as u64,
            "shutting down: not ready; still serving until the drain ends"
        );
        tokio::time::sleep_until(timeline.close.into()).await;
    };
    server::serve(listener, routers, limits, state.metrics.clone(), grace, shutdown).await;
}
