//! `Delay(delay_s)`: Running for `delay_s` seconds of engine time after this node started,
//! then ticks the child (in the same tick) and passes its status through.

use super::TIME_EPS_S;
use crate::builtin::{BuildInput, BuiltinSpec, StaticParams};
use crate::node::{Behavior, Ctx, Node};
use crate::ports::{Binding, PortSpec, PortType};
use crate::status::{Failure, Halt, Status};
use std::sync::Arc;

fn check(p: &StaticParams<'_>, _n: usize) -> Result<(), String> {
    match p.literal("delay_s").and_then(|v| v.as_f64()) {
        Some(t) if !(t >= 0.0 && t.is_finite()) => Err(format!("delay_s = {t}: must be >= 0")),
        _ => Ok(()),
    }
}

pub(crate) fn spec() -> BuiltinSpec {
    BuiltinSpec::decorator(
        "Delay",
        "Waits delay_s of engine time, then runs the child",
        |mut b: BuildInput| {
            Ok(Box::new(Delay {
                delay: b.ports.take("delay_s"),
                until_s: None,
                child: b.child()?,
                path: b.path,
            }))
        },
    )
    .port(PortSpec::input(
        "delay_s",
        PortType::F64,
        "seconds of engine time before the child starts",
    ))
    .check(check)
}

pub(crate) struct Delay {
    child: Node,
    delay: Binding,
    until_s: Option<f64>,
    path: Arc<str>,
}

impl Behavior for Delay {
    fn tick(&mut self, ctx: &mut Ctx<'_>, _prev: Status) -> Status {
        let until = match self.until_s {
            Some(u) => u,
            None => {
                let d = match self.delay.get::<f64>(ctx.bb, "delay_s") {
                    Ok(d) if d >= 0.0 && d.is_finite() => d,
                    Ok(d) => {
                        return ctx.fail(
                            Failure::new("bad_input", format!("delay_s = {d}: must be >= 0"))
                                .at(&self.path),
                        )
                    }
                    Err(f) => return ctx.fail(f.at(&self.path)),
                };
                let u = ctx.now_s + d;
                self.until_s = Some(u);
                u
            }
        };
        if ctx.now_s < until - TIME_EPS_S {
            return Status::Running;
        }
        let s = self.child.tick(ctx);
        if s.is_finished() {
            self.until_s = None;
            self.child.reset(ctx);
        }
        s
    }
    fn halt(&mut self, ctx: &mut Ctx<'_>) -> Halt {
        self.until_s = None;
        self.child.halt(ctx)
    }
    fn children(&self) -> &[Node] {
        std::slice::from_ref(&self.child)
    }
}
