//! `catena run MISSION`: start the run's processes (the simulated vehicle by default), step
//! with them in lockstep, record `RUN_DIR/log.mcap`, and end with an outcome.
//!
//! The per-step mission logic is a [`MissionHook`] (the behaviour tree will be one); this
//! file owns the process side: arguments, session, the step loop, the outcome and exit code.
//! The first hook, [`TimedHook`], runs for `--set duration_s=S` of simulated time and reports
//! the phase on `mission/status`.

use std::ops::ControlFlow;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::{bail, Context};
use catena_bus::msg::{fixed_str, MissionStatus};
use catena_bus::{services, BusNode, Params, Publisher, Step};

use crate::launch::{LaunchError, NodeSpec, Session, SessionConfig};

#[derive(clap::Args, Debug)]
pub struct RunArgs {
    /// Mission: a tree file (e.g. trees/horizontal.yaml) or a mission name.
    pub mission: String,
    /// World to simulate (built-in name or file).
    #[arg(long, default_value = "harbor-horizontal")]
    pub world: String,
    /// Seed of every random process of the run.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Run directory, new or empty (default runs/<mission>-<seed>-<n>, first free n).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// A setting (repeatable): `NODE.KEY=VALUE` is parameter KEY of the launched node NODE
    /// (e.g. `navigator.landmarks=false`); any other `KEY=VALUE` is for the mission.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub set: Vec<String>,
    /// Pace the simulation at wall-clock speed.
    #[arg(long)]
    pub realtime: bool,
    /// Bus namespace (default: unique to this run).
    #[arg(long)]
    pub namespace: Option<String>,
    /// Processes to start.
    #[arg(
        long,
        value_delimiter = ',',
        default_value = "sim,navigator,perception,planner,controller"
    )]
    pub nodes: Vec<String>,
    /// The process that owns the lockstep clock (`clock` is the diagnostic stand-in for `sim`).
    #[arg(long, default_value = "sim")]
    pub clock_owner: String,
    /// Simulation step, s.
    #[arg(long, default_value_t = 0.01)]
    pub dt_s: f64,
    /// Do not record log.mcap.
    #[arg(long)]
    pub no_record: bool,
}

/// How a mission ended.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Outcome {
    Success,
    /// With a reason code (`process_lost:NAME`, `interrupted`, a tree's failure reason...).
    Failure(String),
}

/// The per-step mission logic, run by the executive process in every lockstep step.
/// Publishers and subscribers are created when the hook is built (before the first step).
pub trait MissionHook {
    /// Handles step `step` (inputs stamped <= k; outputs are consumed in step k + 1).
    fn on_step(&mut self, step: &Step, node: &mut BusNode) -> anyhow::Result<ControlFlow<Outcome>>;

    /// Called once after the last step with the mission's outcome (e.g. to write a report).
    fn finish(&mut self, _outcome: &Outcome, _ctx: &MissionContext) -> anyhow::Result<()> {
        Ok(())
    }
}

/// What a hook is built from.
pub struct MissionContext {
    pub mission: String,
    pub seed: u64,
    pub world: String,
    pub out_dir: PathBuf,
    /// Mission-wide `--set` values (not the `NODE.KEY` ones).
    pub params: Params,
    /// The same values parsed as YAML, as blackboard overrides for a mission file.
    pub overrides: Vec<(String, catena_engine::Value)>,
    /// Distance within which the report counts a link as visited, m.
    pub visit_tolerance_m: f64,
    /// Wall-clock start of the run (for the report's wall time and speed-up only).
    pub started: std::time::Instant,
}

/// First hook: runs `duration_s` (default 60) of simulated time, publishing `mission/status`
/// at 10 Hz, then succeeds.
pub struct TimedHook {
    duration_ns: u64,
    status: Publisher<MissionStatus>,
    ticks: u64,
}

impl TimedHook {
    pub fn new(ctx: &MissionContext, node: &mut BusNode) -> anyhow::Result<Self> {
        let duration_s = ctx.params.get_f64("duration_s", 60.0)?;
        if duration_s <= 0.0 {
            bail!("--set duration_s must be > 0, got {duration_s}");
        }
        tracing::info!(
            "mission '{}' (world {}, seed {}): {duration_s} s, run directory {}",
            ctx.mission,
            ctx.world,
            ctx.seed,
            ctx.out_dir.display()
        );
        Ok(Self {
            duration_ns: (duration_s * 1e9).round() as u64,
            status: node.publisher::<MissionStatus>(services::MISSION_STATUS)?,
            ticks: 0,
        })
    }
}

