//! `FollowLinkWaypoints`: go from link waypoint to link waypoint as the planner orders them
//! (paper 2.3, the xyz half of the dual controller).
//!
//! The planner decides which waypoint is current and marks it visited when the vehicle is
//! within its tolerance; this leaf sends the vehicle there at the following speed. When every
//! waypoint is visited it settles on top of the last one (within 0.1 m) and waits `settle_s`
//! for new ones, then succeeds (the last waypoint is reached; after 3 `settle_s` at most). Fails `planner_silent` if the planner stops publishing, `bad_input` for a negative `route_hop_m`.
//!
//! Beyond the paper: the way to the current waypoint goes along the chain. A waypoint can be
//! far from the vehicle (a link confirmed late, in the middle of the chain, or past a bend
//! after a turn-around); straight there would cross the seabed beside the chain, across the
//! inside of a bend. The vehicle goes by the known waypoints (visited or not): the shortest
//! path to it where a hop longer than `route_hop_m` (a gap of undetected links) counts double,
//! so that it keeps to the chain it knows and crosses the shortest gaps.

use catena_engine::{Halt, Leaf, LeafCtx, LeafKind, LeafResult, PortSpec, PortType, Status};

use crate::vehicle::{horizontal_distance, MotionRequest, Shared, StopOnHalt};

/// The vehicle settles within this of the last waypoint before succeeding, m.
const SETTLE_TOLERANCE_M: f64 = 0.1;

struct FollowLinkWaypoints {
    link: Shared,
    all_visited_since_s: Option<f64>,
    stop: StopOnHalt,
}

pub fn kind(link: Shared) -> LeafKind {
    LeafKind::action(
        "FollowLinkWaypoints",
        "Visit the planner's link waypoints in order; succeeds when the last one is reached and no new one appears for settle_s",
        move |_| {
            Ok(Box::new(FollowLinkWaypoints {
                link: link.clone(),
                all_visited_since_s: None,
                stop: StopOnHalt::default(),
            }))
        },
    )
    .port(PortSpec::input("speed_m_s", PortType::F64, "following speed, m/s").with_default(0.1).with_range(0.01, 1.0))
    .port(PortSpec::input("altitude_m", PortType::F64, "altitude above the seabed, m").with_default(1.0).with_range(0.2, 100.0))
    .port(PortSpec::input("tolerance_m", PortType::F64, "arrival tolerance sent to the controller, m").with_default(0.3).with_range(0.01, 10.0))
    .port(PortSpec::input("settle_s", PortType::F64, "hold time at the last waypoint before succeeding, s").with_default(3.0).with_range(0.0, 3600.0))
    .port(PortSpec::input("planner_timeout_s", PortType::F64, "fail when the planner is silent this long, s").with_default(5.0).with_range(0.01, 1e6))
    .port(PortSpec::input("route_hop_m", PortType::F64, "go to the current waypoint by the known waypoints when they are at most this far apart, m (0 = straight there)").with_default(1.2).with_range(0.0, 1000.0))
    .port(PortSpec::output("current", PortType::I64, "index of the waypoint being approached"))
    .port(PortSpec::output("count", PortType::I64, "number of link waypoints"))
}

/// A hop longer than `route_hop_m` costs this many times its length.
const GAP_COST: f64 = 2.0;

/// The next point to head for on the way from `vehicle` to `target` (NED m): the first point
/// farther than `reached_m` from the vehicle on the cheapest path through `known` (Dijkstra
/// from the vehicle; a hop costs its horizontal length, [`GAP_COST`] times that when longer
/// than `hop_m`). `target` itself when it is within a hop or `hop_m` <= 0.
pub fn next_on_route(
    vehicle: [f64; 3],
    target: [f64; 3],
    known: &[[f64; 3]],
    hop_m: f64,
    reached_m: f64,
) -> [f64; 3] {
    if hop_m <= 0.0 || horizontal_distance(vehicle, target) <= hop_m {
        return target;
    }
    // Nodes: 0 the vehicle, 1 the target, then the known waypoints.
    let nodes: Vec<[f64; 3]> = [vehicle, target]
        .into_iter()
        .chain(known.iter().copied())
        .collect();
    let n = nodes.len();
    let mut dist = vec![f64::INFINITY; n];
    let mut prev = vec![usize::MAX; n];
    let mut done = vec![false; n];
    dist[0] = 0.0;
    loop {
        let mut u = None;
        for k in 0..n {
            if !done[k] && dist[k].is_finite() && u.is_none_or(|j: usize| dist[k] < dist[j]) {
                u = Some(k);
            }
        }
        let Some(u) = u else { break };
        done[u] = true;
        if u == 1 {
            break;
        }
        for k in 0..n {
            let d = horizontal_distance(nodes[u], nodes[k]);
            let cost = if d <= hop_m { d } else { GAP_COST * d };
            if !done[k] && dist[u] + cost < dist[k] {
                dist[k] = dist[u] + cost;
                prev[k] = u;
            }
        }
    }
    let mut path = vec![1];
    while let Some(&k) = path.last() {
        match prev[k] {
            0 | usize::MAX => break,
            p => path.push(p),
        }
    }
    path.iter()
        .rev()
        .map(|&k| nodes[k])
        .find(|p| horizontal_distance(vehicle, *p) > reached_m)
        .map(|p| [p[0], p[1], target[2]])
        .unwrap_or(target)
}

