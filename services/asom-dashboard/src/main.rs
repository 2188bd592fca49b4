//! `asom-dashboard`: the dashboard on its own (also available as `asom dashboard`).
use clap::Parser;

#[derive(Parser)]
#[command(args_override_self = true, name = "asom-dashboard", version, about = "Serves a live web page of the recognizers' predictions, simulated trajectories and health")]
struct Cli {
    #[command(flatten)]
    args: asom_dashboard::DashboardArgs,
}

fn main() -> std::process::ExitCode {
    asom_link::service_main("asom-dashboard", |cli: Cli| asom_dashboard::run(cli.args))
}