impl MissionHook for TimedHook {
    fn on_step(
        &mut self,
        step: &Step,
        _node: &mut BusNode,
    ) -> anyhow::Result<ControlFlow<Outcome>> {
        let done = step.time_ns >= self.duration_ns;
        if step.index.is_multiple_of(10) || done {
            self.ticks += 1;
            let status = MissionStatus {
                phase: fixed_str(if done { "done" } else { "running" }),
                outcome: if done { 1 } else { 0 },
                ticks: self.ticks,
                ..Default::default()
            };
            self.status.publish(step, &status)?;
        }
        Ok(if done {
            ControlFlow::Break(Outcome::Success)
        } else {
            ControlFlow::Continue(())
        })
    }
}

/// Builds the mission's hook. (The behaviour tree replaces `TimedHook` here.)
/// A mission file runs its behaviour tree (with the run report); the mission name `diag`
/// runs the [`TimedHook`] (bus diagnostics).
fn make_hook(ctx: &MissionContext, node: &mut BusNode) -> anyhow::Result<Box<dyn MissionHook>> {
    if ctx.mission == "diag" {
        return Ok(Box::new(TimedHook::new(ctx, node)?));
    }
    let collector = crate::report::Collector::new(&ctx.world, ctx.seed, ctx.visit_tolerance_m)?;
    Ok(Box::new(crate::mission::TreeHook::new(
        Path::new(&ctx.mission),
        ctx.overrides.clone(),
        node,
        collector,
    )?))
}

/// The step loop: until the hook ends the mission or the session fails.
pub fn step_loop(session: &mut Session, hook: &mut dyn MissionHook) -> Outcome {
    loop {
        let step = match session.next_step() {
            Ok(Some(s)) => s,
            Ok(None) => return Outcome::Failure(LaunchError::ClockStopped.reason()),
            Err(e) => {
                tracing::error!("{e}");
                return Outcome::Failure(e.reason());
            }
        };
        match hook.on_step(&step, session.node()) {
            Ok(ControlFlow::Continue(())) => {}
            Ok(ControlFlow::Break(o)) => return o,
            Err(e) => {
                tracing::error!("mission step {}: {e:#}", step.index);
                return Outcome::Failure("mission_error".into());
            }
        }
        if let Err(e) = session.step_done(&step) {
            tracing::error!("{e}");
            return Outcome::Failure(e.reason());
        }
    }
}

/// `name` with every character but ASCII letters, digits and `-` made a `-`, for a folder
/// name; `fallback` when that leaves nothing.
pub(crate) fn folder_safe(name: &str, fallback: &str) -> String {
    let s: String = name
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '-' {
                c
            } else {
                '-'
            }
        })
        .collect();
    if s.is_empty() {
        fallback.into()
    } else {
        s
    }
}

/// A mission given as a path (it has a `/` or ends in `.yaml`) must be a file; a bare name
/// is looked up by the loader.
pub(crate) fn check_mission_exists(mission: &str) -> anyhow::Result<()> {
    let looks_like_file = mission.contains('/') || mission.ends_with(".yaml");
    if looks_like_file && !Path::new(mission).is_file() {
        bail!("mission file {mission} does not exist");
    }
    Ok(())
}

pub(crate) fn mission_stem(mission: &str) -> String {
    let stem = Path::new(mission)
        .file_stem()
        .and_then(|s| s.to_str())
        .unwrap_or("mission");
    folder_safe(stem, "mission")
}

/// `runs/<prefix>-<n>` with the first n whose directory could be created.
pub(crate) fn first_free_dir(prefix: &str) -> anyhow::Result<PathBuf> {
    let base = PathBuf::from("runs");
    std::fs::create_dir_all(&base).with_context(|| format!("creating {}", base.display()))?;
    for n in 1..100_000u32 {
        let dir = base.join(format!("{prefix}-{n}"));
        match std::fs::create_dir(&dir) {
            Ok(()) => return Ok(dir),
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => continue,
            Err(e) => return Err(e).with_context(|| format!("creating {}", dir.display())),
        }
    }
    bail!("no free directory {prefix}-<n> under {}", base.display())
}

/// `runs/<stem>-<seed>-<n>` with the first n whose directory could be created.
fn default_out_dir(mission: &str, seed: u64) -> anyhow::Result<PathBuf> {
    first_free_dir(&format!("{}-{seed}", mission_stem(mission)))
}

