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
//!
//! Across a gap where the chain bends (the links' own detected orientations on the two sides
//! differ by [`CORNER_MIN_RAD`] or more), the way goes by the corner: the point where the two
//! straight stretches, each along its links' axis, meet ([`corner_between`]). A chain lies in
//! straight stretches between bends, and the links at a bend are the hardest to detect (bend
//! world, seed 1: the corner link and its neighbours were never detected, and the straight
//! hop across the gap passed 0.4 m inside the corner, missing them).

use catena_engine::{Halt, Leaf, LeafCtx, LeafKind, LeafResult, PortSpec, PortType, Status};

use crate::vehicle::{horizontal_distance, wrap_pi, MotionRequest, Shared, StopOnHalt};

/// The vehicle settles within this of the last waypoint before succeeding, m.
const SETTLE_TOLERANCE_M: f64 = 0.1;

struct FollowLinkWaypoints {
    link: Shared,
    all_visited_since_s: Option<f64>,
    /// The gap being crossed: its far side (NED m), the corner on the way (if the chain bends
    /// there) and whether the vehicle has reached it.
    gap: Option<GapCrossing>,
    stop: StopOnHalt,
}

#[derive(Debug, Clone, Copy)]
struct GapCrossing {
    to: [f64; 3],
    corner: Option<[f64; 3]>,
    corner_reached: bool,
}

/// The two sides of a gap count as a bend when their axes differ by this, rad (25 deg: the
/// links of a straight, slack chain lie within about 10 deg of its line).
pub const CORNER_MIN_RAD: f64 = 0.44;
/// A corner closer than this to the straight hop is not worth the detour, m.
const CORNER_MIN_DETOUR_M: f64 = 0.15;
/// The gap crossed is the same while its far side moves less than this, m.
const GAP_SAME_M: f64 = 0.3;

/// The corner of a chain that bends across a gap: where the line through `v` along `axis_v`
/// meets the line through `w` along `axis_w` (NED m, x y; axes in rad, modulo pi). `None`
/// when the axes differ by less than [`CORNER_MIN_RAD`], or the meeting point is not between
/// the two sides (farther from either than they are from each other, or behind either of
/// them), or it lies within [`CORNER_MIN_DETOUR_M`] of the straight hop.
pub fn corner_between(v: [f64; 2], axis_v: f64, w: [f64; 2], axis_w: f64) -> Option<[f64; 2]> {
    // Axes are modulo pi: doubled, their difference wraps like a direction's.
    if 0.5 * wrap_pi(2.0 * (axis_w - axis_v)).abs() < CORNER_MIN_RAD {
        return None;
    }
    let cross = |a: (f64, f64), b: (f64, f64)| a.0 * b.1 - a.1 * b.0;
    let (u1, u2) = ((axis_v.cos(), axis_v.sin()), (axis_w.cos(), axis_w.sin()));
    let b = (w[0] - v[0], w[1] - v[1]);
    // v + s u1 = w + t u2 (the lines are not parallel: the axes differ by CORNER_MIN_RAD).
    let s = cross(b, u2) / cross(u1, u2);
    let x = [v[0] + s * u1.0, v[1] + s * u1.1];
    let gap = b.0.hypot(b.1);
    let from_v = (x[0] - v[0], x[1] - v[1]);
    let from_w = (x[0] - w[0], x[1] - w[1]);
    let ahead_of_v = from_v.0 * b.0 + from_v.1 * b.1 > 0.0;
    let ahead_of_w = from_w.0 * b.0 + from_w.1 * b.1 < 0.0;
    if !(ahead_of_v && ahead_of_w)
        || from_v.0.hypot(from_v.1) > gap
        || from_w.0.hypot(from_w.1) > gap
    {
        return None;
    }
    // Distance of the corner from the hop v-w.
    let detour = cross(from_v, b).abs() / gap.max(1e-9);
    (detour >= CORNER_MIN_DETOUR_M).then_some(x)
}

