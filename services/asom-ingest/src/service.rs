//! Sends the frames: iceoryx2 shared memory to a recognizer on this machine, or Zenoh to one
//! elsewhere. Announces the source's start and stop on the ingest-event service so the
//! recognizer closes this source's streams at once.

use std::io::BufRead;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::{anyhow, bail, Context, Result};
use asom_data::select::DataArgs;
use asom_data::synth::{self, Action, Subject};
use asom_link::{iceoryx, IceoryxArgs, KeyArgs, Role, ZenohArgs};
use asom_proto::{now_ns, IngestEvent, IngestEventKind, Keys, SkeletonFrame, MAX_JOINTS};
use iceoryx2::prelude::PortFactory as _;
use tracing::{info, warn};
use zenoh::Wait;

use crate::jsonl::LineParser;
use crate::schedule::{Feed, ListFeed, Schedule, Take};

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "cli", derive(clap::ValueEnum))]
pub enum SourceKind {
    /// N synthetic streams, each performing random actions back to back (held-out subjects).
    Synthetic,
    /// The test split of a dataset (--dataset, --split ...), one stream per sequence: the
    /// sequences `asom eval` scores with the same flags, in the same order.
    Replay,
    /// Frames as JSON Lines on stdin (see the jsonl module docs / docs/wire-format.md).
    Stdin,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "cli", derive(clap::ValueEnum))]
pub enum Transport {
    /// Shared memory, to a recognizer on this machine.
    Iceoryx2,
    /// Zenoh, to a recognizer started with --zenoh-frames (possibly on another machine).
    Zenoh,
}

/// `--stream-seed` unless told.
pub const DEFAULT_STREAM_SEED: u64 = 1000;

#[derive(Clone, Debug)]
#[cfg_attr(feature = "cli", derive(clap::Args))]
pub struct IngestArgs {
    /// Where frames come from.
    #[cfg_attr(feature = "cli", arg(long, value_enum, default_value = "synthetic"))]
    pub source: SourceKind,
    /// Synthetic: number of concurrent streams.
    #[cfg_attr(feature = "cli", arg(long, default_value_t = 4))]
    pub streams: usize,
    /// Synthetic: seconds to run (0: until interrupted).
    #[cfg_attr(feature = "cli", arg(long, default_value_t = 10.0))]
    pub duration: f64,
    /// Synthetic: seed of the streams' subjects and actions.
    #[cfg_attr(feature = "cli", arg(long, default_value_t = DEFAULT_STREAM_SEED))]
    pub stream_seed: u64,
    /// Synthetic: continuous performers (walking in, idle, actions in a row, pauses,
    /// turning) with no START / END marks, instead of one marked performance after another.
    #[cfg_attr(feature = "cli", arg(long))]
    pub continuous: bool,
    /// Replay: sequences sent at the same time, one stream each.
    #[cfg_attr(feature = "cli", arg(long, default_value_t = 8))]
    pub concurrency: usize,
    /// Frames per second per stream (the recorded rate: 30 for the synthetic actions and
    /// Kinect recordings). Up to 1,000,000: one stream far faster than a camera is a flood,
    /// to see the recognizer's limits hold (docs/performance.md).
    #[cfg_attr(feature = "cli", arg(long, default_value_t = 30.0))]
    pub fps: f64,
    /// Send as fast as possible instead of in real time.
    #[cfg_attr(feature = "cli", arg(long))]
    pub fast: bool,
    /// Added to every stream id (run several ingest processes side by side).
    #[cfg_attr(feature = "cli", arg(long, default_value_t = 0))]
    pub stream_base: u64,
    /// Seconds to wait for a recognizer to subscribe before sending (iceoryx2 keeps no
    /// history: frames sent before it subscribes would be lost).
    #[cfg_attr(feature = "cli", arg(long, default_value_t = 30.0))]
    pub wait_for_recognizer: f64,
    /// Stdin: a layout file whose name (or id) lines may give as their `layout` (repeatable;
    /// the built-in layouts are always known).
    #[cfg_attr(feature = "cli", arg(long = "layout", value_name = "FILE"))]
    pub layouts: Vec<PathBuf>,
    /// Stdin: the model whose class names lines may give as their `label` (else a label is
    /// the class index).
    #[cfg_attr(feature = "cli", arg(long, value_name = "MODEL"))]
    pub classes_from: Option<PathBuf>,
    /// Stdin: send each line at its `time_ns` (the recorded pace, the first line at once)
    /// instead of as soon as it is read; frames are stamped with the time they are sent.
    #[cfg_attr(feature = "cli", arg(long))]
    pub paced: bool,
    #[cfg_attr(feature = "cli", arg(long, value_enum, default_value = "iceoryx2"))]
    pub transport: Transport,
    #[cfg_attr(feature = "cli", command(flatten))]
    pub data: DataArgs,
    #[cfg_attr(feature = "cli", command(flatten))]
    pub keys: KeyArgs,
    #[cfg_attr(feature = "cli", command(flatten))]
    pub zenoh: ZenohArgs,
    #[cfg_attr(feature = "cli", command(flatten))]
    pub iceoryx: IceoryxArgs,
}

