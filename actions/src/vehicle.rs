//! The vehicle as the mission's leaves see it: the newest bus messages from the vehicle-side
//! processes, and the requests the leaves make in one tick, merged into one controller goal.
//!
//! The leaves never touch the bus. The executive's step loop feeds received messages in with
//! the `on_*` methods, ticks the tree, then takes the outgoing messages with
//! [`VehicleLink::take_outbox`] and publishes them. This keeps every leaf testable without a bus
//! and makes the honest loop explicit: nothing here is ground truth.
//!
//! Control requests of one tick are merged into one [`ControllerGoal`] (the paper's dual
//! controller): a position request (waypoint, pose, hold) from one leaf, plus optionally a
//! look-at point from `CenterLastLinkInView`. A tick with no request sends `Hold`, so a vehicle
//! whose mission finished or stalled holds its position.

use std::collections::VecDeque;

use catena_bus::msg::{
    ControlMode, ControllerGoal, ControllerStatus, LinkDetections, NavState, PlannerCommand,
    Waypoints, YawMode,
};

/// The window of "recent" detections for [`VehicleLink::recent_links`], s.
pub const RECENT_WINDOW_S: f64 = 30.0;
/// Detections are remembered this long (for the chain's direction at a link visited a while
/// ago, [`VehicleLink::chain_axis_near_rad`]), s ...
pub const LINK_MEMORY_S: f64 = 600.0;
/// ... and at most this many (the newest).
const LINK_MEMORY_MAX: usize = 4000;
/// The detections within this of a visited waypoint are its link's own, m (less than half a
/// pitch).
const OWN_LINK_RADIUS_M: f64 = 0.25;

/// Link orientations within this of each other agree on the chain's axis, rad (15 deg).
pub const AXIS_AGREEMENT_RAD: f64 = 0.26;
/// The agreeing group must hold at least this share of the detections considered.
pub const AXIS_MAJORITY: f64 = 0.6;
/// At most this many (the newest) detections are considered for the axis.
const AXIS_MAX_SAMPLES: usize = 200;

/// Position request of one tick.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum MotionRequest {
    /// Keep the pose held since the hold began.
    Hold,
    /// Go along a straight line to `target_ned_m` at `speed_m_s`; `altitude_m` replaces
    /// the target depth when set. Yaw faces the path unless a look-at point is requested.
    Waypoint {
        target_ned_m: [f64; 3],
        altitude_m: Option<f64>,
        speed_m_s: f64,
        tolerance_m: f64,
    },
    /// Go to x, y, z (or altitude) and turn to `yaw_rad`.
    Pose {
        target_ned_m: [f64; 3],
        altitude_m: Option<f64>,
        yaw_rad: f64,
        tolerance_m: f64,
    },
}

/// Messages to publish after a tick.
#[derive(Debug, Clone, Default)]
pub struct Outbox {
    pub goal: Option<ControllerGoal>,
    pub planner_command: Option<PlannerCommand>,
}

/// Shared between the leaves of one tree (through `Rc<RefCell<_>>`) and the step loop.
#[derive(Debug, Default)]
pub struct VehicleLink {
    now_s: f64,
    nav: Option<NavState>,
    controller: Option<ControllerStatus>,
    waypoints: Option<Waypoints>,
    waypoints_s: Option<f64>,
    detections_s: Option<f64>,
    /// Bus time of the newest detection message that held at least one link, s.
    links_seen_s: Option<f64>,
    /// Number of detector results received (with or without links).
    detection_messages: u64,
    /// Number of individual link detections received.
    links_detected: u64,
    /// Link detections of the last [`LINK_MEMORY_S`]: (bus time s, world position NED m,
    /// orientation of the link's long axis in the world, rad modulo pi).
    recent_links: VecDeque<(f64, [f64; 3], f64)>,
    motion: Option<MotionRequest>,
    look_at_ned_m: Option<[f64; 3]>,
    planner_command: Option<u8>,
    last_goal: Option<ControllerGoal>,
    next_goal_id: u64,
}

impl VehicleLink {
    pub fn new() -> Self {
        Self {
            next_goal_id: 1,
            ..Self::default()
        }
    }

