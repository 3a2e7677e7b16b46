//! `GoToChainStart`: go back to the first waypoint visited, where the following began, and
//! succeed there.
//!
//! Beyond the paper: a survey leg may cross the chain anywhere along it, and following goes
//! one way from there. Back at the first waypoint, a `TurnAround` (which does not look back
//! along the links already visited) looks the other way along the chain. Fails `no_waypoint`
//! when no waypoint has been visited, `nav_unavailable` without a navigation estimate.

use catena_engine::{Halt, Leaf, LeafCtx, LeafKind, LeafResult, PortSpec, PortType, Status};

use crate::vehicle::{horizontal_distance, MotionRequest, Shared, StopOnHalt};

struct GoToChainStart {
    link: Shared,
    target_ned_m: [f64; 3],
    stop: StopOnHalt,
}

pub fn kind(link: Shared) -> LeafKind {
    LeafKind::action(
        "GoToChainStart",
        "Go back to the first link waypoint visited (where the following began); succeed there",
        move |_| {
            Ok(Box::new(GoToChainStart {
                link: link.clone(),
                target_ned_m: [0.0; 3],
                stop: StopOnHalt::default(),
            }))
        },
    )
    .port(
        PortSpec::input("altitude_m", PortType::F64, "altitude above the seabed, m")
            .with_default(1.0),
    )
    .port(
        PortSpec::input("speed_m_s", PortType::F64, "speed along the line, m/s").with_default(0.3),
    )
    .port(PortSpec::input("tolerance_m", PortType::F64, "arrival tolerance, m").with_default(0.3))
}

impl Leaf for GoToChainStart {
    fn start(&mut self, ctx: &mut LeafCtx<'_>) -> LeafResult {
        // The planner lists visited waypoints first, in the order they were visited.
        let first = {
            let link = self.link.borrow();
            link.waypoints()
                .and_then(|w| w.as_slice().first().copied())
                .filter(|w| w.visited == 1)
        };
        let Some(first) = first else {
            return Err(ctx.failure("no_waypoint", "no link waypoint has been visited yet"));
        };
        self.target_ned_m = first.position_ned_m;
        self.running(ctx)
    }

    fn running(&mut self, ctx: &mut LeafCtx<'_>) -> LeafResult {
        let altitude_m: f64 = ctx.input("altitude_m")?;
        let speed_m_s: f64 = ctx.input("speed_m_s")?;
        let tolerance_m: f64 = ctx.input("tolerance_m")?;
        let mut link = self.link.borrow_mut();
        let Some(position) = link.nav().map(|n| n.position_ned_m) else {
            return Err(ctx.failure("nav_unavailable", "no valid navigation estimate"));
        };
        if horizontal_distance(position, self.target_ned_m) <= tolerance_m {
            return Ok(Status::Success);
        }
        link.request_motion(MotionRequest::Waypoint {
            target_ned_m: self.target_ned_m,
            altitude_m: Some(altitude_m),
            speed_m_s,
            tolerance_m,
        });
        Ok(Status::Running)
    }

    fn halt(&mut self, ctx: &mut LeafCtx<'_>) -> Halt {
        self.stop.halt(&mut self.link.borrow_mut(), ctx.path())
    }
}
