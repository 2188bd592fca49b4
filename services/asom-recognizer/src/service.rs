//! The daemon: transports around an [`Engine`].
//!
//! Threads: the receive thread owns the iceoryx2 ports (they are not `Send`), sleeps until a
//! publisher notifies the wake-up service (or a few milliseconds pass, for publishers that do
//! not), drains shared memory and hands each frame to the worker that owns its stream
//! (stream id modulo the worker count) through the worker's [`WorkQueue`], where streams take
//! turns and a flooding stream is shed ([`crate::receive`]: also how far the input has been
//! read, which idle expiry and a source's stop wait for). Frames that come over Zenoh go to
//! their worker from the subscriber's callback. Each worker runs an [`Engine`] and publishes
//! its outputs at once with Zenoh's `put` (congestion control: drop, so a slow consumer cannot
//! hold the recognizer back); traces only while someone subscribes to them. A small tokio
//! runtime serves the status, postures and swap-model queryables, receives Zenoh frames and
//! waits for SIGINT / SIGTERM (stop) and SIGHUP (reload the model file). A new model goes to
//! every worker in its queue, in order with the frames ([`crate::swap`]).

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, RwLock};
use std::time::{Duration, Instant};

use anyhow::{anyhow, Context, Result};
use asom_link::{IceoryxArgs, KeyArgs, Role, ZenohArgs};
use asom_model::Pipeline;
use asom_proto::{
    encode, now_ns, Keys, ModelInfo, ModelSwap, PredictionKind, RecognizerStatus, SkeletonFrame, WireFormat,
};
use tracing::{debug, info, warn};
use zenoh::bytes::Encoding;
use zenoh::qos::{CongestionControl, Priority};
use zenoh::Wait;

use crate::engine::{Engine, EngineConfig, Output};
use crate::queue::{Control, Input, WorkQueue};
use crate::postures::PostureShelf;
use crate::receive::{receive_loop, Handoff, ReadClock};
use crate::swap::SwappableEngine;

/// Everything `asom recognizer` / `asom-recognizer` can be told.
#[derive(Clone, Debug)]
#[cfg_attr(feature = "cli", derive(clap::Args))]
pub struct RecognizerArgs {
    /// The model file to serve (from `asom train`).
    #[cfg_attr(feature = "cli", arg(long, short))]
    pub model: PathBuf,
    /// This recognizer's name in keys (one key chunk). Default: r<pid>.
    #[cfg_attr(feature = "cli", arg(long))]
    pub id: Option<String>,
    /// Publish a prediction every k frames of a stream (final recognitions always).
    #[cfg_attr(feature = "cli", arg(long, default_value_t = 1))]
    pub predict_every: u32,
    /// Frames an action lasts: predictions simulate up to here. Default: the model's mean
    /// training sequence length.
    #[cfg_attr(feature = "cli", arg(long))]
    pub horizon: Option<u32>,
    /// Seconds without a frame after which a stream is recognised and forgotten. Counted
    /// only while none of its frames waits unread (behind a flood in shared memory, up to
    /// 10 s more).
    #[cfg_attr(feature = "cli", arg(long, default_value_t = 2.0))]
    pub idle_timeout: f64,
    /// Include the A-SOM activity map in every trace.
    #[cfg_attr(feature = "cli", arg(long))]
    pub trace_activity: bool,
    /// At most this many live streams.
    #[cfg_attr(feature = "cli", arg(long, default_value_t = 4096))]
    pub max_streams: usize,
    /// A sequence without an END is recognised after this many frames and restarted.
    #[cfg_attr(feature = "cli", arg(long, default_value_t = 3000))]
    pub max_sequence_frames: u32,
    /// A TOML file with a [segment] table changing the model's continuous-stream settings
    /// (e.g. `onset = 0.7`, chosen with `asom eval --continuous --segment-config`).
    #[cfg_attr(feature = "cli", arg(long, value_name = "FILE"))]
    pub segment_config: Option<PathBuf>,
    /// Also read frames of this layout (a built-in name or a layout file), mapping its joints
    /// onto the model's by name; joints it lacks are stood in for (docs/wire-format.md).
    /// Repeatable. Without it: the model's layout, and the built-in layouts that have all of
    /// its joints (e.g. kinect-v1-sdk for a model of MSR Action3D's kinect-v1).
    #[cfg_attr(feature = "cli", arg(long = "accept-layout", value_name = "NAME|FILE"))]
    pub accept_layouts: Vec<String>,
    /// Joints sent with a confidence below this are not read as measured: each takes its last
    /// confident position, moved with the body since (docs/wire-format.md). 0: all are read.
    #[cfg_attr(feature = "cli", arg(long, default_value_t = 0.0))]
    pub min_confidence: f32,
    /// Read a stream without START / END marks as one growing sequence (cut by
    /// --max-sequence-frames) instead of finding the actions in it (continuous streams:
    /// segments, "no action" between them, "unknown" for an action the model cannot tell).
    #[cfg_attr(feature = "cli", arg(long))]
    pub no_segmentation: bool,
    /// Also take frames from Zenoh (`<prefix>/frames/<stream>`), for capture on other machines.
    #[cfg_attr(feature = "cli", arg(long))]
    pub zenoh_frames: bool,
    /// Key expressions of the Zenoh frames to take (repeatable; default `<prefix>/frames/*`):
    /// a static share of the streams, e.g. one capture site's.
    #[cfg_attr(feature = "cli", arg(long = "frames-key"))]
    pub frames_keys: Vec<String>,
    /// Share the streams with the other recognizers under this prefix: each stream is served
    /// by exactly one live recognizer, and moves to a survivor when its recognizer goes.
    #[cfg_attr(feature = "cli", arg(long))]
    pub share_with_peers: bool,
    /// Do not open iceoryx2 (Zenoh frames only).
    #[cfg_attr(feature = "cli", arg(long))]
    pub no_iceoryx: bool,
    /// Engine threads; streams are shared among them by id (0: one per core).
    #[cfg_attr(feature = "cli", arg(long, default_value_t = 0))]
    pub workers: usize,
    /// Skip the partial prediction of a frame that waited longer than this since it was
    /// received (the recognizer is behind: a burst of new streams, many actions at once): it
    /// is still read, finals are unchanged, and a consumer gets fresh partials rather than
    /// late ones (counted as `partials_shed`). 0: never skip, every frame answered as
    /// `asom eval` answers it (but the frames a flooding stream had queued when it was shed:
    /// they get none either way, docs/deploy.md "Limits that hold").
    #[cfg_attr(feature = "cli", arg(long, default_value_t = 0.0, value_name = "MS"))]
    pub shed_partials_after_ms: f64,
    /// Encoding of predictions and traces: bincode (docs/wire-format.md) or json.
    #[cfg_attr(feature = "cli", arg(long, default_value = "bincode"))]
    pub encoding: WireFormat,
    #[cfg_attr(feature = "cli", command(flatten))]
    pub keys: KeyArgs,
    #[cfg_attr(feature = "cli", command(flatten))]
    pub zenoh: ZenohArgs,
    #[cfg_attr(feature = "cli", command(flatten))]
    pub iceoryx: IceoryxArgs,
}

