//! `ReactiveFallback`: every tick re-ticks from child 0 (the mirror of ReactiveSequence).
//!
//! A child's Success halts all children and returns Success; Failure moves on. When child i
//! returns Running, every other child is halted (so a higher-priority child that starts
//! running preempts a lower one). All failed -> Failure with the last child's reason.

use super::{halt_all, halt_except, Latch};
use crate::builtin::{BuildInput, BuiltinSpec};
use crate::node::{Behavior, Ctx, Node};
use crate::status::{Halt, Status};

pub(crate) fn spec() -> BuiltinSpec {
    BuiltinSpec::control(
        "ReactiveFallback",
        "Re-ticks all children from the first on every tick; a success, or a higher child running, halts the others",
        |b: BuildInput| {
            Ok(Box::new(ReactiveFallback {
                children: b.children,
                latch: Latch::default(),
            }))
        },
    )
}

pub(crate) struct ReactiveFallback {
    children: Vec<Node>,
    latch: Latch,
}

impl Behavior for ReactiveFallback {
    fn tick(&mut self, ctx: &mut Ctx<'_>, _prev: Status) -> Status {
        if let Some(s) = self.latch.gate(&mut self.children, ctx) {
            return s;
        }
        let mut all_skipped = true;
        for i in 0..self.children.len() {
            let s = self.children[i].tick(ctx);
            all_skipped &= s == Status::Skipped;
            match s {
                Status::Running => {
                    let h = halt_except(&mut self.children, i, ctx);
                    self.latch.resume_after(h);
                    return Status::Running;
                }
                Status::Success => {
                    return self
                        .latch
                        .conclude(&mut self.children, ctx, Status::Success)
                }
                Status::Failure | Status::Skipped | Status::Idle => {}
            }
        }
        let s = if all_skipped {
            Status::Skipped
        } else {
            Status::Failure
        };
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