impl Leaf for FollowLinkWaypoints {
    fn start(&mut self, ctx: &mut LeafCtx<'_>) -> LeafResult {
        self.all_visited_since_s = None;
        self.running(ctx)
    }

    fn running(&mut self, ctx: &mut LeafCtx<'_>) -> LeafResult {
        let speed_m_s: f64 = ctx.input("speed_m_s")?;
        let altitude_m: f64 = ctx.input("altitude_m")?;
        let tolerance_m: f64 = ctx.input("tolerance_m")?;
        let settle_s: f64 = ctx.input("settle_s")?;
        let timeout_s: f64 = ctx.input("planner_timeout_s")?;
        let route_hop_m: f64 = ctx.input("route_hop_m")?;
        let now = ctx.now_s();
        let mut link = self.link.borrow_mut();
        match link.waypoints_age_s() {
            Some(age) if age <= timeout_s => {}
            Some(age) => {
                return Err(ctx.failure(
                    "planner_silent",
                    format!("no waypoints from the planner for {age:.1} s"),
                ))
            }
            None => {
                link.request_motion(MotionRequest::Hold);
                return Ok(Status::Running);
            }
        }
        let Some(wps) = link.waypoints().copied() else {
            return Ok(Status::Running);
        };
        ctx.output("current", wps.current as i64)?;
        ctx.output("count", wps.count as i64)?;
        if wps.current < wps.count {
            self.all_visited_since_s = None;
            let w = wps.waypoints[wps.current as usize].position_ned_m;
            let known: Vec<[f64; 3]> = wps.as_slice().iter().map(|p| p.position_ned_m).collect();
            let goal = match link.nav() {
                Some(nav) => next_on_route(nav.position_ned_m, w, &known, route_hop_m, tolerance_m),
                None => w,
            };
            link.request_motion(MotionRequest::Waypoint {
                target_ned_m: goal,
                altitude_m: Some(altitude_m),
                speed_m_s,
                tolerance_m,
            });
            return Ok(Status::Running);
        }
        let since = *self.all_visited_since_s.get_or_insert(now);
        let Some(last) = wps.as_slice().last().map(|w| w.position_ned_m) else {
            link.request_motion(MotionRequest::Hold);
            return Ok(Status::Running);
        };
        // The planner marks a waypoint visited at the arrival tolerance; the last one is where
        // the vehicle stops and looks around, so it settles on top of it.
        let on_it = link
            .nav()
            .map(|n| horizontal_distance(n.position_ned_m, last) <= SETTLE_TOLERANCE_M)
            .unwrap_or(false);
        if on_it {
            link.request_motion(MotionRequest::Hold);
        } else {
            link.request_motion(MotionRequest::Waypoint {
                target_ned_m: last,
                altitude_m: Some(altitude_m),
                speed_m_s,
                tolerance_m: SETTLE_TOLERANCE_M,
            });
        }
        let settled = now - since >= settle_s && (on_it || now - since >= 3.0 * settle_s);
        if settled {
            return Ok(Status::Success);
        }
        Ok(Status::Running)
    }

    fn halt(&mut self, ctx: &mut LeafCtx<'_>) -> Halt {
        self.all_visited_since_s = None;
        self.stop.halt(&mut self.link.borrow_mut(), ctx.path())
    }
}

#[cfg(test)]
mod tests {
    use super::next_on_route;

    #[test]
    fn a_far_waypoint_is_reached_along_the_chain_round_a_bend() {
        // Chain east along y = 0 to (0, 2), then north to (2, 2); the vehicle at (0, 0.5).
        let known = [
            [0.0, 0.0, 10.0],
            [0.0, 1.0, 10.0],
            [0.0, 2.0, 10.0],
            [1.0, 2.0, 10.0],
            [2.0, 2.0, 10.0],
        ];
        let v = [0.0, 0.5, 9.0];
        let target = [2.0, 2.0, 10.0];
        assert_eq!(next_on_route(v, target, &known, 1.2, 0.3), [0.0, 1.0, 10.0]);
        // On that waypoint (within the tolerance): the next one.
        let v = [0.1, 1.1, 9.0];
        assert_eq!(next_on_route(v, target, &known, 1.2, 0.3), [0.0, 2.0, 10.0]);
        // Within a hop: straight there.
        let v = [1.2, 2.0, 9.0];
        assert_eq!(next_on_route(v, target, &known, 1.2, 0.3), target);
        // A gap (the corner links not detected): along the known chain up to it, then across.
        let gap = [
            [0.0, 0.0, 10.0],
            [0.0, 1.0, 10.0],
            [0.0, 2.0, 10.0],
            [1.5, 2.5, 10.0],
            [2.0, 2.5, 10.0],
        ];
        let t = [2.0, 2.5, 10.0];
        assert_eq!(
            next_on_route([0.0, 0.0, 9.0], t, &gap, 1.2, 0.3),
            [0.0, 1.0, 10.0]
        );
        assert_eq!(
            next_on_route([0.0, 1.0, 9.0], t, &gap, 1.2, 0.3),
            [0.0, 2.0, 10.0]
        );
        assert_eq!(
            next_on_route([0.0, 2.0, 9.0], t, &gap, 1.2, 0.3),
            [1.5, 2.5, 10.0]
        );
        // Nothing known on the way: straight there.
        assert_eq!(
            next_on_route([0.0, 0.0, 9.0], target, &[], 1.2, 0.3),
            target
        );
        assert_eq!(
            next_on_route([0.0, 0.5, 9.0], target, &known, 0.0, 0.3),
            target
        );
    }
}
