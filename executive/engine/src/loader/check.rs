//! Load-time checks of every tree in a mission (main and every subtree, used or not):
//! kinds, names, ports, literal types, children, subtree recursion, size, and the
//! blackboard keys read without a writer or an initial value (warnings).

use std::collections::{BTreeMap, BTreeSet};

use super::ast::{ChildForm, NodeAst, ParamAst, SubtreeAst};
use crate::builtin::{self, BuiltinSpec, StaticParams};
use crate::condition::CondExpr;
use crate::diag::{did_you_mean, Diagnostic, Span};
use crate::node::Category;
use crate::ports::{is_key_name, parse_key_ref, PortSpec, PortType};
use crate::registry::{LeafKind, Registry};
use crate::value::Value;
use crate::yaml::{YNode, YValue};

/// Most nodes a built tree may have (subtrees expanded).
pub const MAX_TREE_NODES: u64 = 200_000;

pub(crate) enum KindRef<'a> {
    Builtin(&'static BuiltinSpec),
    Leaf(&'a LeafKind),
    Subtree(&'a SubtreeAst),
    /// Not a known kind, but mocked by kind or by this node's name.
    Mocked,
}

pub(crate) fn lookup<'a>(
    registry: &'a Registry,
    subtrees: &BTreeMap<String, &'a SubtreeAst>,
    mock_targets: &BTreeSet<String>,
    node: &NodeAst,
) -> Option<KindRef<'a>> {
    if let Some(b) = builtin::find(&node.kind) {
        return Some(KindRef::Builtin(b));
    }
    if let Some(l) = registry.get(&node.kind) {
        return Some(KindRef::Leaf(l));
    }
    if let Some(s) = subtrees.get(&node.kind) {
        return Some(KindRef::Subtree(s));
    }
    if mock_targets.contains(&node.kind) || node.name().is_some_and(|n| mock_targets.contains(n)) {
        return Some(KindRef::Mocked);
    }
    None
}

/// The key a port value names, if it is a reference: `"{key}"`, or a bare key for ports
/// that take one. `Err` for a malformed reference.
pub(crate) fn key_of(spec: Option<&PortSpec>, v: &YNode) -> Result<Option<String>, String> {
    let Some(s) = v.as_str() else { return Ok(None) };
    if let Some(k) = parse_key_ref(s) {
        return Ok(Some(k.to_string()));
    }
    if s.starts_with('{') && s.ends_with('}') {
        return Err(format!(
            "{s:?} is not a valid blackboard reference (key: letters, digits, _ . / : -)"
        ));
    }
    if spec.is_some_and(PortSpec::takes_bare_key) {
        if is_key_name(s) && !s.starts_with('@') {
            return Ok(Some(s.to_string()));
        }
        return Err(format!(
            "expected a blackboard key (\"{{key}}\" or key), got {s:?}"
        ));
    }
    Ok(None)
}

pub(crate) struct Checker<'a> {
    pub registry: &'a Registry,
    pub subtrees: &'a BTreeMap<String, &'a SubtreeAst>,
    pub mock_targets: &'a BTreeSet<String>,
    pub initial: &'a BTreeMap<String, Value>,
    pub diags: Vec<Diagnostic>,
    /// Global keys read (with where).
    pub reads: Vec<(String, Span)>,
    /// Global keys written.
    pub writes: BTreeSet<String>,
    /// Subtrees used by each tree (None = main), with where.
    pub uses: BTreeMap<Option<String>, Vec<(String, Span)>>,
    /// Registered leaf kinds used by each tree.
    pub leaf_kinds: BTreeMap<Option<String>, BTreeSet<String>>,
    /// Node count of each tree, subtree uses counted as 1 (expanded later).
    pub own_nodes: BTreeMap<Option<String>, u64>,
    /// Where main's root is written.
    pub main_span: Option<Span>,
    /// The range each subtree port must keep, from the ports inside that read it (see
    /// [`Checker::infer_subtree_ranges`]), by (subtree, port).
    pub subtree_ranges: BTreeMap<(String, String), (f64, f64)>,
}

