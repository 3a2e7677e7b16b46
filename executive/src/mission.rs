//! The behaviour tree as the executive's per-step logic in `catena run`.
//!
//! Every lockstep step it feeds the newest vehicle messages (navigation estimate, controller
//! status, planner waypoints, detector results) into the leaves' shared
//! [`VehicleLink`](catena_actions::vehicle::VehicleLink); every `tick_every` steps it ticks the
//! tree on the bus clock and publishes what the leaves asked for (one controller goal, planner
//! commands) and the mission status. The run report is collected beside it, from outside the
//! loop: the leaves never see the simulator's ground truth.

use std::cell::RefCell;
use std::ops::ControlFlow;
use std::path::Path;
use std::rc::Rc;
use std::time::Instant;

use anyhow::Context;
use catena_actions::vehicle::{Shared, VehicleLink};
use catena_bus::msg::{
    fixed_str, ControllerGoal, ControllerStatus, LinkDetections, MissionStatus, NavState,
    PlannerCommand, SimTruth, Waypoints,
};
use catena_bus::{services, BusNode, Publisher, Step, Subscriber};
use catena_engine::{LoadOptions, Mission, Status, Tree, Value};

use crate::cli::run::{MissionContext, MissionHook, Outcome};
use crate::report::Collector;

/// Blackboard keys the launcher writes (so a mission may read them without a warning).
pub const EXTERNAL_KEYS: &[&str] = &["mission_time_s"];

/// Phases during which the vehicle follows the chain (for the cross-track figures).
const FOLLOWING_PHASES: &[&str] = &["follow", "turn-around"];

/// Loads a mission with the standard leaves bound to `link`, and `--set` overrides.
pub fn load_mission(
    path: &Path,
    link: &Shared,
    overrides: Vec<(String, Value)>,
) -> anyhow::Result<Tree> {
    let registry = catena_actions::registry_with_link(link);
    let opts = LoadOptions {
        overrides,
        external_keys: EXTERNAL_KEYS.iter().map(|s| s.to_string()).collect(),
        ..Default::default()
    };
    let mission = Mission::load(path, &registry, &opts).map_err(|e| anyhow::anyhow!("{e}"))?;
    mission
        .build(&registry, &opts)
        .map_err(|e| anyhow::anyhow!("{e}"))
        .with_context(|| format!("building {}", path.display()))
}

/// Loads and checks a mission file (with `--set` overrides) without building it, printing
/// its warnings; every load error comes back located. An override of a key the mission does
/// not use is an error here.
pub fn check_mission(path: &Path, overrides: Vec<(String, Value)>) -> anyhow::Result<Mission> {
    let registry = catena_actions::standard_registry();
    let opts = LoadOptions {
        overrides,
        external_keys: EXTERNAL_KEYS.iter().map(|s| s.to_string()).collect(),
        strict_overrides: true,
        ..Default::default()
    };
    let mission = Mission::load(path, &registry, &opts).map_err(|e| anyhow::anyhow!("{e}"))?;
    mission
        .check_runnable()
        .map_err(|e| anyhow::anyhow!("{e}"))?;
    for w in mission.warnings() {
        tracing::warn!("{w}");
    }
    Ok(mission)
}

/// The tree hook of `catena run`.
pub struct TreeHook {
    tree: Tree,
    link: Shared,
    tick_every: u64,
    nav: Subscriber<NavState>,
    controller: Subscriber<ControllerStatus>,
    waypoints: Subscriber<Waypoints>,
    detections: Subscriber<LinkDetections>,
    truth: Subscriber<SimTruth>,
    goal: Publisher<ControllerGoal>,
    planner: Publisher<PlannerCommand>,
    status: Publisher<MissionStatus>,
    pub collector: Collector,
    progress: Progress,
    last_time_s: f64,
}

impl TreeHook {
    /// Builds the hook: loads the mission and opens its ports (before the first step).
    pub fn new(
        mission_file: &Path,
        overrides: Vec<(String, Value)>,
        node: &mut BusNode,
        collector: Collector,
    ) -> anyhow::Result<Self> {
        let link: Shared = Rc::new(RefCell::new(VehicleLink::new()));
        let tree = load_mission(mission_file, &link, overrides)?;
        Ok(Self {
            tree,
            link,
            tick_every: 10,
            nav: node.subscriber(services::NAV)?,
            controller: node.subscriber(services::CONTROLLER_STATUS)?,
            waypoints: node.subscriber(services::WAYPOINTS)?,
            detections: node.subscriber(services::LINK_DETECTIONS)?,
            truth: node.subscriber(services::SIM_TRUTH)?,
            goal: node.publisher(services::CONTROLLER_GOAL)?,
            planner: node.publisher(services::PLANNER_COMMAND)?,
            status: node.publisher(services::MISSION_STATUS)?,
            collector,
            progress: Progress::new(),
            last_time_s: 0.0,
        })
    }

    fn phase(&self) -> String {
        match self.tree.blackboard().get("phase") {
            Some(Value::String(s)) => s.clone(),
            Some(v) => v.to_string(),
            None => String::new(),
        }
    }
}

