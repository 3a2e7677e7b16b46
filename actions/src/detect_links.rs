//! `DetectLinks`: the detector process keeps delivering results (paper Fig. 5 "Detect links").
//! Runs while perception publishes; fails `perception_silent` when it stops.

use catena_engine::{Leaf, LeafCtx, LeafKind, LeafResult, PortSpec, PortType, Status};

use crate::vehicle::Shared;

struct DetectLinks {
    link: Shared,
    started_s: f64,
}

pub fn kind(link: Shared) -> LeafKind {
    LeafKind::action(
        "DetectLinks",
        "Watch the FLS link detector; runs while it delivers results, fails perception_silent when it stops",
        move |_| Ok(Box::new(DetectLinks { link: link.clone(), started_s: 0.0 })),
    )
    .port(PortSpec::input("timeout_s", PortType::F64, "longest silence accepted, s").with_default(5.0).with_range(0.01, 1e6))
    .port(PortSpec::output("links_detected", PortType::I64, "link detections received so far"))
}

impl Leaf for DetectLinks {
    fn start(&mut self, ctx: &mut LeafCtx<'_>) -> LeafResult {
        self.started_s = ctx.now_s();
        self.running(ctx)
    }

    fn running(&mut self, ctx: &mut LeafCtx<'_>) -> LeafResult {
        let timeout_s: f64 = ctx.input("timeout_s")?;
        let link = self.link.borrow();
        ctx.output("links_detected", link.links_detected() as i64)?;
        let silent_s = link
            .detections_age_s()
            .unwrap_or(ctx.now_s() - self.started_s);
        if silent_s > timeout_s {
            return Err(ctx.failure(
                "perception_silent",
                format!("no detector result for {silent_s:.1} s"),
            ));
        }
        Ok(Status::Running)
    }
}