struct TreeCtx<'s> {
    label: Option<String>,
    scope: Option<&'s SubtreeAst>,
    names: BTreeMap<String, Span>,
}

impl<'a> Checker<'a> {
    fn err(&mut self, span: &Span, msg: impl Into<String>) {
        self.diags.push(Diagnostic::error(span, msg));
    }

    fn all_kind_names(&self) -> Vec<String> {
        let mut v: Vec<String> = builtin::builtins()
            .iter()
            .map(|b| b.name.to_string())
            .collect();
        v.extend(self.registry.leaves().map(|l| l.name().to_string()));
        v.extend(self.subtrees.keys().cloned());
        v.extend(self.mock_targets.iter().cloned());
        v
    }

    /// Bounds subtree ports by the ranges of the ports that read them inside (`speed_m_s:
    /// "{speed_m_s}"` of a leaf bounded to 0.01..=1 bounds the subtree's `speed_m_s` alike,
    /// and through it the key its default names): intersected over every reader, through
    /// nested subtrees, so that a `--set` out of range fails at load, not when the leaf first
    /// runs.
    pub fn infer_subtree_ranges(&mut self) {
        fn visit(
            c: &Checker<'_>,
            st: &SubtreeAst,
            node: &NodeAst,
            out: &mut BTreeMap<(String, String), (f64, f64)>,
        ) {
            let specs: Vec<PortSpec> = match lookup(c.registry, c.subtrees, c.mock_targets, node) {
                Some(KindRef::Builtin(b)) => b.ports.clone(),
                Some(KindRef::Leaf(l)) => l.ports().to_vec(),
                Some(KindRef::Subtree(inner)) => c.subtree_specs(inner),
                _ => Vec::new(),
            };
            for spec in specs.iter().filter(|s| s.dir.reads()) {
                let (Some(r), Some(p)) = (spec.range, node.param(&spec.name)) else {
                    continue;
                };
                let Ok(Some(k)) = key_of(Some(spec), &p.value) else {
                    continue;
                };
                if st.port(&k).is_some() {
                    let e = out.entry((st.name.clone(), k)).or_insert(r);
                    *e = (e.0.max(r.0), e.1.min(r.1));
                }
            }
            for ch in &node.children {
                visit(c, st, ch, out);
            }
        }
        // Each pass carries ranges one subtree level up; nesting is bounded by the number of
        // subtrees (recursion is reported elsewhere).
        for _ in 0..=self.subtrees.len() {
            let mut out = BTreeMap::new();
            for st in self.subtrees.values() {
                if let Some(m) = &st.main {
                    visit(self, st, m, &mut out);
                }
            }
            if out == self.subtree_ranges {
                break;
            }
            self.subtree_ranges = out;
        }
    }

    /// A subtree's port specs, each bounded by its inferred range unless it declares one.
    fn subtree_specs(&self, st: &SubtreeAst) -> Vec<PortSpec> {
        st.ports
            .iter()
            .map(|p| {
                let mut spec = p.spec.clone();
                let key = (st.name.clone(), spec.name.clone());
                spec.range = spec.range.or(self.subtree_ranges.get(&key).copied());
                spec
            })
            .collect()
    }

    /// Checks one tree: `label` None for main, Some(subtree name) for a subtree.
    pub fn check_tree(
        &mut self,
        root: &NodeAst,
        label: Option<String>,
        scope: Option<&SubtreeAst>,
    ) {
        let mut t = TreeCtx {
            label,
            scope,
            names: BTreeMap::new(),
        };
        self.uses.entry(t.label.clone()).or_default();
        self.leaf_kinds.entry(t.label.clone()).or_default();
        self.walk(root, &mut t);
    }

