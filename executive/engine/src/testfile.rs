//! `*.test.yaml`: tree tests against mocked leaves (`catena test`).
//!
//! ```yaml
//! tree: ../demo.yaml           # or an inline `main:` (and `subtrees:`, `include:`)
//! blackboard: { altitude_m: 0.5 }   # overrides (initial values of an inline tree)
//! tick_s: 0.1                  # clock advance per tick (default 0.1); tick k runs at (k-1)*tick_s
//! ticks: 50                    # tick limit (default 1000)
//! mocks:                       # by node name or leaf kind (need not be registered)
//!   CheckBlackboard: [running, running, success]   # one status per tick of that node; the last repeats
//!   Finder: { statuses: [failure, success], outputs: { found: true }, reason: chain_not_found, halt_ticks: 2 }
//! # A mock must replace some node of the tree, and each of its `outputs` must name a port of
//! # a node it replaces or a blackboard key the tree uses: otherwise an error (did you mean).
//! set: { 5: { altitude_m: 2.0 } }  # blackboard writes before the given tick
//! expect:
//!   status: success            # root status when it finished, or at the tick limit
//!   reason: chain_not_found    # failure code (or { code, message, node })
//!   ticks: 3                   # the tick on which the root finished
//!   trace: [running, running, success]   # root status per tick
//!   ticked: { CheckBlackboard: 3 }       # ticks per node name (or summed per kind)
//!   halted: { Finder: 0 }                # halts per node name (or kind)
//!   blackboard: { found: true }
//! ```

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use crate::diag::{did_you_mean, Diagnostic, LoadError, Span};
use crate::loader::{LoadOptions, Mission};
use crate::mock::{MockHandle, MockSpec, Mocks};
use crate::node::Category;
use crate::registry::Registry;
use crate::status::{Failure, Status};
use crate::tree::{NodeInfo, Tree};
use crate::value::Value;
use crate::yaml::{YNode, YValue};

const TEST_KEYS: &[&str] = &["tree", "tick_s", "ticks", "mocks", "expect", "set", "name"];
const EXPECT_KEYS: &[&str] = &[
    "status",
    "reason",
    "ticks",
    "trace",
    "ticked",
    "halted",
    "blackboard",
];
const MOCK_KEYS: &[&str] = &[
    "statuses",
    "status",
    "outputs",
    "reason",
    "code",
    "halt_ticks",
];

#[derive(Debug, Default)]
struct Expect {
    status: Option<Status>,
    reason: Option<(Option<String>, Option<String>, Option<String>)>,
    ticks: Option<u64>,
    trace: Option<Vec<Status>>,
    ticked: Vec<(String, u64)>,
    halted: Vec<(String, u64)>,
    blackboard: Vec<(String, Value)>,
}

/// The result of one test file.
#[derive(Debug)]
pub struct TestOutcome {
    pub file: PathBuf,
    /// Load or syntax errors (the test did not run).
    pub errors: Option<LoadError>,
    /// Expectations that did not hold, one line each.
    pub mismatches: Vec<String>,
    /// Root status at the end (finished, or at the tick limit).
    pub status: Status,
    pub failure: Option<Failure>,
    /// Ticks run.
    pub ticks_run: u64,
    /// Tick on which the root finished.
    pub finished_at: Option<u64>,
    pub trace: Vec<Status>,
    /// Problems that do not fail the test (none at present: a mock that matches no node is
    /// an error).
    pub warnings: Vec<Diagnostic>,
}

impl TestOutcome {
    pub fn passed(&self) -> bool {
        self.errors.is_none() && self.mismatches.is_empty()
    }

    /// `PASS file (...)` or `FAIL file` with what differed.
    pub fn report(&self) -> String {
        let mut s = String::new();
        let f = self.file.display();
        if let Some(e) = &self.errors {
            let _ = writeln!(s, "FAIL {f}: could not run");
            for d in &e.diagnostics {
                let _ = writeln!(s, "  {d}");
            }
            return s;
        }
        let end = match self.finished_at {
            Some(k) => format!("{} on tick {k}", self.status),
            None => format!("{} after {} ticks (limit)", self.status, self.ticks_run),
        };
        if self.passed() {
            let _ = writeln!(s, "PASS {f} ({end})");
            for w in &self.warnings {
                let _ = writeln!(s, "  {w}");
            }
        } else {
            let _ = writeln!(s, "FAIL {f} ({end})");
            for w in &self.warnings {
                let _ = writeln!(s, "  {w}");
            }
            for m in &self.mismatches {
                let _ = writeln!(s, "  {m}");
            }
            let _ = writeln!(s, "  trace: {}", fmt_trace(&self.trace));
            if let Some(fl) = &self.failure {
                let _ = writeln!(s, "  failure: {fl}");
            }
        }
        s
    }
}

