//! `asom loadtest`: N synthetic streams at a given rate through the real processes (ingest ->
//! iceoryx2 -> recognizer -> Zenoh -> this process's subscriber), measured at every hop.
//!
//! Reports sustained frames per second, latency percentiles from the capture timestamp to the
//! subscriber, frames lost per hop (ingest -> recognizer: frames sent but never received or
//! missing from the sequence; recognizer -> subscriber: predictions published but not
//! received), and CPU seconds and peak memory of each process; writes `loadtest.json` and a
//! latency-over-time plot `latency.png` into the output folder. Latency is timed on the
//! predictions a frame triggered (partial and END finals); finals that idle expiry or a stop
//! event triggered are counted, not timed.

use std::path::PathBuf;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use anyhow::{anyhow, bail, Context, Result};
use asom_link::{Role, ZenohArgs};
use asom_proto::{decode, now_ns, Keys, Prediction, PredictionKind, RecognizerStatus, WireFormat};
use clap::Args;
use serde::Serialize;
use tracing::info;
use zenoh::Wait;

#[derive(Args, Clone, Debug)]
pub struct LoadtestArgs {
    /// The model the recognizer serves (`asom demo` writes this one).
    #[arg(long, default_value = "out/demo/asom-synthetic.asom")]
    pub model: PathBuf,
    /// Concurrent synthetic streams.
    #[arg(long, default_value_t = 100)]
    pub streams: usize,
    /// Frames per second per stream.
    #[arg(long, default_value_t = 30.0)]
    pub fps: f64,
    /// Seconds of load.
    #[arg(long, default_value_t = 20.0)]
    pub seconds: f64,
    /// A prediction every k frames of a stream.
    #[arg(long, default_value_t = 1)]
    pub predict_every: u32,
    /// Recognizer engine threads (0: one per core).
    #[arg(long, default_value_t = 0)]
    pub workers: usize,
    /// Loopback TCP port of the recognizer's Zenoh endpoint.
    #[arg(long, default_value_t = 7448)]
    pub port: u16,
    /// Where loadtest.json, latency.png and the process logs go.
    #[arg(long, default_value = "out/loadtest")]
    pub out_dir: PathBuf,
    /// Print the report as JSON on stdout.
    #[arg(long)]
    pub json: bool,
}

#[derive(Serialize, Default, Clone, Copy)]
pub(crate) struct Percentiles {
    pub p50: f64,
    pub p99: f64,
    pub p999: f64,
    pub max: f64,
}

impl Percentiles {
    /// What consumers report when nothing arrived.
    pub const NAN: Percentiles = Percentiles { p50: f64::NAN, p99: f64::NAN, p999: f64::NAN, max: f64::NAN };
}

/// p50, p99, p99.9 and max of `values` (sorted in place), if there are any.
pub(crate) fn percentiles(values: &mut [f64]) -> Option<Percentiles> {
    if values.is_empty() {
        return None;
    }
    values.sort_by(f64::total_cmp);
    let q = |q: f64| values[((values.len() - 1) as f64 * q).round() as usize];
    Some(Percentiles { p50: q(0.5), p99: q(0.99), p999: q(0.999), max: q(1.0) })
}

#[derive(Serialize, Default, Clone, Copy)]
struct ProcessUse {
    cpu_seconds: f64,
    peak_rss_mib: f64,
}

/// CPU seconds (user + system) and peak resident memory of a live process, from /proc.
fn process_use(pid: u32) -> Option<ProcessUse> {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    // Fields after the parenthesised command name; utime and stime are the 12th and 13th.
    let after = stat.rsplit_once(')')?.1;
    let fields: Vec<&str> = after.split_whitespace().collect();
    let ticks: f64 = fields.get(11)?.parse::<f64>().ok()? + fields.get(12)?.parse::<f64>().ok()?;
    // SAFETY: sysconf has no memory effects.
    let hz = unsafe { libc::sysconf(libc::_SC_CLK_TCK) } as f64;
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    let hwm_kib: f64 = status.lines().find(|l| l.starts_with("VmHWM:"))?.split_whitespace().nth(1)?.parse().ok()?;
    Some(ProcessUse { cpu_seconds: ticks / hz.max(1.0), peak_rss_mib: hwm_kib / 1024.0 })
}

