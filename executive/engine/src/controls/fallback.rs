//! `Fallback`: children in order until one succeeds (the mirror of Sequence).
//!
//! Running resumes at the same child; Success resets all and ends; Failure moves on; all
//! failed -> Failure with the last child's reason. A halt resets the index.

use super::sequence::Sequence;
use crate::builtin::{BuildInput, BuiltinSpec};
use crate::status::Status;

pub(crate) fn spec() -> BuiltinSpec {
    BuiltinSpec::control(
        "Fallback",
        "Ticks children in order until one succeeds; fails when all fail; resumes at the running child",
        |b: BuildInput| {
            Ok(Box::new(Sequence::new(
                b.children,
                Status::Success,
                Status::Failure,
            )))
        },
    )
}
