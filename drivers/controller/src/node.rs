//! `catena node controller`: the [`Controller`] on the bus.
//!
//! Subscribes `nav/state` ([`NavState`]) and `control/goal` ([`ControllerGoal`]); publishes
//! `control/thrusters` ([`ThrusterSetpoints`]) and `control/status` ([`ControllerStatus`])
//! every step in lockstep, and at `rate_hz` (default 20 Hz) on the wall clock.
//!
//! Parameters: `config=FILE` (YAML, see [`ControllerConfig`]), `rate_hz` (wall clock only),
//! and any configuration field by its dotted path (`safety.max_depth_m=20`).

use std::time::Duration;

use catena_bus::msg::{ControlMode, ControllerGoal, ControllerStatus, NavState, ThrusterSetpoints};
use catena_bus::{services, BusError, BusNode, ClockSource, NodeConfig, ParamError, Params};

use crate::config::ControllerConfig;
use crate::controller::Controller;
use crate::error::ConfigError;

/// Parameters that are not controller configuration: the node's own, and the ones the
/// launcher gives every node (`catena run`).
const NODE_PARAMS: &[&str] = &[
    "rate_hz",
    "world",
    "seed",
    "out",
    "dt_s",
    "participants",
    "realtime",
];

/// Errors that end the controller node.
#[derive(Debug, thiserror::Error)]
pub enum NodeError {
    #[error(transparent)]
    Config(#[from] ConfigError),
    #[error(transparent)]
    Param(#[from] ParamError),
    #[error(transparent)]
    Bus(#[from] BusError),
}

/// The node's configuration from its parameters.
pub fn config_from_params(params: &Params) -> Result<ControllerConfig, ConfigError> {
    ControllerConfig::from_params(params.iter(), NODE_PARAMS)
}

/// Runs the controller until the bus shuts down.
pub fn run_node(cfg: &NodeConfig, params: &Params) -> Result<(), NodeError> {
    let config = config_from_params(params)?;
    let mut node_cfg = cfg.clone();
    if let ClockSource::Wall { .. } = cfg.clock {
        let rate = params.get_f64("rate_hz", 20.0)?;
        if !(rate > 0.0 && rate <= 1000.0) {
            return Err(ParamError::Type {
                key: "rate_hz".into(),
                expected: "a rate in (0, 1000] Hz",
                value: rate.to_string(),
            }
            .into());
        }
        node_cfg.clock = ClockSource::Wall {
            period: Duration::from_secs_f64(1.0 / rate),
        };
        tracing::info!("controller: wall clock at {rate} Hz (param rate_hz; replaces --period-s)");
    }
    let mut core = Controller::new(config)?;
    let mut node = BusNode::open(&node_cfg)?;
    let mut nav_sub = node.subscriber::<NavState>(services::NAV)?;
    let mut goal_sub = node.subscriber::<ControllerGoal>(services::CONTROLLER_GOAL)?;
    let mut thrusters_pub = node.publisher::<ThrusterSetpoints>(services::THRUSTERS)?;
    let mut status_pub = node.publisher::<ControllerStatus>(services::CONTROLLER_STATUS)?;
    node.ready()?;
    tracing::info!(
        "controller '{}' in namespace '{}' running",
        node_cfg.name,
        node_cfg.namespace
    );
    let mut last_summary = String::new();
    loop {
        let step = match node.next_step() {
            Ok(Some(s)) => s,
            Ok(None) => break,
            Err(e) if e.is_shutdown() => break,
            Err(e) => return Err(e.into()),
        };
        let now = step.time_s();
        for nav in nav_sub.take(&step) {
            core.on_nav(&nav, now);
        }
        for goal in goal_sub.take(&step) {
            core.on_goal(&goal, now);
        }
        let out = core.update(now);
        thrusters_pub.publish(&step, &out.thrusters)?;
        status_pub.publish(&step, &out.status)?;
        let summary = summary(&out.status);
        if summary != last_summary {
            tracing::debug!("controller: {summary}");
            node.set_status(&summary);
            last_summary = summary;
        }
        node.step_done(&step)?;
    }
    tracing::info!("controller '{}' stopped", node_cfg.name);
    Ok(())
}

/// Short status text for the heartbeat: mode, goal and active safety flags.
fn summary(s: &ControllerStatus) -> String {
    let mode = ControlMode::from_u8(s.mode)
        .map(|m| format!("{m:?}"))
        .unwrap_or_else(|| "?".into());
    let names = [
        (1u32, "max_depth"),
        (2, "min_altitude"),
        (4, "geofence"),
        (8, "goal_timeout"),
        (16, "nav_invalid"),
    ];
    let flags: Vec<&str> = names
        .iter()
        .filter(|(b, _)| s.safety_flags & b != 0)
        .map(|(_, n)| *n)
        .collect();
    if flags.is_empty() {
        format!("{mode} goal {}", s.goal_id)
    } else {
        format!("{mode} goal {} [{}]", s.goal_id, flags.join(","))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn params_reach_the_configuration() {
        let p = Params::parse(["safety.max_depth_m=18", "rate_hz=10"]).unwrap();
        let cfg = config_from_params(&p).unwrap();
        assert_eq!(cfg.safety.max_depth_m, 18.0);
        let p = Params::parse(["safety.nope=1"]).unwrap();
        assert!(config_from_params(&p).is_err());
    }

    #[test]
    fn summary_names_the_flags() {
        let s = ControllerStatus {
            goal_id: 4,
            mode: ControlMode::Hold as u8,
            safety_flags: 8 | 4,
            ..Default::default()
        };
        assert_eq!(summary(&s), "Hold goal 4 [geofence,goal_timeout]");
    }
}
