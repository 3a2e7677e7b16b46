//! `TurnAround`: stop, rotate 45 deg left and right, and look for new links (paper 2.3: when
//! the last waypoint is reached and no link is in view).
//!
//! When the recent link detections agree on the chain's direction, it also looks along the
//! chain both ways, except back towards the waypoints already visited. At a heading where
//! links show that are no waypoint yet, it looks up to three times as long, so that the
//! planner gets the detections it needs to confirm them. Always succeeds once the look-around
//! is over, writing `new_links`: true as soon as the planner holds a waypoint not yet visited
//! (it then stops turning early), false when the whole sweep found nothing. Fails `nav_unavailable` if there is no navigation estimate.

use std::f64::consts::PI;

use catena_engine::{Halt, Leaf, LeafCtx, LeafKind, LeafResult, PortSpec, PortType, Status};

use crate::vehicle::{horizontal_distance, MotionRequest, Shared, StopOnHalt, RECENT_WINDOW_S};

/// A detection farther than this from every waypoint is a link not confirmed yet, m.
const UNCONFIRMED_M: f64 = 0.3;
/// At a heading where unconfirmed links show, the look lasts up to this many dwells.
const MAX_DWELLS: f64 = 3.0;

/// A sweep heading this close to the chain's axis counts as looking along it, rad (5 deg).
const AXIS_COVERED_RAD: f64 = 0.087;

/// An axis heading within this of the direction of the visited waypoints looks back, rad
/// (60 deg).
const BACK_RAD: f64 = 1.05;

#[derive(Debug, Clone, Copy, PartialEq)]
enum Stage {
    Stopping,
    /// Turning to heading `index` of the sweep (left, right, back).
    Turning(usize),
    /// Looking at heading `index` since the given time.
    Dwelling(usize, f64),
}

struct TurnAround {
    link: Shared,
    stage: Stage,
    stage_since_s: f64,
    hold_ned_m: [f64; 3],
    headings_rad: Vec<f64>,
    stop: StopOnHalt,
}

pub fn kind(link: Shared) -> LeafKind {
    LeafKind::action(
        "TurnAround",
        "Stop, rotate angle_deg left and right looking for new links; writes new_links",
        move |_| {
            Ok(Box::new(TurnAround {
                link: link.clone(),
                stage: Stage::Stopping,
                stage_since_s: 0.0,
                hold_ned_m: [0.0; 3],
                headings_rad: Vec::new(),
                stop: StopOnHalt::default(),
            }))
        },
    )
    .port(
        PortSpec::input("angle_deg", PortType::F64, "rotation to each side, deg")
            .with_default(45.0),
    )
    .port(
        PortSpec::input(
            "step_deg",
            PortType::F64,
            "sweep each side in steps of this out to angle_deg (unset: straight to angle_deg, the paper's turn-around), deg",
        )
        .optional(),
    )
    .port(
        PortSpec::input(
            "altitude_m",
            PortType::F64,
            "altitude kept while turning, m",
        )
        .with_default(1.0),
    )
    .port(
        PortSpec::input(
            "dwell_s",
            PortType::F64,
            "time spent looking at each side, s",
        )
        .with_default(3.0),
    )
    .port(
        PortSpec::input(
            "heading_tolerance_deg",
            PortType::F64,
            "a heading counts as reached within this, deg",
        )
        .with_default(5.0),
    )
    .port(
        PortSpec::input(
            "stage_timeout_s",
            PortType::F64,
            "longest time for one turn, s",
        )
        .with_default(30.0),
    )
    .port(PortSpec::output(
        "new_links",
        PortType::Bool,
        "true when the look-around found a link not yet visited",
    ))
}

/// Mean direction (NED yaw, rad) from `p` to the visited waypoints more than 0.5 m away.
fn direction_of_visited(visited: &[[f64; 3]], p: [f64; 3]) -> Option<f64> {
    let (mut x, mut y) = (0.0, 0.0);
    for v in visited {
        let (dx, dy) = (v[0] - p[0], v[1] - p[1]);
        let d = dx.hypot(dy);
        if d > 0.5 {
            x += dx / d;
            y += dy / d;
        }
    }
    (x.hypot(y) > 0.0).then(|| y.atan2(x))
}

fn wrap(a: f64) -> f64 {
    let mut a = (a + PI) % (2.0 * PI);
    if a < 0.0 {
        a += 2.0 * PI;
    }
    a - PI
}

impl TurnAround {
    fn set_stage(&mut self, stage: Stage, now: f64) {
        self.stage = stage;
        self.stage_since_s = now;
    }
}