    fn walk(&mut self, node: &NodeAst, t: &mut TreeCtx<'_>) {
        *self.own_nodes.entry(t.label.clone()).or_default() += 1;
        if let Some((name, span)) = &node.name {
            if let Some(first) = t.names.get(name) {
                let msg = format!(
                    "duplicate node name '{name}' in this tree (first at line {}, column {})",
                    first.line, first.col
                );
                self.err(span, msg);
            } else {
                t.names.insert(name.clone(), span.clone());
            }
        }
        let kref = lookup(self.registry, self.subtrees, self.mock_targets, node);
        let (specs, category, label): (Option<Vec<PortSpec>>, Category, String) = match &kref {
            None => {
                let names = self.all_kind_names();
                let msg = format!(
                    "unknown node kind '{}'{}",
                    node.kind,
                    did_you_mean(&node.kind, names.iter().map(String::as_str))
                );
                self.err(&node.kind_span, msg);
                for c in &node.children {
                    self.walk(c, t);
                }
                return;
            }
            Some(KindRef::Builtin(b)) => (Some(b.ports.clone()), b.category, b.name.to_string()),
            Some(KindRef::Leaf(l)) => {
                if let Some(set) = self.leaf_kinds.get_mut(&t.label) {
                    set.insert(l.name().to_string());
                }
                (
                    Some(l.ports().to_vec()),
                    Category::Action,
                    l.name().to_string(),
                )
            }
            Some(KindRef::Subtree(s)) => {
                if let Some(u) = self.uses.get_mut(&t.label) {
                    u.push((s.name.clone(), node.kind_span.clone()));
                }
                (
                    Some(self.subtree_specs(s)),
                    Category::SubTree,
                    format!("subtree {}", s.name),
                )
            }
            Some(KindRef::Mocked) => (None, Category::Mock, format!("mocked {}", node.kind)),
        };
        self.check_children(node, category, &kref);
        // A node a mock replaces needs no inputs (given ones are still checked).
        let mocked = matches!(kref, Some(KindRef::Leaf(_)) | Some(KindRef::Subtree(_)))
            && (self.mock_targets.contains(&node.kind)
                || node.name().is_some_and(|n| self.mock_targets.contains(n)));
        match &specs {
            Some(specs) => {
                // Ports suggested for misspelt ones: their "missing" error would repeat it.
                let mut suggested: Vec<String> = Vec::new();
                for p in &node.params {
                    match specs.iter().find(|s| s.name == p.name) {
                        Some(s) => self.check_param(s, p, t, &label),
                        None => {
                            let names: Vec<&str> = specs.iter().map(|s| s.name.as_str()).collect();
                            if let Some(sug) = crate::diag::suggest(&p.name, names.iter().copied())
                            {
                                suggested.push(sug.to_string());
                            }
                            let list = if names.is_empty() {
                                " (it has no ports)".to_string()
                            } else {
                                format!("; ports: {}", names.join(", "))
                            };
                            let msg = format!(
                                "{label} has no port '{}'{}{list}",
                                p.name,
                                did_you_mean(&p.name, names.iter().copied())
                            );
                            self.err(&p.span, msg);
                        }
                    }
                }
                for s in specs {
                    if s.required
                        && s.default.is_none()
                        && node.param(&s.name).is_none()
                        && !suggested.contains(&s.name)
                        && !node.bad_params
                        && !mocked
                    {
                        let msg = format!(
                            "missing required port '{}' of {label} ({}: {})",
                            s.name, s.ty, s.doc
                        );
                        self.err(&node.kind_span, msg);
                    }
                }
                // A port left out reads the key its default names ("{key}"), with the port's
                // type: a `--set` of that key with the wrong type is caught here.
                for s in specs {
                    if !s.dir.reads() || node.param(&s.name).is_some() {
                        continue;
                    }
                    let key = s
                        .default
                        .as_ref()
                        .and_then(|d| d.as_str())
                        .and_then(parse_key_ref);
                    if let Some(k) = key {
                        self.note_read(k, &node.kind_span, &s.ty, s.range, t, &s.name);
                    }
                }
                if let Some(KindRef::Builtin(b)) = &kref {
                    if let Some(check) = b.check {
                        let lits: Vec<(&str, Option<Value>)> = specs
                            .iter()
                            .map(|s| {
                                let lit = match node.param(&s.name) {
                                    Some(p) => match key_of(Some(s), &p.value) {
                                        Ok(None) => Some(p.value.to_value()),
                                        _ => None,
                                    },
                                    None => s
                                        .default
                                        .clone()
                                        .filter(|d| d.as_str().and_then(parse_key_ref).is_none()),
                                };
                                (s.name.as_str(), lit)
                            })
                            .collect();
                        let sp = StaticParams {
                            values: lits.iter().map(|(n, v)| (*n, v.as_ref())).collect(),
                        };
                        if node.broken {
                        } else if let Err(e) = check(&sp, node.children.len()) {
                            self.err(&node.kind_span, e);
                        }
                    }
                }
            }
            None => {
                // A mocked kind that is not registered: any port; references count as
                // read and written.
                for p in &node.params {
                    if let Ok(Some(k)) = key_of(None, &p.value) {
                        self.note_read(&k, &p.value.span, &PortType::Any, None, t, "");
                        self.note_write(&k, t);
                    }
                }
            }
        }
        for c in &node.children {
            self.walk(c, t);
        }
    }

