//! `CenterLastLinkInView`: keep the farthest perceivable link in the middle of the FLS field of
//! view (paper 2.3, the yaw-rate half of the dual controller). Runs until halted; it only adds
//! a look-at point to the motion another leaf requests in the same tick.

use catena_engine::{Leaf, LeafCtx, LeafKind, LeafResult, Status};

use crate::vehicle::Shared;

struct CenterLastLinkInView {
    link: Shared,
}

pub fn kind(link: Shared) -> LeafKind {
    LeafKind::action(
        "CenterLastLinkInView",
        "Turn so that the planner's farthest perceivable link stays in the middle of the sonar image (runs until halted)",
        move |_| Ok(Box::new(CenterLastLinkInView { link: link.clone() })),
    )
}

impl Leaf for CenterLastLinkInView {
    fn start(&mut self, _ctx: &mut LeafCtx<'_>) -> LeafResult {
        let mut link = self.link.borrow_mut();
        if let Some(w) = link.waypoints().copied() {
            if w.has_farthest == 1 {
                link.request_look_at(w.farthest_ned_m);
            }
        }
        Ok(Status::Running)
    }
}
