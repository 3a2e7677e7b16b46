//! A small marked YAML tree and a typed reader that collects every problem with its location.
//!
//! `serde_yaml` stops at the first error and does not tell where a value was; world files
//! must report *every* problem as `file:line:col: message`. So the text is parsed with
//! `yaml-rust2`'s marked event API into a [`Node`] tree (each node knows its line and column),
//! and [`MapReader`] reads typed fields from it, pushing a located [`Issue`] for anything
//! missing, of the wrong type, out of range or unknown.

use std::cell::RefCell;
use std::collections::BTreeMap;

use yaml_rust2::parser::{Event, MarkedEventReceiver, Parser};
use yaml_rust2::scanner::{Marker, TScalarStyle};

/// A position in the source text, 1-based line and column.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Default)]
pub struct Pos {
    pub line: usize,
    pub col: usize,
}

impl Pos {
    fn from_marker(m: &Marker) -> Pos {
        // yaml-rust2 markers: 1-based line, 0-based column.
        Pos {
            line: m.line().max(1),
            col: m.col() + 1,
        }
    }
}

/// One node of the marked tree.
#[derive(Debug, Clone)]
pub struct Node {
    pub pos: Pos,
    pub kind: NodeKind,
}

#[derive(Debug, Clone)]
pub enum NodeKind {
    /// A scalar; `quoted` when it was written in quotes (never a number or a null then).
    Scalar {
        text: String,
        quoted: bool,
    },
    Seq(Vec<Node>),
    /// Key/value pairs in file order.
    Map(Vec<(Node, Node)>),
}

impl Node {
    /// `true` for `~`, `null` or an empty plain scalar.
    pub fn is_null(&self) -> bool {
        matches!(&self.kind, NodeKind::Scalar { text, quoted: false }
            if text.is_empty() || text == "~" || text == "null" || text == "Null" || text == "NULL")
    }

    /// Short description of the node's type for error messages.
    pub fn type_name(&self) -> &'static str {
        match &self.kind {
            NodeKind::Scalar { .. } if self.is_null() => "null",
            NodeKind::Scalar { .. } => "a scalar",
            NodeKind::Seq(_) => "a list",
            NodeKind::Map(_) => "a mapping",
        }
    }

    /// Scalar text, if the node is a scalar.
    pub fn scalar(&self) -> Option<&str> {
        match &self.kind {
            NodeKind::Scalar { text, .. } => Some(text),
            _ => None,
        }
    }
}

/// A YAML syntax error with its position.
#[derive(Debug, Clone)]
pub struct SyntaxError {
    pub pos: Pos,
    pub message: String,
}

/// Parses `text` (a single YAML document) into a marked tree. An empty document is `None`.
pub fn parse(text: &str) -> Result<Option<Node>, SyntaxError> {
    let mut builder = Builder::default();
    let mut parser = Parser::new_from_str(text);
    parser.load(&mut builder, false).map_err(|e| SyntaxError {
        pos: Pos::from_marker(e.marker()),
        message: e.info().to_string(),
    })?;
    if let Some(e) = builder.error {
        return Err(e);
    }
    Ok(builder.root)
}

enum Frame {
    Seq(Pos, Vec<Node>, usize),
    Map(Pos, Vec<(Node, Node)>, Option<Node>, usize),
}

#[derive(Default)]
struct Builder {
    stack: Vec<Frame>,
    root: Option<Node>,
    anchors: BTreeMap<usize, Node>,
    error: Option<SyntaxError>,
}

impl Builder {
    fn push_node(&mut self, node: Node, anchor: usize) {
        if anchor > 0 {
            self.anchors.insert(anchor, node.clone());
        }
        match self.stack.last_mut() {
            None => {
                if self.root.is_none() {
                    self.root = Some(node);
                }
            }
            Some(Frame::Seq(_, items, _)) => items.push(node),
            Some(Frame::Map(_, pairs, key, _)) => match key.take() {
                None => *key = Some(node),
                Some(k) => pairs.push((k, node)),
            },
        }
    }
}

