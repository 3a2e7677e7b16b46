//! Chain-follow trajectory planner (paper section 2.2): mean-shift clustering of link
//! detections into link waypoints, sorted for the vehicle, with the farthest perceivable link
//! for the yaw controller. The core ([`Planner`], [`meanshift`]) is pure; `node` wires it to
//! the bus (`catena node planner`).
pub mod meanshift;
pub mod node;
pub mod planner;

pub use meanshift::{Cluster, Clustering, MeanShift};
pub use planner::{Command, ConfigError, LinkWaypoint, Planner, PlannerConfig, StoredDetection};
