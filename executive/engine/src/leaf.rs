//! The leaf API for plugins: the [`Leaf`] trait and the [`LeafCtx`] a leaf works with.
//!
//! A leaf is stateful: [`Leaf::start`] on the tick it is entered, [`Leaf::running`] on later
//! ticks while it returns `Running`, [`Leaf::halt`] when its parent stops it (again on later
//! ticks while it answers `Halting`). A leaf never blocks: long work (a bus request, a
//! manoeuvre) is started in `start` and polled in `running`.

use std::sync::Arc;

use crate::blackboard::Blackboard;
use crate::node::{Behavior, Ctx};
use crate::ports::{Binding, PortDir, PortTable, PortType};
use crate::status::{Failure, Halt, Status};
use crate::value::{FromValue, Value};

/// What a leaf returns: a status, or a failure with its reason. `Ok(Status::Failure)` is a
/// failure with the generic reason `failed`.
pub type LeafResult = Result<Status, Failure>;

/// A leaf node kind's behaviour. Not `Send`: leaves may share `Rc<RefCell<..>>` state.
pub trait Leaf {
    /// The node is ticked and was not running (first tick, or after it finished/was halted).
    fn start(&mut self, ctx: &mut LeafCtx<'_>) -> LeafResult;
    /// The node is ticked and returned `Running` last time. Defaults to [`Leaf::start`]
    /// (right for leaves that finish in one tick).
    fn running(&mut self, ctx: &mut LeafCtx<'_>) -> LeafResult {
        self.start(ctx)
    }
    /// The parent stops the leaf while it is running. Return `Halting` while it is not yet
    /// safe to move on; the engine calls `halt` again on each following tick until `Done`.
    fn halt(&mut self, _ctx: &mut LeafCtx<'_>) -> Halt {
        Halt::Done
    }
}

/// What a leaf sees during `start`, `running` and `halt`.
pub struct LeafCtx<'a> {
    now_s: f64,
    bb: &'a mut Blackboard,
    ports: &'a PortTable,
    path: &'a Arc<str>,
    kind: &'a Arc<str>,
}

impl<'a> LeafCtx<'a> {
    /// Engine time (s) of this tick, from the clock the tree is ticked with.
    pub fn now_s(&self) -> f64 {
        self.now_s
    }

    /// The node's path in the tree (`mission/search/Wait`).
    pub fn path(&self) -> &str {
        self.path
    }

    /// The node kind.
    pub fn kind(&self) -> &str {
        self.kind
    }

    fn port(&self, name: &str) -> Result<&crate::ports::BoundPort, Failure> {
        self.ports.find(name).ok_or_else(|| {
            Failure::new(
                "logic_error",
                format!(
                    "{} has no port '{name}' (declare it in its LeafKind)",
                    self.kind
                ),
            )
            .at(self.path)
        })
    }

    /// Reads an input port as `T` (default applied, `"{key}"` resolved). Fails with
    /// `missing_input` if the key holds no value, `bad_input` if it has the wrong type.
    pub fn input<T: FromValue>(&self, name: &str) -> Result<T, Failure> {
        let p = self.port(name)?;
        p.binding
            .get_within(self.bb, name, p.range)
            .map_err(|f| f.at(self.path))
    }

    /// Reads an optional input: `None` if it is not set or its key holds no value.
    pub fn opt_input<T: FromValue>(&self, name: &str) -> Result<Option<T>, Failure> {
        let p = self.port(name)?;
        match p.binding.value(self.bb) {
            None => Ok(None),
            Some(_) => p
                .binding
                .get_within(self.bb, name, p.range)
                .map(Some)
                .map_err(|f| f.at(self.path)),
        }
    }

    /// The raw value of an input port.
    pub fn input_value(&self, name: &str) -> Result<&Value, Failure> {
        let p = self.port(name)?;
        p.binding
            .value(self.bb)
            .ok_or_else(|| p.binding.missing(name).at(self.path))
    }

