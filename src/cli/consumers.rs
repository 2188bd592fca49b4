//! `asom watch` and `asom record`: Zenoh consumers of the recognizer's predictions.
//!
//! Both decode by the sample's encoding (bincode by default, JSON if the recognizer was
//! started with `--encoding json`), count what does not decode instead of stopping, and follow
//! recognizers through their liveliness tokens.

use std::collections::{BTreeMap, BTreeSet};
use std::io::{IsTerminal, Write};
use std::path::PathBuf;
use std::time::{Duration, Instant};

use anyhow::{anyhow, Context, Result};
use asom_link::{decode_sample, KeyArgs, Role, ZenohArgs};
use asom_proto::{now_ns, Keys, Prediction, PredictionKind, SimulatedTrace};
use clap::Args;
use tracing::warn;
use zenoh::handlers::RingChannel;
use zenoh::sample::Sample;

/// When a consumer stops.
#[derive(Args, Clone, Debug)]
pub struct StopArgs {
    /// Stop after this many seconds (0: run until interrupted).
    #[arg(long, default_value_t = 0.0)]
    pub duration: f64,
    /// Stop after this many final recognitions.
    #[arg(long)]
    pub finals: Option<u64>,
    /// Stop when every recognizer seen so far has gone (its liveliness token withdrawn).
    #[arg(long)]
    pub exit_with_recognizer: bool,
}

#[derive(Args, Clone, Debug)]
pub struct WatchArgs {
    /// Redraw interval in milliseconds (the view updates at display rate, not per frame).
    #[arg(long, default_value_t = 250)]
    pub refresh_ms: u64,
    /// Rows of streams shown.
    #[arg(long, default_value_t = 20)]
    pub rows: usize,
    #[command(flatten)]
    pub stop: StopArgs,
    #[command(flatten)]
    pub keys: KeyArgs,
    #[command(flatten)]
    pub zenoh: ZenohArgs,
}

#[derive(Args, Clone, Debug)]
pub struct RecordArgs {
    /// JSON Lines file to write (default: stdout).
    #[arg(long, short, conflicts_with = "frames")]
    pub out: Option<PathBuf>,
    #[command(flatten)]
    pub frames: super::record_frames::FrameRecordArgs,
    /// Only final recognitions, not the per-frame predictions.
    #[arg(long)]
    pub finals_only: bool,
    /// Also record the simulated traces.
    #[arg(long)]
    pub traces: bool,
    #[command(flatten)]
    pub stop: StopArgs,
    #[command(flatten)]
    pub keys: KeyArgs,
    #[command(flatten)]
    pub zenoh: ZenohArgs,
}

/// Liveliness bookkeeping shared by both consumers.
#[derive(Default)]
struct Recognizers {
    alive: BTreeSet<String>,
    ever_seen: bool,
}

impl Recognizers {
    /// Returns (id, now alive) for a liveliness sample.
    fn update(&mut self, sample: &Sample) -> (String, bool) {
        let (id, alive) = asom_link::recognizer_token(sample);
        if alive {
            self.ever_seen = true;
            self.alive.insert(id.clone());
        } else {
            self.alive.remove(&id);
        }
        (id, alive)
    }

    fn all_gone(&self) -> bool {
        self.ever_seen && self.alive.is_empty()
    }
}

fn runtime() -> Result<tokio::runtime::Runtime> {
    Ok(asom_link::runtime(2)?)
}

fn deadline(stop: &StopArgs) -> Result<Option<Instant>> {
    anyhow::ensure!(stop.duration.is_finite() && stop.duration >= 0.0, "--duration {}: give seconds >= 0", stop.duration);
    Ok((stop.duration > 0.0).then(|| Instant::now() + Duration::from_secs_f64(stop.duration)))
}

async fn until(deadline: Option<Instant>) {
    match deadline {
        Some(d) => tokio::time::sleep_until(d.into()).await,
        None => std::future::pending().await,
    }
}

