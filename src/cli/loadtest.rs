//! `asom loadtest`: flags and printing around `asom_experiments::loadtest`, N synthetic
//! streams at a given rate through the real processes (ingest -> iceoryx2 -> recognizer ->
//! Zenoh -> this process's subscriber), measured at every hop. It writes `loadtest.json`,
//! `latency.png` and `memory.png` into the output folder.

use std::path::PathBuf;

use anyhow::{Context, Result};
use asom_experiments::loadtest::{self, Flood, FloodKind, Plan};
use clap::Args;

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
    /// Continuous synthetic performers with no START / END marks (walking in, idle, actions
    /// in a row, pauses): the recognizer segments them.
    #[arg(long)]
    pub continuous: bool,
    /// The recognizer skips the partial prediction of a frame that waited longer than this
    /// (its `--shed-partials-after-ms`; 0: never).
    #[arg(long, default_value_t = 0.0, value_name = "MS")]
    pub shed_partials_after_ms: f64,
    /// Flood one input of the recognizer beside the load: `iceoryx` or `zenoh` (one stream of
    /// frames at --flood-rate, a capture loop gone wrong), or `status` (status queries at
    /// --flood-rate, never waiting for answers). The load's latency is then timed under it.
    #[arg(long, value_enum, value_name = "INPUT")]
    pub flood: Option<FloodArg>,
    /// Frames or queries a second of the flood. Default: 100,000 frames, 20,000 queries.
    #[arg(long, value_name = "PER_SECOND")]
    pub flood_rate: Option<f64>,
    /// Print the report as JSON on stdout.
    #[arg(long)]
    pub json: bool,
}

#[derive(Clone, Copy, Debug, clap::ValueEnum)]
pub enum FloodArg {
    Iceoryx,
    Zenoh,
    Status,
}

pub fn run(args: &LoadtestArgs) -> Result<()> {
    let plan = Plan {
        exe: std::env::current_exe().context("finding the asom binary")?,
        model: args.model.clone(),
        streams: args.streams,
        fps: args.fps,
        seconds: args.seconds,
        predict_every: args.predict_every,
        workers: args.workers,
        port: args.port,
        continuous: args.continuous,
        shed_partials_after_ms: args.shed_partials_after_ms,
        out_dir: args.out_dir.clone(),
        flood: args.flood.map(|kind| {
            let (kind, rate) = match kind {
                FloodArg::Iceoryx => (FloodKind::Iceoryx, 100_000.0),
                FloodArg::Zenoh => (FloodKind::Zenoh, 100_000.0),
                FloodArg::Status => (FloodKind::Status, 20_000.0),
            };
            Flood { kind, rate: args.flood_rate.unwrap_or(rate) }
        }),
    };
    let outcome = loadtest::run(&plan).with_context(|| format!("the load test of {} (run `asom demo` first, or pass --model)", args.model.display()))?;
    let report = &outcome.report;
    if args.json {
        return super::print_json(report);
    }
    let h = &report.hops;
    println!("{}, {} s", outcome.title, args.seconds);
    println!("  offered {:.0} frames/s, sustained {:.0} frames/s", report.offered_frames_per_second, report.sustained_frames_per_second);
    println!(
        "  latency capture -> subscriber: p50 {:.2} ms, p99 {:.2} ms, p99.9 {:.2} ms, max {:.2} ms",
        report.latency_ms.p50, report.latency_ms.p99, report.latency_ms.p999, report.latency_ms.max
    );
    println!(
        "  frames: {} sent, {} received by the recognizer ({} lost on the way, {} missing from sequences, {} rejected)",
        h.frames_sent_by_ingest, h.frames_received_by_recognizer, h.lost_ingest_to_recognizer, h.frames_missing_at_recognizer, h.frames_rejected_by_recognizer
    );
    println!(
        "  predictions: {} published, {} received ({} lost), {} partials skipped as too late",
        h.predictions_published, h.predictions_received, h.lost_recognizer_to_subscriber, h.partials_shed
    );
    let e = &report.engine;
    println!(
        "  engine alone, in this process: {:.1} us per frame back to back, {:.0} frames/s on {} thread(s) at once, {:.1} us per frame at the load's pace",
        report.engine_us_per_frame, e.frames_per_second_on_threads, e.threads, e.paced_us_per_frame
    );
    println!(
        "  recognizer: {:.1} us of CPU per frame ({:.1} in its engine, {:.1} publishing, the rest receiving and in Zenoh's threads) = {:.2} x the engine back to back, {:.2} x at the load's pace",
        report.recognizer_cpu_us_per_frame,
        report.recognizer_engine_us_per_frame,
        report.recognizer_publish_us_per_frame,
        report.overhead_ratio,
        report.overhead_ratio_paced
    );
    let threads: Vec<String> = report.recognizer_threads_us_per_frame.iter().filter(|(_, us)| **us >= 0.5).map(|(name, us)| format!("{name} {us:.1}")).collect();
    println!("  recognizer CPU per frame by thread (us): {}", threads.join(", "));
    println!(
        "  the recognizer had {:.2} cores (the ingest and this process took the rest): the engine alone would carry {:.0} streams there; sustained {:.0} % of that",
        report.recognizer_cores,
        report.engine_capacity_streams,
        report.sustained_share_of_engine * 100.0
    );
    if let Some(f) = &report.flood {
        println!(
            "  flood of {:?} at {:.0}/s beside it: {} sent, {} answered, {} frames shed by the recognizer (the counts above include the flood's frames)",
            f.kind, f.rate, f.sent, f.answered, f.frames_shed
        );
    }
    for (name, u) in [("recognizer", report.recognizer), ("ingest", report.ingest), ("subscriber", report.subscriber)] {
        println!("  {name:<10} {:6.1} CPU s, peak {:6.1} MiB", u.cpu_seconds, u.peak_rss_mib);
    }
    match &outcome.figures {
        Ok((latency, memory)) => println!("  wrote {}, {} and {}", outcome.json_path.display(), latency.display(), memory.display()),
        Err(_) => println!("  wrote {} (no figures: see the warning)", outcome.json_path.display()),
    }
    Ok(())
}
