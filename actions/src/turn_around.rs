//! `TurnAround`: stop, rotate 45 deg left and right, and look for new links (paper 2.3: when
//! the last waypoint is reached and no link is in view).
//!
//! When the recent link detections agree on the chain's direction, it also looks along the
//! chain both ways, except back towards the waypoints already visited. With no recent
//! detections, the direction is that of the last visited link's own detections, however old
//! (the vehicle remembers [`crate::vehicle::LINK_MEMORY_S`] of them): bend world, seed 4, the
//! first link was reached from a survey leg square to the chain, ~35 s after it was last seen;
//! the sweep (+-90 deg about that heading) missed the chain's two directions and the mission
//! ended with 3 of 17 links visited (7 with this; seed 6: 9 and 17). At a heading where
//! links show that are no waypoint yet, it looks up to three times as long, so that the
//! planner gets the detections it needs to confirm them. Always succeeds once the look-around
//! is over, writing `new_links`: true as soon as the planner holds a waypoint not yet visited
//! (it then stops turning early), false when the whole sweep found nothing. Fails `nav_unavailable` if there is no navigation estimate.
//!
//! With `backoff_m` > 0 and a single waypoint visited (the first link reached), the sweep on
//! the spot comes first; when it saw links that gave no waypoint, and no new waypoint came,
//! the vehicle backs off `backoff_m` from the link, away from the links it saw (along the
//! link's own axis when that points their way), facing them, and sweeps again from there.
//! Main job, seed 7: the vehicle reached the chain's end link heading 70 deg across the chain;
//! from on top of it links 1-3 lay in the near blind zone, links 4 and 6 showed for a moment,
//! and the mission ended with 1 of 13 links visited (13 of 13 with the second sweep). Backing
//! off the way it came, the second sweep stood 2 m off the chain and confirmed nothing in
//! 80 s (cross-track RMS 0.89 m); backing off along the chain, the links seen come into the
//! middle of the window and stay there while the vehicle backs off (RMS 0.35 m). A sweep
//! that saw nothing at all ends there, as before: backing off leaves the chain (seed 2 and
//! the 20 %-drop run backed off that way, and their cross-track RMS went from 0.05 and 0.12 m
//! to 0.56 and 0.63 m).
//!
//! With `approach_m` > 0 (the look at the chain start), a sweep that saw links that gave no
//! waypoint, and found nothing new, is followed by an approach: the vehicle moves straight
//! towards those links, to `approach_m` short of them, facing them, and sweeps once more from
//! there (see [`TurnAround::approach`]). A waypoint that comes on the way ends the leaf where
//! the vehicle is.
//!
//! With `backoff_m` > 0 and more waypoints visited, a turn-around that starts on the last one first backs
//! off that far along the chain, over the links already followed, still facing the end, and
//! sweeps from there. The FLS sees the seabed only from ~1.8 m ahead of the vehicle: from on
//! top of the last link, the chain's continuation (the next links, or the links just past a
//! bend) lies in the near blind zone, where no sweep can see it. The back-off goes along the
//! path through the visited waypoints (round a bend, it stays over the chain), and when the
//! look-around finds new links it comes back the same way to where it began before it
//! succeeds, so that the following goes on from the end of the chain, not across a bend.
//! When a stretch of visited waypoints goes on ahead of the last one, the following came back
//! to links it had followed before: that is no end of the chain, and it sweeps where it stands.

use std::f64::consts::PI;

use catena_engine::{Halt, Leaf, LeafCtx, LeafKind, LeafResult, PortSpec, PortType, Status};

use crate::vehicle::{
    horizontal_distance, wrap_pi, MotionRequest, Shared, StopOnHalt, RECENT_WINDOW_S,
};

/// A detection farther than this from every waypoint is a link not confirmed yet, m.
const UNCONFIRMED_M: f64 = 0.3;
/// At a heading where unconfirmed links show, the look lasts up to this many dwells; the
/// extra ones look at those links from this much to the left, then to the right, rad (6 deg):
/// the planner makes a waypoint only of links seen from distinct viewpoints (headings 10 deg
/// apart count), and the links stay well inside the ARIS window (+-15 deg). (11 deg, so that
/// each extra look is distinct from a look straight at them, was tried: over the 15-run suite
/// it cost bend seed 1 two links and 0.3 m of cross-track RMS, bend seed 2 seven false
/// waypoints; see the issue 6 note.)
const MAX_DWELLS: f64 = 3.0;
const LOOK_AGAIN_RAD: f64 = 0.105;

