//! `LawnmowerSearch`: survey a box with a lawnmower (boustrophedon) pattern at a constant
//! altitude until the planner has a link waypoint (paper 2.3, Fig. 5 "Survey").
//!
//! Success as soon as the planner publishes at least one waypoint (the detector found a link
//! and the planner accepted it). Failure `chain_not_found` when the last survey leg is done.
//!
//! With `look_s` > 0, a link detection that gives no waypoint in `look_delay_s` stops the
//! survey for a closer look: the vehicle stands `look_distance_m` from the sighting, facing it
//! (mid-window), turned `look_angle_deg` about it to the left of the bearing it was seen on,
//! then to the right, dwelling `look_dwell_s` at each, for at most `look_s` in all; then it
//! goes on with the survey leg it left (and does not look again within [`LOOKED_RADIUS_M`] of
//! that sighting). The planner confirms a link only when it has detections of it from
//! distinct viewpoints, and a survey leg that crosses the chain at right angles gives few:
//! the link detector finds links seen broadside in few frames (`catena eval detector --world
//! harbor-horizontal-bend --seed 5 --heading-deg 90 --cross-link 3 --speed 0.3`: 2 of 44
//! cycles with a link in view; standing 2.6 m off at 0.9 m altitude, 0 of 100, against 50 of
//! 50 for flat link 5 seen at 60 deg).
//! Bend world, seeds 4 and 5: the third leg crossed the chain square at 185 s with 2 or 3
//! detections, and the survey went on and found the chain again only at 272 and 367 s, on the
//! stretch that runs along the legs. The look also stops at sightings of rocks, and each
//! stop lets the navigation drift (the DVL bias): measured mixed, so the shipped mission has it
//! off (bend world, `look_s` 40: seeds 4 and 5, 13 -> 15 and 5 -> 16 of 17 links visited;
//! seeds 9 and 12, 17 -> 7 and 17 -> 9).

use catena_bus::msg::NavState;
use catena_engine::{
    Failure, Halt, Leaf, LeafCtx, LeafKind, LeafResult, PortSpec, PortType, Status,
};

use crate::vehicle::{
    horizontal_distance, wrap_pi, MotionRequest, Shared, StopOnHalt, VehicleLink,
};

/// A sighting within this of one already looked at gives no new look, m.
pub const LOOKED_RADIUS_M: f64 = 2.0;
/// A viewpoint counts as reached within this distance and heading, m and rad (5 deg).
const VIEWPOINT_TOLERANCE_M: f64 = 0.3;
const VIEWPOINT_HEADING_RAD: f64 = 0.087;

/// The viewpoints of a look at a sighting at `target_ned_m` first seen along `bearing_rad`
/// (NED yaw): `distance_m` from it, facing it, turned `angle_rad` about it to the left of the
/// bearing, then to the right (so that it stays mid-window, seen obliquely: the vehicle has
/// just seen it along the bearing); along the bearing itself when `angle_rad` is 0. Each is
/// (position NED m at depth `z_m`, heading rad).
pub fn look_viewpoints(
    target_ned_m: [f64; 3],
    bearing_rad: f64,
    distance_m: f64,
    angle_rad: f64,
    z_m: f64,
) -> Vec<([f64; 3], f64)> {
    let offsets = if angle_rad > 0.0 {
        vec![-angle_rad, angle_rad]
    } else {
        vec![0.0]
    };
    offsets
        .into_iter()
        .map(|off| {
            let h = wrap_pi(bearing_rad + off);
            (
                [
                    target_ned_m[0] - distance_m * h.cos(),
                    target_ned_m[1] - distance_m * h.sin(),
                    z_m,
                ],
                h,
            )
        })
        .collect()
}

/// A look in progress.
struct Look {
    viewpoints: Vec<([f64; 3], f64)>,
    /// Viewpoint being gone to or dwelt at.
    index: usize,
    /// Since when the vehicle has been at it (`None`: still going), s.
    dwelling_since_s: Option<f64>,
    began_s: f64,
}

