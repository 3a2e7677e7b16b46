//! `CheckBlackboard`: compares a blackboard key with a value (`key: "{altitude_m}", op: ">",
//! value: 1.0`); succeeds if the comparison holds, else fails with reason `check_failed`.
//! Numbers compare by value, strings lexicographically; `==`/`!=` work on any values.

use catena_engine::{
    compare, CmpOp, Leaf, LeafCtx, LeafKind, LeafResult, PortSpec, PortType, Status,
};

pub fn kind() -> LeafKind {
    LeafKind::condition(
        "CheckBlackboard",
        "Succeeds if blackboard `key` compares true with `value` (op: == != < <= > >=)",
        |_| Ok(Box::new(CheckBlackboard)),
    )
    .port(PortSpec::input_key(
        "key",
        "the key to check: altitude_m or \"{altitude_m}\"",
    ))
    .port(PortSpec::input("op", PortType::Enum(CmpOp::NAMES), "comparison").with_default("=="))
    .port(PortSpec::input(
        "value",
        PortType::Any,
        "a literal, or \"{other}\" to compare two keys",
    ))
}

struct CheckBlackboard;

impl Leaf for CheckBlackboard {
    fn start(&mut self, ctx: &mut LeafCtx<'_>) -> LeafResult {
        let op_text: String = ctx.input("op")?;
        let op = CmpOp::parse(&op_text).ok_or_else(|| {
            ctx.failure(
                "bad_input",
                format!("op {op_text:?}: use one of {}", CmpOp::NAMES.join(" ")),
            )
        })?;
        let key = ctx.input_key("key").unwrap_or("key").to_string();
        let lhs = ctx.input_value("key")?;
        let rhs = ctx.input_value("value")?;
        match compare(lhs, op, rhs) {
            Ok(true) => Ok(Status::Success),
            Ok(false) => {
                let msg = format!("{key} = {lhs}, expected {} {rhs}", op.as_str());
                Err(ctx.failure("check_failed", msg))
            }
            Err(e) => Err(ctx.failure("bad_input", format!("{key}: {e}"))),
        }
    }
}

#[cfg(test)]
mod tests {
    use crate::testing::tree;
    use catena_engine::Status;

    #[test]
    fn compares_with_a_reason_on_failure() {
        let mut t = tree("blackboard: { altitude_m: 0.5 }\nmain: { CheckBlackboard: { key: \"{altitude_m}\", op: \">\", value: 1.0 } }");
        let r = t.tick(0.0);
        assert_eq!(r.status, Status::Failure);
        let f = r.failure.unwrap();
        assert_eq!(f.code, "check_failed");
        assert_eq!(f.message, "altitude_m = 0.5, expected > 1.0");
        assert_eq!(&*f.node_path, "CheckBlackboard");
        t.blackboard_mut().set("altitude_m", 1.5);
        assert_eq!(t.tick(0.1).status, Status::Success);
    }

    #[test]
    fn bare_keys_strings_and_two_keys() {
        let mut t = tree("blackboard: { mode: search, a: 2, b: 2.0 }\nmain: { Sequence: [ { CheckBlackboard: { key: mode, value: search } }, { CheckBlackboard: { key: a, op: \"<=\", value: \"{b}\" } } ] }");
        assert_eq!(t.tick(0.0).status, Status::Success);
        let mut u = tree("blackboard: { mode: search }\nmain: { CheckBlackboard: { key: mode, op: \"<\", value: 3 } }");
        assert_eq!(u.tick(0.0).failure.unwrap().code, "bad_input");
        let mut v = tree("main: { CheckBlackboard: { key: unset_key, value: 3 } }");
        assert_eq!(v.tick(0.0).failure.unwrap().code, "missing_input");
    }
}