/// A synthetic stream: held-out subjects performing random actions, one after another.
struct SynthFeed {
    config: synth::SynthConfig,
    stream_id: u64,
    rng: asom_model::rng::Rng,
    subject: Subject,
    repetition: u32,
    continuous: bool,
}

impl Feed for SynthFeed {
    fn next_take(&mut self) -> Option<Take> {
        self.repetition += 1;
        if self.continuous {
            // One continuous performer after another on the same stream: no marks between.
            let mut performer = synth::continuous::stream(&self.config, &Default::default(), &self.subject, self.repetition);
            // Each stream joins its first performer at a random point of it, as people in front
            // of sensors are at different points of their day: otherwise every stream walks in
            // and starts its first action in the same second.
            if self.repetition == 1 {
                let skip = self.rng.below(performer.frames.len());
                performer.frames.drain(..skip);
                performer.labels.drain(..skip);
            }
            let frame_labels = performer.labels.iter().map(|l| l.map_or(-1, |l| l as i32)).collect();
            return Some(Take { stream_id: self.stream_id, frames: performer.frames, label: -1, frame_labels, marked: false });
        }
        let label = (self.rng.next_u64() % self.config.actions.len() as u64) as usize;
        let action: Action = self.config.actions[label];
        let sequence = synth::performance(&self.config, &self.subject, action, self.repetition);
        Some(Take::sequence(self.stream_id, sequence.frames, label as i32))
    }
}

fn random_source_id() -> u64 {
    // Unique enough per run: time, pid and a stack address mixed.
    let marker = 0u8;
    let mixed = now_ns() ^ ((std::process::id() as u64) << 40) ^ (&marker as *const u8 as u64);
    asom_model::rng::Rng::derive(mixed, 1).next_u64() | 1
}

/// A failed wake-up is not a lost frame (the recognizer also looks on its own every few
/// milliseconds): it is logged the 1st, 2nd, 4th ... time.
fn notify(wake: &iceoryx::WakeNotifier, failures: &AtomicU64) {
    if let Err(e) = wake.notify() {
        let n = failures.fetch_add(1, Ordering::Relaxed) + 1;
        if n.is_power_of_two() {
            warn!("waking the recognizer failed ({n} times): {e:?}");
        }
    }
}

// One sink per process, built once: the variants' sizes do not matter.
#[allow(clippy::large_enum_variant)]
enum Sink {
    Iceoryx {
        ports: iceoryx::Ports,
        frames: iceoryx::FramePublisher,
        events: iceoryx::EventPublisher,
        /// Wakes the recognizer after each send: it sleeps until told.
        wake: iceoryx::WakeNotifier,
        wake_failures: AtomicU64,
    },
    Zenoh {
        session: zenoh::Session,
        keys: Keys,
        /// Publisher on one frame key, only to ask whether a recognizer subscribes.
        probe: zenoh::pubsub::Publisher<'static>,
        _runtime: tokio::runtime::Runtime,
    },
}

