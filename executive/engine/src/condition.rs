//! Conditions of `Precondition.if` (and any port of type `condition`):
//! `true`, `false`, `"{key}"`, `"!{key}"`, `"{key} OP value"`, `"{key} OP {other}"`, with OP
//! one of `== != < <= > >=` and value a YAML scalar (`1.0`, `search`, `'text'`).

use std::sync::Arc;

use crate::blackboard::{Blackboard, Slot};
use crate::ports::is_key_name;
use crate::status::Failure;
use crate::value::{compare, CmpOp, Value};

/// Right-hand side of a comparison, before slots are assigned.
#[derive(Clone, Debug, PartialEq)]
pub enum RhsSyntax {
    Key(String),
    Literal(Value),
}

/// A parsed condition, before slots are assigned.
#[derive(Clone, Debug, PartialEq)]
pub struct CondSyntax {
    pub negate: bool,
    pub key: String,
    pub cmp: Option<(CmpOp, RhsSyntax)>,
}

impl CondSyntax {
    /// Every key the condition reads.
    pub fn keys(&self) -> Vec<&str> {
        let mut k = vec![self.key.as_str()];
        if let Some((_, RhsSyntax::Key(r))) = &self.cmp {
            k.push(r);
        }
        k
    }
}

#[derive(Clone, Debug)]
enum Rhs {
    Key(Slot, Arc<str>),
    Literal(Value),
}

/// A condition bound to blackboard slots.
#[derive(Clone, Debug)]
pub struct CondExpr {
    text: Arc<str>,
    negate: bool,
    key: Arc<str>,
    slot: Slot,
    cmp: Option<(CmpOp, Rhs)>,
}

fn key_at(s: &str) -> Result<(&str, &str), String> {
    let Some(rest) = s.strip_prefix('{') else {
        return Err(format!(
            "condition {s:?}: expected \"{{key}}\" at the start"
        ));
    };
    let Some(end) = rest.find('}') else {
        return Err(format!("condition {s:?}: missing '}}'"));
    };
    let key = &rest[..end];
    if !is_key_name(key) {
        return Err(format!("condition {s:?}: {key:?} is not a blackboard key"));
    }
    Ok((key, rest[end + 1..].trim_start()))
}

impl CondExpr {
    /// Parses the text form (the bool literals are handled by the port, not here).
    pub fn parse_syntax(text: &str) -> Result<CondSyntax, String> {
        let s = text.trim();
        let (negate, s) = match s.strip_prefix('!') {
            Some(r) if !r.starts_with('=') => (true, r.trim_start()),
            _ => (false, s),
        };
        let (key, rest) = key_at(s)?;
        if rest.is_empty() {
            return Ok(CondSyntax {
                negate,
                key: key.to_string(),
                cmp: None,
            });
        }
        if negate {
            return Err(format!(
                "condition {text:?}: '!' applies to a bare \"!{{key}}\" only; use != instead"
            ));
        }
        let op_len = if rest.starts_with("==")
            || rest.starts_with("!=")
            || rest.starts_with("<=")
            || rest.starts_with(">=")
        {
            2
        } else if rest.starts_with('<') || rest.starts_with('>') {
            1
        } else {
            return Err(format!(
                "condition {text:?}: expected an operator ({}) after {{{key}}}",
                CmpOp::NAMES.join(" ")
            ));
        };
        let op = CmpOp::parse(&rest[..op_len])
            .ok_or_else(|| format!("condition {text:?}: bad operator"))?;
        let rhs_text = rest[op_len..].trim();
        if rhs_text.is_empty() {
            return Err(format!(
                "condition {text:?}: missing value after {}",
                op.as_str()
            ));
        }
        if rhs_text.starts_with(['=', '<', '>', '!']) {
            return Err(format!("condition {text:?}: unknown operator"));
        }
        let rhs = if rhs_text.starts_with('{') {
            let (k, tail) = key_at(rhs_text)?;
            if !tail.is_empty() {
                return Err(format!(
                    "condition {text:?}: unexpected {tail:?} at the end"
                ));
            }
            RhsSyntax::Key(k.to_string())
        } else {
            let v = Value::from_yaml_str(rhs_text)
                .map_err(|e| format!("condition {text:?}: value {rhs_text:?}: {e}"))?;
            if matches!(v, Value::List(_) | Value::Map(_)) {
                return Err(format!("condition {text:?}: compare with a scalar value"));
            }
            RhsSyntax::Literal(v)
        };
        Ok(CondSyntax {
            negate,
            key: key.to_string(),
            cmp: Some((op, rhs)),
        })
    }