/// Survey waypoints (north, east) over the box `[a, b]`: legs along north, `spacing_m`
/// apart in east, starting at the corner nearest `from`.
pub fn lawnmower_legs(a: [f64; 2], b: [f64; 2], spacing_m: f64, from: [f64; 2]) -> Vec<[f64; 2]> {
    let (x0, x1) = (a[0].min(b[0]), a[0].max(b[0]));
    let (y0, y1) = (a[1].min(b[1]), a[1].max(b[1]));
    let n = ((y1 - y0) / spacing_m).floor() as usize + 1;
    let mut ys: Vec<f64> = (0..n).map(|i| y0 + i as f64 * spacing_m).collect();
    if y1 - ys[n - 1] > 1e-6 {
        ys.push(y1);
    }
    // Start at the nearest corner.
    let start_north = (from[0] - x1).abs() < (from[0] - x0).abs();
    if (from[1] - y1).abs() < (from[1] - y0).abs() {
        ys.reverse();
    }
    let mut out = Vec::with_capacity(ys.len() * 2);
    let mut north_first = start_north;
    for y in ys {
        let (xa, xb) = if north_first { (x1, x0) } else { (x0, x1) };
        out.push([xa, y]);
        out.push([xb, y]);
        north_first = !north_first;
    }
    out
}

struct LawnmowerSearch {
    link: Shared,
    legs: Vec<[f64; 2]>,
    next: usize,
    depth_ned_m: f64,
    stop: StopOnHalt,
    look: Option<Look>,
    /// Sightings looked at (NED m).
    looked: Vec<[f64; 3]>,
    /// Detections up to this time have been considered for a look, s.
    checked_s: f64,
    /// A sighting waiting for `look_delay_s`: where (NED m), when (s), and where the vehicle
    /// was then (NED m).
    pending: Option<([f64; 3], f64, [f64; 3])>,
}

pub fn kind(link: Shared) -> LeafKind {
    LeafKind::action(
        "LawnmowerSearch",
        "Survey a box with a lawnmower pattern until the planner has a link waypoint; fails chain_not_found when the survey ends",
        move |_| {
            Ok(Box::new(LawnmowerSearch {
                link: link.clone(),
                legs: Vec::new(),
                next: 0,
                depth_ned_m: 0.0,
                stop: StopOnHalt::default(),
                look: None,
                looked: Vec::new(),
                checked_s: f64::NEG_INFINITY,
                pending: None,
            }))
        },
    )
    .port(PortSpec::input("area", PortType::Points2, "two opposite corners [[north, east], [north, east]] of the survey box, NED m").required())
    .port(PortSpec::input("spacing_m", PortType::F64, "distance between survey legs, m").with_default(3.0).with_range(0.1, 100.0))
    .port(PortSpec::input("altitude_m", PortType::F64, "altitude above the seabed, m").with_default(1.0).with_range(0.2, 100.0))
    .port(PortSpec::input("speed_m_s", PortType::F64, "survey speed, m/s").with_default(0.3).with_range(0.01, 1.0))
    .port(PortSpec::input("tolerance_m", PortType::F64, "distance at which a survey waypoint counts as reached, m").with_default(0.5).with_range(0.01, 10.0))
    .port(PortSpec::input("look_s", PortType::F64, "on a link detection that gives no waypoint, stop the survey and look at it for at most this long (0 = go on surveying), s").with_default(0.0).with_range(0.0, 3600.0))
    .port(PortSpec::input("look_delay_s", PortType::F64, "a look begins when a sighting has given no waypoint for this long, s").with_default(3.0).with_range(0.0, 600.0))
    .port(PortSpec::input("look_distance_m", PortType::F64, "a look stands this far from the sighting, facing it (mid-window), m").with_default(2.5).with_range(0.5, 20.0))
    .port(PortSpec::input("look_angle_deg", PortType::F64, "the two viewpoints of a look are turned this far about the sighting, to the left and right of the bearing it was seen on (0 = one viewpoint, along the bearing), deg").with_default(30.0).with_range(0.0, 90.0))
    .port(PortSpec::input("look_dwell_s", PortType::F64, "a look dwells this long at each viewpoint, s").with_default(4.0).with_range(0.0, 600.0))
}

