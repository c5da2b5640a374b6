//! The service over real sockets: [`TestServer`] runs it on 127.0.0.1
//! port 0 (the library's `run` with a shutdown the test controls),
//! [`spawn_binary`] runs the binary in a process of its own (shut down by
//! [`sigterm`], its JSON log read as it comes), and [`ServiceClient`] talks
//! to either, or to any running instance by address.

use serde_json::{json, Value};
use std::net::SocketAddr;
use std::ops::{Deref, DerefMut};
use std::time::{Duration, Instant};
use tokio::net::TcpListener;
use tokio::sync::oneshot;
use tokio::task::JoinHandle;
use viapoint::service::{self, Settings};

/// A client of a service listening at `addr`.
#[derive(Debug, Clone)]
pub struct ServiceClient {
    /// Where the service listens.
    pub addr: SocketAddr,
    /// A client without a connection pool limit.
    pub client: reqwest::Client,
}

impl ServiceClient {
    /// A client of the service at `addr`.
    pub fn at(addr: SocketAddr) -> Self {
        let client = reqwest::Client::builder().timeout(Duration::from_secs(120)).build().unwrap();
        Self { addr, client }
    }

    /// The URL of `path`.
    pub fn url(&self, path: &str) -> String {
        format!("http://{}{}", self.addr, path)
    }

    /// A POST of a JSON body, ready to send: add headers to it, or move it
    /// into a task to send it concurrently with others.
    pub fn json_request(&self, path: &str, body: &Value) -> reqwest::RequestBuilder {
        self.client
            .post(self.url(path))
            .header("content-type", "application/json")
            .body(serde_json::to_vec(body).unwrap())
    }

    /// POSTs a JSON body.
    pub async fn post_json(&self, path: &str, body: &Value) -> reqwest::Response {
        self.json_request(path, body).send().await.expect("request sent")
    }

    /// POSTs raw bytes with a content type.
    pub async fn post_raw(&self, path: &str, content_type: &str, body: impl Into<reqwest::Body>) -> reqwest::Response {
        self.client
            .post(self.url(path))
            .header("content-type", content_type)
            .body(body)
            .send()
            .await
            .expect("request sent")
    }

    /// GETs a path.
    pub async fn get(&self, path: &str) -> reqwest::Response {
        self.client.get(self.url(path)).send().await.expect("request sent")
    }

    /// A POST of a JSON body whose plan (or mobility request) the delay
    /// test hook holds `hold` on its worker before computing it; the server
    /// needs `--test-hooks`. The hold counts as computing: a plan's deadline
    /// ends it early, and the plan is then cut short by its deadline.
    pub fn held_request(&self, path: &str, body: &Value, hold: Duration) -> reqwest::RequestBuilder {
        self.json_request(path, body).header(DELAY_HEADER, hold.as_millis().to_string())
    }

    /// Workers computing right now, as `/readyz` reports them.
    pub async fn busy(&self) -> u64 {
        let ready: Value = self.get("/readyz").await.json().await.expect("readiness JSON");
        ready["busy"].as_u64().expect("readiness reports busy workers")
    }

    /// Jobs admitted and waiting for a worker, as `/metrics` reports them.
    pub async fn queued(&self) -> u64 {
        self.gauge("viapoint_pool_queue_depth").await
    }

    /// Requests in the waiting room, not yet admitted, as `/metrics` reports them.
    pub async fn waiting(&self) -> u64 {
        self.gauge("viapoint_pool_waiting").await
    }

    /// A gauge of `/metrics` without labels.
    async fn gauge(&self, name: &str) -> u64 {
        let metrics = self.get("/metrics").await.text().await.expect("metrics text");
        metrics
            .lines()
            .find_map(|l| l.strip_prefix(name).and_then(|rest| rest.strip_prefix(' ')))
            .and_then(|v| v.trim().parse().ok())
            .unwrap_or_else(|| panic!("no {name} in the metrics:\n{metrics}"))
    }
}

/// The delay test hook's header (`--test-hooks`, src/service/hooks.rs):
/// `MS` holds a plan, `I:MS,J:MS` items of a batch.
pub const DELAY_HEADER: &str = "x-viapoint-test-delay";

/// How long a test holds a worker while it checks what a busy pool or a
/// shutdown does with other requests: those checks are a few requests,
/// done in far less even on a loaded machine, so they all happen while it
/// is held. A test can tell they did: the held plan cannot be done before
/// `HOLD` has passed since it was sent.
pub const HOLD: Duration = Duration::from_secs(5);

/// A service running on 127.0.0.1 on a free port; its [`ServiceClient`]
/// methods and fields (`addr`, `client`) are reached through it.
pub struct TestServer {
    api: ServiceClient,
    stop: Option<oneshot::Sender<()>>,
    handle: Option<JoinHandle<()>>,
}

impl Deref for TestServer {
    type Target = ServiceClient;

