//! The demo's live part: recognizer, ingest and watch as real processes on loopback.

use std::path::PathBuf;
use std::process::{Command, Stdio};
use std::time::Duration;

use anyhow::{bail, Context, Result};
use asom_data::select::SyntheticArgs;
use asom_experiments::processes::{terminate, wait_for, Children};

pub struct LivePlan {
    pub model: PathBuf,
    pub out_dir: PathBuf,
    pub streams: usize,
    pub seconds: f64,
    pub port: u16,
    pub synthetic: SyntheticArgs,
    /// Keep stdout for JSON: the watch's view goes to a log file instead.
    pub quiet: bool,
    /// Serve the web dashboard here and stream until interrupted, instead of the watch.
    pub dashboard: Option<String>,
}

fn log_file(dir: &std::path::Path, name: &str) -> Result<std::fs::File> {
    let path = dir.join(name);
    std::fs::File::create(&path).with_context(|| format!("creating {}", path.display()))
}

pub fn run(plan: &LivePlan) -> Result<()> {
    let exe = std::env::current_exe().context("finding the asom binary")?;
    let endpoint = format!("tcp/127.0.0.1:{}", plan.port);
    // Our own shared-memory namespace: nothing of another run or deployment is touched.
    let prefix = format!("asom_demo_{}", std::process::id());
    let model = plan.model.display().to_string();
    let synthetic = [
        "--data-seed".to_string(), plan.synthetic.data_seed.to_string(),
        "--subjects".into(), plan.synthetic.subjects.to_string(),
        "--repetitions".into(), plan.synthetic.repetitions.to_string(),
    ];
    // Dropped after the children: their shared-memory files go with the run.
    let _domain = asom_link::iceoryx::PerRunDomain::new(&prefix)?;
    let mut children = Children::default();
    if let Some(address) = &plan.dashboard {
        return with_dashboard(plan, &exe, &endpoint, &prefix, &model, &synthetic, address, children);
    }
    if !plan.quiet {
        println!("\nlive: recognizer, ingest ({} synthetic streams of new subjects and one continuous performer, stream 1000, {} s at 30 fps) and watch on {endpoint}", plan.streams, plan.seconds);
        println!("      process logs in {}/{{recognizer,ingest,ingest-continuous}}.log\n", plan.out_dir.display());
    }
    children.spawn(
        "recognizer",
        Command::new(&exe)
            .args(["recognizer", "--model", &model, "--id", "demo", "--listen", &endpoint, "--iceoryx-prefix", &prefix])
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(log_file(&plan.out_dir, "recognizer.log")?),
    )?;
    let watch_out = if plan.quiet { Stdio::from(log_file(&plan.out_dir, "watch.log")?) } else { Stdio::inherit() };
    children.spawn(
        "watch",
        Command::new(&exe)
            .args(["watch", "--connect", &endpoint, "--exit-with-recognizer", "--rows", "12"])
            .args(["--duration", &(plan.seconds + 60.0).to_string()])
            .stdin(Stdio::null())
            .stdout(watch_out),
    )?;
    // Beside the marked performances, one continuous performer (stream 1000, no START / END):
    // the recognizer finds its actions, the watch names each with when it became right.
    children.spawn(
        "continuous ingest",
        Command::new(&exe)
            .args(["ingest", "--source", "synthetic", "--continuous", "--iceoryx-prefix", &prefix])
            .args(["--streams", "1", "--stream-base", "1000", "--duration", &plan.seconds.to_string()])
            .args(&synthetic)
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(log_file(&plan.out_dir, "ingest-continuous.log")?),
    )?;
    let ingest = Command::new(&exe)
        .args(["ingest", "--source", "synthetic", "--iceoryx-prefix", &prefix])
        .args(["--streams", &plan.streams.to_string(), "--duration", &plan.seconds.to_string()])
        .args(&synthetic)
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(log_file(&plan.out_dir, "ingest.log")?)
        .status()
        .context("running the ingest")?;
    if !ingest.success() {
        bail!("the ingest failed ({ingest}); see {}/ingest.log", plan.out_dir.display());
    }
    stop_in_order(&mut children, &plan.out_dir)?;
    if !plan.quiet {
        println!("\nlive part done: every process exited cleanly");
    }
    Ok(())
}

/// After the marked ingest: wait for the continuous one, then stop the recognizer the way an
/// operator would, and let the watch see its liveliness token go.
fn stop_in_order(children: &mut Children, out_dir: &std::path::Path) -> Result<()> {
    let continuous = children.get("continuous ingest").context("the continuous ingest was started")?;
    match wait_for(continuous, Duration::from_secs(30)) {
        Some(status) if status.success() => {}
        other => bail!("the continuous ingest failed ({other:?}); see {}/ingest-continuous.log", out_dir.display()),
    }
    let recognizer = children.get("recognizer").context("the recognizer was started")?;
    terminate(recognizer);
    let status = wait_for(recognizer, Duration::from_secs(10)).context("the recognizer did not stop within 10 s of SIGTERM")?;
    if !status.success() {
        bail!("the recognizer exited with {status}; see {}/recognizer.log", out_dir.display());
    }
    let watch = children.get("watch").context("the watch was started")?;
    let status = wait_for(watch, Duration::from_secs(10)).context("the watch did not exit after the recognizer left")?;
    if !status.success() {
        bail!("the watch exited with {status}");
    }
    Ok(())
}

/// The live part watched in a browser: recognizer, dashboard and an ingest that streams until
/// the user interrupts; then everything stops as an operator would stop it.
#[allow(clippy::too_many_arguments)]
fn with_dashboard(
    plan: &LivePlan,
    exe: &std::path::Path,
    endpoint: &str,
    prefix: &str,
    model: &str,
    synthetic: &[String],
    address: &str,
    mut children: Children,
) -> Result<()> {
    children.spawn(
        "recognizer",
        Command::new(exe)
            .args(["recognizer", "--model", model, "--id", "demo", "--listen", endpoint, "--iceoryx-prefix", prefix, "--trace-activity"])
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(log_file(&plan.out_dir, "recognizer.log")?),
    )?;
    children.spawn(
        "dashboard",
        Command::new(exe)
            .args(["dashboard", "--connect", endpoint, "--http", address])
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(log_file(&plan.out_dir, "dashboard.log")?),
    )?;
    let mut first = String::new();
    if let Some(out) = children.get("dashboard").and_then(|c| c.stdout.take()) {
        std::io::BufRead::read_line(&mut std::io::BufReader::new(out), &mut first).context("reading the dashboard's address")?;
    }
    let url = first.trim().strip_prefix("dashboard: ").map(str::to_string);
    let Some(url) = url else {
        bail!("the dashboard did not start; see {}/dashboard.log", plan.out_dir.display());
    };
    children.spawn(
        "ingest",
        Command::new(exe)
            .args(["ingest", "--source", "synthetic", "--iceoryx-prefix", prefix])
            .args(["--streams", &plan.streams.to_string(), "--duration", "0"])
            .args(synthetic)
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(log_file(&plan.out_dir, "ingest.log")?),
    )?;
    println!("\nlive: {} synthetic streams of new subjects at 30 fps, recognizer on {endpoint}", plan.streams);
    println!("      open {url} to watch; Ctrl-C stops (process logs in {}/)", plan.out_dir.display());
    let runtime = asom_link::runtime(0).context("starting the signal runtime")?;
    runtime.block_on(asom_link::wait_for_signal());
    // Dropping the children stops each with SIGTERM: the recognizer publishes its finals.
    drop(children);
    println!("live part done");
    Ok(())
}