    fn check_children(&mut self, node: &NodeAst, category: Category, kref: &Option<KindRef<'_>>) {
        let n = node.children.len();
        if node.broken {
            return;
        }
        match (category, kref) {
            (Category::Control, Some(KindRef::Builtin(b))) => {
                if let ChildForm::Child(span) = &node.form {
                    self.err(
                        span,
                        format!("{} takes `children:` (a list), not `child:`", b.name),
                    );
                } else if n < b.min_children || b.max_children.is_some_and(|m| n > m) {
                    let span = match &node.form {
                        ChildForm::Children(s) | ChildForm::Shorthand(s) => s.clone(),
                        _ => node.kind_span.clone(),
                    };
                    self.err(
                        &span,
                        format!("{} needs {} children, got {n}", b.name, b.arity()),
                    );
                }
            }
            (Category::Decorator, Some(KindRef::Builtin(b))) => match &node.form {
                ChildForm::Children(span) => self.err(
                    span,
                    format!(
                        "{} is a decorator: it takes one `child:`, not `children:`",
                        b.name
                    ),
                ),
                ChildForm::Shorthand(span) if n != 1 => {
                    self.err(span, format!("{} takes exactly one child, got {n}", b.name))
                }
                ChildForm::None => {
                    self.err(&node.kind_span, format!("{} needs a `child:`", b.name))
                }
                _ => {}
            },
            _ => {
                if let ChildForm::Children(s) | ChildForm::Child(s) | ChildForm::Shorthand(s) =
                    &node.form
                {
                    let what = match kref {
                        Some(KindRef::Subtree(_)) => "a subtree",
                        _ => "a leaf",
                    };
                    self.err(s, format!("{} is {what} and takes no children", node.kind));
                }
            }
        }
    }

