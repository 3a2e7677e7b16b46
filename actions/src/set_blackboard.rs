//! `SetBlackboard`: writes `value` (a literal, or another key's value with `"{other}"`) to
//! the blackboard key `key` and succeeds.

use catena_engine::{Leaf, LeafCtx, LeafKind, LeafResult, PortSpec, PortType, Status};

pub fn kind() -> LeafKind {
    LeafKind::action(
        "SetBlackboard",
        "Sets blackboard key `key` to `value` and succeeds",
        |_| Ok(Box::new(SetBlackboard)),
    )
    .port(
        PortSpec::output(
            "key",
            PortType::Any,
            "the key to write: phase or \"{phase}\"",
        )
        .required(),
    )
    .port(PortSpec::input(
        "value",
        PortType::Any,
        "a literal, or \"{other}\" to copy a key",
    ))
}

struct SetBlackboard;

impl Leaf for SetBlackboard {
    fn start(&mut self, ctx: &mut LeafCtx<'_>) -> LeafResult {
        let v = ctx.input_value("value")?.clone();
        ctx.output("key", v)?;
        Ok(Status::Success)
    }
}

#[cfg(test)]
mod tests {
    use crate::testing::tree;
    use catena_engine::{Status, Value};

    #[test]
    fn sets_and_copies() {
        let mut t = tree(
            "blackboard: { a: 1 }\nmain: { Sequence: [ { SetBlackboard: { key: phase, value: survey } }, { SetBlackboard: { key: \"{b}\", value: \"{a}\" } } ] }",
        );
        assert_eq!(t.tick(0.0).status, Status::Success);
        assert_eq!(t.blackboard().get("phase"), Some(&Value::from("survey")));
        assert_eq!(t.blackboard().get("b"), Some(&Value::Int(1)));
    }

    #[test]
    fn copying_an_unset_key_fails_with_a_reason() {
        let mut t = tree("main: { SetBlackboard: { key: b, value: \"{nothing}\" } }");
        let r = t.tick(0.0);
        assert_eq!(r.status, Status::Failure);
        assert_eq!(r.failure.unwrap().code, "missing_input");
    }
}
