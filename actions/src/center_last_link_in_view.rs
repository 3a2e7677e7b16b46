//! `CenterLastLinkInView`: keep the farthest perceivable link in the middle of the FLS field of
//! view (paper 2.3, the yaw-rate half of the dual controller). Runs until halted; it only adds
//! a look-at point to the motion another leaf requests in the same tick. Fails `bad_input` for a
//! negative `span_min_range_m` or `span_gap_m`, or a `max_offset_deg` outside [0, 45].
//!
//! Beyond the paper: when the farthest link is closer than `lookahead_m` (horizontally) and the
//! detections around it agree on the chain's direction, the look-at point is carried on along
//! that direction, away from the vehicle, to `lookahead_m` from it. Near the farthest link the
//! sonar then looks where the next links must be instead of at a link about to leave the
//! window, which turns the vehicle onto the chain after a survey crossing and keeps the chain
//! ahead through bends.
//!
//! Also beyond the paper: the unvisited waypoints between the vehicle and the farthest link
//! stay in view too. Aiming at the farthest link alone, at a bend the nearer links of the
//! chain (those before the corner, seen at the side) drift to the edge of the 30 deg fan, where
//! the detector cannot see them, and the follower then cuts the corner. The look-at direction
//! is the middle of the bearings of the farthest link and of the unvisited waypoints from
//! `span_min_range_m` out (nearer ones are under the sonar's near edge), but never more than
//! `max_offset_deg` from the farthest link, which stays in view. Only across a gap: while the
//! waypoints in view and the farthest link are one chain in hops of `span_gap_m`, the look-at
//! is the paper's.
//!
//! Across such a gap, when the chain bends in it, the chain's straight continuation past the
//! last waypoint visited counts as one of those waypoints: the point `lookahead_m` ahead of the
//! vehicle on the line through that waypoint along its links' orientation (see
//! [`continuation_point`]). Bend world, seed 3: from the third link a turn-around sweep saw the
//! link just past the 70 deg corner, 3.4 m away; heading for it with the sonar on it, the five
//! links before the corner stayed on the inside of the chord, outside the fan, and were never
//! detected. Bend seeds 1-6: 14, 13, 14, 7, 5 and 17 of 17 links visited without it, 15, 13,
//! 14, 14, 5 and 17 with it; the straight chain's runs are the same (its farthest link lies
//! within 12 deg of the continuation).

use catena_engine::{Leaf, LeafCtx, LeafKind, LeafResult, PortSpec, PortType, Status};

use std::f64::consts::FRAC_PI_4;

use crate::vehicle::{horizontal_distance, wrap_pi, Shared, RECENT_WINDOW_S};
/// A visited waypoint within this of the last one is its neighbour on the chain, m.
const NEIGHBOUR_M: f64 = 1.0;
/// The continuation counts only when the farthest link lies at least this far off it, seen
/// from the last visited waypoint, rad (12 deg; the chain bends in the gap).
const BEND_MIN_RAD: f64 = 0.21;

struct CenterLastLinkInView {
    link: Shared,
}

pub fn kind(link: Shared) -> LeafKind {
    LeafKind::action(
        "CenterLastLinkInView",
        "Turn so that the planner's farthest perceivable link stays in the middle of the sonar image (runs until halted)",
        move |_| Ok(Box::new(CenterLastLinkInView { link: link.clone() })),
    )
    .port(
        PortSpec::input(
            "lookahead_m",
            PortType::F64,
            "when the farthest link is nearer than this, look this far along the chain instead, m (0 = the paper's plain look-at)",
        )
        .with_default(2.0),
    )
    .port(
        PortSpec::input(
            "axis_radius_m",
            PortType::F64,
            "detections within this of the farthest link give the chain's local direction, m",
        )
        .with_default(1.5),
    )
    .port(
        PortSpec::input(
            "span_min_range_m",
            PortType::F64,
            "unvisited waypoints from this far out (horizontally) are kept in view with the farthest link, m",
        )
        .with_default(1.5),
    )
    .port(
        PortSpec::input(
            "span_gap_m",
            PortType::F64,
            "only when the waypoints in view and the farthest link are not one chain in hops of this (links missing between them), m",
        )
        .with_default(1.2),
    )
    .port(
        PortSpec::input(
            "max_offset_deg",
            PortType::F64,
            "the look-at direction stays within this of the farthest link, deg (0 = look at the farthest link only)",
        )
        .with_default(10.0),
    )
}

