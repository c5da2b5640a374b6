//! Settings of `viapoint serve`: command-line flags, each with an
//! environment-variable twin (`--workers` / `VIAPOINT_WORKERS`).
//!
//! Every value is checked while parsing (ranges, origins, log filters), so
//! the service starts only with settings it can honour, and a typo stops
//! start-up with a message naming the flag. The defaults need no
//! configuration at all: 127.0.0.1:8080, one worker per core, the built-in
//! skeleton and the core's default [`Limits`].

use crate::core::limits::Limits;
use clap::builder::RangedU64ValueParser;
use clap::{Args, Parser, ValueEnum};
use std::ffi::OsString;
use std::net::SocketAddr;
use std::time::Duration;

/// Settings of `viapoint serve`.
#[derive(Debug, Clone, Args)]
pub struct Settings {
    /// Address to listen on; port 0 picks a free port (logged at start-up).
    #[arg(long, env = "VIAPOINT_BIND", default_value = "127.0.0.1:8080")]
    pub bind: SocketAddr,

    /// Plans computed at once, each on its own blocking thread (the default is one per core).
    #[arg(long, env = "VIAPOINT_WORKERS", default_value_t = default_workers(), value_parser = count(1))]
    pub workers: usize,

    /// Requests admitted to wait for a busy worker; past that a request
    /// waits in the waiting room for a place.
    #[arg(long, env = "VIAPOINT_QUEUE", default_value_t = 64, value_parser = count(0))]
    pub queue: usize,

    /// Requests that wait, in arrival order, for a place when every worker
    /// and queue place is taken; past that the answer is 503 at once. 0:
    /// no waiting room. A waiting request holds only its connection and its
    /// body's share of the memory budget, so the default is set above the
    /// connections clients keep open at once: while every request in flight
    /// finds room, none is refused before its wait is over, and a client
    /// that retries is served in its turn, not outrun by ones that resend
    /// at once (BENCHMARKS.md "Retry fairness").
    #[arg(long, env = "VIAPOINT_WAITING_ROOM", default_value_t = 1024, value_parser = count(0))]
    pub waiting_room: usize,

    /// The longest a request waits in the waiting room for a place,
    /// milliseconds; then the answer is 503 with a `Retry-After` computed
    /// from the line ahead.
    #[arg(long, env = "VIAPOINT_MAX_WAIT_MS", default_value_t = 5_000, value_parser = millis(1))]
    pub max_wait_ms: u64,

    /// Largest request body, bytes; larger bodies are answered 413.
    #[arg(long, env = "VIAPOINT_MAX_BODY_BYTES", default_value_t = 8 * 1024 * 1024, value_parser = count(1))]
    pub max_body_bytes: usize,

    /// Bytes of request bodies and answers held at once, over every request
    /// in flight; a request that cannot reserve its share is answered 503.
    #[arg(long, env = "VIAPOINT_MAX_INFLIGHT_BYTES", default_value_t = 128 * 1024 * 1024, value_parser = count(64 * 1024))]
    pub max_inflight_bytes: usize,

    /// Largest answer, bytes (a plan, or a whole batch); a larger one is
    /// refused (422 for a plan, an item's problem in a batch).
    #[arg(long, env = "VIAPOINT_MAX_ANSWER_BYTES", default_value_t = 32 * 1024 * 1024, value_parser = count(64 * 1024))]
    pub max_answer_bytes: usize,

    /// Sampled frames one answer may hold (`include_frames`), summed over a
    /// batch's items: frames × scenes; more is a 422 before any planning.
    #[arg(long, env = "VIAPOINT_MAX_ANSWER_FRAMES", default_value_t = 20_000, value_parser = count(2))]
    pub max_answer_frames: usize,

    /// Compute deadline of one plan, milliseconds, from the moment a worker
    /// takes it; a request's `options.deadline_ms` can only lower it.
    #[arg(long, env = "VIAPOINT_DEADLINE_MS", default_value_t = 10_000, value_parser = millis(1))]
    pub deadline_ms: u64,

    /// Log format on standard error.
    #[arg(long, env = "VIAPOINT_LOG_FORMAT", value_enum, default_value_t = LogFormat::Pretty)]
    pub log_format: LogFormat,

    /// Log filter (tracing-subscriber `EnvFilter` syntax, e.g. `info,viapoint=debug`).
    #[arg(long, env = "VIAPOINT_LOG", default_value = "info", value_parser = log_filter)]
    pub log: String,

