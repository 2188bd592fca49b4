//! `asom`: intention prediction from skeleton streams with an associative self-organizing map.
//!
//! Subcommands train and score models and run the demo; the model itself lives in the
//! `asom-model` crate, the synthetic actions in `asom-data`.

mod cli;

use std::process::ExitCode;

use clap::{Parser, Subcommand};
use tracing_subscriber::EnvFilter;

#[derive(Parser, Debug)]
#[command(name = "asom", version, about, long_about = None)]
struct Cli {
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
    /// Run the paper's experiments (Tables 2 and 3) on the real datasets.
    Reproduce(cli::reproduce::ReproduceArgs),
    /// Describe a model file.
    Info(cli::train::InfoArgs),
    /// Print the default pipeline config (the paper's Table 1) as TOML.
    Config,
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let level = match cli.verbose {
        0 => "warn",
        1 => "info",
        _ => "debug",
    };
    let filter = EnvFilter::try_from_env("ASOM_LOG").unwrap_or_else(|_| EnvFilter::new(level));
    // Colour only on a terminal: logs piped to files and CI stay plain text.
    let ansi = std::io::IsTerminal::is_terminal(&std::io::stderr());
    tracing_subscriber::fmt().with_env_filter(filter).with_writer(std::io::stderr).with_ansi(ansi).init();
    let result = match &cli.command {
        Command::Demo(args) => cli::demo::run(args),
        Command::Train(args) => cli::train::train(args),
        Command::Eval(args) => cli::train::eval(args),
        Command::Info(args) => cli::train::info(args),
        Command::Reproduce(args) => cli::reproduce::run(args),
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
