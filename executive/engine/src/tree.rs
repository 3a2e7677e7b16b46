//! A built, runnable tree: tick it with engine time, halt it, read its blackboard.

use std::collections::BTreeSet;
use std::sync::Arc;

use crate::blackboard::Blackboard;
use crate::clock::Clock;
use crate::diag::{Diagnostic, Span};
use crate::node::{Category, Ctx, Node, Observer, Transition};
use crate::status::{Failure, Halt, NodeState, Status};

/// The root's status after a tick; `failure` is set when `status` is `Failure`.
#[derive(Clone, Debug, PartialEq)]
pub struct TickResult {
    pub status: Status,
    pub failure: Option<Failure>,
}

/// One node of a tree, for display and statistics.
#[derive(Clone, Debug)]
pub struct NodeInfo {
    pub depth: usize,
    pub path: Arc<str>,
    pub kind: Arc<str>,
    pub name: Option<Arc<str>>,
    pub category: Category,
    pub state: NodeState,
    /// Times ticked since the tree was built.
    pub ticks: u64,
    /// Times halted while running.
    pub halts: u64,
    pub params: Vec<(String, String)>,
    pub span: Span,
}

pub struct Tree {
    pub(crate) name: String,
    pub(crate) root: Node,
    pub(crate) bb: Blackboard,
    pub(crate) ticks: u64,
    pub(crate) observer: Option<Box<Observer>>,
    pub(crate) warnings: Vec<Diagnostic>,
    pub(crate) leaf_kinds: BTreeSet<String>,
}

impl Tree {
    /// The mission name.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// Ticks the root once at engine time `now_s` (s). When the root finishes it is reset, so
    /// the next tick starts the tree again. While a halt is in progress (see [`Tree::halt`])
    /// a tick only goes on halting and returns `Running`.
    pub fn tick(&mut self, now_s: f64) -> TickResult {
        if !now_s.is_finite() {
            return TickResult {
                status: Status::Failure,
                failure: Some(Failure {
                    code: "bad_clock".into(),
                    message: format!("engine time {now_s} is not finite").into(),
                    node_path: self.root.meta.path.clone(),
                }),
            };
        }
        self.ticks += 1;
        let mut ctx = Ctx {
            now_s,
            bb: &mut self.bb,
            failure: None,
            observer: self.observer.as_deref_mut(),
        };
        if self.root.halting {
            let _ = self.root.halt(&mut ctx);
            return TickResult {
                status: Status::Running,
                failure: None,
            };
        }
        let status = self.root.tick(&mut ctx);
        let failure = if status == Status::Failure {
            Some(ctx.failure.take().unwrap_or_else(|| Failure {
                code: "failed".into(),
                message: "the tree failed".into(),
                node_path: self.root.meta.path.clone(),
            }))
        } else {
            None
        };
        if status.is_finished() {
            self.root.reset(&mut ctx);
        }
        TickResult { status, failure }
    }

    /// Ticks with the time of `clock`.
    pub fn tick_with(&mut self, clock: &dyn Clock) -> TickResult {
        self.tick(clock.now_s())
    }

    /// Halts the running tree. `Halting`: a leaf is still stopping; call `halt` again (or
    /// `tick`) on later ticks until it returns `Done`.
    pub fn halt(&mut self, now_s: f64) -> Halt {
        let mut ctx = Ctx {
            now_s,
            bb: &mut self.bb,
            failure: None,
            observer: self.observer.as_deref_mut(),
        };
        self.root.halt(&mut ctx)
    }

    /// The root's state (`Idle` between runs, `Halting` during a halt).
    pub fn state(&self) -> NodeState {
        self.root.state()
    }

    pub fn blackboard(&self) -> &Blackboard {
        &self.bb
    }

    /// For values coming from outside (bus data, operator commands).
    pub fn blackboard_mut(&mut self) -> &mut Blackboard {
        &mut self.bb
    }

    /// Called on every status change (in addition to the `tracing` event).
    pub fn set_observer(&mut self, f: impl FnMut(&Transition<'_>) + 'static) {
        self.observer = Some(Box::new(f));
    }

    /// Ticks of the root so far.
    pub fn tick_count(&self) -> u64 {
        self.ticks
    }

    /// Load warnings (unwritten keys and such).
    pub fn warnings(&self) -> &[Diagnostic] {
        &self.warnings
    }

    /// Registered leaf kinds the tree uses (mocked ones included).
    pub fn leaf_kinds(&self) -> &BTreeSet<String> {
        &self.leaf_kinds
    }

    /// Every node in depth-first order.
    pub fn nodes(&self) -> Vec<NodeInfo> {
        let mut out = Vec::new();
        let mut stack: Vec<(usize, &Node)> = vec![(0, &self.root)];
        while let Some((depth, n)) = stack.pop() {
            out.push(NodeInfo {
                depth,
                path: n.meta.path.clone(),
                kind: n.meta.kind.clone(),
                name: n.meta.name.clone(),
                category: n.meta.category,
                state: n.state(),
                ticks: n.ticks,
                halts: n.halts,
                params: n.meta.params.clone(),
                span: n.meta.span.clone(),
            });
            for c in n.children().iter().rev() {
                stack.push((depth + 1, c));
            }
        }
        out
    }

    /// Number of nodes.
    pub fn node_count(&self) -> usize {
        let mut count = 0;
        let mut stack = vec![&self.root];
        while let Some(n) = stack.pop() {
            count += 1;
            stack.extend(n.children());
        }
        count
    }

    /// Sum of every node's tick count (node-ticks, for benchmarks).
    pub fn node_ticks(&self) -> u64 {
        let mut total = 0;
        let mut stack = vec![&self.root];
        while let Some(n) = stack.pop() {
            total += n.ticks;
            stack.extend(n.children());
        }
        total
    }
}
