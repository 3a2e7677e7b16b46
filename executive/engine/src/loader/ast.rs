//! Mission documents parsed from spanned YAML: nodes, subtrees, includes, initial values.

use std::path::PathBuf;
use std::sync::Arc;

use crate::diag::{did_you_mean, Diagnostic, Span};
use crate::ports::{is_key_name, parse_key_ref, PortDir, PortSpec, PortType};
use crate::registry::{is_kind_name, RESERVED_PORTS};
use crate::value::Value;
use crate::yaml::{YNode, YValue};

/// How a node wrote its children.
#[derive(Clone, Debug, PartialEq)]
pub(crate) enum ChildForm {
    None,
    /// `children: [...]`
    Children(Span),
    /// `child: ...`
    Child(Span),
    /// `Kind: [a, b]`
    Shorthand(Span),
}

#[derive(Clone, Debug)]
pub(crate) struct ParamAst {
    pub name: String,
    pub span: Span,
    pub value: YNode,
}

#[derive(Clone, Debug)]
pub(crate) struct NodeAst {
    pub kind: String,
    pub kind_span: Span,
    pub name: Option<(String, Span)>,
    pub params: Vec<ParamAst>,
    pub children: Vec<NodeAst>,
    pub form: ChildForm,
    /// Some child had an error already reported (do not count children).
    pub broken: bool,
    /// The params had an error already reported (do not report missing ports).
    pub bad_params: bool,
}

impl NodeAst {
    pub fn param(&self, name: &str) -> Option<&ParamAst> {
        self.params.iter().find(|p| p.name == name)
    }
    pub fn name(&self) -> Option<&str> {
        self.name.as_ref().map(|(n, _)| n.as_str())
    }
}

#[derive(Clone, Debug)]
pub(crate) struct SubPortAst {
    pub spec: PortSpec,
}

#[derive(Clone, Debug)]
pub(crate) struct SubtreeAst {
    pub name: String,
    pub span: Span,
    pub description: Option<String>,
    pub ports: Vec<SubPortAst>,
    pub main: Option<NodeAst>,
}

impl SubtreeAst {
    pub fn port(&self, name: &str) -> Option<&SubPortAst> {
        self.ports.iter().find(|p| p.spec.name == name)
    }
}

#[derive(Clone, Debug)]
pub(crate) struct MissionDoc {
    pub file: Arc<str>,
    pub path: PathBuf,
    pub mission: Option<String>,
    pub description: Option<String>,
    pub blackboard: Vec<(String, Span, Value)>,
    pub main: Option<NodeAst>,
    pub subtrees: Vec<SubtreeAst>,
    pub includes: Vec<(String, Span)>,
}

/// Top-level keys of a mission file.
pub(crate) const MISSION_KEYS: &[&str] = &[
    "mission",
    "description",
    "blackboard",
    "main",
    "subtrees",
    "include",
];

fn err(d: &mut Vec<Diagnostic>, span: &Span, msg: impl Into<String>) {
    d.push(Diagnostic::error(span, msg));
}

fn string_of(n: &YNode, what: &str, d: &mut Vec<Diagnostic>) -> Option<String> {
    match &n.value {
        YValue::Str(s, _) => Some(s.clone()),
        YValue::Null => Some(String::new()),
        YValue::Int(_) | YValue::Float(_) | YValue::Bool(_) => Some(n.to_value().to_string()),
        _ => {
            err(
                d,
                &n.span,
                format!("{what} must be text, got {}", n.describe()),
            );
            None
        }
    }
}

