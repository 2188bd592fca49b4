//! The demo's live part: recognizer, ingest and watch as real processes on loopback.

use std::path::PathBuf;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use anyhow::{bail, Context, Result};
use asom_data::select::SyntheticArgs;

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

/// Child processes that are stopped (SIGTERM, then SIGKILL) when dropped: on success once
/// they are done, and if the run fails half way.
#[derive(Default)]
pub struct Children(Vec<(&'static str, Child)>);

impl Children {
    pub fn spawn(&mut self, name: &'static str, command: &mut Command) -> Result<()> {
        let child = command.spawn().with_context(|| format!("starting the {name}"))?;
        self.0.push((name, child));
        Ok(())
    }

    pub fn get(&mut self, name: &str) -> &mut Child {
        &mut self.0.iter_mut().find(|(n, _)| *n == name).expect("spawned").1
    }
}

impl Drop for Children {
    fn drop(&mut self) {
        // Last started first: the ingest stops before the recognizer it feeds.
        for (_, child) in self.0.iter_mut().rev() {
            if matches!(child.try_wait(), Ok(None)) {
                terminate(child);
                if wait_for(child, Duration::from_secs(3)).is_none() {
                    let _ = child.kill();
                    let _ = child.wait();
                }
            }
        }
    }
}

fn terminate(child: &Child) {
    // SAFETY: kill(2) with a pid we spawned and still own; it has no memory effects.
    unsafe {
        libc::kill(child.id() as libc::pid_t, libc::SIGTERM);
    }
}

fn wait_for(child: &mut Child, limit: Duration) -> Option<std::process::ExitStatus> {
    let until = Instant::now() + limit;
    while Instant::now() < until {
        if let Ok(Some(status)) = child.try_wait() {
            return Some(status);
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    None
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
    let mut children = Children(Vec::new());
    if let Some(address) = &plan.dashboard {
        return with_dashboard(plan, &exe, &endpoint, &prefix, &model, &synthetic, address, children);
    }
    if !plan.quiet {
        println!("\nlive: recognizer, ingest ({} synthetic streams of new subjects, {} s at 30 fps) and watch on {endpoint}", plan.streams, plan.seconds);
        println!("      process logs in {}/{{recognizer,ingest}}.log\n", plan.out_dir.display());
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
    // The ingest is done: stop the recognizer the way an operator would, and let the watch
    // see its liveliness token go.
    let recognizer = children.get("recognizer");
    terminate(recognizer);
    let status = wait_for(recognizer, Duration::from_secs(10)).context("the recognizer did not stop within 10 s of SIGTERM")?;
    if !status.success() {
        bail!("the recognizer exited with {status}; see {}/recognizer.log", plan.out_dir.display());
    }
    let watch = children.get("watch");
    let status = wait_for(watch, Duration::from_secs(10)).context("the watch did not exit after the recognizer left")?;
    if !status.success() {
        bail!("the watch exited with {status}");
    }
    if !plan.quiet {
        println!("\nlive part done: every process exited cleanly");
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
    let mut dashboard = Command::new(exe)
        .args(["dashboard", "--connect", endpoint, "--http", address])
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(log_file(&plan.out_dir, "dashboard.log")?)
        .spawn()
        .context("starting the dashboard")?;
    let mut first = String::new();
    if let Some(out) = dashboard.stdout.take() {
        std::io::BufRead::read_line(&mut std::io::BufReader::new(out), &mut first).context("reading the dashboard's address")?;
    }
    children.0.push(("dashboard", dashboard));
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
    let runtime = tokio::runtime::Builder::new_current_thread().enable_all().build().context("starting the signal runtime")?;
    runtime.block_on(asom_link::wait_for_signal());
    // Dropping the children stops each with SIGTERM: the recognizer publishes its finals.
    drop(children);
    println!("live part done");
    Ok(())
}
