//! Builds the runtime tree of a checked mission: blackboard slots, port bindings, subtree
//! scopes, leaf factories and mock substitution.

use std::collections::BTreeMap;
use std::sync::Arc;

use super::ast::{NodeAst, SubtreeAst};
use super::check::{key_of, lookup, KindRef};
use crate::blackboard::{Blackboard, Slot};
use crate::builtin::BuildInput;
use crate::condition::CondExpr;
use crate::decorators::subtree::SubTree;
use crate::diag::Diagnostic;
use crate::leaf::LeafNode;
use crate::mock::{MockLeaf, Mocks};
use crate::node::{Category, Node, NodeMeta};
use crate::ports::{parse_key_ref, Binding, BoundPort, PortSpec, PortTable, PortType};
use crate::registry::{LeafInit, LeafRole, Registry};
use crate::value::Value;
use crate::yaml::YNode;

/// Keys visible inside one subtree instance: its ports. Other keys are global.
#[derive(Default)]
pub(crate) struct Scope {
    ports: BTreeMap<String, Slot>,
}

pub(crate) struct Builder<'a> {
    pub registry: &'a Registry,
    pub subtrees: &'a BTreeMap<String, &'a SubtreeAst>,
    pub mocks: &'a Mocks,
    pub mock_targets: &'a std::collections::BTreeSet<String>,
    pub bb: Blackboard,
    pub errors: Vec<Diagnostic>,
}

/// Segment names of siblings: the node's name, else its kind, with `#k` when several
/// unnamed siblings share a kind.
pub(crate) fn segments(children: &[NodeAst]) -> Vec<String> {
    let mut out = Vec::with_capacity(children.len());
    let mut seen: BTreeMap<&str, usize> = BTreeMap::new();
    for c in children {
        match c.name() {
            Some(n) => out.push(n.to_string()),
            None => {
                let total = children
                    .iter()
                    .filter(|o| o.name().is_none() && o.kind == c.kind)
                    .count();
                let k = seen.entry(c.kind.as_str()).or_default();
                *k += 1;
                if total > 1 {
                    out.push(format!("{}#{}", c.kind, k));
                } else {
                    out.push(c.kind.clone());
                }
            }
        }
    }
    out
}

fn literal(ty: &PortType, v: &YNode) -> Value {
    let v = v.to_value();
    match (ty, v) {
        (PortType::F64, Value::Int(i)) => Value::Float(i as f64),
        (_, v) => v,
    }
}