#[derive(Serialize)]
struct Hops {
    frames_sent_by_ingest: u64,
    frames_received_by_recognizer: u64,
    frames_missing_at_recognizer: u64,
    frames_rejected_by_recognizer: u64,
    lost_ingest_to_recognizer: u64,
    predictions_published: u64,
    predictions_received: u64,
    lost_recognizer_to_subscriber: u64,
}

#[derive(Serialize)]
struct Report {
    streams: usize,
    fps: f64,
    seconds: f64,
    predict_every: u32,
    offered_frames_per_second: f64,
    sustained_frames_per_second: f64,
    latency_ms: Percentiles,
    hops: Hops,
    recognizer: ProcessUse,
    ingest: ProcessUse,
    subscriber: ProcessUse,
    /// Per half second of capture time: (seconds, p50, p99, max) latency in ms.
    latency_over_time: Vec<(f64, f64, f64, f64)>,
    /// The recognizer's resident memory (MiB) sampled about once a second: (seconds, MiB).
    recognizer_memory_over_time: Vec<(f64, f64)>,
}

/// Current resident memory of a process in MiB.
fn resident_mib(pid: u32) -> Option<f64> {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    let kib: f64 = status.lines().find(|l| l.starts_with("VmRSS:"))?.split_whitespace().nth(1)?.parse().ok()?;
    Some(kib / 1024.0)
}

