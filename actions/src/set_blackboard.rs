//! `SetBlackboard`: writes `value` (a literal, or another key's value with `"{other}"`) to
//! the blackboard key `key` and succeeds. BehaviorTree.CPP's spelling `output_key` is
//! accepted instead of `key`.

use catena_engine::{Leaf, LeafCtx, LeafKind, LeafResult, PortSpec, PortType, Status};

pub fn kind() -> LeafKind {
    LeafKind::action(
        "SetBlackboard",
        "Sets blackboard key `key` to `value` and succeeds",
        |init| match (init.is_set("key"), init.is_set("output_key")) {
            (true, false) => Ok(Box::new(SetBlackboard { port: "key" })),
            (false, true) => Ok(Box::new(SetBlackboard { port: "output_key" })),
            (true, true) => Err("give `key` or `output_key`, not both".into()),
            (false, false) => Err("missing port `key` (the blackboard key to write)".into()),
        },
    )
    .port(PortSpec::output(
        "key",
        PortType::Any,
        "the key to write: phase or \"{phase}\"",
    ))
    .port(PortSpec::output(
        "output_key",
        PortType::Any,
        "same as key (BehaviorTree.CPP spelling)",
    ))
    .port(PortSpec::input(
        "value",
        PortType::Any,
        "a literal, or \"{other}\" to copy a key",
    ))
}

struct SetBlackboard {
    port: &'static str,
}

impl Leaf for SetBlackboard {
    fn start(&mut self, ctx: &mut LeafCtx<'_>) -> LeafResult {
        let v = ctx.input_value("value")?.clone();
        ctx.output(self.port, v)?;
        Ok(Status::Success)
    }
}

#[cfg(test)]
mod tests {
    use crate::testing::tree;
    use catena_engine::{LoadOptions, Mission, Registry, Status, Value};
    use std::path::Path;

    #[test]
    fn sets_and_copies() {
        let mut t = tree(
            "blackboard: { a: 1 }\nmain: { Sequence: [ { SetBlackboard: { key: phase, value: survey } }, { SetBlackboard: { output_key: \"{b}\", value: \"{a}\" } } ] }",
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

    #[test]
    fn the_key_is_required_and_located() {
        let mut reg = Registry::new();
        crate::register_standard(&mut reg).unwrap();
        let opts = LoadOptions::default();
        let m = Mission::from_source(
            Path::new("t.yaml"),
            "main:\n  SetBlackboard: { value: 1 }\n",
            &reg,
            &opts,
        )
        .unwrap();
        let e = m.build(&reg, &opts).err().unwrap().to_string();
        assert_eq!(
            e,
            "t.yaml:2:3: error: SetBlackboard: missing port `key` (the blackboard key to write)"
        );
    }
}