impl Sink {
    fn send(&self, frame: &SkeletonFrame) -> Result<()> {
        match self {
            Sink::Iceoryx { frames, wake, wake_failures, .. } => {
                frames.send_copy(*frame).map_err(|e| anyhow!("iceoryx2 send: {e:?}"))?;
                notify(wake, wake_failures);
            }
            Sink::Zenoh { session, keys, .. } => {
                session
                    .put(keys.frames(frame.stream_id), frame.to_bytes().to_vec())
                    .wait()
                    .map_err(|e| anyhow!("zenoh put: {e}"))?;
            }
        }
        Ok(())
    }

    fn announce(&self, event: IngestEvent) {
        if let Sink::Iceoryx { events, wake, wake_failures, .. } = self {
            if let Err(e) = events.send_copy(event) {
                warn!("announcing {:?}: {e:?}", event.kind());
            }
            notify(wake, wake_failures);
        }
    }

    fn subscribers(&self) -> usize {
        match self {
            Sink::Iceoryx { ports, .. } => ports.frames.dynamic_config().number_of_subscribers(),
            Sink::Zenoh { probe, .. } => probe.matching_status().wait().map_or(0, |m| usize::from(m.matching())),
        }
    }
}

pub fn run(args: IngestArgs) -> Result<()> {
    anyhow::ensure!(args.duration.is_finite() && args.duration >= 0.0, "--duration {}: give seconds >= 0", args.duration);
    anyhow::ensure!(args.wait_for_recognizer.is_finite() && args.wait_for_recognizer >= 0.0, "--wait-for-recognizer: give seconds >= 0");
    let keys = args.keys.keys()?;
    let source_id = random_source_id();
    let stop = Arc::new(AtomicBool::new(false));
    {
        let stop = stop.clone();
        install_signal_flag(stop)?;
    }

    // Build the plan first: a bad dataset flag fails before anything is opened.
    let schedule = match args.source {
        SourceKind::Synthetic => Some(args.synthetic_load().schedule(args.fps, source_id)?),
        SourceKind::Replay => Some(replay_schedule(&args, source_id)?),
        SourceKind::Stdin => None,
    };

    let sink = match args.transport {
        Transport::Iceoryx2 => {
            let config = args.iceoryx.config()?;
            let ports = iceoryx::open(&config, &keys, &format!("asom-ingest-{}", std::process::id())).map_err(|e| anyhow!(e))?;
            let frames = ports.frames.publisher_builder().create().map_err(|e| anyhow!("creating the frame publisher: {e:?}"))?;
            let events = ports.events.publisher_builder().create().map_err(|e| anyhow!("creating the event publisher: {e:?}"))?;
            let wake = ports.wake.notifier_builder().create().map_err(|e| anyhow!("creating the wake-up notifier: {e:?}"))?;
            Sink::Iceoryx { ports, frames, events, wake, wake_failures: AtomicU64::new(0) }
        }
        Transport::Zenoh => {
            let runtime = asom_link::runtime(1)?;
            let session = zenoh::open(args.zenoh.config(Role::Client)?)
                .wait()
                .map_err(|e| anyhow!("opening the Zenoh session: {e}"))?;
            let probe = session
                .declare_publisher(keys.frames(args.stream_base))
                .wait()
                .map_err(|e| anyhow!("declaring a frame publisher: {e}"))?;
            Sink::Zenoh { session, keys: keys.clone(), probe, _runtime: runtime }
        }
    };

    let waited = Instant::now();
    while sink.subscribers() == 0 && !stop.load(Ordering::Relaxed) {
        if waited.elapsed().as_secs_f64() >= args.wait_for_recognizer {
            bail!("no recognizer subscribed to {} within {} s", keys.frame_service(), args.wait_for_recognizer);
        }
        if waited.elapsed() < Duration::from_millis(20) {
            info!("waiting for a recognizer to subscribe to {}", keys.frame_service());
        }
        std::thread::sleep(Duration::from_millis(10));
    }

    sink.announce(IngestEvent::new(source_id, IngestEventKind::Started));
    info!(source = format!("{source_id:#x}"), "ingest started");
    let sent = match schedule {
        Some(s) => send_schedule(&sink, s, &args, &stop),
        None => send_stdin(&sink, stdin_parser(&args)?, args.paced, source_id, &stop),
    };
    sink.announce(IngestEvent::new(source_id, IngestEventKind::Stopped));
    let sent = sent?;
    info!(frames = sent, "ingest stopped");
    // One machine-readable line on stdout for load tests: how many frames left this hop.
    println!("{}", serde_json::json!({ "ingest_summary": { "frames_sent": sent, "source_id": source_id } }));
    // Give the last samples and the stop event time to be picked up before the publisher goes.
    std::thread::sleep(Duration::from_millis(50));
    if let Sink::Zenoh { session, probe, .. } = sink {
        // Closing flushes what is still queued for the network.
        drop(probe);
        session.close().wait().map_err(|e| anyhow!("closing the Zenoh session: {e}"))?;
    }
    Ok(())
}

