//! Typed ports: what a node kind declares (name, direction, type, default, doc) and how a
//! port of one node instance is bound (a literal or a blackboard slot).

use std::fmt;
use std::sync::Arc;

use crate::blackboard::{Blackboard, Slot};
use crate::condition::CondExpr;
use crate::status::Failure;
use crate::value::{FromValue, Value};

/// Direction of a port, seen from the node.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PortDir {
    /// Read by the node: a literal or a `"{key}"` reference.
    In,
    /// Written by the node: must name a blackboard key (`"{key}"` or a bare `key`).
    Out,
    /// Both: must name a blackboard key.
    InOut,
}

impl PortDir {
    pub fn as_str(self) -> &'static str {
        match self {
            PortDir::In => "in",
            PortDir::Out => "out",
            PortDir::InOut => "inout",
        }
    }
    pub fn parse(s: &str) -> Option<PortDir> {
        Some(match s {
            "in" | "input" => PortDir::In,
            "out" | "output" => PortDir::Out,
            "inout" | "in_out" => PortDir::InOut,
            _ => return None,
        })
    }
    pub fn reads(self) -> bool {
        matches!(self, PortDir::In | PortDir::InOut)
    }
    pub fn writes(self) -> bool {
        matches!(self, PortDir::Out | PortDir::InOut)
    }
}

/// Type of a port. Literals are checked against it when the mission is loaded.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PortType {
    /// A number (integers are accepted).
    F64,
    /// An integer.
    I64,
    Bool,
    /// Text; numbers and bools are accepted and read as their text.
    Str,
    /// `[[x, y], ...]`
    Points2,
    /// `[[x, y, z], ...]`
    Points3,
    /// One point `[x, y, z]` of finite numbers.
    Point3,
    /// Any YAML value.
    Any,
    /// One of a fixed set of words.
    Enum(&'static [&'static str]),
    /// A condition: `true`/`false`, `"{key}"` (a bool) or `"{key} OP value"` with OP one of
    /// `== != < <= > >=` and value a YAML scalar or another `{key}`.
    Condition,
}

impl PortType {
    /// The name used in `nodes` output and in subtree port declarations (`type: f64`).
    pub fn name(&self) -> String {
        match self {
            PortType::F64 => "f64".into(),
            PortType::I64 => "i64".into(),
            PortType::Bool => "bool".into(),
            PortType::Str => "string".into(),
            PortType::Points2 => "points2".into(),
            PortType::Points3 => "points3".into(),
            PortType::Point3 => "point3".into(),
            PortType::Any => "any".into(),
            PortType::Enum(words) => format!("enum({})", words.join("|")),
            PortType::Condition => "condition".into(),
        }
    }

    /// Parses a type name of a subtree port declaration.
    pub fn parse(s: &str) -> Option<PortType> {
        Some(match s {
            "f64" | "float" | "double" | "number" => PortType::F64,
            "i64" | "int" | "integer" => PortType::I64,
            "bool" | "boolean" => PortType::Bool,
            "string" | "str" => PortType::Str,
            "points2" | "[[f64;2]]" => PortType::Points2,
            "points3" | "[[f64;3]]" => PortType::Points3,
            "point3" | "[f64;3]" => PortType::Point3,
            "any" => PortType::Any,
            "condition" => PortType::Condition,
            _ => return None,
        })
    }

