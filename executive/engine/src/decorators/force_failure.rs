//! `ForceFailure`: a finished child counts as Failure (a failed child keeps its reason);
//! Running and Skipped pass through.

use crate::builtin::{BuildInput, BuiltinSpec};
use crate::node::{Behavior, Ctx, Node};
use crate::status::{Failure, Halt, Status};
use std::sync::Arc;

pub(crate) fn spec() -> BuiltinSpec {
    BuiltinSpec::decorator(
        "ForceFailure",
        "Fails whenever the child finishes (running passes through)",
        |mut b: BuildInput| {
            Ok(Box::new(ForceFailure {
                child: b.child()?,
                path: b.path,
            }))
        },
    )
}

pub(crate) struct ForceFailure {
    child: Node,
    path: Arc<str>,
}

impl Behavior for ForceFailure {
    fn tick(&mut self, ctx: &mut Ctx<'_>, _prev: Status) -> Status {
        match self.child.tick(ctx) {
            Status::Success => {
                self.child.reset(ctx);
                ctx.fail(Failure::new("forced_failure", "the child succeeded").at(&self.path))
            }
            Status::Failure => {
                self.child.reset(ctx);
                Status::Failure
            }
            s => s,
        }
    }
    fn halt(&mut self, ctx: &mut Ctx<'_>) -> Halt {
        self.child.halt(ctx)
    }
    fn children(&self) -> &[Node] {
        std::slice::from_ref(&self.child)
    }
}
