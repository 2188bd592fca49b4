//! The dashboard process: Zenoh in (predictions, traces, liveliness tokens, status replies,
//! each model's postures once), [`Dashboard`] in the middle, HTTP out.

use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use anyhow::{anyhow, ensure, Context, Result};
use asom_link::{decode_sample, KeyArgs, Role, ZenohArgs};
use asom_proto::{ModelPostures, Prediction, SimulatedTrace};
use tracing::{debug, info, warn};
use zenoh::handlers::RingChannel;

use crate::http::{HttpServer, Shared};
use crate::state::{Dashboard, DashboardConfig};

#[derive(Clone, Debug)]
#[cfg_attr(feature = "cli", derive(clap::Args))]
pub struct DashboardArgs {
    /// Address to serve the page on. Loopback by default: to look from another machine, run
    /// the dashboard there, connected to the router (docs/deploy.md), rather than opening this.
    #[cfg_attr(feature = "cli", arg(long, default_value = "127.0.0.1:7480"))]
    pub http: String,
    /// Milliseconds between two status queries to the recognizers (health and counters).
    #[cfg_attr(feature = "cli", arg(long, default_value_t = 1000))]
    pub status_every_ms: u64,
    /// Seconds without a prediction after which a stream leaves the page.
    #[cfg_attr(feature = "cli", arg(long, default_value_t = 60.0))]
    pub forget_after: f64,
    /// Streams listed on the page at once (the most recently updated).
    #[cfg_attr(feature = "cli", arg(long, default_value_t = 200))]
    pub list_rows: usize,
    /// Most streams remembered at once.
    #[cfg_attr(feature = "cli", arg(long, default_value_t = 5000))]
    pub max_streams: usize,
    /// Seconds to run (0: until interrupted).
    #[cfg_attr(feature = "cli", arg(long, default_value_t = 0.0))]
    pub duration: f64,
    #[cfg_attr(feature = "cli", command(flatten))]
    pub keys: KeyArgs,
    #[cfg_attr(feature = "cli", command(flatten))]
    pub zenoh: ZenohArgs,
}

impl DashboardArgs {
    fn config(&self) -> Result<DashboardConfig> {
        ensure!(self.forget_after.is_finite() && self.forget_after > 0.0, "--forget-after {}: give seconds > 0", self.forget_after);
        ensure!(self.duration.is_finite() && self.duration >= 0.0, "--duration {}: give seconds >= 0", self.duration);
        ensure!((50..=600_000).contains(&self.status_every_ms), "--status-every-ms {}: give 50 to 600000", self.status_every_ms);
        ensure!(self.list_rows >= 1, "--list-rows must be at least 1");
        ensure!(self.max_streams >= 1, "--max-streams must be at least 1");
        Ok(DashboardConfig {
            forget_after_ms: (self.forget_after * 1000.0) as u64,
            max_streams: self.max_streams,
            ..DashboardConfig::default()
        })
    }
}

fn lock(shared: &Shared) -> std::sync::MutexGuard<'_, Dashboard> {
    shared.dashboard.lock().unwrap_or_else(|p| p.into_inner())
}

/// Runs until SIGINT / SIGTERM (or `--duration`): the page first, then the Zenoh inputs,
/// the status poll, and the loop that feeds the dashboard's state.
pub fn run(args: DashboardArgs) -> Result<()> {
    let config = args.config()?;
    let keys = args.keys.keys()?;
    let zenoh_config = args.zenoh.config(Role::Client)?;
    let shared = Arc::new(Shared { dashboard: Mutex::new(Dashboard::new(config)), started: Instant::now(), max_rows: args.list_rows });
    let http = HttpServer::start(&args.http, shared.clone(), 2)?;
    // Where to look, on stdout: the one line a user (or a script) needs.
    println!("dashboard: http://{}/", http.local_addr);
    info!(address = %http.local_addr, prefix = keys.prefix(), "dashboard serving");
    let runtime = asom_link::runtime(2).context("starting the async runtime")?;
    runtime.block_on(async {
        let session = zenoh::open(zenoh_config).await.map_err(|e| anyhow!("opening Zenoh: {e}"))?;
        let inputs = Inputs::open(&session, &keys).await?;
        let status_task = tokio::spawn(poll_status(session.clone(), keys.clone(), shared.clone(), Duration::from_millis(args.status_every_ms)));
        let deadline = (args.duration > 0.0).then(|| Instant::now() + Duration::from_secs_f64(args.duration));
        serve(&inputs, &shared, &session, &keys, deadline).await;
        status_task.abort();
        session.close().await.map_err(|e| anyhow!("closing Zenoh: {e}"))?;
        Ok::<(), anyhow::Error>(())
    })?;
    drop(http);
    info!("dashboard stopped");
    Ok(())
}

type Ring = zenoh::pubsub::Subscriber<zenoh::handlers::RingChannelHandler<zenoh::sample::Sample>>;

/// What the dashboard hears: predictions, traces and the recognizers' liveliness.
struct Inputs {
    predictions: Ring,
    traces: Ring,
    alive: asom_link::TokenSubscriber,
}