/// Turns the look-at point `target` about the vehicle so that the bearings of `target` and of
/// the `waypoints` (NED m) from `min_range_m` out to `target`'s distance (+0.5 m) are centred,
/// by at most `max_offset_rad`; waypoints more than 45 deg off `target`'s bearing do not
/// count (another part of the seabed, not the chain ahead). Only across a gap: when those
/// waypoints and the `farthest` link are one chain in hops of at most `gap_m`, the chain
/// ahead is known link by link and `target` is kept (the paper's look-at). The point keeps its
/// distance and depth.
pub fn span_look_at(
    vehicle_ned_m: [f64; 3],
    target_ned_m: [f64; 3],
    farthest_ned_m: [f64; 3],
    waypoints: impl IntoIterator<Item = [f64; 3]>,
    min_range_m: f64,
    gap_m: f64,
    max_offset_rad: f64,
) -> [f64; 3] {
    let (dx, dy) = (
        target_ned_m[0] - vehicle_ned_m[0],
        target_ned_m[1] - vehicle_ned_m[1],
    );
    let range = dx.hypot(dy);
    if max_offset_rad <= 0.0 || range < 1e-6 {
        return target_ned_m;
    }
    let bearing = dy.atan2(dx);
    let (mut lo, mut hi) = (0.0f64, 0.0f64);
    // The farthest link first, then the waypoints that count.
    let mut span = vec![farthest_ned_m];
    for w in waypoints {
        let d = horizontal_distance(vehicle_ned_m, w);
        if d < min_range_m || d > range + 0.5 {
            continue;
        }
        let rel = wrap_pi((w[1] - vehicle_ned_m[1]).atan2(w[0] - vehicle_ned_m[0]) - bearing);
        if rel.abs() <= FRAC_PI_4 {
            lo = lo.min(rel);
            hi = hi.max(rel);
            span.push(w);
        }
    }
    // One chain in hops of gap_m from the farthest link: nothing missing in between.
    let mut reached = vec![false; span.len()];
    reached[0] = true;
    let mut stack = vec![0];
    while let Some(i) = stack.pop() {
        for j in 0..span.len() {
            if !reached[j] && horizontal_distance(span[i], span[j]) <= gap_m {
                reached[j] = true;
                stack.push(j);
            }
        }
    }
    if reached.iter().all(|&r| r) {
        return target_ned_m;
    }
    let turn = (0.5 * (lo + hi)).clamp(-max_offset_rad, max_offset_rad);
    let (s, c) = (bearing + turn).sin_cos();
    [
        vehicle_ned_m[0] + range * c,
        vehicle_ned_m[1] + range * s,
        target_ned_m[2],
    ]
}

