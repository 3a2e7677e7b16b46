//! `FollowLinkWaypoints`: go from link waypoint to link waypoint as the planner orders them
//! (paper 2.3, the xyz half of the dual controller).
//!
//! The planner decides which waypoint is current and marks it visited when the vehicle is
//! within its tolerance; this leaf sends the vehicle there at the following speed. When every
//! waypoint is visited it settles on top of the last one (within 0.1 m) and waits `settle_s`
//! for new ones, then succeeds (the last waypoint is reached; after 3 `settle_s` at most). Fails `planner_silent` if the planner stops publishing.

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
    .port(PortSpec::input("speed_m_s", PortType::F64, "following speed, m/s").with_default(0.1))
    .port(PortSpec::input("altitude_m", PortType::F64, "altitude above the seabed, m").with_default(1.0))
    .port(PortSpec::input("tolerance_m", PortType::F64, "arrival tolerance sent to the controller, m").with_default(0.3))
    .port(PortSpec::input("settle_s", PortType::F64, "hold time at the last waypoint before succeeding, s").with_default(3.0))
    .port(PortSpec::input("planner_timeout_s", PortType::F64, "fail when the planner is silent this long, s").with_default(5.0))
    .port(PortSpec::output("current", PortType::I64, "index of the waypoint being approached"))
    .port(PortSpec::output("count", PortType::I64, "number of link waypoints"))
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
            link.request_motion(MotionRequest::Waypoint {
                target_ned_m: w,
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
