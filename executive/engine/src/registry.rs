//! The plugin registry: leaf kinds with their typed ports and factories.

use std::collections::BTreeMap;
use std::rc::Rc;

use crate::leaf::Leaf;
use crate::ports::{PortSpec, PortTable};
use crate::value::Value;

/// What a factory gets when the tree is built.
pub struct LeafInit<'a> {
    pub kind: &'a str,
    pub name: Option<&'a str>,
    pub path: &'a str,
    pub(crate) ports: &'a PortTable,
}

impl LeafInit<'_> {
    /// The literal a port was given in the mission (or its literal default); `None` for
    /// `"{key}"` references and unset ports.
    pub fn literal(&self, port: &str) -> Option<&Value> {
        match self.ports.find(port).map(|p| &p.binding) {
            Some(crate::ports::Binding::Literal(v)) => Some(v),
            _ => None,
        }
    }

    /// Whether the mission set the port (or it has a default).
    pub fn is_set(&self, port: &str) -> bool {
        !matches!(
            self.ports.find(port).map(|p| &p.binding),
            None | Some(crate::ports::Binding::Unset)
        )
    }
}

/// Builds one leaf instance per node. May capture shared, non-`Send` state
/// (`Rc<RefCell<VehicleLink>>`). An `Err` becomes a located load error.
pub type LeafFactory = Box<FactoryFn>;

/// The factory function type.
pub type FactoryFn = dyn Fn(&LeafInit<'_>) -> Result<Box<dyn Leaf>, String>;

/// Whether a leaf acts or only checks (for display; both behave the same).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum LeafRole {
    Action,
    Condition,
}

/// A leaf kind: name, one-line doc, typed ports and factory.
#[derive(Clone)]
pub struct LeafKind {
    pub(crate) name: String,
    pub(crate) doc: String,
    pub(crate) role: LeafRole,
    pub(crate) ports: Vec<PortSpec>,
    pub(crate) factory: Rc<FactoryFn>,
}

impl LeafKind {
    /// An action leaf.
    pub fn action(
        name: &str,
        doc: &str,
        factory: impl Fn(&LeafInit<'_>) -> Result<Box<dyn Leaf>, String> + 'static,
    ) -> Self {
        LeafKind {
            name: name.to_string(),
            doc: doc.to_string(),
            role: LeafRole::Action,
            ports: Vec::new(),
            factory: Rc::new(factory),
        }
    }

    /// A condition leaf (checks, does not act).
    pub fn condition(
        name: &str,
        doc: &str,
        factory: impl Fn(&LeafInit<'_>) -> Result<Box<dyn Leaf>, String> + 'static,
    ) -> Self {
        LeafKind {
            role: LeafRole::Condition,
            ..LeafKind::action(name, doc, factory)
        }
    }

    /// From an already boxed factory.
    pub fn from_factory(name: &str, doc: &str, role: LeafRole, factory: LeafFactory) -> Self {
        LeafKind {
            name: name.to_string(),
            doc: doc.to_string(),
            role,
            ports: Vec::new(),
            factory: Rc::from(factory),
        }
    }

    /// Declares a port.
    pub fn port(mut self, p: PortSpec) -> Self {
        self.ports.push(p);
        self
    }

    pub fn name(&self) -> &str {
        &self.name
    }
    pub fn doc(&self) -> &str {
        &self.doc
    }
    pub fn role(&self) -> LeafRole {
        self.role
    }
    pub fn ports(&self) -> &[PortSpec] {
        &self.ports
    }
}

#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum RegistryError {
    #[error("leaf kind '{0}' is already registered")]
    Duplicate(String),
    #[error("'{0}' is a built-in control or decorator")]
    Builtin(String),
    #[error("'{0}' is not a valid node kind name (letters, digits, _; starting with a letter)")]
    BadName(String),
    #[error("leaf kind '{kind}': port '{port}': {problem}")]
    BadPort {
        kind: String,
        port: String,
        problem: String,
    },
}

/// The leaf kinds a mission may use (controls and decorators are built in).
#[derive(Clone, Default)]
pub struct Registry {
    leaves: BTreeMap<String, LeafKind>,
}

pub(crate) const RESERVED_PORTS: &[&str] = &["name", "children", "child"];

pub(crate) fn is_kind_name(s: &str) -> bool {
    let mut c = s.chars();
    matches!(c.next(), Some(f) if f.is_ascii_alphabetic())
        && c.all(|ch| ch.is_ascii_alphanumeric() || ch == '_')
}

impl Registry {
    /// An empty registry (the built-in controls and decorators are always available).
    pub fn new() -> Self {
        Self::default()
    }