/// `[running x40, success]`: runs of one status are counted.
fn fmt_trace(t: &[Status]) -> String {
    let mut parts: Vec<String> = Vec::new();
    let mut i = 0;
    while i < t.len() {
        let j = t[i..]
            .iter()
            .position(|s| *s != t[i])
            .map_or(t.len(), |p| i + p);
        parts.push(if j - i > 2 {
            format!("{} x{}", t[i], j - i)
        } else {
            vec![t[i].as_str(); j - i].join(", ")
        });
        i = j;
    }
    format!("[{}]", parts.join(", "))
}

struct Parser<'a> {
    d: &'a mut Vec<Diagnostic>,
}

impl Parser<'_> {
    fn err(&mut self, span: &Span, m: impl Into<String>) {
        self.d.push(Diagnostic::error(span, m));
    }
    fn status(&mut self, n: &YNode, allow_idle: bool) -> Option<Status> {
        match n.as_str().and_then(Status::parse) {
            Some(Status::Idle) if !allow_idle => {
                self.err(&n.span, "a mock cannot return idle");
                None
            }
            Some(s) => Some(s),
            None => {
                let names = ["running", "success", "failure", "skipped"];
                let w = n.as_str().unwrap_or_default();
                self.err(
                    &n.span,
                    format!(
                        "expected a status (running, success, failure, skipped), got {}{}",
                        n.describe(),
                        did_you_mean(w, names)
                    ),
                );
                None
            }
        }
    }
    fn statuses(&mut self, n: &YNode, allow_idle: bool) -> Option<Vec<Status>> {
        match &n.value {
            YValue::Seq(items) => {
                let v: Vec<Option<Status>> =
                    items.iter().map(|i| self.status(i, allow_idle)).collect();
                v.into_iter().collect()
            }
            YValue::Str(..) => self.status(n, allow_idle).map(|s| vec![s]),
            _ => {
                self.err(
                    &n.span,
                    format!("expected a list of statuses, got {}", n.describe()),
                );
                None
            }
        }
    }
    fn count(&mut self, n: &YNode, what: &str) -> Option<u64> {
        match n.value {
            YValue::Int(i) if i >= 0 => Some(i as u64),
            _ => {
                self.err(
                    &n.span,
                    format!(
                        "{what} must be a non-negative integer, got {}",
                        n.describe()
                    ),
                );
                None
            }
        }
    }
    fn counts(&mut self, n: &YNode, what: &str) -> Vec<(String, u64)> {
        let Some(m) = n.as_map() else {
            self.err(
                &n.span,
                format!("{what} must be a map of node name or kind -> count"),
            );
            return Vec::new();
        };
        m.iter()
            .filter_map(|(k, v)| self.count(v, what).map(|c| (k.name.clone(), c)))
            .collect()
    }
    fn unknown(&mut self, k: &crate::yaml::YKey, keys: &[&str], what: &str) {
        let msg = format!(
            "unknown {what} key '{}'{}; keys: {}",
            k.name,
            did_you_mean(&k.name, keys.iter().copied()),
            keys.join(", ")
        );
        self.err(&k.span, msg);
    }
    fn reason(&mut self, n: &YNode) -> Option<(Option<String>, Option<String>, Option<String>)> {
        match &n.value {
            YValue::Str(s, _) => Some((Some(s.clone()), None, None)),
            YValue::Map(m) => {
                let mut r = (None, None, None);
                for (k, v) in m {
                    let text = v.as_str().map(str::to_string);
                    if text.is_none() {
                        self.err(&v.span, format!("{} must be text", k.name));
                    }
                    match k.name.as_str() {
                        "code" => r.0 = text,
                        "message" => r.1 = text,
                        "node" | "node_path" | "path" => r.2 = text,
                        _ => self.unknown(k, &["code", "message", "node"], "reason"),
                    }
                }
                Some(r)
            }
            _ => {
                self.err(
                    &n.span,
                    format!(
                        "reason must be a code or {{code, message, node}}, got {}",
                        n.describe()
                    ),
                );
                None
            }
        }
    }
    /// A mock and the place of each of its `outputs` names.
    fn mock(&mut self, n: &YNode) -> Option<(MockSpec, Vec<Span>)> {
        match &n.value {
            YValue::Seq(_) | YValue::Str(..) => self
                .statuses(n, false)
                .map(|s| (MockSpec::new(s), Vec::new())),
            YValue::Map(m) => {
                let mut spec = MockSpec::new([]);
                let mut output_spans = Vec::new();
                let mut ok = true;
                for (k, v) in m {
                    match k.name.as_str() {
                        "statuses" | "status" => match self.statuses(v, false) {
                            Some(s) => spec.statuses = s,
                            None => ok = false,
                        },
                        "outputs" => match v.as_map() {
                            Some(o) => {
                                spec.outputs = o
                                    .iter()
                                    .map(|(k, v)| (k.name.clone(), v.to_value()))
                                    .collect();
                                output_spans = o.iter().map(|(k, _)| k.span.clone()).collect();
                            }
                            None => {
                                self.err(&v.span, "outputs must be a map of port or key -> value");
                                ok = false;
                            }
                        },
                        "reason" | "code" => match self.reason(v) {
                            Some((code, msg, _)) => {
                                if let Some(c) = code {
                                    spec.reason_code = c;
                                }
                                if let Some(mm) = msg {
                                    spec.reason_message = mm;
                                }
                            }
                            None => ok = false,
                        },
                        "halt_ticks" => match self.count(v, "halt_ticks") {
                            Some(c) => spec.halt_ticks = c.min(u32::MAX as u64) as u32,
                            None => ok = false,
                        },
                        _ => {
                            self.unknown(k, MOCK_KEYS, "mock");
                            ok = false;
                        }
                    }
                }
                ok.then_some((spec, output_spans))
            }
            _ => {
                self.err(&n.span, format!("a mock is a list of statuses or a map (statuses, outputs, reason, halt_ticks), got {}", n.describe()));
                None
            }
        }
    }
}

