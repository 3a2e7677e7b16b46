//! catena-sim: the simulated site, vehicle and sensors (see `README.md`).
//!
//! - [`world`]: world files (YAML, located errors) -> [`scene::Scene`] + settings;
//!   [`chain`]: studless chain geometry.
//! - [`vehicle`]: Girona 500-class Fossen model with five thrusters.
//! - [`sensors`]: DVL, AHRS, depth; [`multibeam`]: DeltaT-like multibeam.
//! - [`scene`], [`noise`] and `fls`: scene ray casting and the ARIS-like FLS (SIM-FLS).
//! - [`Simulator`]: all of it stepped at a fixed `dt`, deterministic for a seed.
//! - [`truth`]: ground truth (`truth.json`, `sim/truth`), evaluation only.
pub mod chain;
pub mod fls;
pub mod multibeam;
pub mod node;
pub mod noise;
pub mod scene;
pub mod sensors;
pub mod simulator;
pub mod truth;
pub mod vehicle;
pub mod viz;
pub mod world;
pub mod yaml;

pub use simulator::{SimConfig, SimError, Simulator, StepOutput};