    /// Bearer token required on /v1/* (off when absent). /healthz, /readyz,
    /// /metrics and /openapi.yaml stay open.
    #[arg(long, env = "VIAPOINT_API_TOKEN", hide_env_values = true, value_parser = token)]
    pub api_token: Option<String>,

    /// Browser origin allowed by CORS, e.g. `https://editor.example.com`;
    /// repeat the flag or separate with commas; `*` allows any origin.
    /// None (the default): no CORS headers.
    #[arg(long = "cors-origin", env = "VIAPOINT_CORS_ORIGIN", value_delimiter = ',', value_parser = origin)]
    pub cors_origins: Vec<String>,

    /// After SIGTERM or Ctrl-C: how long readiness reports 503 while the
    /// listener still serves (so load balancers stop sending), milliseconds.
    #[arg(long, env = "VIAPOINT_SHUTDOWN_DRAIN_MS", default_value_t = 5_000)]
    pub shutdown_drain_ms: u64,

    /// After the drain: how long in-flight requests may still take once the
    /// listener closed, milliseconds; every one is answered within it.
    #[arg(long, env = "VIAPOINT_SHUTDOWN_GRACE_MS", default_value_t = 20_000)]
    pub shutdown_grace_ms: u64,

    /// A request head must arrive in full within this many milliseconds of
    /// its first byte, and a new connection must send one within it;
    /// otherwise the connection is closed.
    #[arg(long, env = "VIAPOINT_HEADER_TIMEOUT_MS", default_value_t = 10_000, value_parser = millis(1))]
    pub header_timeout_ms: u64,

    /// A request body must arrive in full within this many milliseconds of its head (else 408).
    #[arg(long, env = "VIAPOINT_BODY_TIMEOUT_MS", default_value_t = 30_000, value_parser = millis(1))]
    pub body_timeout_ms: u64,

    /// A connection that moves no byte for this many milliseconds while an
    /// answer is being sent and none of its requests is being computed is
    /// closed (a client that stopped reading its answer).
    #[arg(long, env = "VIAPOINT_IDLE_TIMEOUT_MS", default_value_t = 60_000, value_parser = millis(1))]
    pub idle_timeout_ms: u64,

    /// A kept-alive connection waiting for its next request is closed after
    /// this many milliseconds without a byte; HTTP/1.1 answers tell clients
    /// in `Keep-Alive: timeout=…` (seconds). The default is above the idle
    /// time of common client pools (60–90 s), so that they close first.
    #[arg(long, env = "VIAPOINT_KEEP_ALIVE_TIMEOUT_MS", default_value_t = 120_000, value_parser = millis(1))]
    pub keep_alive_timeout_ms: u64,

    /// Over HTTP/2 (gRPC): a connection whose peer has sent nothing for
    /// this many milliseconds is pinged, and closed if the answer takes as
    /// long again, so a peer gone without a word (a crash, a dropped
    /// network) is found within two intervals, even while a call is open.
    /// These pings and their answers do not keep an idle connection from
    /// the keep-alive timeout. 0 turns them off.
    #[arg(long, env = "VIAPOINT_HTTP2_KEEP_ALIVE_INTERVAL_MS", default_value_t = 30_000)]
    pub http2_keep_alive_interval_ms: u64,

    /// Size limits of requests (the core's `Limits`).
    #[command(flatten)]
    pub limits: LimitSettings,

    /// Test-only hooks (a header that makes a plan panic in its worker).
    /// Never enable in production.
    #[arg(long, env = "VIAPOINT_TEST_HOOKS", hide = true)]
    pub test_hooks: bool,
}