    fn deref(&self) -> &ServiceClient {
        &self.api
    }
}

impl TestServer {
    /// Starts the service with these `viapoint serve` flags
    /// (`--shutdown-drain-ms 0` unless they set it).
    pub async fn start(flags: &[&str]) -> Self {
        let mut args = vec!["viapoint", "--log", "warn"];
        // No readiness drain unless a test asks for one: shutdowns are immediate.
        if !flags.contains(&"--shutdown-drain-ms") {
            args.extend_from_slice(&["--shutdown-drain-ms", "0"]);
        }
        args.extend_from_slice(flags);
        let settings = Settings::from_args(args).expect("test flags parse");
        let listener = TcpListener::bind("127.0.0.1:0").await.expect("bind port 0");
        let addr = listener.local_addr().unwrap();
        let (tx, rx) = oneshot::channel::<()>();
        let handle = tokio::spawn(service::run(listener, settings, async move {
            let _ = rx.await;
        }));
        Self { api: ServiceClient::at(addr), stop: Some(tx), handle: Some(handle) }
    }

    /// Signals shutdown and returns a handle that resolves when `run` returns.
    pub fn begin_shutdown(&mut self) -> JoinHandle<()> {
        if let Some(tx) = self.stop.take() {
            let _ = tx.send(());
        }
        self.handle.take().expect("shut down once")
    }

    /// Shuts down and waits for `run` to return.
    pub async fn shutdown(mut self) {
        self.begin_shutdown().await.expect("the server task does not panic");
    }
}

/// The binary started with these environment settings (and no arguments)
/// on a free port, the address its `listening` log line names, and its
/// log lines still to come.
pub fn spawn_binary(env: &[(&str, &str)]) -> (Process, SocketAddr, Logs) {
    let mut command = std::process::Command::new(env!("CARGO_BIN_EXE_viapoint"));
    command.env("VIAPOINT_BIND", "127.0.0.1:0").env("VIAPOINT_LOG_FORMAT", "json");
    for (k, v) in env {
        command.env(k, v);
    }
    let mut child = command
        .stderr(std::process::Stdio::piped())
        .stdout(std::process::Stdio::null())
        .spawn()
        .expect("the binary starts");
    let stderr = child.stderr.take().unwrap();
    let (tx, rx) = std::sync::mpsc::channel::<Value>();
    // Drain stderr for the child's whole life so it never blocks on a full pipe.
    std::thread::spawn(move || {
        use std::io::BufRead;
        for line in std::io::BufReader::new(stderr).lines().map_while(Result::ok) {
            if let Ok(v) = serde_json::from_str::<Value>(&line) {
                let _ = tx.send(v);
            }
        }
    });
    let logs = Logs(rx);
    let listening = logs.until("listening");
    let addr = listening["fields"]["addr"].as_str().unwrap().parse().expect("a socket address");
    (Process(child), addr, logs)
}

/// A process from [`spawn_binary`], killed when dropped: a test that fails
/// before it shuts the service down leaves no service running.
pub struct Process(std::process::Child);

impl Deref for Process {
    type Target = std::process::Child;

    fn deref(&self) -> &std::process::Child {
        &self.0
    }
}

impl DerefMut for Process {
    fn deref_mut(&mut self) -> &mut std::process::Child {
        &mut self.0
    }
}

