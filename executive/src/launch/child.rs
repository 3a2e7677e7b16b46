//! One child process of a session.

use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use catena_bus::msg::{Heartbeat, NodeState};
use catena_bus::{os, Params};

use super::LaunchError;

pub(super) struct Child {
    name: String,
    process: std::process::Child,
    started: Instant,
    last_hb: Option<Heartbeat>,
    /// When the launcher received `last_hb` (monotonic: a step of the wall clock must not
    /// look like a silent process).
    last_hb_at: Option<Instant>,
    ready: bool,
    exit: Option<String>,
}

impl Child {
    /// `exe node <name> --namespace <ns> --clock lockstep --param k=v ...`, in a process group
    /// of its own, SIGTERM when the launcher dies.
    pub(super) fn spawn(
        exe: &Path,
        name: &str,
        namespace: &str,
        params: &Params,
    ) -> Result<Child, LaunchError> {
        let mut cmd = Command::new(exe);
        cmd.arg("node")
            .arg(name)
            .arg("--namespace")
            .arg(namespace)
            .arg("--clock")
            .arg("lockstep");
        for p in params.to_args() {
            cmd.arg("--param").arg(p);
        }
        cmd.stdin(Stdio::null());
        os::configure_child(&mut cmd);
        let process = cmd.spawn().map_err(|e| LaunchError::Spawn {
            name: name.to_string(),
            source: e,
        })?;
        Ok(Child {
            name: name.to_string(),
            process,
            started: Instant::now(),
            last_hb: None,
            last_hb_at: None,
            ready: false,
            exit: None,
        })
    }

    pub(super) fn name(&self) -> &str {
        &self.name
    }

    pub(super) fn pid(&self) -> u32 {
        self.process.id()
    }

    pub(super) fn age(&self) -> Duration {
        self.started.elapsed()
    }

    pub(super) fn is_ready(&self) -> bool {
        self.ready
    }

    pub(super) fn heartbeat(&mut self, hb: Heartbeat) {
        if hb.pid != self.process.id() {
            return; // an earlier process of the same name, or a stranger
        }
        if hb.state == NodeState::Ready as u8 || hb.state == NodeState::Running as u8 {
            self.ready = true;
        }
        self.last_hb = Some(hb);
        self.last_hb_at = Some(Instant::now());
    }

    /// Time since the last heartbeat was received, `None` before the first.
    pub(super) fn heartbeat_age(&self) -> Option<Duration> {
        self.last_hb_at.map(|t| t.elapsed())
    }

    pub(super) fn last_heartbeat(&self) -> Option<&Heartbeat> {
        self.last_hb.as_ref()
    }

    /// `Some(description)` once the process has exited.
    pub(super) fn try_exit(&mut self) -> Option<String> {
        if self.exit.is_none() {
            match self.process.try_wait() {
                Ok(Some(status)) => self.exit = Some(describe(status)),
                Ok(None) => {}
                Err(e) => self.exit = Some(format!("cannot be waited for: {e}")),
            }
        }
        self.exit.clone()
    }
}

fn describe(status: std::process::ExitStatus) -> String {
    use std::os::unix::process::ExitStatusExt;
    match (status.code(), status.signal()) {
        (Some(c), _) => format!("exited with status {c}"),
        (None, Some(s)) => format!("killed by signal {s}"),
        _ => format!("ended ({status})"),
    }
}

/// SIGTERM to every running child (its whole process group), up to `grace` for them to exit,
/// then SIGKILL; every child is reaped.
pub(super) fn stop_all(children: &mut [Child], grace: Duration) {
    for c in children.iter_mut() {
        if c.try_exit().is_none() {
            if let Err(e) = os::signal_group(c.pid(), os::SIGTERM) {
                tracing::debug!("SIGTERM to {}: {e}", c.name);
            }
        }
    }
    let deadline = Instant::now() + grace;
    while Instant::now() < deadline {
        if children.iter_mut().all(|c| c.try_exit().is_some()) {
            break;
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    for c in children.iter_mut() {
        if c.try_exit().is_none() {
            tracing::warn!(
                "node '{}' did not stop within {:.1} s: killing it",
                c.name,
                grace.as_secs_f64()
            );
            let _ = os::signal_group(c.pid(), os::SIGKILL);
            let _ = c.process.kill();
            match c.process.wait() {
                Ok(s) => c.exit = Some(describe(s)),
                Err(e) => c.exit = Some(format!("cannot be waited for: {e}")),
            }
        }
        tracing::debug!(
            "node '{}': {}",
            c.name,
            c.exit.as_deref().unwrap_or("unknown")
        );
    }
}
