//! The dashboard's HTTP side: the page (HTML, JS and CSS built into the binary) and one JSON
//! endpoint the page polls at display rate. Read-only: nothing a browser sends changes state.
//!
//! [`route`] answers a request without any socket (tested directly); [`HttpServer`] puts it
//! on a listening address with hyper on a small runtime of its own: each connection is a
//! task, at most [`MAX_CONNECTIONS`] at once, and one that sends no request head within
//! [`HEADER_TIMEOUT`] is closed, so a flood of clients or of idle connections costs bounded
//! memory and no threads (docs/performance.md, "Limits that hold").

use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use crate::state::Dashboard;

const INDEX_HTML: &str = include_str!("../assets/index.html");
const DASHBOARD_JS: &str = include_str!("../assets/dashboard.js");
const DASHBOARD_CSS: &str = include_str!("../assets/dashboard.css");

/// Longest request target accepted (the page's own are short).
const MAX_URL: usize = 2048;

/// What the HTTP side reads: the state and the clock it is kept by.
pub struct Shared {
    pub dashboard: Mutex<Dashboard>,
    pub started: Instant,
    /// Streams listed in one snapshot.
    pub max_rows: usize,
}

impl Shared {
    pub fn now_ms(&self) -> u64 {
        self.started.elapsed().as_millis() as u64
    }
}

#[derive(Debug, PartialEq)]
pub struct Reply {
    pub status: u16,
    pub content_type: &'static str,
    pub body: Vec<u8>,
}

impl Reply {
    fn text(status: u16, body: impl Into<String>) -> Reply {
        Reply { status, content_type: "text/plain; charset=utf-8", body: body.into().into_bytes() }
    }
}

/// The answer to `method url`.
pub fn route(method: &str, url: &str, shared: &Shared) -> Reply {
    if url.len() > MAX_URL {
        return Reply::text(414, "request target too long");
    }
    if method != "GET" && method != "HEAD" {
        return Reply::text(405, format!("{method}: the dashboard only answers GET"));
    }
    let (path, query) = url.split_once('?').unwrap_or((url, ""));
    match path {
        "/" | "/index.html" => Reply { status: 200, content_type: "text/html; charset=utf-8", body: INDEX_HTML.into() },
        "/dashboard.js" => Reply { status: 200, content_type: "text/javascript; charset=utf-8", body: DASHBOARD_JS.into() },
        "/dashboard.css" => Reply { status: 200, content_type: "text/css; charset=utf-8", body: DASHBOARD_CSS.into() },
        "/healthz" => Reply::text(200, "ok"),
        "/api/state" => {
            let selected = match parse_stream(query) {
                Ok(s) => s,
                Err(e) => return Reply::text(400, e),
            };
            let now = shared.now_ms();
            // A poisoned lock means a thread panicked while holding it; the data is still
            // the last consistent state we wrote, so keep serving it.
            let dashboard = shared.dashboard.lock().unwrap_or_else(|p| p.into_inner());
            let snapshot = dashboard.snapshot(selected, shared.max_rows, now);
            drop(dashboard);
            match serde_json::to_vec(&snapshot) {
                Ok(body) => Reply { status: 200, content_type: "application/json", body },
                Err(e) => Reply::text(500, format!("encoding the snapshot: {e}")),
            }
        }
        "/api/postures" => {
            let model = match parse_model(query) {
                Ok(m) => m,
                Err(e) => return Reply::text(400, e),
            };
            let json = shared.dashboard.lock().unwrap_or_else(|p| p.into_inner()).postures_json(model);
            match json {
                Some(json) => Reply { status: 200, content_type: "application/json", body: json.as_bytes().to_vec() },
                None => Reply::text(404, format!("no postures of model {model} (yet): the dashboard asks its recognizer when a trace of it comes")),
            }
        }
        _ => Reply::text(404, format!("{path}: not here (the dashboard is at /)")),
    }
}

/// `model=N` (decimal) from a query string; other parameters are ignored.
fn parse_model(query: &str) -> Result<u64, String> {
    let value = query
        .split('&')
        .filter_map(|pair| pair.split_once('='))
        .find(|(name, _)| *name == "model")
        .map(|(_, value)| value)
        .ok_or("give model=ID (decimal, as a trace's model_key)")?;
    value.parse().map_err(|_| format!("model={value:.40}: not a model id (decimal)"))
}

/// `stream=N` from a query string; other parameters are ignored.
fn parse_stream(query: &str) -> Result<Option<u64>, String> {
    for pair in query.split('&').filter(|p| !p.is_empty()) {
        let (name, value) = pair.split_once('=').unwrap_or((pair, ""));
        if name == "stream" {
            if value.is_empty() {
                return Ok(None);
            }
            return value.parse().map(Some).map_err(|_| format!("stream={value}: give a stream id (an unsigned integer)"));
        }
    }
    Ok(None)
}

