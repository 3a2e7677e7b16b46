//! Blackboard values: a small dynamic type with conversions to the typed ports.

use std::collections::BTreeMap;
use std::fmt;

use serde::{Deserialize, Serialize};

/// A blackboard or port value. Serialises to JSON naturally (untagged).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, Default)]
#[serde(untagged)]
pub enum Value {
    #[default]
    Null,
    Bool(bool),
    Int(i64),
    Float(f64),
    String(String),
    List(Vec<Value>),
    Map(BTreeMap<String, Value>),
}

impl Value {
    /// `null`, `bool`, `int`, `float`, `string`, `list` or `map`.
    pub fn type_name(&self) -> &'static str {
        match self {
            Value::Null => "null",
            Value::Bool(_) => "bool",
            Value::Int(_) => "int",
            Value::Float(_) => "float",
            Value::String(_) => "string",
            Value::List(_) => "list",
            Value::Map(_) => "map",
        }
    }

    pub fn is_null(&self) -> bool {
        matches!(self, Value::Null)
    }

    /// Ints and floats as `f64`.
    pub fn as_f64(&self) -> Option<f64> {
        match self {
            Value::Int(i) => Some(*i as f64),
            Value::Float(x) => Some(*x),
            _ => None,
        }
    }

    /// Ints, and floats with an integral value that fits.
    pub fn as_i64(&self) -> Option<i64> {
        match self {
            Value::Int(i) => Some(*i),
            Value::Float(x) if x.fract() == 0.0 && x.abs() < 9.0e15 => Some(*x as i64),
            _ => None,
        }
    }

    pub fn as_bool(&self) -> Option<bool> {
        match self {
            Value::Bool(b) => Some(*b),
            _ => None,
        }
    }

    pub fn as_str(&self) -> Option<&str> {
        match self {
            Value::String(s) => Some(s),
            _ => None,
        }
    }

    pub fn as_list(&self) -> Option<&[Value]> {
        match self {
            Value::List(l) => Some(l),
            _ => None,
        }
    }

    pub fn as_map(&self) -> Option<&BTreeMap<String, Value>> {
        match self {
            Value::Map(m) => Some(m),
            _ => None,
        }
    }

    /// Equality where `1 == 1.0` and floats compare with a relative tolerance of 1e-9
    /// (used by test expectations, not by `CheckBlackboard`).
    pub fn approx_eq(&self, other: &Value) -> bool {
        match (self, other) {
            (Value::List(a), Value::List(b)) => {
                a.len() == b.len() && a.iter().zip(b).all(|(x, y)| x.approx_eq(y))
            }
            (Value::Map(a), Value::Map(b)) => {
                a.len() == b.len()
                    && a.iter()
                        .zip(b)
                        .all(|((ka, va), (kb, vb))| ka == kb && va.approx_eq(vb))
            }
            _ => match (self.as_f64(), other.as_f64()) {
                (Some(x), Some(y)) => {
                    x == y || (x - y).abs() <= 1e-9 * x.abs().max(y.abs()).max(1.0)
                }
                _ => self == other,
            },
        }
    }

    /// Equality where ints and floats compare by value (`1 == 1.0`); otherwise structural.
    pub fn loose_eq(&self, other: &Value) -> bool {
        match (self, other) {
            (Value::Int(a), Value::Int(b)) => a == b,
            (Value::List(a), Value::List(b)) => {
                a.len() == b.len() && a.iter().zip(b).all(|(x, y)| x.loose_eq(y))
            }
            (Value::Map(a), Value::Map(b)) => {
                a.len() == b.len()
                    && a.iter()
                        .zip(b)
                        .all(|((ka, va), (kb, vb))| ka == kb && va.loose_eq(vb))
            }
            _ => match (self.as_f64(), other.as_f64()) {
                (Some(x), Some(y)) => x == y,
                _ => self == other,
            },
        }
    }

    /// Parses YAML text (a scalar, `[1, 2]`, `{a: 1}`, ...) as used by `--set KEY=VALUE`.
    pub fn from_yaml_str(text: &str) -> Result<Value, String> {
        let doc = crate::yaml::parse_str(text, "<value>").map_err(|d| d.message)?;
        Ok(match doc {
            Some(node) => node.to_value(),
            None => Value::Null,
        })
    }
}

