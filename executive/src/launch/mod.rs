//! The launcher: starts a run's processes as children of this one, joins the lockstep as
//! participant `executive`, records the log, watches the children, and on every way out
//! (success, failure, Ctrl-C, a lost child, an error, drop) holds the vehicle, stops the
//! children and removes every shared-memory file of the run.
//!
//! ```text
//! let mut session = Session::start(SessionConfig::new(nodes, out_dir))?;  // children ready
//! let mut hook = make_ports(session.node())?;                           // before the 1st step
//! while let Some(step) = session.next_step()? {                         // records the step
//!     ... session.node() ...
//!     session.step_done(&step)?;
//! }
//! drop(hook);                    // ports of the executive before the session
//! session.finish()?;
//! ```

mod child;

use std::collections::BTreeMap;
use std::fmt;
use std::path::PathBuf;
use std::time::{Duration, Instant};

use catena_bus::cleanup;
use catena_bus::msg::{ControlMode, ControllerGoal, Heartbeat, NodeState};
use catena_bus::os;
use catena_bus::{
    services, BusError, BusNode, NodeConfig, Params, Publisher, RecordError, Recorder,
    RecorderOptions, Step, StepWait, Subscriber,
};

use child::Child;

/// The lockstep participant name of the launcher process.
pub const EXECUTIVE: &str = "executive";

/// One process of the run: `catena node <name> --param ...`.
#[derive(Debug, Clone, PartialEq)]
pub struct NodeSpec {
    pub name: String,
    pub params: Params,
}

impl NodeSpec {
    pub fn new(name: impl Into<String>, params: Params) -> Self {
        Self {
            name: name.into(),
            params,
        }
    }
}

/// How to start a run.
#[derive(Debug, Clone)]
pub struct SessionConfig {
    /// Bus namespace; [`unique_namespace`] by default.
    pub namespace: String,
    pub nodes: Vec<NodeSpec>,
    /// The node that owns the lockstep clock (default `sim`). It gets `participants`.
    pub clock_owner: String,
    /// Lockstep participants; empty = every node but the clock owner, plus `executive`.
    pub participants: Vec<String>,
    /// Parameters given to every node (before its own).
    pub common_params: Params,
    /// Run directory (created): `log.mcap` goes here.
    pub out_dir: PathBuf,
    pub record: bool,
    pub recorder: RecorderOptions,
    /// Written into the log (keep it deterministic: no paths, no time, no namespace).
    pub metadata: BTreeMap<String, String>,
    /// Pace the clock at wall speed.
    pub realtime: bool,
    /// Children must be ready within this time.
    pub ready_timeout: Duration,
    /// A child whose heartbeat is older than this is lost.
    pub heartbeat_timeout: Duration,
    /// A child whose main thread has not called into the bus for this long is stalled
    /// (its heartbeat thread still beats); `None` = never.
    pub stall_timeout: Option<Duration>,
    /// Between SIGTERM and SIGKILL when stopping.
    pub stop_grace: Duration,
    /// The `catena` executable (default: this one).
    pub executable: Option<PathBuf>,
}

impl SessionConfig {
    pub fn new(nodes: Vec<NodeSpec>, out_dir: impl Into<PathBuf>) -> Self {
        Self {
            namespace: unique_namespace(),
            nodes,
            clock_owner: "sim".into(),
            participants: Vec::new(),
            common_params: Params::new(),
            out_dir: out_dir.into(),
            record: true,
            recorder: RecorderOptions::default(),
            metadata: BTreeMap::new(),
            realtime: false,
            ready_timeout: Duration::from_secs(30),
            heartbeat_timeout: Duration::from_secs(1),
            stall_timeout: Some(Duration::from_secs(30)),
            stop_grace: Duration::from_secs(1),
            executable: None,
        }
    }

    /// The participant list the clock owner waits for.
    pub fn resolved_participants(&self) -> Vec<String> {
        if !self.participants.is_empty() {
            return self.participants.clone();
        }
        let mut p: Vec<String> = self
            .nodes
            .iter()
            .filter(|n| n.name != self.clock_owner)
            .map(|n| n.name.clone())
            .collect();
        p.push(EXECUTIVE.into());
        p
    }
}

/// A namespace unique to this process and moment: `r<pid>-<hex>`.
pub fn unique_namespace() -> String {
    let nanos = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_nanos() as u64)
        .unwrap_or(0);
    format!("r{}-{:x}", std::process::id(), nanos & 0xffff_ffff_ffff)
}