/// Parses a node: `Kind`, `Kind: null`, `Kind: [children]`, `Kind: { params, children|child }`.
pub(crate) fn parse_node(y: &YNode, d: &mut Vec<Diagnostic>) -> Option<NodeAst> {
    let (kind, kind_span, body) = match &y.value {
        YValue::Str(s, _) => (s.clone(), y.span.clone(), None),
        YValue::Map(m) if m.len() == 1 => (m[0].0.name.clone(), m[0].0.span.clone(), Some(&m[0].1)),
        YValue::Map(m) if m.is_empty() => {
            err(d, &y.span, "empty node: expected `Kind: params`");
            return None;
        }
        YValue::Map(m) => {
            let keys: Vec<&str> = m.iter().map(|(k, _)| k.name.as_str()).collect();
            let hint = if keys
                .iter()
                .any(|k| RESERVED_PORTS.contains(k) || k.starts_with(char::is_lowercase))
            {
                " (are the params indented under the kind?)"
            } else {
                ""
            };
            err(
                d,
                &m[1].0.span,
                format!(
                    "a node is a one-key map `Kind: params`, found {} keys: {}{hint}",
                    keys.len(),
                    keys.join(", ")
                ),
            );
            return None;
        }
        _ => {
            err(
                d,
                &y.span,
                format!(
                    "expected a node (`Kind: params` or `- Kind`), got {}",
                    y.describe()
                ),
            );
            return None;
        }
    };
    if !is_kind_name(&kind) {
        err(
            d,
            &kind_span,
            format!("'{kind}' is not a node kind name (letters, digits, _)"),
        );
        return None;
    }
    let mut node = NodeAst {
        kind,
        kind_span,
        name: None,
        params: Vec::new(),
        children: Vec::new(),
        form: ChildForm::None,
        broken: false,
        bad_params: false,
    };
    let Some(body) = body else {
        return Some(node);
    };
    match &body.value {
        YValue::Null => {}
        YValue::Seq(items) => {
            node.form = ChildForm::Shorthand(body.span.clone());
            node.children = items.iter().filter_map(|c| parse_node(c, d)).collect();
            node.broken = node.children.len() != items.len();
        }
        YValue::Map(entries) => {
            for (k, v) in entries {
                match k.name.as_str() {
                    "name" => match &v.value {
                        YValue::Str(s, _) if !s.trim().is_empty() && !s.contains('/') => {
                            node.name = Some((s.clone(), v.span.clone()))
                        }
                        _ => err(
                            d,
                            &v.span,
                            format!(
                                "name must be non-empty text without '/', got {}",
                                v.describe()
                            ),
                        ),
                    },
                    "children" => {
                        node.form = ChildForm::Children(k.span.clone());
                        match &v.value {
                            YValue::Seq(items) => {
                                node.children =
                                    items.iter().filter_map(|c| parse_node(c, d)).collect();
                                node.broken = node.children.len() != items.len();
                            }
                            YValue::Null => {}
                            _ => err(
                                d,
                                &v.span,
                                format!("children must be a list of nodes, got {}", v.describe()),
                            ),
                        }
                    }
                    "child" => {
                        node.form = ChildForm::Child(k.span.clone());
                        if let YValue::Seq(_) = &v.value {
                            err(
                                d,
                                &v.span,
                                "child takes one node, not a list (use children:)",
                            );
                        } else if let Some(c) = parse_node(v, d) {
                            node.children.push(c);
                        } else {
                            node.broken = true;
                        }
                    }
                    _ => node.params.push(ParamAst {
                        name: k.name.clone(),
                        span: k.span.clone(),
                        value: v.clone(),
                    }),
                }
            }
        }
        _ => {
            node.bad_params = true;
            err(
                d,
                &body.span,
                format!(
                    "the params of {} must be a map like `{}: {{ port: value }}`, got {}",
                    node.kind,
                    node.kind,
                    body.describe()
                ),
            )
        }
    }
    Some(node)
}

