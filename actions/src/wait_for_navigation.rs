//! `WaitForNavigation`: wait until the navigator reports a valid estimate (and, optionally,
//! a valid altitude); fails `nav_unavailable` after `timeout_s`.

use catena_engine::{Leaf, LeafCtx, LeafKind, LeafResult, PortSpec, PortType, Status};

use crate::vehicle::{MotionRequest, Shared};

struct WaitForNavigation {
    link: Shared,
    since_s: f64,
}

pub fn kind(link: Shared) -> LeafKind {
    LeafKind::action(
        "WaitForNavigation",
        "Hold until the navigation estimate is valid; fails nav_unavailable after timeout_s",
        move |_| {
            Ok(Box::new(WaitForNavigation {
                link: link.clone(),
                since_s: 0.0,
            }))
        },
    )
    .port(
        PortSpec::input("timeout_s", PortType::F64, "longest wait, s")
            .with_default(30.0)
            .with_range(0.01, 1e6),
    )
    .port(
        PortSpec::input(
            "need_altitude",
            PortType::Bool,
            "also wait for a valid altitude",
        )
        .with_default(true),
    )
}

impl Leaf for WaitForNavigation {
    fn start(&mut self, ctx: &mut LeafCtx<'_>) -> LeafResult {
        self.since_s = ctx.now_s();
        self.running(ctx)
    }

    fn running(&mut self, ctx: &mut LeafCtx<'_>) -> LeafResult {
        let timeout_s: f64 = ctx.input("timeout_s")?;
        let need_altitude: bool = ctx.input("need_altitude")?;
        let mut link = self.link.borrow_mut();
        let ready = link
            .nav()
            .map(|n| !need_altitude || n.altitude_valid == 1)
            .unwrap_or(false);
        if ready {
            return Ok(Status::Success);
        }
        link.request_motion(MotionRequest::Hold);
        let waited = ctx.now_s() - self.since_s;
        if waited > timeout_s {
            return Err(ctx.failure(
                "nav_unavailable",
                format!("no valid navigation estimate after {waited:.1} s"),
            ));
        }
        Ok(Status::Running)
    }
}
