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
//! | `nav/landmarks` | [`LandmarkMap`](crate::msg::LandmarkMap) | navigator | planner, recorder |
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
pub const NAV_LANDMARKS: &str = "nav/landmarks";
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

/// Diagnostic: FLS frames re-published by the `fls-echo` node (same type as [`FLS`]).
pub const DIAG_FLS_ECHO: &str = "diag/fls_echo";

/// Explicit quality of service of a service. Every process opens a service with the values
/// from [`qos`], so they never conflict. The subscriber buffers are sized so that a lockstep
/// participant that drains its subscribers every step (or every 10 steps, like the executive)
/// never loses a message; overflow is "newest wins" (safe overflow), so a subscriber that
/// falls behind never blocks a publisher (no deadlock of the lockstep), and what it loses is
/// counted from the sequence gaps and reported in its heartbeat.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Qos {
    pub max_publishers: usize,
    pub max_subscribers: usize,
    /// Processes (iceoryx2 nodes) that may open the service at once.
    pub max_nodes: usize,
    /// Samples queued per publisher-subscriber connection.
    pub subscriber_buffer: usize,
    /// Samples a subscriber may hold at once (FLS frames are read in place).
    pub max_borrowed: usize,
}

/// The QoS of `service` (a name relative to the namespace).
pub fn qos(service: &str) -> Qos {
    let base = Qos {
        max_publishers: 8,
        max_subscribers: 16,
        max_nodes: 64,
        subscriber_buffer: 64,
        max_borrowed: 2,
    };
    match service {
        // One publisher per process (from its heartbeat thread).
        HEARTBEAT => Qos {
            max_publishers: 64,
            max_subscribers: 8,
            max_nodes: 160,
            subscriber_buffer: 64,
            max_borrowed: 2,
        },
        // One StepDone publisher per participant; the clock owner (and the launcher) listen.
        CLOCK_DONE => Qos {
            max_publishers: 64,
            max_subscribers: 4,
            max_nodes: 96,
            subscriber_buffer: 256,
            max_borrowed: 2,
        },
        // Every participant subscribes.
        CLOCK => Qos {
            max_publishers: 2,
            max_subscribers: 64,
            max_nodes: 96,
            subscriber_buffer: 16,
            max_borrowed: 2,
        },
        // Large frames: at most one per step in lockstep (15 fps at 100 Hz).
        FLS | DIAG_FLS_ECHO => Qos {
            max_publishers: 2,
            max_subscribers: 6,
            max_nodes: 32,
            subscriber_buffer: 8,
            max_borrowed: 4,
        },
        _ => base,
    }
}
