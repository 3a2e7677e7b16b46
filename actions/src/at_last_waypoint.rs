//! `AtLastWaypoint`: condition — the planner has waypoints and every one is visited.

use catena_engine::{Leaf, LeafCtx, LeafKind, LeafResult, Status};

use crate::vehicle::Shared;

struct AtLastWaypoint {
    link: Shared,
}

pub fn kind(link: Shared) -> LeafKind {
    LeafKind::condition(
        "AtLastWaypoint",
        "Succeeds when the planner has link waypoints and the vehicle has visited all of them",
        move |_| Ok(Box::new(AtLastWaypoint { link: link.clone() })),
    )
}

impl Leaf for AtLastWaypoint {
    fn start(&mut self, _ctx: &mut LeafCtx<'_>) -> LeafResult {
        let link = self.link.borrow();
        let done = link
            .waypoints()
            .map(|w| w.count > 0 && w.current >= w.count)
            .unwrap_or(false);
        Ok(if done {
            Status::Success
        } else {
            Status::Failure
        })
    }
}
