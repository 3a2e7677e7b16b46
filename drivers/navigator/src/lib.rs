//! Vehicle navigation filter: an EKF over DVL, depth and AHRS in the style of COLA2's
//! navigator (see [`filter`] for the model), with the chain links on the seabed as landmarks
//! (see [`landmarks`]). The core ([`Navigator`]) is pure and testable with synthetic data;
//! `node` wires it to the bus (`catena node navigator`).
pub mod filter;
pub mod landmarks;
pub mod node;

pub use filter::{ConfigError, Counters, Navigator, NavigatorConfig, Outcome, Rejection};
pub use landmarks::LandmarkReport;
