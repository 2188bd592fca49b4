//! The dashboard's HTTP side: the page (HTML, JS and CSS built into the binary) and one JSON
//! endpoint the page polls at display rate. Read-only: nothing a browser sends changes state.
//!
//! [`route`] answers a request without any socket (tested directly); [`HttpServer`] puts it
//! on a listening address with a few worker threads.

use std::sync::atomic::{AtomicBool, Ordering};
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
        _ => Reply::text(404, format!("{path}: not here (the dashboard is at /)")),
    }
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

/// The listening side; stops its threads when dropped.
pub struct HttpServer {
    server: Arc<tiny_http::Server>,
    stop: Arc<AtomicBool>,
    workers: Vec<JoinHandle<()>>,
    pub local_addr: String,
}

impl HttpServer {
    pub fn start(address: &str, shared: Arc<Shared>, threads: usize) -> Result<HttpServer, BindError> {
        let server = tiny_http::Server::http(address).map_err(|e| BindError { address: address.into(), reason: e.to_string() })?;
        let local_addr = server.server_addr().to_string();
        let server = Arc::new(server);
        let stop = Arc::new(AtomicBool::new(false));
        let workers = (0..threads.max(1))
            .map(|i| {
                let (server, shared, stop) = (server.clone(), shared.clone(), stop.clone());
                std::thread::Builder::new()
                    .name(format!("http-{i}"))
                    .spawn(move || serve(&server, &shared, &stop))
                    .expect("spawning an HTTP worker thread")
            })
            .collect();
        Ok(HttpServer { server, stop, workers, local_addr })
    }
}

impl Drop for HttpServer {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        for _ in &self.workers {
            self.server.unblock();
        }
        for w in self.workers.drain(..) {
            let _ = w.join();
        }
    }
}

fn serve(server: &tiny_http::Server, shared: &Shared, stop: &AtomicBool) {
    while !stop.load(Ordering::Relaxed) {
        let request = match server.recv_timeout(Duration::from_millis(500)) {
            Ok(Some(r)) => r,
            Ok(None) => continue,
            Err(e) => {
                tracing::warn!("HTTP: {e}");
                continue;
            }
        };
        let reply = route(request.method().as_str(), request.url(), shared);
        if reply.status >= 400 {
            tracing::debug!(status = reply.status, url = request.url(), "HTTP request refused");
        }
        let head = request.method() == &tiny_http::Method::Head;
        let mut response = tiny_http::Response::from_data(if head { Vec::new() } else { reply.body })
            .with_status_code(reply.status);
        for (name, value) in [
            ("Content-Type", reply.content_type),
            // Live data: never from a cache.
            ("Cache-Control", "no-store"),
            ("X-Content-Type-Options", "nosniff"),
            // The page loads nothing from elsewhere, and nothing may frame it.
            ("Content-Security-Policy", "default-src 'self'; frame-ancestors 'none'"),
        ] {
            if let Ok(h) = tiny_http::Header::from_bytes(name.as_bytes(), value.as_bytes()) {
                response.add_header(h);
            }
        }
        if let Err(e) = request.respond(response) {
            tracing::debug!("HTTP: writing a reply: {e}");
        }
    }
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
        assert!(reply.contains("Cache-Control: no-store"));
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