    // ---- inputs, called by the step loop ------------------------------------------------

    pub fn set_time(&mut self, now_s: f64) {
        self.now_s = now_s;
    }

    pub fn on_nav(&mut self, nav: &NavState) {
        self.nav = Some(*nav);
    }

    pub fn on_controller_status(&mut self, status: &ControllerStatus) {
        self.controller = Some(*status);
    }

    pub fn on_waypoints(&mut self, waypoints: &Waypoints) {
        self.waypoints = Some(*waypoints);
        self.waypoints_s = Some(self.now_s);
    }

    pub fn on_detections(&mut self, detections: &LinkDetections) {
        self.detection_messages += 1;
        self.detections_s = Some(self.now_s);
        if detections.count > 0 {
            self.links_detected += detections.as_slice().len() as u64;
            self.links_seen_s = Some(self.now_s);
            for d in detections.as_slice() {
                self.recent_links.push_back((
                    self.now_s,
                    d.center_world_ned_m,
                    d.orientation_world_rad,
                ));
            }
        }
        while let Some(&(t, _, _)) = self.recent_links.front() {
            if self.now_s - t > LINK_MEMORY_S || self.recent_links.len() > LINK_MEMORY_MAX {
                self.recent_links.pop_front();
            } else {
                break;
            }
        }
    }

    // ---- what the leaves read -------------------------------------------------------------

    /// Engine time of the current tick, s.
    pub fn now_s(&self) -> f64 {
        self.now_s
    }

    /// The navigation estimate, once the navigator reports it valid.
    pub fn nav(&self) -> Option<&NavState> {
        self.nav.as_ref().filter(|n| n.valid == 1)
    }

    pub fn controller(&self) -> Option<&ControllerStatus> {
        self.controller.as_ref()
    }

    pub fn waypoints(&self) -> Option<&Waypoints> {
        self.waypoints.as_ref()
    }

    /// Positions of the waypoints visited so far, NED m, in the planner's order (it lists the
    /// visited ones first, in the order they were visited); empty without waypoints.
    pub fn visited_waypoints(&self) -> Vec<[f64; 3]> {
        self.waypoints
            .as_ref()
            .map(|w| {
                w.as_slice()
                    .iter()
                    .filter(|p| p.visited == 1)
                    .map(|p| p.position_ned_m)
                    .collect()
            })
            .unwrap_or_default()
    }

    /// Seconds since the planner last published, or `None` if it never did.
    pub fn waypoints_age_s(&self) -> Option<f64> {
        self.waypoints_s.map(|t| self.now_s - t)
    }

    /// Seconds since the detector last published a result, or `None` if it never did.
    pub fn detections_age_s(&self) -> Option<f64> {
        self.detections_s.map(|t| self.now_s - t)
    }

    /// Seconds since a detector result last held a link, or `None` if none ever did.
    pub fn links_seen_age_s(&self) -> Option<f64> {
        self.links_seen_s.map(|t| self.now_s - t)
    }