fn install_signal_flag(stop: Arc<AtomicBool>) -> Result<()> {
    // A tiny runtime-free handler thread: block on the signals with tokio's current-thread runtime.
    let runtime = asom_link::runtime(0)?;
    std::thread::Builder::new().name("signals".into()).spawn(move || {
        runtime.block_on(asom_link::wait_for_signal());
        stop.store(true, Ordering::SeqCst);
    })?;
    Ok(())
}

/// The streams `--source synthetic` sends, as a value: a load test rebuilds in its own
/// process the very frames the ingest sends, in the same order ([`SyntheticLoad::frames`]).
#[derive(Clone, Debug)]
pub struct SyntheticLoad {
    pub streams: usize,
    pub continuous: bool,
    /// Seed of the streams' subjects and actions (`--stream-seed`).
    pub stream_seed: u64,
    /// Added to every stream id (`--stream-base`).
    pub stream_base: u64,
    /// The synthetic actions' settings (`--data-seed`, `--subjects`, ...).
    pub synthetic: asom_data::select::SyntheticArgs,
}

impl SyntheticLoad {
    /// `streams` streams with every other setting at its flag's default.
    pub fn with_defaults(streams: usize, continuous: bool) -> Self {
        SyntheticLoad { streams, continuous, stream_seed: DEFAULT_STREAM_SEED, stream_base: 0, synthetic: Default::default() }
    }

    /// Every stream's feed, in the order the frames go out at `fps`.
    pub fn schedule(&self, fps: f64, source_id: u64) -> Result<Schedule> {
        anyhow::ensure!(self.streams >= 1 && self.streams <= 100_000, "--streams {}: give 1 to 100000", self.streams);
        let config = self.synthetic.config();
        let feeds: Vec<Box<dyn Feed + Send>> = (0..self.streams as u64)
            .map(|i| {
                // Subjects the demo model never trained on: ids past the training subjects.
                let subject = Subject::new(config.seed, config.subjects + 1 + (i % 1000) as u32);
                Box::new(SynthFeed {
                    config: config.clone(),
                    stream_id: self.stream_base + i,
                    rng: asom_model::rng::Rng::derive(self.stream_seed, i),
                    subject,
                    repetition: 0,
                    continuous: self.continuous,
                }) as Box<dyn Feed + Send>
            })
            .collect();
        Schedule::new(feeds, fps, &asom_model::JointLayout::kinect_v1(), source_id).map_err(Into::into)
    }

    /// The frames a run of `seconds` at `fps` sends, in send order, each with when it is due
    /// from the start (capture times left at 0: the ingest stamps them as it sends).
    pub fn frames(&self, fps: f64, seconds: f64) -> Result<Vec<(Duration, SkeletonFrame)>> {
        let mut schedule = self.schedule(fps, 0)?;
        let limit = Duration::from_secs_f64(seconds.max(0.0));
        let mut frames = Vec::new();
        while let Some(due) = schedule.next_due() {
            if due.at >= limit {
                break;
            }
            frames.push((due.at, due.frame));
        }
        Ok(frames)
    }
}

