//! `Inverter`: Success <-> Failure; Running and Skipped pass through.

use crate::builtin::{BuildInput, BuiltinSpec};
use crate::node::{Behavior, Ctx, Node};
use crate::status::{Failure, Halt, Status};
use std::sync::Arc;

pub(crate) fn spec() -> BuiltinSpec {
    BuiltinSpec::decorator(
        "Inverter",
        "Turns the child's success into failure and failure into success",
        |mut b: BuildInput| {
            Ok(Box::new(Inverter {
                child: b.child()?,
                path: b.path,
            }))
        },
    )
}

pub(crate) struct Inverter {
    child: Node,
    path: Arc<str>,
}

impl Behavior for Inverter {
    fn tick(&mut self, ctx: &mut Ctx<'_>, _prev: Status) -> Status {
        match self.child.tick(ctx) {
            Status::Success => {
                self.child.reset(ctx);
                ctx.fail(Failure::new("inverted", "the child succeeded").at(&self.path))
            }
            Status::Failure => {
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
