//! `GoToChainStart`: go back to the first waypoint visited, where the following began, and
//! succeed there.
//!
//! Beyond the paper: a survey leg may cross the chain anywhere along it, and following goes
//! one way from there. Back at the first waypoint, a `TurnAround` (which does not look back
//! along the links already visited) looks the other way along the chain. Fails `no_waypoint`
//! when no waypoint has been visited, `nav_unavailable` without a navigation estimate.
//!
//! With `standoff_m` > 0 it stops that far short of the first waypoint, on the chain (towards
//! the second waypoint visited), facing the first: the sonar shows the seabed only from ~1.8 m
//! ahead of the vehicle, so a link just beyond the first waypoint is in view from there and
//! not from on top of it. It arrives facing along its way; when that is more than
//! `face_within_deg` off the first waypoint (default 180: never), it turns there to face it
//! before it succeeds. Bend world, seed 5: the vehicle came to the stop from the start's side,
//! heading away from it, and the look-around about that heading (+-90 deg) never looked past
//! the start. Measured in `trees/horizontal.yaml` with the look's approach (`TurnAround`'s
//! `approach_m`): with 90 deg, bend seed 5 went from 5 to 11 of 17 links visited, but bend
//! seed 6 from 17 to 8 (it turned away from the corner it had just reached, and the northern
//! stretch beyond it was never looked at again); turning always (0), straight seed 5 visited
//! 9 of 13 links instead of 12 as well. Output `turned` says whether it turned there, so that
//! a mission can look about the heading it arrived on first and, only when that finds nothing,
//! run a second `GoToChainStart` (already at the stop: it only turns) and look again when it
//! turned (`trees/horizontal.yaml`).
//!
//! The way back runs along the chain (`route_gap_m` > 0): through the visited waypoints, from
//! the one nearest the vehicle to the one nearest the stop, each hop between two of them at most
//! `route_gap_m` apart, cut to its corners. Of such paths it takes the one with the least sum
//! of squared hops: link by link where the links are a pitch apart, one hop across a stretch
//! with no waypoint (links missed at a bend). A bent chain is not crossed at its corner, and
//! the sonar keeps the links in view on the way. Straight to the stop when the visited
//! waypoints do not join up (a gap longer than `route_gap_m`).

use catena_engine::{Halt, Leaf, LeafCtx, LeafKind, LeafResult, PortSpec, PortType, Status};

use crate::vehicle::{horizontal_distance, wrap_pi, MotionRequest, Shared, StopOnHalt};

struct GoToChainStart {
    link: Shared,
    /// The points still to reach, NED m, the stop last; never empty while running.
    route_ned_m: Vec<[f64; 3]>,
    /// With a standoff: the heading from the stop to the first waypoint (NED yaw, rad), which
    /// the vehicle turns to at the stop when it arrives more than `face_within_deg` off it.
    face_yaw_rad: Option<f64>,
    /// At the stop, turning to face the first waypoint.
    turning: bool,
    stop: StopOnHalt,
}

/// Turning at the stop, the vehicle faces the first waypoint within this before the leaf
/// succeeds, rad (10 deg; the ARIS window is 30 deg wide).
const FACE_TOLERANCE_RAD: f64 = 10.0 * std::f64::consts::PI / 180.0;

/// A route point farther than this from the straight line between its neighbours is a corner
/// and is kept, m.
const CORNER_TOLERANCE_M: f64 = 0.15;