/// What `asom record` has written and counted so far: its output, the finals, the payloads
/// that did not decode, and every prediction's capture-to-consumer latency.
struct PredictionLog {
    out: Box<dyn Write + Send>,
    finals_only: bool,
    finals: u64,
    bad: u64,
    latencies_ms: Vec<f64>,
}

impl PredictionLog {
    /// Latencies kept at most (80 MB), so that a recorder left running does not grow forever.
    const LATENCIES_KEPT: usize = 10_000_000;

    fn create(path: Option<&PathBuf>, finals_only: bool) -> Result<Self> {
        let out: Box<dyn Write + Send> = match path {
            Some(path) => Box::new(std::io::BufWriter::new(
                std::fs::File::create(path).with_context(|| format!("creating {}", path.display()))?,
            )),
            None => Box::new(std::io::BufWriter::new(std::io::stdout())),
        };
        Ok(PredictionLog { out, finals_only, finals: 0, bad: 0, latencies_ms: Vec::new() })
    }

    /// One prediction sample: counted, timed, and written (finals flushed at once: they are
    /// what a reader of the file waits for).
    fn prediction(&mut self, sample: &Sample) -> Result<()> {
        let p = match decode_sample::<Prediction>(sample) {
            Ok(p) => p,
            Err(e) => {
                self.bad += 1;
                warn!(bad = self.bad, "undecodable prediction: {e}");
                return Ok(());
            }
        };
        let is_final = p.kind.is_final();
        if is_final {
            self.finals += 1;
        }
        if self.latencies_ms.len() < Self::LATENCIES_KEPT {
            self.latencies_ms.push(now_ns().saturating_sub(p.capture_time_ns) as f64 / 1e6);
        }
        if is_final || !self.finals_only {
            let mut v = serde_json::to_value(&p)?;
            v["consumer_time_ns"] = now_ns().into();
            writeln!(self.out, "{}", serde_json::json!({ "prediction": v }))?;
        }
        if is_final {
            self.out.flush()?;
        }
        Ok(())
    }

    fn trace(&mut self, sample: &Sample) -> Result<()> {
        match decode_sample::<SimulatedTrace>(sample) {
            Ok(t) => writeln!(self.out, "{}", serde_json::json!({ "trace": t }))?,
            Err(e) => {
                self.bad += 1;
                warn!(bad = self.bad, "undecodable trace: {e}");
            }
        }
        Ok(())
    }

    /// A recognizer came or went: written and flushed at once.
    fn recognizer(&mut self, id: &str, alive: bool) -> Result<()> {
        writeln!(self.out, "{}", serde_json::json!({ "recognizer": id, "alive": alive, "time_ns": now_ns() }))?;
        Ok(self.out.flush()?)
    }

    /// Flushes the output and prints the summary line (the load benchmark reads it).
    fn finish(mut self) -> Result<()> {
        self.out.flush()?;
        if self.bad > 0 {
            eprintln!("record: {} payloads did not decode", self.bad);
        }
        let q = asom_experiments::measure::percentiles(&mut self.latencies_ms)
            .unwrap_or(asom_experiments::measure::Percentiles::NAN);
        eprintln!(
            "{}",
            serde_json::json!({
                "record_summary": {
                    "predictions": self.latencies_ms.len(), "finals": self.finals, "undecodable": self.bad,
                    "latency_ms": q
                }
            })
        );
        Ok(())
    }
}