/// Why a session failed.
#[derive(Debug)]
pub enum LaunchError {
    /// A child exited, or its heartbeat stopped for longer than the heartbeat timeout.
    ProcessLost {
        name: String,
        detail: String,
    },
    /// A child's main thread stopped calling into the bus (heartbeat thread alive).
    ProcessStalled {
        name: String,
        idle_s: f64,
    },
    /// Ctrl-C / SIGTERM.
    Interrupted,
    /// Children not ready in time.
    StartTimeout(Vec<String>),
    /// The clock owner stopped the clock.
    ClockStopped,
    Config(String),
    Spawn {
        name: String,
        source: std::io::Error,
    },
    Io {
        context: String,
        source: std::io::Error,
    },
    Bus(BusError),
    Record(RecordError),
}

impl LaunchError {
    /// Short reason code for mission reports: `process_lost:NAME`, `interrupted`, ...
    pub fn reason(&self) -> String {
        match self {
            LaunchError::ProcessLost { name, .. } => format!("process_lost:{name}"),
            LaunchError::ProcessStalled { name, .. } => format!("process_stalled:{name}"),
            LaunchError::Interrupted => "interrupted".into(),
            LaunchError::StartTimeout(_) => "start_timeout".into(),
            LaunchError::ClockStopped => "clock_stopped".into(),
            LaunchError::Config(_) => "config".into(),
            LaunchError::Spawn { name, .. } => format!("spawn_failed:{name}"),
            LaunchError::Io { .. } => "io".into(),
            LaunchError::Bus(_) => "bus".into(),
            LaunchError::Record(_) => "record".into(),
        }
    }
}

impl fmt::Display for LaunchError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            LaunchError::ProcessLost { name, detail } => {
                write!(f, "process_lost:{name}: {detail}")
            }
            LaunchError::ProcessStalled { name, idle_s } => write!(
                f,
                "process_stalled:{name}: no call into the bus for {idle_s:.1} s"
            ),
            LaunchError::Interrupted => write!(f, "interrupted"),
            LaunchError::StartTimeout(names) => {
                write!(f, "processes not ready in time: {}", names.join(", "))
            }
            LaunchError::ClockStopped => write!(f, "the clock owner stopped the clock"),
            LaunchError::Config(s) => write!(f, "session configuration: {s}"),
            LaunchError::Spawn { name, source } => write!(f, "starting node '{name}': {source}"),
            LaunchError::Io { context, source } => write!(f, "{context}: {source}"),
            LaunchError::Bus(e) => write!(f, "bus: {e}"),
            LaunchError::Record(e) => write!(f, "recording: {e}"),
        }
    }
}

/// The cause is part of the message (`Display`), so `source()` is left empty: printed with
/// `{:#}` nothing repeats.
impl std::error::Error for LaunchError {}

impl From<BusError> for LaunchError {
    fn from(e: BusError) -> Self {
        LaunchError::Bus(e)
    }
}

impl From<RecordError> for LaunchError {
    fn from(e: RecordError) -> Self {
        LaunchError::Record(e)
    }
}

/// What a finished session leaves.
#[derive(Debug, Clone, Default)]
pub struct SessionReport {
    pub namespace: String,
    pub steps: u64,
    pub last_time_ns: u64,
    pub log: Option<PathBuf>,
    pub logged_messages: u64,
    /// Files of the namespace still present after cleanup (should be empty).
    pub leftover_files: Vec<PathBuf>,
}

/// A running session. See the module documentation.
pub struct Session {
    cfg: SessionConfig,
    children: Vec<Child>,
    // Drop order matters: ports before the node.
    hold_pub: Option<Publisher<ControllerGoal>>,
    hb_sub: Option<Subscriber<Heartbeat>>,
    recorder: Option<Recorder>,
    node: Option<BusNode>,
    current: Option<Step>,
    last_step: Option<Step>,
    steps: u64,
    last_check: Instant,
    lost: bool,
    interrupted: bool,
    stopped: bool,
    report: SessionReport,
}

