//! `Precondition(if, else)`: ticks the child only if the condition `if` holds when the child
//! is about to start (it is not re-checked while the child runs); otherwise returns `else`
//! (default `failure`, with reason `precondition_false`).

use crate::builtin::{BuildInput, BuiltinSpec};
use crate::node::{Behavior, Ctx, Node};
use crate::ports::{Binding, PortSpec, PortType};
use crate::status::{Failure, Halt, Status};
use std::sync::Arc;

const ELSE: &[&str] = &["failure", "success", "skipped", "running"];

pub(crate) fn spec() -> BuiltinSpec {
    BuiltinSpec::decorator(
        "Precondition",
        "Runs the child only if the condition holds; otherwise returns the else status",
        |mut b: BuildInput| {
            Ok(Box::new(Precondition {
                cond: b.ports.take("if"),
                otherwise: b.ports.take("else"),
                running: false,
                child: b.child()?,
                path: b.path,
            }))
        },
    )
    .port(PortSpec::input(
        "if",
        PortType::Condition,
        "true, false, \"{key}\" or \"{key} OP value\" (OP: == != < <= > >=)",
    ))
    .port(
        PortSpec::input(
            "else",
            PortType::Enum(ELSE),
            "status when the condition is false",
        )
        .with_default("failure"),
    )
}

pub(crate) struct Precondition {
    child: Node,
    cond: Binding,
    otherwise: Binding,
    running: bool,
    path: Arc<str>,
}

impl Behavior for Precondition {
    fn tick(&mut self, ctx: &mut Ctx<'_>, _prev: Status) -> Status {
        if !self.running {
            match self.cond.condition(ctx.bb, "if") {
                Ok(true) => self.running = true,
                Ok(false) => {
                    let other = match self.otherwise.get::<String>(ctx.bb, "else") {
                        Ok(s) => s,
                        Err(f) => return ctx.fail(f.at(&self.path)),
                    };
                    return match Status::parse(&other) {
                        Some(Status::Failure) => {
                            let why = match &self.cond {
                                Binding::Condition(c) => c.explain(ctx.bb),
                                Binding::Key { key, .. } => format!("{{{key}}} is false"),
                                _ => "false".to_string(),
                            };
                            ctx.fail(
                                Failure::new("precondition_false", format!("if: {why}"))
                                    .at(&self.path),
                            )
                        }
                        Some(s @ (Status::Success | Status::Skipped | Status::Running)) => s,
                        _ => ctx.fail(
                            Failure::new(
                                "bad_input",
                                format!("else = {other:?}: use one of {}", ELSE.join(", ")),
                            )
                            .at(&self.path),
                        ),
                    };
                }
                Err(f) => return ctx.fail(f.at(&self.path)),
            }
        }
        let s = self.child.tick(ctx);
        if s.is_finished() {
            self.running = false;
            self.child.reset(ctx);
        }
        s
    }
    fn halt(&mut self, ctx: &mut Ctx<'_>) -> Halt {
        self.running = false;
        self.child.halt(ctx)
    }
    fn children(&self) -> &[Node] {
        std::slice::from_ref(&self.child)
    }
}