/// The core's size limits as flags; defaults are [`Limits::default`].
#[derive(Debug, Clone, Args)]
pub struct LimitSettings {
    /// Keyframes in one plan request.
    #[arg(long, env = "VIAPOINT_MAX_KEYFRAMES", default_value_t = Limits::default().max_keyframes, value_parser = count(2))]
    pub max_keyframes: usize,
    /// Obstacles in one plan request.
    #[arg(long, env = "VIAPOINT_MAX_OBSTACLES", default_value_t = Limits::default().max_obstacles, value_parser = count(0))]
    pub max_obstacles: usize,
    /// Vertices of one mesh or convex obstacle.
    #[arg(long, env = "VIAPOINT_MAX_MESH_VERTICES", default_value_t = Limits::default().max_mesh_vertices, value_parser = count(1))]
    pub max_mesh_vertices: usize,
    /// Triangles of one mesh obstacle.
    #[arg(long, env = "VIAPOINT_MAX_MESH_TRIANGLES", default_value_t = Limits::default().max_mesh_triangles, value_parser = count(1))]
    pub max_mesh_triangles: usize,
    /// Vertices over all obstacles of one request.
    #[arg(long, env = "VIAPOINT_MAX_TOTAL_VERTICES", default_value_t = Limits::default().max_total_vertices, value_parser = count(1))]
    pub max_total_vertices: usize,
    /// The `frames` option (samples over the animation).
    #[arg(long, env = "VIAPOINT_MAX_FRAMES", default_value_t = Limits::default().max_frames, value_parser = count(2))]
    pub max_frames: usize,
    /// Baked frames of one answer (`options.output_rate_hz` × the animation's span).
    #[arg(long, env = "VIAPOINT_MAX_OUTPUT_FRAMES", default_value_t = Limits::default().max_output_frames, value_parser = count(2))]
    pub max_output_frames: usize,
    /// The `max_keyframes_inserted` option.
    #[arg(long, env = "VIAPOINT_MAX_INSERTED", default_value_t = Limits::default().max_inserted, value_parser = count(0))]
    pub max_inserted: usize,
    /// Scenes in one batch request.
    #[arg(long, env = "VIAPOINT_MAX_BATCH", default_value_t = Limits::default().max_batch, value_parser = count(1))]
    pub max_batch: usize,
    /// Joints of a custom skeleton.
    #[arg(long, env = "VIAPOINT_MAX_JOINTS", default_value_t = Limits::default().max_joints, value_parser = count(1))]
    pub max_joints: usize,
    /// Limbs of a custom skeleton.
    #[arg(long, env = "VIAPOINT_MAX_LIMBS", default_value_t = Limits::default().max_limbs, value_parser = count(1))]
    pub max_limbs: usize,
    /// Arms of a custom skeleton.
    #[arg(long, env = "VIAPOINT_MAX_ARMS", default_value_t = Limits::default().max_arms, value_parser = count(1))]
    pub max_arms: usize,
    /// Length of any name (joint, limb, DOF, obstacle id), characters.
    #[arg(long, env = "VIAPOINT_MAX_NAME_LEN", default_value_t = Limits::default().max_name_len, value_parser = count(1))]
    pub max_name_len: usize,
    /// Absolute value of any coordinate, time or size (metres, seconds).
    #[arg(long, env = "VIAPOINT_MAX_ABS_COORDINATE", default_value_t = Limits::default().max_abs_coordinate, value_parser = positive_f64)]
    pub max_abs_coordinate: f64,
}

/// How logs are written.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum LogFormat {
    /// Human-readable lines.
    Pretty,
    /// One JSON object per line, with the request span's fields.
    Json,
}

impl Settings {
    /// Settings from an argument list (the first item is the program name),
    /// with the environment twins of absent flags.
    ///
    /// # Errors
    /// clap's error, naming the flag, for a value out of range or unparsable.
    pub fn from_args<I, T>(args: I) -> Result<Self, clap::Error>
    where
        I: IntoIterator<Item = T>,
        T: Into<OsString> + Clone,
    {
        Only::try_parse_from(args).map(|o| o.settings)
    }

    /// Settings from the environment alone (no flags): `viapoint` with no
    /// subcommand. Exits with clap's message when an environment value is bad.
    pub fn parse_default() -> Self {
        Only::parse_from(["viapoint"]).settings
    }

    /// The core's limits.
    pub fn limits(&self) -> Limits {
        let l = &self.limits;
        Limits {
            max_joints: l.max_joints,
            max_limbs: l.max_limbs,
            max_arms: l.max_arms,
            max_keyframes: l.max_keyframes,
            max_obstacles: l.max_obstacles,
            max_mesh_vertices: l.max_mesh_vertices,
            max_mesh_triangles: l.max_mesh_triangles,
            max_total_vertices: l.max_total_vertices,
            max_frames: l.max_frames,
            max_output_frames: l.max_output_frames,
            max_inserted: l.max_inserted,
            max_batch: l.max_batch,
            max_name_len: l.max_name_len,
            max_abs_coordinate: l.max_abs_coordinate,
        }
    }

    /// The compute deadline of one plan.
    pub fn deadline(&self) -> Duration {
        Duration::from_millis(self.deadline_ms)
    }

    /// How long readiness fails before the listener closes.
    pub fn shutdown_drain(&self) -> Duration {
        Duration::from_millis(self.shutdown_drain_ms)
    }

    /// How long in-flight requests may take once the listener closed.
    pub fn shutdown_grace(&self) -> Duration {
        Duration::from_millis(self.shutdown_grace_ms)
    }