impl LawnmowerSearch {
    /// Notes the first sighting since the last check that is not near one looked at, and
    /// begins a look at it once it has given no waypoint for `look_delay_s`.
    fn begin_look_when_due(
        &mut self,
        ctx: &LeafCtx<'_>,
        link: &VehicleLink,
        nav: &NavState,
        look_s: f64,
    ) -> Result<(), Failure> {
        let now = link.now_s();
        let p = nav.position_ned_m;
        if self.pending.is_none() {
            let looked = &self.looked;
            self.pending = link
                .recent_links(now - self.checked_s)
                .find(|d| {
                    looked
                        .iter()
                        .all(|l| horizontal_distance(*l, *d) > LOOKED_RADIUS_M)
                })
                .map(|d| (d, now, p));
            self.checked_s = now;
        }
        let delay_s: f64 = ctx.input("look_delay_s")?;
        let Some((target, seen_s, from)) = self.pending.filter(|s| now - s.1 >= delay_s) else {
            return Ok(());
        };
        // The bearing it was seen on; the heading when it was seen from right above it.
        let (dx, dy) = (target[0] - from[0], target[1] - from[1]);
        let bearing = if dx.hypot(dy) > VIEWPOINT_TOLERANCE_M {
            dy.atan2(dx)
        } else {
            nav.orientation_rad[2]
        };
        let distance: f64 = ctx.input("look_distance_m")?;
        let angle = ctx.input::<f64>("look_angle_deg")?.to_radians();
        tracing::info!(
            node = ctx.path(),
            "link sighted at ({:.2}, {:.2}) {:.1} s ago with no waypoint: looking at it for up to {look_s} s",
            target[0],
            target[1],
            now - seen_s
        );
        self.pending = None;
        self.looked.push(target);
        self.look = Some(Look {
            viewpoints: look_viewpoints(target, bearing, distance, angle, self.depth_ned_m),
            index: 0,
            dwelling_since_s: None,
            began_s: now,
        });
        Ok(())
    }

    /// The motion of the look in progress: to its current viewpoint, facing the sighting.
    /// `None` when there is no look, or when it is over (after its last dwell, or `look_s`).
    fn look_motion(
        &mut self,
        ctx: &LeafCtx<'_>,
        nav: &NavState,
        now: f64,
        look_s: f64,
        altitude_m: f64,
    ) -> Result<Option<MotionRequest>, Failure> {
        let Some(look) = &mut self.look else {
            return Ok(None);
        };
        let dwell_s: f64 = ctx.input("look_dwell_s")?;
        let (at, yaw) = look.viewpoints[look.index];
        match look.dwelling_since_s {
            None => {
                if horizontal_distance(nav.position_ned_m, at) <= VIEWPOINT_TOLERANCE_M
                    && wrap_pi(nav.orientation_rad[2] - yaw).abs() <= VIEWPOINT_HEADING_RAD
                {
                    look.dwelling_since_s = Some(now);
                }
            }
            Some(since) if now - since >= dwell_s => {
                look.index += 1;
                look.dwelling_since_s = None;
            }
            Some(_) => {}
        }
        if look.index >= look.viewpoints.len() || now - look.began_s > look_s {
            tracing::info!(
                node = ctx.path(),
                "look over after {:.0} s with no waypoint: back to the survey",
                now - look.began_s
            );
            self.look = None;
            self.checked_s = now;
            return Ok(None);
        }
        let (target_ned_m, yaw_rad) = look.viewpoints[look.index];
        Ok(Some(MotionRequest::Pose {
            target_ned_m,
            altitude_m: Some(altitude_m),
            yaw_rad,
            tolerance_m: 0.2,
        }))
    }

