//! Does the dashboard keep up with the load test? `asom loadtest` drives N synthetic streams
//! through the real recognizer; beside it run `asom dashboard` and a headless Chromium on its
//! page. Measured: how often the page got a fresh snapshot, how long each redraw took, the
//! snapshot size, the dashboard process's CPU and memory, and the load test's own latency
//! and loss with the dashboard attached.
//!
//! `cargo bench --bench dashboard` (needs Debian's chromium and chromium-driver, and the
//! demo's model: run `asom demo` first). ASOM_BENCH_STREAMS / ASOM_BENCH_SECONDS change the load;
//! ASOM_BENCH_BROWSER=0 polls the page's endpoint from here instead of running a browser
//! (the dashboard's own cost, without a browser competing for the same cores).

#[path = "../tests/support/webdriver.rs"]
mod webdriver;

use std::io::BufRead;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

fn env_or(name: &str, default: f64) -> f64 {
    std::env::var(name).ok().and_then(|v| v.parse().ok()).unwrap_or(default)
}

/// CPU seconds (user + system) and resident MiB of a process, from /proc.
fn usage(pid: u32) -> Option<(f64, f64)> {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    let fields: Vec<&str> = stat.rsplit_once(')')?.1.split_whitespace().collect();
    let ticks: f64 = fields.get(11)?.parse::<f64>().ok()? + fields.get(12)?.parse::<f64>().ok()?;
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    let rss_kib: f64 = status.lines().find(|l| l.starts_with("VmRSS:"))?.split_whitespace().nth(1)?.parse().ok()?;
    // SAFETY: sysconf has no memory effects.
    let hz = unsafe { libc::sysconf(libc::_SC_CLK_TCK) } as f64;
    Some((ticks / hz, rss_kib / 1024.0))
}

fn main() {
    let Some((chromium, chromedriver)) = webdriver::browser() else {
        eprintln!("skipped: needs /usr/bin/chromium and /usr/bin/chromedriver");
        return;
    };
    let model = std::env::var("ASOM_BENCH_MODEL").unwrap_or_else(|_| "out/demo/asom-synthetic.asom".into());
    if !std::path::Path::new(&model).exists() {
        eprintln!("skipped: no model at {model} (run `asom demo`, or set ASOM_BENCH_MODEL)");
        return;
    }
    let streams = env_or("ASOM_BENCH_STREAMS", 100.0) as usize;
    let seconds = env_or("ASOM_BENCH_SECONDS", 30.0);
    let port = std::net::TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port();
    let out = std::path::Path::new(env!("CARGO_TARGET_TMPDIR")).join("dashboard-bench");
    std::fs::create_dir_all(&out).unwrap();
    let exe = env!("CARGO_BIN_EXE_asom");

    let loadtest = Command::new(exe)
        .args(["loadtest", "--model", &model, "--json", "--streams", &streams.to_string(), "--seconds", &seconds.to_string()])
        .args(["--port", &port.to_string(), "--out-dir", out.to_str().unwrap()])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("asom loadtest starts");
    let mut dashboard = Command::new(exe)
        .args(["dashboard", "--connect", &format!("tcp/127.0.0.1:{port}"), "--http", "127.0.0.1:0"])
        .stdout(Stdio::piped())
        .stderr(std::fs::File::create(out.join("dashboard.log")).unwrap())
        .spawn()
        .expect("asom dashboard starts");
    let mut line = String::new();
    std::io::BufReader::new(dashboard.stdout.take().unwrap()).read_line(&mut line).unwrap();
    let url = line.trim().trim_start_matches("dashboard: ").to_string();
    if std::env::var("ASOM_BENCH_BROWSER").is_ok_and(|v| v == "0") {
        return without_browser(&url, seconds, loadtest, dashboard, &out, streams);
    }
    let browser = webdriver::Browser::start(&chromium, &chromedriver, &out.join("profile"));
    browser.open(&url);

    // Wait for the load to reach the page, then measure over the middle of the run.
    let until = Instant::now() + Duration::from_secs(60);
    while browser.eval("return document.querySelectorAll('#streams tbody tr').length;").as_u64().unwrap_or(0) < streams as u64 / 2 {
        assert!(Instant::now() < until, "the page never listed the load test's streams");
        std::thread::sleep(Duration::from_millis(200));
    }
    let window = (seconds * 0.6).max(5.0);
    let probe = "const v = window.asomDashboard; return { updates: v.updates, renders: v.renders, errors: v.errors.length, \
                 rows: document.querySelectorAll('#streams tbody tr').length };";
    let before = browser.eval(probe);
    let cpu_before = usage(dashboard.id()).unwrap_or_default();
    let started = Instant::now();
    std::thread::sleep(Duration::from_secs_f64(window));
    let elapsed = started.elapsed().as_secs_f64();
    let after = browser.eval(probe);
    let cpu_after = usage(dashboard.id()).unwrap_or_default();
    let render = browser.eval(
        "const r = window.asomDashboard.renderMs.slice().sort((a, b) => a - b); \
         const q = (p) => r[Math.min(r.length - 1, Math.floor(p * r.length))]; \
         return { n: r.length, p50: q(0.5), p99: q(0.99), max: r[r.length - 1] };",
    );
    let snapshot_bytes = browser.eval("return fetch('/api/state').then(r => r.text()).then(t => t.length);");
    let shot = browser.screenshot();
    std::fs::write(out.join("dashboard-under-load.png"), &shot).unwrap();
    drop(browser);

    let loadtest_report = finish(loadtest, dashboard, &out);
    let updates = after["updates"].as_f64().unwrap_or(0.0) - before["updates"].as_f64().unwrap_or(0.0);
    let renders = after["renders"].as_f64().unwrap_or(0.0) - before["renders"].as_f64().unwrap_or(0.0);
    let result = serde_json::json!({
        "streams": streams,
        "fps": 30,
        "window_s": elapsed,
        "page_updates_per_s": updates / elapsed,
        "page_redraws_per_s": renders / elapsed,
        "page_rows": after["rows"],
        "page_errors": after["errors"],
        "redraw_ms": render,
        "snapshot_bytes": snapshot_bytes,
        "dashboard_cpu_percent": 100.0 * (cpu_after.0 - cpu_before.0) / elapsed,
        "dashboard_rss_mib": cpu_after.1,
        "loadtest": loadtest_report,
    });
    write_report(&out, &result);
    println!("screenshot: {}", out.join("dashboard-under-load.png").display());
}

