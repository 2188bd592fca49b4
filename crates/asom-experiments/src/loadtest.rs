//! N synthetic streams at a given rate through the real processes (ingest -> iceoryx2 ->
//! recognizer -> Zenoh -> this process's subscriber), measured at every hop.
//!
//! [`run`] goes in named phases: [`start_recognizer`] (and subscribe to its predictions),
//! [`drive`] (the ingest's load, sampling the recognizer's memory), [`collect`] (the
//! recognizer's counters once its queues drained, every process's CPU and memory), and the
//! report ([`Report`], `loadtest.json`, and with the `plots` feature `latency.png` and
//! `memory.png`). Latency is timed on the predictions a frame triggered (partial and END
//! finals); finals that idle expiry or a stop event triggered are counted, not timed.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::mpsc::Receiver;
use std::time::{Duration, Instant};

use asom_link::{Role, ZenohArgs};
use asom_proto::{decode, now_ns, Counters, Keys, Prediction, PredictionKind, RecognizerStatus, WireFormat};
use serde::Serialize;
use tracing::info;
use zenoh::Wait;

use crate::error::{ExperimentError, Result};
use crate::measure::{latency_over_time, percentiles, process_use, resident_mib, Percentiles, ProcessUse};
use crate::processes::Children;

/// What to run.
#[derive(Clone, Debug)]
pub struct Plan {
    /// The `asom` binary that runs the recognizer and the ingest.
    pub exe: PathBuf,
    /// The model the recognizer serves.
    pub model: PathBuf,
    pub streams: usize,
    /// Frames per second per stream.
    pub fps: f64,
    pub seconds: f64,
    /// A prediction every k frames of a stream.
    pub predict_every: u32,
    /// Recognizer engine threads (0: one per core).
    pub workers: usize,
    /// Loopback TCP port of the recognizer's Zenoh endpoint.
    pub port: u16,
    /// Continuous synthetic performers without START / END (the recognizer segments them).
    pub continuous: bool,
    /// Where loadtest.json, the figures and the process logs go.
    pub out_dir: PathBuf,
}

/// Frames and predictions counted at each hop.
#[derive(Serialize, Debug)]
pub struct Hops {
    pub frames_sent_by_ingest: u64,
    pub frames_received_by_recognizer: u64,
    pub frames_missing_at_recognizer: u64,
    pub frames_rejected_by_recognizer: u64,
    pub lost_ingest_to_recognizer: u64,
    pub predictions_published: u64,
    pub predictions_received: u64,
    pub lost_recognizer_to_subscriber: u64,
}

/// What `loadtest.json` holds.
#[derive(Serialize, Debug)]
pub struct Report {
    pub streams: usize,
    pub fps: f64,
    pub seconds: f64,
    pub predict_every: u32,
    pub offered_frames_per_second: f64,
    pub sustained_frames_per_second: f64,
    pub latency_ms: Percentiles,
    pub hops: Hops,
    pub recognizer: ProcessUse,
    pub ingest: ProcessUse,
    pub subscriber: ProcessUse,
    /// Per half second of capture time: (seconds, p50, p99, max) latency in ms.
    pub latency_over_time: Vec<(f64, f64, f64, f64)>,
    /// The recognizer's resident memory (MiB) sampled about once a second: (seconds, MiB).
    pub recognizer_memory_over_time: Vec<(f64, f64)>,
}

/// What a load test wrote.
pub struct Outcome {
    pub report: Report,
    pub title: String,
    pub json_path: PathBuf,
    /// The latency and memory figures, or why they were not drawn.
    pub figures: std::result::Result<(PathBuf, PathBuf), String>,
}

/// A received prediction: (capture ns, received ns, triggered by a frame).
type Arrival = (u64, u64, bool);

/// The recognizer process and this process's link to it. Fields drop in this order: the
/// subscriber and the session before the recognizer is stopped.
pub struct Recognizer {
    subscriber: zenoh::pubsub::Subscriber<()>,
    session: zenoh::Session,
    children: Children,
    runtime: tokio::runtime::Runtime,
    pid: u32,
    arrivals: Receiver<Arrival>,
    keys: Keys,
}