impl Session {
    /// Cleans stale files of killed runs, opens the executive's node (and the recorder),
    /// spawns every node and waits until all are ready. On error everything started is
    /// stopped and cleaned again.
    pub fn start(cfg: SessionConfig) -> Result<Session, LaunchError> {
        validate(&cfg)?;
        os::install_signal_handlers();
        let ns = cfg.namespace.clone();
        let cleaned = cleanup::clean_stale_namespaces(&[ns.as_str()], Duration::from_secs(1));
        if !cleaned.is_empty() {
            tracing::info!("cleaned stale bus files of {} killed run(s)", cleaned.len());
        }
        let pre = cleanup::clean_namespace(&ns)?;
        if pre.alive_nodes > 0 {
            return Err(LaunchError::Config(format!(
                "namespace '{ns}' is in use by {} live node(s): choose another --namespace",
                pre.alive_nodes
            )));
        }
        std::fs::create_dir_all(&cfg.out_dir).map_err(|e| LaunchError::Io {
            context: format!("creating {}", cfg.out_dir.display()),
            source: e,
        })?;
        let mut session = Session {
            report: SessionReport {
                namespace: ns.clone(),
                ..Default::default()
            },
            cfg,
            children: Vec::new(),
            hold_pub: None,
            hb_sub: None,
            recorder: None,
            node: None,
            current: None,
            last_step: None,
            steps: 0,
            last_check: Instant::now(),
            lost: false,
            interrupted: false,
            stopped: false,
        };
        // From here on, Drop stops whatever was started.
        session.open_executive()?;
        session.spawn_children()?;
        session.wait_ready()?;
        Ok(session)
    }

    fn open_executive(&mut self) -> Result<(), LaunchError> {
        let node = BusNode::open(&NodeConfig::lockstep(EXECUTIVE, &self.cfg.namespace))?;
        self.hb_sub = Some(node.subscriber::<Heartbeat>(services::HEARTBEAT)?);
        self.hold_pub = Some(node.publisher::<ControllerGoal>(services::CONTROLLER_GOAL)?);
        if self.cfg.record {
            let path = self.cfg.out_dir.join("log.mcap");
            self.recorder = Some(Recorder::create(
                &node,
                &path,
                self.cfg.recorder.clone(),
                &self.cfg.metadata,
            )?);
            self.report.log = Some(path);
        }
        self.node = Some(node);
        Ok(())
    }

    fn spawn_children(&mut self) -> Result<(), LaunchError> {
        let exe = match &self.cfg.executable {
            Some(p) => p.clone(),
            None => std::env::current_exe().map_err(|e| LaunchError::Io {
                context: "locating the catena executable".into(),
                source: e,
            })?,
        };
        let participants = self.cfg.resolved_participants().join(",");
        for spec in self.cfg.nodes.clone() {
            let mut params = self.cfg.common_params.clone();
            params.set("participants", participants.clone());
            params.set("realtime", self.cfg.realtime.to_string());
            params.merge(&spec.params);
            let child = Child::spawn(&exe, &spec.name, &self.cfg.namespace, &params)?;
            tracing::debug!("started {} (pid {})", spec.name, child.pid());
            self.children.push(child);
        }
        Ok(())
    }

    fn wait_ready(&mut self) -> Result<(), LaunchError> {
        let start = Instant::now();
        loop {
            if os::shutdown_requested() {
                self.interrupted = true;
                return Err(LaunchError::Interrupted);
            }
            self.check_children(false)?;
            let missing: Vec<String> = self
                .children
                .iter()
                .filter(|c| !c.is_ready())
                .map(|c| c.name().to_string())
                .collect();
            if missing.is_empty() {
                tracing::debug!(
                    "all {} processes ready in {:.3} s",
                    self.children.len(),
                    start.elapsed().as_secs_f64()
                );
                return Ok(());
            }
            if start.elapsed() > self.cfg.ready_timeout {
                return Err(LaunchError::StartTimeout(missing));
            }
            std::thread::sleep(Duration::from_millis(2));
        }
    }

    /// The executive's bus node: create the leaves' publishers and subscribers before the
    /// first [`Session::next_step`].
    pub fn node(&mut self) -> &mut BusNode {
        self.node
            .as_mut()
            .expect("the session's node lives until finish() or drop")
    }

    pub fn namespace(&self) -> &str {
        &self.cfg.namespace
    }

    pub fn out_dir(&self) -> &std::path::Path {
        &self.cfg.out_dir
    }

