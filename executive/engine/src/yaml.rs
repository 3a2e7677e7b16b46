//! A YAML document as a tree whose every node and key knows its line and column.
//!
//! Built from `yaml-rust2`'s event parser. Plain scalars are typed by the YAML 1.2 core schema
//! (null, bool, int, float, else string); quoted scalars are strings. Aliases are expanded
//! (bounded, so an alias bomb is an error, not an out-of-memory). Nesting is limited to
//! [`MAX_DEPTH`] so that later recursive passes cannot overflow the stack.

use std::collections::HashMap;
use std::sync::Arc;

use yaml_rust2::parser::{Event, Parser};
use yaml_rust2::scanner::{Marker, TScalarStyle};

use crate::diag::{Diagnostic, Span};
use crate::value::Value;

/// Deepest nesting of sequences and maps accepted.
pub const MAX_DEPTH: usize = 128;
/// Most nodes a document may expand to (after aliases).
pub const MAX_NODES: usize = 1_000_000;

#[derive(Clone, Debug, PartialEq)]
pub enum YValue {
    Null,
    Bool(bool),
    Int(i64),
    Float(f64),
    /// The text and whether it was quoted (quoted text is never a blackboard reference
    /// shorthand like a bare key, but `"{key}"` still is a reference).
    Str(String, bool),
    Seq(Vec<YNode>),
    Map(Vec<(YKey, YNode)>),
}

#[derive(Clone, Debug, PartialEq)]
pub struct YKey {
    pub name: String,
    pub span: Span,
}

#[derive(Clone, Debug, PartialEq)]
pub struct YNode {
    pub value: YValue,
    pub span: Span,
}

impl YNode {
    pub fn as_str(&self) -> Option<&str> {
        match &self.value {
            YValue::Str(s, _) => Some(s),
            _ => None,
        }
    }
    pub fn as_map(&self) -> Option<&[(YKey, YNode)]> {
        match &self.value {
            YValue::Map(m) => Some(m),
            _ => None,
        }
    }
    pub fn as_seq(&self) -> Option<&[YNode]> {
        match &self.value {
            YValue::Seq(s) => Some(s),
            _ => None,
        }
    }
    pub fn is_null(&self) -> bool {
        matches!(self.value, YValue::Null)
    }
    /// A short description for error messages: `a map`, `the string "x"`, `the number 3`.
    pub fn describe(&self) -> String {
        match &self.value {
            YValue::Null => "null".into(),
            YValue::Bool(b) => format!("the bool {b}"),
            YValue::Int(i) => format!("the integer {i}"),
            YValue::Float(x) => format!("the number {}", Value::Float(*x)),
            YValue::Str(s, _) if s.chars().count() > 40 => {
                let head: String = s.chars().take(37).collect();
                format!("the string {:?}", head + "...")
            }
            YValue::Str(s, _) => format!("the string {s:?}"),
            YValue::Seq(_) => "a list".into(),
            YValue::Map(_) => "a map".into(),
        }
    }
    /// Looks a key up in a map node.
    pub fn get(&self, key: &str) -> Option<&YNode> {
        self.as_map()?
            .iter()
            .find(|(k, _)| k.name == key)
            .map(|(_, v)| v)
    }
    /// The value without positions.
    pub fn to_value(&self) -> Value {
        match &self.value {
            YValue::Null => Value::Null,
            YValue::Bool(b) => Value::Bool(*b),
            YValue::Int(i) => Value::Int(*i),
            YValue::Float(x) => Value::Float(*x),
            YValue::Str(s, _) => Value::String(s.clone()),
            YValue::Seq(s) => Value::List(s.iter().map(YNode::to_value).collect()),
            YValue::Map(m) => Value::Map(
                m.iter()
                    .map(|(k, v)| (k.name.clone(), v.to_value()))
                    .collect(),
            ),
        }
    }
}

