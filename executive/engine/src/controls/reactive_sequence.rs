//! `ReactiveSequence`: every tick re-ticks from child 0 (conditions are re-checked while an
//! action runs).
//!
//! A child's Failure halts all children (a later running child is halted) and returns
//! Failure. When child i returns Running, every other child is halted: if an earlier child
//! turns from Success to Running, the later running child is halted. Skipped children are
//! passed over; all skipped -> Skipped.

use super::{halt_all, halt_except, Latch};
use crate::builtin::{BuildInput, BuiltinSpec};
use crate::node::{Behavior, Ctx, Node};
use crate::status::{Halt, Status};

pub(crate) fn spec() -> BuiltinSpec {
    BuiltinSpec::control(
        "ReactiveSequence",
        "Re-ticks all children from the first on every tick; a failure halts the running child",
        |b: BuildInput| {
            Ok(Box::new(ReactiveSequence::new(
                b.children,
                Status::Failure,
                Status::Success,
            )))
        },
    )
}

/// Children from the first on every tick until one returns `stop_on`; `ReactiveSequence`
/// stops on Failure (all done: Success), `ReactiveFallback` on Success (all done: Failure).
pub(crate) struct ReactiveSequence {
    children: Vec<Node>,
    stop_on: Status,
    all_done: Status,
    latch: Latch,
}

impl ReactiveSequence {
    pub(crate) fn new(children: Vec<Node>, stop_on: Status, all_done: Status) -> Self {
        ReactiveSequence {
            children,
            stop_on,
            all_done,
            latch: Latch::default(),
        }
    }
}

impl Behavior for ReactiveSequence {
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
                s if s == self.stop_on => return self.latch.conclude(&mut self.children, ctx, s),
                Status::Success | Status::Failure | Status::Skipped | Status::Idle => {}
            }
        }
        let s = if all_skipped {
            Status::Skipped
        } else {
            self.all_done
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