    /// Adds a leaf kind. Names must be unique and must not shadow a built-in; port names
    /// must be unique, not reserved (`name`, `children`, `child`), and defaults must fit.
    pub fn register(&mut self, kind: LeafKind) -> Result<(), RegistryError> {
        if !is_kind_name(&kind.name) {
            return Err(RegistryError::BadName(kind.name));
        }
        if crate::builtin::find(&kind.name).is_some() {
            return Err(RegistryError::Builtin(kind.name));
        }
        if self.leaves.contains_key(&kind.name) {
            return Err(RegistryError::Duplicate(kind.name));
        }
        for (i, p) in kind.ports.iter().enumerate() {
            let bad = |problem: String| RegistryError::BadPort {
                kind: kind.name.clone(),
                port: p.name.clone(),
                problem,
            };
            if RESERVED_PORTS.contains(&p.name.as_str()) {
                return Err(bad("reserved name".into()));
            }
            if kind.ports[..i].iter().any(|q| q.name == p.name) {
                return Err(bad("declared twice".into()));
            }
            if let Some(d) = &p.default {
                let is_ref = d.as_str().and_then(crate::ports::parse_key_ref).is_some();
                if !is_ref {
                    p.ty.check(d).map_err(|e| bad(format!("default: {e}")))?;
                }
            }
        }
        self.leaves.insert(kind.name.clone(), kind);
        Ok(())
    }

    pub fn get(&self, name: &str) -> Option<&LeafKind> {
        self.leaves.get(name)
    }

    /// Leaf kinds in name order.
    pub fn leaves(&self) -> impl Iterator<Item = &LeafKind> {
        self.leaves.values()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::leaf::{LeafCtx, LeafResult};
    use crate::ports::PortType;
    use crate::status::Status;

    struct Nop;
    impl Leaf for Nop {
        fn start(&mut self, _: &mut LeafCtx<'_>) -> LeafResult {
            Ok(Status::Success)
        }
    }

    fn nop() -> LeafKind {
        LeafKind::action("Nop", "does nothing", |_| Ok(Box::new(Nop)))
    }

    #[test]
    fn registration_rules() {
        let mut r = Registry::new();
        assert_eq!(r.register(nop()), Ok(()));
        assert_eq!(
            r.register(nop()),
            Err(RegistryError::Duplicate("Nop".into()))
        );
        let seq = LeafKind::action("Sequence", "", |_| Ok(Box::new(Nop)));
        assert_eq!(
            r.register(seq),
            Err(RegistryError::Builtin("Sequence".into()))
        );
        let bad = LeafKind::action("9lives", "", |_| Ok(Box::new(Nop)));
        assert!(matches!(r.register(bad), Err(RegistryError::BadName(_))));
        let reserved = LeafKind::action("A", "", |_| Ok(Box::new(Nop))).port(PortSpec::input(
            "name",
            PortType::Str,
            "",
        ));
        assert!(matches!(
            r.register(reserved),
            Err(RegistryError::BadPort { .. })
        ));
        let bad_default = LeafKind::action("B", "", |_| Ok(Box::new(Nop)))
            .port(PortSpec::input("x", PortType::F64, "").with_default("fast"));
        assert!(matches!(
            r.register(bad_default),
            Err(RegistryError::BadPort { .. })
        ));
        let ref_default = LeafKind::action("C", "", |_| Ok(Box::new(Nop)))
            .port(PortSpec::input("x", PortType::F64, "").with_default("{speed}"));
        assert_eq!(r.register(ref_default), Ok(()));
        assert_eq!(
            r.leaves().map(|k| k.name()).collect::<Vec<_>>(),
            ["C", "Nop"]
        );
    }
}
