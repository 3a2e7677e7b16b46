//! `Timeout(timeout_s)`: fails with reason `timeout` when the child has not finished
//! `timeout_s` seconds of engine time after this node started; the child is halted first (and
//! if its halt takes several ticks, the node stays Running until it is done). The deadline is
//! checked before the child is ticked, so it wins a tie.

use super::TIME_EPS_S;
use crate::builtin::{BuildInput, BuiltinSpec};
use crate::controls::Latch;
use crate::node::{Behavior, Ctx, Node};
use crate::ports::{Binding, PortSpec, PortType};
use crate::status::{Failure, Halt, Status};
use std::sync::Arc;

pub(crate) fn spec() -> BuiltinSpec {
    BuiltinSpec::decorator(
        "Timeout",
        "Halts the child and fails (reason timeout) if it runs longer than timeout_s of engine time",
        |mut b: BuildInput| {
            Ok(Box::new(Timeout {
                timeout: b.ports.take("timeout_s"),
                deadline_s: None,
                latch: Latch::default(),
                child: b.child()?,
                path: b.path,
            }))
        },
    )
    // The range also refuses a literal 0, a negative or an infinite timeout at load.
    .port(PortSpec::input("timeout_s", PortType::F64, "seconds of engine time").with_range(1e-3, 1e9))
}

pub(crate) struct Timeout {
    child: Node,
    timeout: Binding,
    deadline_s: Option<(f64, f64)>,
    latch: Latch,
    path: Arc<str>,
}

impl Behavior for Timeout {
    fn tick(&mut self, ctx: &mut Ctx<'_>, _prev: Status) -> Status {
        if let Some(s) = self.latch.gate(std::slice::from_mut(&mut self.child), ctx) {
            return s;
        }
        let (deadline, limit) = match self.deadline_s {
            Some(d) => d,
            None => {
                let t = match self.timeout.get::<f64>(ctx.bb, "timeout_s") {
                    Ok(t) if t > 0.0 && t.is_finite() => t,
                    Ok(t) => {
                        return ctx.fail(
                            Failure::new("bad_input", format!("timeout_s = {t}: must be > 0"))
                                .at(&self.path),
                        )
                    }
                    Err(f) => return ctx.fail(f.at(&self.path)),
                };
                let d = (ctx.now_s + t, t);
                self.deadline_s = Some(d);
                d
            }
        };
        if ctx.now_s >= deadline - TIME_EPS_S {
            self.deadline_s = None;
            ctx.failure = Some(
                Failure::new("timeout", format!("not finished after {limit} s")).at(&self.path),
            );
            return self.latch.conclude(
                std::slice::from_mut(&mut self.child),
                ctx,
                Status::Failure,
            );
        }
        let s = self.child.tick(ctx);
        if s.is_finished() {
            self.deadline_s = None;
            self.child.reset(ctx);
        }
        s
    }
    fn halt(&mut self, ctx: &mut Ctx<'_>) -> Halt {
        self.latch.clear();
        self.deadline_s = None;
        self.child.halt(ctx)
    }
    fn children(&self) -> &[Node] {
        std::slice::from_ref(&self.child)
    }
}
