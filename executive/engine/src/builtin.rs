//! The table of built-in controls and decorators (each declared in its own file).

use std::sync::{Arc, OnceLock};

use crate::node::{Behavior, Category, Node};
use crate::ports::{PortSpec, PortTable};
use crate::value::Value;

/// What a built-in's constructor gets.
pub(crate) struct BuildInput {
    pub ports: PortTable,
    pub children: Vec<Node>,
    pub path: Arc<str>,
}

impl BuildInput {
    /// The only child of a decorator (the loader guarantees there is one).
    pub fn child(&mut self) -> Result<Node, String> {
        if self.children.len() == 1 {
            self.children
                .pop()
                .ok_or_else(|| "decorator without child".to_string())
        } else {
            Err(format!("expected one child, got {}", self.children.len()))
        }
    }
}

/// Literal port values known at load time, for kind-specific checks.
pub(crate) struct StaticParams<'a> {
    pub values: Vec<(&'a str, Option<&'a Value>)>,
}

impl StaticParams<'_> {
    /// The literal given for a port (not a `{key}` reference), or its literal default.
    pub fn literal(&self, port: &str) -> Option<&Value> {
        self.values
            .iter()
            .find(|(n, _)| *n == port)
            .and_then(|(_, v)| *v)
    }
}

pub(crate) type CheckFn = fn(&StaticParams<'_>, usize) -> Result<(), String>;
pub(crate) type BuildFn = fn(BuildInput) -> Result<Box<dyn Behavior>, String>;

pub(crate) struct BuiltinSpec {
    pub name: &'static str,
    pub category: Category,
    /// One line.
    pub doc: &'static str,
    pub ports: Vec<PortSpec>,
    pub min_children: usize,
    pub max_children: Option<usize>,
    /// Checks that need several ports or the number of children.
    pub check: Option<CheckFn>,
    pub build: BuildFn,
}

impl BuiltinSpec {
    pub fn control(name: &'static str, doc: &'static str, build: BuildFn) -> Self {
        BuiltinSpec {
            name,
            category: Category::Control,
            doc,
            ports: Vec::new(),
            min_children: 1,
            max_children: None,
            check: None,
            build,
        }
    }
    pub fn decorator(name: &'static str, doc: &'static str, build: BuildFn) -> Self {
        BuiltinSpec {
            name,
            category: Category::Decorator,
            doc,
            ports: Vec::new(),
            min_children: 1,
            max_children: Some(1),
            check: None,
            build,
        }
    }
    pub fn port(mut self, p: PortSpec) -> Self {
        self.ports.push(p);
        self
    }
    pub fn children(mut self, min: usize, max: Option<usize>) -> Self {
        self.min_children = min;
        self.max_children = max;
        self
    }
    pub fn check(mut self, f: CheckFn) -> Self {
        self.check = Some(f);
        self
    }
    /// `1`, `2..3`, `1..` for display.
    pub fn arity(&self) -> String {
        match self.max_children {
            Some(m) if m == self.min_children => m.to_string(),
            Some(m) => format!("{}..{m}", self.min_children),
            None => format!("{}..", self.min_children),
        }
    }
}

/// Every built-in, controls first, each group in alphabetical order.
pub(crate) fn builtins() -> &'static [BuiltinSpec] {
    static B: OnceLock<Vec<BuiltinSpec>> = OnceLock::new();
    B.get_or_init(|| {
        let mut v = crate::controls::specs();
        v.sort_by_key(|s| s.name);
        let mut d = crate::decorators::specs();
        d.sort_by_key(|s| s.name);
        v.extend(d);
        v
    })
}

pub(crate) fn find(name: &str) -> Option<&'static BuiltinSpec> {
    builtins().iter().find(|s| s.name == name)
}

/// Resolves an integer count port: negative values count from the number of children
/// (`-1` = all); the result must lie in `1..=n`.
pub(crate) fn resolve_count(v: i64, n: usize, port: &str) -> Result<usize, String> {
    let r = if v < 0 { n as i64 + v + 1 } else { v };
    if r < 1 || r > n as i64 {
        Err(format!(
            "{port} = {v} does not fit {n} children (use 1..={n}, or -1 for all)"
        ))
    } else {
        Ok(r as usize)
    }
}