/// The chain's straight continuation past the last visited waypoint `last` (NED m), whose
/// links lie along `axis_rad` (modulo pi): the point `lookahead_m` beyond the vehicle's
/// projection on that line. It points away from the visited waypoints next to `last` (within
/// [`NEIGHBOUR_M`]), or, with none, towards `farthest`; `None` when neither says which way.
pub fn continuation_point(
    vehicle_ned_m: [f64; 3],
    last_ned_m: [f64; 3],
    axis_rad: f64,
    visited: &[[f64; 3]],
    farthest_ned_m: [f64; 3],
    lookahead_m: f64,
) -> Option<[f64; 3]> {
    let (ux, uy) = (axis_rad.cos(), axis_rad.sin());
    let along = |p: [f64; 3]| (p[0] - last_ned_m[0]) * ux + (p[1] - last_ned_m[1]) * uy;
    let behind: f64 = visited
        .iter()
        .filter(|v| {
            let d = horizontal_distance(**v, last_ned_m);
            d > 0.05 && d <= NEIGHBOUR_M
        })
        .map(|v| along(*v))
        .sum();
    let sign = if behind.abs() > 1e-6 {
        -behind.signum()
    } else {
        let a = along(farthest_ned_m);
        if a.abs() < 1e-6 {
            return None;
        }
        a.signum()
    };
    // The farthest link straight on (a gap on a straight chain): the paper's look-at sees the
    // links in between already.
    let (fx, fy) = (
        farthest_ned_m[0] - last_ned_m[0],
        farthest_ned_m[1] - last_ned_m[1],
    );
    let off_axis = wrap_pi(fy.atan2(fx) - (sign * uy).atan2(sign * ux)).abs();
    if off_axis < BEND_MIN_RAD {
        return None;
    }
    let t = sign * ((sign * along(vehicle_ned_m)).max(0.0) + lookahead_m);
    Some([
        last_ned_m[0] + t * ux,
        last_ned_m[1] + t * uy,
        farthest_ned_m[2],
    ])
}

/// The look-at point: `farthest` (NED m), carried along the chain direction `axis_rad`
/// (modulo pi) until it is `lookahead_m` from `vehicle` horizontally, on the side of the axis
/// that points away from the vehicle. `farthest` itself when it is already that far, or when
/// there is no axis.
pub fn look_ahead_point(
    vehicle_ned_m: [f64; 3],
    vehicle_yaw_rad: f64,
    farthest_ned_m: [f64; 3],
    axis_rad: Option<f64>,
    lookahead_m: f64,
) -> [f64; 3] {
    let Some(axis) = axis_rad else {
        return farthest_ned_m;
    };
    let d = horizontal_distance(vehicle_ned_m, farthest_ned_m);
    if lookahead_m <= 0.0 || d >= lookahead_m {
        return farthest_ned_m;
    }
    let (mut ux, mut uy) = (axis.cos(), axis.sin());
    let (rx, ry) = (
        farthest_ned_m[0] - vehicle_ned_m[0],
        farthest_ned_m[1] - vehicle_ned_m[1],
    );
    // Away from the vehicle; when the vehicle sits on the link, the way it is facing.
    let along = rx * ux + ry * uy;
    let sign = if along.abs() > 0.05 {
        along.signum()
    } else {
        (vehicle_yaw_rad.cos() * ux + vehicle_yaw_rad.sin() * uy).signum()
    };
    ux *= sign;
    uy *= sign;
    // Smallest t >= 0 with |r + t u| = lookahead.
    let b = rx * ux + ry * uy;
    let c = rx * rx + ry * ry - lookahead_m * lookahead_m;
    let t = -b + (b * b - c).max(0.0).sqrt();
    [
        farthest_ned_m[0] + t * ux,
        farthest_ned_m[1] + t * uy,
        farthest_ned_m[2],
    ]
}

impl Leaf for CenterLastLinkInView {
    fn start(&mut self, ctx: &mut LeafCtx<'_>) -> LeafResult {
        self.running(ctx)
    }

