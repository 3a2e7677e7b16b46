//! Node statuses, halt progress and failure reasons.

use std::borrow::Cow;
use std::fmt;
use std::sync::Arc;

/// What a node reports when ticked (BehaviorTree.CPP's `NodeStatus`).
///
/// A tick never returns `Idle`: it is the state of a node that is not running and has not
/// finished since its parent last reset it. `Skipped` means "I did not run"; a parent returns
/// `Skipped` only when all of its children were skipped.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Status {
    Idle,
    Running,
    Success,
    Failure,
    Skipped,
}

impl Status {
    /// Every status, in declaration order.
    pub const ALL: [Status; 5] = [
        Status::Idle,
        Status::Running,
        Status::Success,
        Status::Failure,
        Status::Skipped,
    ];

    /// `Success`, `Failure` or `Skipped`.
    pub fn is_finished(self) -> bool {
        matches!(self, Status::Success | Status::Failure | Status::Skipped)
    }

    /// Lower-case name, as written in test files: `idle`, `running`, `success`, `failure`, `skipped`.
    pub fn as_str(self) -> &'static str {
        match self {
            Status::Idle => "idle",
            Status::Running => "running",
            Status::Success => "success",
            Status::Failure => "failure",
            Status::Skipped => "skipped",
        }
    }

    /// Parses a status name, ignoring case (`success`, `SUCCESS`, `Success`).
    pub fn parse(s: &str) -> Option<Status> {
        Status::ALL
            .into_iter()
            .find(|st| st.as_str().eq_ignore_ascii_case(s.trim()))
    }
}

impl fmt::Display for Status {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

/// Progress of a halt request. A leaf that must bring the vehicle to a safe state answers
/// `Halting` and is asked again on every following tick until it answers `Done`; its parent
/// does not start another branch before that.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Halt {
    Done,
    Halting,
}

/// The state of a node as observers see it: a [`Status`] plus `Halting` (halt requested, the
/// node has not finished stopping yet).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum NodeState {
    Idle,
    Running,
    Halting,
    Success,
    Failure,
    Skipped,
}

impl NodeState {
    pub fn as_str(self) -> &'static str {
        match self {
            NodeState::Idle => "idle",
            NodeState::Running => "running",
            NodeState::Halting => "halting",
            NodeState::Success => "success",
            NodeState::Failure => "failure",
            NodeState::Skipped => "skipped",
        }
    }
}

impl From<Status> for NodeState {
    fn from(s: Status) -> Self {
        match s {
            Status::Idle => NodeState::Idle,
            Status::Running => NodeState::Running,
            Status::Success => NodeState::Success,
            Status::Failure => NodeState::Failure,
            Status::Skipped => NodeState::Skipped,
        }
    }
}

impl fmt::Display for NodeState {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

/// Why a node failed. Travels up unchanged through the controls that propagate a child's
/// failure, so the root result names the leaf that caused it.
///
/// `code` is a short machine-readable identifier (`chain_not_found`, `timeout`,
/// `check_failed`); `message` is for humans; `node_path` is the path of the node that
/// produced the failure (filled in by the engine when a leaf leaves it empty).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Failure {
    pub code: Cow<'static, str>,
    pub message: Cow<'static, str>,
    pub node_path: Arc<str>,
}

impl Failure {
    /// A failure with a code and a message; the engine fills in the node path.
    pub fn new(code: impl Into<Cow<'static, str>>, message: impl Into<Cow<'static, str>>) -> Self {
        Failure {
            code: code.into(),
            message: message.into(),
            node_path: Arc::from(""),
        }
    }

    /// The same failure, attributed to `path` if it has no path yet.
    pub fn at(mut self, path: &Arc<str>) -> Self {
        if self.node_path.is_empty() {
            self.node_path = path.clone();
        }
        self
    }
}

impl fmt::Display for Failure {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}: {}", self.code, self.message)?;
        if !self.node_path.is_empty() {
            write!(f, " (at {})", self.node_path)?;
        }
        Ok(())
    }
}

impl std::error::Error for Failure {}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn status_names_round_trip_case_insensitively() {
        for s in Status::ALL {
            assert_eq!(Status::parse(s.as_str()), Some(s));
            assert_eq!(Status::parse(&s.as_str().to_uppercase()), Some(s));
        }
        assert_eq!(Status::parse("succes"), None);
    }

    #[test]
    fn failure_display_names_code_message_and_path() {
        let f = Failure::new("chain_not_found", "no chain in 30 s").at(&Arc::from("m/Find"));
        assert_eq!(
            f.to_string(),
            "chain_not_found: no chain in 30 s (at m/Find)"
        );
        // A path set by the leaf is kept.
        let g = f.clone().at(&Arc::from("other"));
        assert_eq!(&*g.node_path, "m/Find");
    }
}