    fn check_param(&mut self, spec: &PortSpec, p: &ParamAst, t: &TreeCtx<'_>, label: &str) {
        let v = &p.value;
        // `port: {key}` without quotes is a YAML map.
        if let YValue::Map(m) = &v.value {
            if m.len() == 1
                && m[0].1.is_null()
                && is_key_name(&m[0].0.name)
                && spec.ty != PortType::Any
            {
                let k = &m[0].0.name;
                self.err(
                    &v.span,
                    format!("port '{}': {{{k}}} without quotes is a YAML map; write \"{{{k}}}\" to use blackboard key '{k}'", p.name),
                );
                return;
            }
        }
        if spec.ty == PortType::Condition {
            match &v.value {
                YValue::Bool(_) => {}
                YValue::Str(s, _) => match CondExpr::parse_syntax(s) {
                    Ok(syn) => {
                        let bare = syn.cmp.is_none();
                        for k in syn.keys() {
                            let ty = if bare { PortType::Bool } else { PortType::Any };
                            self.note_read(k, &v.span, &ty, None, t, &p.name);
                        }
                    }
                    Err(e) => self.err(&v.span, format!("port '{}' of {label}: {e}", p.name)),
                },
                _ => self.err(
                    &v.span,
                    format!(
                        "port '{}' of {label}: expected a condition, got {}",
                        p.name,
                        v.describe()
                    ),
                ),
            }
            return;
        }
        match key_of(Some(spec), v) {
            Err(e) => self.err(&v.span, format!("port '{}' of {label}: {e}", p.name)),
            Ok(Some(k)) => {
                if spec.dir.reads() {
                    self.note_read(&k, &v.span, &spec.ty, spec.range, t, &p.name);
                }
                if spec.dir.writes() {
                    self.note_write(&k, t);
                }
            }
            Ok(None) => {
                if spec.dir.writes() {
                    self.err(
                        &v.span,
                        format!(
                            "port '{}' of {label} is an output: it must name a blackboard key (\"{{key}}\"), got {}",
                            p.name,
                            v.describe()
                        ),
                    );
                } else if let Err(e) = spec.check(&v.to_value()) {
                    self.err(&v.span, format!("port '{}' of {label}: {e}", p.name));
                }
            }
        }
    }

    fn note_read(
        &mut self,
        k: &str,
        span: &Span,
        ty: &PortType,
        range: Option<(f64, f64)>,
        t: &TreeCtx<'_>,
        port: &str,
    ) {
        if let Some(p) = t.scope.and_then(|s| s.port(k)) {
            if !p.spec.ty.compatible_with(ty) {
                let msg = format!(
                    "subtree port '{k}' is declared {}, but port '{port}' expects {ty}",
                    p.spec.ty
                );
                self.err(span, msg);
            }
            return;
        }
        if let Some(init) = self.initial.get(k) {
            if *ty != PortType::Any && !init.is_null() && ty.check(init).is_err() {
                let msg = format!(
                    "blackboard key '{k}' starts as {} {init}, but port '{port}' expects {ty}",
                    init.type_name()
                );
                self.err(span, msg);
            } else if let (Some((lo, hi)), Err(_)) = (range, crate::ports::check_range(range, init))
            {
                let msg = format!(
                    "blackboard key '{k}' starts as {init}, but port '{port}' takes {lo}..={hi}"
                );
                self.err(span, msg);
            }
        }
        self.reads.push((k.to_string(), span.clone()));
    }

    fn note_write(&mut self, k: &str, t: &TreeCtx<'_>) {
        if t.scope.and_then(|s| s.port(k)).is_none() {
            self.writes.insert(k.to_string());
        }
    }