fn node_count<'a>(
    nodes: &'a [NodeInfo],
    key: &str,
    f: impl Fn(&NodeInfo) -> u64,
) -> Option<(u64, &'a str)> {
    let by_name: Vec<&NodeInfo> = nodes
        .iter()
        .filter(|n| n.name.as_deref() == Some(key))
        .collect();
    if !by_name.is_empty() {
        return Some((by_name.iter().map(|n| f(n)).sum(), "name"));
    }
    let by_kind: Vec<&NodeInfo> = nodes.iter().filter(|n| &*n.kind == key).collect();
    if !by_kind.is_empty() {
        return Some((by_kind.iter().map(|n| f(n)).sum(), "kind"));
    }
    None
}

fn error_outcome(file: &Path, e: LoadError) -> TestOutcome {
    TestOutcome {
        file: file.to_path_buf(),
        errors: Some(e),
        mismatches: Vec::new(),
        status: Status::Idle,
        failure: None,
        ticks_run: 0,
        finished_at: None,
        trace: Vec::new(),
        warnings: Vec::new(),
    }
}

/// Loads and runs one test file.
pub fn run_test_file(path: &Path, registry: &Registry) -> TestOutcome {
    let f: std::sync::Arc<str> = std::sync::Arc::from(path.to_string_lossy().as_ref());
    let text = match crate::diag::read_source(path, &f) {
        Ok(t) => t,
        Err(e) => return error_outcome(path, LoadError::new(vec![e])),
    };
    run_test_source(path, &text, registry)
}

