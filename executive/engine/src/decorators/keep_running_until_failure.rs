//! `KeepRunningUntilFailure`: restarts the child after each success (returning Running);
//! fails when the child fails.

use crate::builtin::{BuildInput, BuiltinSpec};
use crate::node::{Behavior, Ctx, Node};
use crate::status::{Halt, Status};

pub(crate) fn spec() -> BuiltinSpec {
    BuiltinSpec::decorator(
        "KeepRunningUntilFailure",
        "Restarts the child after every success (returns running) until it fails",
        |mut b: BuildInput| Ok(Box::new(KeepRunningUntilFailure { child: b.child()? })),
    )
}

pub(crate) struct KeepRunningUntilFailure {
    child: Node,
}

impl Behavior for KeepRunningUntilFailure {
    fn tick(&mut self, ctx: &mut Ctx<'_>, _prev: Status) -> Status {
        match self.child.tick(ctx) {
            Status::Success => {
                self.child.reset(ctx);
                Status::Running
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