    fn running(&mut self, ctx: &mut LeafCtx<'_>) -> LeafResult {
        let lookahead_m: f64 = ctx.input("lookahead_m")?;
        let axis_radius_m: f64 = ctx.input("axis_radius_m")?;
        let span_min_range_m: f64 = ctx.input("span_min_range_m")?;
        let span_gap_m: f64 = ctx.input("span_gap_m")?;
        let max_offset_deg: f64 = ctx.input("max_offset_deg")?;
        for (port, v, max) in [
            ("span_min_range_m", span_min_range_m, f64::MAX),
            ("span_gap_m", span_gap_m, f64::MAX),
            ("max_offset_deg", max_offset_deg, 45.0),
        ] {
            if !(v.is_finite() && (0.0..=max).contains(&v)) {
                return Err(ctx.failure(
                    "bad_input",
                    format!("{port} must be finite, in [0, {max}], got {v}"),
                ));
            }
        }
        let max_offset_rad = max_offset_deg.to_radians();
        let mut link = self.link.borrow_mut();
        let Some(w) = link.waypoints().copied() else {
            return Ok(Status::Running);
        };
        if w.has_farthest != 1 {
            return Ok(Status::Running);
        }
        let target = match link.nav() {
            Some(nav) => {
                let axis = link
                    .chain_axis_near_rad(RECENT_WINDOW_S, Some((w.farthest_ned_m, axis_radius_m)))
                    .or_else(|| link.chain_axis_rad(RECENT_WINDOW_S));
                let ahead = look_ahead_point(
                    nav.position_ned_m,
                    nav.orientation_rad[2],
                    w.farthest_ned_m,
                    axis,
                    lookahead_m,
                );
                let continuation = link.last_visited_link_axis().and_then(|(last, axis)| {
                    let visited = link.visited_waypoints();
                    continuation_point(
                        nav.position_ned_m,
                        last,
                        axis,
                        &visited,
                        w.farthest_ned_m,
                        lookahead_m,
                    )
                });
                let unvisited = w
                    .as_slice()
                    .iter()
                    .filter(|p| p.visited == 0)
                    .map(|p| p.position_ned_m)
                    .chain(continuation);
                span_look_at(
                    nav.position_ned_m,
                    ahead,
                    w.farthest_ned_m,
                    unvisited,
                    span_min_range_m,
                    span_gap_m,
                    max_offset_rad,
                )
            }
            None => w.farthest_ned_m,
        };
        link.request_look_at(target);
        Ok(Status::Running)
    }
}

#[cfg(test)]
mod tests {
    use super::{continuation_point, look_ahead_point, span_look_at};
    use std::f64::consts::{FRAC_PI_2, PI};

    fn dist(a: [f64; 3], b: [f64; 3]) -> f64 {
        ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt()
    }

    #[test]
    fn far_link_is_looked_at_directly() {
        let p = look_ahead_point([0.0; 3], 0.0, [3.0, 0.0, 1.0], Some(FRAC_PI_2), 2.0);
        assert_eq!(p, [3.0, 0.0, 1.0]);
    }

    #[test]
    fn near_link_is_carried_along_the_chain_away_from_the_vehicle() {
        // Chain along east (yaw pi/2); the vehicle 1 m south-west of the farthest link.
        let v = [0.0, 0.0, 0.0];
        let f = [0.7, 0.7, 5.0];
        let p = look_ahead_point(v, 0.0, f, Some(FRAC_PI_2), 2.0);
        assert!((dist(v, p) - 2.0).abs() < 1e-9, "{p:?}");
        assert!((p[0] - 0.7).abs() < 1e-12 && p[1] > 0.7 && p[2] == 5.0);
        // The same axis given the other way round (modulo pi) gives the same point.
        let q = look_ahead_point(v, 0.0, f, Some(-FRAC_PI_2), 2.0);
        assert!(dist(p, q) < 1e-9);
    }

    #[test]
    fn on_the_link_the_heading_picks_the_side() {
        let f = [0.0, 0.0, 0.0];
        let east = look_ahead_point([0.0; 3], 1.4, f, Some(FRAC_PI_2), 2.0);
        let west = look_ahead_point([0.0; 3], -1.4, f, Some(FRAC_PI_2), 2.0);
        assert!(east[1] > 1.99 && west[1] < -1.99);
    }

    fn bearing_deg(v: [f64; 3], p: [f64; 3]) -> f64 {
        (p[1] - v[1]).atan2(p[0] - v[0]).to_degrees()
    }

