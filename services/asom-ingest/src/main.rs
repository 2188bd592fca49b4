//! `asom-ingest`: the capture-ingest process on its own (also available as `asom ingest`).
use clap::Parser;

#[derive(Parser)]
#[command(args_override_self = true, name = "asom-ingest", version, about = "Publishes skeleton frames (replay, synthetic or JSON Lines) to the recognizer")]
struct Cli {
    #[command(flatten)]
    args: asom_ingest::IngestArgs,
}

fn main() -> std::process::ExitCode {
    asom_link::service_main("asom-ingest", |cli: Cli| asom_ingest::run(cli.args))
}
