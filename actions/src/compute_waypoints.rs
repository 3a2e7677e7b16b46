//! `ComputeWaypoints`: the planner keeps clustering detections into waypoints (paper Fig. 5
//! "Compute waypoints"). Runs while the planner publishes; fails `planner_silent` when it stops.

use catena_engine::{Leaf, LeafCtx, LeafKind, LeafResult, PortSpec, PortType, Status};

use crate::vehicle::Shared;

struct ComputeWaypoints {
    link: Shared,
    started_s: f64,
}

pub fn kind(link: Shared) -> LeafKind {
    LeafKind::action(
        "ComputeWaypoints",
        "Watch the trajectory planner; runs while it publishes waypoints, fails planner_silent when it stops",
        move |_| Ok(Box::new(ComputeWaypoints { link: link.clone(), started_s: 0.0 })),
    )
    .port(PortSpec::input("timeout_s", PortType::F64, "longest silence accepted, s").with_default(5.0).with_range(0.01, 1e6))
    .port(PortSpec::output("waypoints", PortType::I64, "number of link waypoints"))
}

impl Leaf for ComputeWaypoints {
    fn start(&mut self, ctx: &mut LeafCtx<'_>) -> LeafResult {
        self.started_s = ctx.now_s();
        self.running(ctx)
    }

    fn running(&mut self, ctx: &mut LeafCtx<'_>) -> LeafResult {
        let timeout_s: f64 = ctx.input("timeout_s")?;
        let link = self.link.borrow();
        let count = link.waypoints().map(|w| w.count as i64).unwrap_or(0);
        ctx.output("waypoints", count)?;
        let silent_s = link
            .waypoints_age_s()
            .unwrap_or(ctx.now_s() - self.started_s);
        if silent_s > timeout_s {
            return Err(ctx.failure(
                "planner_silent",
                format!("no waypoints from the planner for {silent_s:.1} s"),
            ));
        }
        Ok(Status::Running)
    }
}
