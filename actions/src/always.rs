//! `AlwaysSuccess` and `AlwaysFailure` (the latter with a configurable reason, handy for
//! testing failure handling).

use catena_engine::{Leaf, LeafCtx, LeafKind, LeafResult, PortSpec, PortType, Status};

pub fn success_kind() -> LeafKind {
    LeafKind::action("AlwaysSuccess", "Succeeds at once", |_| {
        Ok(Box::new(AlwaysSuccess))
    })
}

pub fn failure_kind() -> LeafKind {
    LeafKind::action(
        "AlwaysFailure",
        "Fails at once, with the reason code and message given",
        |_| Ok(Box::new(AlwaysFailure)),
    )
    .port(
        PortSpec::input("code", PortType::Str, "failure reason code")
            .with_default("always_failure"),
    )
    .port(
        PortSpec::input("message", PortType::Str, "failure message").with_default("AlwaysFailure"),
    )
}

struct AlwaysSuccess;

impl Leaf for AlwaysSuccess {
    fn start(&mut self, _ctx: &mut LeafCtx<'_>) -> LeafResult {
        Ok(Status::Success)
    }
}

struct AlwaysFailure;

impl Leaf for AlwaysFailure {
    fn start(&mut self, ctx: &mut LeafCtx<'_>) -> LeafResult {
        let code: String = ctx.input("code")?;
        let message: String = ctx.input("message")?;
        Err(ctx.failure(code, message))
    }
}

#[cfg(test)]
mod tests {
    use crate::testing::tree;
    use catena_engine::Status;

    #[test]
    fn always() {
        assert_eq!(
            tree("main: AlwaysSuccess").tick(0.0).status,
            Status::Success
        );
        let r = tree("main: { Sequence: [AlwaysSuccess, { AlwaysFailure: { code: chain_not_found, message: none } }] }").tick(0.0);
        assert_eq!(r.status, Status::Failure);
        let f = r.failure.unwrap();
        assert_eq!(
            (&*f.code, &*f.message, &*f.node_path),
            ("chain_not_found", "none", "Sequence/AlwaysFailure")
        );
        assert_eq!(
            tree("main: AlwaysFailure").tick(0.0).failure.unwrap().code,
            "always_failure"
        );
    }
}
