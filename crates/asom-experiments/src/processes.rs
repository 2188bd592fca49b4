//! Child processes of a run (the demo's and the load test's recognizer, ingest, watch):
//! stopped with SIGTERM, then SIGKILL, when the run ends or fails half way.

use std::process::{Child, Command};
use std::time::{Duration, Instant};

use crate::error::{ExperimentError, Result};

/// Child processes that are stopped (SIGTERM, then SIGKILL) when dropped: on success once
/// they are done, and if the run fails half way.
#[derive(Default)]
pub struct Children(Vec<(&'static str, Child)>);

impl Children {
    pub fn spawn(&mut self, name: &'static str, command: &mut Command) -> Result<()> {
        let child = command.spawn().map_err(|e| ExperimentError::Loadtest(format!("starting the {name}: {e}")))?;
        self.0.push((name, child));
        Ok(())
    }

    /// The child spawned under `name`.
    pub fn get(&mut self, name: &str) -> Option<&mut Child> {
        self.0.iter_mut().find(|(n, _)| *n == name).map(|(_, c)| c)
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

/// Asks a child to stop (SIGTERM).
pub fn terminate(child: &Child) {
    // SAFETY: kill(2) with a pid we spawned and still own; it has no memory effects.
    unsafe {
        libc::kill(child.id() as libc::pid_t, libc::SIGTERM);
    }
}

/// The child's exit status once it has exited, or `None` after `limit`.
pub fn wait_for(child: &mut Child, limit: Duration) -> Option<std::process::ExitStatus> {
    let until = Instant::now() + limit;
    while Instant::now() < until {
        if let Ok(Some(status)) = child.try_wait() {
            return Some(status);
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    None
}