impl RecognizerArgs {
    pub fn engine_config(&self) -> Result<EngineConfig> {
        anyhow::ensure!(
            self.idle_timeout.is_finite() && self.idle_timeout > 0.0 && self.idle_timeout < 86_400.0,
            "--idle-timeout {}: give seconds in (0, 86400)",
            self.idle_timeout
        );
        anyhow::ensure!((0.0..=1.0).contains(&self.min_confidence), "--min-confidence {}: give a confidence in [0, 1]", self.min_confidence);
        anyhow::ensure!(
            self.shed_partials_after_ms.is_finite() && (0.0..=60_000.0).contains(&self.shed_partials_after_ms),
            "--shed-partials-after-ms {}: give milliseconds in [0, 60000] (0: never)",
            self.shed_partials_after_ms
        );
        Ok(EngineConfig {
            min_confidence: self.min_confidence,
            predict_every: self.predict_every,
            horizon_frames: self.horizon,
            idle_timeout: Duration::from_secs_f64(self.idle_timeout),
            trace_activity: self.trace_activity,
            max_streams: self.max_streams,
            max_sequence_frames: self.max_sequence_frames,
            segment_unmarked: !self.no_segmentation,
            accept_layouts: self
                .accept_layouts
                .iter()
                .map(|spec| asom_data::layouts::resolve(spec, None).with_context(|| format!("--accept-layout {spec}")))
                .collect::<Result<_>>()?,
        })
    }
}

/// How often idle streams are expired and the status snapshot refreshed.
const HOUSEKEEPING: Duration = Duration::from_millis(100);

