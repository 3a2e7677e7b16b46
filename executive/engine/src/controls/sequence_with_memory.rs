//! `SequenceWithMemory`: a Sequence that remembers where it was.
//!
//! On Failure it keeps its index: the failed child runs again next time (earlier children are
//! not re-run), and a halt does not reset the index either. Only success of the last child
//! starts it over.

use super::{halt_all, halt_from, Latch};
use crate::builtin::{BuildInput, BuiltinSpec};
use crate::node::{Behavior, Ctx, Node};
use crate::status::{Halt, Status};

pub(crate) fn spec() -> BuiltinSpec {
    BuiltinSpec::control(
        "SequenceWithMemory",
        "Sequence that keeps its position on failure and halt: the failed child runs again next time",
        |b: BuildInput| {
            Ok(Box::new(SequenceWithMemory {
                children: b.children,
                idx: 0,
                skipped: 0,
                latch: Latch::default(),
            }))
        },
    )
}

pub(crate) struct SequenceWithMemory {
    children: Vec<Node>,
    idx: usize,
    skipped: usize,
    latch: Latch,
}

impl Behavior for SequenceWithMemory {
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
                Status::Failure => {
                    // Keep the index; earlier children keep their Success.
                    return match halt_from(&mut self.children, self.idx, ctx) {
                        Halt::Done => Status::Failure,
                        Halt::Halting => self.latch.finish_later(ctx, Status::Failure),
                    };
                }
                Status::Skipped => {
                    self.skipped += 1;
                    self.idx += 1;
                }
                Status::Success | Status::Idle => self.idx += 1,
            }
        }
        let all_skipped = self.skipped == n;
        self.idx = 0;
        self.skipped = 0;
        let s = if all_skipped {
            Status::Skipped
        } else {
            Status::Success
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