pub fn kind(link: Shared) -> LeafKind {
    LeafKind::action(
        "GoToChainStart",
        "Go back to the first link waypoint visited (where the following began); succeed there",
        move |_| {
            Ok(Box::new(GoToChainStart {
                link: link.clone(),
                route_ned_m: Vec::new(),
                face_yaw_rad: None,
                turning: false,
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
    .port(
        PortSpec::input(
            "face_within_deg",
            PortType::F64,
            "at the stop, turn to face the first waypoint when heading farther than this off it (180: never), deg",
        )
        .with_default(180.0)
        .with_range(0.0, 180.0),
    )
    .port(
        PortSpec::input(
            "route_gap_m",
            PortType::F64,
            "go back along the visited waypoints, hops of at most this (0: straight to the stop), m",
        )
        .with_default(3.0)
        .with_range(0.0, 10.0),
    )
    .port(PortSpec::output(
        "turned",
        PortType::Bool,
        "true when it turned at the stop to face the first waypoint (it arrived farther than face_within_deg off it)",
    ))
}

/// The way back, NED m: the corners of the path through `visited` with the least sum of
/// squared hops (each at most `gap_m`) from the visited waypoint nearest `from` to the one
/// nearest `stop`, that last one replaced by `stop`. Just `[stop]` when `gap_m` is 0, there
/// are fewer than two visited waypoints or the path does not exist.
fn route_back(from: [f64; 3], visited: &[[f64; 3]], stop: [f64; 3], gap_m: f64) -> Vec<[f64; 3]> {
    let n = visited.len();
    if gap_m <= 0.0 || n < 2 {
        return vec![stop];
    }
    let nearest = |q: [f64; 3]| {
        (0..n).min_by(|&a, &b| {
            horizontal_distance(q, visited[a]).total_cmp(&horizontal_distance(q, visited[b]))
        })
    };
    let (Some(start), Some(goal)) = (nearest(from), nearest(stop)) else {
        return vec![stop];
    };
    // Dijkstra over at most a few hundred waypoints: O(n^2) is fine.
    let mut dist = vec![f64::INFINITY; n];
    let mut prev = vec![usize::MAX; n];
    let mut done = vec![false; n];
    dist[start] = 0.0;
    while let Some(u) = (0..n)
        .filter(|&i| !done[i] && dist[i].is_finite())
        .min_by(|&a, &b| dist[a].total_cmp(&dist[b]))
    {
        done[u] = true;
        if u == goal {
            break;
        }
        for v in 0..n {
            let d = horizontal_distance(visited[u], visited[v]);
            if !done[v] && d <= gap_m && dist[u] + d * d < dist[v] {
                dist[v] = dist[u] + d * d;
                prev[v] = u;
            }
        }
    }
    if !dist[goal].is_finite() {
        return vec![stop];
    }
    let mut path = vec![visited[goal]];
    let mut at = goal;
    while at != start {
        at = prev[at];
        path.push(visited[at]);
    }
    path.reverse();
    let mut route = corners(&path, CORNER_TOLERANCE_M);
    route.pop();
    route.push(stop);
    route
}

/// The points of `path` (both ends always) that lie more than `tolerance_m` off the straight
/// line their neighbours make (Douglas-Peucker, horizontal).
fn corners(path: &[[f64; 3]], tolerance_m: f64) -> Vec<[f64; 3]> {
    fn off_line(p: [f64; 3], a: [f64; 3], b: [f64; 3]) -> f64 {
        let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
        let len = dx.hypot(dy);
        if len < 1e-9 {
            return horizontal_distance(p, a);
        }
        ((p[0] - a[0]) * dy - (p[1] - a[1]) * dx).abs() / len
    }
    fn keep(path: &[[f64; 3]], tolerance_m: f64, out: &mut Vec<[f64; 3]>) {
        let (a, b) = (path[0], path[path.len() - 1]);
        let far = (1..path.len() - 1)
            .map(|i| (i, off_line(path[i], a, b)))
            .max_by(|x, y| x.1.total_cmp(&y.1));
        match far {
            Some((i, d)) if d > tolerance_m => {
                keep(&path[..=i], tolerance_m, out);
                keep(&path[i..], tolerance_m, out);
            }
            _ => out.push(b),
        }
    }
    let Some(&first) = path.first() else {
        return Vec::new();
    };
    let mut out = vec![first];
    if path.len() > 1 {
        keep(path, tolerance_m, &mut out);
    }
    out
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
        let route_gap_m: f64 = ctx.input("route_gap_m")?;
        // The planner lists visited waypoints first, in the order they were visited.
        let link = self.link.borrow();
        let visited = link.visited_waypoints();
        let (first, second) = (visited.first().copied(), visited.get(1).copied());
        let Some(first) = first else {
            return Err(ctx.failure("no_waypoint", "no link waypoint has been visited yet"));
        };
        let Some(position) = link.nav().map(|n| n.position_ned_m) else {
            return Err(ctx.failure("nav_unavailable", "no valid navigation estimate"));
        };
        drop(link);
        let stop = standoff_point(first, second, standoff_m);
        self.face_yaw_rad = (horizontal_distance(stop, first) > 1e-9)
            .then(|| (first[1] - stop[1]).atan2(first[0] - stop[0]));
        self.route_ned_m = route_back(position, &visited, stop, route_gap_m);
        self.turning = false;
        ctx.output("turned", false)?;
        self.running(ctx)
    }

    fn running(&mut self, ctx: &mut LeafCtx<'_>) -> LeafResult {
        let altitude_m: f64 = ctx.input("altitude_m")?;
        let speed_m_s: f64 = ctx.input("speed_m_s")?;
        let tolerance_m: f64 = ctx.input("tolerance_m")?;
        let face_within = ctx.input::<f64>("face_within_deg")?.to_radians();
        let mut link = self.link.borrow_mut();
        let Some((position, yaw_rad)) =
            link.nav().map(|n| (n.position_ned_m, n.orientation_rad[2]))
        else {
            return Err(ctx.failure("nav_unavailable", "no valid navigation estimate"));
        };
        // Reached points leave the route; the last one (the stop) ends the leaf, once the
        // vehicle faces the first waypoint from there closely enough. It arrives facing along
        // its way, which may be away from the start (it came from the start's side: a
        // turn-around backed off past it), and the look-around that follows sweeps about that
        // heading.
        while let Some(&next) = self.route_ned_m.first() {
            if horizontal_distance(position, next) > tolerance_m {
                break;
            }
            if self.route_ned_m.len() == 1 {
                let Some(face) = self.face_yaw_rad else {
                    return Ok(Status::Success);
                };
                let off = wrap_pi(yaw_rad - face).abs();
                if !self.turning && off <= face_within {
                    return Ok(Status::Success);
                }
                if !self.turning {
                    self.turning = true;
                    ctx.output("turned", true)?;
                }
                if off <= FACE_TOLERANCE_RAD {
                    return Ok(Status::Success);
                }
                link.request_motion(MotionRequest::Pose {
                    target_ned_m: next,
                    altitude_m: Some(altitude_m),
                    yaw_rad: face,
                    tolerance_m,
                });
                return Ok(Status::Running);
            }
            self.route_ned_m.remove(0);
        }
        let Some(&target_ned_m) = self.route_ned_m.first() else {
            return Ok(Status::Success);
        };
        link.request_motion(MotionRequest::Waypoint {
            target_ned_m,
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
    use super::{corners, route_back, standoff_point};
    use crate::vehicle::horizontal_distance;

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

    /// A chain along north from (0, 0) to (4, 0), then east to (4, 4): pitch 0.5 m.
    fn bent_chain() -> Vec<[f64; 3]> {
        let mut v: Vec<[f64; 3]> = (0..=8).map(|i| [0.5 * i as f64, 0.0, 15.0]).collect();
        v.extend((1..=8).map(|i| [4.0, 0.5 * i as f64, 15.0]));
        v
    }

    #[test]
    fn the_way_back_follows_the_chain_round_its_bend_corner_to_corner() {
        let visited = bent_chain();
        let stop = standoff_point(visited[0], Some(visited[1]), 1.5);
        // From past the far end: along the second stretch, round the corner, down the first
        // stretch to the stop. Every point of every leg stays within 0.36 m of a link
        // (straight across, the leg passes 2.3 m off the bend).
        let r = route_back([4.2, 4.3, 14.0], &visited, stop, 3.0);
        assert_eq!(r.first(), Some(&[4.0, 4.0, 15.0]), "{r:?}");
        assert_eq!(r.last(), Some(&stop), "{r:?}");
        assert!(r.len() <= 4, "corners only: {r:?}");
        let off_chain = |p: [f64; 3]| {
            visited
                .iter()
                .map(|v| horizontal_distance(p, *v))
                .fold(f64::INFINITY, f64::min)
        };
        for leg in r.windows(2) {
            for k in 0..=20 {
                let f = k as f64 / 20.0;
                let p = [
                    leg[0][0] + f * (leg[1][0] - leg[0][0]),
                    leg[0][1] + f * (leg[1][1] - leg[0][1]),
                    15.0,
                ];
                assert!(off_chain(p) < 0.36, "{p:?} on {leg:?}");
            }
        }
        // Straight when asked, or when a gap splits the visited waypoints.
        assert_eq!(
            route_back([4.2, 4.3, 14.0], &visited, stop, 0.0),
            vec![stop]
        );
        assert_eq!(
            route_back([4.2, 4.3, 14.0], &visited, stop, 0.4),
            vec![stop]
        );
        // Already on the first stretch, nearer the start than the stop: on to the stop.
        assert_eq!(
            route_back([0.9, 0.1, 14.0], &visited, stop, 1.0),
            vec![[1.0, 0.0, 15.0], stop]
        );
        // The links round the bend missed (no waypoint from (3, 0) to (4, 1)): one hop across
        // that gap, the rest link by link.
        let gapped: Vec<[f64; 3]> = visited
            .iter()
            .copied()
            .filter(|p| !(p[0] > 3.2 && p[1] < 0.8))
            .collect();
        let r = route_back([4.2, 4.3, 14.0], &gapped, stop, 3.0);
        assert_eq!(
            r,
            vec![[4.0, 4.0, 15.0], [4.0, 1.0, 15.0], [3.0, 0.0, 15.0], stop],
            "{r:?}"
        );
    }

    #[test]
    fn the_way_back_skips_the_links_visited_after_a_look_at_the_start() {
        // Visited: the crossing at (0, 0), north to (2, 0), then (after a look at the start)
        // south to (-2, 0). From the south end the way back to the crossing goes north along
        // the chain, not through the north end visited before.
        let mut visited: Vec<[f64; 3]> = (0..=4).map(|i| [0.5 * i as f64, 0.0, 15.0]).collect();
        visited.extend((1..=4).map(|i| [-0.5 * i as f64, 0.0, 15.0]));
        let r = route_back([-2.1, 0.0, 14.0], &visited, visited[0], 1.0);
        assert_eq!(r, vec![[-2.0, 0.0, 15.0], visited[0]], "{r:?}");
        // The stop 1 m short of the crossing towards the second waypoint visited (north):
        // from the south end, along the chain through the crossing to it.
        let stop = standoff_point(visited[0], Some(visited[1]), 1.0);
        let r = route_back([-2.1, 0.0, 14.0], &visited, stop, 1.0);
        assert_eq!(r, vec![[-2.0, 0.0, 15.0], stop], "{r:?}");
    }

    #[test]
    fn corners_keep_the_ends_and_the_bends_only() {
        let c = corners(&bent_chain(), 0.15);
        assert_eq!(
            c,
            vec![[0.0, 0.0, 15.0], [4.0, 0.0, 15.0], [4.0, 4.0, 15.0]],
            "{c:?}"
        );
        assert!(corners(&[], 0.15).is_empty());
        assert_eq!(corners(&[[1.0, 2.0, 3.0]], 0.15), vec![[1.0, 2.0, 3.0]]);
    }
}
