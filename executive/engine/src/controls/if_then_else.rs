//! `IfThenElse`: children `[condition, then, else?]`.
//!
//! The condition is evaluated once per run (not reactive): while it runs, the node runs; then
//! the chosen branch runs to completion. With two children and a false condition, the node
//! fails with the condition's reason.

use super::{halt_all, Latch};
use crate::builtin::{BuildInput, BuiltinSpec};
use crate::node::{Behavior, Ctx, Node};
use crate::status::{Halt, Status};

pub(crate) fn spec() -> BuiltinSpec {
    BuiltinSpec::control(
        "IfThenElse",
        "[condition, then, else?]: the condition is checked once, then the chosen branch runs to its end",
        |b: BuildInput| {
            Ok(Box::new(IfThenElse {
                children: b.children,
                branch: 0,
                latch: Latch::default(),
            }))
        },
    )
    .children(2, Some(3))
}

pub(crate) struct IfThenElse {
    children: Vec<Node>,
    /// 0: evaluating the condition; 1 or 2: running that branch.
    branch: usize,
    latch: Latch,
}

impl Behavior for IfThenElse {
    fn tick(&mut self, ctx: &mut Ctx<'_>, _prev: Status) -> Status {
        if let Some(s) = self.latch.gate(&mut self.children, ctx) {
            return s;
        }
        if self.branch == 0 {
            match self.children[0].tick(ctx) {
                Status::Running => return Status::Running,
                Status::Success => self.branch = 1,
                Status::Failure if self.children.len() == 3 => self.branch = 2,
                s @ (Status::Failure | Status::Skipped | Status::Idle) => {
                    return self.latch.conclude(&mut self.children, ctx, s)
                }
            }
        }
        let s = self.children[self.branch].tick(ctx);
        if s == Status::Running {
            return Status::Running;
        }
        self.branch = 0;
        self.latch.conclude(&mut self.children, ctx, s)
    }

    fn halt(&mut self, ctx: &mut Ctx<'_>) -> Halt {
        self.latch.clear();
        self.branch = 0;
        halt_all(&mut self.children, ctx)
    }

    fn children(&self) -> &[Node] {
        &self.children
    }
}
