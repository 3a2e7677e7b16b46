//! `ReactiveFallback`: every tick re-ticks from child 0 (the mirror of ReactiveSequence).
//!
//! A child's Success halts all children and returns Success; Failure moves on. When child i
//! returns Running, every other child is halted (so a higher-priority child that starts
//! running preempts a lower one). All failed -> Failure with the last child's reason.

use super::reactive_sequence::ReactiveSequence;
use crate::builtin::{BuildInput, BuiltinSpec};
use crate::status::Status;

pub(crate) fn spec() -> BuiltinSpec {
    BuiltinSpec::control(
        "ReactiveFallback",
        "Re-ticks all children from the first on every tick; a success, or a higher child running, halts the others",
        |b: BuildInput| {
            Ok(Box::new(ReactiveSequence::new(
                b.children,
                Status::Success,
                Status::Failure,
            )))
        },
    )
}