    /// Binds a parsed condition; `slot_of` gives the slot of a key in the node's scope.
    pub(crate) fn bind(
        text: &str,
        syn: &CondSyntax,
        mut slot_of: impl FnMut(&str) -> Slot,
    ) -> Self {
        CondExpr {
            text: Arc::from(text),
            negate: syn.negate,
            key: Arc::from(syn.key.as_str()),
            slot: slot_of(&syn.key),
            cmp: syn.cmp.as_ref().map(|(op, rhs)| {
                (
                    *op,
                    match rhs {
                        RhsSyntax::Key(k) => Rhs::Key(slot_of(k), Arc::from(k.as_str())),
                        RhsSyntax::Literal(v) => Rhs::Literal(v.clone()),
                    },
                )
            }),
        }
    }

    /// The text as written.
    pub fn text(&self) -> &str {
        &self.text
    }

    pub fn eval(&self, bb: &Blackboard) -> Result<bool, Failure> {
        let missing = |k: &str| {
            Failure::new(
                "missing_input",
                format!(
                    "condition {:?}: blackboard key '{k}' has no value",
                    &*self.text
                ),
            )
        };
        let lhs = bb.get_slot(self.slot).ok_or_else(|| missing(&self.key))?;
        match &self.cmp {
            None => match lhs {
                Value::Bool(b) => Ok(*b != self.negate),
                other => Err(Failure::new(
                    "bad_input",
                    format!(
                        "condition {:?}: '{}' is {} {other}, not a bool",
                        &*self.text,
                        self.key,
                        other.type_name()
                    ),
                )),
            },
            Some((op, rhs)) => {
                let r = match rhs {
                    Rhs::Literal(v) => v,
                    Rhs::Key(s, k) => bb.get_slot(*s).ok_or_else(|| missing(k))?,
                };
                compare(lhs, *op, r).map_err(|e| {
                    Failure::new("bad_input", format!("condition {:?}: {e}", &*self.text))
                })
            }
        }
    }

    /// `{altitude_m} > 1.0 (altitude_m = 0.5)` for failure messages.
    pub fn explain(&self, bb: &Blackboard) -> String {
        let v = bb
            .get_slot(self.slot)
            .map_or_else(|| "unset".to_string(), |v| v.to_string());
        format!("{} ({} = {v})", self.text, self.key)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn eval(text: &str, bb: &mut Blackboard) -> Result<bool, Failure> {
        let syn = CondExpr::parse_syntax(text).map_err(|e| Failure::new("syntax", e))?;
        let c = CondExpr::bind(text, &syn, |k| bb.slot(k));
        c.eval(bb)
    }

    #[test]
    fn conditions_evaluate() {
        let mut bb = Blackboard::new();
        bb.set("alt", 0.5);
        bb.set("min", 1);
        bb.set("ok", true);
        bb.set("mode", "search");
        assert_eq!(eval("{alt} > 1.0", &mut bb), Ok(false));
        assert_eq!(eval("{alt} <= {min}", &mut bb), Ok(true));
        assert_eq!(eval("{ok}", &mut bb), Ok(true));
        assert_eq!(eval("!{ok}", &mut bb), Ok(false));
        assert_eq!(eval("{mode} == search", &mut bb), Ok(true));
        assert_eq!(eval("{mode} != 'search'", &mut bb), Ok(false));
        assert_eq!(
            eval("{nothing}", &mut bb).unwrap_err().code,
            "missing_input"
        );
        assert_eq!(eval("{mode}", &mut bb).unwrap_err().code, "bad_input");
        assert_eq!(eval("{mode} < 3", &mut bb).unwrap_err().code, "bad_input");
    }

    #[test]
    fn syntax_errors() {
        for bad in [
            "alt > 1",
            "{alt} >> 1",
            "{alt} >",
            "{alt} ~ 3",
            "!{a} == 1",
            "{a b} == 1",
            "{alt} == [1]",
        ] {
            assert!(CondExpr::parse_syntax(bad).is_err(), "{bad}");
        }
        let s = CondExpr::parse_syntax("{a} >= {b}").unwrap();
        assert_eq!(s.keys(), ["a", "b"]);
    }
}
