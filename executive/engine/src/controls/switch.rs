//! `Switch(variable, cases)`: children are one per case plus a last default child.
//!
//! The variable is read on every tick and compared with each case (numbers by value, other
//! values by their text, so `mode: 2` matches case `"2"`); no match, or no value, selects the
//! default. When the selected case changes, the previously running case is halted before the
//! new one starts.

use super::{halt_all, Latch};
use crate::builtin::{BuildInput, BuiltinSpec, StaticParams};
use crate::node::{Behavior, Ctx, Node};
use crate::ports::{Binding, PortSpec, PortType};
use crate::status::{Halt, Status};
use crate::value::Value;

fn check(p: &StaticParams<'_>, n: usize) -> Result<(), String> {
    match p.literal("cases") {
        Some(Value::List(cases)) => {
            if cases.len() + 1 != n {
                return Err(format!(
                    "Switch with {} cases needs {} children (one per case plus the default), got {n}",
                    cases.len(),
                    cases.len() + 1
                ));
            }
            for c in cases {
                if matches!(c, Value::List(_) | Value::Map(_) | Value::Null) {
                    return Err(format!("Switch case {c} must be a scalar"));
                }
            }
            Ok(())
        }
        Some(other) => Err(format!(
            "Switch cases must be a list, got {}",
            other.type_name()
        )),
        None => Err("Switch cases must be a literal list like [search, follow]".into()),
    }
}

pub(crate) fn spec() -> BuiltinSpec {
    BuiltinSpec::control(
        "Switch",
        "Runs the child whose case equals the variable (checked every tick), else the last (default) child",
        |mut b: BuildInput| {
            let cases = match b.ports.take("cases") {
                Binding::Literal(Value::List(c)) => c,
                _ => return Err("Switch cases must be a literal list".into()),
            };
            if cases.len() + 1 != b.children.len() {
                return Err("Switch needs one child per case plus a default".into());
            }
            Ok(Box::new(Switch {
                variable: b.ports.take("variable"),
                cases,
                children: b.children,
                running: None,
                latch: Latch::default(),
            }))
        },
    )
    .port(PortSpec::input("variable", PortType::Any, "value to match, usually \"{key}\""))
    .port(PortSpec::input("cases", PortType::Any, "list of case values, one per child before the default"))
    .children(2, None)
    .check(check)
}

pub(crate) struct Switch {
    children: Vec<Node>,
    variable: Binding,
    cases: Vec<Value>,
    running: Option<usize>,
    latch: Latch,
}

fn case_matches(v: &Value, case: &Value) -> bool {
    match (v.as_f64(), case.as_f64()) {
        (Some(a), Some(b)) => a == b,
        _ => v == case || v.to_string() == case.to_string(),
    }
}

impl Behavior for Switch {
    fn tick(&mut self, ctx: &mut Ctx<'_>, _prev: Status) -> Status {
        if let Some(s) = self.latch.gate(&mut self.children, ctx) {
            return s;
        }
        let default = self.children.len() - 1;
        let idx = match self.variable.value(ctx.bb) {
            Some(v) => self
                .cases
                .iter()
                .position(|c| case_matches(v, c))
                .unwrap_or(default),
            None => default,
        };
        if let Some(r) = self.running {
            if r != idx {
                self.running = None;
                let h = self.children[r].halt(ctx);
                if self.latch.resume_after(h) {
                    return Status::Running;
                }
            }
        }
        match self.children[idx].tick(ctx) {
            Status::Running => {
                self.running = Some(idx);
                Status::Running
            }
            Status::Skipped => {
                self.running = None;
                Status::Skipped
            }
            s => {
                self.running = None;
                self.latch.conclude(&mut self.children, ctx, s)
            }
        }
    }

    fn halt(&mut self, ctx: &mut Ctx<'_>) -> Halt {
        self.latch.clear();
        self.running = None;
        halt_all(&mut self.children, ctx)
    }

    fn children(&self) -> &[Node] {
        &self.children
    }
}