    /// World positions (NED m) of the link detections received in the last `window_s`
    /// (at most [`LINK_MEMORY_S`]).
    pub fn recent_links(&self, window_s: f64) -> impl Iterator<Item = [f64; 3]> + '_ {
        let now = self.now_s;
        self.recent_links
            .iter()
            .filter(move |(t, _, _)| now - t <= window_s)
            .map(|(_, p, _)| *p)
    }

    /// Direction of the chain's axis (rad, modulo pi, NED yaw convention) from the orientations
    /// of the links detected in the last `window_s`: the largest group of detections that agree
    /// within [`AXIS_AGREEMENT_RAD`] (a robust mode, so that a few false detections across the
    /// chain do not hide it), when it holds at least two detections and
    /// [`AXIS_MAJORITY`] of them; the circular mean of that group.
    pub fn chain_axis_rad(&self, window_s: f64) -> Option<f64> {
        self.chain_axis_near_rad(window_s, None)
    }

    /// As [`Self::chain_axis_rad`], from the detections within `near.1` m (horizontally) of
    /// the point `near.0` (NED m) only, when given: the local direction of a chain that bends.
    pub fn chain_axis_near_rad(&self, window_s: f64, near: Option<([f64; 3], f64)>) -> Option<f64> {
        let now = self.now_s;
        // Doubled angles make orientations modulo pi into directions modulo 2 pi. The newest
        // AXIS_MAX_SAMPLES only: the mode search is quadratic.
        let doubled: Vec<(f64, f64)> = self
            .recent_links
            .iter()
            .rev()
            .filter(|(t, p, _)| {
                now - t <= window_s && near.is_none_or(|(q, r)| horizontal_distance(*p, q) <= r)
            })
            .take(AXIS_MAX_SAMPLES)
            .map(|(_, _, o)| ((2.0 * o).cos(), (2.0 * o).sin()))
            .collect();
        let n = doubled.len();
        if n < 2 {
            return None;
        }
        let agree = (2.0 * AXIS_AGREEMENT_RAD).cos();
        let mut best = (0usize, 0.0, 0.0);
        for &(ci, si) in &doubled {
            let (mut k, mut c, mut s) = (0usize, 0.0, 0.0);
            for &(cj, sj) in &doubled {
                if ci * cj + si * sj >= agree {
                    k += 1;
                    c += cj;
                    s += sj;
                }
            }
            if k > best.0 {
                best = (k, c, s);
            }
        }
        let (k, c, s) = best;
        if k < 2 || (k as f64) < AXIS_MAJORITY * n as f64 {
            return None;
        }
        Some(0.5 * s.atan2(c))
    }

    /// The last visited waypoint (NED m) and the chain's axis there ([`Self::link_axis_at`]).
    pub fn last_visited_link_axis(&self) -> Option<([f64; 3], f64)> {
        let last = *self.visited_waypoints().last()?;
        Some((last, self.link_axis_at(last)?))
    }

    /// The visited waypoint nearest `p` (NED m, horizontally) and the chain's axis there
    /// ([`Self::link_axis_at`]); `None` without a visited waypoint or without an axis there.
    /// The near side of a gap the vehicle is about to cross: after a turn-around that found
    /// links beyond the start, the vehicle comes back over links visited long before the last.
    pub fn nearest_visited_link_axis(&self, p: [f64; 3]) -> Option<([f64; 3], f64)> {
        let nearest = self
            .visited_waypoints()
            .into_iter()
            .min_by(|a, b| horizontal_distance(*a, p).total_cmp(&horizontal_distance(*b, p)))?;
        Some((nearest, self.link_axis_at(nearest)?))
    }

    /// The chain's axis at the link waypoint `p` (NED m; rad, modulo pi): the orientation of
    /// that link's own detections (within [`OWN_LINK_RADIUS_M`]), however old, as long as
    /// they are remembered ([`LINK_MEMORY_S`]).
    pub fn link_axis_at(&self, p: [f64; 3]) -> Option<f64> {
        self.chain_axis_near_rad(LINK_MEMORY_S, Some((p, OWN_LINK_RADIUS_M)))
    }

    /// Individual link detections received so far.
    pub fn links_detected(&self) -> u64 {
        self.links_detected
    }

    pub fn detection_messages(&self) -> u64 {
        self.detection_messages
    }

    /// True when the controller reports the current goal reached and echoes its id.
    pub fn goal_reached(&self) -> bool {
        match (&self.controller, &self.last_goal) {
            (Some(s), Some(g)) => s.goal_id == g.goal_id && s.reached == 1,
            _ => false,
        }
    }

    /// True when the controller reports the vehicle practically still.
    pub fn stopped(&self) -> bool {
        self.controller.map(|s| s.stopped == 1).unwrap_or(false)
    }

    // ---- what the leaves request ------------------------------------------------------------

    /// Requests a motion for this tick; the last request of a tick wins.
    pub fn request_motion(&mut self, request: MotionRequest) {
        self.motion = Some(request);
    }

    /// Requests that `point_ned_m` be kept in the middle of the FLS field of view this tick.
    pub fn request_look_at(&mut self, point_ned_m: [f64; 3]) {
        self.look_at_ned_m = Some(point_ned_m);
    }

    /// Asks the planner to forget every detection.
    pub fn request_planner_reset(&mut self) {
        self.planner_command = Some(1);
    }

    /// Asks the planner to mark the current waypoint visited.
    pub fn request_planner_advance(&mut self) {
        self.planner_command = Some(2);
    }

    // ---- output, called by the step loop after a tick -------------------------------------

    /// Merges this tick's requests into the messages to publish and clears them.
    pub fn take_outbox(&mut self) -> Outbox {
        let goal = self.compose_goal();
        let planner_command = self.planner_command.take().map(|command| PlannerCommand {
            command,
            ..Default::default()
        });
        self.motion = None;
        self.look_at_ned_m = None;
        Outbox {
            goal: Some(goal),
            planner_command,
        }
    }

    fn compose_goal(&mut self) -> ControllerGoal {
        let mut goal = ControllerGoal {
            mode: ControlMode::Hold as u8,
            yaw_mode: YawMode::PathTangent as u8,
            ..Default::default()
        };
        match self.motion {
            None | Some(MotionRequest::Hold) => {}
            Some(MotionRequest::Waypoint {
                target_ned_m,
                altitude_m,
                speed_m_s,
                tolerance_m,
            }) => {
                goal.mode = ControlMode::Waypoint as u8;
                goal.pose = [target_ned_m[0], target_ned_m[1], target_ned_m[2], 0.0];
                if let Some(a) = altitude_m {
                    goal.altitude_mode = 1;
                    goal.pose[2] = a;
                }
                goal.max_speed_m_s = speed_m_s;
                goal.tolerance_m = tolerance_m;
                if let Some(p) = self.look_at_ned_m {
                    goal.yaw_mode = YawMode::LookAt as u8;
                    goal.look_at_ned_m = p;
                }
            }
            Some(MotionRequest::Pose {
                target_ned_m,
                altitude_m,
                yaw_rad,
                tolerance_m,
            }) => {
                goal.mode = ControlMode::Pose as u8;
                goal.yaw_mode = YawMode::Absolute as u8;
                goal.pose = [target_ned_m[0], target_ned_m[1], target_ned_m[2], yaw_rad];
                if let Some(a) = altitude_m {
                    goal.altitude_mode = 1;
                    goal.pose[2] = a;
                }
                goal.tolerance_m = tolerance_m;
            }
        }
        // Same request as last tick: keep the goal id, so "reached" refers to it.
        goal.goal_id = match &self.last_goal {
            Some(prev) if same_request(prev, &goal) => prev.goal_id,
            _ => {
                let id = self.next_goal_id;
                self.next_goal_id += 1;
                id
            }
        };
        self.last_goal = Some(goal);
        goal
    }
}