/// Runs a test given its text (`path` locates `tree:` and errors).
pub fn run_test_source(path: &Path, text: &str, registry: &Registry) -> TestOutcome {
    let root = match crate::yaml::parse_str(text, &path.to_string_lossy()) {
        Ok(Some(r)) => r,
        Ok(None) => {
            let f: std::sync::Arc<str> = std::sync::Arc::from(path.to_string_lossy().as_ref());
            return error_outcome(
                path,
                LoadError::new(vec![Diagnostic::error(
                    &Span::file_start(&f),
                    "empty test file",
                )]),
            );
        }
        Err(d) => return error_outcome(path, LoadError::new(vec![d])),
    };
    let mut d = Vec::new();
    let mut p = Parser { d: &mut d };
    let Some(entries) = root.as_map() else {
        p.err(
            &root.span,
            "a test file is a map (tree:, mocks:, expect:, ...)",
        );
        return error_outcome(path, LoadError::new(d));
    };
    let mut tree_file: Option<(String, Span)> = None;
    let mut tick_s = 0.1;
    let mut limit: u64 = 1000;
    let mut mocks = Mocks::new();
    let mut handles: Vec<MockUse> = Vec::new();
    let mut overrides: Vec<(String, Value)> = Vec::new();
    let mut sets: BTreeMap<u64, Vec<(String, Value)>> = BTreeMap::new();
    let mut expect = Expect::default();
    let mut inline = false;
    for (k, v) in entries {
        match k.name.as_str() {
            "tree" => match v.as_str() {
                Some(s) => tree_file = Some((s.to_string(), v.span.clone())),
                None => p.err(&v.span, "tree must be a relative path to a mission file"),
            },
            "name" | "description" => {}
            "tick_s" => match v.to_value().as_f64() {
                Some(t) if t > 0.0 && t.is_finite() => tick_s = t,
                _ => p.err(&v.span, format!("tick_s must be a positive number, got {}", v.describe())),
            },
            "ticks" => {
                if let Some(c) = p.count(v, "ticks") {
                    if c == 0 {
                        p.err(&v.span, "ticks must be at least 1");
                    }
                    limit = c.min(10_000_000);
                }
            }
            "blackboard" => match v.as_map() {
                Some(m) => {
                    overrides = m.iter().map(|(k, v)| (k.name.clone(), v.to_value())).collect();
                }
                None => p.err(&v.span, "blackboard must be a map of key -> value"),
            },
            "set" => match v.as_map() {
                Some(m) => {
                    for (tk, tv) in m {
                        let tick = tk.name.parse::<u64>().ok().filter(|t| *t >= 1);
                        match (tick, tv.as_map()) {
                            (Some(t), Some(vals)) => sets
                                .entry(t)
                                .or_default()
                                .extend(vals.iter().map(|(k, v)| (k.name.clone(), v.to_value()))),
                            _ => p.err(&tk.span, "set entries are `TICK: { key: value }` with TICK >= 1"),
                        }
                    }
                }
                None => p.err(&v.span, "set must be a map of tick -> { key: value }"),
            },
            "mocks" => match v.as_map() {
                Some(m) => {
                    for (mk, mv) in m {
                        if let Some((spec, output_spans)) = p.mock(mv) {
                            let outputs = spec
                                .outputs
                                .iter()
                                .map(|(k, _)| k.clone())
                                .zip(output_spans)
                                .collect();
                            let handle = mocks.by_name_or_kind(&mk.name, spec);
                            handles.push(MockUse {
                                target: mk.name.clone(),
                                span: mk.span.clone(),
                                outputs,
                                handle,
                            });
                        }
                    }
                }
                None => p.err(&v.span, "mocks must be a map of node name or kind -> statuses"),
            },
            "expect" => match v.as_map() {
                Some(m) => {
                    for (ek, ev) in m {
                        match ek.name.as_str() {
                            "status" => expect.status = p.status(ev, true),
                            "reason" => expect.reason = p.reason(ev),
                            "ticks" => expect.ticks = p.count(ev, "ticks"),
                            "trace" => expect.trace = p.statuses(ev, true),
                            "ticked" => expect.ticked = p.counts(ev, "ticked"),
                            "halted" => expect.halted = p.counts(ev, "halted"),
                            "blackboard" => match ev.as_map() {
                                Some(b) => expect.blackboard = b.iter().map(|(k, v)| (k.name.clone(), v.to_value())).collect(),
                                None => p.err(&ev.span, "expect.blackboard must be a map of key -> value"),
                            },
                            _ => p.unknown(ek, EXPECT_KEYS, "expect"),
                        }
                    }
                }
                None => p.err(&v.span, "expect must be a map (status, reason, ticks, trace, ticked, halted, blackboard)"),
            },
            "main" | "subtrees" | "include" | "mission" => inline = true,
            _ => {
                let all: Vec<&str> = TEST_KEYS.iter().chain(crate::loader::ast::MISSION_KEYS).copied().collect();
                p.unknown(k, &all, "test");
            }
        }
    }
    if tree_file.is_some() && inline {
        p.err(
            &root.span,
            "give either `tree:` or an inline `main:`, not both",
        );
    }
    let checks_nothing = expect.status.is_none()
        && expect.reason.is_none()
        && expect.ticks.is_none()
        && expect.trace.is_none()
        && expect.ticked.is_empty()
        && expect.halted.is_empty()
        && expect.blackboard.is_empty();
    if checks_nothing {
        p.err(
            &root.span,
            "nothing to check: a test needs `expect:` with at least one of status, reason, ticks, trace, ticked, halted, blackboard",
        );
    }
    if tree_file.is_none() && !inline {
        p.err(
            &root.span,
            "no tree: give `tree: file.yaml` or an inline `main:`",
        );
    }
    if !d.is_empty() {
        return error_outcome(path, LoadError::new(d));
    }
    let opts = LoadOptions {
        overrides: overrides.clone(),
        mocks,
        external_keys: sets.values().flatten().map(|(k, _)| k.clone()).collect(),
        strict_overrides: false,
    };
    let mission = match &tree_file {
        Some((f, _)) => {
            let mp = path
                .parent()
                .map(|p| p.join(f))
                .unwrap_or_else(|| PathBuf::from(f));
            Mission::load(&mp, registry, &opts)
        }
        None => Mission::from_yaml(
            path,
            &root,
            &[TEST_KEYS, &["blackboard"]].concat(),
            registry,
            &opts,
        ),
    };
    let mut tree = match mission.and_then(|m| m.build(registry, &opts)) {
        Ok(t) => t,
        Err(e) => return error_outcome(path, e),
    };
    let d = check_mock_uses(&handles, &tree);
    if !d.is_empty() {
        return error_outcome(path, LoadError::new(d));
    }
    run_loop(path, &mut tree, tick_s, limit, &sets, &expect)
}

