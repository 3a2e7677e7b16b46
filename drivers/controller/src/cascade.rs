//! The low-level cascade (paper 2.3, COLA2): pose PID -> twist request -> twist PID + open-loop
//! model -> wrench.
//!
//! DOF order everywhere: surge, sway, heave, yaw. The pose stage works on the error expressed
//! in the body frame (x/y world error rotated by the heading; z error as is, since the vehicle
//! is passively level; yaw error wrapped to (-pi, pi]) and uses the measured body velocity as
//! the derivative of the measurement.

use crate::config::{ControllerConfig, OpenLoopModel, PerDof};
use crate::pid::Pid;

/// Wraps an angle to (-pi, pi].
pub fn wrap_angle(a: f64) -> f64 {
    let two_pi = std::f64::consts::TAU;
    let mut r = a.rem_euclid(two_pi);
    if r > std::f64::consts::PI {
        r -= two_pi;
    }
    r
}

/// Rotates a world (north, east) vector into the body frame of a vehicle with heading `yaw`.
pub fn world_to_body_xy(v: [f64; 2], yaw_rad: f64) -> [f64; 2] {
    let (s, c) = yaw_rad.sin_cos();
    [c * v[0] + s * v[1], -s * v[0] + c * v[1]]
}

/// Rotates a body (forward, starboard) vector into the world frame.
pub fn body_to_world_xy(v: [f64; 2], yaw_rad: f64) -> [f64; 2] {
    let (s, c) = yaw_rad.sin_cos();
    [c * v[0] - s * v[1], s * v[0] + c * v[1]]
}

/// The open-loop force for desired velocity `v`: `sign(v) (a + b|v| + c v^2)`.
pub fn open_loop_force(m: &OpenLoopModel, v: f64) -> f64 {
    if v == 0.0 || !v.is_finite() {
        return 0.0;
    }
    let a = v.abs();
    v.signum() * (m.a + m.b * a + m.c * a * a)
}

/// The vehicle state the cascade needs (from `NavState`).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct VehicleState {
    /// Position NED, m.
    pub position_ned_m: [f64; 3],
    /// Heading, rad.
    pub yaw_rad: f64,
    /// Body velocity (u, v, w) m/s and yaw rate r rad/s.
    pub twist: [f64; 4],
}

/// Pose stage: 4-DOF PID from pose error to a twist request saturated by `max_velocity`.
#[derive(Debug, Clone)]
pub struct PoseController {
    pids: [Pid; 4],
}

impl PoseController {
    pub fn new(cfg: &ControllerConfig) -> Self {
        let g = cfg.pose_pid.to_array();
        let v = cfg.limits.max_velocity.to_array();
        Self {
            pids: std::array::from_fn(|i| Pid::new(g[i], v[i])),
        }
    }

    pub fn reset(&mut self) {
        self.pids.iter_mut().for_each(Pid::reset);
    }

    /// Twist request (u, v, w, r) towards `target` = (x, y, z, yaw).
    pub fn update(&mut self, target: &[f64; 4], state: &VehicleState, dt_s: f64) -> [f64; 4] {
        let p = &state.position_ned_m;
        let e_body = world_to_body_xy([target[0] - p[0], target[1] - p[1]], state.yaw_rad);
        let errors = [
            e_body[0],
            e_body[1],
            target[2] - p[2],
            wrap_angle(target[3] - state.yaw_rad),
        ];
        let mut out = [0.0; 4];
        for i in 0..4 {
            // Measurement rate in the error's frame: the body velocity (the error derivative
            // is minus it, up to the rotation of the frame).
            out[i] = self.pids[i].update(errors[i], 0.0, Some(state.twist[i]), 0.0, dt_s);
        }
        out
    }
}

/// Twist stage: per-DOF PID plus open-loop model, saturated to the normalised range and scaled
/// by `max_wrench`.
#[derive(Debug, Clone)]
pub struct TwistController {
    pids: [Pid; 4],
    models: [OpenLoopModel; 4],
    trim: [f64; 4],
    max_wrench: [f64; 4],
}

impl TwistController {
    pub fn new(cfg: &ControllerConfig) -> Self {
        let g = cfg.twist_pid.to_array();
        Self {
            pids: std::array::from_fn(|i| Pid::new(g[i], 1.0)),
            models: cfg.open_loop.to_array(),
            trim: cfg.trim.to_array(),
            max_wrench: cfg.limits.max_wrench.to_array(),
        }
    }

    /// Integral terms (normalised), DOF order.
    pub fn integrals(&self) -> [f64; 4] {
        std::array::from_fn(|i| self.pids[i].integral())
    }

    /// Wrench (X, Y, Z N, N N m) for the twist request. DOFs with `active[i] == false` give
    /// zero and keep their integral frozen.
    pub fn update(
        &mut self,
        request: &[f64; 4],
        measured: &[f64; 4],
        active: [bool; 4],
        dt_s: f64,
    ) -> [f64; 4] {
        let mut out = [0.0; 4];
        for i in 0..4 {
            if !active[i] || self.max_wrench[i] <= 0.0 {
                continue;
            }
            let ff =
                (open_loop_force(&self.models[i], request[i]) + self.trim[i]) / self.max_wrench[i];
            let u = self.pids[i].update(request[i] - measured[i], measured[i], None, ff, dt_s);
            out[i] = u * self.max_wrench[i];
        }
        out
    }
}