pub fn kind(link: Shared) -> LeafKind {
    LeafKind::action(
        "FollowLinkWaypoints",
        "Visit the planner's link waypoints in order; succeeds when the last one is reached and no new one appears for settle_s",
        move |_| {
            Ok(Box::new(FollowLinkWaypoints {
                link: link.clone(),
                all_visited_since_s: None,
                gap: None,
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

impl FollowLinkWaypoints {
    /// The point to head for instead of `goal` when the vehicle at `p` crosses a gap (`goal`
    /// more than `hop_m` away) where the chain bends: the corner, until the vehicle has been
    /// within `reached_m` of it, or within `hop_m` of the far side. The near side of the gap is
    /// the visited waypoint nearest the vehicle, when it is within `hop_m` as the crossing
    /// starts (not the last visited: after a turn-around that found links beyond the start,
    /// the vehicle comes back over links visited long before; bend world, seed 1, with
    /// landmark anchoring, the crossing at 440 s went straight, 0.73 m inside the corner). (A bend is an arc inside the corner of its two straight stretches: keeping on to
    /// the corner point within 0.1 m, even within a hop of the far side, overshot it and lost
    /// links on bend seeds 1-3: 17, 17, 15 -> 15, 15, 11 visited.)
    fn by_the_corner(
        &mut self,
        link: &crate::vehicle::VehicleLink,
        p: [f64; 3],
        goal: [f64; 3],
        hop_m: f64,
        reached_m: f64,
    ) -> [f64; 3] {
        if hop_m <= 0.0 || horizontal_distance(p, goal) <= hop_m {
            self.gap = None;
            return goal;
        }
        let same = self
            .gap
            .is_some_and(|g| horizontal_distance(g.to, goal) <= GAP_SAME_M);
        if !same {
            let corner = link
                .nearest_visited_link_axis(p)
                .filter(|(v, _)| horizontal_distance(*v, p) <= hop_m)
                .and_then(|(v, axis_v)| {
                    let axis_w = link.link_axis_at(goal)?;
                    corner_between([v[0], v[1]], axis_v, [goal[0], goal[1]], axis_w)
                })
                .map(|x| [x[0], x[1], goal[2]]);
            if let Some(x) = corner {
                tracing::debug!(
                    ?x,
                    ?goal,
                    "FollowLinkWaypoints: across the gap by the corner"
                );
            }
            self.gap = Some(GapCrossing {
                to: goal,
                corner,
                corner_reached: false,
            });
        }
        let Some(g) = self.gap.as_mut() else {
            return goal;
        };
        g.to = goal;
        match g.corner {
            Some(x) if !g.corner_reached => {
                if horizontal_distance(p, x) <= reached_m {
                    g.corner_reached = true;
                    goal
                } else {
                    x
                }
            }
            _ => goal,
        }
    }
}

impl Leaf for FollowLinkWaypoints {
    fn start(&mut self, ctx: &mut LeafCtx<'_>) -> LeafResult {
        self.all_visited_since_s = None;
        self.gap = None;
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
        let shared = self.link.clone();
        let mut link = shared.borrow_mut();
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
            let goal = match link.nav().map(|n| n.position_ned_m) {
                Some(p) => {
                    let goal = next_on_route(p, w, &known, route_hop_m, tolerance_m);
                    self.by_the_corner(&link, p, goal, route_hop_m, tolerance_m)
                }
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
        self.gap = None;
        self.stop.halt(&mut self.link.borrow_mut(), ctx.path())
    }
}

#[cfg(test)]
mod tests {
    use super::{corner_between, next_on_route};

    #[test]
    fn the_corner_is_where_the_two_straight_stretches_meet() {
        use std::f64::consts::FRAC_PI_2;
        // East along x = 0 up to a corner at (0, 2), then north: the near side at (0, 1)
        // (axis east), the far side at (1, 2) (axis north, given as the opposite direction:
        // axes are modulo pi).
        let x = corner_between([0.0, 1.0], FRAC_PI_2, [1.0, 2.0], std::f64::consts::PI)
            .expect("a corner");
        assert!(x[0].abs() < 1e-9 && (x[1] - 2.0).abs() < 1e-9, "{x:?}");
        // A straight chain (the axes within 25 deg): none.
        assert!(corner_between([0.0, 0.0], 0.0, [2.0, 0.3], 0.3).is_none());
        // The lines meet behind the near side, away from the far one: none.
        assert!(corner_between([0.0, 0.0], FRAC_PI_2, [2.0, 1.0], FRAC_PI_2 / 2.0).is_none());
        // The corner next to the hop (the far side just past it): not worth the detour.
        assert!(corner_between([0.0, 1.0], FRAC_PI_2, [0.1, 2.0], 0.0).is_none());
    }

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