/// The second look backs off along the first link's axis when the links seen lie within this
/// of it, seen from the link, rad (30 deg); otherwise straight away from them.
const TOWARD_SEEN_RAD: f64 = 0.52;

/// A sweep heading this close to the chain's axis counts as looking along it, rad (5 deg).
const AXIS_COVERED_RAD: f64 = 0.087;

/// An axis heading within this of the direction of the visited waypoints looks back, rad
/// (60 deg).
const BACK_RAD: f64 = 1.05;

/// The back-off applies when the turn-around starts this close to the last waypoint visited, m.
const BACKOFF_NEAR_M: f64 = 1.0;
/// The back-off point counts as reached within this, m.
const BACKOFF_TOLERANCE_M: f64 = 0.15;
/// The back-off walks to a visited waypoint at most this far from the previous one, m (a
/// link or two not detected between two waypoints).
const BACKOFF_MAX_HOP_M: f64 = 1.5;
/// ... and turning by at most this from the previous step, rad (110 deg: the chain may bend
/// sharply, but not fold back on itself).
const BACKOFF_MAX_TURN_RAD: f64 = 1.92;

#[derive(Debug, Clone, Copy, PartialEq)]
enum Stage {
    Stopping,
    /// Moving back along the chain, facing the end, to point `index` of the back-off path.
    BackingOff(usize),
    /// New links found: coming back along the back-off path, to point `index` (the path's
    /// length = where the turn-around began).
    Returning(usize),
    /// Turning to heading `index` of the sweep (left, right, back).
    Turning(usize),
    /// Looking at heading `index` since the given time.
    Dwelling(usize, f64),
}