    /// Type names of subtree ports.
    pub const NAMES: &'static [&'static str] = &[
        "f64", "i64", "bool", "string", "points2", "points3", "point3", "any",
    ];
    /// Every spelling [`PortType::parse`] accepts (for suggestions).
    pub const SPELLINGS: &'static [&'static str] = &[
        "f64", "float", "double", "number", "i64", "int", "integer", "bool", "boolean", "string",
        "str", "points2", "points3", "point3", "any",
    ];

    /// Whether a value of this type may flow into a port of type `to`.
    pub fn compatible_with(&self, to: &PortType) -> bool {
        use PortType::*;
        match (self, to) {
            (Any, _) | (_, Any) => true,
            (I64, F64) => true,
            (Enum(_), Str) | (Str, Enum(_)) | (Enum(_), Enum(_)) => true,
            (Bool, Condition) => true,
            (I64 | F64 | Bool, Str) => true,
            (a, b) => a == b,
        }
    }

    /// Checks a literal; the error says what was expected.
    pub fn check(&self, v: &Value) -> Result<(), String> {
        match self {
            PortType::F64 => match f64::from_value(v)? {
                x if x.is_nan() => Err("expected a number, got NaN".into()),
                _ => Ok(()),
            },
            PortType::I64 => match v {
                Value::Int(_) => Ok(()),
                _ => Err(format!("expected an integer, got {} {v}", v.type_name())),
            },
            PortType::Bool => bool::from_value(v).map(|_| ()),
            PortType::Str => String::from_value(v).map(|_| ()),
            PortType::Points2 => Vec::<[f64; 2]>::from_value(v).map(|_| ()),
            PortType::Points3 => Vec::<[f64; 3]>::from_value(v).map(|_| ()),
            PortType::Point3 => match Vec::<f64>::from_value(v) {
                Ok(p) if p.len() == 3 && p.iter().all(|x| x.is_finite()) => Ok(()),
                _ => Err(format!("expected a point [x, y, z] of finite numbers, got {v}")),
            },
            PortType::Any => Ok(()),
            PortType::Enum(words) => match v.as_str() {
                Some(s) if words.contains(&s) => Ok(()),
                _ => Err(format!(
                    "expected one of {}, got {v}{}",
                    words.join(", "),
                    v.as_str()
                        .map(|s| crate::diag::did_you_mean(s, words.iter().copied()))
                        .unwrap_or_default()
                )),
            },
            PortType::Condition => match v {
                Value::Bool(_) => Ok(()),
                Value::String(s) => CondExpr::parse_syntax(s).map(|_| ()),
                _ => Err(format!(
                    "expected a condition (true, false, \"{{key}}\" or \"{{key}} > 1.0\"), got {} {v}",
                    v.type_name()
                )),
            },
        }
    }

    /// The type of a value, as it would be declared (for blackboard initial values).
    pub fn of_value(v: &Value) -> PortType {
        match v {
            Value::Bool(_) => PortType::Bool,
            Value::Int(_) => PortType::I64,
            Value::Float(_) => PortType::F64,
            Value::String(_) => PortType::Str,
            Value::Null | Value::List(_) | Value::Map(_) => PortType::Any,
        }
    }
}

impl fmt::Display for PortType {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.name())
    }
}

/// Declaration of one port of a node kind.
#[derive(Clone, Debug, PartialEq)]
pub struct PortSpec {
    pub name: String,
    pub dir: PortDir,
    pub ty: PortType,
    /// Used when the mission does not set the port. A string default `"{key}"` is a
    /// blackboard reference.
    pub default: Option<Value>,
    /// Required ports without a default must be given in the mission (checked at load).
    pub required: bool,
    /// An input that names a blackboard key: a bare word `key` means `"{key}"` (like
    /// `CheckBlackboard.key`). Reading it gives the key's value.
    pub key_ref: bool,
    /// Inclusive bounds of a numeric input, in the port's unit: checked at load for literals
    /// and for the initial values (`--set`) of the keys it reads, and at every read.
    pub range: Option<(f64, f64)>,
    /// One line.
    pub doc: String,
}