/// Parses `KEY=VALUE` (VALUE as YAML; an empty VALUE is `null`), as given to `--set`.
pub fn parse_set(arg: &str) -> Result<(String, Value), String> {
    let Some((key, value)) = arg.split_once('=') else {
        return Err(format!("--set {arg:?}: expected KEY=VALUE"));
    };
    let key = key.trim();
    if !crate::ports::is_key_name(key) {
        return Err(format!(
            "--set {arg:?}: {key:?} is not a blackboard key (letters, digits, _ . / -)"
        ));
    }
    let v = Value::from_yaml_str(value).map_err(|e| format!("--set {arg:?}: {e}"))?;
    Ok((key.to_string(), v))
}

impl From<bool> for Value {
    fn from(b: bool) -> Self {
        Value::Bool(b)
    }
}
impl From<i64> for Value {
    fn from(i: i64) -> Self {
        Value::Int(i)
    }
}
impl From<i32> for Value {
    fn from(i: i32) -> Self {
        Value::Int(i as i64)
    }
}
impl From<u32> for Value {
    fn from(i: u32) -> Self {
        Value::Int(i as i64)
    }
}
impl From<f64> for Value {
    fn from(x: f64) -> Self {
        Value::Float(x)
    }
}
impl From<&str> for Value {
    fn from(s: &str) -> Self {
        Value::String(s.to_string())
    }
}
impl From<String> for Value {
    fn from(s: String) -> Self {
        Value::String(s)
    }
}
impl From<Vec<Value>> for Value {
    fn from(l: Vec<Value>) -> Self {
        Value::List(l)
    }
}
impl From<BTreeMap<String, Value>> for Value {
    fn from(m: BTreeMap<String, Value>) -> Self {
        Value::Map(m)
    }
}
impl<const N: usize> From<Vec<[f64; N]>> for Value {
    fn from(points: Vec<[f64; N]>) -> Self {
        Value::List(
            points
                .into_iter()
                .map(|p| Value::List(p.iter().map(|x| Value::Float(*x)).collect()))
                .collect(),
        )
    }
}
impl From<Vec<f64>> for Value {
    fn from(l: Vec<f64>) -> Self {
        Value::List(l.into_iter().map(Value::Float).collect())
    }
}
impl<T: Into<Value>> From<Option<T>> for Value {
    fn from(o: Option<T>) -> Self {
        o.map_or(Value::Null, Into::into)
    }
}

/// Conversion from a [`Value`] to the Rust type of a typed port (`ctx.input::<f64>(..)`).
pub trait FromValue: Sized {
    /// Error text says what was expected and what was found.
    fn from_value(v: &Value) -> Result<Self, String>;
}

fn expected(what: &str, v: &Value) -> String {
    format!("expected {what}, got {} {v}", v.type_name())
}

impl FromValue for f64 {
    fn from_value(v: &Value) -> Result<Self, String> {
        v.as_f64().ok_or_else(|| expected("a number", v))
    }
}
impl FromValue for i64 {
    fn from_value(v: &Value) -> Result<Self, String> {
        v.as_i64().ok_or_else(|| expected("an integer", v))
    }
}
impl FromValue for u64 {
    fn from_value(v: &Value) -> Result<Self, String> {
        match v.as_i64() {
            Some(i) if i >= 0 => Ok(i as u64),
            _ => Err(expected("a non-negative integer", v)),
        }
    }
}
impl FromValue for bool {
    fn from_value(v: &Value) -> Result<Self, String> {
        v.as_bool().ok_or_else(|| expected("true or false", v))
    }
}
impl FromValue for String {
    /// Strings, and scalars (numbers, bools) as their text.
    fn from_value(v: &Value) -> Result<Self, String> {
        match v {
            Value::String(s) => Ok(s.clone()),
            Value::Int(_) | Value::Float(_) | Value::Bool(_) => Ok(v.to_string()),
            _ => Err(expected("a string", v)),
        }
    }
}
impl FromValue for Value {
    fn from_value(v: &Value) -> Result<Self, String> {
        Ok(v.clone())
    }
}
impl FromValue for Vec<f64> {
    fn from_value(v: &Value) -> Result<Self, String> {
        let l = v
            .as_list()
            .ok_or_else(|| expected("a list of numbers", v))?;
        l.iter()
            .map(|x| x.as_f64().ok_or_else(|| expected("a list of numbers", v)))
            .collect()
    }
}
impl<const N: usize> FromValue for Vec<[f64; N]> {
    /// A list of points `[[x, y], ...]` (N = 2) or `[[x, y, z], ...]` (N = 3).
    fn from_value(v: &Value) -> Result<Self, String> {
        let what = || {
            format!(
                "a list of [{}] points",
                ["x", "y", "z"][..N.min(3)].join(", ")
            )
        };
        let l = v.as_list().ok_or_else(|| expected(&what(), v))?;
        let mut out = Vec::with_capacity(l.len());
        for p in l {
            let coords = p.as_list().ok_or_else(|| expected(&what(), v))?;
            if coords.len() != N {
                return Err(format!(
                    "expected {}, got a point with {} coordinates: {p}",
                    what(),
                    coords.len()
                ));
            }
            let mut arr = [0.0; N];
            for (a, c) in arr.iter_mut().zip(coords) {
                *a = c.as_f64().ok_or_else(|| expected(&what(), v))?;
                if !a.is_finite() {
                    return Err(format!("point coordinates must be finite, got {p}"));
                }
            }
            out.push(arr);
        }
        Ok(out)
    }
}