impl Drop for Process {
    fn drop(&mut self) {
        // Already exited (the test waited for it): nothing to kill.
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// The JSON log lines of a process from [`spawn_binary`], in the order
/// written.
pub struct Logs(std::sync::mpsc::Receiver<Value>);

impl Logs {
    /// Waits for the next line whose message is `message`, passing over
    /// the others, and returns it; panics after 30 s.
    pub fn until(&self, message: &str) -> Value {
        let started = Instant::now();
        loop {
            let left = Duration::from_secs(30).saturating_sub(started.elapsed());
            let line = self.0.recv_timeout(left).unwrap_or_else(|_| panic!("no {message:?} log line within 30 s"));
            if line["fields"]["message"] == message {
                return line;
            }
        }
    }
}

/// Sends SIGTERM to `child`; returns once `kill` has queued it.
pub fn sigterm(child: &std::process::Child) {
    let killed = std::process::Command::new("kill").args(["-TERM", &child.id().to_string()]).status().unwrap();
    assert!(killed.success());
}

/// Waits until the service reports a busy worker (with one worker: until
/// the plan sent before is computing); panics after 30 s.
pub async fn until_busy(s: &ServiceClient) {
    let started = Instant::now();
    while s.busy().await == 0 {
        assert!(started.elapsed() < Duration::from_secs(30), "the worker never got busy");
        tokio::time::sleep(Duration::from_millis(5)).await;
    }
}

/// Waits until `n` admitted jobs wait for a worker (those sent after the
/// busy ones are queued); panics after 30 s.
pub async fn until_queued(s: &ServiceClient, n: u64) {
    let started = Instant::now();
    while s.queued().await != n {
        assert!(started.elapsed() < Duration::from_secs(30), "{n} jobs never queued");
        tokio::time::sleep(Duration::from_millis(5)).await;
    }
}

/// Waits until `n` requests wait in the waiting room; panics after 30 s.
pub async fn until_waiting(s: &ServiceClient, n: u64) {
    let started = Instant::now();
    while s.waiting().await != n {
        assert!(started.elapsed() < Duration::from_secs(30), "{n} requests never waited");
        tokio::time::sleep(Duration::from_millis(5)).await;
    }
}

/// Waits until the listener at `addr` refuses connections; panics after 30 s.
pub async fn until_refused(addr: SocketAddr) {
    let started = Instant::now();
    while tokio::net::TcpStream::connect(addr).await.is_ok() {
        assert!(started.elapsed() < Duration::from_secs(30), "the listener still accepts after 30 s");
        tokio::time::sleep(Duration::from_millis(10)).await;
    }
}

/// Asserts a response is a problem of `status` and returns its JSON.
pub async fn expect_problem(res: reqwest::Response, status: u16) -> Value {
    assert_eq!(res.status().as_u16(), status, "status of {}", res.url());
    let ct = res.headers().get("content-type").map(|v| v.to_str().unwrap().to_string());
    assert_eq!(ct.as_deref(), Some("application/problem+json"));
    let p: Value = res.json().await.expect("problem JSON");
    assert_eq!(p["status"], json!(status), "{p}");
    assert!(p["type"].as_str().unwrap().starts_with("https://viapoint.dev/problems/"), "{p}");
    assert!(!p["title"].as_str().unwrap().is_empty() && !p["detail"].as_str().unwrap().is_empty(), "{p}");
    p
}

/// Writes raw bytes on a fresh connection and reads until the server
/// closes it (send `connection: close`), as text.
pub async fn raw_exchange(addr: SocketAddr, request: &[u8]) -> String {
    use tokio::io::{AsyncReadExt, AsyncWriteExt};
    let mut stream = tokio::net::TcpStream::connect(addr).await.expect("connect");
    stream.write_all(request).await.expect("write");
    let mut out = Vec::new();
    // A reset after the answer (the server closing with unread input) still leaves the answer read.
    let _ = tokio::time::timeout(Duration::from_secs(30), stream.read_to_end(&mut out)).await;
    String::from_utf8_lossy(&out).into_owned()
}

/// Reads one HTTP/1.1 answer from `stream`, leaving the connection open
/// for the next request: its head (status line and headers, lower-cased)
/// and its body (by `content-length`, or chunked). Panics if the peer
/// closes first or nothing completes within 60 s.
pub async fn read_answer(stream: &mut tokio::net::TcpStream) -> (String, Vec<u8>) {
    let read = async {
        let mut buf = Vec::new();
        let head_end = loop {
            if let Some(i) = buf.windows(4).position(|w| w == b"\r\n\r\n") {
                break i + 4;
            }
            read_more(stream, &mut buf).await;
        };
        let head = String::from_utf8_lossy(&buf[..head_end]).to_lowercase();
        let mut rest = buf.split_off(head_end);
        let length = head.lines().find_map(|l| l.strip_prefix("content-length:")).map(|v| v.trim().parse().unwrap());
        if let Some(length) = length {
            while rest.len() < length {
                read_more(stream, &mut rest).await;
            }
            rest.truncate(length);
            return (head, rest);
        }
        assert!(head.contains("transfer-encoding: chunked"), "neither a length nor chunks: {head}");
        let mut body = Vec::new();
        loop {
            // A chunk: its size in hex, CRLF, its bytes, CRLF; the last one is empty.
            let line_end = loop {
                if let Some(i) = rest.windows(2).position(|w| w == b"\r\n") {
                    break i;
                }
                read_more(stream, &mut rest).await;
            };
            let size_line = String::from_utf8_lossy(&rest[..line_end]).into_owned();
            let size = usize::from_str_radix(size_line.split(';').next().unwrap().trim(), 16).expect("a chunk size");
            let end = line_end + 2 + size + 2;
            while rest.len() < end {
                read_more(stream, &mut rest).await;
            }
            body.extend_from_slice(&rest[line_end + 2..line_end + 2 + size]);
            rest.drain(..end);
            if size == 0 {
                return (head, body);
            }
        }
    };
    tokio::time::timeout(Duration::from_secs(60), read).await.expect("an answer within 60 s")
}

/// Appends what the next read gives; panics if the peer closed.
async fn read_more(stream: &mut tokio::net::TcpStream, buf: &mut Vec<u8>) {
    use tokio::io::AsyncReadExt;
    let mut chunk = [0u8; 16 * 1024];
    let n = stream.read(&mut chunk).await.expect("read");
    assert!(n > 0, "the connection closed before the answer was complete");
    buf.extend_from_slice(&chunk[..n]);
}
