//! `LinksInView`: condition — the detector recently saw a link that is not one of the
//! waypoints already visited (so following can go on without a turn-around).

use catena_engine::{Leaf, LeafCtx, LeafKind, LeafResult, PortSpec, PortType, Status};

use crate::vehicle::{horizontal_distance, Shared, RECENT_WINDOW_S};

struct LinksInView {
    link: Shared,
}

pub fn kind(link: Shared) -> LeafKind {
    LeafKind::condition(
        "LinksInView",
        "Succeeds when a link not yet visited was detected in the last window_s",
        move |_| Ok(Box::new(LinksInView { link: link.clone() })),
    )
    .port(
        PortSpec::input(
            "window_s",
            PortType::F64,
            "how recent a detection must be, s (at most 30)",
        )
        .with_default(3.0),
    )
    .port(
        PortSpec::input(
            "visited_radius_m",
            PortType::F64,
            "a detection this close to a visited waypoint is that link, m",
        )
        .with_default(0.3),
    )
}

impl Leaf for LinksInView {
    fn start(&mut self, ctx: &mut LeafCtx<'_>) -> LeafResult {
        let window_s: f64 = ctx.input::<f64>("window_s")?.min(RECENT_WINDOW_S);
        let radius_m: f64 = ctx.input("visited_radius_m")?;
        let link = self.link.borrow();
        let visited = link.visited_waypoints();
        let new_link = link.recent_links(window_s).any(|d| {
            visited
                .iter()
                .all(|v| horizontal_distance(*v, d) > radius_m)
        });
        Ok(if new_link {
            Status::Success
        } else {
            Status::Failure
        })
    }
}