/// Comparison operators of `CheckBlackboard` and `Precondition` conditions.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum CmpOp {
    Eq,
    Ne,
    Lt,
    Le,
    Gt,
    Ge,
}

impl CmpOp {
    /// Every operator as written: `==`, `!=`, `<`, `<=`, `>`, `>=`.
    pub const NAMES: &'static [&'static str] = &["==", "!=", "<", "<=", ">", ">="];

    pub fn parse(s: &str) -> Option<CmpOp> {
        Some(match s.trim() {
            "==" | "=" => CmpOp::Eq,
            "!=" => CmpOp::Ne,
            "<" => CmpOp::Lt,
            "<=" => CmpOp::Le,
            ">" => CmpOp::Gt,
            ">=" => CmpOp::Ge,
            _ => return None,
        })
    }

    pub fn as_str(self) -> &'static str {
        match self {
            CmpOp::Eq => "==",
            CmpOp::Ne => "!=",
            CmpOp::Lt => "<",
            CmpOp::Le => "<=",
            CmpOp::Gt => ">",
            CmpOp::Ge => ">=",
        }
    }
}

/// `lhs op rhs`. Numbers compare by value (int with float too), strings lexicographically;
/// `==`/`!=` work on any pair (different types are unequal). Ordering two values of
/// incomparable types is an error.
pub fn compare(lhs: &Value, op: CmpOp, rhs: &Value) -> Result<bool, String> {
    use std::cmp::Ordering;
    let ord: Option<Ordering> = match (lhs, rhs) {
        (Value::Int(a), Value::Int(b)) => Some(a.cmp(b)),
        (Value::String(a), Value::String(b)) => Some(a.cmp(b)),
        _ => match (lhs.as_f64(), rhs.as_f64()) {
            (Some(a), Some(b)) => a.partial_cmp(&b),
            _ => None,
        },
    };
    match op {
        CmpOp::Eq => Ok(lhs.loose_eq(rhs)),
        CmpOp::Ne => Ok(!lhs.loose_eq(rhs)),
        _ => {
            let Some(o) = ord else {
                return Err(format!(
                    "cannot order {} {lhs} and {} {rhs} with {}",
                    lhs.type_name(),
                    rhs.type_name(),
                    op.as_str()
                ));
            };
            Ok(match op {
                CmpOp::Lt => o == Ordering::Less,
                CmpOp::Le => o != Ordering::Greater,
                CmpOp::Gt => o == Ordering::Greater,
                CmpOp::Ge => o != Ordering::Less,
                CmpOp::Eq | CmpOp::Ne => false,
            })
        }
    }
}

fn write_float(f: &mut fmt::Formatter<'_>, x: f64) -> fmt::Result {
    if x.is_nan() {
        f.write_str(".nan")
    } else if x.is_infinite() {
        f.write_str(if x > 0.0 { ".inf" } else { "-.inf" })
    } else {
        // Debug prints the shortest representation that round-trips, always with a '.' or 'e'.
        write!(f, "{x:?}")
    }
}

fn write_str_literal(f: &mut fmt::Formatter<'_>, s: &str) -> fmt::Result {
    let plain_ok = !s.is_empty()
        && s.chars().all(|c| {
            c.is_alphanumeric() || matches!(c, '_' | '-' | '.' | '/' | '+' | '(' | ')' | ' ')
        })
        && !s.starts_with([' ', '-', '.'])
        && !s.ends_with(' ')
        && matches!(crate::yaml::resolve_plain(s), crate::yaml::Scalar::Str);
    if plain_ok {
        f.write_str(s)
    } else {
        // JSON string syntax is valid YAML double-quoted syntax.
        match serde_json::to_string(s) {
            Ok(q) => f.write_str(&q),
            Err(_) => write!(f, "{s:?}"),
        }
    }
}