fn parse_port_decl(
    k: &crate::yaml::YKey,
    v: &YNode,
    d: &mut Vec<Diagnostic>,
) -> Option<SubPortAst> {
    if !is_key_name(&k.name) || k.name.starts_with('@') {
        err(d, &k.span, format!("'{}' is not a valid port name", k.name));
        return None;
    }
    if RESERVED_PORTS.contains(&k.name.as_str()) {
        err(
            d,
            &k.span,
            format!("'{}' is reserved and cannot be a port name", k.name),
        );
        return None;
    }
    let parse_ty = |n: &YNode, d: &mut Vec<Diagnostic>| -> Option<PortType> {
        let s = n.as_str().unwrap_or_default();
        let t = PortType::parse(s).filter(|t| *t != PortType::Condition);
        if s == "condition" {
            err(
                d,
                &n.span,
                "a subtree port cannot be a condition; pass a bool key instead (flag: \"{key}\")",
            );
            return None;
        }
        if t.is_none() {
            err(
                d,
                &n.span,
                format!(
                    "unknown port type {}{}; types: {}",
                    n.describe(),
                    did_you_mean(s, PortType::SPELLINGS.iter().copied()),
                    PortType::NAMES.join(", ")
                ),
            );
        }
        t
    };
    let mut spec = PortSpec::input(&k.name, PortType::Any, "");
    match &v.value {
        YValue::Str(..) => spec.ty = parse_ty(v, d)?,
        YValue::Null => {}
        YValue::Map(m) => {
            let mut default = None;
            let mut ok = true;
            for (pk, pv) in m {
                match pk.name.as_str() {
                    "type" => match parse_ty(pv, d) {
                        Some(t) => spec.ty = t,
                        None => ok = false,
                    },
                    "default" => default = Some(pv),
                    "doc" | "description" => spec.doc = string_of(pv, "doc", d).unwrap_or_default(),
                    "direction" | "dir" => match pv.as_str().and_then(PortDir::parse) {
                        Some(dir) => spec.dir = dir,
                        None => {
                            ok = false;
                            err(
                                d,
                                &pv.span,
                                format!(
                                    "direction must be in, out or inout, got {}",
                                    pv.describe()
                                ),
                            );
                        }
                    },
                    "required" => match pv.value {
                        YValue::Bool(b) => spec.required = b,
                        _ => err(d, &pv.span, "required must be true or false"),
                    },
                    other => err(
                        d,
                        &pk.span,
                        format!(
                            "unknown port field '{other}'{}; fields: type, default, direction, doc",
                            did_you_mean(other, ["type", "default", "direction", "doc"])
                        ),
                    ),
                }
            }
            if let Some(dv) = default {
                let val = dv.to_value();
                let is_ref = val.as_str().and_then(parse_key_ref).is_some();
                if !is_ref {
                    if spec.dir.writes() {
                        err(
                            d,
                            &dv.span,
                            "the default of an output port must be a \"{key}\"",
                        );
                        ok = false;
                    } else if let Err(e) = spec.ty.check(&val) {
                        err(d, &dv.span, format!("default of port '{}': {e}", k.name));
                        ok = false;
                    }
                }
                spec.default = Some(val);
                spec.required = false;
            } else if spec.dir == PortDir::Out {
                spec.required = false;
            }
            if !ok {
                return None;
            }
        }
        _ => {
            err(
                d,
                &v.span,
                format!(
                    "port '{}': expected a type name or a map with type/default, got {}",
                    k.name,
                    v.describe()
                ),
            );
            return None;
        }
    }
    Some(SubPortAst { spec })
}

fn parse_subtree(k: &crate::yaml::YKey, v: &YNode, d: &mut Vec<Diagnostic>) -> Option<SubtreeAst> {
    if !is_kind_name(&k.name) {
        err(
            d,
            &k.span,
            format!(
                "'{}' is not a valid subtree name (letters, digits, _)",
                k.name
            ),
        );
        return None;
    }
    let mut st = SubtreeAst {
        name: k.name.clone(),
        span: k.span.clone(),
        description: None,
        ports: Vec::new(),
        main: None,
    };
    let full = v.as_map().is_some_and(|m| {
        m.iter()
            .any(|(k, _)| matches!(k.name.as_str(), "main" | "ports" | "description"))
    });
    if !full {
        // Shorthand: the subtree is its root node.
        st.main = parse_node(v, d);
        return Some(st);
    }
    for (sk, sv) in v.as_map().unwrap_or_default() {
        match sk.name.as_str() {
            "main" => st.main = parse_node(sv, d),
            "description" => st.description = string_of(sv, "description", d),
            "ports" => match &sv.value {
                YValue::Map(ports) => {
                    st.ports = ports
                        .iter()
                        .filter_map(|(pk, pv)| parse_port_decl(pk, pv, d))
                        .collect()
                }
                YValue::Null => {}
                _ => err(
                    d,
                    &sv.span,
                    format!(
                        "ports must be a map of port declarations, got {}",
                        sv.describe()
                    ),
                ),
            },
            other => err(
                d,
                &sk.span,
                format!(
                    "unknown subtree key '{other}'{}; keys: ports, main, description",
                    did_you_mean(other, ["ports", "main", "description"])
                ),
            ),
        }
    }
    if st.main.is_none() && v.get("main").is_none() {
        err(d, &k.span, format!("subtree '{}' has no main:", k.name));
    }
    Some(st)
}