pub fn run(args: RecognizerArgs) -> Result<()> {
    let (model, model_id) = load_model(&ModelSource::File(args.model.clone()), args.segment_config.as_deref())?;
    let keys = args.keys.keys()?;
    let id = args.id.clone().unwrap_or_else(|| format!("r{}", std::process::id()));
    Keys::check_id(&id)?;
    let model = Arc::new(model);
    let (engines, engine_config) = engines(&args, &model, model_id)?;
    let info = engines[0].model_info().clone();
    let iceoryx_config = if args.no_iceoryx { None } else { Some(args.iceoryx.config()?) };
    anyhow::ensure!(iceoryx_config.is_some() || args.zenoh_frames, "with --no-iceoryx, pass --zenoh-frames: there would be no input");

    let runtime = asom_link::runtime(2)?;
    let session = zenoh::open(args.zenoh.config(Role::Server)?).wait().map_err(|e| anyhow!("opening the Zenoh session: {e}"))?;
    let board = Arc::new(StatusBoard::new(&id, info.clone(), engines.len()));
    let stop = Arc::new(AtomicBool::new(false));
    declare_status(&runtime, &session, &keys, &id, board.clone())?;
    let postures = Arc::new(PostureShelf::new(&keys, args.encoding));
    postures.add(&model, model_id);
    crate::postures::declare(&runtime, &session, &keys, postures.clone())?;
    let membership = Arc::new(RwLock::new(crate::share::Membership::new(&id)));
    let _peers = if args.share_with_peers { Some(follow_peers(&session, &keys, membership.clone())?) } else { None };
    let (handoff, worker_inputs) = Handoff::new(engines.len(), args.share_with_peers.then(|| membership.clone()), iceoryx_config.is_some());
    let _frame_subscribers = subscribe_zenoh_frames(&args, &session, &keys, &board, &handoff)?;
    let stop_on_signal = stop.clone();
    runtime.spawn(async move {
        asom_link::wait_for_signal().await;
        info!("signal received, shutting down");
        stop_on_signal.store(true, Ordering::SeqCst);
    });
    let swapper = Arc::new(Swapper::new(&args, engine_config, handoff.clone(), board.clone(), postures, &session, &keys, &id, info.clone())?);
    declare_swap(&runtime, &session, &keys, &id, swapper.clone())?;
    reload_on_hangup(&runtime, swapper)?;
    let token = session
        .liveliness()
        .declare_token(keys.recognizer_alive(&id))
        .wait()
        .map_err(|e| anyhow!("declaring the liveliness token: {e}"))?;
    info!(
        recognizer = %id,
        model = %args.model.display(),
        model_id = format!("{model_id:#x}"),
        classes = info.classes.len(),
        horizon = info.horizon_frames,
        members = info.members,
        iceoryx = iceoryx_config.is_some(),
        workers = engines.len(),
        zenoh_frames = args.zenoh_frames,
        "recognizer ready"
    );

    let publisher = Publisher::new(&session, &keys, args.encoding, &board)?;
    let inputs = Inputs { iceoryx: iceoryx_config.as_ref(), keys: &keys, node_name: format!("asom-recognizer-{id}"), handoff };
    let late_after_ns = (args.shed_partials_after_ms > 0.0).then_some((args.shed_partials_after_ms * 1e6) as u64);
    let result = serve(engines, worker_inputs, inputs, &publisher, &board, &stop, late_after_ns);
    drop(token);
    session.close().wait().map_err(|e| anyhow!("closing the Zenoh session: {e}"))?;
    let counters = board.snapshot().counters;
    info!(
        frames = counters.frames_accepted,
        rejected = counters.frames_rejected.values().sum::<u64>(),
        predictions = counters.predictions_published,
        finals = counters.finals_published,
        "recognizer stopped"
    );
    result
}

/// The engine threads `--workers N` gives: N, or one per core for 0, at most 64.
pub fn worker_count(requested: usize) -> usize {
    match requested {
        0 => std::thread::available_parallelism().map_or(1, |n| n.get()),
        n => n,
    }
    .clamp(1, 64)
}

/// Where a model comes from: a file (at start, on SIGHUP, on an empty swap query), or the
/// bytes of one sent with a swap query.
enum ModelSource {
    File(PathBuf),
    Bytes(Vec<u8>),
}

/// Loads a model, with the `--segment-config` changes applied, and its wire id.
fn load_model(source: &ModelSource, segment_config: Option<&Path>) -> Result<(Pipeline, u64)> {
    let (model, model_id) = match source {
        ModelSource::File(path) => Pipeline::load_with_id(path).with_context(|| format!("loading the model {}", path.display()))?,
        ModelSource::Bytes(bytes) => (
            Pipeline::from_bytes(bytes).context("reading the model file sent with the query")?,
            asom_model::model_file::model_id(bytes),
        ),
    };
    let Some(path) = segment_config else { return Ok((model, model_id)) };
    let text = std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    Ok((model.with_segment_overrides(&text).with_context(|| format!("in {}", path.display()))?, model_id))
}

/// One engine per worker thread (`--workers`, 0: one per core), the stream limit shared;
/// and the settings each was made with (a swapped-in model gets the same).
fn engines(args: &RecognizerArgs, model: &Arc<Pipeline>, model_id: u64) -> Result<(Vec<SwappableEngine>, EngineConfig)> {
    let workers = worker_count(args.workers);
    let mut config = args.engine_config()?;
    config.max_streams = config.max_streams.div_ceil(workers);
    let engine = Engine::new(model, model_id, config.clone()).context("the model cannot be served")?;
    info!(layouts = engine.readable_layouts().join(", "), "frames of these layouts are read");
    let engines = (0..workers)
        .map(|_| SwappableEngine::new(model.clone(), model_id, config.clone()))
        .collect::<Result<Vec<_>, _>>()
        .context("the model cannot be served")?;
    Ok((engines, config))
}

/// Takes new models while the recognizer serves: loads and checks one, hands it to every
/// worker, and says so on the status and with a new model token. One swap at a time; a
/// model that does not load or cannot serve changes nothing.
struct Swapper {
    model_path: PathBuf,
    segment_config: Option<PathBuf>,
    config: EngineConfig,
    handoff: Handoff,
    board: Arc<StatusBoard>,
    postures: Arc<PostureShelf>,
    session: zenoh::Session,
    keys: Keys,
    id: String,
    /// The model served now and its liveliness token.
    serving: Mutex<(ModelInfo, zenoh::liveliness::LivelinessToken)>,
}

