//! The controller core: goal and navigation in, thruster setpoints and status out.
//!
//! One [`Controller::update`] per control cycle runs, in order:
//! 1. **Goal selection** — the last valid goal, unless it is older than `goal_timeout_s` (then
//!    hold, `goal_id = 0`, [`SafetyFlag::GoalTimeout`]) or was refused by the geofence (then
//!    hold, the refused `goal_id` echoed with [`SafetyFlag::Geofence`]). Outside the fence the
//!    vehicle holds at the nearest boundary point. Without a valid, recent navigation estimate
//!    there is no thrust at all ([`SafetyFlag::NavInvalid`]).
//! 2. **High level** (paper 2.3) — waypoint mode: straight-line approach at the goal's speed,
//!    depth or altitude by the pose PID, yaw by path tangent, absolute yaw, the look-at
//!    yaw-rate controller or a yaw rate. Pose / hold: the pose PID. Twist: the goal's twist.
//! 3. **Safety clipping** of the twist request (depth, altitude, fence) and saturation by the
//!    maximum velocity.
//! 4. **Twist PID + open-loop model** -> wrench -> **allocation** -> setpoints.

use catena_bus::msg::{
    ControlMode, ControllerGoal, ControllerStatus, NavState, SafetyFlag, ThrusterSetpoints,
    Validate, YawMode, NUM_THRUSTERS,
};

use crate::allocation::Allocator;
use crate::cascade::{
    body_to_world_xy, saturate_twist, world_to_body_xy, wrap_angle, PoseController,
    TwistController, VehicleState,
};
use crate::config::ControllerConfig;
use crate::error::ConfigError;
use crate::guidance::{look_at_in_fov_frame, look_at_yaw_rate, Line};
use crate::safety::{check_goal, clip_fence_xy, clip_heave, depth_limit, Refusal};

/// Everything one control cycle produced.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ControlOutput {
    /// Thruster setpoints (header left for the publisher to fill).
    pub thrusters: ThrusterSetpoints,
    /// Status (header left for the publisher to fill).
    pub status: ControllerStatus,
    /// The mode in force.
    pub mode: ControlMode,
    /// Twist request after safety clipping and saturation (u, v, w m/s; r rad/s).
    pub twist_request: [f64; 4],
    /// Wrench requested by the twist stage, before allocation (X, Y, Z N; N N m).
    pub wrench_request: [f64; 4],
    /// For look-at goals: the point's y in the FoV mid-point frame, m (the paper's error).
    pub look_at_error_m: Option<f64>,
}

/// Shortest interval between two warnings about dropped inputs, s of bus time.
const WARN_INTERVAL_S: f64 = 10.0;

/// Rate limit for one kind of warning on bus time: the first event warns, later ones within
/// [`WARN_INTERVAL_S`] are counted and reported with the next warning.
#[derive(Debug, Clone, Default)]
struct WarnLimiter {
    last_s: Option<f64>,
    held: u64,
}

impl WarnLimiter {
    /// `Some(held)` when this event should be logged (`held` = events since the last warning).
    fn event(&mut self, now_s: f64) -> Option<u64> {
        match self.last_s {
            Some(t) if now_s - t < WARN_INTERVAL_S && now_s >= t => {
                self.held += 1;
                None
            }
            _ => {
                self.last_s = Some(now_s);
                Some(std::mem::take(&mut self.held))
            }
        }
    }
}

/// State of the current waypoint approach.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Approach {
    line: Line,
    /// Heading when the line was anchored (kept when the line is too short for a tangent).
    initial_yaw_rad: f64,
}

/// The controller core (pure: no bus, no clock of its own).
#[derive(Debug, Clone)]
pub struct Controller {
    cfg: ControllerConfig,
    allocator: Allocator,
    pose: PoseController,
    twist: TwistController,
    nav: Option<NavState>,
    nav_time_s: Option<f64>,
    goal: Option<ControllerGoal>,
    goal_time_s: Option<f64>,
    refusal: Option<Refusal>,
    start_s: Option<f64>,
    last_update_s: Option<f64>,
    /// Hold pose (x, y, z, yaw), captured when hold began.
    hold: Option<[f64; 4]>,
    approach: Option<Approach>,
    /// Last depth target derived from an altitude goal (used while the altitude is invalid).
    altitude_z_target: Option<f64>,
    /// Mode and goal id in force in the previous cycle.
    last: Option<(ControlMode, u64)>,
    outside_fence: bool,
    rejected_goals: u64,
    rejected_navs: u64,
    nav_warnings: WarnLimiter,
    goal_warnings: WarnLimiter,
}