impl Builder<'_> {
    fn slot_in(&mut self, key: &str, scope: &Scope) -> Slot {
        match scope.ports.get(key) {
            Some(s) => *s,
            None => self.bb.slot(key),
        }
    }

    fn key_binding(&mut self, key: &str, scope: &Scope) -> Binding {
        Binding::Key {
            slot: self.slot_in(key, scope),
            key: Arc::from(key),
        }
    }

    /// Binding for a value written in the mission (or a default) in `scope`.
    fn bind_value(
        &mut self,
        spec: &PortSpec,
        v: &Value,
        y: Option<&YNode>,
        scope: &Scope,
    ) -> Binding {
        if spec.ty == PortType::Condition {
            if let Value::String(text) = v {
                return match CondExpr::parse_syntax(text) {
                    Ok(syn) => {
                        let mut bind_slot = |k: &str| match scope.ports.get(k) {
                            Some(s) => *s,
                            None => self.bb.slot(k),
                        };
                        Binding::Condition(Box::new(CondExpr::bind(text, &syn, &mut bind_slot)))
                    }
                    Err(_) => Binding::Literal(v.clone()),
                };
            }
            return Binding::Literal(v.clone());
        }
        let key = match y {
            Some(y) => key_of(Some(spec), y).ok().flatten(),
            None => v.as_str().and_then(parse_key_ref).map(str::to_string),
        };
        match key {
            Some(k) => self.key_binding(&k, scope),
            None => match y {
                Some(y) => Binding::Literal(literal(&spec.ty, y)),
                None => match (&spec.ty, v) {
                    (PortType::F64, Value::Int(i)) => Binding::Literal(Value::Float(*i as f64)),
                    _ => Binding::Literal(v.clone()),
                },
            },
        }
    }

    fn port_table(&mut self, specs: &[PortSpec], node: &NodeAst, scope: &Scope) -> PortTable {
        let mut ports = Vec::with_capacity(specs.len());
        for s in specs {
            let binding = match node.param(&s.name) {
                Some(p) => {
                    let v = p.value.to_value();
                    self.bind_value(s, &v, Some(&p.value), scope)
                }
                None => match &s.default {
                    Some(d) => self.bind_value(s, d, None, scope),
                    None => Binding::Unset,
                },
            };
            ports.push(BoundPort {
                name: Arc::from(s.name.as_str()),
                dir: s.dir,
                ty: s.ty,
                range: s.range,
                binding,
            });
        }
        PortTable { ports }
    }

    /// Ports of a mocked kind that is not registered: every param, as in/out of any type.
    fn free_port_table(&mut self, node: &NodeAst, scope: &Scope) -> PortTable {
        let mut ports = Vec::new();
        for p in &node.params {
            let spec = PortSpec::inout(&p.name, PortType::Any, "");
            let binding = match key_of(None, &p.value).ok().flatten() {
                Some(k) => self.key_binding(&k, scope),
                None => Binding::Literal(p.value.to_value()),
            };
            ports.push(BoundPort {
                name: Arc::from(spec.name.as_str()),
                dir: spec.dir,
                ty: spec.ty,
                range: None,
                binding,
            });
        }
        PortTable { ports }
    }

    fn meta(&self, node: &NodeAst, path: &Arc<str>, category: Category) -> Arc<NodeMeta> {
        Arc::new(NodeMeta {
            kind: Arc::from(node.kind.as_str()),
            name: node.name().map(Arc::from),
            path: path.clone(),
            category,
            span: node.kind_span.clone(),
            params: node
                .params
                .iter()
                .map(|p| (p.name.clone(), p.value.to_value().to_string()))
                .collect(),
        })
    }

    fn mock_node(&mut self, node: &NodeAst, path: &Arc<str>, ports: PortTable) -> Option<Node> {
        let rule = self.mocks.find(node.name(), &node.kind)?;
        let port_names = ports.ports.iter().map(|p| p.name.to_string()).collect();
        let leaf = MockLeaf::new(rule, path, port_names);
        let meta = self.meta(node, path, Category::Mock);
        Some(Node::new(
            meta,
            Box::new(LeafNode {
                leaf: Box::new(leaf),
                ports,
                path: path.clone(),
                kind: Arc::from(node.kind.as_str()),
            }),
        ))
    }

    /// Builds `node` at `path` in `scope`. `None` after recording an error.
    pub fn build(
        &mut self,
        node: &NodeAst,
        path: Arc<str>,
        scope: &Scope,
        depth: usize,
    ) -> Option<Node> {
        if depth > 512 {
            self.errors
                .push(Diagnostic::error(&node.kind_span, "tree nested too deeply"));
            return None;
        }
        let Some(kref) = lookup(self.registry, self.subtrees, self.mock_targets, node) else {
            self.errors.push(Diagnostic::error(
                &node.kind_span,
                format!("unknown node kind '{}'", node.kind),
            ));
            return None;
        };
        match kref {
            KindRef::Builtin(spec) => {
                let ports = self.port_table(&spec.ports, node, scope);
                let segs = segments(&node.children);
                let mut children = Vec::with_capacity(node.children.len());
                for (c, seg) in node.children.iter().zip(segs) {
                    children.push(self.build(
                        c,
                        Arc::from(format!("{path}/{seg}")),
                        scope,
                        depth + 1,
                    )?);
                }
                let input = BuildInput {
                    ports,
                    children,
                    path: path.clone(),
                };
                match (spec.build)(input) {
                    Ok(body) => Some(Node::new(self.meta(node, &path, spec.category), body)),
                    Err(e) => {
                        self.errors.push(Diagnostic::error(
                            &node.kind_span,
                            format!("{}: {e}", spec.name),
                        ));
                        None
                    }
                }
            }
            KindRef::Leaf(kind) => {
                let ports = self.port_table(&kind.ports, node, scope);
                if self.mocks.find(node.name(), &node.kind).is_some() {
                    return self.mock_node(node, &path, ports);
                }
                let init = LeafInit {
                    kind: &kind.name,
                    name: node.name(),
                    path: &path,
                    ports: &ports,
                };
                match (kind.factory)(&init) {
                    Ok(leaf) => {
                        let cat = match kind.role {
                            LeafRole::Action => Category::Action,
                            LeafRole::Condition => Category::Condition,
                        };
                        let meta = self.meta(node, &path, cat);
                        Some(Node::new(
                            meta,
                            Box::new(LeafNode {
                                leaf,
                                ports,
                                path: path.clone(),
                                kind: Arc::from(kind.name.as_str()),
                            }),
                        ))
                    }
                    Err(e) => {
                        self.errors.push(Diagnostic::error(
                            &node.kind_span,
                            format!("{}: {e}", kind.name),
                        ));
                        None
                    }
                }
            }
            KindRef::Mocked => {
                let ports = self.free_port_table(node, scope);
                self.mock_node(node, &path, ports)
            }
            KindRef::Subtree(st) => {
                let specs: Vec<PortSpec> = st.ports.iter().map(|p| p.spec.clone()).collect();
                if self.mocks.find(node.name(), &node.kind).is_some() {
                    let ports = self.port_table(&specs, node, scope);
                    return self.mock_node(node, &path, ports);
                }
                // The instance's scope: each port is the caller's key (for "{key}") or a
                // private slot holding the literal or default.
                let mut inner = Scope::default();
                for s in &specs {
                    let given = node.param(&s.name);
                    let key = match given {
                        Some(p) => key_of(Some(s), &p.value).ok().flatten(),
                        None => s
                            .default
                            .as_ref()
                            .and_then(|d| d.as_str())
                            .and_then(parse_key_ref)
                            .map(str::to_string),
                    };
                    let slot = match key {
                        Some(k) => match given {
                            Some(_) => self.slot_in(&k, scope),
                            None => self.bb.slot(&k),
                        },
                        None => {
                            let slot = self.bb.slot(&format!("@{path}.{}", s.name));
                            let v = match given {
                                Some(p) => Some(literal(&s.ty, &p.value)),
                                None => s.default.clone(),
                            };
                            if let Some(v) = v {
                                self.bb.set_slot(slot, v);
                            }
                            slot
                        }
                    };
                    inner.ports.insert(s.name.clone(), slot);
                }
                let Some(main) = &st.main else {
                    self.errors.push(Diagnostic::error(
                        &st.span,
                        format!("subtree '{}' has no main", st.name),
                    ));
                    return None;
                };
                let seg = main
                    .name()
                    .map(str::to_string)
                    .unwrap_or_else(|| main.kind.clone());
                let root =
                    self.build(main, Arc::from(format!("{path}/{seg}")), &inner, depth + 1)?;
                Some(Node::new(
                    self.meta(node, &path, Category::SubTree),
                    Box::new(SubTree { root }),
                ))
            }
        }
    }
}

/// The mission's root path segment.
pub(crate) fn root_segment(main: &NodeAst) -> String {
    main.name()
        .map(str::to_string)
        .unwrap_or_else(|| main.kind.clone())
}
