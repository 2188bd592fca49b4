//! `asom`: intention prediction from skeleton streams with an associative self-organizing map.
//!
//! Subcommands train and score models, run the streaming processes (recognizer, ingest) and
//! their consumers (watch, record), and the demo that puts them together. The model lives in
//! `asom-model`, datasets in `asom-data`, the wire types in `asom-proto`.

mod cli;

use std::process::ExitCode;

use clap::{Parser, Subcommand};

#[derive(Parser, Debug)]
#[command(name = "asom", version, about, long_about = None, args_override_self = true)]
struct Cli {
    /// Read flags from a TOML file, one `flag-name = value` per line (e.g. `predict-every = 5`,
    /// `listen = ["tcp/127.0.0.1:7447"]`); flags after it override the file.
    #[arg(long, global = true, value_name = "FILE")]
    settings: Option<std::path::PathBuf>,
    /// More log output (-v info, -vv debug); ASOM_LOG overrides, e.g. ASOM_LOG=asom=debug.
    #[arg(long, short, action = clap::ArgAction::Count, global = true)]
    verbose: u8,
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Train and score the A-SOM and SOM architectures on built-in synthetic actions.
    Demo(cli::demo::DemoArgs),
    /// Fit a model and write it to a model file.
    Train(cli::train::TrainArgs),
    /// Score a model file, optionally with part of each sequence internally simulated.
    Eval(cli::train::EvalArgs),
    /// Make a model's confidences probabilities of being right, fitted on validation streams
    /// of people it was not trained on (an "unknown" threshold with a meaning).
    Calibrate(cli::calibrate::CalibrateArgs),
    /// Write continuous test streams (no START / END; every frame labelled with its action or
    /// none) as JSON Lines: synthetic performers, or a dataset's test subjects back to back.
    Streams(cli::continuous::StreamsArgs),
    /// Write a dataset's sequences as recordings (JSON Lines), in any joint layout, with a
    /// chosen set of classes under chosen names.
    Convert(cli::convert::ConvertArgs),
    /// Run the paper's experiments (Tables 2 and 3) on the real datasets.
    Reproduce(cli::reproduce::ReproduceArgs),
    /// Describe a model file.
    Info(cli::train::InfoArgs),
    /// Print the default pipeline config (the paper's Table 1) as TOML.
    Config,
    /// List the joint layouts (sensors) and show a layout's joint order.
    Layouts(cli::layouts::LayoutsArgs),
    /// Run the recognizer daemon (frames in over iceoryx2 / Zenoh, predictions out over Zenoh).
    Recognizer(asom_recognizer::RecognizerArgs),
    /// Run the capture-ingest process (replay, synthetic streams or JSON Lines on stdin).
    Ingest(asom_ingest::IngestArgs),
    /// A live terminal view of the recognizers, streams and predictions.
    Watch(cli::consumers::WatchArgs),
    /// Write predictions (and optionally traces) as JSON Lines.
    Record(cli::consumers::RecordArgs),
    /// Ask the running recognizers for their model, streams and counters (JSON).
    Status(cli::consumers::StatusArgs),
    /// Make running recognizers serve another model without stopping: open sequences finish
    /// on the old one, new ones use the new one (or send them SIGHUP after replacing the file).
    SwapModel(cli::swap::SwapModelArgs),
    /// Drive N synthetic streams through the real processes and measure every hop.
    Loadtest(cli::loadtest::LoadtestArgs),
    /// Serve a live web dashboard of the recognizers (http://127.0.0.1:7480/ by default).
    Dashboard(asom_dashboard::DashboardArgs),
    /// A Zenoh router (loopback by default) for recognizers and consumers on several machines.
    Router(cli::router::RouterArgs),
}

fn main() -> ExitCode {
    let args = match asom_link::expand_settings(std::env::args_os().collect()) {
        Ok(args) => args,
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::FAILURE;
        }
    };
    let cli = Cli::parse_from(args);
    // The commands that only print (into `| head`, say) end quietly when the reader goes,
    // as other Unix tools do; the rest keep Rust's default (EPIPE is an error to report),
    // since a signal would also kill them for a closed network socket.
    if matches!(cli.command, Command::Info(_) | Command::Config | Command::Layouts(_) | Command::Eval(_) | Command::Streams(_) | Command::Convert(_)) {
        // SAFETY: resetting a signal's disposition to the default before any thread starts.
        unsafe {
            libc::signal(libc::SIGPIPE, libc::SIG_DFL);
        }
    }
    // The daemons say what they are doing at info; the offline commands only warn.
    let daemon = matches!(cli.command, Command::Recognizer(_) | Command::Ingest(_) | Command::Router(_) | Command::Dashboard(_));
    let level = match cli.verbose {
        // Zenoh warns when a consumer opens before its recognizer is up: expected, not news.
        0 if daemon => "info,zenoh=warn",
        0 => "warn,zenoh=error",
        1 => "info",
        _ => "debug",
    };
    asom_link::init_logging(&std::env::var("ASOM_LOG").unwrap_or_else(|_| level.to_string()));
    let result = match &cli.command {
        Command::Demo(args) => cli::demo::run(args),
        Command::Train(args) => cli::train::train(args),
        Command::Eval(args) => cli::train::eval(args),
        Command::Info(args) => cli::train::info(args),
        Command::Calibrate(args) => cli::calibrate::calibrate(args),
        Command::Reproduce(args) => cli::reproduce::run(args),
        Command::Streams(args) => cli::continuous::streams(args),
        Command::Convert(args) => cli::convert::run(args),
        Command::Recognizer(args) => asom_recognizer::run(args.clone()),
        Command::Ingest(args) => asom_ingest::run(args.clone()),
        Command::Watch(args) => cli::consumers::watch(args),
        Command::Record(args) => cli::consumers::record(args),
        Command::Status(args) => cli::consumers::status(args),
        Command::SwapModel(args) => cli::swap::run(args),
        Command::Loadtest(args) => cli::loadtest::run(args),
        Command::Router(args) => cli::router::run(args),
        Command::Dashboard(args) => asom_dashboard::run(args.clone()),
        Command::Layouts(args) => cli::layouts::run(args),
        Command::Config => {
            print!("{}", asom_model::PipelineConfig::default().to_toml());
            Ok(())
        }
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