impl TwistController {
    /// Tells the twist PIDs what the thrusters actually deliver (`achieved`, N / N m, DOF order,
    /// from the allocation), so that a DOF starved by the priority allocation (e.g. sway while
    /// the surge pair is saturated by a turn) does not wind up its integral.
    pub fn track_achieved(&mut self, achieved: &[f64; 4], active: [bool; 4], dt_s: f64) {
        for i in 0..4 {
            if active[i] && self.max_wrench[i] > 0.0 {
                self.pids[i].track_achieved(achieved[i] / self.max_wrench[i], dt_s);
            }
        }
    }
}

/// Scales the (u, v) pair so that both fit their limits, keeping the direction.
pub fn saturate_planar(uv: [f64; 2], max: [f64; 2]) -> [f64; 2] {
    let mut s: f64 = 1.0;
    for i in 0..2 {
        if uv[i].abs() > max[i] {
            s = s.min(if uv[i] == 0.0 {
                1.0
            } else {
                max[i] / uv[i].abs()
            });
        }
    }
    [uv[0] * s, uv[1] * s]
}

/// Saturates a twist request by the configured maximum velocity (planar pair scaled together).
pub fn saturate_twist(t: &[f64; 4], max: &PerDof<f64>) -> [f64; 4] {
    let uv = saturate_planar([t[0], t[1]], [max.surge, max.sway]);
    [
        uv[0],
        uv[1],
        t[2].clamp(-max.heave, max.heave),
        t[3].clamp(-max.yaw, max.yaw),
    ]
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    #[test]
    fn angles_wrap_to_minus_pi_pi() {
        assert!((wrap_angle(3.0 * PI / 2.0) + PI / 2.0).abs() < 1e-12);
        assert!((wrap_angle(-3.0 * PI / 2.0) - PI / 2.0).abs() < 1e-12);
        assert!((wrap_angle(PI) - PI).abs() < 1e-12);
        assert!((wrap_angle(-PI) - PI).abs() < 1e-12);
        assert!(wrap_angle(0.1 + 4.0 * PI) - 0.1 < 1e-12);
    }

    #[test]
    fn pose_error_is_rotated_into_the_body_frame() {
        let cfg = ControllerConfig::default();
        let mut pose = PoseController::new(&cfg);
        // Vehicle facing east; target 1 m north -> the target is to port (-y body).
        let state = VehicleState {
            position_ned_m: [0.0, 0.0, 5.0],
            yaw_rad: PI / 2.0,
            twist: [0.0; 4],
        };
        let t = pose.update(&[1.0, 0.0, 5.0, PI / 2.0], &state, 0.01);
        assert!(t[0].abs() < 1e-12, "{t:?}");
        assert!((t[1] + 0.2).abs() < 1e-12, "{t:?}"); // kp sway 0.2 * -1 m
                                                      // Yaw error across the +-pi cut goes the short way.
        let state = VehicleState {
            yaw_rad: 3.0,
            ..state
        };
        let t = pose.update(&[0.0, 0.0, 5.0, -3.0], &state, 0.01);
        assert!(t[3] > 0.0, "{t:?}");
        // Saturation by the maximum velocity.
        let t = pose.update(&[0.0, 0.0, 50.0, 3.0], &state, 0.01);
        assert_eq!(t[2], 0.2);
    }

    #[test]
    fn open_loop_is_odd_and_matches_damping() {
        let m = OpenLoopModel {
            a: 1.0,
            b: 65.0,
            c: 148.0,
        };
        assert_eq!(open_loop_force(&m, 0.0), 0.0);
        let f = open_loop_force(&m, 0.2);
        assert!((f - (1.0 + 13.0 + 5.92)).abs() < 1e-9);
        assert_eq!(open_loop_force(&m, -0.2), -f);
    }

    #[test]
    fn twist_stage_feeds_forward_the_drag_and_saturates() {
        let cfg = ControllerConfig::default();
        let mut tw = TwistController::new(&ControllerConfig {
            trim: PerDof {
                surge: 0.0,
                sway: 0.0,
                heave: 0.0,
                yaw: 0.0,
            },
            ..cfg
        });
        // Vehicle already at the requested 0.3 m/s: the wrench is the drag 148 * 0.09 N.
        let w = tw.update(
            &[0.3, 0.0, 0.0, 0.0],
            &[0.3, 0.0, 0.0, 0.0],
            [true; 4],
            0.01,
        );
        assert!((w[0] - 13.32).abs() < 1e-9, "{w:?}");
        // A large error saturates at the maximum wrench.
        let w = tw.update(
            &[0.3, 0.0, 0.0, 0.0],
            &[-1.0, 0.0, 0.0, 0.0],
            [true; 4],
            0.01,
        );
        assert_eq!(w[0], 100.0);
        // Inactive DOFs give nothing.
        let w = tw.update(
            &[0.0, 0.0, 0.2, 0.0],
            &[0.0; 4],
            [true, true, false, true],
            0.01,
        );
        assert_eq!(w[2], 0.0);
    }

    #[test]
    fn planar_saturation_keeps_the_direction() {
        let uv = saturate_planar([0.6, 0.2], [0.3, 0.2]);
        assert!((uv[0] - 0.3).abs() < 1e-12 && (uv[1] - 0.1).abs() < 1e-12);
        assert_eq!(saturate_planar([0.1, -0.1], [0.3, 0.2]), [0.1, -0.1]);
    }
}