    #[test]
    fn the_waypoints_before_a_bend_stay_in_view_with_the_farthest_link() {
        // The farthest link 3 m due north, the next waypoint 2 m out at 20 deg east of it.
        let v = [0.0, 0.0, 5.0];
        let far = [3.0, 0.0, 10.0];
        let next = [
            2.0 * 20f64.to_radians().cos(),
            2.0 * 20f64.to_radians().sin(),
            10.0,
        ];
        let p = span_look_at(v, far, far, [next], 1.5, 1.2, 15f64.to_radians());
        assert!((bearing_deg(v, p) - 10.0).abs() < 1e-9, "{p:?}");
        assert!((dist(v, p) - 3.0).abs() < 1e-9 && p[2] == 10.0);
        // Never more than the bound off the farthest link.
        let p = span_look_at(v, far, far, [next], 1.5, 1.2, 5f64.to_radians());
        assert!((bearing_deg(v, p) - 5.0).abs() < 1e-9, "{p:?}");
        // Waypoints under the near edge, beyond the farthest link or far to the side: as before.
        let near = [1.0, 0.5, 10.0];
        let beyond = [4.0, 1.0, 10.0];
        let side = [0.0, 2.5, 10.0];
        let p = span_look_at(
            v,
            far,
            far,
            [near, beyond, side],
            1.5,
            1.2,
            15f64.to_radians(),
        );
        assert!(dist(p, far) < 1e-9, "{p:?}");
        // Waypoints on both sides: centred between them; no bound: the farthest link.
        let left = [1.6, -1.6 * 10f64.to_radians().tan(), 10.0];
        let p = span_look_at(v, far, far, [next, left], 1.5, 1.2, 15f64.to_radians());
        assert!((bearing_deg(v, p) - 5.0).abs() < 1e-6, "{p:?}");
        assert!(dist(span_look_at(v, far, far, [next], 1.5, 1.2, 0.0), far) < 1e-12);
        // The chain ahead known link by link (no gap to the farthest link): the paper's look-at.
        let chain = [[2.0, 0.4, 10.0], [2.5, 0.2, 10.0]];
        let p = span_look_at(v, far, far, chain, 1.5, 1.2, 15f64.to_radians());
        assert!(dist(p, far) < 1e-12, "{p:?}");
    }

    #[test]
    fn the_continuation_goes_on_past_the_last_link_away_from_the_visited_ones() {
        let last = [0.0, 0.0, 15.0];
        let visited = [[-0.5, 0.0, 15.0], last];
        // Chain along north; the farthest link past a bend to the east, 2.8 m away.
        let far = [2.0, 2.0, 15.2];
        let p = continuation_point([0.3, 0.2, 14.0], last, 0.0, &visited, far, 2.0);
        let p = p.expect("a continuation");
        assert!(dist(p, [2.3, 0.0, 0.0]) < 1e-9 && p[2] == 15.2, "{p:?}");
        // The axis given the other way round (modulo pi): the same point.
        let q = continuation_point([0.3, 0.2, 14.0], last, PI, &visited, far, 2.0).unwrap();
        assert!(dist(p, q) < 1e-9, "{q:?}");
        // The farthest link straight on (a gap on a straight chain): none.
        let straight = [3.0, 0.1, 15.0];
        assert_eq!(
            continuation_point([0.3, 0.2, 14.0], last, 0.0, &visited, straight, 2.0),
            None
        );
        // No visited neighbour: towards the farthest link's side of the axis (here south);
        // the vehicle not past the last link that way, the point is lookahead_m from it.
        let south = [-3.0, -1.5, 15.0];
        let p = continuation_point([0.3, 0.2, 14.0], last, 0.0, &[last], south, 2.0).unwrap();
        assert!(dist(p, [-2.0, 0.0, 0.0]) < 1e-9, "{p:?}");
        // ... and none when the farthest link is square to the axis.
        let abeam = [0.0, 2.0, 15.0];
        assert_eq!(
            continuation_point([0.3, 0.2, 14.0], last, 0.0, &[last], abeam, 2.0),
            None
        );
    }

    #[test]
    fn no_axis_or_no_lookahead_is_the_paper_behaviour() {
        let f = [0.5, 0.0, 0.0];
        assert_eq!(look_ahead_point([0.0; 3], 0.0, f, None, 2.0), f);
        assert_eq!(look_ahead_point([0.0; 3], 0.0, f, Some(0.3), 0.0), f);
    }
}