    /// See `--header-timeout-ms`.
    pub fn header_timeout(&self) -> Duration {
        Duration::from_millis(self.header_timeout_ms)
    }

    /// See `--max-wait-ms`.
    pub fn max_wait(&self) -> Duration {
        Duration::from_millis(self.max_wait_ms)
    }

    /// See `--body-timeout-ms`.
    pub fn body_timeout(&self) -> Duration {
        Duration::from_millis(self.body_timeout_ms)
    }

    /// See `--idle-timeout-ms`.
    pub fn idle_timeout(&self) -> Duration {
        Duration::from_millis(self.idle_timeout_ms)
    }

    /// See `--keep-alive-timeout-ms`.
    pub fn keep_alive_timeout(&self) -> Duration {
        Duration::from_millis(self.keep_alive_timeout_ms)
    }

    /// See `--http2-keep-alive-interval-ms`; `None` when off.
    pub fn http2_keep_alive_interval(&self) -> Option<Duration> {
        (self.http2_keep_alive_interval_ms > 0).then(|| Duration::from_millis(self.http2_keep_alive_interval_ms))
    }
}

/// `viapoint serve`'s flags alone, for parsing outside the binary's `Cli`.
#[derive(Parser)]
#[command(name = "viapoint")]
struct Only {
    #[command(flatten)]
    settings: Settings,
}

/// One worker per core: planning is CPU-bound, more threads only queue.
fn default_workers() -> usize {
    std::thread::available_parallelism().map_or(1, std::num::NonZeroUsize::get)
}

/// A count of at least `min`.
fn count(min: u64) -> RangedU64ValueParser<usize> {
    RangedU64ValueParser::new().range(min..)
}

/// Milliseconds, at least `min`.
fn millis(min: u64) -> RangedU64ValueParser<u64> {
    RangedU64ValueParser::new().range(min..)
}

fn positive_f64(s: &str) -> Result<f64, String> {
    match s.parse::<f64>() {
        Ok(v) if v.is_finite() && v > 0.0 => Ok(v),
        _ => Err(format!("expected a positive finite number, got '{s}'")),
    }
}

fn log_filter(s: &str) -> Result<String, String> {
    tracing_subscriber::EnvFilter::try_new(s).map(|_| s.to_string()).map_err(|e| format!("not a log filter: {e}"))
}

fn token(s: &str) -> Result<String, String> {
    // A token travels in an HTTP header: it must be a visible-ASCII
    // string, and a short one would be guessable.
    if s.len() < 16 {
        return Err("the token must be at least 16 characters".into());
    }
    if !s.bytes().all(|b| b.is_ascii_graphic()) {
        return Err("the token must be visible ASCII characters without spaces".into());
    }
    Ok(s.to_string())
}

fn origin(s: &str) -> Result<String, String> {
    let s = s.trim();
    if s == "*" {
        return Ok(s.into());
    }
    let rest = s.strip_prefix("https://").or_else(|| s.strip_prefix("http://"));
    match rest {
        Some(host) if !host.is_empty() && !host.contains('/') && host.bytes().all(|b| b.is_ascii_graphic()) => {
            Ok(s.into())
        }
        _ => Err(format!(
            "an origin is scheme://host[:port] with no path (e.g. https://editor.example.com), or *; got '{s}'"
        )),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_need_no_configuration() {
        let s = Settings::from_args(["viapoint"]).unwrap();
        assert_eq!(s.bind.to_string(), "127.0.0.1:8080");
        assert!(s.workers >= 1);
        assert_eq!(s.limits(), Limits::default());
        assert!(s.api_token.is_none() && s.cors_origins.is_empty() && !s.test_hooks);
    }

    #[test]
    fn flags_are_checked_while_parsing() {
        assert!(Settings::from_args(["viapoint", "--workers", "0"]).is_err());
        assert!(Settings::from_args(["viapoint", "--cors-origin", "editor.example.com"]).is_err());
        assert!(Settings::from_args(["viapoint", "--api-token", "short"]).is_err());
        assert!(Settings::from_args(["viapoint", "--log", "info,[[["]).is_err());
        assert!(Settings::from_args(["viapoint", "--max-abs-coordinate", "NaN"]).is_err());
        let s = Settings::from_args([
            "viapoint",
            "--cors-origin",
            "https://a.example,http://localhost:3000",
            "--max-frames",
            "50",
            "--max-output-frames",
            "2700",
        ])
        .unwrap();
        assert_eq!(s.cors_origins, ["https://a.example", "http://localhost:3000"]);
        assert_eq!((s.limits().max_frames, s.limits().max_output_frames), (50, 2700));
    }
}