pub fn record(args: &RecordArgs) -> Result<()> {
    let deadline = deadline(&args.stop)?;
    if let Some(path) = &args.frames.frames {
        return super::record_frames::record(&args.frames, path, &args.keys, &args.zenoh, deadline);
    }
    let keys = args.keys.keys()?;
    let mut log = PredictionLog::create(args.out.as_ref(), args.finals_only)?;
    let rt = runtime()?;
    rt.block_on(async {
        let session = zenoh::open(args.zenoh.config(Role::Client)?).await.map_err(|e| anyhow!("opening Zenoh: {e}"))?;
        // A deep FIFO: a recorder should keep everything; the recognizer drops rather than waits
        // if we still fall behind.
        let predictions = session
            .declare_subscriber(keys.all_predictions())
            .with(zenoh::handlers::FifoChannel::new(65_536))
            .await
            .map_err(|e| anyhow!("subscribing to predictions: {e}"))?;
        let traces = session
            .declare_subscriber(if args.traces { keys.all_traces() } else { format!("{}/none-wanted", keys.prefix()) })
            .with(zenoh::handlers::FifoChannel::new(65_536))
            .await
            .map_err(|e| anyhow!("subscribing to traces: {e}"))?;
        let alive = asom_link::follow_recognizers(&session, &keys).await?;
        let mut recognizers = Recognizers::default();
        loop {
            tokio::select! {
                s = predictions.recv_async() => {
                    let Ok(sample) = s else { break };
                    log.prediction(&sample)?;
                    if args.stop.finals.is_some_and(|n| log.finals >= n) { break; }
                }
                s = traces.recv_async() => {
                    let Ok(sample) = s else { break };
                    log.trace(&sample)?;
                }
                s = alive.recv_async() => {
                    let Ok(sample) = s else { break };
                    let (id, up) = recognizers.update(&sample);
                    log.recognizer(&id, up)?;
                    if args.stop.exit_with_recognizer && recognizers.all_gone() {
                        // Let predictions already on the way land.
                        let grace = tokio::time::sleep(Duration::from_millis(300));
                        tokio::pin!(grace);
                        loop {
                            tokio::select! {
                                s = predictions.recv_async() => {
                                    let Ok(sample) = s else { break };
                                    log.prediction(&sample)?;
                                }
                                _ = &mut grace => break,
                            }
                        }
                        break;
                    }
                }
                _ = until(deadline) => break,
                _ = tokio::signal::ctrl_c() => break,
            }
        }
        log.finish()?;
        session.close().await.map_err(|e| anyhow!("closing Zenoh: {e}"))?;
        Ok::<(), anyhow::Error>(())
    })
}

/// What the watch view knows of one stream.
struct StreamView {
    last: Prediction,
    updated: Instant,
}

#[derive(Default)]
struct WatchState {
    streams: BTreeMap<u64, StreamView>,
    /// Class names from a recognizer's status, for naming the ground truth.
    classes: Vec<String>,
    /// Whether that recognizer's confidences are calibrated probabilities (shown as %).
    probabilities: bool,
    finals: u64,
    /// Finals of sequences cut short (expired, source stopped, length cap): not scored.
    finals_cut: u64,
    finals_labelled: u64,
    finals_correct: u64,
    predictions: u64,
    undecodable: u64,
    latencies_ms: Vec<f64>,
    recognizers: Recognizers,
    events: Vec<String>,
    /// Per stream, the open action segment of a continuous stream.
    segments: BTreeMap<u64, OpenSegment>,
}

/// An action segment of a continuous stream as the watch follows it: its id and the
/// (asserted action, truth) of each answer inside it so far.
type OpenSegment = (u64, Vec<(Option<u32>, i32)>);

impl WatchState {
    fn take(&mut self, p: Prediction) {
        self.predictions += 1;
        let latency = now_ns().saturating_sub(p.capture_time_ns) as f64 / 1e6;
        if self.latencies_ms.len() < 1_000_000 {
            self.latencies_ms.push(latency);
        }
        match p.kind {
            PredictionKind::Partial if p.segment_id != 0 && p.state != asom_proto::ActivityState::NoAction => {
                let entry = self.segments.entry(p.stream_id).or_insert((p.segment_id, Vec::new()));
                if entry.0 != p.segment_id {
                    *entry = (p.segment_id, Vec::new());
                }
                if entry.1.len() < 100_000 {
                    let asserted = (p.state == asom_proto::ActivityState::Action).then_some(p.action);
                    entry.1.push((asserted, p.true_label));
                }
            }
            kind if kind.is_final() => {
                self.segments.remove(&p.stream_id);
            }
            _ => {}
        }
        if p.kind.is_final() {
            self.finals += 1;
            if p.kind == PredictionKind::FinalSegment {
                // An action found in a continuous stream: scored by `first_right`, not here.
            } else if p.kind != PredictionKind::FinalEnd {
                self.finals_cut += 1;
            } else if p.true_label >= 0 {
                self.finals_labelled += 1;
                if p.true_label as u32 == p.action {
                    self.finals_correct += 1;
                }
            }
        }
        self.streams.insert(p.stream_id, StreamView { last: p, updated: Instant::now() });
    }