impl PortSpec {
    /// A required input.
    pub fn input(name: &str, ty: PortType, doc: &str) -> Self {
        PortSpec {
            name: name.to_string(),
            dir: PortDir::In,
            ty,
            default: None,
            required: true,
            key_ref: false,
            range: None,
            doc: doc.to_string(),
        }
    }
    /// An output: the mission binds it to a key (`"{key}"` or `key`); unbound outputs are
    /// not written.
    pub fn output(name: &str, ty: PortType, doc: &str) -> Self {
        PortSpec {
            dir: PortDir::Out,
            required: false,
            ..PortSpec::input(name, ty, doc)
        }
    }
    /// Read and written.
    pub fn inout(name: &str, ty: PortType, doc: &str) -> Self {
        PortSpec {
            dir: PortDir::InOut,
            ..PortSpec::input(name, ty, doc)
        }
    }
    /// An input naming a blackboard key whose value is read (`key: altitude_m` or
    /// `key: "{altitude_m}"`).
    pub fn input_key(name: &str, doc: &str) -> Self {
        PortSpec {
            key_ref: true,
            ..PortSpec::input(name, PortType::Any, doc)
        }
    }
    /// Gives the port a default (it is then optional).
    pub fn with_default(mut self, v: impl Into<Value>) -> Self {
        self.default = Some(v.into());
        self.required = false;
        self
    }
    /// Bounds a numeric input to `min..=max` (see [`PortSpec::range`]).
    pub fn with_range(mut self, min: f64, max: f64) -> Self {
        self.range = Some((min, max));
        self
    }
    /// Checks a value for this port: its type, then its range.
    pub fn check(&self, v: &Value) -> Result<(), String> {
        self.ty.check(v)?;
        check_range(self.range, v)
    }
    /// Makes the port optional without a default (`ctx.opt_input` returns `None`).
    pub fn optional(mut self) -> Self {
        self.required = false;
        self
    }
    /// Makes an output port required (the mission must say where the result goes).
    pub fn required(mut self) -> Self {
        self.required = true;
        self
    }
    /// Whether a bare word (not `"{key}"`) in this port names a key.
    pub fn takes_bare_key(&self) -> bool {
        self.key_ref || self.dir.writes()
    }
}

/// `Ok` when `range` is `None`, `v` is not a number, or `v` lies within it.
pub fn check_range(range: Option<(f64, f64)>, v: &Value) -> Result<(), String> {
    match (range, v.as_f64()) {
        (Some((lo, hi)), Some(x)) if !(lo..=hi).contains(&x) => {
            Err(format!("{x} is outside {lo}..={hi}"))
        }
        _ => Ok(()),
    }
}

/// A valid blackboard key: `[A-Za-z_@][A-Za-z0-9_./:-]*`.
pub fn is_key_name(s: &str) -> bool {
    let mut chars = s.chars();
    matches!(chars.next(), Some(c) if c.is_ascii_alphabetic() || c == '_' || c == '@')
        && chars.all(|c| c.is_ascii_alphanumeric() || matches!(c, '_' | '.' | '/' | ':' | '-'))
}

/// `"{key}"` -> `Some("key")`. Other strings (including `"{bad key}"`) -> `None`.
pub fn parse_key_ref(s: &str) -> Option<&str> {
    let inner = s.strip_prefix('{')?.strip_suffix('}')?;
    is_key_name(inner).then_some(inner)
}

/// How one port of one node instance gets its value.
#[derive(Clone, Debug)]
pub enum Binding {
    Literal(Value),
    Key {
        slot: Slot,
        key: Arc<str>,
    },
    Condition(Box<CondExpr>),
    /// Not set and no default (optional ports).
    Unset,
}

impl Binding {
    /// The current value (`None`: unset port, or a key that holds no value yet).
    pub fn value<'a>(&'a self, bb: &'a Blackboard) -> Option<&'a Value> {
        match self {
            Binding::Literal(v) => Some(v),
            Binding::Key { slot, .. } => bb.get_slot(*slot),
            Binding::Condition(_) | Binding::Unset => None,
        }
    }

    /// The key name if bound to the blackboard.
    pub fn key(&self) -> Option<&str> {
        match self {
            Binding::Key { key, .. } => Some(key),
            _ => None,
        }
    }

    /// Reads and converts; the failure says which port and key.
    pub fn get<T: FromValue>(&self, bb: &Blackboard, port: &str) -> Result<T, Failure> {
        self.get_within(bb, port, None)
    }

    /// [`Binding::get`], and a number outside `range` is a `bad_input` failure.
    pub fn get_within<T: FromValue>(
        &self,
        bb: &Blackboard,
        port: &str,
        range: Option<(f64, f64)>,
    ) -> Result<T, Failure> {
        match self.value(bb) {
            Some(v) => check_range(range, v)
                .and_then(|()| T::from_value(v))
                .map_err(|e| {
                    Failure::new(
                        "bad_input",
                        match self {
                            Binding::Key { key, .. } => {
                                format!("port '{port}' (blackboard '{key}'): {e}")
                            }
                            _ => format!("port '{port}': {e}"),
                        },
                    )
                }),
            None => Err(self.missing(port)),
        }
    }

