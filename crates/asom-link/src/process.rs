//! What every asom process does the same way: its `main` (settings, flags, logging, one error
//! line), its logging, its async runtime, and how it is told to stop.

/// The `main` of a standalone service binary: `--settings` expansion, flag parsing, logging
/// (info unless ASOM_LOG says otherwise), and one error line naming the binary on failure.
#[cfg(feature = "cli")]
pub fn service_main<C: clap::Parser, E: std::fmt::Display>(name: &str, run: impl FnOnce(C) -> Result<(), E>) -> std::process::ExitCode {
    let args = match crate::settings::expand_settings(std::env::args_os().collect()) {
        Ok(a) => a,
        Err(e) => {
            eprintln!("{name}: {e}");
            return std::process::ExitCode::FAILURE;
        }
    };
    let cli = C::parse_from(args);
    init_logging(&std::env::var("ASOM_LOG").unwrap_or_else(|_| "info,zenoh=warn".into()));
    match run(cli) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            // `{:#}` prints an anyhow error with its whole chain of context.
            eprintln!("{name}: {e:#}");
            std::process::ExitCode::FAILURE
        }
    }
}

/// Logging for every asom process: `tracing` to stderr, filtered by `filter` (e.g. `info`,
/// `asom_recognizer=debug`), plain text when stderr is not a terminal.
pub fn init_logging(filter: &str) {
    use std::io::IsTerminal;
    let filter = tracing_subscriber::EnvFilter::try_new(filter).unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info"));
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .with_ansi(std::io::stderr().is_terminal())
        .try_init();
}

/// The async runtime of a process: `worker_threads` Zenoh / tokio threads, or with 0 one on
/// the calling thread (enough for a process that only waits for a signal).
pub fn runtime(worker_threads: usize) -> std::io::Result<tokio::runtime::Runtime> {
    let mut builder = if worker_threads == 0 {
        tokio::runtime::Builder::new_current_thread()
    } else {
        let mut b = tokio::runtime::Builder::new_multi_thread();
        b.worker_threads(worker_threads);
        b
    };
    builder.enable_all().build()
}

/// Resolves on SIGINT or SIGTERM (Ctrl-C elsewhere): how every asom process is told to stop.
pub async fn wait_for_signal() {
    #[cfg(unix)]
    {
        use tokio::signal::unix::{signal, SignalKind};
        match signal(SignalKind::terminate()) {
            Ok(mut term) => {
                tokio::select! {
                    _ = tokio::signal::ctrl_c() => {}
                    _ = term.recv() => {}
                }
            }
            Err(_) => {
                let _ = tokio::signal::ctrl_c().await;
            }
        }
    }
    #[cfg(not(unix))]
    {
        let _ = tokio::signal::ctrl_c().await;
    }
}