impl MissionHook for TreeHook {
    fn finish(&mut self, outcome: &Outcome, ctx: &MissionContext) -> anyhow::Result<()> {
        let wall_s = ctx.started.elapsed().as_secs_f64();
        let report = self.collector.write(
            &ctx.out_dir,
            &ctx.mission,
            outcome,
            self.last_time_s,
            wall_s,
        )?;
        eprintln!(
            "report:   links {}/{} detected, {} visited, {} waypoints ({} false), mean waypoint error {} ({} at the visits in the vehicle's navigation frame), cross-track rms {} ({} between turn-arounds, {} in them), {:.0} s simulated in {:.0} s ({:.1}x)",
            report.figures.links_detected,
            report.figures.links_total,
            report.figures.links_visited,
            report.figures.waypoints.len(),
            report.figures.false_waypoints,
            fmt_m(report.figures.mean_waypoint_error_m),
            fmt_m(report.figures.mean_visit_error_nav_frame_m),
            fmt_m(report.figures.cross_track_rms_m),
            fmt_m(report.figures.cross_track_rms_between_turns_m),
            fmt_m(report.figures.cross_track_rms_turning_m),
            report.sim_time_s,
            report.wall_time_s,
            report.speedup
        );
        Ok(())
    }

    fn on_step(
        &mut self,
        step: &Step,
        _node: &mut BusNode,
    ) -> anyhow::Result<ControlFlow<Outcome>> {
        let now_s = step.time_s();
        self.last_time_s = now_s;
        let phase = self.phase();
        {
            let mut link = self.link.borrow_mut();
            link.set_time(now_s);
            for m in self.nav.take(step) {
                link.on_nav(&m);
                self.collector.on_nav(&m);
            }
            for m in self.controller.take(step) {
                link.on_controller_status(&m);
            }
            for m in self.waypoints.take(step) {
                link.on_waypoints(&m);
                self.collector.on_waypoints(&m);
            }
            for m in self.detections.take(step) {
                link.on_detections(&m);
                self.collector.on_detections(&m);
            }
        }
        let following = FOLLOWING_PHASES.contains(&phase.as_str());
        let turning = phase == "turn-around";
        for m in self.truth.take(step) {
            self.collector.on_truth(&m, following, turning);
        }
        if !step.index.is_multiple_of(self.tick_every) {
            return Ok(ControlFlow::Continue(()));
        }

        self.tree
            .blackboard_mut()
            .set("mission_time_s", Value::Float(now_s));
        let result = self.tree.tick(now_s);
        let outbox = self.link.borrow_mut().take_outbox();
        if let Some(g) = outbox.goal {
            self.goal.publish(step, &g)?;
        }
        if let Some(c) = outbox.planner_command {
            self.planner.publish(step, &c)?;
        }
        let phase = self.phase();
        let finished = result.status.is_finished();
        let (outcome_code, reason) = match (&result.status, &result.failure) {
            (Status::Success, _) => (1, String::new()),
            (Status::Failure, Some(f)) => (2, f.code.to_string()),
            (Status::Failure, None) => (2, "failed".to_string()),
            _ => (0, String::new()),
        };
        self.status.publish(
            step,
            &MissionStatus {
                phase: fixed_str(&phase),
                outcome: outcome_code,
                reason: fixed_str(&reason),
                ticks: self.tree.tick_count(),
                ..Default::default()
            },
        )?;
        {
            let link = self.link.borrow();
            self.progress.show(now_s, &phase, &link, false);
        }
        if !finished {
            return Ok(ControlFlow::Continue(()));
        }
        self.progress.show(now_s, &phase, &self.link.borrow(), true);
        Ok(ControlFlow::Break(match (result.status, result.failure) {
            (Status::Success, _) => Outcome::Success,
            (_, Some(f)) => {
                tracing::error!("mission failed: {f}");
                self.collector.set_failure_message(f.to_string());
                Outcome::Failure(f.code.to_string())
            }
            _ => Outcome::Failure("failed".into()),
        }))
    }
}

/// Progress lines on stderr, at most every 2 s of wall time (display only: no logic reads
/// the wall clock).
struct Progress {
    started: Instant,
    last: Option<Instant>,
}

impl Progress {
    fn new() -> Self {
        Self {
            started: Instant::now(),
            last: None,
        }
    }

    fn show(&mut self, sim_s: f64, phase: &str, link: &VehicleLink, force: bool) {
        let now = Instant::now();
        if !force {
            if let Some(last) = self.last {
                if now.duration_since(last).as_secs_f64() < 2.0 {
                    return;
                }
            }
        }
        self.last = Some(now);
        let wall = now.duration_since(self.started).as_secs_f64().max(1e-3);
        let (k, n) = link
            .waypoints()
            .map(|w| (w.current.min(w.count), w.count))
            .unwrap_or((0, 0));
        eprintln!(
            "[sim {:7.1} s | {:5.1}x real time] phase {:<11} links detected {:4} | waypoint {}/{}",
            sim_s,
            sim_s / wall,
            if phase.is_empty() { "-" } else { phase },
            link.links_detected(),
            k,
            n
        );
    }
}

fn fmt_m(v: Option<f64>) -> String {
    v.map(|m| format!("{:.3} m", m))
        .unwrap_or_else(|| "-".into())
}