/// The ingest's run: frames it sent and what it used, with the recognizer's memory meanwhile.
pub struct Load {
    pub frames_sent: u64,
    pub ingest: ProcessUse,
    pub recognizer_memory: Vec<(f64, f64)>,
}

fn link(what: &str) -> impl FnOnce(zenoh::Error) -> ExperimentError + '_ {
    move |e| ExperimentError::Loadtest(format!("{what}: {e}"))
}

fn log_file(dir: &Path, name: &str) -> Result<std::fs::File> {
    let path = dir.join(name);
    std::fs::File::create(&path).map_err(ExperimentError::io(path))
}

/// Runs the load test and writes its report and figures.
pub fn run(plan: &Plan) -> Result<Outcome> {
    if !(plan.seconds.is_finite() && plan.seconds > 0.0) {
        return Err(ExperimentError::Invalid(format!("{} seconds: give a positive duration", plan.seconds)));
    }
    if plan.streams == 0 {
        return Err(ExperimentError::Invalid("at least one stream".into()));
    }
    asom_model::Pipeline::load(&plan.model).map_err(ExperimentError::model(format!("loading {}", plan.model.display())))?;
    std::fs::create_dir_all(&plan.out_dir).map_err(ExperimentError::io(&plan.out_dir))?;
    let prefix = format!("asom_load_{}", std::process::id());
    let recognizer = start_recognizer(plan, &prefix)?;
    info!(streams = plan.streams, fps = plan.fps, seconds = plan.seconds, "load starts");
    let load = drive(plan, &prefix, recognizer.pid)?;
    let report = collect(plan, recognizer, load)?;
    let json_path = plan.out_dir.join("loadtest.json");
    std::fs::write(&json_path, serde_json::to_string_pretty(&report)?).map_err(ExperimentError::io(&json_path))?;
    let what = if plan.continuous { "continuous streams" } else { "streams" };
    let title = format!("{} {what} x {} fps, prediction every {} frame(s)", plan.streams, plan.fps, plan.predict_every);
    // The figures are a convenience: without a font the JSON report still stands.
    let figures = draw(&report, &title, &plan.out_dir);
    if let Err(e) = &figures {
        tracing::warn!("figures not drawn: {e}");
    }
    Ok(Outcome { report, title, json_path, figures })
}

/// Starts the recognizer on loopback, subscribes to every prediction and waits until the
/// recognizer answers its status queryable.
pub fn start_recognizer(plan: &Plan, iceoryx_prefix: &str) -> Result<Recognizer> {
    let endpoint = format!("tcp/127.0.0.1:{}", plan.port);
    let mut children = Children::default();
    children.spawn(
        "recognizer",
        Command::new(&plan.exe)
            .args(["recognizer", "--model", &plan.model.display().to_string(), "--id", "load", "--listen", &endpoint])
            .args(["--iceoryx-prefix", iceoryx_prefix, "--predict-every", &plan.predict_every.to_string()])
            .args(["--workers", &plan.workers.to_string()])
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(log_file(&plan.out_dir, "recognizer.log")?),
    )?;
    let pid = children.get("recognizer").map(|c| c.id()).expect("just spawned");
    let zenoh = ZenohArgs { connect: vec![endpoint], ..Default::default() };
    let config = zenoh.config(Role::Client).map_err(|e| ExperimentError::Loadtest(format!("the Zenoh config: {e}")))?;
    let runtime = asom_link::runtime(2).map_err(|e| ExperimentError::Loadtest(format!("starting the async runtime: {e}")))?;
    let session = runtime.block_on(async { zenoh::open(config).await }).map_err(link("opening Zenoh"))?;
    let keys = Keys::default();
    let (arrivals_tx, arrivals) = std::sync::mpsc::channel::<Arrival>();
    let subscriber = session
        .declare_subscriber(keys.all_predictions())
        .callback(move |sample| {
            let received = now_ns();
            let format = WireFormat::from_mime(&sample.encoding().to_string()).unwrap_or_default();
            if let Ok(p) = decode::<Prediction>(&sample.payload().to_bytes(), format) {
                // Latency is about frames: finals that a timer or a stop event triggered (idle
                // expiry, source stopped) are counted as received but not timed.
                let frame_triggered =
                    matches!(p.kind, PredictionKind::Partial | PredictionKind::FinalEnd | PredictionKind::FinalLengthCap | PredictionKind::FinalSegment);
                let _ = arrivals_tx.send((p.capture_time_ns, received, frame_triggered));
            }
        })
        .wait()
        .map_err(link("subscribing to predictions"))?;
    let recognizer = Recognizer { subscriber, session, children, runtime, pid, arrivals, keys };
    recognizer.status(Duration::from_secs(30)).map_err(|e| ExperimentError::Loadtest(format!("the recognizer did not come up: {e}")))?;
    Ok(recognizer)
}