struct TurnAround {
    link: Shared,
    stage: Stage,
    stage_since_s: f64,
    /// Where the turn-around began (NED m) and the back-off path from there, its last point
    /// the sweep point (empty: no back-off).
    start_ned_m: [f64; 3],
    backoff_path: Vec<[f64; 3]>,
    headings_rad: Vec<f64>,
    /// While dwelling longer: the heading that looks again at unconfirmed links.
    look_again_rad: Option<f64>,
    /// With a single waypoint visited: the straight back-off path and the heading facing the
    /// link, for a second sweep when the sweep on the spot finds nothing (taken only when
    /// [`TurnAround::toward_unconfirmed`] gives no path).
    second_look: Option<(Vec<[f64; 3]>, f64)>,
    /// Links that are no waypoint yet seen by the sweep: the sum of their mean positions at
    /// each dwell that saw some (NED m, x y), and the number of those dwells.
    unconfirmed_sum: ([f64; 2], usize),
    /// The sweep's half-angle and step, rad.
    angle_rad: f64,
    /// The `backoff_m` port, m.
    backoff_m: f64,
    /// The `approach_m` port, m (0: no approach).
    approach_m: f64,
    /// Approaching links seen and not confirmed: the heading that faces them (NED yaw, rad).
    /// The path is then the approach, and a new waypoint ends the leaf where it is.
    approach_facing_rad: Option<f64>,
    step_rad: Option<f64>,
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
                start_ned_m: [0.0; 3],
                backoff_path: Vec::new(),
                look_again_rad: None,
                second_look: None,
                unconfirmed_sum: ([0.0; 2], 0),
                angle_rad: 0.0,
                backoff_m: 0.0,
                approach_m: 0.0,
                approach_facing_rad: None,
                step_rad: None,
                headings_rad: Vec::new(),
                stop: StopOnHalt::default(),
            }))
        },
    )
    .port(
        PortSpec::input("angle_deg", PortType::F64, "rotation to each side, deg")
            .with_default(45.0)
            .with_range(0.0, 180.0),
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
            "backoff_m",
            PortType::F64,
            "on the last waypoint visited, first back off this far along the chain, facing the end (0 = sweep where it stands, the paper's turn-around), m",
        )
        .with_default(0.0)
        .with_range(0.0, 5.0),
    )
    .port(
        PortSpec::input(
            "approach_m",
            PortType::F64,
            "when the sweep saw links that gave no waypoint, move to this far short of them, facing them, and sweep again, once (0 = no approach), m",
        )
        .with_default(0.0)
        .with_range(0.0, 5.0),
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

/// Whether a stretch of visited waypoints goes on ahead of the last one (facing `yaw_rad`):
/// a visited waypoint ahead within a hop of it, and another one past that, within a hop of it
/// and going on the same way. The following then came back to links it had followed before,
/// and the last waypoint is no end of the chain: there is nothing past it to look at, and no
/// reason to back off. (Bend seed 1: the second look at the start found the stretch between
/// the start and the bend, followed it to the links visited first, and backed off from there
/// past the bend, 0.5 m off the chain for 80 s.) A single visited waypoint ahead is not
/// enough: the first link reached, seen alone, may have unvisited links past it (bend seed 3
/// found two that way).
fn followed_on_ahead(visited: &[[f64; 3]], yaw_rad: f64) -> bool {
    let Some((last, others)) = visited.split_last() else {
        return false;
    };
    let within_hop = |a: [f64; 3], b: [f64; 3]| {
        (BACKOFF_TOLERANCE_M..=BACKOFF_MAX_HOP_M).contains(&horizontal_distance(a, b))
    };
    let facing = (yaw_rad.cos(), yaw_rad.sin());
    others.iter().any(|a| {
        let step = (a[0] - last[0], a[1] - last[1]);
        within_hop(*last, *a)
            && step.0 * facing.0 + step.1 * facing.1 > 0.0
            && others.iter().any(|b| {
                within_hop(*a, *b)
                    && (b[0] - a[0]) * step.0 + (b[1] - a[1]) * step.1 > 0.0
                    && horizontal_distance(*last, *b) > horizontal_distance(*last, *a)
            })
    })
}

/// The back-off path and the heading that faces the chain's end from its last point (the
/// sweep point): `backoff_m` back from the last visited waypoint along the chain of visited
/// waypoints, when the vehicle at `p` is within [`BACKOFF_NEAR_M`] of that last one.
///
/// The walk goes from waypoint to waypoint by geometry, not by visit order: each step to the
/// nearest visited waypoint not passed yet, at most [`BACKOFF_MAX_HOP_M`] away and turning by
/// at most [`BACKOFF_MAX_TURN_RAD`], so round a bend it stays on the chain. (The visit order
/// jumps: a chain followed from the middle to one end, then from the middle to the other, has
/// the two ends next to each other in it.) Where no waypoint qualifies it goes straight on.
/// With a single waypoint visited (the first link reached, seen alone on the way in) it backs
/// straight off behind the vehicle, the way it came: the chain's direction is unknown, and
/// from on top of the link the links next to it lie in the near blind zone whichever way the
/// chain goes. [`TurnAround`] takes that path only for a second sweep, when the sweep on the
/// spot found nothing, and only when the links it saw give no better direction
/// ([`TurnAround::toward_unconfirmed`]).
/// The path holds the visited waypoints passed on the way, then the sweep point, at the
/// vehicle's depth. `None`: sweep where the vehicle is (no back-off asked, not at the end of
/// the visited waypoints, or no other visited waypoint within a hop of the last one).
fn backoff_path(
    visited: &[[f64; 3]],
    p: [f64; 3],
    yaw_rad: f64,
    backoff_m: f64,
) -> Option<(Vec<[f64; 3]>, f64)> {
    let last = *visited.last()?;
    if backoff_m <= 0.0 || horizontal_distance(last, p) > BACKOFF_NEAR_M {
        return None;
    }
    if followed_on_ahead(visited, yaw_rad) {
        return None;
    }
    let mut path = Vec::new();
    let mut at = last;
    let mut left = backoff_m;
    // Back is behind the vehicle, which faces the end: the first step turns from there.
    let mut dir: (f64, f64) = (-yaw_rad.cos(), -yaw_rad.sin());
    let mut stepped = false;
    let mut passed = vec![false; visited.len()];
    passed[visited.len() - 1] = true;
    loop {
        // The nearest waypoint not passed yet, ahead within the hop and the turn.
        let mut next: Option<(usize, f64, (f64, f64))> = None;
        for (k, w) in visited.iter().enumerate() {
            let d = horizontal_distance(at, *w);
            if passed[k] || d > BACKOFF_MAX_HOP_M {
                continue;
            }
            if d < BACKOFF_TOLERANCE_M {
                // On top of where the walk is: a duplicate of this waypoint.
                passed[k] = true;
                continue;
            }
            let u = ((w[0] - at[0]) / d, (w[1] - at[1]) / d);
            let turn_ok = u.0 * dir.0 + u.1 * dir.1 >= BACKOFF_MAX_TURN_RAD.cos();
            if turn_ok && next.is_none_or(|(_, dn, _)| d < dn) {
                next = Some((k, d, u));
            }
        }
        let Some((k, d, u)) = next else { break };
        passed[k] = true;
        let w = visited[k];
        dir = u;
        stepped = true;
        if d >= left {
            at = [at[0] + left * u.0, at[1] + left * u.1, at[2]];
            left = 0.0;
            break;
        }
        at = w;
        left -= d;
        // A vertex closer than the tolerance to the sweep point adds nothing.
        if left > BACKOFF_TOLERANCE_M {
            path.push([w[0], w[1], p[2]]);
        }
    }
    if !stepped && visited.len() > 1 {
        return None;
    }
    let point = [at[0] + left * dir.0, at[1] + left * dir.1, p[2]];
    path.push(point);
    let facing = (last[1] - point[1]).atan2(last[0] - point[0]);
    Some((path, facing))
}

impl TurnAround {
    /// The sweep's headings from the sweep point, facing `yaw0` (the end of the chain when
    /// backed off): left then right in steps out to the half-angle, along the chain's axis
    /// when the detections agree on it, and back to `yaw0`.
    fn sweep_headings(&self, link: &crate::vehicle::VehicleLink, yaw0: f64) -> Vec<f64> {
        let (angle, step) = (self.angle_rad, self.step_rad);
        let backing_off = !self.backoff_path.is_empty();
        let p = self.sweep_point();
        let visited = link.visited_waypoints();
        // NED yaw grows clockwise seen from above: left is a smaller heading. With a step,
        // each side is swept in steps out to the full angle (left, then right).
        let steps = match step {
            Some(st) if st > 0.0 && st < angle => (angle / st).ceil() as usize,
            _ => 1,
        };
        let side: Vec<f64> = (1..=steps)
            .map(|k| angle * k as f64 / steps as f64)
            .collect();
        // Backed off, look at the end first: the chain most likely goes on straight.
        let mut headings: Vec<f64> = backing_off
            .then_some(wrap_pi(yaw0))
            .into_iter()
            .chain(side.iter().map(|a| wrap_pi(yaw0 - a)))
            .chain(side.iter().map(|a| wrap_pi(yaw0 + a)))
            .collect();
        // Beyond the paper: when the detected links agree on the chain's direction, look
        // along it too (after a survey crossing, the chain lies abeam, outside a +-45 deg
        // sweep), unless a sweep heading already does (within AXIS_COVERED_RAD: the ARIS
        // window is +-15 deg wide) or it is the way back to the links already followed.
        let back = direction_of_visited(&visited, p);
        // No recent detections to agree on it: the orientation of the last visited link, as
        // detected whenever it was (the first link reached, after a survey crossing, was seen
        // for the last time more than RECENT_WINDOW_S before the vehicle got on top of it).
        let axis = link
            .chain_axis_rad(RECENT_WINDOW_S)
            .or_else(|| link.last_visited_link_axis().map(|(_, a)| a));
        if let Some(axis) = axis {
            for h in [wrap_pi(axis), wrap_pi(axis + PI)] {
                if back.is_some_and(|b| wrap_pi(h - b).abs() < BACK_RAD) {
                    continue;
                }
                if headings
                    .iter()
                    .all(|&k| wrap_pi(k - h).abs() > AXIS_COVERED_RAD)
                {
                    headings.push(h);
                }
            }
        }
        headings.push(wrap_pi(yaw0));
        headings
    }

    /// The second look's back-off (the first link reached, alone), when the sweep on the spot
    /// saw links that gave no waypoint: straight away from them, along the link's own axis
    /// when that points their way (within [`TOWARD_SEEN_RAD`]), `backoff_m` from the link,
    /// facing it. From there the links seen lie 2-4 m ahead, mid-window, and they stay in view
    /// while the vehicle backs off, from viewpoints farther apart than the planner's 0.2 m
    /// (`VIEW_SEPARATION_M`), so the planner can confirm them. (Backing off the way it came
    /// instead leaves the chain: main job, seed 7, the vehicle came to the chain's end link
    /// square to the chain, backed off 2 m off the chain, and the sweep from there confirmed
    /// nothing.) `None`: nothing seen, or seen within 0.5 m of the link, or no link to back
    /// off from.
    fn toward_unconfirmed(&self, z_m: f64) -> Option<(Vec<[f64; 3]>, f64)> {
        if self.backoff_m <= 0.0 {
            return None;
        }
        let seen = self.unconfirmed_mean()?;
        let link = self.link.borrow();
        let last = *link.visited_waypoints().last()?;
        let (dx, dy) = (seen[0] - last[0], seen[1] - last[1]);
        if dx.hypot(dy) < 0.5 {
            return None;
        }
        let toward_seen = dy.atan2(dx);
        let dir = match link.last_visited_link_axis() {
            Some((_, axis)) => [axis, axis + PI]
                .into_iter()
                .map(wrap_pi)
                .find(|a| wrap_pi(a - toward_seen).abs() <= TOWARD_SEEN_RAD)
                .unwrap_or(toward_seen),
            None => toward_seen,
        };
        let point = [
            last[0] - self.backoff_m * dir.cos(),
            last[1] - self.backoff_m * dir.sin(),
            z_m,
        ];
        Some((vec![point], dir))
    }

    /// The approach to the links the sweep saw and no waypoint holds (their mean position over
    /// the dwells that saw some): from the sweep point straight towards them, to `approach_m`
    /// short of them, facing them; back away from them to that distance when nearer. The
    /// vehicle moves while they stay in view, so the planner gets detections of them from
    /// viewpoints apart, which it needs to confirm them (`VIEW_SEPARATION_M`, 0.2 m); from one
    /// standing viewpoint it confirms nothing (bend world, seed 5: the look at the chain start
    /// saw links 12-14 nine times and no waypoint came). `None`: nothing seen, no approach
    /// asked, approached already, or the links lie within 0.3 m of the sweep point's distance
    /// already.
    fn approach(&self, z_m: f64) -> Option<(Vec<[f64; 3]>, f64)> {
        if self.approach_m <= 0.0 || self.approach_facing_rad.is_some() {
            return None;
        }
        let seen = self.unconfirmed_mean()?;
        let p = self.sweep_point();
        let (dx, dy) = (seen[0] - p[0], seen[1] - p[1]);
        let d = dx.hypot(dy);
        if d < 1e-6 || (d - self.approach_m).abs() < 0.3 {
            return None;
        }
        let k = (d - self.approach_m) / d;
        let point = [p[0] + k * dx, p[1] + k * dy, z_m];
        Some((vec![point], dy.atan2(dx)))
    }

    /// The mean position of the links the sweep saw that no waypoint holds (NED m, x y), over
    /// the dwells that saw some; `None` when none did.
    fn unconfirmed_mean(&self) -> Option<[f64; 2]> {
        let (sum, n) = self.unconfirmed_sum;
        (n > 0).then(|| [sum[0] / n as f64, sum[1] / n as f64])
    }

    fn set_stage(&mut self, stage: Stage, now: f64) {
        self.stage = stage;
        self.stage_since_s = now;
    }

    /// Where the sweep turns: the back-off path's end, or where the turn-around began.
    fn sweep_point(&self) -> [f64; 3] {
        self.backoff_path
            .last()
            .copied()
            .unwrap_or(self.start_ned_m)
    }

    /// Coming back, point `k` of the way: the back-off path's point `k - 1`, or where the
    /// turn-around began for `k == 0`.
    fn return_target(&self, k: usize) -> [f64; 3] {
        match k.checked_sub(1) {
            Some(i) => self.backoff_path[i.min(self.backoff_path.len().saturating_sub(1))],
            None => self.start_ned_m,
        }
    }
}

impl Leaf for TurnAround {
    fn start(&mut self, ctx: &mut LeafCtx<'_>) -> LeafResult {
        let angle = ctx.input::<f64>("angle_deg")?.to_radians();
        let step = ctx.opt_input::<f64>("step_deg")?.map(f64::to_radians);
        let backoff_m: f64 = ctx.input("backoff_m")?;
        let approach_m: f64 = ctx.input("approach_m")?;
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
            let visited = link.visited_waypoints();
            self.start_ned_m = nav.position_ned_m;
            let path = backoff_path(
                &visited,
                nav.position_ned_m,
                nav.orientation_rad[2],
                backoff_m,
            );
            // The first link reached, alone: sweep on the spot first (the links next to it may
            // lie beyond the near blind zone already), and back off only if that finds nothing.
            self.second_look = None;
            let (path, yaw0) = match path {
                Some(p) if visited.len() == 1 => {
                    self.second_look = Some(p);
                    (Vec::new(), nav.orientation_rad[2])
                }
                Some(p) => p,
                None => (Vec::new(), nav.orientation_rad[2]),
            };
            self.backoff_path = path;
            self.unconfirmed_sum = ([0.0; 2], 0);
            self.angle_rad = angle;
            self.backoff_m = backoff_m;
            self.approach_m = approach_m;
            self.approach_facing_rad = None;
            self.step_rad = step;
            self.headings_rad = self.sweep_headings(&link, yaw0);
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
        let (unvisited, yaw, position, stopped, has_controller) = {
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
                nav.position_ned_m,
                link.stopped(),
                link.controller().is_some(),
            )
        };
        let timed_out = now - self.stage_since_s > stage_timeout_s;
        if unvisited && self.approach_facing_rad.is_some() {
            // Found by the approach: the following goes on from here.
            ctx.output("new_links", true)?;
            return Ok(Status::Success);
        }
        if unvisited {
            // Backed off: back to where the turn-around began first, the way it came.
            let returning_to = match self.stage {
                Stage::Returning(k) => Some(k),
                Stage::BackingOff(k) => Some(k),
                Stage::Turning(_) | Stage::Dwelling(..) if !self.backoff_path.is_empty() => {
                    Some(self.backoff_path.len() - 1)
                }
                _ => None,
            };
            let Some(k) = returning_to else {
                ctx.output("new_links", true)?;
                return Ok(Status::Success);
            };
            if !matches!(self.stage, Stage::Returning(_)) {
                self.set_stage(Stage::Returning(k), now);
            }
        }
        match self.stage {
            Stage::Stopping => {
                self.link.borrow_mut().request_motion(MotionRequest::Hold);
                if stopped || !has_controller || timed_out {
                    let next = if self.backoff_path.is_empty() {
                        Stage::Turning(0)
                    } else {
                        Stage::BackingOff(0)
                    };
                    self.set_stage(next, now);
                }
            }
            Stage::BackingOff(k) => {
                let last = k + 1 == self.backoff_path.len();
                let there = horizontal_distance(position, self.backoff_path[k])
                    <= BACKOFF_TOLERANCE_M
                    && (!last || wrap_pi(yaw - self.headings_rad[0]).abs() <= tol);
                if there || timed_out {
                    if timed_out {
                        tracing::warn!(
                            node = ctx.path(),
                            "back-off point not reached in {stage_timeout_s} s"
                        );
                    }
                    let next = if last {
                        Stage::Turning(0)
                    } else {
                        Stage::BackingOff(k + 1)
                    };
                    self.set_stage(next, now);
                }
            }
            Stage::Returning(k) => {
                let target = self.return_target(k);
                if horizontal_distance(position, target) <= BACKOFF_TOLERANCE_M || timed_out {
                    if k == 0 {
                        ctx.output("new_links", true)?;
                        return Ok(Status::Success);
                    }
                    self.set_stage(Stage::Returning(k - 1), now);
                }
            }
            Stage::Turning(i) => {
                if wrap_pi(yaw - self.headings_rad[i]).abs() <= tol || timed_out {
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
                // few more detections of them, from other viewpoints, so look longer (up to
                // MAX_DWELLS dwells), turned a little left, then right, of them.
                let unconfirmed = {
                    let link = self.link.borrow();
                    let known = link.waypoints().map(|w| w.as_slice()).unwrap_or(&[]);
                    let (mut n, mut sum) = (0usize, [0.0; 2]);
                    for d in link.recent_links(now - since) {
                        if known
                            .iter()
                            .all(|k| horizontal_distance(k.position_ned_m, d) > UNCONFIRMED_M)
                        {
                            n += 1;
                            sum[0] += d[0];
                            sum[1] += d[1];
                        }
                    }
                    (n > 0).then(|| [sum[0] / n as f64, sum[1] / n as f64])
                };
                if let Some(c) = unconfirmed {
                    let (sum, n) = &mut self.unconfirmed_sum;
                    sum[0] += c[0];
                    sum[1] += c[1];
                    *n += 1;
                }
                let longest = dwell_s
                    * if unconfirmed.is_some() {
                        MAX_DWELLS
                    } else {
                        1.0
                    };
                let extra = ((now - since) / dwell_s.max(1e-3)).floor();
                self.look_again_rad = match unconfirmed {
                    Some(c) if extra >= 1.0 => {
                        let bearing = (c[1] - position[1]).atan2(c[0] - position[0]);
                        let side = if extra < 2.0 { -1.0 } else { 1.0 };
                        Some(wrap_pi(bearing + side * LOOK_AGAIN_RAD))
                    }
                    _ => None,
                };
                if now - since >= longest {
                    self.look_again_rad = None;
                    if i + 1 == self.headings_rad.len() {
                        let second_look = self
                            .second_look
                            .take()
                            .filter(|_| self.unconfirmed_sum.1 > 0);
                        if let Some((path, yaw0)) = second_look {
                            let (path, yaw0) =
                                self.toward_unconfirmed(position[2]).unwrap_or((path, yaw0));
                            self.backoff_path = path;
                            let headings = self.sweep_headings(&self.link.borrow(), yaw0);
                            self.headings_rad = headings;
                            self.set_stage(Stage::BackingOff(0), now);
                            return Ok(Status::Running);
                        }
                        if let Some((path, facing)) = self.approach(position[2]) {
                            self.backoff_path = path;
                            self.approach_facing_rad = Some(facing);
                            let headings = self.sweep_headings(&self.link.borrow(), facing);
                            self.headings_rad = headings;
                            self.unconfirmed_sum = ([0.0; 2], 0);
                            self.set_stage(Stage::BackingOff(0), now);
                            return Ok(Status::Running);
                        }
                        ctx.output("new_links", false)?;
                        return Ok(Status::Success);
                    }
                    self.set_stage(Stage::Turning(i + 1), now);
                }
            }
        }
        // Moving along the back-off path, the vehicle faces the end of the chain (where the
        // turn-around began).
        let facing_start = |from: [f64; 3], fallback: f64| {
            let (dx, dy) = (self.start_ned_m[0] - from[0], self.start_ned_m[1] - from[1]);
            if dx.hypot(dy) > BACKOFF_TOLERANCE_M {
                dy.atan2(dx)
            } else {
                fallback
            }
        };
        let goal = match self.stage {
            Stage::Stopping => None,
            Stage::BackingOff(k) => {
                let target = self.backoff_path[k];
                let facing = self
                    .approach_facing_rad
                    .unwrap_or_else(|| facing_start(target, self.headings_rad[0]));
                Some((target, facing))
            }
            Stage::Returning(k) => {
                let target = self.return_target(k);
                Some((target, facing_start(position, yaw)))
            }
            Stage::Turning(i) => Some((self.sweep_point(), self.headings_rad[i])),
            Stage::Dwelling(i, _) => Some((
                self.sweep_point(),
                self.look_again_rad.unwrap_or(self.headings_rad[i]),
            )),
        };
        if let Some((target_ned_m, yaw_rad)) = goal {
            self.link.borrow_mut().request_motion(MotionRequest::Pose {
                target_ned_m,
                altitude_m: Some(altitude_m),
                yaw_rad,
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
    use super::backoff_path;
    use std::f64::consts::PI;

    #[test]
    fn backoff_goes_back_along_the_visited_waypoints_facing_the_end() {
        // Visited along +north, the vehicle on the last one.
        let visited: Vec<[f64; 3]> = (0..6).map(|k| [0.5 * k as f64, 0.0, 15.0]).collect();
        let (path, yaw) = backoff_path(&visited, [2.5, 0.1, 14.0], 0.0, 1.2).unwrap();
        // Through the waypoints at 2.0 and 1.5 m north on the way.
        assert_eq!(path.len(), 3, "{path:?}");
        let p = path[2];
        assert!(
            (p[0] - 1.3).abs() < 1e-9 && p[1].abs() < 1e-9 && p[2] == 14.0,
            "{p:?}"
        );
        assert!(yaw.abs() < 1e-9, "faces north, the end: {yaw}");
        // Round a corner: back along the visited path, facing the last waypoint.
        let corner = [[0.0, 1.0, 15.0], [0.0, 0.0, 15.0], [1.0, 0.0, 15.0]];
        let (path, yaw) = backoff_path(&corner, [1.0, 0.0, 14.0], 0.0, 1.5).unwrap();
        assert_eq!(path[0], [0.0, 0.0, 14.0], "round the corner, not across it");
        let p = path[1];
        assert!(p[0].abs() < 1e-9 && (p[1] - 0.5).abs() < 1e-9, "{p:?}");
        assert!((yaw - (-0.5f64).atan2(1.0)).abs() < 1e-9, "{yaw}");
        // Away from the last waypoint, or with no back-off: none.
        assert!(backoff_path(&visited, [0.0, 0.0, 14.0], 0.0, 1.2).is_none());
        assert!(backoff_path(&visited, [2.5, 0.0, 14.0], 0.0, 0.0).is_none());
        // One waypoint: straight back behind the vehicle (heading east: west of it), facing it.
        let (path, yaw) = backoff_path(&visited[..1], [0.1, 0.0, 14.0], PI / 2.0, 1.2).unwrap();
        assert_eq!(path.len(), 1, "{path:?}");
        let p = path[0];
        assert!(
            p[0].abs() < 1e-9 && (p[1] + 1.2).abs() < 1e-9 && p[2] == 14.0,
            "{p:?}"
        );
        assert!((yaw - PI / 2.0).abs() < 1e-9, "{yaw}");
    }

    #[test]
    fn backoff_follows_the_chain_when_the_visit_order_jumps() {
        // Followed from the middle (2.0 m north) to the north end, then from the middle to
        // the south end: the visit order has the north end just before the south part.
        let mut visited: Vec<[f64; 3]> = (4..=10).map(|k| [0.5 * k as f64, 0.0, 15.0]).collect();
        visited.extend((0..=3).rev().map(|k| [0.5 * k as f64, 0.0, 15.0]));
        let (path, yaw) = backoff_path(&visited, [0.05, 0.0, 14.0], PI, 1.5).unwrap();
        let p = *path.last().unwrap();
        assert!(
            (p[0] - 1.5).abs() < 1e-9 && p[1].abs() < 1e-9,
            "1.5 m back along the chain, not towards the north end: {path:?}"
        );
        assert!(
            path.iter().all(|q| q[1].abs() < 1e-9 && q[0] <= 1.5 + 1e-9),
            "{path:?}"
        );
        assert!(
            (yaw.abs() - std::f64::consts::PI).abs() < 1e-9,
            "faces south, the end: {yaw}"
        );
        // A gap wider than a hop: straight on from the last waypoint passed.
        let gap = [[3.0, 0.0, 15.0], [0.5, 0.0, 15.0], [0.0, 0.0, 15.0]];
        let (path, _) = backoff_path(&gap, [0.0, 0.0, 14.0], PI, 1.5).unwrap();
        let p = *path.last().unwrap();
        assert!((p[0] - 1.5).abs() < 1e-9, "{path:?}");
        // Followed back towards links visited before (south of it, ahead): no end of the
        // chain, no back-off. One visited waypoint ahead alone (the first link reached) is
        // not enough.
        let lone: Vec<[f64; 3]> = std::iter::once([1.0, 0.0, 15.0])
            .chain((3..=8).rev().map(|k| [0.5 * k as f64, 0.0, 15.0]))
            .collect();
        assert!(backoff_path(&lone, [1.5, 0.0, 14.0], PI, 1.5).is_some());
        let mut back: Vec<[f64; 3]> = (0..=2).map(|k| [0.5 * k as f64, 0.0, 15.0]).collect();
        back.extend((3..=8).rev().map(|k| [0.5 * k as f64, 0.0, 15.0]));
        assert!(backoff_path(&back, [1.5, 0.0, 14.0], PI, 1.5).is_none());
        // ... and the same round a bend, as in bend seed 1: the links visited first run east
        // from the bend at (0, 0) and then north; the look at the start found the stretch
        // south-west of the bend, followed back (heading north-east) to 0.6 m short of it.
        let mut bend: Vec<[f64; 3]> = (0..=4).map(|k| [0.0, 0.5 * k as f64, 15.0]).collect();
        bend.extend((1..=3).map(|k| [0.5 * k as f64, 2.0, 15.0]));
        bend.extend(
            (1..=4)
                .rev()
                .map(|k| [-0.3 * k as f64, -0.3 * k as f64, 15.0]),
        );
        let heading = PI / 4.0;
        assert!(backoff_path(&bend, [-0.3, -0.3, 14.0], heading, 2.0).is_none());
        // The same stretch followed the other way, out from the bend: its far end is an end,
        // and the back-off goes back over it and round the bend.
        bend.truncate(8);
        bend.extend((1..=4).map(|k| [-0.3 * k as f64, -0.3 * k as f64, 15.0]));
        let (path, _) = backoff_path(&bend, [-1.2, -1.2, 14.0], heading + PI, 2.0).unwrap();
        let p = *path.last().unwrap();
        let round = 2.0 - 4.0 * 0.18f64.sqrt();
        assert!(p[0].abs() < 1e-9 && (p[1] - round).abs() < 1e-9, "{path:?}");
        // No other visited waypoint within a hop: sweep where it stands.
        let far = [[3.0, 0.0, 15.0], [0.0, 0.0, 15.0]];
        assert!(backoff_path(&far, [0.0, 0.0, 14.0], PI, 1.5).is_none());
    }
}