impl Swapper {
    #[allow(clippy::too_many_arguments)]
    fn new(args: &RecognizerArgs, config: EngineConfig, handoff: Handoff, board: Arc<StatusBoard>, postures: Arc<PostureShelf>, session: &zenoh::Session, keys: &Keys, id: &str, info: ModelInfo) -> Result<Self> {
        let token = declare_model_token(session, keys, id, info.model_id)?;
        Ok(Swapper {
            model_path: args.model.clone(),
            segment_config: args.segment_config.clone(),
            config,
            handoff,
            board,
            postures,
            session: session.clone(),
            keys: keys.clone(),
            id: id.to_string(),
            serving: Mutex::new((info, token)),
        })
    }

    /// The model file the recognizer was started with, read again.
    fn own_file(&self) -> ModelSource {
        ModelSource::File(self.model_path.clone())
    }

    /// Swaps in the model from `source` (`via` names the request in the log), or says why not.
    fn swap(&self, source: ModelSource, via: &str) -> Result<ModelSwap> {
        let result = self.try_swap(source);
        match &result {
            Ok(swap) => {
                self.board.models_swapped.fetch_add(1, Ordering::Relaxed);
                info!(via, previous = format!("{:#x}", swap.previous_model_id), model_id = format!("{:#x}", swap.model.model_id), "model swapped: new sequences use it");
            }
            Err(e) => {
                self.board.model_swaps_refused.fetch_add(1, Ordering::Relaxed);
                warn!(via, "model swap refused, the old model serves on: {e:#}");
            }
        }
        result
    }

    fn try_swap(&self, source: ModelSource) -> Result<ModelSwap> {
        let mut serving = self.serving.lock().unwrap_or_else(|p| p.into_inner());
        let (model, model_id) = load_model(&source, self.segment_config.as_deref())?;
        let info = crate::swap::check_successor(&model, model_id, &self.config, &serving.0.layout)?;
        let model = Arc::new(model);
        // Before the first trace of the new model can go out.
        self.postures.add(&model, model_id);
        for worker in 0..self.handoff.workers.len() {
            anyhow::ensure!(self.handoff.control(worker, Control::Swap(model.clone(), model_id)), "the recognizer is shutting down");
        }
        self.board.set_model(info.clone());
        let token = declare_model_token(&self.session, &self.keys, &self.id, model_id)?;
        let previous = std::mem::replace(&mut *serving, (info.clone(), token));
        Ok(ModelSwap { recognizer_id: self.id.clone(), previous_model_id: previous.0.model_id, model: info })
    }
}

fn declare_model_token(session: &zenoh::Session, keys: &Keys, id: &str, model_id: u64) -> Result<zenoh::liveliness::LivelinessToken> {
    session
        .liveliness()
        .declare_token(keys.recognizer_model(id, model_id))
        .wait()
        .map_err(|e| anyhow!("declaring the model token: {e}"))
}

/// The swap-model queryable: a query's payload is a model file (none: reload `--model`);
/// the reply is a [`ModelSwap`] (JSON), or an error reply saying why the old model serves on.
fn declare_swap(runtime: &tokio::runtime::Runtime, session: &zenoh::Session, keys: &Keys, id: &str, swapper: Arc<Swapper>) -> Result<()> {
    let (key, id) = (keys.recognizer_swap(id), id.to_string());
    // One swap at a time; a few more may wait, the oldest dropped beyond (as for status).
    let queryable = session
        .declare_queryable(&key)
        .with(zenoh::handlers::RingChannel::new(4))
        .wait()
        .map_err(|e| anyhow!("declaring the swap-model queryable: {e}"))?;
    runtime.spawn(async move {
        while let Ok(query) = queryable.recv_async().await {
            let bytes = query.payload().map(|p| p.to_bytes().into_owned()).unwrap_or_default();
            let swapper = swapper.clone();
            let swapped = tokio::task::spawn_blocking(move || {
                let source = if bytes.is_empty() { swapper.own_file() } else { ModelSource::Bytes(bytes) };
                swapper.swap(source, "query")
            })
            .await;
            let replied = match swapped {
                Ok(Ok(swap)) => query.reply(key.clone(), encode(&swap, WireFormat::Json)).encoding(Encoding::APPLICATION_JSON).await,
                Ok(Err(e)) => query.reply_err(format!("recognizer {id}: {e:#}")).await,
                Err(e) => query.reply_err(format!("recognizer {id}: the swap failed: {e}")).await,
            };
            if let Err(e) = replied {
                debug!("swap-model reply failed: {e}");
            }
        }
    });
    Ok(())
}

