//! Scripted mocks: replace any leaf (or subtree use) by kind or by node name, and record
//! every tick, halt and input it saw.
//!
//! A mock's status script is one script over the whole run: each tick of the mocked node
//! takes the next status (the last one repeats), also across restarts and halts. Outputs are
//! written when the mock returns Success: to the node's output port of that name if it is
//! bound, else to the blackboard key of that name. A failure carries the mock's reason
//! (default code `mock_failure`).

use std::cell::RefCell;
use std::collections::BTreeMap;
use std::rc::Rc;
use std::sync::Arc;

use crate::leaf::{Leaf, LeafCtx, LeafResult};
use crate::ports::PortDir;
use crate::status::{Failure, Halt, Status};
use crate::value::Value;

/// What a mock does.
#[derive(Clone, Debug, PartialEq)]
pub struct MockSpec {
    /// One status per tick of the node; the last repeats. Empty means always Success.
    pub statuses: Vec<Status>,
    /// Written on Success (port name or blackboard key -> value).
    pub outputs: Vec<(String, Value)>,
    /// Failure reason code and message.
    pub reason_code: String,
    pub reason_message: String,
    /// Halt requests answered `Halting` before `Done` (0: halts at once).
    pub halt_ticks: u32,
}

impl MockSpec {
    pub fn new(statuses: impl IntoIterator<Item = Status>) -> Self {
        MockSpec {
            statuses: statuses.into_iter().collect(),
            outputs: Vec::new(),
            reason_code: "mock_failure".into(),
            reason_message: "mocked failure".into(),
            halt_ticks: 0,
        }
    }
    pub fn output(mut self, key: &str, v: impl Into<Value>) -> Self {
        self.outputs.push((key.to_string(), v.into()));
        self
    }
    pub fn reason(mut self, code: &str, message: &str) -> Self {
        self.reason_code = code.to_string();
        self.reason_message = message.to_string();
        self
    }
    pub fn halt_ticks(mut self, n: u32) -> Self {
        self.halt_ticks = n;
        self
    }
}

/// One tick of a mocked node.
#[derive(Clone, Debug, PartialEq)]
pub struct MockTick {
    /// Engine time of the tick (s).
    pub now_s: f64,
    /// `start` (true) or `running` (false).
    pub started: bool,
    pub status: Status,
    /// Input ports and their values at this tick (unset ones left out).
    pub inputs: BTreeMap<String, Value>,
}

/// What one mocked node instance saw.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct MockRecord {
    pub path: String,
    /// The ports of the replaced node (its kind's or subtree's declared ports; the given
    /// parameters of a kind that is not registered): where `outputs` can go.
    pub ports: Vec<String>,
    pub ticks: Vec<MockTick>,
    /// Halt requests while running.
    pub halts: u32,
    /// Calls of halt, including the repeated ones while halting.
    pub halt_calls: u32,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum By {
    Kind,
    Name,
    NameOrKind,
}

type Records = Rc<RefCell<Vec<Rc<RefCell<MockRecord>>>>>;

#[derive(Clone)]
pub(crate) struct MockRule {
    target: String,
    by: By,
    spec: MockSpec,
    records: Records,
}

/// The recordings of every node a mock rule replaced.
#[derive(Clone)]
pub struct MockHandle {
    records: Records,
}

impl MockHandle {
    /// One record per replaced node, in build order.
    pub fn instances(&self) -> Vec<MockRecord> {
        self.records
            .borrow()
            .iter()
            .map(|r| r.borrow().clone())
            .collect()
    }
    /// How many nodes the rule replaced.
    pub fn matched(&self) -> usize {
        self.records.borrow().len()
    }
    /// Ticks over all replaced nodes.
    pub fn ticks(&self) -> usize {
        self.records
            .borrow()
            .iter()
            .map(|r| r.borrow().ticks.len())
            .sum()
    }
    /// Halt requests over all replaced nodes.
    pub fn halts(&self) -> u32 {
        self.records.borrow().iter().map(|r| r.borrow().halts).sum()
    }
}

/// Substitution rules. Name rules win over kind rules; the first matching rule is used.
#[derive(Clone, Default)]
pub struct Mocks {
    rules: Vec<MockRule>,
}

impl Mocks {
    pub fn new() -> Self {
        Self::default()
    }

