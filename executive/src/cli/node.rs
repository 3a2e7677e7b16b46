//! `catena node NAME`: one vehicle-side process, as launched by `catena run` or by hand on the
//! vehicle.
//!
//! ```text
//! catena node NAME [--namespace NS] [--clock lockstep|wall] [--period-s X] [--param key=value ...]
//! ```
//! Vehicle processes: `sim`, `navigator`, `perception`, `planner`, `controller`; recorded
//! sensor data: `aris-replay` (an `.aris` file on the FLS service, see `catena_aris::node`).
//! Diagnostic processes (no vehicle logic; for tests, benchmarks and checking a bus by hand):
//! `clock` (lockstep clock owner standing in for the simulator), `talker`, `listener`,
//! `fls-echo` (see `catena_bus::diag`).
//!
//! Exit status: 0 when the node returns, or when it ends with an error after a shutdown was
//! requested (SIGTERM/SIGINT or the clock owner stopping); 1 on any other error.

use std::process::ExitCode;
use std::time::Duration;

use anyhow::{bail, Context};
use catena_bus::{diag, os, ClockSource, NodeConfig, Params};

#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum ClockArg {
    /// Simulated time from the clock owner (deterministic).
    Lockstep,
    /// Wall time, one step every --period-s.
    Wall,
}

#[derive(clap::Args, Debug)]
pub struct NodeArgs {
    /// Process to run: sim, navigator, perception, planner, controller; recorded sensor data:
    /// aris-replay; diagnostic: clock, talker, listener, fls-echo.
    pub name: String,
    /// Bus namespace (runs in different namespaces never see each other).
    #[arg(long, default_value = "vehicle")]
    pub namespace: String,
    /// Time source.
    #[arg(long, value_enum, default_value = "wall")]
    pub clock: ClockArg,
    /// Step period on the wall clock, s.
    #[arg(long, default_value_t = 0.01)]
    pub period_s: f64,
    /// Node parameter (repeatable).
    #[arg(long = "param", value_name = "KEY=VALUE")]
    pub params: Vec<String>,
    /// Name on the bus, when it differs from the process kind (e.g. two talkers).
    #[arg(long = "as", value_name = "NAME")]
    pub bus_name: Option<String>,
}

/// Every process kind `catena node` knows, for help and error messages.
pub const NODE_KINDS: &[&str] = &[
    "sim",
    "navigator",
    "perception",
    "planner",
    "controller",
    "aris-replay",
    "clock",
    "talker",
    "listener",
    "fls-echo",
];

pub fn run(a: NodeArgs) -> anyhow::Result<ExitCode> {
    // Arguments first, before a node loads its world or configuration.
    if !NODE_KINDS.contains(&a.name.as_str()) {
        bail!(
            "unknown node '{}'; known: {}",
            a.name,
            NODE_KINDS.join(", ")
        );
    }
    catena_bus::node::validate_namespace(&a.namespace)?;
    if let Some(n) = &a.bus_name {
        catena_bus::node::validate_node_name(n)?;
    }
    let params = Params::parse(&a.params)?;
    let clock = match a.clock {
        ClockArg::Lockstep => ClockSource::Lockstep,
        ClockArg::Wall => {
            if !(a.period_s.is_finite() && (1e-6..=60.0).contains(&a.period_s)) {
                bail!("--period-s must be within 1e-6..=60 s, got {}", a.period_s);
            }
            ClockSource::Wall {
                period: Duration::from_secs_f64(a.period_s),
            }
        }
    };
    let cfg = NodeConfig::new(
        a.bus_name.clone().unwrap_or_else(|| a.name.clone()),
        a.namespace.clone(),
        clock,
    );
    let span = tracing::info_span!("node", name = %cfg.name);
    let _enter = span.enter();
    let parent = os::parent_pid();
    let result = dispatch(&a.name, &cfg, &params);
    clean_after(&cfg.namespace, parent);
    match result {
        Ok(()) => Ok(ExitCode::SUCCESS),
        Err(e) if os::shutdown_requested() => {
            tracing::debug!("stopped on request: {e:#}");
            Ok(ExitCode::SUCCESS)
        }
        Err(e) if is_bus_shutdown(&e) => {
            tracing::debug!("stopped with the clock: {e:#}");
            Ok(ExitCode::SUCCESS)
        }
        Err(e) => Err(e.context(format!("node '{}'", cfg.name))),
    }
}

/// After the node's own files went with it: if it was the last process of the namespace,
/// removes what iceoryx2 leaves behind (the global management file, stale files of dead peers).
///
/// A launcher killed outright (SIGKILL) can still look alive for a while: the parent-death
/// signal comes when its main thread exits, and its node monitors are released only when its
/// last thread has gone. A child stopped that way waits for them (up to
/// [`ORPHAN_CLEANUP_WAIT`]), or nobody would remove the run's files before the next start.
fn clean_after(namespace: &str, parent_at_start: u32) {
    let r = catena_bus::cleanup::clean_namespace_retrying(namespace, ORPHAN_CLEANUP_WAIT, |r| {
        !r.swept() && os::parent_exited(parent_at_start)
    });
    match r {
        Ok(r) => tracing::debug!("namespace '{namespace}' on exit: {r:?}"),
        Err(e) => tracing::debug!("cleaning namespace '{namespace}': {e}"),
    }
}

/// How long a child whose launcher died waits for the launcher's nodes to be released.
const ORPHAN_CLEANUP_WAIT: Duration = Duration::from_secs(3);

/// The one place that maps a process kind to its crate.
fn dispatch(name: &str, cfg: &NodeConfig, params: &Params) -> anyhow::Result<()> {
    match name {
        "navigator" => catena_navigator::node::run_node(cfg, params).context("navigator")?,
        "planner" => catena_planner::node::run_node(cfg, params).context("planner")?,
        "controller" => catena_controller::node::run_node(cfg, params).context("controller")?,
        "sim" => catena_sim::node::run_node(cfg, params).context("sim")?,
        "perception" => catena_perception::node::run_node(cfg, params).context("perception")?,
        "aris-replay" => catena_aris::node::run_node(cfg, params).context("aris-replay")?,
        // Diagnostic nodes.
        "clock" => diag::run_clock(cfg, params)?,
        "talker" => diag::run_talker(cfg, params)?,
        "listener" => diag::run_listener(cfg, params)?,
        "fls-echo" => diag::run_fls_echo(cfg, params)?,
        other => bail!("unknown node '{other}'; known: {}", NODE_KINDS.join(", ")),
    }
    Ok(())
}

fn is_bus_shutdown(e: &anyhow::Error) -> bool {
    e.chain().any(|c| {
        c.downcast_ref::<catena_bus::BusError>()
            .is_some_and(|b| b.is_shutdown())
    })
}