impl Controller {
    /// A controller with a validated configuration.
    pub fn new(cfg: ControllerConfig) -> Result<Self, ConfigError> {
        cfg.validate().map_err(|problems| ConfigError::Invalid {
            origin: "controller configuration".into(),
            problems,
        })?;
        let allocator = Allocator::new(&cfg)?;
        Ok(Self {
            pose: PoseController::new(&cfg),
            twist: TwistController::new(&cfg),
            allocator,
            cfg,
            nav: None,
            nav_time_s: None,
            goal: None,
            goal_time_s: None,
            refusal: None,
            start_s: None,
            last_update_s: None,
            hold: None,
            approach: None,
            altitude_z_target: None,
            last: None,
            outside_fence: false,
            rejected_goals: 0,
            rejected_navs: 0,
            nav_warnings: WarnLimiter::default(),
            goal_warnings: WarnLimiter::default(),
        })
    }

    pub fn config(&self) -> &ControllerConfig {
        &self.cfg
    }

    pub fn allocator(&self) -> &Allocator {
        &self.allocator
    }

    /// Goals dropped because they did not validate.
    pub fn rejected_goals(&self) -> u64 {
        self.rejected_goals
    }

    /// Navigation messages dropped because they did not validate.
    pub fn rejected_navs(&self) -> u64 {
        self.rejected_navs
    }

    /// Pose held in hold mode (x, y, z, yaw), if hold is in force or was last.
    pub fn hold_pose(&self) -> Option<[f64; 4]> {
        self.hold
    }

    /// A navigation estimate received at bus time `now_s`.
    pub fn on_nav(&mut self, nav: &NavState, now_s: f64) {
        if let Err(e) = nav.validate() {
            self.rejected_navs += 1;
            if let Some(held) = self.nav_warnings.event(now_s) {
                tracing::warn!(
                    "controller: dropping an invalid NavState: {e} ({} dropped so far, {held} \
                     since the last warning)",
                    self.rejected_navs
                );
            }
            return;
        }
        self.nav = Some(*nav);
        self.nav_time_s = Some(now_s);
    }

    /// A goal received at bus time `now_s`. Invalid goals are dropped and counted; goals
    /// beyond the geofence are remembered as refused (the vehicle holds).
    pub fn on_goal(&mut self, goal: &ControllerGoal, now_s: f64) {
        if let Err(e) = goal.validate() {
            self.rejected_goals += 1;
            if let Some(held) = self.goal_warnings.event(now_s) {
                tracing::warn!(
                    "controller: dropping invalid goal {}: {e} ({} dropped so far, {held} since \
                     the last warning)",
                    goal.goal_id,
                    self.rejected_goals
                );
            }
            return;
        }
        let refusal = check_goal(goal, &self.cfg.safety).err();
        if let Some(Refusal::OutsideGeofence { target_ned_m }) = &refusal {
            if self.refusal.is_none() || self.goal.map(|g| g.goal_id) != Some(goal.goal_id) {
                tracing::warn!(
                    "controller: refusing goal {}: target {:?} is outside the geofence",
                    goal.goal_id,
                    target_ned_m
                );
            }
        }
        self.refusal = refusal;
        self.goal = Some(*goal);
        self.goal_time_s = Some(now_s);
    }