/// The type the core schema gives a plain scalar.
#[derive(Debug, PartialEq)]
pub enum Scalar {
    Null,
    Bool(bool),
    Int(i64),
    Float(f64),
    Str,
}

/// Types a plain (unquoted) scalar by the YAML 1.2 core schema.
pub fn resolve_plain(s: &str) -> Scalar {
    match s {
        "" | "~" | "null" | "Null" | "NULL" => return Scalar::Null,
        "true" | "True" | "TRUE" => return Scalar::Bool(true),
        "false" | "False" | "FALSE" => return Scalar::Bool(false),
        ".inf" | ".Inf" | ".INF" | "+.inf" | "+.Inf" | "+.INF" => {
            return Scalar::Float(f64::INFINITY)
        }
        "-.inf" | "-.Inf" | "-.INF" => return Scalar::Float(f64::NEG_INFINITY),
        ".nan" | ".NaN" | ".NAN" => return Scalar::Float(f64::NAN),
        _ => {}
    }
    let bytes = s.as_bytes();
    let digits = |b: &[u8]| !b.is_empty() && b.iter().all(u8::is_ascii_digit);
    let unsigned = bytes
        .strip_prefix(b"-")
        .or_else(|| bytes.strip_prefix(b"+"));
    if digits(unsigned.unwrap_or(bytes)) {
        return match s.parse::<i64>() {
            Ok(i) => Scalar::Int(i),
            Err(_) => s.parse::<f64>().map_or(Scalar::Str, Scalar::Float),
        };
    }
    if let Some(hex) = s.strip_prefix("0x") {
        if !hex.is_empty() && hex.bytes().all(|b| b.is_ascii_hexdigit()) {
            return i64::from_str_radix(hex, 16).map_or(Scalar::Str, Scalar::Int);
        }
    }
    if let Some(oct) = s.strip_prefix("0o") {
        if !oct.is_empty() && oct.bytes().all(|b| (b'0'..=b'7').contains(&b)) {
            return i64::from_str_radix(oct, 8).map_or(Scalar::Str, Scalar::Int);
        }
    }
    if is_core_float(bytes) {
        if let Ok(x) = s.parse::<f64>() {
            return Scalar::Float(x);
        }
    }
    Scalar::Str
}

/// `[-+]? ( \. [0-9]+ | [0-9]+ ( \. [0-9]* )? ) ( [eE] [-+]? [0-9]+ )?`
fn is_core_float(b: &[u8]) -> bool {
    let mut i = 0;
    if i < b.len() && (b[i] == b'-' || b[i] == b'+') {
        i += 1;
    }
    let start = i;
    while i < b.len() && b[i].is_ascii_digit() {
        i += 1;
    }
    let int_digits = i - start;
    let mut frac_digits = 0;
    if i < b.len() && b[i] == b'.' {
        i += 1;
        let fs = i;
        while i < b.len() && b[i].is_ascii_digit() {
            i += 1;
        }
        frac_digits = i - fs;
    }
    if int_digits == 0 && frac_digits == 0 {
        return false;
    }
    if i < b.len() && (b[i] == b'e' || b[i] == b'E') {
        i += 1;
        if i < b.len() && (b[i] == b'-' || b[i] == b'+') {
            i += 1;
        }
        let es = i;
        while i < b.len() && b[i].is_ascii_digit() {
            i += 1;
        }
        if i == es {
            return false;
        }
    }
    i == b.len()
}

enum Frame {
    Seq {
        items: Vec<YNode>,
        span: Span,
        anchor: usize,
    },
    Map {
        entries: Vec<(YKey, YNode)>,
        key: Option<YKey>,
        span: Span,
        anchor: usize,
    },
}

struct Builder {
    file: Arc<str>,
    stack: Vec<Frame>,
    anchors: HashMap<usize, YNode>,
    root: Option<YNode>,
    nodes: usize,
}

fn span_of(file: &Arc<str>, m: &Marker) -> Span {
    Span::new(
        file,
        u32::try_from(m.line()).unwrap_or(u32::MAX).max(1),
        u32::try_from(m.col()).unwrap_or(u32::MAX - 1) + 1,
    )
}