    fn add(&mut self, target: &str, by: By, spec: MockSpec) -> MockHandle {
        let records: Records = Rc::new(RefCell::new(Vec::new()));
        self.rules.push(MockRule {
            target: target.to_string(),
            by,
            spec,
            records: records.clone(),
        });
        MockHandle { records }
    }

    /// Replaces every leaf (or subtree use) of this kind.
    pub fn by_kind(&mut self, kind: &str, spec: MockSpec) -> MockHandle {
        self.add(kind, By::Kind, spec)
    }
    /// Replaces the node(s) with this `name:`.
    pub fn by_name(&mut self, name: &str, spec: MockSpec) -> MockHandle {
        self.add(name, By::Name, spec)
    }
    /// Replaces nodes with this name, or else of this kind (test-file mocks).
    pub fn by_name_or_kind(&mut self, target: &str, spec: MockSpec) -> MockHandle {
        self.add(target, By::NameOrKind, spec)
    }

    pub fn is_empty(&self) -> bool {
        self.rules.is_empty()
    }

    /// Every name or kind a rule targets.
    pub fn targets(&self) -> impl Iterator<Item = &str> {
        self.rules.iter().map(|r| r.target.as_str())
    }

    /// Keys mock outputs may write (so they do not count as "never written").
    pub fn output_keys(&self) -> impl Iterator<Item = &str> {
        self.rules
            .iter()
            .flat_map(|r| r.spec.outputs.iter().map(|(k, _)| k.as_str()))
    }

    pub(crate) fn find(&self, name: Option<&str>, kind: &str) -> Option<&MockRule> {
        if let Some(n) = name {
            if let Some(r) = self
                .rules
                .iter()
                .find(|r| r.by != By::Kind && r.target == n)
            {
                return Some(r);
            }
        }
        self.rules
            .iter()
            .find(|r| r.by != By::Name && r.target == kind)
    }
}

/// The leaf standing in for a mocked node.
pub(crate) struct MockLeaf {
    spec: MockSpec,
    next: usize,
    halting: u32,
    in_halt: bool,
    rec: Rc<RefCell<MockRecord>>,
}

impl MockLeaf {
    pub(crate) fn new(rule: &MockRule, path: &Arc<str>, ports: Vec<String>) -> Self {
        let rec = Rc::new(RefCell::new(MockRecord {
            path: path.to_string(),
            ports,
            ..MockRecord::default()
        }));
        rule.records.borrow_mut().push(rec.clone());
        MockLeaf {
            spec: rule.spec.clone(),
            next: 0,
            halting: 0,
            in_halt: false,
            rec,
        }
    }

    fn step(&mut self, ctx: &mut LeafCtx<'_>, started: bool) -> LeafResult {
        let status = match self.spec.statuses.len() {
            0 => Status::Success,
            n => self.spec.statuses[self.next.min(n - 1)],
        };
        self.next = self.next.saturating_add(1);
        let inputs = ctx
            .ports()
            .filter(|(_, dir, _)| *dir != PortDir::Out)
            .filter_map(|(n, _, v)| v.map(|v| (n.to_string(), v.clone())))
            .collect();
        self.rec.borrow_mut().ticks.push(MockTick {
            now_s: ctx.now_s(),
            started,
            status,
            inputs,
        });
        match status {
            Status::Success => {
                for (k, v) in &self.spec.outputs {
                    ctx.write_port_or_key(k, v.clone());
                }
                Ok(Status::Success)
            }
            Status::Failure => Err(Failure::new(
                self.spec.reason_code.clone(),
                self.spec.reason_message.clone(),
            )),
            s => Ok(s),
        }
    }
}

impl Leaf for MockLeaf {
    fn start(&mut self, ctx: &mut LeafCtx<'_>) -> LeafResult {
        self.step(ctx, true)
    }
    fn running(&mut self, ctx: &mut LeafCtx<'_>) -> LeafResult {
        self.step(ctx, false)
    }
    fn halt(&mut self, _ctx: &mut LeafCtx<'_>) -> Halt {
        let mut rec = self.rec.borrow_mut();
        rec.halt_calls += 1;
        if !self.in_halt {
            rec.halts += 1;
            self.in_halt = true;
            self.halting = self.spec.halt_ticks;
        }
        if self.halting == 0 {
            self.in_halt = false;
            Halt::Done
        } else {
            self.halting -= 1;
            Halt::Halting
        }
    }
}