impl MarkedEventReceiver for Builder {
    fn on_event(&mut self, ev: Event, mark: Marker) {
        let pos = Pos::from_marker(&mark);
        match ev {
            Event::Scalar(text, style, anchor, _tag) => {
                let quoted = !matches!(style, TScalarStyle::Plain);
                self.push_node(
                    Node {
                        pos,
                        kind: NodeKind::Scalar { text, quoted },
                    },
                    anchor,
                );
            }
            Event::SequenceStart(anchor, _) => self.stack.push(Frame::Seq(pos, Vec::new(), anchor)),
            Event::SequenceEnd => {
                if let Some(Frame::Seq(p, items, anchor)) = self.stack.pop() {
                    self.push_node(
                        Node {
                            pos: p,
                            kind: NodeKind::Seq(items),
                        },
                        anchor,
                    );
                }
            }
            Event::MappingStart(anchor, _) => {
                self.stack.push(Frame::Map(pos, Vec::new(), None, anchor))
            }
            Event::MappingEnd => {
                if let Some(Frame::Map(p, pairs, _, anchor)) = self.stack.pop() {
                    self.push_node(
                        Node {
                            pos: p,
                            kind: NodeKind::Map(pairs),
                        },
                        anchor,
                    );
                }
            }
            Event::Alias(id) => match self.anchors.get(&id) {
                Some(n) => {
                    let mut n = n.clone();
                    n.pos = pos;
                    self.push_node(n, 0);
                }
                None => {
                    if self.error.is_none() {
                        self.error = Some(SyntaxError {
                            pos,
                            message: "alias to an unknown anchor".into(),
                        });
                    }
                }
            },
            _ => {}
        }
    }
}

/// One located problem.
#[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord)]
pub struct Issue {
    pub pos: Pos,
    pub message: String,
}

/// Collects issues while a tree is read. Shared by reference by every reader.
#[derive(Debug, Default)]
pub struct Issues(RefCell<Vec<Issue>>);

impl Issues {
    pub fn push(&self, pos: Pos, message: impl Into<String>) {
        self.0.borrow_mut().push(Issue {
            pos,
            message: message.into(),
        });
    }

    pub fn is_empty(&self) -> bool {
        self.0.borrow().is_empty()
    }

    pub fn len(&self) -> usize {
        self.0.borrow().len()
    }

    /// Every issue, sorted by position (stable for equal positions).
    pub fn into_sorted(self) -> Vec<Issue> {
        let mut v = self.0.into_inner();
        v.sort_by_key(|i| i.pos);
        v
    }
}

/// An inclusive numeric range with the unit used in messages.
#[derive(Debug, Clone, Copy)]
pub struct Range {
    pub min: f64,
    pub max: f64,
    pub unit: &'static str,
}

/// `min..=max` in `unit` (may be empty for dimensionless values).
pub const fn range(min: f64, max: f64, unit: &'static str) -> Range {
    Range { min, max, unit }
}

impl Range {
    fn describe(&self) -> String {
        let u = if self.unit.is_empty() {
            String::new()
        } else {
            format!(" {}", self.unit)
        };
        format!("{}..{}{}", fmt_num(self.min), fmt_num(self.max), u)
    }
}

fn fmt_num(v: f64) -> String {
    if v.fract() == 0.0 && v.abs() < 1e15 {
        format!("{}", v as i64)
    } else {
        format!("{v}")
    }
}

/// Reads a scalar as a finite number, pushing an issue otherwise.
pub fn number(node: &Node, what: &str, issues: &Issues) -> Option<f64> {
    match &node.kind {
        NodeKind::Scalar {
            text,
            quoted: false,
        } => match text.trim().parse::<f64>() {
            Ok(v) if v.is_finite() => Some(v),
            _ => {
                issues.push(node.pos, format!("{what}: expected a number, got {text:?}"));
                None
            }
        },
        _ => {
            issues.push(
                node.pos,
                format!("{what}: expected a number, got {}", node.type_name()),
            );
            None
        }
    }
}

/// Reads a number and checks it against `r`.
pub fn number_in(node: &Node, what: &str, r: Range, issues: &Issues) -> Option<f64> {
    let v = number(node, what, issues)?;
    if v < r.min || v > r.max {
        issues.push(
            node.pos,
            format!(
                "{what} = {} is outside the allowed range {}",
                fmt_num(v),
                r.describe()
            ),
        );
        return None;
    }
    Some(v)
}