    /// One control cycle at bus time `now_s`.
    pub fn update(&mut self, now_s: f64) -> ControlOutput {
        let dt = match self.last_update_s {
            Some(t) => (now_s - t).clamp(0.0, 0.5),
            None => 0.0,
        };
        self.last_update_s = Some(now_s);
        let start = *self.start_s.get_or_insert(now_s);
        let sc = self.cfg.safety;
        let mut flags = 0u32;

        // --- goal selection -----------------------------------------------------------------
        let goal_fresh = self
            .goal_time_s
            .map(|t| now_s - t <= sc.goal_timeout_s)
            .unwrap_or(false);
        let goal = if goal_fresh { self.goal } else { None };
        if goal.is_none() {
            let since = self.goal_time_s.unwrap_or(start).max(start);
            if now_s - since > sc.goal_timeout_s {
                flags |= SafetyFlag::GoalTimeout as u32;
            }
        }
        let goal_id = goal.map(|g| g.goal_id).unwrap_or(0);
        let mut mode = goal
            .and_then(|g| ControlMode::from_u8(g.mode))
            .unwrap_or(ControlMode::Hold);
        if goal.is_some() && self.refusal.is_some() {
            mode = ControlMode::Hold;
            flags |= SafetyFlag::Geofence as u32;
        }

        // --- navigation ---------------------------------------------------------------------
        let nav = match (self.nav, self.nav_time_s) {
            (Some(n), Some(t)) if n.valid == 1 && now_s - t <= sc.nav_timeout_s => n,
            _ => {
                flags |= SafetyFlag::NavInvalid as u32;
                self.last = Some((ControlMode::Off, goal_id));
                return self.output_off(goal_id, flags);
            }
        };
        let state = VehicleState {
            position_ned_m: nav.position_ned_m,
            yaw_rad: nav.orientation_rad[2],
            twist: [
                nav.velocity_body_m_s[0],
                nav.velocity_body_m_s[1],
                nav.velocity_body_m_s[2],
                nav.rate_body_rad_s[2],
            ],
        };
        let p = state.position_ned_m;
        let altitude = (nav.altitude_valid == 1).then_some(nav.altitude_m);
        let lim = depth_limit(&sc, p[2], altitude);

        // --- geofence: outside -> hold at the boundary ---------------------------------------
        if let Some(fence) = &sc.geofence {
            if !fence.contains(&p) {
                flags |= SafetyFlag::Geofence as u32;
                if !self.outside_fence {
                    let q = fence.clamp(&p);
                    tracing::warn!(
                        "controller: outside the geofence at {p:?}: holding at the boundary {q:?}"
                    );
                    self.hold = Some([q[0], q[1], q[2], state.yaw_rad]);
                    self.outside_fence = true;
                }
                mode = ControlMode::Hold;
            } else {
                self.outside_fence = false;
            }
        }

        // --- hold capture ----------------------------------------------------------------------
        if self.last != Some((mode, goal_id)) {
            tracing::debug!("controller: mode {mode:?}, goal {goal_id}");
            self.pose.reset();
            if mode != ControlMode::Waypoint {
                self.approach = None;
            }
            if !matches!(mode, ControlMode::Pose | ControlMode::Waypoint) {
                self.altitude_z_target = None;
            }
        }
        if mode == ControlMode::Hold {
            let was_holding = matches!(self.last, Some((ControlMode::Hold, _)));
            if (!was_holding || self.hold.is_none()) && !self.outside_fence {
                let mut q = p;
                if let Some(f) = &sc.geofence {
                    q = f.clamp(&q);
                }
                q[2] = q[2].min(lim.max_z_m);
                self.hold = Some([q[0], q[1], q[2], state.yaw_rad]);
            }
        }
        self.last = Some((mode, goal_id));

        // --- high level --------------------------------------------------------------------------
        let tolerance = goal
            .map(|g| g.tolerance_m)
            .filter(|t| *t > 0.0)
            .unwrap_or(self.cfg.status.default_tolerance_m);
        let mut distance = 0.0;
        let mut reached = false;
        let mut look_at_error = None;
        let mut active = [true; 4];
        let mut req = [0.0; 4];
        let mut depth_clamped = false;
        match mode {
            ControlMode::Off => active = [false; 4],
            ControlMode::Hold => {
                let h = self.hold.unwrap_or([p[0], p[1], p[2], state.yaw_rad]);
                req = self.pose.update(&h, &state, dt);
                distance = dist3(&p, &[h[0], h[1], h[2]]);
                reached = distance <= self.cfg.status.default_tolerance_m;
            }
            ControlMode::Pose | ControlMode::Waypoint | ControlMode::Twist => {
                // `goal` is Some in these modes.
                let g = goal.unwrap_or_default();
                if mode == ControlMode::Twist {
                    req = g.twist;
                } else {
                    let mut z_t = self.z_target(&g, p[2], altitude);
                    if z_t > lim.max_z_m {
                        z_t = lim.max_z_m;
                        depth_clamped = true;
                    }
                    let target = [g.pose[0], g.pose[1], z_t];
                    distance = dist3(&p, &target);
                    if mode == ControlMode::Pose {
                        req = self
                            .pose
                            .update(&[target[0], target[1], z_t, g.pose[3]], &state, dt);
                        if g.max_speed_m_s > 0.0 {
                            let n = req[0].hypot(req[1]);
                            if n > g.max_speed_m_s {
                                req[0] *= g.max_speed_m_s / n;
                                req[1] *= g.max_speed_m_s / n;
                            }
                        }
                        let yaw_err = wrap_angle(g.pose[3] - state.yaw_rad).abs();
                        reached =
                            distance <= tolerance && yaw_err <= self.cfg.status.yaw_tolerance_rad;
                    } else {
                        let (r, e) = self.waypoint(&g, &state, z_t, dt, &mut req);
                        req[3] = r;
                        look_at_error = e;
                        reached = distance <= tolerance;
                    }
                }
            }
        }

        // --- saturation and safety clipping ----------------------------------------------------
        let maxv = self.cfg.limits.max_velocity;
        req = saturate_twist(&req, &maxv);
        if mode == ControlMode::Off {
            // No thrust, except to get out of a depth / altitude violation.
            if p[2] > lim.max_z_m {
                active[2] = true;
            }
        }
        if active[2] {
            let (w, f) = clip_heave(req[2], p[2], &lim, sc.limit_gain_per_s, maxv.heave);
            req[2] = w;
            if let Some(f) = f {
                flags |= f as u32;
            }
        }
        if depth_clamped {
            flags |= lim.flag as u32;
        }
        if let Some(fence) = &sc.geofence {
            if active[0] || active[1] {
                let vw = body_to_world_xy([req[0], req[1]], state.yaw_rad);
                let (vw, acted) = clip_fence_xy(vw, &p, fence, sc.limit_gain_per_s);
                if acted {
                    flags |= SafetyFlag::Geofence as u32;
                    let vb = world_to_body_xy(vw, state.yaw_rad);
                    req[0] = vb[0];
                    req[1] = vb[1];
                }
            }
        }

        // --- twist stage and allocation ------------------------------------------------------
        let wrench = self.twist.update(&req, &state.twist, active, dt);
        let alloc = self.allocator.allocate(&wrench);
        self.twist.track_achieved(&alloc.achieved, active, dt);
        let speed = (0..3).map(|i| state.twist[i].powi(2)).sum::<f64>().sqrt();
        let stopped = speed < self.cfg.status.stopped_speed_m_s
            && state.twist[3].abs() < self.cfg.status.stopped_yaw_rate_rad_s;
        let status = ControllerStatus {
            goal_id,
            mode: mode as u8,
            reached: reached as u8,
            stopped: stopped as u8,
            safety_flags: flags,
            distance_m: if distance.is_finite() { distance } else { 0.0 },
            wrench: alloc.achieved,
            ..Default::default()
        };
        ControlOutput {
            thrusters: ThrusterSetpoints {
                setpoints: alloc.setpoints,
                ..Default::default()
            },
            status,
            mode,
            twist_request: req,
            wrench_request: wrench,
            look_at_error_m: look_at_error,
        }
    }

