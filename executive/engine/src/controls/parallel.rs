//! `Parallel(success_count, failure_count)`: ticks every unfinished child on each tick.
//!
//! Finished children are not re-ticked. The thresholds are checked after each child:
//! Success once `success_count` children succeeded, Failure once `failure_count` failed or
//! success became impossible. Defaults: success = all children (-1), failure = 1. Negative
//! counts count from the number of children (-1 = all). When the result is decided, the
//! still-running children are halted. Skipped children are re-ticked next time and, with the
//! default success_count, count toward "all"; all skipped -> Skipped.

use super::{halt_all, Latch};
use crate::builtin::{resolve_count, BuildInput, BuiltinSpec, StaticParams};
use crate::node::{Behavior, Ctx, Node};
use crate::ports::{Binding, PortSpec, PortType};
use crate::status::{Failure, Halt, Status};

fn check(p: &StaticParams<'_>, n: usize) -> Result<(), String> {
    for port in ["success_count", "failure_count"] {
        if let Some(v) = p.literal(port).and_then(|v| v.as_i64()) {
            resolve_count(v, n, port)?;
        }
    }
    Ok(())
}

pub(crate) fn spec() -> BuiltinSpec {
    BuiltinSpec::control(
        "Parallel",
        "Ticks all children concurrently; succeeds when success_count succeed, fails when failure_count fail",
        |mut b: BuildInput| {
            let n = b.children.len();
            Ok(Box::new(Parallel {
                success: b.ports.take("success_count"),
                failure: b.ports.take("failure_count"),
                completed: vec![false; n],
                succeeded: 0,
                failed: 0,
                last_failure: None,
                children: b.children,
                latch: Latch::default(),
                path: b.path,
            }))
        },
    )
    .port(
        PortSpec::input("success_count", PortType::I64, "children that must succeed (-1 = all)")
            .with_default(-1),
    )
    .port(
        PortSpec::input("failure_count", PortType::I64, "children whose failure fails the node")
            .with_default(1),
    )
    .check(check)
}

pub(crate) struct Parallel {
    children: Vec<Node>,
    success: Binding,
    failure: Binding,
    completed: Vec<bool>,
    succeeded: usize,
    failed: usize,
    last_failure: Option<Failure>,
    latch: Latch,
    path: std::sync::Arc<str>,
}

impl Parallel {
    fn clear(&mut self) {
        self.completed.iter_mut().for_each(|c| *c = false);
        self.succeeded = 0;
        self.failed = 0;
    }

    fn thresholds(&self, ctx: &mut Ctx<'_>) -> Result<(usize, usize, bool), Failure> {
        let n = self.children.len();
        let s = self.success.get::<i64>(ctx.bb, "success_count")?;
        let f = self.failure.get::<i64>(ctx.bb, "failure_count")?;
        let bad = |e| Failure::new("bad_input", e);
        Ok((
            resolve_count(s, n, "success_count").map_err(bad)?,
            resolve_count(f, n, "failure_count").map_err(bad)?,
            s < 0,
        ))
    }
}

impl Behavior for Parallel {
    fn tick(&mut self, ctx: &mut Ctx<'_>, _prev: Status) -> Status {
        if let Some(s) = self.latch.gate(&mut self.children, ctx) {
            return s;
        }
        let (need_success, need_failure, success_all) = match self.thresholds(ctx) {
            Ok(t) => t,
            Err(f) => {
                let f = f.at(&self.path);
                self.clear();
                ctx.failure = Some(f);
                return self
                    .latch
                    .conclude(&mut self.children, ctx, Status::Failure);
            }
        };
        let n = self.children.len();
        let mut skipped = 0;
        for i in 0..n {
            if !self.completed[i] {
                match self.children[i].tick(ctx) {
                    Status::Skipped => skipped += 1,
                    Status::Success => {
                        self.completed[i] = true;
                        self.succeeded += 1;
                    }
                    Status::Failure => {
                        self.completed[i] = true;
                        self.failed += 1;
                        self.last_failure = ctx.failure.clone();
                    }
                    Status::Running | Status::Idle => {}
                }
            }
            if self.succeeded >= need_success
                || (success_all && self.succeeded > 0 && self.succeeded + skipped >= need_success)
            {
                self.clear();
                return self
                    .latch
                    .conclude(&mut self.children, ctx, Status::Success);
            }
            if n - self.failed < need_success || self.failed >= need_failure {
                self.clear();
                ctx.failure = self.last_failure.take();
                return self
                    .latch
                    .conclude(&mut self.children, ctx, Status::Failure);
            }
        }
        if skipped == n {
            Status::Skipped
        } else {
            Status::Running
        }
    }

    fn halt(&mut self, ctx: &mut Ctx<'_>) -> Halt {
        self.latch.clear();
        self.clear();
        halt_all(&mut self.children, ctx)
    }

    fn children(&self) -> &[Node] {
        &self.children
    }
}