    /// Reports recursive subtrees (at the use that closes the cycle) and trees too large.
    pub fn check_structure(&mut self) {
        // Recursion: DFS with colours over subtree uses.
        #[derive(Clone, Copy, PartialEq)]
        enum C {
            White,
            Grey,
            Black,
        }
        let names: Vec<String> = self.subtrees.keys().cloned().collect();
        let mut colour: BTreeMap<String, C> = names.iter().map(|n| (n.clone(), C::White)).collect();
        let mut recursive: BTreeSet<String> = BTreeSet::new();
        for start in &names {
            if colour.get(start) != Some(&C::White) {
                continue;
            }
            // Iterative DFS: stack of (node, next edge index).
            let mut stack: Vec<(String, usize)> = vec![(start.clone(), 0)];
            colour.insert(start.clone(), C::Grey);
            while let Some((cur, i)) = stack.last().cloned() {
                let edges = self
                    .uses
                    .get(&Some(cur.clone()))
                    .cloned()
                    .unwrap_or_default();
                if i >= edges.len() {
                    colour.insert(cur.clone(), C::Black);
                    stack.pop();
                    continue;
                }
                if let Some(top) = stack.last_mut() {
                    top.1 += 1;
                }
                let (next, span) = &edges[i];
                match colour.get(next).copied() {
                    Some(C::White) => {
                        colour.insert(next.clone(), C::Grey);
                        stack.push((next.clone(), 0));
                    }
                    Some(C::Grey) => {
                        let pos = stack.iter().position(|(n, _)| n == next).unwrap_or(0);
                        let mut cycle: Vec<&str> =
                            stack[pos..].iter().map(|(n, _)| n.as_str()).collect();
                        cycle.push(next);
                        for n in &cycle {
                            recursive.insert(n.to_string());
                        }
                        let msg = format!("recursive subtree: {}", cycle.join(" -> "));
                        self.err(span, msg);
                    }
                    _ => {}
                }
            }
        }
        // Size: expanded node count per tree, skipping recursive ones.
        let mut memo: BTreeMap<String, u64> = BTreeMap::new();
        fn size(
            label: &Option<String>,
            c: &Checker<'_>,
            recursive: &BTreeSet<String>,
            memo: &mut BTreeMap<String, u64>,
            depth: usize,
        ) -> u64 {
            if let Some(n) = label {
                if recursive.contains(n) || depth > 64 {
                    return 1;
                }
                if let Some(s) = memo.get(n) {
                    return *s;
                }
            }
            let own = c.own_nodes.get(label).copied().unwrap_or(1);
            let mut total = own;
            for (u, _) in c.uses.get(label).map(Vec::as_slice).unwrap_or_default() {
                total = total.saturating_add(size(&Some(u.clone()), c, recursive, memo, depth + 1));
            }
            if let Some(n) = label {
                memo.insert(n.clone(), total);
            }
            total
        }
        let labels: Vec<Option<String>> = self.own_nodes.keys().cloned().collect();
        for label in labels {
            let s = size(&label, self, &recursive, &mut memo, 0);
            if s > MAX_TREE_NODES {
                let span = match &label {
                    Some(n) => self.subtrees.get(n).map(|st| st.span.clone()),
                    None => self.main_span.clone(),
                };
                if let Some(span) = span {
                    let what = label.as_deref().unwrap_or("main");
                    self.err(
                        &span,
                        format!("tree '{what}' expands to {s} nodes (limit {MAX_TREE_NODES})"),
                    );
                }
            }
        }
    }

    /// Registered leaf kinds reachable from main.
    pub fn reachable_leaf_kinds(&self) -> BTreeSet<String> {
        let mut out = BTreeSet::new();
        let mut seen: BTreeSet<Option<String>> = BTreeSet::new();
        let mut todo = vec![None::<String>];
        while let Some(l) = todo.pop() {
            if !seen.insert(l.clone()) {
                continue;
            }
            if let Some(k) = self.leaf_kinds.get(&l) {
                out.extend(k.iter().cloned());
            }
            for (u, _) in self.uses.get(&l).map(Vec::as_slice).unwrap_or_default() {
                todo.push(Some(u.clone()));
            }
        }
        out
    }

    /// Warnings for keys read that nothing writes and that have no initial value.
    pub fn key_warnings(&mut self) {
        let mut seen = BTreeSet::new();
        let reads = std::mem::take(&mut self.reads);
        for (k, span) in &reads {
            if self.writes.contains(k) || self.initial.contains_key(k) {
                continue;
            }
            if seen.insert((k.clone(), span.clone())) {
                self.diags.push(Diagnostic::warning(
                    span,
                    format!("blackboard key '{k}' is read here, but nothing writes it and it has no initial value"),
                ));
            }
        }
        self.reads = reads;
    }
}