/// The same load with the page's poll (4 per second) made from here: what the dashboard costs.
fn without_browser(url: &str, seconds: f64, loadtest: std::process::Child, dashboard: std::process::Child, out: &std::path::Path, streams: usize) {
    use std::io::{Read, Write};
    let address = url.trim_start_matches("http://").trim_end_matches('/').to_string();
    let get = || -> Option<usize> {
        let mut s = std::net::TcpStream::connect(&address).ok()?;
        s.write_all(b"GET /api/state HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n").ok()?;
        let mut body = Vec::new();
        s.read_to_end(&mut body).ok()?;
        Some(body.len())
    };
    std::thread::sleep(Duration::from_secs_f64((seconds * 0.2).max(2.0)));
    let window = (seconds * 0.6).max(5.0);
    let cpu_before = usage(dashboard.id()).unwrap_or_default();
    let started = Instant::now();
    let (mut polls, mut bytes) = (0u64, 0usize);
    while started.elapsed().as_secs_f64() < window {
        if let Some(n) = get() {
            polls += 1;
            bytes = n;
        }
        std::thread::sleep(Duration::from_millis(250));
    }
    let elapsed = started.elapsed().as_secs_f64();
    let cpu_after = usage(dashboard.id()).unwrap_or_default();
    let loadtest_report = finish(loadtest, dashboard, out);
    let result = serde_json::json!({
        "streams": streams,
        "browser": false,
        "polls_per_s": polls as f64 / elapsed,
        "reply_bytes": bytes,
        "dashboard_cpu_percent": 100.0 * (cpu_after.0 - cpu_before.0) / elapsed,
        "dashboard_rss_mib": cpu_after.1,
        "loadtest": loadtest_report,
    });
    write_report(out, &result);
}

/// Waits for the load test, stops the dashboard, and reads the load test's report.
fn finish(mut loadtest: std::process::Child, mut dashboard: std::process::Child, out: &std::path::Path) -> serde_json::Value {
    let finished = loadtest.wait().expect("the load test finishes");
    let _ = dashboard.kill();
    let _ = dashboard.wait();
    assert!(finished.success(), "the load test failed; see {}", out.display());
    serde_json::from_str(&std::fs::read_to_string(out.join("loadtest.json")).unwrap_or_default()).unwrap_or(serde_json::Value::Null)
}

fn write_report(out: &std::path::Path, result: &serde_json::Value) {
    let text = serde_json::to_string_pretty(result).unwrap();
    std::fs::write(out.join("dashboard-bench.json"), &text).unwrap();
    println!("{text}");
}
