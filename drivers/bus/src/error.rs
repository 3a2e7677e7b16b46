//! Errors of the bus runtime.

use std::fmt;

/// Everything that can go wrong in the bus runtime. iceoryx2's own error types are many and
/// version-specific; they are carried as text (`detail`) together with what was being done.
#[derive(Debug, thiserror::Error)]
pub enum BusError {
    /// A node name, namespace or service name that the bus cannot use.
    #[error("invalid {what} '{value}': {reason}")]
    InvalidName {
        what: &'static str,
        value: String,
        reason: String,
    },
    /// An iceoryx2 operation failed.
    #[error("{context}: {detail}")]
    Iceoryx { context: String, detail: String },
    /// The process was asked to stop (SIGINT/SIGTERM, or the clock owner shut down) while it
    /// was waiting on the bus. Not a failure: a node returns from its loop.
    #[error("shutdown requested")]
    Shutdown,
    /// The lockstep protocol was violated (e.g. `step_done` for a step that was not handed out).
    #[error("lockstep protocol: {0}")]
    Protocol(String),
    /// The operation is not possible in this node's configuration (e.g. `ClockOwner` on a
    /// wall-clock node).
    #[error("{0}")]
    Usage(String),
    /// A file operation of the runtime (cleanup, recording) failed.
    #[error("{context}: {error}")]
    Io {
        context: String,
        error: std::io::Error,
    },
}

impl BusError {
    pub(crate) fn iox(context: impl Into<String>, detail: impl fmt::Debug) -> Self {
        BusError::Iceoryx {
            context: context.into(),
            detail: format!("{detail:?}"),
        }
    }

    /// True for [`BusError::Shutdown`]: the caller should end its loop cleanly.
    pub fn is_shutdown(&self) -> bool {
        matches!(self, BusError::Shutdown)
    }
}