    fn step(&mut self, ctx: &mut LeafCtx<'_>) -> LeafResult {
        let altitude_m: f64 = ctx.input("altitude_m")?;
        let speed_m_s: f64 = ctx.input("speed_m_s")?;
        let tolerance_m: f64 = ctx.input("tolerance_m")?;
        // A handle of its own, so that the look's methods can borrow `self` mutably.
        let shared = self.link.clone();
        let mut link = shared.borrow_mut();
        if link.waypoints().map(|w| w.count > 0).unwrap_or(false) {
            return Ok(Status::Success);
        }
        let Some(nav) = link.nav().copied() else {
            link.request_motion(MotionRequest::Hold);
            return Ok(Status::Running);
        };
        let p = nav.position_ned_m;
        let look_s: f64 = ctx.input("look_s")?;
        if look_s > 0.0 {
            if self.look.is_none() {
                self.begin_look_when_due(ctx, &link, &nav, look_s)?;
            }
            if let Some(motion) = self.look_motion(ctx, &nav, link.now_s(), look_s, altitude_m)? {
                link.request_motion(motion);
                return Ok(Status::Running);
            }
        }
        while self.next < self.legs.len() {
            let t = self.legs[self.next];
            if ((t[0] - p[0]).powi(2) + (t[1] - p[1]).powi(2)).sqrt() <= tolerance_m {
                self.next += 1;
            } else {
                break;
            }
        }
        if self.next >= self.legs.len() {
            return Err(ctx.failure(
                "chain_not_found",
                format!(
                    "the survey of {} legs ended without a link detection",
                    self.legs.len() / 2
                ),
            ));
        }
        let t = self.legs[self.next];
        link.request_motion(MotionRequest::Waypoint {
            target_ned_m: [t[0], t[1], self.depth_ned_m],
            altitude_m: Some(altitude_m),
            speed_m_s,
            tolerance_m,
        });
        Ok(Status::Running)
    }
}

impl Leaf for LawnmowerSearch {
    fn start(&mut self, ctx: &mut LeafCtx<'_>) -> LeafResult {
        let area: Vec<[f64; 2]> = ctx.input("area")?;
        let spacing_m: f64 = ctx.input("spacing_m")?;
        if area.len() != 2 {
            return Err(ctx.failure(
                "bad_input",
                format!("area needs two corners, got {}", area.len()),
            ));
        }
        let from = {
            let link = self.link.borrow();
            match link.nav() {
                Some(n) => {
                    self.depth_ned_m = n.position_ned_m[2];
                    [n.position_ned_m[0], n.position_ned_m[1]]
                }
                None => area[0],
            }
        };
        self.legs = lawnmower_legs(area[0], area[1], spacing_m, from);
        self.next = 0;
        self.look = None;
        self.looked.clear();
        self.pending = None;
        self.checked_s = self.link.borrow().now_s();
        self.step(ctx)
    }

    fn running(&mut self, ctx: &mut LeafCtx<'_>) -> LeafResult {
        self.step(ctx)
    }

    fn halt(&mut self, ctx: &mut LeafCtx<'_>) -> Halt {
        self.stop.halt(&mut self.link.borrow_mut(), ctx.path())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn legs_cover_the_box_and_start_at_the_nearest_corner() {
        let legs = lawnmower_legs([0.0, 0.0], [10.0, 6.0], 3.0, [-1.0, -1.0]);
        assert_eq!(
            legs,
            vec![
                [0.0, 0.0],
                [10.0, 0.0],
                [10.0, 3.0],
                [0.0, 3.0],
                [0.0, 6.0],
                [10.0, 6.0]
            ]
        );
        let legs = lawnmower_legs([0.0, 0.0], [10.0, 5.0], 3.0, [11.0, 6.0]);
        assert_eq!(legs[0], [10.0, 5.0]);
        assert_eq!(legs.last().copied(), Some([0.0, 0.0])); // the last partial leg reaches the edge
        assert_eq!(legs.len(), 6);
    }
}
