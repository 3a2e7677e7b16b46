//! catena-controller: the vehicle's controller (paper section 2.3, COLA2 structure).
//!
//! - [`guidance`]: the dual high-level controller — straight-line waypoint approach and the
//!   look-at yaw-rate controller that keeps the farthest link in the middle of the FLS view.
//! - [`cascade`]: pose PID -> twist request -> twist PID + open-loop model -> wrench.
//! - [`allocation`]: pseudo-inverse thruster allocation with priority saturation scaling.
//! - [`safety`]: maximum depth, minimum altitude, geofence.
//! - [`controller`]: [`Controller`], the core that ties them together (no bus).
//! - [`config`]: every parameter, one YAML document.
//! - `node`: the bus wiring (`catena node controller`).
//!
//! Frames: world NED, body x forward / y starboard / z down; yaw positive clockwise seen from
//! above. DOF order surge, sway, heave, yaw everywhere.
pub mod allocation;
pub mod cascade;
pub mod config;
pub mod controller;
pub mod error;
pub mod guidance;
pub mod node;
pub mod pid;
pub mod safety;

pub use config::ControllerConfig;
pub use controller::{ControlOutput, Controller};
pub use error::ConfigError;