    /// Evaluates a `condition` port.
    pub fn condition(&self, name: &str) -> Result<bool, Failure> {
        let p = self.port(name)?;
        p.binding
            .condition(self.bb, name)
            .map_err(|f| f.at(self.path))
    }

    /// The blackboard key a port is bound to, if any (for messages).
    pub fn input_key(&self, name: &str) -> Option<&str> {
        self.ports.find(name).and_then(|p| p.binding.key())
    }

    /// Writes an output port (no-op if the mission left it unbound). The value must fit the
    /// port's type; integers written to an `f64` port are stored as floats.
    pub fn output(&mut self, name: &str, v: impl Into<Value>) -> Result<(), Failure> {
        let mut v = v.into();
        let p = self.port(name)?;
        if !p.dir.writes() {
            return Err(Failure::new(
                "logic_error",
                format!("port '{name}' of {} is an input", self.kind),
            )
            .at(self.path));
        }
        if let Err(e) = p.ty.check(&v) {
            return Err(Failure::new("bad_output", format!("port '{name}': {e}")).at(self.path));
        }
        if p.ty == PortType::F64 {
            if let Value::Int(i) = v {
                v = Value::Float(i as f64);
            }
        }
        if let Binding::Key { slot, .. } = &p.binding {
            let slot = *slot;
            self.bb.set_slot(slot, v);
        }
        Ok(())
    }

    pub fn blackboard(&self) -> &Blackboard {
        self.bb
    }

    /// Direct access by key name (prefer ports: they are checked at load time).
    pub fn blackboard_mut(&mut self) -> &mut Blackboard {
        self.bb
    }

    /// A failure attributed to this node.
    pub fn failure(
        &self,
        code: impl Into<std::borrow::Cow<'static, str>>,
        message: impl Into<std::borrow::Cow<'static, str>>,
    ) -> Failure {
        Failure::new(code, message).at(self.path)
    }

    /// Each bound port with its current value (used by mocks to record inputs).
    pub fn ports(&self) -> impl Iterator<Item = (&str, PortDir, Option<&Value>)> {
        self.ports
            .iter()
            .map(|p| (&*p.name, p.dir, p.binding.value(self.bb)))
    }

    /// Writes a port by name if it is bound to a key, else the blackboard key of that name.
    pub(crate) fn write_port_or_key(&mut self, name: &str, v: Value) {
        match self.ports.find(name).map(|p| &p.binding) {
            Some(Binding::Key { slot, .. }) => {
                let slot = *slot;
                self.bb.set_slot(slot, v)
            }
            _ => self.bb.set(name, v),
        }
    }
}

/// The node behaviour around a plugin leaf.
pub(crate) struct LeafNode {
    pub leaf: Box<dyn Leaf>,
    pub ports: PortTable,
    pub path: Arc<str>,
    pub kind: Arc<str>,
}

static GENERIC_FAILURE: &str = "the leaf returned failure";

impl Behavior for LeafNode {
    #[inline]
    fn tick(&mut self, ctx: &mut Ctx<'_>, prev: Status) -> Status {
        let mut lctx = LeafCtx {
            now_s: ctx.now_s,
            bb: ctx.bb,
            ports: &self.ports,
            path: &self.path,
            kind: &self.kind,
        };
        let r = if prev == Status::Running {
            self.leaf.running(&mut lctx)
        } else {
            self.leaf.start(&mut lctx)
        };
        match r {
            Ok(Status::Failure) => ctx.fail(Failure::new("failed", GENERIC_FAILURE).at(&self.path)),
            Ok(Status::Idle) => {
                ctx.fail(Failure::new("logic_error", "leaf returned idle").at(&self.path))
            }
            Ok(s) => s,
            Err(f) => ctx.fail(f.at(&self.path)),
        }
    }

    fn halt(&mut self, ctx: &mut Ctx<'_>) -> Halt {
        let mut lctx = LeafCtx {
            now_s: ctx.now_s,
            bb: ctx.bb,
            ports: &self.ports,
            path: &self.path,
            kind: &self.kind,
        };
        self.leaf.halt(&mut lctx)
    }
}
