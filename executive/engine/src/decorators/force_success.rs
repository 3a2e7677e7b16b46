//! `ForceSuccess`: a finished child counts as Success; Running and Skipped pass through.

use crate::builtin::{BuildInput, BuiltinSpec};
use crate::node::{Behavior, Ctx, Node};
use crate::status::{Halt, Status};

pub(crate) fn spec() -> BuiltinSpec {
    BuiltinSpec::decorator(
        "ForceSuccess",
        "Succeeds whenever the child finishes (running passes through)",
        |mut b: BuildInput| Ok(Box::new(ForceSuccess { child: b.child()? })),
    )
}

pub(crate) struct ForceSuccess {
    child: Node,
}

impl Behavior for ForceSuccess {
    fn tick(&mut self, ctx: &mut Ctx<'_>, _prev: Status) -> Status {
        match self.child.tick(ctx) {
            Status::Success | Status::Failure => {
                self.child.reset(ctx);
                Status::Success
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
