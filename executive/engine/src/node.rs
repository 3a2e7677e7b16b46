//! The runtime node: status bookkeeping, halting, statistics and transition events around a
//! kind-specific [`Behavior`].

use std::sync::Arc;

use crate::blackboard::Blackboard;
use crate::diag::Span;
use crate::status::{Failure, Halt, NodeState, Status};

/// What a node is, for display and for the test runner.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Category {
    Control,
    Decorator,
    /// A registered leaf that acts.
    Action,
    /// A registered leaf that only checks.
    Condition,
    /// A use of a named subtree.
    SubTree,
    /// A leaf replaced by a scripted mock.
    Mock,
}

impl Category {
    pub fn as_str(self) -> &'static str {
        match self {
            Category::Control => "control",
            Category::Decorator => "decorator",
            Category::Action => "action",
            Category::Condition => "condition",
            Category::SubTree => "subtree",
            Category::Mock => "mock",
        }
    }
}

/// The static description of one node instance.
#[derive(Clone, Debug)]
pub struct NodeMeta {
    /// Node kind (`Sequence`, `Wait`) or subtree name.
    pub kind: Arc<str>,
    /// The `name:` given in the mission.
    pub name: Option<Arc<str>>,
    /// `root/child/...`: each segment is the node's name, or its kind (`Kind#2` for the
    /// second unnamed sibling of the same kind).
    pub path: Arc<str>,
    pub category: Category,
    /// Where the node is written.
    pub span: Span,
    /// Port values as written (for `show`).
    pub params: Vec<(String, String)>,
}

/// A status change, as given to observers and logged as a `tracing` event.
#[derive(Clone, Copy, Debug)]
pub struct Transition<'a> {
    pub path: &'a str,
    pub kind: &'a str,
    pub from: NodeState,
    pub to: NodeState,
    /// Engine time of the tick (s).
    pub now_s: f64,
}

/// Observer of status changes.
pub type Observer = dyn FnMut(&Transition<'_>);

/// What a tick or halt works with.
pub(crate) struct Ctx<'a> {
    /// Engine time (s), from the caller's clock.
    pub now_s: f64,
    pub bb: &'a mut Blackboard,
    /// The reason of the most recent Failure returned by any node in this tick; a node that
    /// returns Failure leaves it holding its reason.
    pub failure: Option<Failure>,
    pub observer: Option<&'a mut Observer>,
}

impl Ctx<'_> {
    pub fn transition(&mut self, meta: &NodeMeta, from: NodeState, to: NodeState) {
        tracing::debug!(
            target: "catena_engine::status",
            node = &*meta.path,
            from = from.as_str(),
            to = to.as_str(),
            t_s = self.now_s,
            "status"
        );
        if let Some(obs) = self.observer.as_mut() {
            obs(&Transition {
                path: &meta.path,
                kind: &meta.kind,
                from,
                to,
                now_s: self.now_s,
            });
        }
    }

    /// Records that the returned Failure has `f` as its reason.
    pub fn fail(&mut self, f: Failure) -> Status {
        self.failure = Some(f);
        Status::Failure
    }
}

/// Kind-specific behaviour. `tick` is called by [`Node::tick`] with the node's status before
/// the tick; `halt` only while the node is running or halting, and again on every later
/// halt request until it returns `Done`.
pub(crate) trait Behavior {
    fn tick(&mut self, ctx: &mut Ctx<'_>, prev: Status) -> Status;
    fn halt(&mut self, ctx: &mut Ctx<'_>) -> Halt;
    fn children(&self) -> &[Node] {
        &[]
    }
}

/// One node of a built tree.
pub(crate) struct Node {
    pub meta: Arc<NodeMeta>,
    pub status: Status,
    /// A halt was requested and has not completed yet.
    pub halting: bool,
    pub ticks: u64,
    pub halts: u64,
    pub body: Box<dyn Behavior>,
}

impl Node {
    pub fn new(meta: Arc<NodeMeta>, body: Box<dyn Behavior>) -> Self {
        Node {
            meta,
            status: Status::Idle,
            halting: false,
            ticks: 0,
            halts: 0,
            body,
        }
    }

    pub fn state(&self) -> NodeState {
        if self.halting {
            NodeState::Halting
        } else {
            self.status.into()
        }
    }

    /// Running, or still halting.
    #[inline]
    pub fn is_active(&self) -> bool {
        self.halting || self.status == Status::Running
    }

    /// Ticks the node. Never returns `Idle`. A node that returns `Skipped` stays `Idle`.
    #[inline]
    pub fn tick(&mut self, ctx: &mut Ctx<'_>) -> Status {
        if self.halting {
            // Parents never tick a halting child; if one does, the halt goes on.
            let _ = self.halt(ctx);
            return Status::Running;
        }
        self.ticks += 1;
        let prev = self.status;
        let mut s = self.body.tick(ctx, prev);
        if s == Status::Idle {
            s = ctx.fail(
                Failure::new("logic_error", "node returned idle from a tick").at(&self.meta.path),
            );
        }
        if s != prev {
            ctx.transition(&self.meta, prev.into(), s.into());
        }
        self.status = if s == Status::Skipped {
            Status::Idle
        } else {
            s
        };
        s
    }

    /// Halts a running node (calling its halt behaviour), goes on halting a halting one, and
    /// resets a finished one to `Idle` without callbacks.
    pub fn halt(&mut self, ctx: &mut Ctx<'_>) -> Halt {
        if self.halting {
            let h = self.body.halt(ctx);
            if h == Halt::Done {
                self.halting = false;
                self.status = Status::Idle;
                ctx.transition(&self.meta, NodeState::Halting, NodeState::Idle);
            }
            return h;
        }
        if self.status == Status::Running {
            self.halts += 1;
            let h = self.body.halt(ctx);
            match h {
                Halt::Done => {
                    self.status = Status::Idle;
                    ctx.transition(&self.meta, NodeState::Running, NodeState::Idle);
                }
                Halt::Halting => {
                    self.halting = true;
                    ctx.transition(&self.meta, NodeState::Running, NodeState::Halting);
                }
            }
            return h;
        }
        self.reset(ctx);
        Halt::Done
    }

    /// Sets a finished node back to `Idle` (no callbacks). Running nodes must be halted instead.
    #[inline]
    pub fn reset(&mut self, ctx: &mut Ctx<'_>) {
        if self.status != Status::Idle && !self.is_active() {
            ctx.transition(&self.meta, self.status.into(), NodeState::Idle);
            self.status = Status::Idle;
        }
    }

    pub fn children(&self) -> &[Node] {
        self.body.children()
    }
}