    /// Waits for the next step (watching the children meanwhile) and records it. `Ok(None)`
    /// when the clock owner ends the run on its own.
    pub fn next_step(&mut self) -> Result<Option<Step>, LaunchError> {
        if let Some(step) = self.current {
            self.step_done(&step)?;
        }
        loop {
            if os::shutdown_requested() {
                self.interrupted = true;
                return Err(LaunchError::Interrupted);
            }
            if self.last_check.elapsed() >= Duration::from_millis(5) {
                self.check_children(true)?;
            }
            let waited = self.node().wait_step(Duration::from_millis(10))?;
            match waited {
                StepWait::Step(step) => {
                    if let Some(rec) = self.recorder.as_mut() {
                        rec.record(&step)?;
                    }
                    self.current = Some(step);
                    self.last_step = Some(step);
                    self.steps += 1;
                    return Ok(Some(step));
                }
                StepWait::Timeout => {}
                StepWait::Shutdown => {
                    if os::shutdown_requested() {
                        self.interrupted = true;
                        return Err(LaunchError::Interrupted);
                    }
                    // The clock owner ended the run: wait briefly for it to exit cleanly so a
                    // crash is still told apart from an orderly end.
                    return Ok(None);
                }
            }
        }
    }

    /// Finishes the executive's part of `step` (after publishing its outputs).
    pub fn step_done(&mut self, step: &Step) -> Result<(), LaunchError> {
        if self.current.map(|s| s.index) != Some(step.index) {
            return Ok(()); // already done (next_step finishes a forgotten step)
        }
        self.current = None;
        self.node().step_done(step)?;
        if self.last_check.elapsed() > Duration::from_millis(10) {
            self.check_children(true)?;
        }
        Ok(())
    }

    /// Child liveness: exited, heartbeat too old, or main thread stalled.
    fn check_children(&mut self, running: bool) -> Result<(), LaunchError> {
        self.last_check = Instant::now();
        if let Some(sub) = self.hb_sub.as_mut() {
            for hb in sub.take(&Step::default()) {
                let name = catena_bus::msg::get_str(&hb.node);
                if let Some(c) = self.children.iter_mut().find(|c| c.name() == name) {
                    c.heartbeat(hb);
                }
            }
        }
        for c in &mut self.children {
            if let Some(status) = c.try_exit() {
                self.lost = true;
                return Err(LaunchError::ProcessLost {
                    name: c.name().to_string(),
                    detail: status,
                });
            }
            if let (Some(hb), Some(age)) = (c.last_heartbeat(), c.heartbeat_age()) {
                if age > self.cfg.heartbeat_timeout {
                    self.lost = true;
                    return Err(LaunchError::ProcessLost {
                        name: c.name().to_string(),
                        detail: format!("no heartbeat for {:.2} s", age.as_secs_f64()),
                    });
                }
                if running {
                    if let Some(limit) = self.cfg.stall_timeout {
                        let idle = Duration::from_millis(hb.idle_ms);
                        if idle > limit && hb.state != NodeState::Stopping as u8 {
                            self.lost = true;
                            return Err(LaunchError::ProcessStalled {
                                name: c.name().to_string(),
                                idle_s: idle.as_secs_f64(),
                            });
                        }
                    }
                }
            } else if c.age() > self.cfg.ready_timeout.max(self.cfg.heartbeat_timeout) {
                self.lost = true;
                return Err(LaunchError::ProcessLost {
                    name: c.name().to_string(),
                    detail: "never sent a heartbeat".into(),
                });
            }
        }
        Ok(())
    }

    /// Holds the vehicle, stops the children, closes the log and removes the run's files.
    pub fn finish(mut self) -> Result<SessionReport, LaunchError> {
        self.stop()
    }

    fn publish_hold(&mut self) {
        let step = self.current.or(self.last_step).unwrap_or_default();
        let goal = ControllerGoal {
            mode: ControlMode::Hold as u8,
            goal_id: u64::MAX,
            ..Default::default()
        };
        if let Some(p) = self.hold_pub.as_mut() {
            if let Err(e) = p.publish(&step, &goal) {
                tracing::warn!("could not publish the hold goal: {e}");
            }
        }
    }