/// The configuration checks a launched node makes on its parameters at start (unknown keys,
/// values out of range), made before launch; nodes without such a check pass.
fn check_node_params(name: &str, p: &Params) -> anyhow::Result<()> {
    match name {
        "navigator" => catena_navigator::node::config_from_params(p).map(drop)?,
        "planner" => catena_planner::node::config_from_params(p).map(drop)?,
        "perception" => catena_perception::node::config_from_params(p).map(drop)?,
        "controller" => catena_controller::node::config_from_params(p).map(drop)?,
        "sim" => catena_sim::node::SimNodeParams::from_params(p).map(drop)?,
        _ => {}
    }
    Ok(())
}

/// Parameters every launched node gets from the run's own options, not from `--set`.
const LAUNCHER_PARAMS: [(&str, &str); 4] = [
    ("world", "--world"),
    ("seed", "--seed"),
    ("out", "--out"),
    ("dt_s", "--dt-s"),
];

/// What [`prepare`] checked and `run` launches with.
pub(crate) struct Prepared {
    common: Params,
    per_node: std::collections::BTreeMap<String, Params>,
    overrides: Vec<(String, catena_engine::Value)>,
    visit_tolerance_m: f64,
}

/// Every check of a run that needs no process: the mission file loads and has a main tree,
/// the `--set` values fit it and the launched nodes' parameters, the world resolves, `--out`
/// holds no earlier run. `eval mission` calls it for each world before its first run.
pub(crate) fn prepare(a: &RunArgs) -> anyhow::Result<Prepared> {
    check_mission_exists(&a.mission)?;
    if let Some(bad) = a
        .nodes
        .iter()
        .find(|n| !super::node::NODE_KINDS.contains(&n.as_str()))
    {
        bail!(
            "--nodes: unknown node '{bad}'; known: {}",
            super::node::NODE_KINDS.join(", ")
        );
    }
    if !(a.dt_s.is_finite() && (1e-4..=1.0).contains(&a.dt_s)) {
        bail!("--dt-s must be within 1e-4..=1 s, got {}", a.dt_s);
    }
    // --set: NODE.KEY=VALUE for a launched node, any other KEY=VALUE for the mission. Every
    // node gets the run's world, seed, out, dt_s (+ participants, realtime from the session).
    let mut common = Params::new();
    let mut per_node: std::collections::BTreeMap<String, Params> = Default::default();
    for item in &a.set {
        let (k, v) = catena_bus::params::parse_pair(item)?;
        match k.split_once('.') {
            Some((node, key)) if a.nodes.iter().any(|n| n == node) && !key.is_empty() => {
                if let Some((_, option)) = LAUNCHER_PARAMS.iter().find(|(p, _)| *p == key) {
                    bail!("--set {item}: every node gets '{key}' from {option}; give that instead");
                }
                per_node.entry(node.to_string()).or_default().set(key, v);
            }
            _ => {
                common.set(k, v);
            }
        }
    }
    // A mission file is loaded and checked before any process starts: its errors (and bad
    // --set values) exit here, located, with nothing started and nothing written.
    let mut overrides = Vec::new();
    for (k, v) in common.iter() {
        let value = catena_engine::Value::from_yaml_str(v)
            .map_err(|e| anyhow::anyhow!("--set {k}={v}: {e}"))?;
        overrides.push((k.to_string(), value));
    }
    let mut visit_tolerance_m = 0.3;
    if a.mission != "diag" {
        let mission = crate::mission::check_mission(Path::new(&a.mission), overrides.clone())?;
        if let Some(v) = mission
            .initial_blackboard()
            .get("arrival_tolerance_m")
            .and_then(|v| v.as_f64())
        {
            visit_tolerance_m = v;
        }
    }
    // On the simulated vehicle the navigator starts from the dive point's surface fix (what
    // GPS gives a real vehicle before it dives): the world's start position.
    if a.clock_owner == "sim" && a.nodes.iter().any(|n| n == "navigator") {
        let world = catena_sim::world::World::resolve(&a.world)
            .map_err(|e| anyhow::anyhow!("world '{}': {e}", a.world))?;
        let [n, e, _] = world.vehicle_start.position_ned_m;
        let nav = per_node.entry("navigator".to_string()).or_default();
        if !nav.contains("initial_north_m") {
            nav.set("initial_north_m", n.to_string());
        }
        if !nav.contains("initial_east_m") {
            nav.set("initial_east_m", e.to_string());
        }
    }
    // The launched nodes' parameters are checked here too, before anything starts or is
    // written: a misspelt `--set NODE.KEY` ends the run with nothing in the run folder.
    for name in &a.nodes {
        let mut p = Params::new();
        p.set("world", a.world.clone())
            .set("seed", a.seed.to_string())
            .set("dt_s", a.dt_s.to_string());
        if let Some(own) = per_node.get(name) {
            p.merge(own);
        }
        check_node_params(name, &p).map_err(|e| anyhow::anyhow!("node '{name}': {e}"))?;
    }
    if let Some(d) = &a.out {
        check_out_dir(d)?;
    }
    Ok(Prepared {
        common,
        per_node,
        overrides,
        visit_tolerance_m,
    })
}

