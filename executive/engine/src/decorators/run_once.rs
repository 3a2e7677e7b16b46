//! `RunOnce(then_skip)`: runs the child once; after it finished, returns Skipped for good
//! (`then_skip: true`, the default) or replays the child's final status (and reason).

use crate::builtin::{BuildInput, BuiltinSpec};
use crate::node::{Behavior, Ctx, Node};
use crate::ports::{Binding, PortSpec, PortType};
use crate::status::{Failure, Halt, Status};

pub(crate) fn spec() -> BuiltinSpec {
    BuiltinSpec::decorator(
        "RunOnce",
        "Runs the child once; afterwards returns skipped (then_skip) or the child's final status",
        |mut b: BuildInput| {
            Ok(Box::new(RunOnce {
                then_skip: b.ports.take("then_skip"),
                done: None,
                child: b.child()?,
            }))
        },
    )
    .port(
        PortSpec::input(
            "then_skip",
            PortType::Bool,
            "after the first run: skipped (true) or replay the status (false)",
        )
        .with_default(true),
    )
}

pub(crate) struct RunOnce {
    child: Node,
    then_skip: Binding,
    done: Option<(Status, Option<Failure>)>,
}

impl Behavior for RunOnce {
    fn tick(&mut self, ctx: &mut Ctx<'_>, _prev: Status) -> Status {
        if let Some((s, f)) = &self.done {
            let skip = match self.then_skip.get::<bool>(ctx.bb, "then_skip") {
                Ok(b) => b,
                Err(f) => return ctx.fail(f),
            };
            if skip {
                return Status::Skipped;
            }
            if *s == Status::Failure {
                ctx.failure = f.clone();
            }
            return *s;
        }
        let s = self.child.tick(ctx);
        if s.is_finished() {
            let f = if s == Status::Failure {
                ctx.failure.clone()
            } else {
                None
            };
            self.done = Some((s, f));
            self.child.reset(ctx);
        }
        s
    }
    fn halt(&mut self, ctx: &mut Ctx<'_>) -> Halt {
        self.child.halt(ctx)
    }
    fn children(&self) -> &[Node] {
        std::slice::from_ref(&self.child)
    }
}
