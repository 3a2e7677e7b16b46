//! `catena node planner`: the [`Planner`] on the bus.
//!
//! Every step: commands first (a reset applies before the detections of the same step), then
//! the newest navigation estimate (sorting, arrival), then every detection message in order
//! (each non-empty one recomputes the clusters). The waypoints are published when anything
//! changed, and at least every `publish_period_s` (0.5 s: 2 Hz).

use catena_bus::msg::{
    InvalidMessage, LandmarkMap, LinkDetections, NavState, PlannerCommand, Waypoints,
};
use catena_bus::{services, BusError, BusNode, NodeConfig, ParamError, Params};

use crate::planner::{ConfigError, Planner, PlannerConfig};

/// Why the planner node stopped.
#[derive(Debug, thiserror::Error)]
pub enum PlannerError {
    #[error(transparent)]
    Bus(#[from] BusError),
    #[error(transparent)]
    Param(#[from] ParamError),
    #[error(transparent)]
    Config(#[from] ConfigError),
}

/// Node settings that are not part of the core.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NodeSettings {
    /// Longest time between two publications, s.
    pub publish_period_s: f64,
}

/// Every parameter the node reads (see the crate README); any other is refused.
pub const PARAMS: &[&str] = &[
    "link_pitch_m",
    "bandwidth_m",
    "arrival_tolerance_m",
    "min_support",
    "recent_detection_s",
    "match_radius_m",
    "max_detections",
    "max_iterations",
    "max_chain_gap_m",
    "lone_min_support",
    "lone_min_views",
    "detached_min_support",
    "detached_min_views",
    "detached_min_score",
    "landmark_snap_m",
    "landmark_snap_min_updates",
    "landmark_anchor_m",
    "map_shift_min_landmarks",
    "publish_period_s",
];

/// Builds the planner configuration from `--param` values (see the crate README). A parameter
/// the node does not read is an error that names it.
pub fn config_from_params(p: &Params) -> Result<(PlannerConfig, NodeSettings), PlannerError> {
    p.check_known(PARAMS)?;
    let d = PlannerConfig::default();
    let optional = |key: &str| -> Result<Option<f64>, ParamError> {
        if p.contains(key) {
            p.get_f64(key, 0.0).map(Some)
        } else {
            Ok(None)
        }
    };
    let min_support = p.get_u64("min_support", d.min_support as u64)?;
    let max_iterations = p.get_u64("max_iterations", d.max_iterations as u64)?;
    let cfg = PlannerConfig {
        link_pitch_m: p.get_f64("link_pitch_m", d.link_pitch_m)?,
        bandwidth_m: optional("bandwidth_m")?,
        arrival_tolerance_m: p.get_f64("arrival_tolerance_m", d.arrival_tolerance_m)?,
        min_support: u32::try_from(min_support).unwrap_or(u32::MAX),
        recent_detection_s: p.get_f64("recent_detection_s", d.recent_detection_s)?,
        match_radius_m: optional("match_radius_m")?,
        max_detections: usize::try_from(p.get_u64("max_detections", d.max_detections as u64)?)
            .unwrap_or(usize::MAX),
        max_iterations: u32::try_from(max_iterations).unwrap_or(u32::MAX),
        max_chain_gap_m: optional("max_chain_gap_m")?,
        lone_min_support: u32::try_from(
            p.get_u64("lone_min_support", u64::from(d.lone_min_support))?,
        )
        .unwrap_or(u32::MAX),
        lone_min_views: u32::try_from(p.get_u64("lone_min_views", u64::from(d.lone_min_views))?)
            .unwrap_or(u32::MAX),
        detached_min_support: u32::try_from(
            p.get_u64("detached_min_support", u64::from(d.detached_min_support))?,
        )
        .unwrap_or(u32::MAX),
        detached_min_views: u32::try_from(
            p.get_u64("detached_min_views", u64::from(d.detached_min_views))?,
        )
        .unwrap_or(u32::MAX),
        detached_min_score: p.get_f64("detached_min_score", d.detached_min_score)?,
        landmark_snap_m: p.get_f64("landmark_snap_m", d.landmark_snap_m)?,
        landmark_snap_min_updates: u32::try_from(p.get_u64(
            "landmark_snap_min_updates",
            u64::from(d.landmark_snap_min_updates),
        )?)
        .unwrap_or(u32::MAX),
        landmark_anchor_m: p.get_f64("landmark_anchor_m", d.landmark_anchor_m)?,
        map_shift_min_landmarks: u32::try_from(p.get_u64(
            "map_shift_min_landmarks",
            u64::from(d.map_shift_min_landmarks),
        )?)
        .unwrap_or(u32::MAX),
    };
    cfg.validate()?;
    let publish_period_s = p.get_f64("publish_period_s", 0.5)?;
    if publish_period_s <= 0.0 {
        return Err(ParamError::Type {
            key: "publish_period_s".into(),
            expected: "a period > 0 s",
            value: publish_period_s.to_string(),
        }
        .into());
    }
    Ok((cfg, NodeSettings { publish_period_s }))
}

/// What one step did.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct StepReport {
    /// Recomputations (non-empty detection messages).
    pub recomputed: u32,
    /// Something observable changed (waypoints, order, visited flags, command).
    pub changed: bool,
    /// Messages refused by validation.
    pub rejected: u32,
}

impl StepReport {
    /// Counts the outcome of an input that may recompute the waypoints.
    fn count_recompute(&mut self, outcome: Result<bool, InvalidMessage>, what: &str) {
        match outcome {
            Ok(true) => {
                self.recomputed += 1;
                self.changed = true;
            }
            Ok(false) => {}
            Err(e) => {
                tracing::warn!(error = %e, "planner: {what} refused");
                self.rejected += 1;
            }
        }
    }
}

/// Applies one step's inputs to the planner (commands, newest nav, detections).
pub fn apply_step(
    planner: &mut Planner,
    time_ns: u64,
    commands: &[PlannerCommand],
    nav: Option<&NavState>,
    landmarks: Option<&LandmarkMap>,
    detections: &[LinkDetections],
) -> StepReport {
    let mut r = StepReport::default();
    planner.set_time(time_ns);
    for c in commands {
        match planner.on_command(c) {
            Ok(cmd) => {
                tracing::info!(?cmd, "planner: command");
                r.changed = true;
            }
            Err(e) => {
                tracing::warn!(error = %e, "planner: command refused");
                r.rejected += 1;
            }
        }
    }
    if let Some(n) = nav {
        match planner.on_nav(n) {
            Ok(changed) => r.changed |= changed,
            Err(e) => {
                tracing::warn!(error = %e, "planner: navigation estimate refused");
                r.rejected += 1;
            }
        }
    }
    if let Some(m) = landmarks {
        r.count_recompute(planner.on_landmarks(m), "landmark map");
    }
    for d in detections {
        r.count_recompute(planner.on_detections(d), "detections");
    }
    if r.recomputed > 0 {
        tracing::debug!(
            waypoints = planner.waypoints().len(),
            current = planner.current_index(),
            detections = planner.detections().len(),
            "planner: recomputed"
        );
    }
    r
}

/// Runs the planner node until the bus shuts down.
pub fn run_node(cfg: &NodeConfig, params: &Params) -> Result<(), PlannerError> {
    let (pcfg, settings) = config_from_params(params)?;
    tracing::info!(
        bandwidth_m = pcfg.bandwidth(),
        arrival_tolerance_m = pcfg.arrival_tolerance_m,
        min_support = pcfg.min_support,
        "planner: starting"
    );
    let mut planner = Planner::new(pcfg)?;
    let mut node = BusNode::open(cfg)?;
    let mut det_sub = node.subscriber::<LinkDetections>(services::LINK_DETECTIONS)?;
    let mut nav_sub = node.subscriber::<NavState>(services::NAV)?;
    let mut map_sub = node.subscriber::<LandmarkMap>(services::NAV_LANDMARKS)?;
    let mut cmd_sub = node.subscriber::<PlannerCommand>(services::PLANNER_COMMAND)?;
    let mut wp_pub = node.publisher::<Waypoints>(services::WAYPOINTS)?;
    node.ready()?;
    let period_ns = (settings.publish_period_s * 1e9) as u64;
    let mut last_publish_ns: Option<u64> = None;
    let mut last_status = String::new();
    loop {
        let step = match node.next_step() {
            Ok(Some(step)) => step,
            Ok(None) => break,
            Err(e) if e.is_shutdown() => break,
            Err(e) => return Err(e.into()),
        };
        let commands = cmd_sub.take(&step);
        let nav = nav_sub.latest(&step);
        let map = map_sub.latest(&step);
        let detections = det_sub.take(&step);
        let report = apply_step(
            &mut planner,
            step.time_ns,
            &commands,
            nav.as_ref(),
            map.as_ref(),
            &detections,
        );
        let due = match last_publish_ns {
            None => true,
            Some(t) => step.time_ns.saturating_sub(t) >= period_ns,
        };
        if report.changed || due {
            wp_pub.publish(&step, &planner.message())?;
            last_publish_ns = Some(step.time_ns);
        }
        let status = format!(
            "{} waypoints, current {}, {} detections",
            planner.waypoints().len(),
            planner.current_index(),
            planner.detections().len()
        );
        if status != last_status {
            node.set_status(&status);
            last_status = status;
        }
        node.step_done(&step)?;
    }
    tracing::info!(
        waypoints = planner.waypoints().len(),
        recomputations = planner.recomputations(),
        "planner: stopped"
    );
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use catena_bus::msg::{Header, LinkDetection};

    #[test]
    fn params_build_the_config_and_name_bad_values() {
        let p = Params::parse(["bandwidth_m=0.3", "min_support=5", "publish_period_s=0.25"])
            .expect("params");
        let (c, s) = config_from_params(&p).expect("config");
        assert_eq!(c.bandwidth(), 0.3);
        assert_eq!(c.min_support, 5);
        assert_eq!(s.publish_period_s, 0.25);
        let (c, _) = config_from_params(&Params::parse(["link_pitch_m=0.6"]).expect("params"))
            .expect("config");
        assert!((c.bandwidth() - 0.3).abs() < 1e-12);
        for bad in [
            "bandwidth_m=-1",
            "min_support=x",
            "arrival_tolerance_m=0",
            "publish_period_s=0",
            "bandwith_m=0.3",
        ] {
            let p = Params::parse([bad]).expect("params");
            let key = bad.split('=').next().unwrap_or_default();
            let err = config_from_params(&p).expect_err(bad).to_string();
            assert!(err.contains(key), "{err}");
        }
    }

    #[test]
    fn a_step_applies_reset_before_detections() {
        let mut p = Planner::new(PlannerConfig::default()).expect("config");
        let h = |ns| Header {
            step: 1,
            stamp_ns: ns,
            seq: 0,
        };
        let mut d = LinkDetections {
            header: h(10),
            count: 3,
            ..Default::default()
        };
        for slot in d.detections.iter_mut().take(3) {
            *slot = LinkDetection {
                center_world_ned_m: [1.0, 2.0, 15.0],
                ..Default::default()
            };
        }
        let r = apply_step(&mut p, 10, &[], None, None, &[d]);
        assert_eq!(r.recomputed, 1);
        assert_eq!(p.waypoints().len(), 1);
        let reset = PlannerCommand {
            header: h(20),
            command: 1,
        };
        let r = apply_step(&mut p, 20, &[reset], None, None, &[d]);
        assert!(r.changed);
        // The reset cleared the old detections, then the step's detections came in.
        assert_eq!(p.detections().len(), 3);
        let bad = PlannerCommand {
            header: h(30),
            command: 9,
        };
        let r = apply_step(&mut p, 30, &[bad], None, None, &[]);
        assert_eq!(r.rejected, 1);
        assert!(!r.changed);
    }
}