/// Flow-style YAML: `null`, `true`, `3`, `2.5`, `text`, `"{key}"`, `[1, 2]`, `{a: 1}`.
impl fmt::Display for Value {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Value::Null => f.write_str("null"),
            Value::Bool(b) => write!(f, "{b}"),
            Value::Int(i) => write!(f, "{i}"),
            Value::Float(x) => write_float(f, *x),
            Value::String(s) => write_str_literal(f, s),
            Value::List(l) => {
                f.write_str("[")?;
                for (i, v) in l.iter().enumerate() {
                    if i > 0 {
                        f.write_str(", ")?;
                    }
                    write!(f, "{v}")?;
                }
                f.write_str("]")
            }
            Value::Map(m) => {
                f.write_str("{")?;
                for (i, (k, v)) in m.iter().enumerate() {
                    if i > 0 {
                        f.write_str(", ")?;
                    }
                    write_str_literal(f, k)?;
                    write!(f, ": {v}")?;
                }
                f.write_str("}")
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn conversions_to_port_types() {
        assert_eq!(f64::from_value(&Value::Int(2)), Ok(2.0));
        assert_eq!(i64::from_value(&Value::Float(3.0)), Ok(3));
        assert!(i64::from_value(&Value::Float(3.5)).is_err());
        assert!(bool::from_value(&Value::String("true".into())).is_err());
        assert_eq!(String::from_value(&Value::Int(7)), Ok("7".to_string()));
        let pts = Value::from_yaml_str("[[0, 0], [20, 10.5]]").unwrap();
        assert_eq!(
            Vec::<[f64; 2]>::from_value(&pts),
            Ok(vec![[0.0, 0.0], [20.0, 10.5]])
        );
        assert!(Vec::<[f64; 3]>::from_value(&pts).is_err());
    }

    #[test]
    fn set_arguments_parse_as_yaml() {
        assert_eq!(
            parse_set("altitude_m=2.5"),
            Ok(("altitude_m".into(), Value::Float(2.5)))
        );
        assert_eq!(parse_set("n=3"), Ok(("n".into(), Value::Int(3))));
        assert_eq!(
            parse_set("mode=search"),
            Ok(("mode".into(), "search".into()))
        );
        assert_eq!(parse_set("s='3'"), Ok(("s".into(), "3".into())));
        assert_eq!(parse_set("x="), Ok(("x".into(), Value::Null)));
        assert_eq!(
            parse_set("area=[[0, 0], [20, 10]]").map(|(_, v)| v.to_string()),
            Ok("[[0, 0], [20, 10]]".to_string())
        );
        assert!(parse_set("novalue").is_err());
        assert!(parse_set("bad key=1").is_err());
        assert!(parse_set("k=[1, 2").is_err());
    }

    #[test]
    fn display_round_trips_through_yaml() {
        for text in [
            "null",
            "true",
            "-3",
            "2.5",
            "1e-7",
            "hello",
            "\"{key}\"",
            "\"1.5\"",
            "[1, [2, 3]]",
            "{a: 1, b: [x, y]}",
            "\"\"",
            "\"with: colon\"",
        ] {
            let v = Value::from_yaml_str(text).unwrap();
            let again = Value::from_yaml_str(&v.to_string()).unwrap();
            assert_eq!(v, again, "{text} -> {v}");
        }
        assert_eq!(Value::Float(2.0).to_string(), "2.0");
    }

    #[test]
    fn comparisons() {
        let i = Value::Int(2);
        let f = Value::Float(1.5);
        assert_eq!(compare(&i, CmpOp::Gt, &f), Ok(true));
        assert_eq!(compare(&i, CmpOp::Eq, &Value::Float(2.0)), Ok(true));
        assert_eq!(compare(&"a".into(), CmpOp::Lt, &"b".into()), Ok(true));
        assert_eq!(compare(&"a".into(), CmpOp::Eq, &Value::Int(1)), Ok(false));
        assert!(compare(&"a".into(), CmpOp::Lt, &Value::Int(1)).is_err());
        assert_eq!(
            compare(&Value::Bool(true), CmpOp::Ne, &Value::Bool(false)),
            Ok(true)
        );
    }

    #[test]
    fn approx_equality_for_expectations() {
        assert!(Value::Float(0.1 + 0.2).approx_eq(&Value::Float(0.3)));
        assert!(Value::Int(1).approx_eq(&Value::Float(1.0)));
        assert!(!Value::Float(1.0).approx_eq(&Value::Float(1.001)));
    }
}