    fn summary(&self) -> String {
        let accuracy = if self.finals_labelled > 0 {
            format!(
                ", {:.1} % correct of {} complete labelled sequences",
                100.0 * self.finals_correct as f64 / self.finals_labelled as f64,
                self.finals_labelled
            )
        } else {
            String::new()
        };
        let latency = asom_experiments::measure::percentiles(&mut self.latencies_ms.clone()).unwrap_or(asom_experiments::measure::Percentiles::NAN);
        let cut = if self.finals_cut > 0 { format!(" ({} cut short)", self.finals_cut) } else { String::new() };
        format!(
            "{} predictions, {} final recognitions{cut}{accuracy}; latency capture->here p50 {:.2} ms, p99 {:.2} ms; recognizers alive: {}{}",
            self.predictions,
            self.finals,
            latency.p50,
            latency.p99,
            if self.recognizers.alive.is_empty() { "none".to_string() } else { self.recognizers.alive.iter().cloned().collect::<Vec<_>>().join(", ") },
            if self.undecodable > 0 { format!("; {} undecodable", self.undecodable) } else { String::new() },
        )
    }

    fn class_name(&self, label: i32) -> String {
        self.classes.get(label as usize).cloned().unwrap_or_else(|| format!("#{label}"))
    }

    /// One line for a final recognition (the plain-text view).
    fn final_line(&self, p: &Prediction) -> String {
        let mut truth = if p.true_label >= 0 { format!(" (truth: {})", self.class_name(p.true_label)) } else { String::new() };
        let how = match p.kind {
            PredictionKind::FinalEnd => String::new(),
            PredictionKind::FinalExpired => ", stream went idle".into(),
            PredictionKind::FinalSourceStopped => ", capture stopped".into(),
            PredictionKind::FinalLengthCap => ", length cap".into(),
            PredictionKind::Partial => ", partial".into(),
            PredictionKind::FinalSegment if p.state == asom_proto::ActivityState::NoAction => {
                format!(", the movement from frame {} was no action", p.segment_onset_sequence)
            }
            PredictionKind::FinalSegment => {
                let right = self.first_right(p);
                // A segment's truth is what most of its frames are (the final's own frame may
                // already belong to the next action); `first_right` names it when it can.
                if !right.is_empty() {
                    truth.clear();
                }
                format!(", an action found from frame {}{right}", p.segment_onset_sequence)
            }
        };
        let sure = if self.probabilities && p.state != asom_proto::ActivityState::NoAction { format!(" ({:.0} % sure)", 100.0 * p.confidence) } else { String::new() };
        format!("stream {:>4}: {}{sure} after {} frames{how}{truth}", p.stream_id, shown_action(p), p.frames_observed)
    }

    /// When the answers inside an action segment became right and stayed right, as a share of
    /// the answers given in it (the truth: what most of its frames say they are).
    fn first_right(&self, p: &Prediction) -> String {
        let Some((id, answers)) = self.segments.get(&p.stream_id) else { return String::new() };
        if *id != p.segment_id || answers.is_empty() {
            return String::new();
        }
        let mut counts: BTreeMap<i32, usize> = BTreeMap::new();
        for (_, truth) in answers.iter().filter(|a| a.1 >= 0) {
            *counts.entry(*truth).or_default() += 1;
        }
        let Some((&truth, _)) = counts.iter().max_by_key(|(_, n)| **n) else { return String::new() };
        let right = |a: &(Option<u32>, i32)| a.0 == Some(truth as u32);
        let stays_right_from = answers.iter().rposition(|a| !right(a)).map_or(0, |k| k + 1);
        if stays_right_from == answers.len() {
            format!(", never right (truth: {})", self.class_name(truth))
        } else {
            format!(", right from {:.0} % of it on (truth: {})", 100.0 * (stays_right_from + 1) as f64 / answers.len() as f64, self.class_name(truth))
        }
    }

