//! `asom-recognizer`: the daemon on its own (also available as `asom recognizer`).
use clap::Parser;

#[derive(Parser)]
#[command(args_override_self = true, name = "asom-recognizer", version, about = "Predicts intended actions from skeleton streams and publishes them over Zenoh")]
struct Cli {
    #[command(flatten)]
    args: asom_recognizer::RecognizerArgs,
}

fn main() -> std::process::ExitCode {
    tracing_subscriber_init();
    match asom_recognizer::run(Cli::parse_from(match asom_link::expand_settings(std::env::args_os().collect()) {
        Ok(a) => a,
        Err(e) => {
            eprintln!("error: {e}");
            return std::process::ExitCode::FAILURE;
        }
    })
    .args) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("asom-recognizer: {e:#}");
            std::process::ExitCode::FAILURE
        }
    }
}

fn tracing_subscriber_init() {
    // The standalone binary logs at info unless RUST_LOG-style ASOM_LOG says otherwise.
    let filter = std::env::var("ASOM_LOG").unwrap_or_else(|_| "info".into());
    asom_link::init_logging(&filter);
}