    /// The shutdown sequence, run once (by `finish` or on drop).
    fn stop(&mut self) -> Result<SessionReport, LaunchError> {
        if self.stopped {
            return Ok(self.report.clone());
        }
        self.stopped = true;
        let mut first_error: Option<LaunchError> = None;
        // 1. Ask the controller to hold. If the clock still runs, let one more step go by so
        //    the controller acts on it and the log records it.
        if self.node.is_some() {
            self.publish_hold();
            if self.interrupted {
                os::clear_shutdown();
            }
            if !self.lost {
                if let Err(e) = self.final_step() {
                    tracing::debug!("final step after hold: {e}");
                }
            }
        }
        // 2. Close the log.
        if let Some(rec) = self.recorder.take() {
            match rec.finish() {
                Ok(s) => self.report.logged_messages = s.messages,
                Err(e) => first_error = Some(e.into()),
            }
        }
        // 3. Our own ports and node.
        self.hold_pub = None;
        self.hb_sub = None;
        self.node = None;
        // 4. Children: SIGTERM, grace, SIGKILL, reap.
        child::stop_all(&mut self.children, self.cfg.stop_grace);
        // 5. Files of the run. Retried briefly: another run's start may be cleaning the same
        //    dead nodes at this moment (then one of the two cleanups skips them).
        match cleanup::clean_namespace_retrying(
            &self.cfg.namespace,
            Duration::from_millis(200),
            |_| true,
        ) {
            Ok(r) if r.alive_nodes > 0 => tracing::warn!(
                "namespace '{}': {} node(s) still alive after stop",
                self.cfg.namespace,
                r.alive_nodes
            ),
            Ok(_) => {}
            Err(e) => tracing::warn!("cleaning namespace '{}': {e}", self.cfg.namespace),
        }
        self.report.leftover_files = cleanup::namespace_files(&self.cfg.namespace);
        if !self.report.leftover_files.is_empty() {
            tracing::warn!(
                "files of namespace '{}' left: {:?}",
                self.cfg.namespace,
                self.report.leftover_files
            );
        }
        self.report.steps = self.steps;
        self.report.last_time_ns = self.last_step.map(|s| s.time_ns).unwrap_or(0);
        match first_error {
            Some(e) => Err(e),
            None => Ok(self.report.clone()),
        }
    }

    /// After the hold: finish the current step and record the next one (up to 1 s).
    fn final_step(&mut self) -> Result<(), LaunchError> {
        if self.last_step.is_none() {
            return Ok(());
        }
        if let Some(step) = self.current.take() {
            self.node().step_done(&step)?;
        }
        let deadline = Instant::now() + Duration::from_secs(1);
        while Instant::now() < deadline {
            if os::shutdown_requested() {
                return Err(LaunchError::Interrupted);
            }
            self.check_children(true)?;
            match self.node().wait_step(Duration::from_millis(10))? {
                StepWait::Step(step) => {
                    if let Some(rec) = self.recorder.as_mut() {
                        rec.record(&step)?;
                    }
                    self.last_step = Some(step);
                    self.steps += 1;
                    return Ok(());
                }
                StepWait::Timeout => {}
                StepWait::Shutdown => return Ok(()),
            }
        }
        Ok(())
    }
}

impl Drop for Session {
    fn drop(&mut self) {
        if let Err(e) = self.stop() {
            tracing::warn!("stopping the session: {e}");
        }
    }
}

fn validate(cfg: &SessionConfig) -> Result<(), LaunchError> {
    let config = |e: BusError| LaunchError::Config(e.to_string());
    catena_bus::node::validate_namespace(&cfg.namespace).map_err(config)?;
    let mut seen = std::collections::BTreeSet::new();
    for n in &cfg.nodes {
        catena_bus::node::validate_node_name(&n.name).map_err(config)?;
        if n.name == EXECUTIVE {
            return Err(LaunchError::Config(format!(
                "'{EXECUTIVE}' is the launcher itself, not a node to start"
            )));
        }
        if !seen.insert(n.name.as_str()) {
            return Err(LaunchError::Config(format!(
                "node '{}' listed twice",
                n.name
            )));
        }
    }
    if !seen.contains(cfg.clock_owner.as_str()) {
        return Err(LaunchError::Config(format!(
            "the clock owner '{}' is not among the nodes ({})",
            cfg.clock_owner,
            cfg.nodes
                .iter()
                .map(|n| n.name.as_str())
                .collect::<Vec<_>>()
                .join(", ")
        )));
    }
    let participants = cfg.resolved_participants();
    if !participants.iter().any(|p| p == EXECUTIVE) {
        return Err(LaunchError::Config(format!(
            "participants must include '{EXECUTIVE}' (the launcher steps with the clock)"
        )));
    }
    if participants.contains(&cfg.clock_owner) {
        return Err(LaunchError::Config(format!(
            "the clock owner '{}' cannot be a participant",
            cfg.clock_owner
        )));
    }
    Ok(())
}