/// Reads a fixed-length list of numbers, each checked against `r`.
pub fn vector<const N: usize>(
    node: &Node,
    what: &str,
    r: Range,
    issues: &Issues,
) -> Option<[f64; N]> {
    match &node.kind {
        NodeKind::Seq(items) if items.len() == N => {
            let mut out = [0.0; N];
            let mut ok = true;
            for (i, item) in items.iter().enumerate() {
                match number_in(item, &format!("{what}[{i}]"), r, issues) {
                    Some(v) => out[i] = v,
                    None => ok = false,
                }
            }
            ok.then_some(out)
        }
        NodeKind::Seq(items) => {
            issues.push(
                node.pos,
                format!(
                    "{what}: expected a list of {N} numbers, got {}",
                    items.len()
                ),
            );
            None
        }
        _ => {
            issues.push(
                node.pos,
                format!(
                    "{what}: expected a list of {N} numbers, got {}",
                    node.type_name()
                ),
            );
            None
        }
    }
}

/// Reads a mapping's fields by name, remembering which ones were used so that
/// [`MapReader::finish`] can report unknown (misspelt) keys.
pub struct MapReader<'a> {
    pub pos: Pos,
    /// Dotted path for messages, e.g. `chain.path`.
    pub path: String,
    pairs: &'a [(Node, Node)],
    used: RefCell<Vec<bool>>,
    known: RefCell<Vec<&'static str>>,
    pub issues: &'a Issues,
}