fn count_nodes(n: &YNode) -> usize {
    // Iterative: nodes are nested at most MAX_DEPTH deep, but keep this cheap and safe.
    let mut stack = vec![n];
    let mut count = 0;
    while let Some(n) = stack.pop() {
        count += 1;
        match &n.value {
            YValue::Seq(s) => stack.extend(s.iter()),
            YValue::Map(m) => stack.extend(m.iter().map(|(_, v)| v)),
            _ => {}
        }
    }
    count
}

impl Builder {
    fn push_value(&mut self, node: YNode, anchor: usize) -> Result<(), Diagnostic> {
        if anchor != 0 {
            self.anchors.insert(anchor, node.clone());
        }
        match self.stack.last_mut() {
            None => {
                if self.root.is_some() {
                    return Err(Diagnostic::error(
                        &node.span,
                        "more than one YAML document in the file",
                    ));
                }
                self.root = Some(node);
            }
            Some(Frame::Seq { items, .. }) => items.push(node),
            Some(Frame::Map { entries, key, .. }) => match key.take() {
                None => {
                    let name = match &node.value {
                        YValue::Str(s, _) => s.clone(),
                        YValue::Int(i) => i.to_string(),
                        YValue::Float(x) => Value::Float(*x).to_string(),
                        YValue::Bool(b) => b.to_string(),
                        YValue::Null => "null".to_string(),
                        YValue::Seq(_) | YValue::Map(_) => {
                            return Err(Diagnostic::error(
                                &node.span,
                                "a map key must be a plain word, not a list or a map",
                            ))
                        }
                    };
                    if let Some((first, _)) = entries.iter().find(|(k, _)| k.name == name) {
                        return Err(Diagnostic::error(
                            &node.span,
                            format!(
                                "duplicate key '{name}' (first at line {}, column {})",
                                first.span.line, first.span.col
                            ),
                        ));
                    }
                    // A block map's start mark is after its first key: use the key's position.
                    if entries.is_empty() {
                        if let Some(Frame::Map { span, .. }) = self.stack.last_mut() {
                            if (node.span.line, node.span.col) < (span.line, span.col) {
                                *span = node.span.clone();
                            }
                        }
                    }
                    if let Some(Frame::Map { key, .. }) = self.stack.last_mut() {
                        *key = Some(YKey {
                            name,
                            span: node.span,
                        });
                    }
                }
                Some(k) => entries.push((k, node)),
            },
        }
        Ok(())
    }

    fn count(&mut self, n: usize, span: &Span) -> Result<(), Diagnostic> {
        self.nodes += n;
        if self.nodes > MAX_NODES {
            return Err(Diagnostic::error(
                span,
                format!("document expands to more than {MAX_NODES} nodes (alias bomb?)"),
            ));
        }
        Ok(())
    }