/// SIGHUP: the `--model` file was replaced in place; read it again and swap it in.
fn reload_on_hangup(runtime: &tokio::runtime::Runtime, swapper: Arc<Swapper>) -> Result<()> {
    #[cfg(unix)]
    {
        use tokio::signal::unix::{signal, SignalKind};
        // Registered here, before "ready": from now on SIGHUP no longer ends the process.
        let mut hangups = {
            let _context = runtime.enter();
            signal(SignalKind::hangup()).context("listening for SIGHUP")?
        };
        runtime.spawn(async move {
            while hangups.recv().await.is_some() {
                let swapper = swapper.clone();
                // The outcome is logged and counted by the swap itself.
                let _ = tokio::task::spawn_blocking(move || swapper.swap(swapper.own_file(), "SIGHUP")).await;
            }
        });
    }
    #[cfg(not(unix))]
    let _ = (runtime, swapper);
    Ok(())
}

/// Status queries waiting to be answered at most: a flood of them drops the oldest (their
/// askers get no reply) instead of holding up Zenoh's receiving thread, which also brings
/// frames and swap queries.
const STATUS_QUERIES_WAITING: usize = 64;
/// A status answer is encoded again at most this often (or when a model swap changed it), so
/// that a flood of queries costs the replies, not a snapshot of every stream each.
const STATUS_REFRESH: Duration = Duration::from_millis(20);
/// Status answers a second at most (a dashboard asks once a second): beyond, queries are
/// dropped unanswered, so that a flood of them cannot take the recognizer's time and its
/// Zenoh links from the streams.
const STATUS_ANSWERS_PER_SECOND: f64 = 500.0;

/// A token bucket of one second's answers to a queryable: a flood of queries cannot take the
/// recognizer's time and its Zenoh links from the streams.
pub(crate) struct AnswerBudget {
    per_second: f64,
    allowance: f64,
    refilled: Instant,
}

impl AnswerBudget {
    pub(crate) fn new(per_second: f64) -> Self {
        AnswerBudget { per_second, allowance: per_second, refilled: Instant::now() }
    }

    /// Whether one more answer may go out now (and counts it).
    pub(crate) fn take(&mut self) -> bool {
        self.allowance = (self.allowance + self.refilled.elapsed().as_secs_f64() * self.per_second).min(self.per_second);
        self.refilled = Instant::now();
        if self.allowance < 1.0 {
            return false;
        }
        self.allowance -= 1.0;
        true
    }
}

/// The Zenoh encoding of payloads in `format` (the schema goes on with `with_schema`).
pub(crate) fn zenoh_encoding(format: WireFormat) -> Encoding {
    match format {
        WireFormat::Bincode => Encoding::APPLICATION_OCTET_STREAM,
        WireFormat::Json => Encoding::APPLICATION_JSON,
    }
}

/// The status queryable, answered from the board on the runtime.
fn declare_status(runtime: &tokio::runtime::Runtime, session: &zenoh::Session, keys: &Keys, id: &str, board: Arc<StatusBoard>) -> Result<()> {
    let queryable = session
        .declare_queryable(keys.recognizer_status(id))
        .with(zenoh::handlers::RingChannel::new(STATUS_QUERIES_WAITING))
        .wait()
        .map_err(|e| anyhow!("declaring the status queryable: {e}"))?;
    // Replies carry this recognizer's own key: under the query's wildcard key every
    // recognizer's answer would look alike and be consolidated into one.
    let status_key = keys.recognizer_status(id);
    runtime.spawn(async move {
        let mut answer: Option<(Instant, u64, zenoh::bytes::ZBytes)> = None;
        let mut budget = AnswerBudget::new(STATUS_ANSWERS_PER_SECOND);
        while let Ok(query) = queryable.recv_async().await {
            if !budget.take() {
                let dropped = board.status_queries_dropped.fetch_add(1, Ordering::Relaxed) + 1;
                if dropped.is_power_of_two() {
                    warn!(dropped, "status queries dropped unanswered: more than {STATUS_ANSWERS_PER_SECOND} a second");
                }
                continue;
            }
            let swaps = board.swaps();
            let body = match &answer {
                Some((at, seen, body)) if at.elapsed() < STATUS_REFRESH && *seen == swaps => body.clone(),
                _ => {
                    let body = zenoh::bytes::ZBytes::from(encode(&board.snapshot(), WireFormat::Json));
                    answer = Some((Instant::now(), swaps, body.clone()));
                    body
                }
            };
            if let Err(e) = query.reply(status_key.clone(), body).encoding(Encoding::APPLICATION_JSON).await {
                debug!("status reply failed: {e}");
            }
        }
    });
    Ok(())
}

type FrameSubscriber = zenoh::pubsub::Subscriber<()>;