/// Two goals ask for the same thing (the look-at point may move without restarting the goal).
fn same_request(a: &ControllerGoal, b: &ControllerGoal) -> bool {
    a.mode == b.mode
        && a.altitude_mode == b.altitude_mode
        && a.pose == b.pose
        && a.max_speed_m_s == b.max_speed_m_s
        && a.tolerance_m == b.tolerance_m
        && (a.yaw_mode == YawMode::LookAt as u8) == (b.yaw_mode == YawMode::LookAt as u8)
}

/// The link as the leaves of one tree share it.
pub type Shared = std::rc::Rc<std::cell::RefCell<VehicleLink>>;

/// Longest a leaf waits for the vehicle to stop when halted, s (then it lets the tree go on,
/// with a warning: the controller keeps holding anyway).
pub const MAX_HALT_S: f64 = 20.0;

/// Halting for leaves that move the vehicle: hold, and report `Halting` until the controller
/// says the vehicle is still.
#[derive(Debug, Default)]
pub struct StopOnHalt {
    since_s: Option<f64>,
}

impl StopOnHalt {
    pub fn halt(&mut self, link: &mut VehicleLink, path: &str) -> catena_engine::Halt {
        let now = link.now_s();
        let since = *self.since_s.get_or_insert(now);
        link.request_motion(MotionRequest::Hold);
        // No controller ever answered (a dry run, a test without processes): nothing moves.
        let done = link.controller().is_none() || link.stopped();
        if done {
            self.since_s = None;
            return catena_engine::Halt::Done;
        }
        if now - since > MAX_HALT_S {
            tracing::warn!(
                node = path,
                "vehicle not still after {MAX_HALT_S} s of holding; going on"
            );
            self.since_s = None;
            return catena_engine::Halt::Done;
        }
        catena_engine::Halt::Halting
    }
}

