//! catena's message contract and process bus on iceoryx2.
//!
//! - [`msg`]: every message type, with units and frames; [`services`]: every service name and
//!   its QoS.
//! - [`BusNode`]: a process on the bus (publishers, subscribers, FLS frames in shared memory,
//!   heartbeat, lockstep participation or wall clock); [`ClockOwner`]: the lockstep clock.
//! - [`Recorder`] / [`read_log_info`]: the MCAP log of a run.
//! - [`cleanup`]: removal of a run's shared-memory files, and of stale ones from killed runs.
//! - [`diag`]: diagnostic nodes (`clock`, `talker`, `listener`, `fls-echo`).
//!
//! See README.md for the lockstep protocol.
pub mod cleanup;
pub mod clock;
pub mod diag;
pub mod error;
pub mod foxglove;
pub mod json;
pub mod msg;
pub mod node;
pub mod os;
pub mod params;
pub mod pubsub;
pub mod record;
pub mod services;

pub use clock::ClockOwner;
pub use error::BusError;
pub use json::{JsonField, JsonMessage};
pub use msg::{Header, InvalidMessage, Validate};
pub use node::{BusNode, ClockSource, NodeConfig, Step, StepWait};
pub use params::{ParamError, Params};
pub use pubsub::{FlsFrame, FlsPublisher, FlsSubscriber, Message, Publisher, Subscriber};
pub use record::{
    read_log_info, read_log_messages, LogInfo, LogProblem, LoggedMessage, RecordError, Recorder,
    RecorderOptions, TopicInfo,
};
