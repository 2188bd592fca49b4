//! `asom-ingest`: the capture-ingest process on its own (also available as `asom ingest`).
use clap::Parser;

#[derive(Parser)]
#[command(args_override_self = true, name = "asom-ingest", version, about = "Publishes skeleton frames (replay, synthetic or JSON Lines) to the recognizer")]
struct Cli {
    #[command(flatten)]
    args: asom_ingest::IngestArgs,
}

fn main() -> std::process::ExitCode {
    asom_link::init_logging(&std::env::var("ASOM_LOG").unwrap_or_else(|_| "info".into()));
    match asom_ingest::run(Cli::parse_from(match asom_link::expand_settings(std::env::args_os().collect()) {
        Ok(a) => a,
        Err(e) => {
            eprintln!("error: {e}");
            return std::process::ExitCode::FAILURE;
        }
    })
    .args) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("asom-ingest: {e:#}");
            std::process::ExitCode::FAILURE
        }
    }
}