#[derive(Debug, thiserror::Error)]
#[error("serving the dashboard on {address}: {reason}")]
pub struct BindError {
    pub address: String,
    pub reason: String,
}

/// Connections served at once; further ones wait in the kernel's backlog until one closes,
/// so a flood of connections costs a bounded number of tasks and buffers (16 KiB each at
/// most), never threads. Half the usual 1,024 open files a process may have.
pub const MAX_CONNECTIONS: usize = 512;
/// A client that has not sent a whole request head this long after connecting (or after its
/// last answer) is dropped: a connection held open by sending nothing frees its slot.
pub const HEADER_TIMEOUT: Duration = Duration::from_secs(5);
/// A connection is closed after this long however busy; a browser simply reconnects.
const CONNECTION_LIFETIME: Duration = Duration::from_secs(300);
/// Bytes buffered per connection for a request head (the page's requests are short).
const MAX_REQUEST_HEAD: usize = 16 * 1024;

/// The listening side, on its own small async runtime; stops when dropped.
pub struct HttpServer {
    stop: Option<tokio::sync::oneshot::Sender<()>>,
    thread: Option<JoinHandle<()>>,
    pub local_addr: String,
}

impl HttpServer {
    /// Binds `address` and serves on `threads` runtime threads (at least one).
    pub fn start(address: &str, shared: Arc<Shared>, threads: usize) -> Result<HttpServer, BindError> {
        let fail = |reason: String| BindError { address: address.into(), reason };
        let listener = std::net::TcpListener::bind(address).map_err(|e| fail(e.to_string()))?;
        listener.set_nonblocking(true).map_err(|e| fail(e.to_string()))?;
        let local_addr = listener.local_addr().map_err(|e| fail(e.to_string()))?.to_string();
        let runtime = tokio::runtime::Builder::new_multi_thread()
            .worker_threads(threads.max(1))
            .thread_name("http")
            .enable_all()
            .build()
            .map_err(|e| fail(format!("starting the HTTP runtime: {e}")))?;
        let (stop, stopped) = tokio::sync::oneshot::channel();
        let thread = std::thread::Builder::new()
            .name("http-accept".into())
            .spawn(move || runtime.block_on(accept(listener, shared, stopped)))
            .map_err(|e| fail(format!("spawning the HTTP thread: {e}")))?;
        Ok(HttpServer { stop: Some(stop), thread: Some(thread), local_addr })
    }
}

impl Drop for HttpServer {
    fn drop(&mut self) {
        if let Some(stop) = self.stop.take() {
            let _ = stop.send(());
        }
        if let Some(thread) = self.thread.take() {
            let _ = thread.join();
        }
    }
}

/// Accepts connections while fewer than [`MAX_CONNECTIONS`] are open, each served on a task,
/// until told to stop (the runtime's end then drops the open ones).
async fn accept(listener: std::net::TcpListener, shared: Arc<Shared>, mut stop: tokio::sync::oneshot::Receiver<()>) {
    let listener = match tokio::net::TcpListener::from_std(listener) {
        Ok(l) => l,
        Err(e) => return tracing::warn!("HTTP: {e}"),
    };
    let slots = Arc::new(tokio::sync::Semaphore::new(MAX_CONNECTIONS));
    loop {
        let slot = tokio::select! {
            slot = slots.clone().acquire_owned() => slot,
            _ = &mut stop => return,
        };
        let Ok(slot) = slot else { return };
        let accepted = tokio::select! {
            accepted = listener.accept() => accepted,
            _ = &mut stop => return,
        };
        match accepted {
            Ok((stream, _)) => {
                let shared = shared.clone();
                tokio::spawn(async move {
                    serve_connection(stream, shared).await;
                    drop(slot);
                });
            }
            Err(e) => {
                // Out of file descriptors, say: try again shortly rather than spin.
                tracing::warn!("HTTP: accepting a connection: {e}");
                tokio::time::sleep(Duration::from_millis(50)).await;
            }
        }
    }
}

/// One connection's requests, in order, each answered by [`route`].
async fn serve_connection(stream: tokio::net::TcpStream, shared: Arc<Shared>) {
    let service = hyper::service::service_fn(move |request: hyper::Request<hyper::body::Incoming>| {
        let reply = answer(&request, &shared);
        async move { Ok::<_, std::convert::Infallible>(reply) }
    });
    let connection = hyper::server::conn::http1::Builder::new()
        .timer(hyper_util::rt::TokioTimer::new())
        .header_read_timeout(HEADER_TIMEOUT)
        .max_buf_size(MAX_REQUEST_HEAD)
        .serve_connection(hyper_util::rt::TokioIo::new(stream), service);
    // Past its lifetime the connection is simply dropped.
    if let Ok(Err(e)) = tokio::time::timeout(CONNECTION_LIFETIME, connection).await {
        tracing::debug!("HTTP: {e}");
    }
}

