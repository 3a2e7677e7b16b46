//! `GoToChainStart`: go back to the first waypoint visited, where the following began, and
//! succeed there.
//!
//! Beyond the paper: a survey leg may cross the chain anywhere along it, and following goes
//! one way from there. Back at the first waypoint, a `TurnAround` (which does not look back
//! along the links already visited) looks the other way along the chain. Fails `no_waypoint`
//! when no waypoint has been visited, `nav_unavailable` without a navigation estimate.
//!
//! With `standoff_m` > 0 it stops that far short of the first waypoint, on the chain (towards
//! the second waypoint visited), still facing the first: the sonar shows the seabed only from
//! ~1.8 m ahead of the vehicle, so a link just beyond the first waypoint is in view from
//! there and not from on top of it.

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
            .with_default(1.0)
    .with_range(0.2, 100.0),
    )
    .port(
        PortSpec::input("speed_m_s", PortType::F64, "speed along the line, m/s").with_default(0.3)
    .with_range(0.01, 1.0),
    )
    .port(PortSpec::input("tolerance_m", PortType::F64, "arrival tolerance, m").with_default(0.3).with_range(0.01, 10.0))
    .port(
        PortSpec::input(
            "standoff_m",
            PortType::F64,
            "stop this far short of the first waypoint, on the chain, facing it (0: on top of it), m",
        )
        .with_default(0.0)
        .with_range(0.0, 10.0),
    )
}

/// The stop short of `first` by `standoff_m` towards `second`; `first` itself when the two
/// are less than 0.2 m apart (no direction) or `standoff_m` is 0.
fn standoff_point(first: [f64; 3], second: Option<[f64; 3]>, standoff_m: f64) -> [f64; 3] {
    let Some(second) = second else {
        return first;
    };
    let d = horizontal_distance(first, second);
    if d < 0.2 || standoff_m <= 0.0 {
        return first;
    }
    let k = standoff_m / d;
    [
        first[0] + k * (second[0] - first[0]),
        first[1] + k * (second[1] - first[1]),
        first[2],
    ]
}

impl Leaf for GoToChainStart {
    fn start(&mut self, ctx: &mut LeafCtx<'_>) -> LeafResult {
        let standoff_m: f64 = ctx.input("standoff_m")?;
        // The planner lists visited waypoints first, in the order they were visited.
        let visited = self.link.borrow().visited_waypoints();
        let (first, second) = (visited.first().copied(), visited.get(1).copied());
        let Some(first) = first else {
            return Err(ctx.failure("no_waypoint", "no link waypoint has been visited yet"));
        };
        self.target_ned_m = standoff_point(first, second, standoff_m);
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

#[cfg(test)]
mod tests {
    use super::standoff_point;

    #[test]
    fn the_standoff_lies_on_the_chain_towards_the_second_waypoint() {
        let first = [1.0, 2.0, 15.0];
        let p = standoff_point(first, Some([1.0, 3.0, 15.2]), 1.5);
        assert!(
            (p[0] - 1.0).abs() < 1e-12 && (p[1] - 3.5).abs() < 1e-12,
            "{p:?}"
        );
        assert_eq!(p[2], 15.0);
        // No direction, or no standoff: the first waypoint itself.
        assert_eq!(standoff_point(first, None, 1.5), first);
        assert_eq!(standoff_point(first, Some([1.1, 2.0, 15.0]), 1.5), first);
        assert_eq!(standoff_point(first, Some([1.0, 3.0, 15.0]), 0.0), first);
    }
}
