//! catena's message contract on iceoryx2.
//!
//! - [`msg`]: every message type, with units and frames.
//! - [`services`]: every service name.
pub mod msg;
pub mod services;
