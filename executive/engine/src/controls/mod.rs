//! Control nodes (several children), one kind per file, and the halting helpers they share.
//!
//! Multi-tick halting: when a control must halt children (to switch branch, or because its
//! result is decided) and one answers `Halting`, the control returns `Running`, keeps halting
//! on later ticks (ticking nothing else), and only then goes on: it returns the decided result
//! ([`Latch::conclude`]) or resumes its normal tick ([`Latch::resume_after`]).

pub(crate) mod fallback;
pub(crate) mod if_then_else;
pub(crate) mod parallel;
pub(crate) mod parallel_all;
pub(crate) mod reactive_fallback;
pub(crate) mod reactive_sequence;
pub(crate) mod sequence;
pub(crate) mod sequence_with_memory;
pub(crate) mod switch;
pub(crate) mod while_do_else;

use crate::builtin::BuiltinSpec;
use crate::node::{Ctx, Node};
use crate::status::{Failure, Halt, Status};

pub(crate) fn specs() -> Vec<BuiltinSpec> {
    vec![
        sequence::spec(),
        sequence_with_memory::spec(),
        reactive_sequence::spec(),
        fallback::spec(),
        reactive_fallback::spec(),
        parallel::spec(),
        parallel_all::spec(),
        if_then_else::spec(),
        while_do_else::spec(),
        switch::spec(),
    ]
}

fn fold(a: Halt, b: Halt) -> Halt {
    if a == Halt::Halting || b == Halt::Halting {
        Halt::Halting
    } else {
        Halt::Done
    }
}

/// Halts running children, resets finished ones.
pub(crate) fn halt_all(children: &mut [Node], ctx: &mut Ctx<'_>) -> Halt {
    children
        .iter_mut()
        .fold(Halt::Done, |h, c| fold(h, c.halt(ctx)))
}

/// Halts/resets the children from index `from` on.
pub(crate) fn halt_from(children: &mut [Node], from: usize, ctx: &mut Ctx<'_>) -> Halt {
    children
        .iter_mut()
        .skip(from)
        .fold(Halt::Done, |h, c| fold(h, c.halt(ctx)))
}

/// Halts/resets every child but `keep`.
pub(crate) fn halt_except(children: &mut [Node], keep: usize, ctx: &mut Ctx<'_>) -> Halt {
    children
        .iter_mut()
        .enumerate()
        .filter(|(i, _)| *i != keep)
        .fold(Halt::Done, |h, (_, c)| fold(h, c.halt(ctx)))
}

/// Goes on halting the children that are still halting.
pub(crate) fn continue_halts(children: &mut [Node], ctx: &mut Ctx<'_>) -> Halt {
    children
        .iter_mut()
        .filter(|c| c.halting)
        .fold(Halt::Done, |h, c| fold(h, c.halt(ctx)))
}

enum Pending {
    /// Return this result (and failure reason) once the halts are done.
    Finish(Status, Option<Failure>),
    /// Go on with a normal tick once the halts are done.
    Resume,
}

/// A control's memory of halts that are still in progress.
#[derive(Default)]
pub(crate) struct Latch(Option<Pending>);

impl Latch {
    pub fn clear(&mut self) {
        self.0 = None;
    }

    /// Call at the top of a tick. `Some(status)`: the tick is over (still halting, or the
    /// decided result is returned now); `None`: tick normally.
    #[inline]
    pub fn gate(&mut self, children: &mut [Node], ctx: &mut Ctx<'_>) -> Option<Status> {
        let p = self.0.take()?;
        if continue_halts(children, ctx) == Halt::Halting {
            self.0 = Some(p);
            return Some(Status::Running);
        }
        match p {
            Pending::Finish(s, f) => {
                if s == Status::Failure {
                    ctx.failure = f;
                }
                Some(s)
            }
            Pending::Resume => None,
        }
    }

    /// Ends the control's run with `s`: halts running children and resets the others. If a
    /// child is still halting, returns `Running` and returns `s` on the tick its halt is done.
    #[inline]
    pub fn conclude(&mut self, children: &mut [Node], ctx: &mut Ctx<'_>, s: Status) -> Status {
        match halt_all(children, ctx) {
            Halt::Done => s,
            Halt::Halting => self.finish_later(ctx, s),
        }
    }

    /// Children are still halting: return `Running` now and `s` once they are done.
    pub fn finish_later(&mut self, ctx: &mut Ctx<'_>, s: Status) -> Status {
        let f = if s == Status::Failure {
            ctx.failure.take()
        } else {
            None
        };
        self.0 = Some(Pending::Finish(s, f));
        Status::Running
    }

    /// After halting children to switch branch: `true` if one is still halting (the caller
    /// returns `Running`; the tick resumes once the halt is done).
    #[inline]
    pub fn resume_after(&mut self, h: Halt) -> bool {
        if h == Halt::Halting {
            self.0 = Some(Pending::Resume);
            true
        } else {
            false
        }
    }
}