/// With `--zenoh-frames`, subscribers to the frame keys whose callbacks hand each frame to
/// its worker without waiting: a full worker queue, or a flooding stream's share of it,
/// drops the frame, counted as shed.
fn subscribe_zenoh_frames(args: &RecognizerArgs, session: &zenoh::Session, keys: &Keys, board: &Arc<StatusBoard>, handoff: &Handoff) -> Result<Vec<FrameSubscriber>> {
    let mut subscribers = Vec::new();
    if args.zenoh_frames {
        let frame_keys = if args.frames_keys.is_empty() { vec![keys.all_frames()] } else { args.frames_keys.clone() };
        for key in frame_keys {
            let board = board.clone();
            let handoff = handoff.clone();
            let subscriber = session
                .declare_subscriber(key.clone())
                .callback(move |sample| {
                    let frame = match SkeletonFrame::from_bytes(&sample.payload().to_bytes()) {
                        Ok(frame) if !handoff.mine(frame.stream_id) => return,
                        Ok(frame) => frame,
                        Err(e) => {
                            debug!("Zenoh frame payload rejected: {e}");
                            board.bad_payloads.fetch_add(1, Ordering::Relaxed);
                            return;
                        }
                    };
                    // Not queued: counted by the queue (shed) or the worker has gone (shutdown).
                    handoff.offer(frame);
                })
                .wait()
                .map_err(|e| anyhow!("subscribing to frames on {key:?}: {e}"))?;
            subscribers.push(subscriber);
        }
    }
    Ok(subscribers)
}

/// Who else serves this namespace, from their liveliness tokens (history: the ones already up).
fn follow_peers(session: &zenoh::Session, keys: &Keys, membership: Arc<RwLock<crate::share::Membership>>) -> Result<FrameSubscriber> {
    session
        .liveliness()
        .declare_subscriber(keys.all_recognizers_alive())
        .history(true)
        .callback(move |sample| {
            let (peer, alive) = asom_link::recognizer_token(&sample);
            let mut m = membership.write().unwrap_or_else(|p| p.into_inner());
            m.update(&peer, alive);
            info!(peer, alive, members = m.members(), "recognizer membership changed");
        })
        .wait()
        .map_err(|e| anyhow!("following the other recognizers: {e}"))
}

/// Where the receive thread takes frames from.
struct Inputs<'a> {
    iceoryx: Option<&'a iceoryx2::config::Config>,
    keys: &'a Keys,
    node_name: String,
    handoff: Handoff,
}

/// The engine threads and the receive thread, until a signal stops them.
fn serve(
    engines: Vec<SwappableEngine>,
    worker_inputs: Vec<Arc<WorkQueue>>,
    inputs: Inputs<'_>,
    publisher: &Publisher<'_>,
    board: &StatusBoard,
    stop: &AtomicBool,
    late_after_ns: Option<u64>,
) -> Result<()> {
    std::thread::scope(|scope| {
        let mut handles = Vec::new();
        let clock = inputs.handoff.clock.clone();
        for (index, (engine, rx)) in engines.into_iter().zip(worker_inputs).enumerate() {
            let clock = clock.clone();
            handles.push(
                std::thread::Builder::new()
                    .name(format!("engine-{index}"))
                    .spawn_scoped(scope, move || worker_loop(engine, index, rx, &clock, publisher, board, late_after_ns))
                    .expect("spawning an engine thread"),
            );
        }
        let Inputs { iceoryx, keys, node_name, handoff } = inputs;
        let received = std::thread::Builder::new()
            .name("receive".into())
            .spawn_scoped(scope, move || {
                let result = receive_loop(&handoff, iceoryx, keys, &node_name, stop);
                // The Zenoh callbacks hold the queues open too: say so in order, after every
                // frame already handed over, so that nothing accepted is lost.
                for worker in 0..handoff.workers.len() {
                    handoff.control(worker, Control::Shutdown);
                }
                result
            })
            .expect("spawning the receive thread")
            .join()
            .map_err(|_| anyhow!("the receive thread panicked"))?;
        for h in handles {
            h.join().map_err(|_| anyhow!("an engine thread panicked"))?;
        }
        received
    })
}

/// The live status, assembled from every worker's last report when a query comes in.
pub(crate) struct StatusBoard {
    template: RecognizerStatus,
    /// The model served now (a swap replaces it).
    model: RwLock<ModelInfo>,
    started: Instant,
    shards: Vec<Mutex<(asom_proto::Counters, Vec<asom_proto::StreamStatus>)>>,
    /// Zenoh frame payloads that are no frame.
    bad_payloads: std::sync::atomic::AtomicU64,
    /// Status queries over the answers a second, dropped.
    status_queries_dropped: std::sync::atomic::AtomicU64,
    /// Traces put on Zenoh (the publishers count them; the engines do not know who listens).
    traces_published: std::sync::atomic::AtomicU64,
    models_swapped: std::sync::atomic::AtomicU64,
    model_swaps_refused: std::sync::atomic::AtomicU64,
}

impl StatusBoard {
    fn new(id: &str, model: asom_proto::ModelInfo, workers: usize) -> Self {
        StatusBoard {
            template: RecognizerStatus {
                recognizer_id: id.to_string(),
                version: env!("CARGO_PKG_VERSION").into(),
                uptime_ms: 0,
                model: model.clone(),
                counters: Default::default(),
                streams: Vec::new(),
            },
            model: RwLock::new(model),
            started: Instant::now(),
            shards: (0..workers).map(|_| Mutex::new(Default::default())).collect(),
            bad_payloads: Default::default(),
            status_queries_dropped: Default::default(),
            traces_published: Default::default(),
            models_swapped: Default::default(),
            model_swaps_refused: Default::default(),
        }
    }