impl IngestArgs {
    fn synthetic_load(&self) -> SyntheticLoad {
        SyntheticLoad {
            streams: self.streams,
            continuous: self.continuous,
            stream_seed: self.stream_seed,
            stream_base: self.stream_base,
            synthetic: self.data.synthetic.clone(),
        }
    }
}

fn replay_schedule(args: &IngestArgs, source_id: u64) -> Result<Schedule> {
    anyhow::ensure!(args.concurrency >= 1, "--concurrency must be at least 1");
    let (_, test) = args.data.train_test()?;
    anyhow::ensure!(!test.sequences.is_empty(), "the split leaves no test sequence to replay");
    anyhow::ensure!(test.layout.joint_count() <= MAX_JOINTS, "layout {} has {} joints; a frame carries at most {MAX_JOINTS}", test.layout.name, test.layout.joint_count());
    let mut feeds: Vec<std::collections::VecDeque<Take>> = vec![Default::default(); args.concurrency.min(test.sequences.len())];
    let slots = feeds.len();
    for (index, s) in test.sequences.into_iter().enumerate() {
        feeds[index % slots].push_back(Take::sequence(args.stream_base + index as u64, s.sequence.frames, s.label as i32));
    }
    info!(sequences = feeds.iter().map(|f| f.len()).sum::<usize>(), streams = slots, "replaying the test split");
    let feeds = feeds.into_iter().map(|f| Box::new(ListFeed(f)) as Box<dyn Feed + Send>).collect();
    Schedule::new(feeds, args.fps, &test.layout, source_id).map_err(Into::into)
}

fn send_schedule(sink: &Sink, mut schedule: Schedule, args: &IngestArgs, stop: &AtomicBool) -> Result<u64> {
    let start = Instant::now();
    let mut pace = Pace::new(Duration::from_secs_f64(1.0 / args.fps.max(1e-3)));
    let limit = (args.source == SourceKind::Synthetic && args.duration > 0.0).then(|| Duration::from_secs_f64(args.duration));
    let mut sent = 0u64;
    let mut last_report = Instant::now();
    while let Some(due) = schedule.next_due() {
        if stop.load(Ordering::Relaxed) || limit.is_some_and(|l| due.at >= l) {
            break;
        }
        if !args.fast {
            let wait = pace.wait(due.at, start.elapsed());
            if !wait.is_zero() {
                std::thread::sleep(wait);
            }
        }
        let mut frame = due.frame;
        frame.capture_time_ns = now_ns();
        sink.send(&frame).with_context(|| format!("sending frame {} of stream {}", frame.sequence, frame.stream_id))?;
        sent += 1;
        if last_report.elapsed() >= Duration::from_secs(5) {
            last_report = Instant::now();
            info!(frames = sent, seconds = start.elapsed().as_secs_f64().round(), "sending");
        }
    }
    Ok(sent)
}

/// When a scheduled frame is sent. Behind by more than a frame period (the first
/// performances are generated on demand, or the machine stalled), the schedule moves on from
/// now instead of sending the missed frames in a burst: a camera cannot capture the past.
/// Below [`Pace::LEAST_SLACK`] a lag is caught up all the same: at rates of thousands of
/// frames a second a sleep overshoots the period by itself.
struct Pace {
    /// The lag caught up rather than skipped: a frame period, at least [`Pace::LEAST_SLACK`].
    slack: Duration,
    /// How far the schedule has moved on so far.
    shift: Duration,
}

impl Pace {
    const LEAST_SLACK: Duration = Duration::from_millis(5);

    fn new(period: Duration) -> Self {
        Pace { slack: period.max(Self::LEAST_SLACK), shift: Duration::ZERO }
    }

    /// How long to wait before sending a frame due `due` after the start, `elapsed` after it.
    fn wait(&mut self, due: Duration, elapsed: Duration) -> Duration {
        let lag = elapsed.saturating_sub(due + self.shift);
        if lag > self.slack {
            self.shift += lag;
        }
        (due + self.shift).saturating_sub(elapsed)
    }
}

