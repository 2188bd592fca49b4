//! `asom-recognizer`: the daemon on its own (also available as `asom recognizer`).
use clap::Parser;

#[derive(Parser)]
#[command(args_override_self = true, name = "asom-recognizer", version, about = "Predicts intended actions from skeleton streams and publishes them over Zenoh")]
struct Cli {
    #[command(flatten)]
    args: asom_recognizer::RecognizerArgs,
}

fn main() -> std::process::ExitCode {
    asom_link::service_main("asom-recognizer", |cli: Cli| asom_recognizer::run(cli.args))
}