    fn event(&mut self, ev: Event, mark: Marker) -> Result<bool, Diagnostic> {
        let span = span_of(&self.file, &mark);
        match ev {
            Event::StreamStart | Event::DocumentStart | Event::DocumentEnd | Event::Nothing => {}
            Event::StreamEnd => return Ok(true),
            Event::Alias(id) => {
                let Some(node) = self.anchors.get(&id).cloned() else {
                    return Err(Diagnostic::error(&span, "alias to an unknown anchor"));
                };
                self.count(count_nodes(&node), &span)?;
                // The alias's own position is more useful in errors than the anchor's.
                let node = YNode {
                    value: node.value,
                    span,
                };
                self.push_value(node, 0)?;
            }
            Event::Scalar(text, style, anchor, tag) => {
                self.count(1, &span)?;
                let value = if let Some(tag) = tag {
                    match tag.suffix.as_str() {
                        "str" => YValue::Str(text, true),
                        "int" | "float" | "bool" | "null" => match resolve_plain(&text) {
                            Scalar::Int(i) if tag.suffix == "int" => YValue::Int(i),
                            Scalar::Int(i) if tag.suffix == "float" => YValue::Float(i as f64),
                            Scalar::Float(x) if tag.suffix == "float" => YValue::Float(x),
                            Scalar::Bool(b) if tag.suffix == "bool" => YValue::Bool(b),
                            Scalar::Null if tag.suffix == "null" => YValue::Null,
                            _ => {
                                return Err(Diagnostic::error(
                                    &span,
                                    format!("{text:?} is not a valid !!{}", tag.suffix),
                                ))
                            }
                        },
                        other => {
                            return Err(Diagnostic::error(
                                &span,
                                format!("unsupported YAML tag '!{other}'"),
                            ))
                        }
                    }
                } else if style == TScalarStyle::Plain {
                    match resolve_plain(&text) {
                        Scalar::Null => YValue::Null,
                        Scalar::Bool(b) => YValue::Bool(b),
                        Scalar::Int(i) => YValue::Int(i),
                        Scalar::Float(x) => YValue::Float(x),
                        Scalar::Str => YValue::Str(text, false),
                    }
                } else {
                    YValue::Str(text, true)
                };
                self.push_value(YNode { value, span }, anchor)?;
            }
            Event::SequenceStart(anchor, _) | Event::MappingStart(anchor, _) => {
                self.count(1, &span)?;
                if self.stack.len() >= MAX_DEPTH {
                    return Err(Diagnostic::error(
                        &span,
                        format!("nesting deeper than {MAX_DEPTH} levels"),
                    ));
                }
                if let Some(Frame::Map { key: None, .. }) = self.stack.last() {
                    return Err(Diagnostic::error(
                        &span,
                        "a map key must be a plain word, not a list or a map",
                    ));
                }
                self.stack.push(if matches!(ev, Event::SequenceStart(..)) {
                    Frame::Seq {
                        items: Vec::new(),
                        span,
                        anchor,
                    }
                } else {
                    Frame::Map {
                        entries: Vec::new(),
                        key: None,
                        span,
                        anchor,
                    }
                });
            }
            Event::SequenceEnd | Event::MappingEnd => {
                let (node, anchor) = match self.stack.pop() {
                    Some(Frame::Seq {
                        items,
                        span,
                        anchor,
                    }) => (
                        YNode {
                            value: YValue::Seq(items),
                            span,
                        },
                        anchor,
                    ),
                    Some(Frame::Map {
                        entries,
                        span,
                        anchor,
                        ..
                    }) => (
                        YNode {
                            value: YValue::Map(entries),
                            span,
                        },
                        anchor,
                    ),
                    None => return Err(Diagnostic::error(&span, "unbalanced YAML structure")),
                };
                self.push_value(node, anchor)?;
            }
        }
        Ok(false)
    }
}

/// Parses one YAML document. `Ok(None)` for an empty file. A syntax error stops the parse
/// (YAML cannot be resynchronised reliably), so it is reported alone.
pub fn parse_str(text: &str, file: &str) -> Result<Option<YNode>, Diagnostic> {
    let file: Arc<str> = Arc::from(file);
    parse_with(text, &file)
}

