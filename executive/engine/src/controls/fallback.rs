//! `Fallback`: children in order until one succeeds (the mirror of Sequence).
//!
//! Running resumes at the same child; Success resets all and ends; Failure moves on; all
//! failed -> Failure with the last child's reason. A halt resets the index.

use super::{halt_all, Latch};
use crate::builtin::{BuildInput, BuiltinSpec};
use crate::node::{Behavior, Ctx, Node};
use crate::status::{Halt, Status};

pub(crate) fn spec() -> BuiltinSpec {
    BuiltinSpec::control(
        "Fallback",
        "Ticks children in order until one succeeds; fails when all fail; resumes at the running child",
        |b: BuildInput| {
            Ok(Box::new(Fallback {
                children: b.children,
                idx: 0,
                skipped: 0,
                latch: Latch::default(),
            }))
        },
    )
}

pub(crate) struct Fallback {
    children: Vec<Node>,
    idx: usize,
    skipped: usize,
    latch: Latch,
}

impl Behavior for Fallback {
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
                Status::Success => {
                    self.idx = 0;
                    self.skipped = 0;
                    return self
                        .latch
                        .conclude(&mut self.children, ctx, Status::Success);
                }
                Status::Skipped => {
                    self.skipped += 1;
                    self.idx += 1;
                }
                Status::Failure | Status::Idle => self.idx += 1,
            }
        }
        let all_skipped = self.skipped == n;
        self.idx = 0;
        self.skipped = 0;
        let s = if all_skipped {
            Status::Skipped
        } else {
            Status::Failure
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