/// Parses a mission document. `extra_keys` are other top-level keys accepted silently
/// (test files share the syntax).
pub(crate) fn parse_mission(
    root: Option<&YNode>,
    file: &Arc<str>,
    path: PathBuf,
    extra_keys: &[&str],
    d: &mut Vec<Diagnostic>,
) -> MissionDoc {
    let mut doc = MissionDoc {
        file: file.clone(),
        path,
        mission: None,
        description: None,
        blackboard: Vec::new(),
        main: None,
        subtrees: Vec::new(),
        includes: Vec::new(),
    };
    let Some(root) = root else {
        err(
            d,
            &Span::file_start(file),
            "empty file: expected a mission (main:, subtrees:, ...)",
        );
        return doc;
    };
    let Some(entries) = root.as_map() else {
        err(
            d,
            &root.span,
            format!(
                "a mission file is a map (mission:, main:, ...), got {}",
                root.describe()
            ),
        );
        return doc;
    };
    for (k, v) in entries {
        match k.name.as_str() {
            "mission" => doc.mission = string_of(v, "mission", d),
            "description" => doc.description = string_of(v, "description", d),
            "blackboard" => match &v.value {
                YValue::Map(m) => {
                    for (bk, bv) in m {
                        if is_key_name(&bk.name) && !bk.name.starts_with('@') {
                            doc.blackboard
                                .push((bk.name.clone(), bk.span.clone(), bv.to_value()));
                        } else {
                            err(d, &bk.span, format!("'{}' is not a valid blackboard key (letters, digits, _ . / : -)", bk.name));
                        }
                    }
                }
                YValue::Null => {}
                _ => err(
                    d,
                    &v.span,
                    format!(
                        "blackboard must be a map of initial values, got {}",
                        v.describe()
                    ),
                ),
            },
            "main" => doc.main = parse_node(v, d),
            "subtrees" => match &v.value {
                YValue::Map(m) => {
                    doc.subtrees = m
                        .iter()
                        .filter_map(|(sk, sv)| parse_subtree(sk, sv, d))
                        .collect()
                }
                YValue::Null => {}
                _ => err(
                    d,
                    &v.span,
                    format!(
                        "subtrees must be a map of named subtrees, got {}",
                        v.describe()
                    ),
                ),
            },
            "include" => {
                let items: Vec<&YNode> = match &v.value {
                    YValue::Seq(s) => s.iter().collect(),
                    YValue::Null => Vec::new(),
                    _ => vec![v],
                };
                for it in items {
                    match it.as_str() {
                        Some(s) if !s.trim().is_empty() => {
                            doc.includes.push((s.to_string(), it.span.clone()))
                        }
                        _ => err(
                            d,
                            &it.span,
                            format!(
                                "include entries are relative file paths, got {}",
                                it.describe()
                            ),
                        ),
                    }
                }
            }
            other if extra_keys.contains(&other) => {}
            other => {
                let all = MISSION_KEYS.iter().chain(extra_keys.iter()).copied();
                err(
                    d,
                    &k.span,
                    format!(
                        "unknown top-level key '{other}'{}; keys: {}",
                        did_you_mean(other, all),
                        MISSION_KEYS.join(", ")
                    ),
                )
            }
        }
    }
    doc
}
