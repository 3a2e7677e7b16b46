//! `WhileDoElse`: children `[condition, do, else?]`.
//!
//! The condition is re-evaluated on every tick; while it succeeds `do` runs, while it fails
//! `else` runs (or, with two children, the node fails with the condition's reason). If the
//! condition flips, the branch that was running is halted before the other one starts. A
//! running condition makes the node return Running without ticking a branch.

use super::{halt_all, Latch};
use crate::builtin::{BuildInput, BuiltinSpec};
use crate::node::{Behavior, Ctx, Node};
use crate::status::{Halt, Status};

pub(crate) fn spec() -> BuiltinSpec {
    BuiltinSpec::control(
        "WhileDoElse",
        "[condition, do, else?]: the condition is re-checked every tick; a flip halts the other branch",
        |b: BuildInput| {
            Ok(Box::new(WhileDoElse {
                children: b.children,
                latch: Latch::default(),
            }))
        },
    )
    .children(2, Some(3))
}

pub(crate) struct WhileDoElse {
    children: Vec<Node>,
    latch: Latch,
}

impl Behavior for WhileDoElse {
    fn tick(&mut self, ctx: &mut Ctx<'_>, _prev: Status) -> Status {
        if let Some(s) = self.latch.gate(&mut self.children, ctx) {
            return s;
        }
        let n = self.children.len();
        let branch = match self.children[0].tick(ctx) {
            Status::Running => return Status::Running,
            Status::Success => 1,
            Status::Failure if n == 3 => 2,
            s @ (Status::Failure | Status::Skipped | Status::Idle) => {
                return self.latch.conclude(&mut self.children, ctx, s)
            }
        };
        // Halt the other branch (if it was running) before this one may start.
        let other = if branch == 1 { 2 } else { 1 };
        if other < n && self.children[other].is_active() {
            let h = self.children[other].halt(ctx);
            if self.latch.resume_after(h) {
                return Status::Running;
            }
        }
        let s = self.children[branch].tick(ctx);
        if s == Status::Running {
            return Status::Running;
        }
        self.latch.conclude(&mut self.children, ctx, s)
    }

    fn halt(&mut self, ctx: &mut Ctx<'_>) -> Halt {
        self.latch.clear();
        halt_all(&mut self.children, ctx)
    }

    fn children(&self) -> &[Node] {
        &self.children
    }
}