/// One entry of `mocks:`: its target (node name or kind), where it is, its `outputs` names
/// with their places, and what it replaced.
struct MockUse {
    target: String,
    span: Span,
    outputs: Vec<(String, Span)>,
    handle: MockHandle,
}

/// A mock that replaces no node of the built tree, or whose output names neither a port of a
/// node it replaced nor a blackboard key the tree uses, is an error at its place: a
/// misspelt or stale mock would otherwise leave the real leaf (or nothing) in the test.
fn check_mock_uses(uses: &[MockUse], tree: &Tree) -> Vec<Diagnostic> {
    let mut d = Vec::new();
    let nodes = tree.nodes();
    // What a mock can replace: leaves and subtree uses (controls and decorators cannot be).
    let mut targets: Vec<&str> = Vec::new();
    for n in &nodes {
        if matches!(
            n.category,
            Category::Action | Category::Condition | Category::SubTree | Category::Mock
        ) {
            targets.push(&n.kind);
            if let Some(name) = &n.name {
                targets.push(name);
            }
        }
    }
    targets.sort_unstable();
    targets.dedup();
    let keys: Vec<&str> = tree.blackboard().keys().collect();
    for u in uses {
        let instances = u.handle.instances();
        if instances.is_empty() {
            d.push(Diagnostic::error(
                &u.span,
                format!(
                    "mock '{}' replaces nothing: no leaf or subtree use of the tree has this name or kind{}",
                    u.target,
                    did_you_mean(&u.target, targets.iter().copied())
                ),
            ));
            continue;
        }
        let mut ports: Vec<&str> = instances
            .iter()
            .flat_map(|r| r.ports.iter().map(String::as_str))
            .collect();
        ports.sort_unstable();
        ports.dedup();
        for (out, span) in &u.outputs {
            if ports.contains(&out.as_str()) || keys.contains(&out.as_str()) {
                continue;
            }
            let declared = if ports.is_empty() {
                "it has no ports".to_string()
            } else {
                format!("its ports: {}", ports.join(", "))
            };
            d.push(Diagnostic::error(
                span,
                format!(
                    "mock '{}': output '{out}' is no port of the node it replaces ({declared}) and no blackboard key the tree uses{}",
                    u.target,
                    did_you_mean(out, ports.iter().chain(&keys).copied())
                ),
            ));
        }
    }
    d
}