/// The HTTP response to a request: [`route`]'s reply with the headers every answer carries.
fn answer(request: &hyper::Request<hyper::body::Incoming>, shared: &Shared) -> hyper::Response<http_body_util::Full<bytes::Bytes>> {
    let url = request.uri().path_and_query().map_or("/", |p| p.as_str());
    let reply = route(request.method().as_str(), url, shared);
    if reply.status >= 400 {
        tracing::debug!(status = reply.status, url, "HTTP request refused");
    }
    let body = if request.method() == hyper::Method::HEAD { Vec::new() } else { reply.body };
    let response = hyper::Response::builder()
        .status(reply.status)
        .header("Content-Type", reply.content_type)
        // Live data: never from a cache.
        .header("Cache-Control", "no-store")
        .header("X-Content-Type-Options", "nosniff")
        // The page loads nothing from elsewhere, and nothing may frame it.
        .header("Content-Security-Policy", "default-src 'self'; frame-ancestors 'none'")
        .body(http_body_util::Full::new(bytes::Bytes::from(body)));
    // Every status and header here is ours and valid; should one not be, say so plainly.
    response.unwrap_or_else(|e| {
        let mut failed = hyper::Response::new(http_body_util::Full::new(bytes::Bytes::from(format!("building the reply: {e}"))));
        *failed.status_mut() = hyper::StatusCode::INTERNAL_SERVER_ERROR;
        failed
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::state::DashboardConfig;
    use std::io::{Read, Write};

    fn shared() -> Arc<Shared> {
        Arc::new(Shared { dashboard: Mutex::new(Dashboard::new(DashboardConfig::default())), started: Instant::now(), max_rows: 100 })
    }

    #[test]
    fn routes() {
        let s = shared();
        assert_eq!(route("GET", "/", &s).status, 200);
        assert!(String::from_utf8(route("GET", "/", &s).body).unwrap().contains("dashboard.js"));
        assert_eq!(route("GET", "/dashboard.js", &s).content_type, "text/javascript; charset=utf-8");
        let state = route("GET", "/api/state?stream=3", &s);
        assert_eq!(state.status, 200);
        let v: serde_json::Value = serde_json::from_slice(&state.body).unwrap();
        assert_eq!(v["stream_count"], 0);
        assert_eq!(route("GET", "/api/state?stream=", &s).status, 200);
        assert_eq!(route("GET", "/api/state?stream=-1", &s).status, 400);
        assert_eq!(route("GET", "/api/state?stream=99999999999999999999999", &s).status, 400);
        assert_eq!(route("POST", "/api/state", &s).status, 405);
        assert_eq!(route("GET", "/api/postures?model=7", &s).status, 404, "not held");
        assert_eq!(route("GET", "/api/postures?model=x", &s).status, 400);
        assert_eq!(route("GET", "/api/postures", &s).status, 400);
        assert_eq!(route("GET", "/../etc/passwd", &s).status, 404);
        assert_eq!(route("GET", &format!("/{}", "a".repeat(5000)), &s).status, 414);
    }

    fn http_get(addr: &str, raw: &[u8]) -> String {
        let mut stream = std::net::TcpStream::connect(addr).unwrap();
        stream.set_read_timeout(Some(Duration::from_secs(10))).unwrap();
        stream.write_all(raw).unwrap();
        let mut out = Vec::new();
        let _ = stream.read_to_end(&mut out);
        String::from_utf8_lossy(&out).into_owned()
    }

    #[test]
    fn serves_over_a_socket_and_survives_garbage() {
        let server = HttpServer::start("127.0.0.1:0", shared(), 2).unwrap();
        let addr = server.local_addr.clone();
        let reply = http_get(&addr, b"GET /api/state HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n");
        assert!(reply.starts_with("HTTP/1.1 200"), "{reply}");
        assert!(reply.to_ascii_lowercase().contains("cache-control: no-store"), "{reply}");
        // Junk, a half request, then a good one: the server still answers.
        let _ = http_get(&addr, b"\x00\xff\xfe garbage\r\n\r\n");
        {
            let mut half = std::net::TcpStream::connect(&addr).unwrap();
            half.write_all(b"GET /api/sta").unwrap();
        }
        let reply = http_get(&addr, b"GET /healthz HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n");
        assert!(reply.starts_with("HTTP/1.1 200") && reply.ends_with("ok"), "{reply}");
        drop(server);
    }

    #[test]
    fn a_taken_address_is_a_clear_error() {
        let first = HttpServer::start("127.0.0.1:0", shared(), 1).unwrap();
        let err = HttpServer::start(&first.local_addr, shared(), 1).err().expect("the address is taken");
        assert!(err.to_string().contains(&first.local_addr), "{err}");
    }
}