    /// Depth target of a pose / waypoint goal: `pose[2]`, or, in altitude mode, the depth at
    /// which the altitude would be `pose[2]` (last such depth while the altitude is invalid).
    fn z_target(&mut self, g: &ControllerGoal, z_m: f64, altitude_m: Option<f64>) -> f64 {
        if g.altitude_mode != 1 {
            return g.pose[2];
        }
        match altitude_m {
            Some(a) => {
                let z = z_m + a - g.pose[2];
                self.altitude_z_target = Some(z);
                z
            }
            None => *self.altitude_z_target.get_or_insert(z_m),
        }
    }

    /// Waypoint mode: fills u, v, w of `req`; returns the yaw rate and the look-at error.
    fn waypoint(
        &mut self,
        g: &ControllerGoal,
        state: &VehicleState,
        z_t: f64,
        dt: f64,
        req: &mut [f64; 4],
    ) -> (f64, Option<f64>) {
        let p = state.position_ned_m;
        let target_xy = [g.pose[0], g.pose[1]];
        let re_anchor = match &self.approach {
            None => true,
            Some(a) => {
                let d =
                    (a.line.target_xy[0] - target_xy[0]).hypot(a.line.target_xy[1] - target_xy[1]);
                d > self.cfg.waypoint.retarget_distance_m
            }
        };
        if re_anchor {
            self.approach = Some(Approach {
                line: Line {
                    anchor_xy: [p[0], p[1]],
                    target_xy,
                },
                initial_yaw_rad: state.yaw_rad,
            });
        }
        let Some(approach) = self.approach.as_mut() else {
            return (0.0, None);
        };
        approach.line.target_xy = target_xy;
        let approach = *approach;
        let maxv = self.cfg.limits.max_velocity;
        let speed = if g.max_speed_m_s > 0.0 {
            g.max_speed_m_s
        } else {
            self.cfg.waypoint.default_speed_m_s
        }
        .min(maxv.surge.max(maxv.sway));
        let yaw_mode = YawMode::from_u8(g.yaw_mode).unwrap_or(YawMode::PathTangent);
        let mut cmd = approach
            .line
            .command([p[0], p[1]], speed, &self.cfg.waypoint);
        let yaw_target = match yaw_mode {
            YawMode::PathTangent => cmd.tangent_yaw_rad.unwrap_or(approach.initial_yaw_rad),
            YawMode::Absolute => g.pose[3],
            YawMode::LookAt | YawMode::Rate => state.yaw_rad,
        };
        if yaw_mode == YawMode::PathTangent && cmd.tangent_yaw_rad.is_some() {
            // Turn towards the line first: the along-track speed fades out with the heading
            // error (the cross-track correction stays), so a new leg starts with a turn on
            // the spot instead of a crab.
            let scale = crate::guidance::alignment_scale(
                wrap_angle(yaw_target - state.yaw_rad),
                &self.cfg.waypoint,
            );
            cmd = approach
                .line
                .command_scaled([p[0], p[1]], speed, scale, &self.cfg.waypoint);
        }
        let uv = world_to_body_xy(cmd.velocity_ned_m_s, state.yaw_rad);
        // The pose PID gives heave and (for pose-like yaw modes) the yaw rate; its x/y outputs
        // are not used (zero error).
        let pose_req = self.pose.update(&[p[0], p[1], z_t, yaw_target], state, dt);
        req[0] = uv[0];
        req[1] = uv[1];
        req[2] = pose_req[2];
        match yaw_mode {
            YawMode::PathTangent | YawMode::Absolute => (pose_req[3], None),
            YawMode::Rate => (g.twist[3], None),
            YawMode::LookAt => {
                let e = look_at_in_fov_frame(
                    &g.look_at_ned_m,
                    [p[0], p[1]],
                    state.yaw_rad,
                    &self.cfg.look_at,
                );
                (
                    look_at_yaw_rate(e[1], &self.cfg.look_at, maxv.yaw),
                    Some(e[1]),
                )
            }
        }
    }