impl Recognizer {
    /// The first recognizer status that answers within `limit`.
    fn status(&self, limit: Duration) -> Result<RecognizerStatus> {
        let until = Instant::now() + limit;
        while Instant::now() < until {
            let found = self
                .runtime
                .block_on(asom_link::query_status(&self.session, &self.keys, Duration::from_millis(500)))
                .ok()
                .and_then(|replies| replies.statuses.into_iter().next());
            if let Some(s) = found {
                return Ok(s);
            }
            std::thread::sleep(Duration::from_millis(100));
        }
        Err(ExperimentError::Loadtest(format!("no recognizer answered on {} within {limit:?}", self.keys.all_recognizer_status())))
    }

    /// Unsubscribes, closes the session and stops the recognizer (SIGTERM, then wait);
    /// returns every prediction the subscriber received.
    fn stop(self) -> Result<Vec<Arrival>> {
        let Recognizer { subscriber, session, children, arrivals, .. } = self;
        drop(subscriber);
        session.close().wait().map_err(link("closing Zenoh"))?;
        drop(children);
        Ok(arrivals.try_iter().collect())
    }

    /// The counters once the recognizer has received every frame sent (or 30 s passed), read
    /// again half a second later so that its queues have drained.
    fn settled_counters(&self, frames_sent: u64) -> Result<Counters> {
        let until = Instant::now() + Duration::from_secs(30);
        loop {
            let c = self.status(Duration::from_secs(5))?.counters;
            if c.frames_received >= frames_sent || Instant::now() > until {
                std::thread::sleep(Duration::from_millis(500));
                return Ok(self.status(Duration::from_secs(5))?.counters);
            }
            std::thread::sleep(Duration::from_millis(200));
        }
    }
}

/// Runs the ingest's synthetic load to its end, sampling its CPU and the recognizer's
/// memory; the frames it sent come from its summary line.
pub fn drive(plan: &Plan, iceoryx_prefix: &str, recognizer_pid: u32) -> Result<Load> {
    let mut ingest = Command::new(&plan.exe)
        .args(["ingest", "--source", "synthetic", "--iceoryx-prefix", iceoryx_prefix])
        .args(["--streams", &plan.streams.to_string(), "--fps", &plan.fps.to_string(), "--duration", &plan.seconds.to_string()])
        .args(plan.continuous.then_some("--continuous"))
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(log_file(&plan.out_dir, "ingest.log")?)
        .spawn()
        .map_err(|e| ExperimentError::Loadtest(format!("starting the ingest: {e}")))?;
    let started = Instant::now();
    let mut ingest_use = ProcessUse::default();
    let mut memory = Vec::new();
    let mut last_memory = Instant::now() - Duration::from_secs(1);
    let status = loop {
        if let Some(u) = process_use(ingest.id()) {
            ingest_use = u;
        }
        if last_memory.elapsed() >= Duration::from_secs(1) {
            last_memory = Instant::now();
            if let Some(m) = resident_mib(recognizer_pid) {
                memory.push((started.elapsed().as_secs_f64(), m));
            }
        }
        if let Some(status) = ingest.try_wait().map_err(|e| ExperimentError::Loadtest(format!("waiting for the ingest: {e}")))? {
            break status;
        }
        if started.elapsed() > Duration::from_secs_f64(plan.seconds + 120.0) {
            let _ = ingest.kill();
            return Err(ExperimentError::Loadtest("the ingest did not finish".into()));
        }
        std::thread::sleep(Duration::from_millis(100));
    };
    let log = plan.out_dir.join("ingest.log");
    if !status.success() {
        return Err(ExperimentError::Loadtest(format!("the ingest failed ({status}); see {}", log.display())));
    }
    let frames_sent = ingest_summary(&mut ingest).ok_or_else(|| ExperimentError::Loadtest(format!("the ingest printed no summary; see {}", log.display())))?;
    Ok(Load { frames_sent, ingest: ingest_use, recognizer_memory: memory })
}