    pub(crate) fn missing(&self, port: &str) -> Failure {
        match self {
            Binding::Key { key, .. } => Failure::new(
                "missing_input",
                format!("port '{port}': blackboard key '{key}' has no value"),
            ),
            _ => Failure::new("missing_input", format!("port '{port}' is not set")),
        }
    }

    /// Evaluates a condition port (a bool literal or key, or an expression).
    pub fn condition(&self, bb: &Blackboard, port: &str) -> Result<bool, Failure> {
        match self {
            Binding::Condition(c) => c.eval(bb),
            _ => self.get::<bool>(bb, port),
        }
    }
}

/// One bound port of a node instance.
#[derive(Clone, Debug)]
pub struct BoundPort {
    pub name: Arc<str>,
    pub dir: PortDir,
    pub ty: PortType,
    /// See [`PortSpec::range`].
    pub range: Option<(f64, f64)>,
    pub binding: Binding,
}

/// The bound ports of one node instance, in declaration order.
#[derive(Clone, Debug, Default)]
pub struct PortTable {
    pub(crate) ports: Vec<BoundPort>,
}

impl PortTable {
    pub fn find(&self, name: &str) -> Option<&BoundPort> {
        self.ports.iter().find(|p| &*p.name == name)
    }
    pub fn iter(&self) -> impl Iterator<Item = &BoundPort> {
        self.ports.iter()
    }
    /// Removes and returns a binding (builtin nodes take theirs when built).
    pub(crate) fn take(&mut self, name: &str) -> Binding {
        match self.ports.iter_mut().find(|p| &*p.name == name) {
            Some(p) => std::mem::replace(&mut p.binding, Binding::Unset),
            None => Binding::Unset,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn key_references() {
        assert_eq!(parse_key_ref("{altitude_m}"), Some("altitude_m"));
        assert_eq!(parse_key_ref("{nav/depth_m}"), Some("nav/depth_m"));
        assert_eq!(parse_key_ref("{bad key}"), None);
        assert_eq!(parse_key_ref("altitude_m"), None);
        assert_eq!(parse_key_ref("{}"), None);
        assert!(!is_key_name("1abc"));
    }

    #[test]
    fn literal_type_checks() {
        assert!(PortType::F64.check(&Value::Int(2)).is_ok());
        assert!(PortType::F64.check(&"fast".into()).is_err());
        assert!(PortType::I64.check(&Value::Float(2.5)).is_err());
        assert!(PortType::I64.check(&Value::Float(2.0)).is_err());
        assert!(PortType::Bool.check(&Value::Int(1)).is_err());
        assert!(PortType::Str.check(&Value::Float(1.0)).is_ok());
        assert!(PortType::Str.check(&Value::List(vec![])).is_err());
        let pts = Value::from_yaml_str("[[0, 0], [1, 2]]").unwrap();
        assert!(PortType::Points2.check(&pts).is_ok());
        assert!(PortType::Points3.check(&pts).is_err());
        let e = PortType::Enum(&["info", "warn"])
            .check(&"wanr".into())
            .unwrap_err();
        assert!(e.contains("did you mean 'warn'"), "{e}");
        assert!(PortType::Condition.check(&"{a} > 1.0".into()).is_ok());
        assert!(PortType::Condition.check(&"{a} >> 1.0".into()).is_err());
        assert!(PortType::F64.check(&Value::Float(f64::NAN)).is_err());
        assert!(PortType::F64.check(&Value::Float(f64::INFINITY)).is_ok());
        let p = |v: Vec<f64>| Value::List(v.into_iter().map(Value::Float).collect());
        assert!(PortType::Point3.check(&p(vec![1.0, 2.0, 3.0])).is_ok());
        assert!(PortType::Point3.check(&p(vec![1.0, 2.0])).is_err());
        assert!(PortType::Point3
            .check(&p(vec![1.0, f64::NAN, 3.0]))
            .is_err());
        assert!(PortType::Point3.check(&"abc".into()).is_err());
        assert_eq!(PortType::parse("point3"), Some(PortType::Point3));
    }

    #[test]
    fn compatibility() {
        assert!(PortType::I64.compatible_with(&PortType::F64));
        assert!(!PortType::F64.compatible_with(&PortType::I64));
        assert!(!PortType::Str.compatible_with(&PortType::F64));
        assert!(PortType::Any.compatible_with(&PortType::Points2));
    }
}