    /// Swaps made and refused: a status encoded before a change is out of date.
    fn swaps(&self) -> u64 {
        self.models_swapped.load(Ordering::Relaxed) + self.model_swaps_refused.load(Ordering::Relaxed)
    }

    fn set_model(&self, model: ModelInfo) {
        *self.model.write().unwrap_or_else(|p| p.into_inner()) = model;
    }

    fn snapshot(&self) -> RecognizerStatus {
        let mut status = self.template.clone();
        status.uptime_ms = self.started.elapsed().as_millis() as u64;
        status.model = self.model.read().unwrap_or_else(|p| p.into_inner()).clone();
        for shard in &self.shards {
            let shard = shard.lock().unwrap_or_else(|p| p.into_inner());
            status.counters.add(&shard.0);
            status.streams.extend(shard.1.iter().cloned());
        }
        status.counters.payloads_rejected += self.bad_payloads.load(Ordering::Relaxed);
        status.counters.status_queries_dropped += self.status_queries_dropped.load(Ordering::Relaxed);
        status.counters.traces_published += self.traces_published.load(Ordering::Relaxed);
        status.counters.models_swapped += self.models_swapped.load(Ordering::Relaxed);
        status.counters.model_swaps_refused += self.model_swaps_refused.load(Ordering::Relaxed);
        status.streams.sort_by_key(|s| s.stream_id);
        status
    }
}

struct Publisher<'a> {
    session: &'a zenoh::Session,
    keys: &'a Keys,
    encoding: WireFormat,
    board: &'a StatusBoard,
    /// Whether any subscriber's key meets the trace keys: traces are encoded and put only
    /// then (most consumers want predictions alone; a trace is the larger message).
    traces_wanted: Arc<AtomicBool>,
    /// Declared on every trace key only for its matching status, kept for the listener's sake.
    _trace_watch: zenoh::pubsub::Publisher<'a>,
    _trace_matching: zenoh::matching::MatchingListener<()>,
}

impl<'a> Publisher<'a> {
    fn new(session: &'a zenoh::Session, keys: &'a Keys, encoding: WireFormat, board: &'a StatusBoard) -> Result<Self> {
        let watch = session
            .declare_publisher(keys.all_traces())
            .wait()
            .map_err(|e| anyhow!("declaring the trace publisher {}: {e}", keys.all_traces()))?;
        let traces_wanted = Arc::new(AtomicBool::new(false));
        let wanted = traces_wanted.clone();
        let matching = watch
            .matching_listener()
            .callback(move |status| {
                wanted.store(status.matching(), Ordering::Relaxed);
                debug!(matching = status.matching(), "trace subscribers changed");
            })
            .wait()
            .map_err(|e| anyhow!("following the trace subscribers: {e}"))?;
        // The listener reports changes; the status now comes from the publisher itself.
        if let Ok(status) = watch.matching_status().wait() {
            traces_wanted.fetch_or(status.matching(), Ordering::Relaxed);
        }
        Ok(Publisher { session, keys, encoding, board, traces_wanted, _trace_watch: watch, _trace_matching: matching })
    }

    fn publish(&self, outputs: &mut Vec<Output>) {
        for mut o in outputs.drain(..) {
            let stream = o.prediction.stream_id;
            let is_final = o.prediction.kind.is_final();
            o.prediction.published_time_ns = now_ns();
            let prediction = encode(&o.prediction, self.encoding);
            let trace = o.trace.as_ref().filter(|_| self.traces_wanted.load(Ordering::Relaxed)).map(|t| encode(t, self.encoding));
            // Finals go first in the queues; everything drops rather than blocks.
            let priority = if is_final { Priority::InteractiveHigh } else { Priority::DataHigh };
            let put = |key: String, bytes: Vec<u8>, schema: &str| {
                if let Err(e) = self
                    .session
                    .put(&key, bytes)
                    .encoding(zenoh_encoding(self.encoding).with_schema(schema))
                    .congestion_control(CongestionControl::Drop)
                    .priority(priority)
                    .wait()
                {
                    warn!(key, "publishing failed: {e}");
                }
            };
            put(self.keys.prediction(stream), prediction, "asom.Prediction.v2");
            if let Some(trace) = trace {
                put(self.keys.trace(stream), trace, "asom.SimulatedTrace.v1");
                self.board.traces_published.fetch_add(1, Ordering::Relaxed);
            }
        }
    }
}

/// Logs a rejection at warn the 1st, 2nd, 4th, 8th ... time its reason occurs (in this
/// worker), so a flood of bad frames is visible without drowning the log.
fn log_rejection(seen: &mut std::collections::HashMap<&'static str, u64>, stream: u64, why: &crate::engine::Rejection) {
    let count = seen.entry(why.code()).or_default();
    *count += 1;
    let count = *count;
    if count.is_power_of_two() {
        warn!(stream, reason = why.code(), count, "frame rejected: {why}");
    } else {
        debug!(stream, reason = why.code(), "frame rejected: {why}");
    }
}