impl<'a> MapReader<'a> {
    /// A reader over `node`, or an issue if it is not a mapping.
    pub fn new(node: &'a Node, path: &str, issues: &'a Issues) -> Option<MapReader<'a>> {
        match &node.kind {
            NodeKind::Map(pairs) => {
                let mut seen: BTreeMap<&str, Pos> = BTreeMap::new();
                for (k, _) in pairs {
                    match k.scalar() {
                        Some(name) => {
                            if let Some(first) = seen.insert(name, k.pos) {
                                issues.push(
                                    k.pos,
                                    format!(
                                        "{}: key `{name}` appears twice (first at line {})",
                                        display_path(path),
                                        first.line
                                    ),
                                );
                            }
                        }
                        None => issues.push(
                            k.pos,
                            format!("{}: keys must be plain names", display_path(path)),
                        ),
                    }
                }
                Some(MapReader {
                    pos: node.pos,
                    path: path.to_string(),
                    pairs,
                    used: RefCell::new(vec![false; pairs.len()]),
                    known: RefCell::new(Vec::new()),
                    issues,
                })
            }
            _ => {
                issues.push(
                    node.pos,
                    format!(
                        "{}: expected a mapping, got {}",
                        display_path(path),
                        node.type_name()
                    ),
                );
                None
            }
        }
    }

    /// Full dotted name of a field.
    pub fn field_path(&self, key: &str) -> String {
        if self.path.is_empty() {
            key.to_string()
        } else {
            format!("{}.{key}", self.path)
        }
    }

    /// The value of `key`, if present and not null.
    pub fn get(&self, key: &'static str) -> Option<&'a Node> {
        self.known.borrow_mut().push(key);
        let idx = self
            .pairs
            .iter()
            .position(|(k, _)| k.scalar() == Some(key))?;
        self.used.borrow_mut()[idx] = true;
        let v = &self.pairs[idx].1;
        (!v.is_null()).then_some(v)
    }

    /// The value of `key` without marking it used or known (for locating messages).
    pub fn get_untracked(&self, key: &str) -> Option<&'a Node> {
        self.pairs
            .iter()
            .find(|(k, _)| k.scalar() == Some(key))
            .map(|(_, v)| v)
    }

    /// `true` when the key is present (even if null).
    pub fn has(&self, key: &str) -> bool {
        self.pairs.iter().any(|(k, _)| k.scalar() == Some(key))
    }

    /// A required value: pushes "missing" at the mapping's position when absent.
    pub fn req(&self, key: &'static str) -> Option<&'a Node> {
        let v = self.get(key);
        if v.is_none() {
            self.issues.push(
                self.pos,
                format!("{}: missing required key `{key}`", display_path(&self.path)),
            );
        }
        v
    }

    pub fn f64_req(&self, key: &'static str, r: Range) -> Option<f64> {
        self.req(key)
            .and_then(|n| number_in(n, &self.field_path(key), r, self.issues))
    }

    /// Optional number with a default; a bad value pushes an issue and gives the default
    /// (so reading continues and further problems are found too).
    pub fn f64_or(&self, key: &'static str, default: f64, r: Range) -> f64 {
        self.get(key)
            .and_then(|n| number_in(n, &self.field_path(key), r, self.issues))
            .unwrap_or(default)
    }

    pub fn f64_opt(&self, key: &'static str, r: Range) -> Option<f64> {
        self.get(key)
            .and_then(|n| number_in(n, &self.field_path(key), r, self.issues))
    }

    /// Non-negative integer in `min..=max`.
    pub fn u64_or(&self, key: &'static str, default: u64, min: u64, max: u64) -> u64 {
        self.u64_opt(key, min, max).unwrap_or(default)
    }

    pub fn u64_opt(&self, key: &'static str, min: u64, max: u64) -> Option<u64> {
        let n = self.get(key)?;
        let what = self.field_path(key);
        match n.scalar().map(|s| s.trim().parse::<u64>()) {
            Some(Ok(v)) if (min..=max).contains(&v) => Some(v),
            Some(Ok(v)) => {
                self.issues.push(
                    n.pos,
                    format!("{what} = {v} is outside the allowed range {min}..{max}"),
                );
                None
            }
            _ => {
                let got = n.scalar().map(|s| format!("{s:?}"));
                self.issues.push(
                    n.pos,
                    format!(
                        "{what}: expected an integer in {min}..{max}, got {}",
                        got.unwrap_or_else(|| n.type_name().to_string())
                    ),
                );
                None
            }
        }
    }

    pub fn bool_or(&self, key: &'static str, default: bool) -> bool {
        let Some(n) = self.get(key) else {
            return default;
        };
        match n.scalar() {
            Some("true") | Some("True") | Some("yes") => true,
            Some("false") | Some("False") | Some("no") => false,
            _ => {
                self.issues.push(
                    n.pos,
                    format!("{}: expected true or false", self.field_path(key)),
                );
                default
            }
        }
    }

    pub fn str_opt(&self, key: &'static str) -> Option<&'a str> {
        let n = self.get(key)?;
        match &n.kind {
            NodeKind::Scalar { text, .. } => Some(text.as_str()),
            _ => {
                self.issues.push(
                    n.pos,
                    format!(
                        "{}: expected text, got {}",
                        self.field_path(key),
                        n.type_name()
                    ),
                );
                None
            }
        }
    }

    /// One of `choices`; pushes an issue listing them otherwise.
    pub fn choice(
        &self,
        key: &'static str,
        choices: &[&'static str],
    ) -> Option<(&'static str, Pos)> {
        let n = self.get(key)?;
        let text = n.scalar().unwrap_or("");
        match choices.iter().find(|c| **c == text) {
            Some(c) => Some((c, n.pos)),
            None => {
                self.issues.push(
                    n.pos,
                    format!(
                        "{}: unknown value {text:?} (expected one of: {})",
                        self.field_path(key),
                        choices.join(", ")
                    ),
                );
                None
            }
        }
    }

    pub fn vec_req<const N: usize>(&self, key: &'static str, r: Range) -> Option<[f64; N]> {
        self.req(key)
            .and_then(|n| vector::<N>(n, &self.field_path(key), r, self.issues))
    }

    pub fn vec_or<const N: usize>(
        &self,
        key: &'static str,
        default: [f64; N],
        r: Range,
    ) -> [f64; N] {
        self.vec_opt(key, r).unwrap_or(default)
    }

    pub fn vec_opt<const N: usize>(&self, key: &'static str, r: Range) -> Option<[f64; N]> {
        self.get(key)
            .and_then(|n| vector::<N>(n, &self.field_path(key), r, self.issues))
    }

    /// A nested mapping, if present.
    pub fn map(&self, key: &'static str) -> Option<MapReader<'a>> {
        let n = self.get(key)?;
        MapReader::new(n, &self.field_path(key), self.issues)
    }

    /// The items of a list, if present (an issue when it is not a list).
    pub fn seq(&self, key: &'static str) -> Option<&'a [Node]> {
        let n = self.get(key)?;
        match &n.kind {
            NodeKind::Seq(items) => Some(items),
            _ => {
                self.issues.push(
                    n.pos,
                    format!(
                        "{}: expected a list, got {}",
                        self.field_path(key),
                        n.type_name()
                    ),
                );
                None
            }
        }
    }

    /// Pushes an issue for every key that no getter asked for.
    pub fn finish(self) {
        let used = self.used.borrow();
        let mut known = self.known.borrow().clone();
        known.sort_unstable();
        known.dedup();
        for (i, (k, _)) in self.pairs.iter().enumerate() {
            if used[i] {
                continue;
            }
            if let Some(name) = k.scalar() {
                if known.contains(&name) {
                    continue; // asked for, but null
                }
                let hint = closest(name, &known)
                    .map(|c| format!(" (did you mean `{c}`?)"))
                    .unwrap_or_default();
                self.issues.push(
                    k.pos,
                    format!(
                        "{}: unknown key `{name}`{hint}; known keys: {}",
                        display_path(&self.path),
                        known.join(", ")
                    ),
                );
            }
        }
    }
}

fn display_path(path: &str) -> &str {
    if path.is_empty() {
        "world"
    } else {
        path
    }
}

/// The known name closest to `name` by edit distance, if it is close enough to be a typo.
fn closest<'k>(name: &str, known: &[&'k str]) -> Option<&'k str> {
    known
        .iter()
        .map(|k| (edit_distance(name, k), *k))
        .filter(|(d, k)| *d <= 2.max(k.len() / 4))
        .min_by_key(|(d, _)| *d)
        .map(|(_, k)| k)
}

fn edit_distance(a: &str, b: &str) -> usize {
    let a: Vec<char> = a.chars().collect();
    let b: Vec<char> = b.chars().collect();
    let mut prev: Vec<usize> = (0..=b.len()).collect();
    for i in 1..=a.len() {
        let mut cur = vec![i; b.len() + 1];
        for j in 1..=b.len() {
            let cost = usize::from(a[i - 1] != b[j - 1]);
            cur[j] = (prev[j] + 1).min(cur[j - 1] + 1).min(prev[j - 1] + cost);
        }
        prev = cur;
    }
    prev[b.len()]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn positions_are_one_based_and_point_at_the_value() {
        let root = parse("a: 1\nb:\n  c: [1, 2]\n").unwrap().unwrap();
        let NodeKind::Map(pairs) = &root.kind else {
            panic!("not a map")
        };
        assert_eq!(pairs[0].1.pos, Pos { line: 1, col: 4 });
        let NodeKind::Map(inner) = &pairs[1].1.kind else {
            panic!("not a map")
        };
        assert_eq!(inner[0].0.pos, Pos { line: 3, col: 3 });
        let NodeKind::Seq(items) = &inner[0].1.kind else {
            panic!("not a seq")
        };
        assert_eq!(items[1].pos, Pos { line: 3, col: 10 });
    }

    #[test]
    fn reader_reports_every_problem() {
        let root = parse("depth_m: -3\ntilt: x\nlinks: 2.5\ndeptj: 1\n")
            .unwrap()
            .unwrap();
        let issues = Issues::default();
        let m = MapReader::new(&root, "", &issues).unwrap();
        assert!(m.f64_req("depth_m", range(0.5, 100.0, "m")).is_none());
        assert!(m.f64_opt("tilt", range(0.0, 90.0, "deg")).is_none());
        assert!(m.u64_opt("links", 1, 10).is_none());
        assert!(m.f64_opt("missing", range(0.0, 1.0, "")).is_none());
        m.finish();
        let v = issues.into_sorted();
        assert_eq!(v.len(), 4, "{v:?}");
        assert!(v[0].message.contains("0.5..100 m"), "{}", v[0].message);
        assert_eq!(v[1].pos.line, 2);
        assert!(v[3].message.contains("unknown key `deptj`"));
    }

    #[test]
    fn syntax_errors_are_located() {
        let e = parse("a: [1, 2\nb: 3\n").unwrap_err();
        assert!(e.pos.line >= 1);
        assert!(!e.message.is_empty());
    }

    #[test]
    fn aliases_resolve() {
        let root = parse("a: &x [1, 2]\nb: *x\n").unwrap().unwrap();
        let issues = Issues::default();
        let m = MapReader::new(&root, "", &issues).unwrap();
        assert_eq!(m.vec_req::<2>("b", range(0.0, 5.0, "")), Some([1.0, 2.0]));
    }
}