/// The stdin line parser, knowing the `--layout` files and the `--classes-from` model's classes.
fn stdin_parser(args: &IngestArgs) -> Result<LineParser> {
    let layouts = args
        .layouts
        .iter()
        .map(|path| asom_data::layouts::resolve(&path.to_string_lossy(), None).with_context(|| format!("--layout {}", path.display())))
        .collect::<Result<Vec<_>>>()?;
    let classes = match &args.classes_from {
        Some(path) => Some(asom_model::Pipeline::load(path).with_context(|| format!("--classes-from {}", path.display()))?.class_names().to_vec()),
        None => None,
    };
    Ok(LineParser::new(layouts, classes))
}

fn send_stdin(sink: &Sink, mut parser: LineParser, paced: bool, source_id: u64, stop: &AtomicBool) -> Result<u64> {
    let mut pace = crate::jsonl::Pace::default();
    let mut started: Option<Instant> = None;
    let mut sent = 0u64;
    let mut rejected = 0u64;
    for (index, line) in std::io::stdin().lock().lines().enumerate() {
        if stop.load(Ordering::Relaxed) {
            break;
        }
        let line = line.context("reading stdin")?;
        if line.trim().is_empty() {
            continue;
        }
        match parser.parse(&line, index + 1, source_id, now_ns()) {
            Ok((mut frame, time_ns)) => {
                if let (true, Some(t)) = (paced, time_ns) {
                    let start = *started.get_or_insert_with(Instant::now);
                    if let Some(wait) = pace.wait(t, start.elapsed()) {
                        std::thread::sleep(wait);
                    }
                    frame.capture_time_ns = now_ns();
                }
                sink.send(&frame)?;
                sent += 1;
            }
            Err(e) => {
                rejected += 1;
                warn!(rejected, "{e}");
            }
        }
    }
    if rejected > 0 {
        warn!(rejected, sent, "stdin lines rejected");
    }
    Ok(sent)
}

#[cfg(test)]
mod tests {
    use super::Pace;
    use std::time::Duration;

    const MS: Duration = Duration::from_millis(1);

    #[test]
    fn on_time_frames_wait_for_their_moment_and_a_small_lag_is_caught_up() {
        let mut pace = Pace::new(33 * MS);
        assert_eq!(pace.wait(33 * MS, 10 * MS), 23 * MS);
        // 20 ms late, less than a frame: sent at once, the schedule keeps its times.
        assert_eq!(pace.wait(66 * MS, 86 * MS), Duration::ZERO);
        assert_eq!(pace.wait(99 * MS, 90 * MS), 9 * MS);
    }

    #[test]
    fn a_lag_past_a_frame_moves_the_schedule_on_instead_of_bursting() {
        let mut pace = Pace::new(33 * MS);
        // 300 ms behind at the first frame (a slow start): sent now ...
        assert_eq!(pace.wait(Duration::ZERO, 300 * MS), Duration::ZERO);
        // ... and the next frames keep their spacing from there, not all at once.
        assert_eq!(pace.wait(33 * MS, 301 * MS), 32 * MS);
        assert_eq!(pace.wait(66 * MS, 333 * MS), 33 * MS);
        // Frames due at the same moment (other streams of that tick) go together.
        assert_eq!(pace.wait(66 * MS, 366 * MS), Duration::ZERO);
    }

    /// At 100,000 frames a second a lag of a few periods (a sleep's overshoot) is caught up,
    /// so the rate holds; past a few milliseconds the schedule moves on.
    #[test]
    fn a_fast_schedule_catches_up_small_lags() {
        let us = Duration::from_micros(1);
        let mut pace = Pace::new(10 * us);
        assert_eq!(pace.wait(10 * us, 70 * us), Duration::ZERO);
        assert_eq!(pace.wait(80 * us, 75 * us), 5 * us, "no shift for a 60 us lag");
        assert_eq!(pace.wait(100 * us, 10 * MS), Duration::ZERO);
        assert_eq!(pace.wait(110 * us, 10 * MS), 10 * us, "moved on past 5 ms");
    }
}