    fn render(&self, rows: usize) -> String {
        let mut s = String::new();
        s.push_str("\x1b[2J\x1b[Hasom watch: live intended-action predictions\n\n");
        let sure = if self.probabilities { "sure" } else { "margin" };
        s.push_str(&format!("{:>8}  {:<16} {:>6} {:>9} {:>7}  {:<10} {:<16}\n", "stream", "predicted", sure, "observed", "ahead", "kind", "truth"));
        let mut recent: Vec<&StreamView> = self.streams.values().collect();
        recent.sort_by_key(|v| std::cmp::Reverse(v.updated));
        for v in recent.into_iter().take(rows) {
            let p = &v.last;
            // The confidence: a calibrated model's probability of being right, or the margin.
            let sure = match (p.state, self.probabilities) {
                (asom_proto::ActivityState::NoAction, _) => String::new(),
                (_, true) => format!("{:.0} %", 100.0 * p.confidence),
                (_, false) => format!("{:.3}", p.confidence),
            };
            let kind = if p.kind.is_final() { "final" } else { "partial" };
            let truth = if p.true_label >= 0 {
                if p.true_label as u32 == p.action { "ok".to_string() } else { format!("was {}", self.class_name(p.true_label)) }
            } else {
                String::new()
            };
            s.push_str(&format!(
                "{:>8}  {:<16} {:>6} {:>9} {:>7}  {:<10} {:<16}\n",
                p.stream_id, shown_action(p), sure, p.frames_observed, p.frames_simulated, kind, truth
            ));
        }
        s.push_str(&format!("\n{}\n", self.summary()));
        for e in self.events.iter().rev().take(4) {
            s.push_str(&format!("  {e}\n"));
        }
        s
    }
}

/// The model of a recognizer, from its status queryable.
async fn query_model(session: &zenoh::Session, keys: &Keys, id: &str) -> Option<asom_proto::ModelInfo> {
    let replies = asom_link::query_status(session, keys, Duration::from_secs(2)).await.ok()?;
    let status = replies.statuses.into_iter().find(|s| s.recognizer_id == id)?;
    Some(status.model)
}

