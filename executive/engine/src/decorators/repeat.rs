//! `Repeat(num_cycles)`: runs the child to success `num_cycles` times (-1 = forever); a
//! failure ends it with Failure.
//!
//! As in BehaviorTree.CPP v4: a child that succeeded within one tick is run again on the next
//! tick (the node returns Running); one that succeeded after running is restarted in the same
//! tick. A halt resets the counter.

use crate::builtin::{BuildInput, BuiltinSpec, StaticParams};
use crate::node::{Behavior, Ctx, Node};
use crate::ports::{Binding, PortSpec, PortType};
use crate::status::{Failure, Halt, Status};
use std::sync::Arc;

fn check(p: &StaticParams<'_>, _n: usize) -> Result<(), String> {
    match p.literal("num_cycles").and_then(|v| v.as_i64()) {
        Some(v) if v < -1 => Err(format!("num_cycles = {v}: use >= 0, or -1 for forever")),
        _ => Ok(()),
    }
}

pub(crate) fn spec() -> BuiltinSpec {
    BuiltinSpec::decorator(
        "Repeat",
        "Runs the child num_cycles times while it succeeds (-1 = forever)",
        |mut b: BuildInput| {
            Ok(Box::new(Repeat {
                cycles: b.ports.take("num_cycles"),
                done: 0,
                child: b.child()?,
                path: b.path,
            }))
        },
    )
    .port(PortSpec::input(
        "num_cycles",
        PortType::I64,
        "successful runs needed (-1 = forever)",
    ))
    .check(check)
}

pub(crate) struct Repeat {
    child: Node,
    cycles: Binding,
    done: i64,
    path: Arc<str>,
}

impl Behavior for Repeat {
    fn tick(&mut self, ctx: &mut Ctx<'_>, _prev: Status) -> Status {
        let max = match self.cycles.get::<i64>(ctx.bb, "num_cycles") {
            Ok(v) if v >= -1 => v,
            Ok(v) => {
                return ctx.fail(
                    Failure::new("bad_input", format!("num_cycles = {v}: use >= 0, or -1"))
                        .at(&self.path),
                )
            }
            Err(f) => return ctx.fail(f.at(&self.path)),
        };
        if max == 0 {
            return Status::Success;
        }
        loop {
            let was_running = self.child.status == Status::Running;
            match self.child.tick(ctx) {
                Status::Success => {
                    self.done += 1;
                    self.child.reset(ctx);
                    if max != -1 && self.done >= max {
                        self.done = 0;
                        return Status::Success;
                    }
                    if !was_running {
                        return Status::Running;
                    }
                }
                Status::Failure => {
                    self.done = 0;
                    self.child.reset(ctx);
                    return Status::Failure;
                }
                Status::Skipped => {
                    self.child.reset(ctx);
                    return Status::Skipped;
                }
                Status::Running | Status::Idle => return Status::Running,
            }
        }
    }
    fn halt(&mut self, ctx: &mut Ctx<'_>) -> Halt {
        self.done = 0;
        self.child.halt(ctx)
    }
    fn children(&self) -> &[Node] {
        std::slice::from_ref(&self.child)
    }
}