/// A run never writes over another: `--out` may be a new or an empty directory.
fn check_out_dir(d: &Path) -> anyhow::Result<()> {
    if d.is_dir() {
        let mut entries =
            std::fs::read_dir(d).with_context(|| format!("reading {}", d.display()))?;
        if entries.next().is_some() {
            bail!(
                "--out {}: the directory is not empty (a run never writes over another): give a new one, or remove it",
                d.display()
            );
        }
    }
    Ok(())
}

pub fn run(a: RunArgs) -> anyhow::Result<ExitCode> {
    let started = std::time::Instant::now();
    let Prepared {
        common,
        mut per_node,
        overrides,
        visit_tolerance_m,
    } = prepare(&a)?;
    let out_dir = match &a.out {
        Some(d) => d.clone(),
        None => default_out_dir(&a.mission, a.seed)?,
    };
    let mut node_common = Params::new();
    node_common
        .set("world", a.world.clone())
        .set("seed", a.seed.to_string())
        .set("out", out_dir.display().to_string())
        .set("dt_s", a.dt_s.to_string());
    let nodes: Vec<NodeSpec> = a
        .nodes
        .iter()
        .map(|n| NodeSpec::new(n.clone(), per_node.remove(n).unwrap_or_default()))
        .collect();
    let mut cfg = SessionConfig::new(nodes, out_dir.clone());
    if let Some(ns) = &a.namespace {
        cfg.namespace = ns.clone();
    }
    cfg.clock_owner = a.clock_owner.clone();
    cfg.common_params = node_common;
    cfg.record = !a.no_record;
    cfg.realtime = a.realtime;
    cfg.metadata = [
        ("mission".to_string(), mission_stem(&a.mission)),
        ("world".to_string(), a.world.clone()),
        ("seed".to_string(), a.seed.to_string()),
        ("dt_s".to_string(), a.dt_s.to_string()),
    ]
    .into();
    let ctx = MissionContext {
        mission: a.mission.clone(),
        seed: a.seed,
        world: a.world.clone(),
        out_dir: out_dir.clone(),
        params: common,
        overrides,
        visit_tolerance_m,
        started,
    };

    let mut session = match Session::start(cfg) {
        Ok(s) => s,
        Err(e) => {
            eprintln!("error: {e}");
            if a.out.is_none() {
                // The reserved run directory, if nothing was written into it.
                let _ = std::fs::remove_dir(&out_dir);
            }
            print_outcome(&out_dir, &Outcome::Failure(e.reason()), None)?;
            return Ok(ExitCode::FAILURE);
        }
    };
    tracing::debug!(
        "session up: namespace {}, run directory {}",
        session.namespace(),
        session.out_dir().display()
    );
    let outcome = match make_hook(&ctx, session.node()) {
        Ok(mut hook) => {
            let o = step_loop(&mut session, hook.as_mut());
            if let Err(e) = hook.finish(&o, &ctx) {
                eprintln!("error: writing the run report: {e:#}");
            }
            drop(hook); // the executive's ports go before the session
            o
        }
        Err(e) => {
            eprintln!("error: {e:#}");
            Outcome::Failure("mission_error".into())
        }
    };
    let report = session.finish();
    let report = match report {
        Ok(r) => Some(r),
        Err(e) => {
            eprintln!("error: {e}");
            None
        }
    };
    print_outcome(&out_dir, &outcome, report.as_ref())?;
    Ok(match outcome {
        Outcome::Success if report.is_some() => ExitCode::SUCCESS,
        _ => ExitCode::FAILURE,
    })
}

fn print_outcome(
    out_dir: &Path,
    o: &Outcome,
    report: Option<&crate::launch::SessionReport>,
) -> Result<(), super::StdoutError> {
    outln!("run:      {}", out_dir.display());
    match o {
        Outcome::Success => outln!("outcome:  success"),
        Outcome::Failure(r) => outln!("outcome:  failure: {r}"),
    }
    if let Some(r) = report {
        outln!(
            "steps:    {} ({:.2} s simulated), namespace {}",
            r.steps,
            r.last_time_ns as f64 * 1e-9,
            r.namespace
        );
        if let Some(log) = &r.log {
            outln!(
                "log:      {} ({} messages)",
                log.display(),
                r.logged_messages
            );
        }
    }
    if let Outcome::Failure(r) = o {
        eprintln!("mission failed: {r}");
    }
    Ok(())
}