/// One worker: an engine for the streams `stream_id % workers == index`; a frame received
/// more than `late_after_ns` ago gets no partial prediction. A stream's silence is counted up
/// to when the input has been read (`clock`), not while its frames may still wait unread.
fn worker_loop(mut engine: SwappableEngine, index: usize, inputs: Arc<WorkQueue>, clock: &ReadClock, publisher: &Publisher<'_>, board: &StatusBoard, late_after_ns: Option<u64>) {
    let mut outputs = Vec::new();
    let mut last_housekeeping = Instant::now();
    let mut rejections = std::collections::HashMap::new();
    // Time inside the engine and inside Zenoh's puts, for the status (where a frame's time goes).
    let mut busy = Busy::default();
    let report = |engine: &SwappableEngine, busy: &Busy, now: Instant| {
        let mut counters = engine.counters();
        counters.engine_ns = busy.engine_ns;
        counters.publish_ns = busy.publish_ns;
        counters.frames_shed = inputs.shed();
        let mut shard = board.shards[index].lock().unwrap_or_else(|p| p.into_inner());
        *shard = (counters, engine.stream_status(now));
    };
    loop {
        match inputs.take(HOUSEKEEPING) {
            Some(Input::Frame(frame, received, backlogged)) => {
                let started = Instant::now();
                let late = backlogged || late_after_ns.is_some_and(|limit| now_ns().saturating_sub(received) > limit);
                if let Err(why) = engine.read(&frame, received, started, late, &mut outputs) {
                    log_rejection(&mut rejections, frame.stream_id, &why);
                }
                busy.publish(started, publisher, &mut outputs);
            }
            Some(Input::Control(Control::SourceStopped(source))) => {
                engine.on_source_stopped(source, &mut outputs);
                publisher.publish(&mut outputs);
            }
            Some(Input::Control(Control::Swap(model, model_id))) => {
                // Checked by the swapper with the same settings: not expected to fail.
                if let Err(e) = engine.swap(model, model_id) {
                    warn!(worker = index, "the new model cannot be served here, the old one serves on: {e}");
                }
            }
            Some(Input::Control(Control::Shutdown)) => break,
            None => {}
        }
        inputs.set_live_streams(engine.live_streams());
        let now = Instant::now();
        if now.duration_since(last_housekeeping) >= HOUSEKEEPING {
            last_housekeeping = now;
            engine.expire_idle(clock.read_until(now), |stream| inputs.holds(stream), &mut outputs);
            publisher.publish(&mut outputs);
            report(&engine, &busy, now);
        }
    }
    inputs.close();
    // Nothing accepted is lost on shutdown: open streams get their final recognition.
    engine.close_all(PredictionKind::FinalExpired, &mut outputs);
    publisher.publish(&mut outputs);
    report(&engine, &busy, Instant::now());
}

/// A worker's time inside the engine and inside publishing, in nanoseconds.
#[derive(Default)]
struct Busy {
    engine_ns: u64,
    publish_ns: u64,
}

impl Busy {
    /// Publishes what a frame produced (the engine began on it at `started`), timing both.
    fn publish(&mut self, started: Instant, publisher: &Publisher<'_>, outputs: &mut Vec<Output>) {
        let engine_done = Instant::now();
        publisher.publish(outputs);
        self.engine_ns += engine_done.duration_since(started).as_nanos() as u64;
        self.publish_ns += engine_done.elapsed().as_nanos() as u64;
    }
}

#[cfg(all(test, feature = "cli"))]
mod tests {
    use super::*;
    use clap::Parser;

    #[derive(Parser)]
    struct Cli {
        #[command(flatten)]
        args: RecognizerArgs,
    }

    fn engine_config(flags: &[&str]) -> Result<EngineConfig> {
        let cli = Cli::try_parse_from(["asom-recognizer", "--model", "m.asom"].iter().chain(flags)).map_err(|e| anyhow!("{e}"))?;
        cli.args.engine_config()
    }

    /// Bad numbers on the command line are refused with the flag's name, before anything opens.
    #[test]
    fn bad_engine_flags_are_refused_naming_the_flag() {
        for (flags, named) in [
            (&["--shed-partials-after-ms=-1"][..], "--shed-partials-after-ms"),
            (&["--shed-partials-after-ms", "NaN"][..], "--shed-partials-after-ms"),
            (&["--shed-partials-after-ms", "1e9"][..], "--shed-partials-after-ms"),
            (&["--idle-timeout", "0"][..], "--idle-timeout"),
            (&["--min-confidence", "2"][..], "--min-confidence"),
        ] {
            let error = engine_config(flags).expect_err(&format!("{flags:?} accepted"));
            assert!(format!("{error:#}").contains(named), "{flags:?}: {error:#}");
        }
        assert!(engine_config(&["--shed-partials-after-ms", "5"]).is_ok());
        assert!(engine_config(&[]).is_ok());
    }
}