    fn output_off(&self, goal_id: u64, flags: u32) -> ControlOutput {
        ControlOutput {
            thrusters: ThrusterSetpoints {
                setpoints: [0.0; NUM_THRUSTERS],
                ..Default::default()
            },
            status: ControllerStatus {
                goal_id,
                mode: ControlMode::Off as u8,
                safety_flags: flags,
                ..Default::default()
            },
            mode: ControlMode::Off,
            twist_request: [0.0; 4],
            wrench_request: [0.0; 4],
            look_at_error_m: None,
        }
    }
}

fn dist3(a: &[f64; 3], b: &[f64; 3]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::Geofence;

    fn nav_at(x: f64, y: f64, z: f64, yaw: f64) -> NavState {
        NavState {
            position_ned_m: [x, y, z],
            orientation_rad: [0.0, 0.0, yaw],
            altitude_m: 3.0,
            altitude_valid: 1,
            valid: 1,
            ..Default::default()
        }
    }

    fn waypoint(id: u64, x: f64, y: f64, z: f64) -> ControllerGoal {
        ControllerGoal {
            goal_id: id,
            mode: ControlMode::Waypoint as u8,
            yaw_mode: YawMode::PathTangent as u8,
            pose: [x, y, z, 0.0],
            max_speed_m_s: 0.3,
            tolerance_m: 0.3,
            ..Default::default()
        }
    }

    fn has(flags: u32, f: SafetyFlag) -> bool {
        flags & f as u32 != 0
    }

    fn controller() -> Controller {
        Controller::new(ControllerConfig::default()).unwrap()
    }

    #[test]
    fn no_navigation_means_no_thrust() {
        let mut c = controller();
        c.on_goal(&waypoint(1, 5.0, 0.0, 10.0), 0.0);
        let out = c.update(0.0);
        assert_eq!(out.thrusters.setpoints, [0.0; 5]);
        assert!(has(out.status.safety_flags, SafetyFlag::NavInvalid));
        // Stale navigation is as bad as none.
        c.on_nav(&nav_at(0.0, 0.0, 10.0, 0.0), 0.0);
        assert!(!has(
            c.update(0.1).status.safety_flags,
            SafetyFlag::NavInvalid
        ));
        c.on_goal(&waypoint(1, 5.0, 0.0, 10.0), 0.9);
        let out = c.update(1.0);
        assert!(has(out.status.safety_flags, SafetyFlag::NavInvalid));
        assert_eq!(out.thrusters.setpoints, [0.0; 5]);
    }

    #[test]
    fn a_waypoint_goal_drives_forward_and_a_timeout_holds() {
        let mut c = controller();
        c.on_nav(&nav_at(0.0, 0.0, 10.0, 0.0), 0.0);
        c.on_goal(&waypoint(7, 5.0, 0.0, 10.0), 0.0);
        let out = c.update(0.0);
        assert_eq!(out.mode, ControlMode::Waypoint);
        assert_eq!(out.status.goal_id, 7);
        assert!(
            (out.twist_request[0] - 0.3).abs() < 1e-9,
            "{:?}",
            out.twist_request
        );
        assert!(out.thrusters.setpoints[0] > 0.0 && out.thrusters.setpoints[1] > 0.0);
        assert!((out.status.distance_m - 5.0).abs() < 1e-9);
        assert_eq!(out.status.reached, 0);
        // 1 s later without a new goal: still the goal (limit is inclusive)...
        c.on_nav(&nav_at(0.2, 0.0, 10.0, 0.0), 1.0);
        assert_eq!(c.update(1.0).mode, ControlMode::Waypoint);
        // ...just after: hold where the vehicle is now, goal id 0, flagged.
        c.on_nav(&nav_at(0.3, 0.0, 10.0, 0.0), 1.01);
        let out = c.update(1.01);
        assert_eq!(out.mode, ControlMode::Hold);
        assert_eq!(out.status.goal_id, 0);
        assert!(has(out.status.safety_flags, SafetyFlag::GoalTimeout));
        assert_eq!(c.hold_pose(), Some([0.3, 0.0, 10.0, 0.0]));
        // The vehicle still moves forward at 0.3 m/s: hold brakes (negative surge request).
        c.on_nav(
            &NavState {
                velocity_body_m_s: [0.3, 0.0, 0.0],
                ..nav_at(0.4, 0.0, 10.0, 0.0)
            },
            1.05,
        );
        let out = c.update(1.05);
        assert!(out.twist_request[0] < 0.0);
        assert!(out.wrench_request[0] < 0.0);
        // A new goal resumes.
        c.on_goal(&waypoint(8, 5.0, 0.0, 10.0), 1.1);
        let out = c.update(1.1);
        assert_eq!((out.mode, out.status.goal_id), (ControlMode::Waypoint, 8));
        assert!(!has(out.status.safety_flags, SafetyFlag::GoalTimeout));
    }

    #[test]
    fn before_any_goal_the_vehicle_holds_and_flags_after_the_timeout() {
        let mut c = controller();
        c.on_nav(&nav_at(1.0, 2.0, 10.0, 0.5), 0.0);
        let out = c.update(0.0);
        assert_eq!(out.mode, ControlMode::Hold);
        assert!(!has(out.status.safety_flags, SafetyFlag::GoalTimeout));
        assert_eq!(out.status.reached, 1);
        c.on_nav(&nav_at(1.0, 2.0, 10.0, 0.5), 1.5);
        assert!(has(
            c.update(1.5).status.safety_flags,
            SafetyFlag::GoalTimeout
        ));
    }

    #[test]
    fn hold_keeps_the_pose_at_the_moment_hold_began() {
        let mut c = controller();
        let hold = ControllerGoal {
            goal_id: 3,
            mode: ControlMode::Hold as u8,
            ..Default::default()
        };
        c.on_nav(&nav_at(2.0, 1.0, 8.0, 0.2), 0.0);
        c.on_goal(&hold, 0.0);
        c.update(0.0);
        // Pushed away; hold goals keep arriving (even with new ids): the hold pose stays.
        c.on_nav(&nav_at(2.5, 1.0, 8.2, 0.3), 0.5);
        c.on_goal(&ControllerGoal { goal_id: 4, ..hold }, 0.5);
        let out = c.update(0.5);
        assert_eq!(c.hold_pose(), Some([2.0, 1.0, 8.0, 0.2]));
        assert!(out.twist_request[0] < 0.0 && out.twist_request[2] < 0.0);
        assert!(out.twist_request[3] < 0.0);
        assert!((out.status.distance_m - (0.25f64 + 0.04).sqrt()).abs() < 1e-9);
    }

    #[test]
    fn a_point_to_starboard_turns_the_vehicle_to_starboard() {
        let mut c = controller();
        c.on_nav(&nav_at(0.0, 0.0, 10.0, 0.0), 0.0);
        let mut g = waypoint(1, 5.0, 0.0, 10.0);
        g.yaw_mode = YawMode::LookAt as u8;
        g.look_at_ned_m = [3.0, 0.6, 13.0];
        c.on_goal(&g, 0.0);
        let out = c.update(0.0);
        assert!(out.look_at_error_m.unwrap() > 0.0);
        assert!(out.twist_request[3] > 0.0);
        assert!(out.wrench_request[3] > 0.0 && out.status.wrench[3] > 0.0);
        // Port surge thruster pushes harder than the starboard one.
        assert!(out.thrusters.setpoints[0] > out.thrusters.setpoints[1]);
        // Centred: no yaw rate.
        let ahead = {
            let m = &c.config().look_at;
            m.fls_mounting.position_body_m[0]
                + m.mid_range_m * m.fls_mounting.orientation_rad[1].cos()
        };
        g.look_at_ned_m = [ahead + 1.0, 0.0, 13.0];
        c.on_goal(&g, 0.01);
        let out = c.update(0.01);
        assert_eq!(out.twist_request[3], 0.0);
    }

    #[test]
    fn max_depth_and_min_altitude_override_the_goal() {
        let mut cfg = ControllerConfig::default();
        cfg.safety.max_depth_m = 12.0;
        cfg.safety.min_altitude_m = 1.0;
        let mut c = Controller::new(cfg).unwrap();
        // A pose goal at 20 m: the target is clamped, the descent slows near 12 m.
        let goal = ControllerGoal {
            goal_id: 1,
            mode: ControlMode::Pose as u8,
            pose: [0.0, 0.0, 20.0, 0.0],
            ..Default::default()
        };
        let mut nav = nav_at(0.0, 0.0, 11.9, 0.0);
        nav.altitude_m = 10.0;
        c.on_nav(&nav, 0.0);
        c.on_goal(&goal, 0.0);
        let out = c.update(0.0);
        assert!(has(out.status.safety_flags, SafetyFlag::MaxDepth));
        assert!(
            out.twist_request[2] <= 0.05 + 1e-12,
            "{:?}",
            out.twist_request
        );
        // Beyond the maximum depth, a twist goal asking to go down is turned into an ascent.
        let twist = ControllerGoal {
            goal_id: 2,
            mode: ControlMode::Twist as u8,
            twist: [0.0, 0.0, 0.2, 0.0],
            ..Default::default()
        };
        nav.position_ned_m[2] = 12.3;
        c.on_nav(&nav, 0.1);
        c.on_goal(&twist, 0.1);
        let out = c.update(0.1);
        // Net of the heave trim (which only offsets the buoyancy), the thrust is upwards.
        let trim = c.config().trim.heave;
        assert!(out.twist_request[2] < 0.0 && out.wrench_request[2] < trim);
        assert!(has(out.status.safety_flags, SafetyFlag::MaxDepth));
        // Too close to the seabed: pushed up, flagged.
        nav.position_ned_m[2] = 8.0;
        nav.altitude_m = 0.6;
        c.on_nav(&nav, 0.2);
        c.on_goal(
            &ControllerGoal {
                twist: [0.0; 4],
                ..twist
            },
            0.2,
        );
        let out = c.update(0.2);
        assert!(out.twist_request[2] < 0.0);
        assert!(has(out.status.safety_flags, SafetyFlag::MinAltitude));
        // Even "off" pushes up out of a violation.
        c.on_goal(
            &ControllerGoal {
                mode: ControlMode::Off as u8,
                ..twist
            },
            0.3,
        );
        c.on_nav(&nav, 0.3);
        let out = c.update(0.3);
        assert!(out.twist_request[2] < 0.0 && out.wrench_request[2] < trim);
        assert_eq!(out.wrench_request[0], 0.0);
        assert_eq!(out.thrusters.setpoints[0], 0.0);
        assert_eq!(out.thrusters.setpoints[4], 0.0);
    }

    #[test]
    fn the_geofence_refuses_goals_and_holds_at_the_boundary() {
        let mut cfg = ControllerConfig::default();
        cfg.safety.geofence = Some(Geofence {
            min_ned_m: [-10.0, -10.0, 0.0],
            max_ned_m: [10.0, 10.0, 25.0],
        });
        let mut c = Controller::new(cfg).unwrap();
        c.on_nav(&nav_at(0.0, 0.0, 10.0, 0.0), 0.0);
        c.on_goal(&waypoint(5, 15.0, 0.0, 10.0), 0.0);
        let out = c.update(0.0);
        assert_eq!(out.mode, ControlMode::Hold);
        assert_eq!(out.status.goal_id, 5);
        assert!(has(out.status.safety_flags, SafetyFlag::Geofence));
        assert_eq!(c.hold_pose(), Some([0.0, 0.0, 10.0, 0.0]));
        // Outside (pushed by a current): hold at the nearest boundary point.
        c.on_goal(&waypoint(6, 5.0, 0.0, 10.0), 0.1);
        c.on_nav(&nav_at(10.5, 3.0, 10.0, 0.0), 0.1);
        let out = c.update(0.1);
        assert_eq!(out.mode, ControlMode::Hold);
        assert_eq!(c.hold_pose(), Some([10.0, 3.0, 10.0, 0.0]));
        assert!(out.twist_request[0] < 0.0);
        // Back inside: the goal resumes.
        c.on_nav(&nav_at(9.8, 3.0, 10.0, 0.0), 0.2);
        c.on_goal(&waypoint(6, 5.0, 0.0, 10.0), 0.2);
        assert_eq!(c.update(0.2).mode, ControlMode::Waypoint);
        // A twist towards the fence is slowed near it.
        c.on_goal(
            &ControllerGoal {
                goal_id: 7,
                mode: ControlMode::Twist as u8,
                twist: [0.3, 0.0, 0.0, 0.0],
                ..Default::default()
            },
            0.3,
        );
        c.on_nav(&nav_at(9.9, 3.0, 10.0, 0.0), 0.3);
        let out = c.update(0.3);
        assert!(
            (out.twist_request[0] - 0.05).abs() < 1e-9,
            "{:?}",
            out.twist_request
        );
        assert!(has(out.status.safety_flags, SafetyFlag::Geofence));
    }

    #[test]
    fn invalid_goals_are_dropped_and_counted() {
        let mut c = controller();
        c.on_nav(&nav_at(0.0, 0.0, 10.0, 0.0), 0.0);
        c.on_goal(
            &ControllerGoal {
                goal_id: 1,
                mode: 9,
                ..Default::default()
            },
            0.0,
        );
        let mut g = waypoint(2, 1.0, 0.0, 10.0);
        g.pose[0] = f64::NAN;
        c.on_goal(&g, 0.0);
        assert_eq!(c.rejected_goals(), 2);
        assert_eq!(c.update(0.0).mode, ControlMode::Hold);
    }

    #[test]
    fn warnings_about_dropped_inputs_are_rate_limited() {
        let mut w = WarnLimiter::default();
        assert_eq!(w.event(0.0), Some(0));
        assert_eq!(w.event(0.01), None);
        assert_eq!(w.event(9.99), None);
        assert_eq!(w.event(10.0), Some(2));
        // A clock that went backwards (a new run) warns again.
        assert_eq!(w.event(1.0), Some(0));
        let mut c = controller();
        let mut bad = nav_at(0.0, 0.0, 10.0, 0.0);
        bad.position_ned_m[0] = f64::NAN;
        for k in 0..100 {
            c.on_nav(&bad, k as f64 * 0.01);
        }
        assert_eq!(c.rejected_navs(), 100);
        assert!(has(
            c.update(1.0).status.safety_flags,
            SafetyFlag::NavInvalid
        ));
    }

    #[test]
    fn altitude_mode_targets_the_depth_of_the_requested_altitude() {
        let mut c = controller();
        // 3 m altitude now, 1.5 m asked: the target is 1.5 m deeper.
        let mut g = waypoint(1, 0.0, 0.0, 1.5);
        g.altitude_mode = 1;
        c.on_nav(&nav_at(0.0, 0.0, 10.0, 0.0), 0.0);
        c.on_goal(&g, 0.0);
        let out = c.update(0.0);
        assert!((out.status.distance_m - 1.5).abs() < 1e-9);
        assert!(out.twist_request[2] > 0.0);
        // Altitude lost: keep the last depth target rather than guess.
        let mut n = nav_at(0.0, 0.0, 10.5, 0.0);
        n.altitude_valid = 0;
        c.on_nav(&n, 0.1);
        c.on_goal(&g, 0.1);
        let out = c.update(0.1);
        assert!((out.status.distance_m - 1.0).abs() < 1e-9);
    }
}
