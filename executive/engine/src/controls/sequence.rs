//! `Sequence`: children in order until one fails.
//!
//! Running: the next tick resumes at the same child (earlier children are not re-ticked).
//! Failure: every child is reset and the next run starts again at child 0. A halt resets the
//! index. Skipped children are passed over; all skipped -> Skipped.

use super::{halt_all, Latch};
use crate::builtin::{BuildInput, BuiltinSpec};
use crate::node::{Behavior, Ctx, Node};
use crate::status::{Halt, Status};

pub(crate) fn spec() -> BuiltinSpec {
    BuiltinSpec::control(
        "Sequence",
        "Ticks children in order; fails at the first failure, succeeds when all succeed; resumes at the running child",
        |b: BuildInput| {
            Ok(Box::new(Sequence::new(
                b.children,
                Status::Failure,
                Status::Success,
            )))
        },
    )
}

/// Children in order, resuming at the running one, until one returns `stop_on`; `Sequence`
/// stops on Failure (all done: Success), `Fallback` on Success (all done: Failure).
pub(crate) struct Sequence {
    children: Vec<Node>,
    stop_on: Status,
    all_done: Status,
    idx: usize,
    skipped: usize,
    latch: Latch,
}

impl Sequence {
    pub(crate) fn new(children: Vec<Node>, stop_on: Status, all_done: Status) -> Self {
        Sequence {
            children,
            stop_on,
            all_done,
            idx: 0,
            skipped: 0,
            latch: Latch::default(),
        }
    }
}

impl Behavior for Sequence {
    fn tick(&mut self, ctx: &mut Ctx<'_>, prev: Status) -> Status {
        if let Some(s) = self.latch.gate(&mut self.children, ctx) {
            return s;
        }
        if prev != Status::Running {
            self.skipped = 0;
        }
        let n = self.children.len();
        while self.idx < n {
            match self.children[self.idx].tick(ctx) {
                Status::Running => return Status::Running,
                s if s == self.stop_on => {
                    self.idx = 0;
                    self.skipped = 0;
                    return self.latch.conclude(&mut self.children, ctx, s);
                }
                Status::Skipped => {
                    self.skipped += 1;
                    self.idx += 1;
                }
                Status::Success | Status::Failure | Status::Idle => self.idx += 1,
            }
        }
        let all_skipped = self.skipped == n;
        self.idx = 0;
        self.skipped = 0;
        let s = if all_skipped {
            Status::Skipped
        } else {
            self.all_done
        };
        self.latch.conclude(&mut self.children, ctx, s)
    }

    fn halt(&mut self, ctx: &mut Ctx<'_>) -> Halt {
        self.latch.clear();
        let h = halt_all(&mut self.children, ctx);
        if h == Halt::Done {
            self.idx = 0;
            self.skipped = 0;
        }
        h
    }

    fn children(&self) -> &[Node] {
        &self.children
    }
}