/// Horizontal distance between two NED points, m.
pub fn horizontal_distance(a: [f64; 3], b: [f64; 3]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt()
}

/// The angle `a` (rad) wrapped into [-pi, pi).
pub fn wrap_pi(a: f64) -> f64 {
    use std::f64::consts::PI;
    (a + PI).rem_euclid(2.0 * PI) - PI
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wrap_keeps_angles_in_minus_pi_pi() {
        assert!(
            (wrap_pi(3.0 * std::f64::consts::PI / 2.0) + std::f64::consts::PI / 2.0).abs() < 1e-12
        );
        assert!((wrap_pi(-0.1) + 0.1).abs() < 1e-12);
    }

    fn waypoint(x: f64) -> MotionRequest {
        MotionRequest::Waypoint {
            target_ned_m: [x, 0.0, 10.0],
            altitude_m: Some(1.0),
            speed_m_s: 0.1,
            tolerance_m: 0.3,
        }
    }

    #[test]
    fn a_tick_without_requests_holds() {
        let mut link = VehicleLink::new();
        let out = link.take_outbox();
        let goal = out.goal.unwrap();
        assert_eq!(goal.mode, ControlMode::Hold as u8);
        assert!(out.planner_command.is_none());
    }

    #[test]
    fn waypoint_and_look_at_merge_into_one_dual_goal() {
        let mut link = VehicleLink::new();
        link.request_motion(waypoint(3.0));
        link.request_look_at([5.0, 1.0, 11.0]);
        let goal = link.take_outbox().goal.unwrap();
        assert_eq!(goal.mode, ControlMode::Waypoint as u8);
        assert_eq!(goal.yaw_mode, YawMode::LookAt as u8);
        assert_eq!(goal.altitude_mode, 1);
        assert_eq!(goal.pose[2], 1.0);
        assert_eq!(goal.look_at_ned_m, [5.0, 1.0, 11.0]);
        // Requests are per tick: the next tick without them holds.
        assert_eq!(
            link.take_outbox().goal.unwrap().mode,
            ControlMode::Hold as u8
        );
    }

    #[test]
    fn goal_id_is_kept_while_the_request_is_the_same() {
        let mut link = VehicleLink::new();
        link.request_motion(waypoint(3.0));
        link.request_look_at([5.0, 1.0, 11.0]);
        let a = link.take_outbox().goal.unwrap().goal_id;
        link.request_motion(waypoint(3.0));
        link.request_look_at([5.5, 1.2, 11.0]); // a moving look-at point is the same goal
        let b = link.take_outbox().goal.unwrap().goal_id;
        link.request_motion(waypoint(4.0));
        let c = link.take_outbox().goal.unwrap().goal_id;
        assert_eq!(a, b);
        assert_ne!(b, c);
    }

    #[test]
    fn reached_refers_to_the_current_goal_only() {
        let mut link = VehicleLink::new();
        link.request_motion(waypoint(3.0));
        let goal = link.take_outbox().goal.unwrap();
        link.on_controller_status(&ControllerStatus {
            goal_id: goal.goal_id,
            reached: 1,
            ..Default::default()
        });
        assert!(link.goal_reached());
        link.request_motion(waypoint(4.0));
        link.take_outbox();
        assert!(!link.goal_reached());
    }

    #[test]
    fn detections_track_when_links_were_last_seen() {
        let mut link = VehicleLink::new();
        link.set_time(1.0);
        link.on_detections(&LinkDetections::default());
        assert_eq!(link.detection_messages(), 1);
        assert_eq!(link.links_seen_age_s(), None);
        let mut d = LinkDetections {
            count: 2,
            ..Default::default()
        };
        d.detections[0].score = 0.8;
        link.set_time(2.0);
        link.on_detections(&d);
        link.set_time(3.5);
        assert_eq!(link.links_seen_age_s(), Some(1.5));
        assert_eq!(link.links_detected(), 2);
    }
}