/// `frames_sent` from the ingest's JSON summary line on stdout.
fn ingest_summary(ingest: &mut Child) -> Option<u64> {
    let mut out = String::new();
    std::io::Read::read_to_string(ingest.stdout.as_mut()?, &mut out).ok()?;
    out.lines().find_map(|l| serde_json::from_str::<serde_json::Value>(l).ok()?["ingest_summary"]["frames_sent"].as_u64())
}

/// Reads the recognizer's counters and every process's use, stops the recognizer, and
/// counts and times what the subscriber received.
pub fn collect(plan: &Plan, recognizer: Recognizer, load: Load) -> Result<Report> {
    let counters = recognizer.settled_counters(load.frames_sent)?;
    let recognizer_use = process_use(recognizer.pid).unwrap_or_default();
    let subscriber_use = process_use(std::process::id()).unwrap_or_default();
    let arrivals = recognizer.stop()?;
    let received_total = arrivals.len() as u64;
    let timed: Vec<(u64, u64)> = arrivals.iter().filter(|a| a.2).map(|a| (a.0, a.1)).collect();
    let mut latencies: Vec<f64> = timed.iter().map(|(c, r)| r.saturating_sub(*c) as f64 / 1e6).collect();
    let rejected: u64 = counters.frames_rejected.values().sum();
    let sent = load.frames_sent;
    Ok(Report {
        streams: plan.streams,
        fps: plan.fps,
        seconds: plan.seconds,
        predict_every: plan.predict_every,
        offered_frames_per_second: plan.streams as f64 * plan.fps,
        sustained_frames_per_second: counters.frames_accepted as f64 / plan.seconds,
        latency_ms: percentiles(&mut latencies).unwrap_or_default(),
        hops: Hops {
            frames_sent_by_ingest: sent,
            frames_received_by_recognizer: counters.frames_received,
            frames_missing_at_recognizer: counters.frames_missing,
            frames_rejected_by_recognizer: rejected,
            lost_ingest_to_recognizer: sent.saturating_sub(counters.frames_received),
            predictions_published: counters.predictions_published,
            predictions_received: received_total,
            lost_recognizer_to_subscriber: counters.predictions_published.saturating_sub(received_total),
        },
        recognizer: recognizer_use,
        ingest: load.ingest,
        subscriber: subscriber_use,
        latency_over_time: latency_over_time(&timed),
        recognizer_memory_over_time: load.recognizer_memory,
    })
}

/// The latency-over-time and memory figures.
#[cfg(feature = "plots")]
fn draw(report: &Report, title: &str, out_dir: &Path) -> std::result::Result<(PathBuf, PathBuf), String> {
    use crate::plot::{lines, Series};
    use plotters::style::RGBColor;
    let latency = out_dir.join("latency.png");
    let memory = out_dir.join("memory.png");
    let series = |name, pick: fn(&(f64, f64, f64, f64)) -> f64, colour| Series {
        name,
        points: report.latency_over_time.iter().map(|b| (b.0, pick(b).max(1e-3))).collect(),
        colour,
    };
    let drawn = lines(
        &latency,
        title,
        "capture time (s)",
        "latency capture -> subscriber (ms)",
        &[
            series("p50", |b| b.1, RGBColor(31, 119, 180)),
            series("p99", |b| b.2, RGBColor(255, 127, 14)),
            series("max", |b| b.3, RGBColor(214, 39, 40)),
        ],
        true,
    )
    .and_then(|()| {
        lines(
            &memory,
            &format!("recognizer memory, {title}"),
            "time (s)",
            "resident memory (MiB)",
            &[Series { name: "RSS", points: report.recognizer_memory_over_time.clone(), colour: RGBColor(44, 160, 44) }],
            false,
        )
    });
    drawn.map(|()| (latency, memory)).map_err(|e| crate::error_chain(&e))
}

#[cfg(not(feature = "plots"))]
fn draw(_: &Report, _: &str, _: &Path) -> std::result::Result<(PathBuf, PathBuf), String> {
    Err("built without the plots feature".into())
}
