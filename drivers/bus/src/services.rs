//! Service names. Every name is relative: the bus runtime prefixes it with the run's
//! namespace (`catena/<namespace>/<name>`), so parallel runs never see each other.
//!
//! | service | type | publisher | subscribers |
//! |---|---|---|---|
//! | `clock/step` | [`ClockStep`](crate::msg::ClockStep) | sim (clock owner) | every participant |
//! | `clock/done` | [`StepDone`](crate::msg::StepDone) | every participant | sim |
//! | `status/heartbeat` | [`Heartbeat`](crate::msg::Heartbeat) | every process | launcher |
//! | `sensors/dvl` | [`Dvl`](crate::msg::Dvl) | sim / DVL driver | navigator |
//! | `sensors/ahrs` | [`Ahrs`](crate::msg::Ahrs) | sim / AHRS driver | navigator |
//! | `sensors/depth` | [`Depth`](crate::msg::Depth) | sim / pressure driver | navigator |
//! | `sensors/fls` | [`FlsFrameHeader`](crate::msg::FlsFrameHeader) + `[u8]` | sim / ARIS driver | perception |
//! | `sensors/multibeam` | [`MultibeamScan`](crate::msg::MultibeamScan) | sim / DeltaT driver | perception |
//! | `nav/state` | [`NavState`](crate::msg::NavState) | navigator | sim (FLS nav stamp), perception, planner, controller, executive |
//! | `control/goal` | [`ControllerGoal`](crate::msg::ControllerGoal) | executive | controller |
//! | `control/status` | [`ControllerStatus`](crate::msg::ControllerStatus) | controller | executive |
//! | `control/thrusters` | [`ThrusterSetpoints`](crate::msg::ThrusterSetpoints) | controller | sim / thruster driver |
//! | `perception/links` | [`LinkDetections`](crate::msg::LinkDetections) | perception | planner, executive |
//! | `perception/blobs` | [`BlobHypotheses`](crate::msg::BlobHypotheses) | perception | executive |
//! | `planner/waypoints` | [`Waypoints`](crate::msg::Waypoints) | planner | controller, executive |
//! | `planner/command` | [`PlannerCommand`](crate::msg::PlannerCommand) | executive | planner |
//! | `mission/status` | [`MissionStatus`](crate::msg::MissionStatus) | executive | recorder |
//! | `sim/truth` | [`SimTruth`](crate::msg::SimTruth) | sim | recorder, evaluation only |

pub const CLOCK: &str = "clock/step";
pub const CLOCK_DONE: &str = "clock/done";
pub const HEARTBEAT: &str = "status/heartbeat";
pub const DVL: &str = "sensors/dvl";
pub const AHRS: &str = "sensors/ahrs";
pub const DEPTH: &str = "sensors/depth";
pub const FLS: &str = "sensors/fls";
pub const MULTIBEAM: &str = "sensors/multibeam";
pub const NAV: &str = "nav/state";
pub const CONTROLLER_GOAL: &str = "control/goal";
pub const CONTROLLER_STATUS: &str = "control/status";
pub const THRUSTERS: &str = "control/thrusters";
pub const LINK_DETECTIONS: &str = "perception/links";
pub const BLOBS: &str = "perception/blobs";
pub const WAYPOINTS: &str = "planner/waypoints";
pub const PLANNER_COMMAND: &str = "planner/command";
pub const MISSION_STATUS: &str = "mission/status";
/// Simulator ground truth: evaluation only, never read by vehicle software.
pub const SIM_TRUTH: &str = "sim/truth";
