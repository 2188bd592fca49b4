//! N synthetic streams at a given rate through the real processes (ingest -> iceoryx2 ->
//! recognizer -> Zenoh -> this process's subscriber), measured at every hop.
//!
//! [`run`] goes in named phases: [`engine_cost`] (the very frames the ingest will send, through
//! the recognizer's engine in this process, first on one thread, then on as many as the
//! recognizer gets: what the model alone costs, to hold the service against),
//! [`start_recognizer`] (and subscribe to its predictions), [`drive`] (the ingest's load,
//! sampling the recognizer's memory), [`collect`] (the recognizer's counters once its queues
//! drained, every process's CPU and memory), and the report ([`Report`], `loadtest.json`, and with the `plots` feature `latency.png` and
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
use crate::measure::{latency_over_time, percentiles, process_use, resident_mib, thread_cpu, Percentiles, ProcessUse};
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
    /// The recognizer's `--shed-partials-after-ms` (0: every frame answered).
    pub shed_partials_after_ms: f64,
    /// Where loadtest.json, the figures and the process logs go.
    pub out_dir: PathBuf,
    /// A flood of one input beside the load (the load's latency is then timed under it).
    pub flood: Option<Flood>,
}

/// Which input of the recognizer a flood hits.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum FloodKind {
    /// One stream over iceoryx2 (`asom ingest --fps RATE`): a capture loop gone wrong.
    Iceoryx,
    /// One stream over Zenoh (the recognizer takes `--zenoh-frames`).
    Zenoh,
    /// Status queries, never waiting for the answers.
    Status,
}

/// A flood at `rate` frames or queries a second.
#[derive(Clone, Copy, Debug, Serialize)]
pub struct Flood {
    pub kind: FloodKind,
    pub rate: f64,
}

/// Stream ids of a flood: far from the load's, and not timed.
pub const FLOOD_STREAM: u64 = 1 << 40;

/// What a flood sent, and what the recognizer made of it.
#[derive(Serialize, Debug)]
pub struct FloodReport {
    pub kind: FloodKind,
    pub rate: f64,
    /// Frames or queries sent.
    pub sent: u64,
    /// Status queries answered (queries flood only).
    pub answered: u64,
    /// Frames the recognizer dropped before its engine (`frames_shed`, flood and load).
    pub frames_shed: u64,
}

/// Frames and predictions counted at each hop.
#[derive(Serialize, Debug)]
pub struct Hops {
    pub frames_sent_by_ingest: u64,
    pub frames_received_by_recognizer: u64,
    pub frames_missing_at_recognizer: u64,
    pub frames_rejected_by_recognizer: u64,
    pub lost_ingest_to_recognizer: u64,
    /// Partial predictions the recognizer skipped because their frame came too late.
    pub partials_shed: u64,
    pub predictions_published: u64,
    pub predictions_received: u64,
    pub lost_recognizer_to_subscriber: u64,
    /// Frames dropped before the engine: a worker's queue full, or a flooding stream's share.
    pub frames_shed_by_recognizer: u64,
}

