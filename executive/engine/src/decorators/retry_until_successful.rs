//! `RetryUntilSuccessful(num_attempts)`: re-runs a failing child up to `num_attempts` times
//! (-1 = forever); fails with the last failure's reason.
//!
//! As in BehaviorTree.CPP v4: a child that failed within one tick (it was not running
//! before) is retried on the next tick (the node returns Running), so each attempt sees fresh
//! inputs and a tick never loops; a child that failed after running is restarted in the same
//! tick. A halt resets the attempt counter.

use crate::builtin::{BuildInput, BuiltinSpec, StaticParams};
use crate::node::{Behavior, Ctx, Node};
use crate::ports::{Binding, PortSpec, PortType};
use crate::status::{Halt, Status};
use std::sync::Arc;

fn check(p: &StaticParams<'_>, _n: usize) -> Result<(), String> {
    match p.literal("num_attempts").and_then(|v| v.as_i64()) {
        Some(v) if v == 0 || v < -1 => {
            Err(format!("num_attempts = {v}: use >= 1, or -1 for forever"))
        }
        _ => Ok(()),
    }
}

pub(crate) fn spec() -> BuiltinSpec {
    BuiltinSpec::decorator(
        "RetryUntilSuccessful",
        "Retries a failing child up to num_attempts times (-1 = forever)",
        |mut b: BuildInput| {
            Ok(Box::new(Retry {
                attempts: b.ports.take("num_attempts"),
                tries: 0,
                child: b.child()?,
                path: b.path,
            }))
        },
    )
    .port(PortSpec::input(
        "num_attempts",
        PortType::I64,
        "attempts before failing (-1 = forever)",
    ))
    .check(check)
}

pub(crate) struct Retry {
    child: Node,
    attempts: Binding,
    tries: i64,
    path: Arc<str>,
}

impl Behavior for Retry {
    fn tick(&mut self, ctx: &mut Ctx<'_>, _prev: Status) -> Status {
        let max = match self.attempts.get::<i64>(ctx.bb, "num_attempts") {
            Ok(v) if v >= 1 || v == -1 => v,
            Ok(v) => {
                return ctx.fail(
                    crate::status::Failure::new(
                        "bad_input",
                        format!("num_attempts = {v}: use >= 1, or -1"),
                    )
                    .at(&self.path),
                )
            }
            Err(f) => return ctx.fail(f.at(&self.path)),
        };
        loop {
            let was_running = self.child.status == Status::Running;
            match self.child.tick(ctx) {
                Status::Success => {
                    self.tries = 0;
                    self.child.reset(ctx);
                    return Status::Success;
                }
                Status::Failure => {
                    self.tries += 1;
                    self.child.reset(ctx);
                    if max != -1 && self.tries >= max {
                        self.tries = 0;
                        return Status::Failure;
                    }
                    if !was_running {
                        return Status::Running;
                    }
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
        self.tries = 0;
        self.child.halt(ctx)
    }
    fn children(&self) -> &[Node] {
        std::slice::from_ref(&self.child)
    }
}
