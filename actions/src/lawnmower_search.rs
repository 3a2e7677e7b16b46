//! `LawnmowerSearch`: survey a box with a lawnmower (boustrophedon) pattern at a constant
//! altitude until the planner has a link waypoint (paper 2.3, Fig. 5 "Survey").
//!
//! Success as soon as the planner publishes at least one waypoint (the detector found a link
//! and the planner accepted it). Failure `chain_not_found` when the last survey leg is done.

use catena_engine::{Halt, Leaf, LeafCtx, LeafKind, LeafResult, PortSpec, PortType, Status};

use crate::vehicle::{MotionRequest, Shared, StopOnHalt};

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
            }))
        },
    )
    .port(PortSpec::input("area", PortType::Points2, "two opposite corners [[north, east], [north, east]] of the survey box, NED m").required())
    .port(PortSpec::input("spacing_m", PortType::F64, "distance between survey legs, m").with_default(3.0).with_range(0.1, 100.0))
    .port(PortSpec::input("altitude_m", PortType::F64, "altitude above the seabed, m").with_default(1.0).with_range(0.2, 100.0))
    .port(PortSpec::input("speed_m_s", PortType::F64, "survey speed, m/s").with_default(0.3).with_range(0.01, 1.0))
    .port(PortSpec::input("tolerance_m", PortType::F64, "distance at which a survey waypoint counts as reached, m").with_default(0.5).with_range(0.01, 10.0))
}

impl LawnmowerSearch {
    fn step(&mut self, ctx: &mut LeafCtx<'_>) -> LeafResult {
        let altitude_m: f64 = ctx.input("altitude_m")?;
        let speed_m_s: f64 = ctx.input("speed_m_s")?;
        let tolerance_m: f64 = ctx.input("tolerance_m")?;
        let mut link = self.link.borrow_mut();
        if link.waypoints().map(|w| w.count > 0).unwrap_or(false) {
            return Ok(Status::Success);
        }
        let Some(nav) = link.nav().copied() else {
            link.request_motion(MotionRequest::Hold);
            return Ok(Status::Running);
        };
        let p = nav.position_ned_m;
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