impl Leaf for TurnAround {
    fn start(&mut self, ctx: &mut LeafCtx<'_>) -> LeafResult {
        let angle = ctx.input::<f64>("angle_deg")?.to_radians();
        let step = ctx.opt_input::<f64>("step_deg")?.map(f64::to_radians);
        if !(angle.is_finite() && angle > 0.0 && angle <= PI) {
            return Err(ctx.failure(
                "bad_input",
                format!("angle_deg must be in (0, 180], got {}", angle.to_degrees()),
            ));
        }
        {
            let link = self.link.borrow();
            let Some(nav) = link.nav() else {
                return Err(ctx.failure(
                    "nav_unavailable",
                    "no valid navigation estimate to turn around",
                ));
            };
            self.hold_ned_m = nav.position_ned_m;
            let yaw0 = nav.orientation_rad[2];
            // NED yaw grows clockwise seen from above: left is a smaller heading. With a step,
            // each side is swept in steps out to the full angle (left, then right).
            let steps = match step {
                Some(st) if st > 0.0 && st < angle => (angle / st).ceil() as usize,
                _ => 1,
            };
            let side: Vec<f64> = (1..=steps)
                .map(|k| angle * k as f64 / steps as f64)
                .collect();
            self.headings_rad = side
                .iter()
                .map(|a| wrap(yaw0 - a))
                .chain(side.iter().map(|a| wrap(yaw0 + a)))
                .collect();
            // Beyond the paper: when the detected links agree on the chain's direction, look
            // along it too (after a survey crossing, the chain lies abeam, outside a +-45 deg
            // sweep), unless a sweep heading already does (within AXIS_COVERED_RAD: the ARIS
            // window is +-15 deg wide) or it is the way back to the links already followed.
            let back = direction_of_visited(&link.visited_waypoints(), nav.position_ned_m);
            if let Some(axis) = link.chain_axis_rad(RECENT_WINDOW_S) {
                for h in [wrap(axis), wrap(axis + PI)] {
                    if back.is_some_and(|b| wrap(h - b).abs() < BACK_RAD) {
                        continue;
                    }
                    if self
                        .headings_rad
                        .iter()
                        .all(|&k| wrap(k - h).abs() > AXIS_COVERED_RAD)
                    {
                        self.headings_rad.push(h);
                    }
                }
            }
            self.headings_rad.push(wrap(yaw0));
        }
        self.set_stage(Stage::Stopping, ctx.now_s());
        self.running(ctx)
    }

    fn running(&mut self, ctx: &mut LeafCtx<'_>) -> LeafResult {
        let altitude_m: f64 = ctx.input("altitude_m")?;
        let dwell_s: f64 = ctx.input("dwell_s")?;
        let tol = ctx.input::<f64>("heading_tolerance_deg")?.to_radians();
        let stage_timeout_s: f64 = ctx.input("stage_timeout_s")?;
        let now = ctx.now_s();
        let (unvisited, yaw, stopped, has_controller) = {
            let link = self.link.borrow();
            let unvisited = link
                .waypoints()
                .map(|w| w.current < w.count)
                .unwrap_or(false);
            let Some(nav) = link.nav() else {
                return Err(ctx.failure(
                    "nav_unavailable",
                    "navigation estimate lost while turning around",
                ));
            };
            (
                unvisited,
                nav.orientation_rad[2],
                link.stopped(),
                link.controller().is_some(),
            )
        };
        if unvisited {
            ctx.output("new_links", true)?;
            return Ok(Status::Success);
        }
        let timed_out = now - self.stage_since_s > stage_timeout_s;
        match self.stage {
            Stage::Stopping => {
                self.link.borrow_mut().request_motion(MotionRequest::Hold);
                if stopped || !has_controller || timed_out {
                    self.set_stage(Stage::Turning(0), now);
                }
            }
            Stage::Turning(i) => {
                if wrap(yaw - self.headings_rad[i]).abs() <= tol || timed_out {
                    if timed_out {
                        tracing::warn!(
                            node = ctx.path(),
                            "heading {:.1} deg not reached in {stage_timeout_s} s",
                            self.headings_rad[i].to_degrees()
                        );
                    }
                    self.set_stage(Stage::Dwelling(i, now), now);
                }
            }
            Stage::Dwelling(i, since) => {
                // Links detected at this heading that are no waypoint yet: the planner needs a
                // few more detections of them, so look longer (up to MAX_DWELLS dwells).
                let unconfirmed = {
                    let link = self.link.borrow();
                    let known = link.waypoints().map(|w| w.as_slice()).unwrap_or(&[]);
                    let any = link.recent_links(now - since).any(|d| {
                        known
                            .iter()
                            .all(|k| horizontal_distance(k.position_ned_m, d) > UNCONFIRMED_M)
                    });
                    any
                };
                let longest = dwell_s * if unconfirmed { MAX_DWELLS } else { 1.0 };
                if now - since >= longest {
                    if i + 1 == self.headings_rad.len() {
                        ctx.output("new_links", false)?;
                        return Ok(Status::Success);
                    }
                    self.set_stage(Stage::Turning(i + 1), now);
                }
            }
        }
        if let Stage::Turning(i) | Stage::Dwelling(i, _) = self.stage {
            self.link.borrow_mut().request_motion(MotionRequest::Pose {
                target_ned_m: self.hold_ned_m,
                altitude_m: Some(altitude_m),
                yaw_rad: self.headings_rad[i],
                tolerance_m: 0.2,
            });
        }
        Ok(Status::Running)
    }

    fn halt(&mut self, ctx: &mut LeafCtx<'_>) -> Halt {
        self.stop.halt(&mut self.link.borrow_mut(), ctx.path())
    }
}

#[cfg(test)]
mod tests {
    use super::wrap;

    #[test]
    fn wrap_keeps_angles_in_minus_pi_pi() {
        assert!(
            (wrap(3.0 * std::f64::consts::PI / 2.0) + std::f64::consts::PI / 2.0).abs() < 1e-12
        );
        assert!((wrap(-0.1) + 0.1).abs() < 1e-12);
    }
}