pub fn watch(args: &WatchArgs) -> Result<()> {
    let keys: Keys = args.keys.keys()?;
    let deadline = deadline(&args.stop)?;
    let terminal = std::io::stdout().is_terminal();
    let refresh = Duration::from_millis(args.refresh_ms.clamp(20, 10_000));
    let rt = runtime()?;
    rt.block_on(async {
        let session = zenoh::open(args.zenoh.config(Role::Client)?).await.map_err(|e| anyhow!("opening Zenoh: {e}"))?;
        // A ring: when the view falls behind it keeps the newest predictions, never blocks.
        let predictions = session
            .declare_subscriber(keys.all_predictions())
            .with(RingChannel::new(8192))
            .await
            .map_err(|e| anyhow!("subscribing to predictions: {e}"))?;
        let alive = asom_link::follow_recognizers(&session, &keys).await?;
        let mut state = WatchState::default();
        let mut tick = tokio::time::interval(refresh);
        let mut last_line = Instant::now();
        let mut exit_at: Option<Instant> = None;
        loop {
            tokio::select! {
                s = predictions.recv_async() => {
                    let Ok(sample) = s else { break };
                    match decode_sample::<Prediction>(&sample) {
                        Ok(p) => {
                            if !terminal && p.kind.is_final() {
                                println!("{}", state.final_line(&p));
                            }
                            state.take(p);
                        }
                        Err(e) => { state.undecodable += 1; warn!("undecodable prediction: {e}"); }
                    }
                    if args.stop.finals.is_some_and(|n| state.finals >= n) { break; }
                }
                s = alive.recv_async() => {
                    let Ok(sample) = s else { break };
                    let (id, up) = state.recognizers.update(&sample);
                    if up && state.classes.is_empty() {
                        if let Some(model) = query_model(&session, &keys, &id).await {
                            state.probabilities = model.confidence == "probability";
                            state.classes = model.classes;
                        }
                    }
                    let event = format!("recognizer {id} {}", if up { "is up" } else { "went away" });
                    if !terminal { println!("{event}"); }
                    state.events.push(event);
                    if args.stop.exit_with_recognizer && state.recognizers.all_gone() {
                        exit_at = Some(Instant::now() + Duration::from_millis(300));
                    }
                }
                _ = tick.tick() => {
                    if terminal {
                        print!("{}", state.render(args.rows));
                        std::io::stdout().flush()?;
                    } else if last_line.elapsed() >= Duration::from_secs(2) {
                        last_line = Instant::now();
                        println!("{}", state.summary());
                    }
                    if exit_at.is_some_and(|t| Instant::now() >= t) { break; }
                }
                _ = until(deadline) => break,
                _ = tokio::signal::ctrl_c() => break,
            }
        }
        if terminal {
            print!("{}", state.render(args.rows));
        }
        println!("watch: {}", state.summary());
        session.close().await.map_err(|e| anyhow!("closing Zenoh: {e}"))?;
        Ok::<(), anyhow::Error>(())
    })
}

#[derive(Args, Clone, Debug)]
pub struct StatusArgs {
    /// Seconds to wait for answers.
    #[arg(long, default_value_t = 3.0)]
    pub timeout: f64,
    #[command(flatten)]
    pub keys: KeyArgs,
    #[command(flatten)]
    pub zenoh: ZenohArgs,
}

/// Asks every recognizer's status queryable; prints a JSON array of their answers.
pub fn status(args: &StatusArgs) -> Result<()> {
    anyhow::ensure!(args.timeout.is_finite() && args.timeout > 0.0, "--timeout {}: give seconds > 0", args.timeout);
    let keys = args.keys.keys()?;
    let rt = runtime()?;
    let answers = rt.block_on(async {
        let session = zenoh::open(args.zenoh.config(Role::Client)?).await.map_err(|e| anyhow!("opening Zenoh: {e}"))?;
        let until = Instant::now() + Duration::from_secs_f64(args.timeout);
        // A query reaches the queryables this session knows of: give the routing a moment to
        // learn them all, or a freshly opened session hears only the nearest recognizer.
        tokio::time::sleep(Duration::from_millis(300).min(until.saturating_duration_since(Instant::now()))).await;
        let mut answers = Vec::new();
        // A freshly opened peer may not have met the recognizer yet: ask until someone answers.
        while answers.is_empty() && Instant::now() < until {
            let wait = until.saturating_duration_since(Instant::now()).min(Duration::from_secs(1));
            let replies = asom_link::query_status(&session, &keys, wait).await?;
            for bad in &replies.bad {
                warn!("undecodable status: {bad}");
            }
            answers = replies.statuses;
            if answers.is_empty() {
                tokio::time::sleep(Duration::from_millis(100)).await;
            }
        }
        session.close().await.map_err(|e| anyhow!("closing Zenoh: {e}"))?;
        Ok::<_, anyhow::Error>(answers)
    })?;
    anyhow::ensure!(!answers.is_empty(), "no recognizer answered on {} within {} s", keys.all_recognizer_status(), args.timeout);
    super::print_json(&answers)
}

/// The action a prediction names, or what the stream is doing when it names none.
fn shown_action(p: &Prediction) -> String {
    match p.state {
        asom_proto::ActivityState::Action => p.action_name.clone(),
        asom_proto::ActivityState::Unknown => format!("unknown ({}?)", p.action_name),
        asom_proto::ActivityState::NoAction => "no action".into(),
    }
}
