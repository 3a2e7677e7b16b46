//! catena's behaviour-tree engine: YAML missions with includes and subtrees, the
//! BehaviorTree.CPP v4 node library with pinned semantics, typed ports checked at load time,
//! plugin leaves, multi-tick halting, failure reasons, an injected clock, scripted mocks and
//! the `*.test.yaml` test runner.
//!
//! The engine has no bus dependency and never reads the wall clock: [`Tree::tick`] takes
//! the engine time. See `README.md` for the mission syntax and how to add a leaf.

mod blackboard;
mod builtin;
mod clock;
mod condition;
mod controls;
mod decorators;
mod diag;
mod leaf;
mod loader;
pub mod mock;
mod node;
mod ports;
mod registry;
pub mod render;
mod status;
pub mod testfile;
mod tree;
mod value;
pub mod yaml;

pub use blackboard::{Blackboard, Slot};
pub use clock::{Clock, ManualClock};
pub use condition::CondExpr;
pub use diag::{
    did_you_mean, edit_distance, read_source, suggest, Diagnostic, LoadError, Severity, Span,
    MAX_SOURCE_BYTES,
};
pub use leaf::{Leaf, LeafCtx, LeafResult};
pub use loader::{load_tree, LoadOptions, Mission};
pub use mock::{MockHandle, MockSpec, Mocks};
pub use node::{Category, NodeMeta, Transition};
pub use ports::{is_key_name, parse_key_ref, PortDir, PortSpec, PortType};
pub use registry::{LeafFactory, LeafInit, LeafKind, LeafRole, Registry, RegistryError};
pub use status::{Failure, Halt, NodeState, Status};
pub use tree::{NodeInfo, TickResult, Tree};
pub use value::{compare, parse_set, CmpOp, FromValue, Value};

/// Engine times closer than this (s) count as equal: a 2 s wait ticked every 0.1 s ends on
/// the 21st tick whatever the rounding of `k * 0.1`. Leaves comparing times should use it.
pub const TIME_EPS_S: f64 = decorators::TIME_EPS_S;

/// Description of a node kind (built-in or registered), for `catena nodes`.
#[derive(Clone, Debug)]
pub struct KindInfo {
    pub name: String,
    /// `control`, `decorator`, `action` or `condition`.
    pub category: Category,
    pub doc: String,
    pub ports: Vec<PortSpec>,
    /// Number of children: `0` for leaves, `1` for decorators, `1..`, `2..3`.
    pub children: String,
}

/// Every node kind: built-in controls and decorators, then the registry's leaves.
pub fn node_kinds(registry: &Registry) -> Vec<KindInfo> {
    let mut v: Vec<KindInfo> = builtin::builtins()
        .iter()
        .map(|b| KindInfo {
            name: b.name.to_string(),
            category: b.category,
            doc: b.doc.to_string(),
            ports: b.ports.clone(),
            children: b.arity(),
        })
        .collect();
    v.extend(registry.leaves().map(|l| KindInfo {
        name: l.name().to_string(),
        category: match l.role() {
            LeafRole::Action => Category::Action,
            LeafRole::Condition => Category::Condition,
        },
        doc: l.doc().to_string(),
        ports: l.ports().to_vec(),
        children: "0".to_string(),
    }));
    v
}