/// What the engine alone costs on the load's frames, measured in this process.
#[derive(Serialize, Debug, Clone, Copy, Default)]
pub struct EngineCost {
    /// Frames measured: every frame the ingest sends in the run.
    pub frames: usize,
    /// One engine on one thread, microseconds per frame.
    pub us_per_frame: f64,
    /// Engine threads, one per recognizer worker (`--workers`; 0: one per core).
    pub threads: usize,
    /// Frames per second those threads carry at once, each on its share of the streams (as
    /// the recognizer shares them: stream id modulo the workers).
    pub frames_per_second_on_threads: f64,
    /// Microseconds per frame inside the engine on those threads when each frame comes when
    /// it is due, as in the live load: a thread that sleeps between frames finds its core
    /// slower on waking (caches, clocks), which back-to-back runs never see.
    pub paced_us_per_frame: f64,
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
    /// The engine's own cost per frame on these frames (one thread, in-process).
    pub engine_us_per_frame: f64,
    /// The recognizer's CPU (every thread, from the first frame sent to the last prediction
    /// published) per frame it accepted.
    pub recognizer_cpu_us_per_frame: f64,
    /// `recognizer_cpu_us_per_frame / engine_us_per_frame`: 1 is a service that costs nothing.
    pub overhead_ratio: f64,
    /// `recognizer_cpu_us_per_frame / engine.paced_us_per_frame`: the same against the engine
    /// fed at the load's pace, what the service adds on a machine that slows idle cores.
    pub overhead_ratio_paced: f64,
    /// Of the recognizer's time per frame: inside its engine, and inside Zenoh's puts (the
    /// workers' own clocks, from its status); the rest of its CPU is receiving, waking and
    /// Zenoh's threads.
    pub recognizer_engine_us_per_frame: f64,
    pub recognizer_publish_us_per_frame: f64,
    /// The recognizer's CPU per frame by thread name during the load (`engine-0`, ...: the
    /// workers; `receive`: iceoryx2 and the hand-off; `tx-0`, `rx-0`, `net-0`, ...: Zenoh's).
    pub recognizer_threads_us_per_frame: std::collections::BTreeMap<String, f64>,
    /// Cores left to the recognizer during the load: the machine's, less what the ingest and
    /// this process (the subscriber) used meanwhile, at most its engine threads.
    pub recognizer_cores: f64,
    /// Streams at this rate the engine alone could carry on those cores (its rate per thread
    /// with all threads busy at once).
    pub engine_capacity_streams: f64,
    /// Sustained frames per second as a share of that capacity (meaningful at saturation;
    /// below it, the offered load's share).
    pub sustained_share_of_engine: f64,
    pub engine: EngineCost,
    pub latency_ms: Percentiles,
    pub hops: Hops,
    pub recognizer: ProcessUse,
    pub ingest: ProcessUse,
    pub subscriber: ProcessUse,
    /// Per half second of capture time: (seconds, p50, p99, max) latency in ms.
    pub latency_over_time: Vec<(f64, f64, f64, f64)>,
    /// The recognizer's resident memory (MiB) sampled about once a second: (seconds, MiB).
    pub recognizer_memory_over_time: Vec<(f64, f64)>,
    /// The flood beside the load, if any: the counts above (but latency and the predictions
    /// received) then include its frames.
    pub flood: Option<FloodReport>,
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
    /// The recognizer's and this process's CPU seconds when the ingest started.
    pub recognizer_cpu_at_start: f64,
    pub recognizer_threads_at_start: std::collections::BTreeMap<String, f64>,
    pub subscriber_cpu_at_start: f64,
    /// From the ingest's start to its end.
    pub wall_seconds: f64,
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
    let model = asom_model::Pipeline::load(&plan.model).map_err(ExperimentError::model(format!("loading {}", plan.model.display())))?;
    std::fs::create_dir_all(&plan.out_dir).map_err(ExperimentError::io(&plan.out_dir))?;
    let engine = engine_cost(plan, &model)?;
    info!(
        us_per_frame = engine.us_per_frame,
        threads = engine.threads,
        frames_per_second = engine.frames_per_second_on_threads,
        paced_us_per_frame = engine.paced_us_per_frame,
        "the engine alone"
    );
    let prefix = format!("asom_load_{}", std::process::id());
    // Dropped after the run's processes have exited: their shared-memory files go with it.
    let _domain = asom_link::iceoryx::PerRunDomain::new(&prefix).map_err(|e| ExperimentError::Loadtest(e.to_string()))?;
    let recognizer = start_recognizer(plan, &prefix)?;
    let flood = plan.flood.map(|f| Flooding::start(plan, f, &prefix, &recognizer)).transpose()?;
    info!(streams = plan.streams, fps = plan.fps, seconds = plan.seconds, flood = ?plan.flood, "load starts");
    let load = drive(plan, &prefix, recognizer.pid)?;
    let flood = flood.map(Flooding::stop).transpose()?;
    let mut report = collect(plan, recognizer, load, engine)?;
    report.flood = flood.map(|mut f| {
        f.frames_shed = report.hops.frames_shed_by_recognizer;
        f
    });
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

/// The frames the ingest will send (`asom_ingest::SyntheticLoad`, the same streams, order and
/// marks) through the recognizer's engine with the recognizer's settings: on one thread back
/// to back, on one thread per recognizer worker at once (each on its streams, as the
/// recognizer shares them), and on those threads again at the load's own pace (each frame
/// when it is due). The last takes as long as the load itself.
pub fn engine_cost(plan: &Plan, model: &asom_model::Pipeline) -> Result<EngineCost> {
    let frames = asom_ingest::SyntheticLoad::with_defaults(plan.streams, plan.continuous)
        .frames(plan.fps, plan.seconds)
        .map_err(|e| ExperimentError::Loadtest(format!("the synthetic load: {e:#}")))?;
    let config = asom_recognizer::EngineConfig { predict_every: plan.predict_every, ..Default::default() };
    let n = frames.len().max(1) as f64;
    let all: Vec<&Due> = frames.iter().collect();
    let one_thread = engine_run(model, &config, &all, None)?;
    let threads = asom_recognizer::worker_count(plan.workers);
    let shares: Vec<Vec<&Due>> = (0..threads).map(|t| frames.iter().filter(|f| (f.1.stream_id % threads as u64) as usize == t).collect()).collect();
    let on_threads = |paced: Option<Instant>| -> Result<(Duration, Duration)> {
        let started = Instant::now();
        let busy = std::thread::scope(|scope| {
            let handles: Vec<_> = shares.iter().map(|share| scope.spawn(|| engine_run(model, &config, share, paced))).collect();
            handles.into_iter().map(|h| h.join().map_err(|_| ExperimentError::Loadtest("an engine thread panicked".into()))?).sum::<Result<Duration>>()
        })?;
        Ok((started.elapsed(), busy))
    };
    let (wall, _) = on_threads(None)?;
    let (_, paced_busy) = on_threads(Some(Instant::now()))?;
    Ok(EngineCost {
        frames: frames.len(),
        us_per_frame: one_thread.as_secs_f64() * 1e6 / n,
        threads,
        frames_per_second_on_threads: n / wall.as_secs_f64().max(1e-9),
        paced_us_per_frame: paced_busy.as_secs_f64() * 1e6 / n,
    })
}

/// A frame of the load and when it is due from the start.
type Due = (Duration, asom_proto::SkeletonFrame);

/// One engine through `frames`: back to back, or (`paced`: the load's start) each frame not
/// before it is due. Returns the time spent inside the engine.
fn engine_run(model: &asom_model::Pipeline, config: &asom_recognizer::EngineConfig, frames: &[&Due], paced: Option<Instant>) -> Result<Duration> {
    let mut engine = asom_recognizer::Engine::new(model, 1, config.clone()).map_err(|e| ExperimentError::Loadtest(format!("the engine: {e}")))?;
    let mut outputs = Vec::new();
    let mut busy = Duration::ZERO;
    for (due, frame) in frames {
        if let Some(start) = paced {
            let wait = (start + *due).saturating_duration_since(Instant::now());
            if !wait.is_zero() {
                std::thread::sleep(wait);
            }
        }
        let started = Instant::now();
        // A frame the recognizer would reject costs it little; it is timed all the same.
        let _ = engine.on_frame(frame, 0, started, &mut outputs);
        busy += started.elapsed();
        outputs.clear();
    }
    Ok(busy)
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
            .args(["--workers", &plan.workers.to_string(), "--shed-partials-after-ms", &plan.shed_partials_after_ms.to_string()])
            .args(plan.flood.is_some_and(|f| f.kind == FloodKind::Zenoh).then_some("--zenoh-frames"))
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
            // A flood's predictions are not the load's: neither counted nor timed.
            if let Some(p) = decode::<Prediction>(&sample.payload().to_bytes(), format).ok().filter(|p| p.stream_id < FLOOD_STREAM) {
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
    let recognizer_cpu_at_start = process_use(recognizer_pid).map_or(0.0, |u| u.cpu_seconds);
    let recognizer_threads_at_start = thread_cpu(recognizer_pid);
    let subscriber_cpu_at_start = process_use(std::process::id()).map_or(0.0, |u| u.cpu_seconds);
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
    let wall_seconds = started.elapsed().as_secs_f64();
    Ok(Load { frames_sent, recognizer_cpu_at_start, recognizer_threads_at_start, subscriber_cpu_at_start, wall_seconds, ingest: ingest_use, recognizer_memory: memory })
}

/// `frames_sent` from the ingest's JSON summary line on stdout.
fn ingest_summary(ingest: &mut Child) -> Option<u64> {
    let mut out = String::new();
    std::io::Read::read_to_string(ingest.stdout.as_mut()?, &mut out).ok()?;
    out.lines().find_map(|l| serde_json::from_str::<serde_json::Value>(l).ok()?["ingest_summary"]["frames_sent"].as_u64())
}

/// Reads the recognizer's counters and every process's use, stops the recognizer, and
/// counts and times what the subscriber received.
pub fn collect(plan: &Plan, recognizer: Recognizer, load: Load, engine: EngineCost) -> Result<Report> {
    let counters = recognizer.settled_counters(load.frames_sent)?;
    let recognizer_use = process_use(recognizer.pid).unwrap_or_default();
    let accepted = counters.frames_accepted.max(1) as f64;
    let recognizer_threads_us_per_frame = thread_cpu(recognizer.pid)
        .into_iter()
        .map(|(name, cpu)| (name.clone(), (cpu - load.recognizer_threads_at_start.get(&name).copied().unwrap_or(0.0)) * 1e6 / accepted))
        .filter(|(_, us)| *us > 0.0)
        .collect();
    let subscriber_use = process_use(std::process::id()).unwrap_or_default();
    let arrivals = recognizer.stop()?;
    let received_total = arrivals.len() as u64;
    let timed: Vec<(u64, u64)> = arrivals.iter().filter(|a| a.2).map(|a| (a.0, a.1)).collect();
    let mut latencies: Vec<f64> = timed.iter().map(|(c, r)| r.saturating_sub(*c) as f64 / 1e6).collect();
    let rejected: u64 = counters.frames_rejected.values().sum();
    let sent = load.frames_sent;
    let sustained = counters.frames_accepted as f64 / plan.seconds;
    let recognizer_cpu_us_per_frame = (recognizer_use.cpu_seconds - load.recognizer_cpu_at_start) * 1e6 / accepted;
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get()) as f64;
    let others = (load.ingest.cpu_seconds + subscriber_use.cpu_seconds - load.subscriber_cpu_at_start) / load.wall_seconds.max(1e-9);
    let recognizer_cores = (cores - others).clamp(0.0, engine.threads as f64);
    let engine_capacity = recognizer_cores * engine.frames_per_second_on_threads / engine.threads.max(1) as f64;
    Ok(Report {
        streams: plan.streams,
        fps: plan.fps,
        seconds: plan.seconds,
        predict_every: plan.predict_every,
        offered_frames_per_second: plan.streams as f64 * plan.fps,
        sustained_frames_per_second: sustained,
        engine_us_per_frame: engine.us_per_frame,
        recognizer_cpu_us_per_frame,
        overhead_ratio: recognizer_cpu_us_per_frame / engine.us_per_frame.max(1e-9),
        overhead_ratio_paced: recognizer_cpu_us_per_frame / engine.paced_us_per_frame.max(1e-9),
        recognizer_engine_us_per_frame: counters.engine_ns as f64 / 1e3 / accepted,
        recognizer_publish_us_per_frame: counters.publish_ns as f64 / 1e3 / accepted,
        recognizer_threads_us_per_frame,
        recognizer_cores,
        engine_capacity_streams: engine_capacity / plan.fps,
        sustained_share_of_engine: sustained / engine_capacity.max(1e-9),
        engine,
        latency_ms: percentiles(&mut latencies).unwrap_or_default(),
        hops: Hops {
            frames_sent_by_ingest: sent,
            frames_received_by_recognizer: counters.frames_received,
            frames_missing_at_recognizer: counters.frames_missing,
            frames_rejected_by_recognizer: rejected,
            lost_ingest_to_recognizer: sent.saturating_sub(counters.frames_received),
            partials_shed: counters.partials_shed,
            predictions_published: counters.predictions_published,
            predictions_received: received_total,
            lost_recognizer_to_subscriber: counters.predictions_published.saturating_sub(received_total),
            frames_shed_by_recognizer: counters.frames_shed,
        },
        recognizer: recognizer_use,
        ingest: load.ingest,
        subscriber: subscriber_use,
        latency_over_time: latency_over_time(&timed),
        recognizer_memory_over_time: load.recognizer_memory,
        flood: None,
    })
}

/// A flood running beside the load: an ingest process, or a thread asking for the status.
enum Flooding {
    Frames { kind: FloodKind, rate: f64, ingest: Child },
    Status { rate: f64, stop: std::sync::Arc<std::sync::atomic::AtomicBool>, thread: std::thread::JoinHandle<(u64, u64)> },
}

impl Flooding {
    fn start(plan: &Plan, flood: Flood, prefix: &str, recognizer: &Recognizer) -> Result<Flooding> {
        if !(flood.rate.is_finite() && flood.rate > 0.0 && flood.rate <= 1e6) {
            return Err(ExperimentError::Invalid(format!("--flood-rate {}: give a rate in (0, 1000000]", flood.rate)));
        }
        match flood.kind {
            FloodKind::Iceoryx | FloodKind::Zenoh => {
                let transport = if flood.kind == FloodKind::Zenoh { "zenoh" } else { "iceoryx2" };
                let ingest = Command::new(&plan.exe)
                    .args(["ingest", "--source", "synthetic", "--streams", "1", "--iceoryx-prefix", prefix, "--transport", transport])
                    .args(["--connect", &format!("tcp/127.0.0.1:{}", plan.port), "--stream-base", &FLOOD_STREAM.to_string()])
                    .args(["--fps", &flood.rate.to_string(), "--duration", &(plan.seconds + 600.0).to_string()])
                    .stdin(Stdio::null())
                    .stdout(Stdio::piped())
                    .stderr(log_file(&plan.out_dir, "flood.log")?)
                    .spawn()
                    .map_err(|e| ExperimentError::Loadtest(format!("starting the flooding ingest: {e}")))?;
                Ok(Flooding::Frames { kind: flood.kind, rate: flood.rate, ingest })
            }
            FloodKind::Status => {
                use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
                let stop = std::sync::Arc::new(AtomicBool::new(false));
                // Its own session, as another client's would be: the replies do not share the
                // link that brings the load's predictions.
                let zenoh = ZenohArgs { connect: vec![format!("tcp/127.0.0.1:{}", plan.port)], ..Default::default() };
                let config = zenoh.config(Role::Client).map_err(|e| ExperimentError::Loadtest(format!("the Zenoh config: {e}")))?;
                let session = recognizer.runtime.block_on(async { zenoh::open(config).await }).map_err(link("opening Zenoh for the flood"))?;
                let (key, stopping) = (recognizer.keys.all_recognizer_status(), stop.clone());
                let batch = (flood.rate / 100.0).ceil() as u64;
                let thread = std::thread::spawn(move || {
                    let (mut sent, answered) = (0u64, std::sync::Arc::new(AtomicU64::new(0)));
                    let started = Instant::now();
                    while !stopping.load(Ordering::Relaxed) {
                        for _ in 0..batch {
                            let answers = answered.clone();
                            let asked = session.get(&key).timeout(Duration::from_secs(2)).callback(move |reply| {
                                if reply.result().is_ok() {
                                    answers.fetch_add(1, Ordering::Relaxed);
                                }
                            });
                            sent += u64::from(asked.wait().is_ok());
                        }
                        // Batches every 10 ms on the schedule from the start: the rate holds.
                        let due = Duration::from_secs_f64(sent as f64 / flood.rate);
                        std::thread::sleep(due.saturating_sub(started.elapsed()));
                    }
                    std::thread::sleep(Duration::from_secs(2));
                    let _ = session.close().wait();
                    (sent, answered.load(Ordering::Relaxed))
                });
                Ok(Flooding::Status { rate: flood.rate, stop, thread })
            }
        }
    }

    /// Stops the flood (SIGTERM to its ingest) and says what it sent.
    fn stop(self) -> Result<FloodReport> {
        match self {
            Flooding::Frames { kind, rate, mut ingest } => {
                crate::processes::terminate(&ingest);
                let sent = ingest_summary(&mut ingest).unwrap_or(0);
                let _ = crate::processes::wait_for(&mut ingest, Duration::from_secs(30));
                Ok(FloodReport { kind, rate, sent, answered: 0, frames_shed: 0 })
            }
            Flooding::Status { rate, stop, thread } => {
                stop.store(true, std::sync::atomic::Ordering::Relaxed);
                let (sent, answered) = thread.join().map_err(|_| ExperimentError::Loadtest("the status flood panicked".into()))?;
                Ok(FloodReport { kind: FloodKind::Status, rate, sent, answered, frames_shed: 0 })
            }
        }
    }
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