pub fn run(args: &LoadtestArgs) -> Result<()> {
    anyhow::ensure!(args.seconds.is_finite() && args.seconds > 0.0, "--seconds {}: give a positive duration", args.seconds);
    anyhow::ensure!(args.streams >= 1, "--streams must be at least 1");
    asom_model::Pipeline::load(&args.model)
        .with_context(|| format!("loading {} (run `asom demo` first, or pass --model)", args.model.display()))?;
    std::fs::create_dir_all(&args.out_dir).with_context(|| format!("creating {}", args.out_dir.display()))?;
    let exe = std::env::current_exe().context("finding the asom binary")?;
    let endpoint = format!("tcp/127.0.0.1:{}", args.port);
    let prefix = format!("asom_load_{}", std::process::id());
    let log = |name: &str| std::fs::File::create(args.out_dir.join(name)).with_context(|| format!("creating {name}"));
    let mut recognizer = super::live::Children::default();
    recognizer.spawn(
        "recognizer",
        Command::new(&exe)
            .args(["recognizer", "--model", &args.model.display().to_string(), "--id", "load", "--listen", &endpoint])
            .args(["--iceoryx-prefix", &prefix, "--predict-every", &args.predict_every.to_string()])
            .args(["--workers", &args.workers.to_string()])
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(log("recognizer.log")?),
    )?;
    let recognizer_pid = recognizer.get("recognizer").id();

    let zenoh = ZenohArgs { connect: vec![endpoint.clone()], ..Default::default() };
    let keys = Keys::default();
    let rt = tokio::runtime::Builder::new_multi_thread().worker_threads(2).enable_all().build()?;
    let session = rt.block_on(async { zenoh::open(zenoh.config(Role::Client)?).await.map_err(|e| anyhow!("{e}")) }).map_err(|e| anyhow!("opening Zenoh: {e}"))?;
    let (samples_tx, samples_rx) = std::sync::mpsc::channel::<(u64, u64, bool)>();
    let subscriber = session
        .declare_subscriber(keys.all_predictions())
        .callback(move |sample| {
            let received = now_ns();
            let format = WireFormat::from_mime(&sample.encoding().to_string()).unwrap_or_default();
            if let Ok(p) = decode::<Prediction>(&sample.payload().to_bytes(), format) {
                // Latency is about frames: finals that a timer or a stop event triggered (idle
                // expiry, source stopped) are counted as received but not timed.
                let frame_triggered = matches!(p.kind, PredictionKind::Partial | PredictionKind::FinalEnd | PredictionKind::FinalLengthCap);
                let _ = samples_tx.send((p.capture_time_ns, received, frame_triggered));
            }
        })
        .wait()
        .map_err(|e| anyhow!("subscribing: {e}"))?;
    wait_for_status(&rt, &session, &keys, Duration::from_secs(30)).context("the recognizer did not come up")?;
    info!(streams = args.streams, fps = args.fps, seconds = args.seconds, "load starts");

    let mut ingest = Command::new(&exe)
        .args(["ingest", "--source", "synthetic", "--iceoryx-prefix", &prefix])
        .args(["--streams", &args.streams.to_string(), "--fps", &args.fps.to_string(), "--duration", &args.seconds.to_string()])
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(log("ingest.log")?)
        .spawn()
        .context("starting the ingest")?;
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
        if let Some(status) = ingest.try_wait()? {
            break status;
        }
        if started.elapsed() > Duration::from_secs_f64(args.seconds + 120.0) {
            let _ = ingest.kill();
            bail!("the ingest did not finish");
        }
        std::thread::sleep(Duration::from_millis(100));
    };
    let mut out = String::new();
    std::io::Read::read_to_string(ingest.stdout.as_mut().context("ingest stdout")?, &mut out)?;
    anyhow::ensure!(status.success(), "the ingest failed ({status}); see {}", args.out_dir.join("ingest.log").display());
    let sent = out
        .lines()
        .find_map(|l| serde_json::from_str::<serde_json::Value>(l).ok()?["ingest_summary"]["frames_sent"].as_u64())
        .context("the ingest printed no summary")?;

    // Let the recognizer drain its queues, then read its counters.
    let counters = {
        let until = Instant::now() + Duration::from_secs(30);
        loop {
            let s = wait_for_status(&rt, &session, &keys, Duration::from_secs(5))?;
            let c = s.counters;
            let settled = c.frames_received >= sent || Instant::now() > until;
            if settled {
                std::thread::sleep(Duration::from_millis(500));
                break wait_for_status(&rt, &session, &keys, Duration::from_secs(5))?.counters;
            }
            std::thread::sleep(Duration::from_millis(200));
        }
    };
    let recognizer_use = process_use(recognizer_pid).unwrap_or_default();
    let subscriber_use = process_use(std::process::id()).unwrap_or_default();
    drop(subscriber);
    session.close().wait().map_err(|e| anyhow!("closing Zenoh: {e}"))?;
    drop(recognizer); // SIGTERM, then wait

    let received_count = samples_rx.try_iter().fold((Vec::new(), 0u64), |(mut timed, n), (c, r, frame)| {
        if frame {
            timed.push((c, r));
        }
        (timed, n + 1)
    });
    let (samples, received_total): (Vec<(u64, u64)>, u64) = received_count;
    let mut latencies: Vec<f64> = samples.iter().map(|(c, r)| r.saturating_sub(*c) as f64 / 1e6).collect();
    let t0 = samples.iter().map(|s| s.0).min().unwrap_or(0);
    let mut buckets: std::collections::BTreeMap<u64, Vec<f64>> = Default::default();
    for (c, r) in &samples {
        buckets.entry((c - t0) / 500_000_000).or_default().push(r.saturating_sub(*c) as f64 / 1e6);
    }
    let over_time: Vec<(f64, f64, f64, f64)> = buckets
        .into_iter()
        .map(|(k, mut v)| {
            let p = percentiles(&mut v).unwrap_or_default();
            (k as f64 * 0.5, p.p50, p.p99, p.max)
        })
        .collect();
    let rejected: u64 = counters.frames_rejected.values().sum();
    let report = Report {
        streams: args.streams,
        fps: args.fps,
        seconds: args.seconds,
        predict_every: args.predict_every,
        offered_frames_per_second: args.streams as f64 * args.fps,
        sustained_frames_per_second: counters.frames_accepted as f64 / args.seconds,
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
        ingest: ingest_use,
        subscriber: subscriber_use,
        latency_over_time: over_time,
        recognizer_memory_over_time: memory,
    };
    std::fs::write(args.out_dir.join("loadtest.json"), serde_json::to_string_pretty(&report)?)?;
    let plot = args.out_dir.join("latency.png");
    let memory_plot = args.out_dir.join("memory.png");
    let series = |name, pick: fn(&(f64, f64, f64, f64)) -> f64, colour| super::plot::Series {
        name,
        points: report.latency_over_time.iter().map(|b| (b.0, pick(b).max(1e-3))).collect(),
        colour,
    };
    let title = format!("{} streams x {} fps, prediction every {} frame(s)", args.streams, args.fps, args.predict_every);
    // The figures are a convenience: without a font the JSON report still stands.
    let plotted = super::plot::lines(
        &plot,
        &title,
        "capture time (s)",
        "latency capture -> subscriber (ms)",
        &[
            series("p50", |b| b.1, plotters::style::RGBColor(31, 119, 180)),
            series("p99", |b| b.2, plotters::style::RGBColor(255, 127, 14)),
            series("max", |b| b.3, plotters::style::RGBColor(214, 39, 40)),
        ],
        true,
    )
    .and_then(|()| {
        super::plot::lines(
            &memory_plot,
            &format!("recognizer memory, {title}"),
            "time (s)",
            "resident memory (MiB)",
            &[super::plot::Series {
                name: "RSS",
                points: report.recognizer_memory_over_time.clone(),
                colour: plotters::style::RGBColor(44, 160, 44),
            }],
            false,
        )
    });
    if let Err(e) = &plotted {
        tracing::warn!("figures not drawn: {e:#}");
    }
    if args.json {
        return super::print_json(&report);
    }
    let h = &report.hops;
    println!("{title}, {} s", args.seconds);
    println!("  offered {:.0} frames/s, sustained {:.0} frames/s", report.offered_frames_per_second, report.sustained_frames_per_second);
    println!(
        "  latency capture -> subscriber: p50 {:.2} ms, p99 {:.2} ms, p99.9 {:.2} ms, max {:.2} ms",
        report.latency_ms.p50, report.latency_ms.p99, report.latency_ms.p999, report.latency_ms.max
    );
    println!(
        "  frames: {} sent, {} received by the recognizer ({} lost on the way, {} missing from sequences, {} rejected)",
        h.frames_sent_by_ingest, h.frames_received_by_recognizer, h.lost_ingest_to_recognizer, h.frames_missing_at_recognizer, h.frames_rejected_by_recognizer
    );
    println!("  predictions: {} published, {} received ({} lost)", h.predictions_published, h.predictions_received, h.lost_recognizer_to_subscriber);
    for (name, u) in [("recognizer", report.recognizer), ("ingest", report.ingest), ("subscriber", report.subscriber)] {
        println!("  {name:<10} {:6.1} CPU s, peak {:6.1} MiB", u.cpu_seconds, u.peak_rss_mib);
    }
    match plotted {
        Ok(()) => println!("  wrote {}, {} and {}", args.out_dir.join("loadtest.json").display(), plot.display(), memory_plot.display()),
        Err(_) => println!("  wrote {} (no figures: see the warning)", args.out_dir.join("loadtest.json").display()),
    }
    Ok(())
}

/// The first recognizer status that answers within `limit`.
fn wait_for_status(rt: &tokio::runtime::Runtime, session: &zenoh::Session, keys: &Keys, limit: Duration) -> Result<RecognizerStatus> {
    let until = Instant::now() + limit;
    while Instant::now() < until {
        let found = rt
            .block_on(asom_link::query_status(session, keys, Duration::from_millis(500)))
            .ok()
            .and_then(|replies| replies.statuses.into_iter().next());
        if let Some(s) = found {
            return Ok(s);
        }
        std::thread::sleep(Duration::from_millis(100));
    }
    bail!("no recognizer answered on {} within {limit:?}", keys.all_recognizer_status())
}