fn run_loop(
    path: &Path,
    tree: &mut Tree,
    tick_s: f64,
    limit: u64,
    sets: &BTreeMap<u64, Vec<(String, Value)>>,
    expect: &Expect,
) -> TestOutcome {
    let mut trace = Vec::new();
    let mut finished_at = None;
    let mut last = None;
    for k in 1..=limit {
        if let Some(vals) = sets.get(&k) {
            for (key, v) in vals {
                tree.blackboard_mut().set(key, v.clone());
            }
        }
        let r = tree.tick((k - 1) as f64 * tick_s);
        trace.push(r.status);
        let done = r.status.is_finished();
        last = Some(r);
        if done {
            finished_at = Some(k);
            break;
        }
    }
    let (status, failure) = match last {
        Some(r) => (r.status, r.failure),
        None => (Status::Idle, None),
    };
    let ticks_run = trace.len() as u64;
    let mut mm = Vec::new();
    if let Some(s) = expect.status {
        if s != status {
            let why = failure
                .as_ref()
                .map(|f| format!(" ({f})"))
                .unwrap_or_default();
            mm.push(format!("status: expected {s}, got {status}{why}"));
        }
    }
    if let Some((code, msg, node)) = &expect.reason {
        match &failure {
            None => mm.push(format!(
                "reason: expected {}, but the root did not fail (status {status})",
                code.as_deref().unwrap_or("a failure")
            )),
            Some(f) => {
                if let Some(c) = code {
                    if f.code != c.as_str() {
                        mm.push(format!("reason: expected code {c}, got {} ({f})", f.code));
                    }
                }
                if let Some(m) = msg {
                    if !f.message.contains(m.as_str()) {
                        mm.push(format!(
                            "reason: expected message containing {m:?}, got {:?}",
                            f.message
                        ));
                    }
                }
                if let Some(n) = node {
                    if &*f.node_path != n.as_str() && !f.node_path.ends_with(&format!("/{n}")) {
                        mm.push(format!("reason: expected node {n}, got {}", f.node_path));
                    }
                }
            }
        }
    }
    if let Some(t) = expect.ticks {
        let actual = finished_at.unwrap_or(ticks_run);
        if t != actual {
            let how = if finished_at.is_some() {
                "finished on tick"
            } else {
                "still running after"
            };
            mm.push(format!("ticks: expected {t}, {how} {actual}"));
        }
    }
    if let Some(t) = &expect.trace {
        if *t != trace {
            let first = t
                .iter()
                .zip(&trace)
                .position(|(a, b)| a != b)
                .unwrap_or(t.len().min(trace.len()));
            mm.push(format!(
                "trace: expected {} ({} ticks), got {} ({} ticks); first difference at tick {}",
                fmt_trace(t),
                t.len(),
                fmt_trace(&trace),
                trace.len(),
                first + 1
            ));
        }
    }
    let nodes = tree.nodes();
    for (what, list, f) in [
        (
            "ticked",
            &expect.ticked,
            (|n: &NodeInfo| n.ticks) as fn(&NodeInfo) -> u64,
        ),
        ("halted", &expect.halted, |n: &NodeInfo| n.halts),
    ] {
        for (key, want) in list {
            match node_count(&nodes, key, f) {
                Some((got, _)) if got == *want => {}
                Some((got, by)) => mm.push(format!(
                    "{what} {key}: expected {want}, got {got} (by {by})"
                )),
                // A node the tree does not have was ticked (and halted) 0 times.
                None if *want == 0 => {}
                None => mm.push(format!(
                    "{what} {key}: expected {want}, but no node has this name or kind"
                )),
            }
        }
    }
    for (k, want) in &expect.blackboard {
        match tree.blackboard().get(k) {
            Some(got) if got.approx_eq(want) => {}
            None if want.is_null() => {}
            Some(got) => mm.push(format!("blackboard {k}: expected {want}, got {got}")),
            None => mm.push(format!(
                "blackboard {k}: expected {want}, but the key has no value"
            )),
        }
    }
    TestOutcome {
        file: path.to_path_buf(),
        errors: None,
        mismatches: mm,
        status,
        failure,
        ticks_run,
        finished_at,
        trace,
        warnings: Vec::new(),
    }
}
