//! `Hold`: keep the vehicle where it is, for `duration_s` (then succeed) or until halted.

use catena_engine::{Leaf, LeafCtx, LeafKind, LeafResult, PortSpec, PortType, Status};

use crate::vehicle::{MotionRequest, Shared};

struct Hold {
    link: Shared,
    since_s: f64,
}

pub fn kind(link: Shared) -> LeafKind {
    LeafKind::action(
        "Hold",
        "Hold position; succeeds after duration_s, or runs until halted when it is not set",
        move |_| {
            Ok(Box::new(Hold {
                link: link.clone(),
                since_s: 0.0,
            }))
        },
    )
    .port(
        PortSpec::input(
            "duration_s",
            PortType::F64,
            "how long to hold, s (unset: until halted)",
        )
        .optional(),
    )
}

impl Leaf for Hold {
    fn start(&mut self, ctx: &mut LeafCtx<'_>) -> LeafResult {
        self.since_s = ctx.now_s();
        self.running(ctx)
    }

    fn running(&mut self, ctx: &mut LeafCtx<'_>) -> LeafResult {
        let duration_s: Option<f64> = ctx.opt_input("duration_s")?;
        self.link.borrow_mut().request_motion(MotionRequest::Hold);
        match duration_s {
            Some(d) if ctx.now_s() - self.since_s >= d => Ok(Status::Success),
            _ => Ok(Status::Running),
        }
    }
}
