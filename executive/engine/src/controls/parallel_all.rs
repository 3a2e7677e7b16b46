//! `ParallelAll(max_failures)`: ticks every unfinished child until all have finished, then
//! fails if at least `max_failures` failed (default 1; negative counts from the number of
//! children), else succeeds. The failure reason is the first child failure's.

use super::{halt_all, Latch};
use crate::builtin::{resolve_count, BuildInput, BuiltinSpec, StaticParams};
use crate::node::{Behavior, Ctx, Node};
use crate::ports::{Binding, PortSpec, PortType};
use crate::status::{Failure, Halt, Status};

fn check(p: &StaticParams<'_>, n: usize) -> Result<(), String> {
    if let Some(v) = p.literal("max_failures").and_then(|v| v.as_i64()) {
        resolve_count(v, n, "max_failures")?;
    }
    Ok(())
}

pub(crate) fn spec() -> BuiltinSpec {
    BuiltinSpec::control(
        "ParallelAll",
        "Runs all children to completion; fails if at least max_failures of them failed",
        |mut b: BuildInput| {
            let n = b.children.len();
            Ok(Box::new(ParallelAll {
                max_failures: b.ports.take("max_failures"),
                completed: vec![false; n],
                failed: 0,
                first_failure: None,
                children: b.children,
                latch: Latch::default(),
                path: b.path,
            }))
        },
    )
    .port(
        PortSpec::input(
            "max_failures",
            PortType::I64,
            "failed children that fail the node",
        )
        .with_default(1),
    )
    .check(check)
}

pub(crate) struct ParallelAll {
    children: Vec<Node>,
    max_failures: Binding,
    completed: Vec<bool>,
    failed: usize,
    first_failure: Option<Failure>,
    latch: Latch,
    path: std::sync::Arc<str>,
}

impl ParallelAll {
    fn clear(&mut self) {
        self.completed.iter_mut().for_each(|c| *c = false);
        self.failed = 0;
    }
}

impl Behavior for ParallelAll {
    fn tick(&mut self, ctx: &mut Ctx<'_>, _prev: Status) -> Status {
        if let Some(s) = self.latch.gate(&mut self.children, ctx) {
            return s;
        }
        let n = self.children.len();
        let limit = self
            .max_failures
            .get::<i64>(ctx.bb, "max_failures")
            .and_then(|v| {
                resolve_count(v, n, "max_failures").map_err(|e| Failure::new("bad_input", e))
            });
        let limit = match limit {
            Ok(l) => l,
            Err(f) => {
                ctx.failure = Some(f.at(&self.path));
                self.clear();
                return self
                    .latch
                    .conclude(&mut self.children, ctx, Status::Failure);
            }
        };
        let mut skipped = 0;
        for i in 0..n {
            if self.completed[i] {
                continue;
            }
            match self.children[i].tick(ctx) {
                Status::Success => self.completed[i] = true,
                Status::Failure => {
                    self.completed[i] = true;
                    self.failed += 1;
                    if self.first_failure.is_none() {
                        self.first_failure = ctx.failure.clone();
                    }
                }
                Status::Skipped => skipped += 1,
                Status::Running | Status::Idle => {}
            }
        }
        if skipped == n {
            return Status::Skipped;
        }
        let done = self.completed.iter().filter(|c| **c).count();
        if skipped + done >= n {
            let failed = self.failed >= limit;
            let reason = self.first_failure.take();
            self.clear();
            if failed {
                ctx.failure = reason;
                return self
                    .latch
                    .conclude(&mut self.children, ctx, Status::Failure);
            }
            return self
                .latch
                .conclude(&mut self.children, ctx, Status::Success);
        }
        Status::Running
    }

    fn halt(&mut self, ctx: &mut Ctx<'_>) -> Halt {
        self.latch.clear();
        self.clear();
        self.first_failure = None;
        halt_all(&mut self.children, ctx)
    }

    fn children(&self) -> &[Node] {
        &self.children
    }
}