pub(crate) fn parse_with(text: &str, file: &Arc<str>) -> Result<Option<YNode>, Diagnostic> {
    let mut parser = Parser::new_from_str(text);
    let mut b = Builder {
        file: file.clone(),
        stack: Vec::new(),
        anchors: HashMap::new(),
        root: None,
        nodes: 0,
    };
    loop {
        match parser.next_token() {
            Ok((ev, mark)) => {
                if b.event(ev, mark)? {
                    break;
                }
            }
            Err(e) => {
                let span = span_of(file, e.marker());
                return Err(Diagnostic::error(
                    &span,
                    format!("YAML syntax: {}", e.info()),
                ));
            }
        }
    }
    Ok(b.root)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(t: &str) -> YNode {
        parse_str(t, "t.yaml").unwrap().unwrap()
    }

    #[test]
    fn core_schema_scalars() {
        assert_eq!(resolve_plain("~"), Scalar::Null);
        assert_eq!(resolve_plain("True"), Scalar::Bool(true));
        assert_eq!(resolve_plain("-12"), Scalar::Int(-12));
        assert_eq!(resolve_plain("0x1F"), Scalar::Int(31));
        assert_eq!(resolve_plain("1.5e3"), Scalar::Float(1500.0));
        assert_eq!(resolve_plain(".5"), Scalar::Float(0.5));
        assert_eq!(resolve_plain("1."), Scalar::Float(1.0));
        assert_eq!(resolve_plain("yes"), Scalar::Str);
        assert_eq!(resolve_plain("1.2.3"), Scalar::Str);
        assert_eq!(resolve_plain("e5"), Scalar::Str);
        assert_eq!(resolve_plain("-"), Scalar::Str);
        assert_eq!(resolve_plain("99999999999999999999"), Scalar::Float(1e20));
    }

    #[test]
    fn spans_point_at_keys_and_values() {
        let n = parse("a: 1\nmain:\n  Sequence:\n    children: [x, 'y']\n");
        let (k, v) = &n.as_map().unwrap()[1];
        assert_eq!((k.name.as_str(), k.span.line, k.span.col), ("main", 2, 1));
        assert_eq!((v.span.line, v.span.col), (3, 3));
        let seq = v.get("Sequence").unwrap().get("children").unwrap();
        let items = seq.as_seq().unwrap();
        assert_eq!((items[1].span.line, items[1].span.col), (4, 19));
        assert_eq!(items[1].value, YValue::Str("y".into(), true));
        assert_eq!(items[0].value, YValue::Str("x".into(), false));
    }

    #[test]
    fn duplicate_keys_and_syntax_errors_are_located() {
        let e = parse_str("a: 1\nb: 2\na: 3\n", "f.yaml").unwrap_err();
        assert_eq!((e.span.line, e.span.col), (3, 1));
        assert!(e.message.contains("duplicate key 'a'"), "{}", e.message);
        let e = parse_str("a: [1, 2\nb: 3\n", "f.yaml").unwrap_err();
        assert!(e.message.starts_with("YAML syntax"), "{}", e.message);
        assert_eq!(e.to_string().split(':').next(), Some("f.yaml"));
    }

    #[test]
    fn aliases_expand_and_bombs_are_refused() {
        let n = parse("a: &x [1, 2]\nb: *x\n");
        assert_eq!(
            n.get("b").unwrap().to_value(),
            Value::from_yaml_str("[1, 2]").unwrap()
        );
        let mut bomb = String::from("a0: &a0 [x, x, x, x, x, x, x, x, x, x]\n");
        for i in 1..8 {
            let p = i - 1;
            bomb.push_str(&format!(
                "a{i}: &a{i} [*a{p}, *a{p}, *a{p}, *a{p}, *a{p}, *a{p}, *a{p}, *a{p}, *a{p}, *a{p}]\n"
            ));
        }
        let e = parse_str(&bomb, "bomb.yaml").unwrap_err();
        assert!(e.message.contains("more than"), "{}", e.message);
    }

    #[test]
    fn deep_nesting_is_an_error_not_a_stack_overflow() {
        let deep = "[".repeat(100_000);
        assert!(parse_str(&deep, "d.yaml").is_err());
    }

    #[test]
    fn empty_document_and_tags() {
        assert_eq!(parse_str("", "e.yaml").unwrap(), None);
        assert_eq!(parse_str("# only a comment\n", "e.yaml").unwrap(), None);
        assert_eq!(parse("!!str 12").value, YValue::Str("12".into(), true));
        assert!(parse_str("!custom x", "e.yaml").is_err());
        assert!(parse_str("a: 1\n---\nb: 2\n", "e.yaml").is_err());
    }
}