impl Inputs {
    async fn open(session: &zenoh::Session, keys: &asom_proto::Keys) -> Result<Self> {
        // Rings: when the dashboard falls behind it keeps the newest, and never slows the
        // recognizer (which drops rather than waits on congestion anyway).
        let predictions = session
            .declare_subscriber(keys.all_predictions())
            .with(RingChannel::new(16_384))
            .await
            .map_err(|e| anyhow!("subscribing to {}: {e}", keys.all_predictions()))?;
        let traces = session
            .declare_subscriber(keys.all_traces())
            .with(RingChannel::new(4096))
            .await
            .map_err(|e| anyhow!("subscribing to {}: {e}", keys.all_traces()))?;
        let alive = asom_link::follow_recognizers(session, keys).await?;
        Ok(Inputs { predictions, traces, alive })
    }
}

/// Asks every recognizer for its status every `every`, for the health panel.
async fn poll_status(session: zenoh::Session, keys: asom_proto::Keys, shared: Arc<Shared>, every: Duration) {
    let mut tick = tokio::time::interval(every);
    tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    loop {
        tick.tick().await;
        match asom_link::query_status(&session, &keys, every.min(Duration::from_secs(2))).await {
            Ok(replies) => {
                for bad in &replies.bad {
                    warn!("status reply: {bad}");
                }
                let now = shared.now_ms();
                let mut d = lock(&shared);
                d.count_bad_status(replies.bad.len());
                for status in replies.statuses {
                    d.take_status(status, now);
                }
            }
            Err(e) => debug!("{e}"),
        }
    }
}

/// How long a postures query waits for a recognizer's answer.
const POSTURES_TIMEOUT: Duration = Duration::from_secs(5);

/// Asks the recognizers for a model's postures (the first good answer is kept) so that the
/// page can draw what the model's traces imagine.
async fn fetch_postures(session: zenoh::Session, keys: asom_proto::Keys, shared: Arc<Shared>, model_id: u64) {
    let replies = match session.get(keys.model_postures(model_id)).timeout(POSTURES_TIMEOUT).await {
        Ok(replies) => replies,
        Err(e) => return debug!(model_id, "asking for postures: {e}"),
    };
    while let Ok(reply) = replies.recv_async().await {
        let Ok(sample) = reply.result() else { continue };
        match decode_sample::<ModelPostures>(sample) {
            Ok(p) if p.model_id == model_id => match lock(&shared).take_postures(p) {
                Ok(()) => return info!(model = format!("{model_id:#x}"), "postures of the model taken"),
                Err(r) => warn!(model_id, "postures refused: {r:?}"),
            },
            Ok(p) => warn!(model_id, answered = p.model_id, "postures of another model"),
            Err(e) => warn!("postures: {e}"),
        }
    }
}

/// Feeds every sample into the dashboard's state until a signal, the deadline, or an input
/// closes; expires old streams once a second. The first trace of a model asks for its
/// postures.
async fn serve(inputs: &Inputs, shared: &Arc<Shared>, session: &zenoh::Session, keys: &asom_proto::Keys, deadline: Option<Instant>) {
    let until = async {
        match deadline {
            Some(d) => tokio::time::sleep_until(d.into()).await,
            None => std::future::pending().await,
        }
    };
    tokio::pin!(until);
    let signal = asom_link::wait_for_signal();
    tokio::pin!(signal);
    let mut housekeeping = tokio::time::interval(Duration::from_secs(1));
    loop {
        tokio::select! {
            s = inputs.predictions.recv_async() => {
                let Ok(sample) = s else { break };
                match decode_sample::<Prediction>(&sample) {
                    Ok(p) => { let now = shared.now_ms(); lock(shared).take_prediction(p, now) }
                    Err(e) => {
                        // Counted outside the macro: tracing skips its fields when the level is off.
                        let undecodable = lock(shared).count_undecodable();
                        warn!(undecodable, "prediction: {e}");
                    }
                }
            }
            s = inputs.traces.recv_async() => {
                let Ok(sample) = s else { break };
                match decode_sample::<SimulatedTrace>(&sample) {
                    Ok(t) => {
                        let (stream, model_id) = (t.stream_id, t.model_id);
                        let mut d = lock(shared);
                        match d.take_trace(t) {
                            Err(r) => warn!(stream, "trace refused: {r:?}"),
                            Ok(()) if d.wants_postures(model_id, shared.now_ms()) => {
                                tokio::spawn(fetch_postures(session.clone(), keys.clone(), shared.clone(), model_id));
                            }
                            Ok(()) => {}
                        }
                    }
                    Err(e) => {
                        // Counted outside the macro: tracing skips its fields when the level is off.
                        let undecodable = lock(shared).count_undecodable();
                        warn!(undecodable, "trace: {e}");
                    }
                }
            }
            s = inputs.alive.recv_async() => {
                let Ok(sample) = s else { break };
                let (id, up) = asom_link::recognizer_token(&sample);
                info!(recognizer = %id, "recognizer {}", if up { "is up" } else { "went away" });
                let now = shared.now_ms();
                lock(shared).recognizer_alive(&id, up, now);
            }
            _ = housekeeping.tick() => {
                let now = shared.now_ms();
                lock(shared).expire(now);
            }
            _ = &mut until => break,
            _ = &mut signal => break,
        }
    }
}
