//! The paper's dual high-level controller (section 2.3): an xyz position controller that
//! takes the vehicle to the waypoint along a straight line, and a yaw-rate controller that
//! keeps a world point (the farthest perceivable link) in the middle of the FLS field of view.

use crate::config::{LookAtConfig, WaypointConfig};

/// The straight line of a waypoint approach, anchored where the vehicle was when the target
/// was set (so the approach starts with zero cross-track error).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Line {
    /// Start of the line, NED x, y, m.
    pub anchor_xy: [f64; 2],
    /// Waypoint, NED x, y, m.
    pub target_xy: [f64; 2],
}

/// Result of the line law.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LineCommand {
    /// Desired velocity over the ground, world frame (north, east), m/s.
    pub velocity_ned_m_s: [f64; 2],
    /// Distance left along the line (negative once past the waypoint), m.
    pub along_remaining_m: f64,
    /// Signed distance off the line, m (positive = to the right of the direction of travel).
    pub cross_track_m: f64,
    /// Heading of the line, rad, or `None` if it is shorter than `min_tangent_length_m`.
    pub tangent_yaw_rad: Option<f64>,
}

impl Line {
    /// Velocity along the line at `speed_m_s` (slowing down as `approach_gain * remaining`
    /// near the waypoint), plus a cross-track correction of `cross_track_gain * offset`
    /// towards the line. The speed over the ground never exceeds `speed_m_s`.
    pub fn command(
        &self,
        position_xy: [f64; 2],
        speed_m_s: f64,
        cfg: &WaypointConfig,
    ) -> LineCommand {
        self.command_scaled(position_xy, speed_m_s, 1.0, cfg)
    }

    /// [`Line::command`] with the along-track velocity multiplied by `along_scale` in [0, 1]
    /// (the cross-track correction is not scaled).
    pub fn command_scaled(
        &self,
        position_xy: [f64; 2],
        speed_m_s: f64,
        along_scale: f64,
        cfg: &WaypointConfig,
    ) -> LineCommand {
        let along_scale = if along_scale.is_finite() {
            along_scale.clamp(0.0, 1.0)
        } else {
            0.0
        };
        let d = [
            self.target_xy[0] - self.anchor_xy[0],
            self.target_xy[1] - self.anchor_xy[1],
        ];
        let len = (d[0] * d[0] + d[1] * d[1]).sqrt();
        let to_target = [
            self.target_xy[0] - position_xy[0],
            self.target_xy[1] - position_xy[1],
        ];
        let speed = speed_m_s.max(0.0);
        if len < 1e-6 {
            // Degenerate line: go straight for the target.
            let dist = (to_target[0].powi(2) + to_target[1].powi(2)).sqrt();
            let v = (cfg.approach_gain_per_s * dist).min(speed) * along_scale;
            let vel = if dist > 1e-9 {
                [to_target[0] / dist * v, to_target[1] / dist * v]
            } else {
                [0.0, 0.0]
            };
            return LineCommand {
                velocity_ned_m_s: vel,
                along_remaining_m: dist,
                cross_track_m: 0.0,
                tangent_yaw_rad: None,
            };
        }
        let t = [d[0] / len, d[1] / len];
        // Right-hand normal of the direction of travel (NED: rotate +90 deg clockwise).
        let n = [-t[1], t[0]];
        let along = to_target[0] * t[0] + to_target[1] * t[1];
        let from_anchor = [
            position_xy[0] - self.anchor_xy[0],
            position_xy[1] - self.anchor_xy[1],
        ];
        let cross = from_anchor[0] * n[0] + from_anchor[1] * n[1];
        let v_along = (cfg.approach_gain_per_s * along).clamp(-speed, speed) * along_scale;
        let v_cross = (-cfg.cross_track_gain_per_s * cross).clamp(-speed, speed);
        let mut vel = [
            v_along * t[0] + v_cross * n[0],
            v_along * t[1] + v_cross * n[1],
        ];
        let norm = (vel[0] * vel[0] + vel[1] * vel[1]).sqrt();
        if norm > speed && norm > 0.0 {
            vel = [vel[0] * speed / norm, vel[1] * speed / norm];
        }
        LineCommand {
            velocity_ned_m_s: vel,
            along_remaining_m: along,
            cross_track_m: cross,
            tangent_yaw_rad: (len >= cfg.min_tangent_length_m).then(|| t[1].atan2(t[0])),
        }
    }
}

/// Fraction of the along-track speed allowed with heading error `yaw_error_rad` (path-tangent
/// yaw): 1 up to `align_full_speed_rad`, 0 from `align_stop_rad` on, linear in between.
pub fn alignment_scale(yaw_error_rad: f64, cfg: &WaypointConfig) -> f64 {
    let e = yaw_error_rad.abs();
    if !e.is_finite() {
        return 0.0;
    }
    let (full, stop) = (cfg.align_full_speed_rad, cfg.align_stop_rad);
    if e <= full {
        1.0
    } else if e >= stop || stop <= full {
        0.0
    } else {
        (stop - e) / (stop - full)
    }
}

/// The world point expressed in the frame of the middle of the FLS field of view: origin at
/// the point `mid_range_m` along the sonar's axis projected on the horizontal plane, x along
/// the sonar's horizontal heading, y to starboard. Returns (x, y), m.
///
/// `vehicle_xy` and `vehicle_yaw_rad` are the vehicle's NED position and heading.
pub fn look_at_in_fov_frame(
    point_ned_m: &[f64; 3],
    vehicle_xy: [f64; 2],
    vehicle_yaw_rad: f64,
    cfg: &LookAtConfig,
) -> [f64; 2] {
    let m = &cfg.fls_mounting;
    let sonar_yaw = vehicle_yaw_rad + m.orientation_rad[2];
    let tilt = m.orientation_rad[1];
    // Sonar origin in the world (horizontal), then the FoV mid-point along its axis.
    let (s, c) = vehicle_yaw_rad.sin_cos();
    let px = m.position_body_m[0];
    let py = m.position_body_m[1];
    let sonar = [
        vehicle_xy[0] + c * px - s * py,
        vehicle_xy[1] + s * px + c * py,
    ];
    let horiz = cfg.mid_range_m * tilt.cos();
    let (ss, cs) = sonar_yaw.sin_cos();
    let mid = [sonar[0] + cs * horiz, sonar[1] + ss * horiz];
    let d = [point_ned_m[0] - mid[0], point_ned_m[1] - mid[1]];
    [cs * d[0] + ss * d[1], -ss * d[0] + cs * d[1]]
}

/// The yaw-rate setpoint of the paper: `gain * y` of the point in the FoV mid-point frame,
/// saturated to `±max_rate_rad_s`. Positive (clockwise, towards east) when the point is to
/// starboard.
pub fn look_at_yaw_rate(y_error_m: f64, cfg: &LookAtConfig, max_rate_rad_s: f64) -> f64 {
    (cfg.gain_rad_s_per_m * y_error_m).clamp(-max_rate_rad_s, max_rate_rad_s)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    #[test]
    fn a_point_to_starboard_gives_a_positive_yaw_rate() {
        let cfg = LookAtConfig::default();
        // Vehicle at the origin heading north; a point ahead and to the east (starboard).
        let e = look_at_in_fov_frame(&[3.0, 0.5, 10.0], [0.0, 0.0], 0.0, &cfg);
        assert!((e[1] - 0.5).abs() < 1e-12, "{e:?}");
        assert!(look_at_yaw_rate(e[1], &cfg, 0.5) > 0.0);
        // Heading east, the same kind of point (to starboard = south).
        let e = look_at_in_fov_frame(&[-0.5, 3.0, 10.0], [0.0, 0.0], PI / 2.0, &cfg);
        assert!((e[1] - 0.5).abs() < 1e-9, "{e:?}");
        // To port: negative.
        let e = look_at_in_fov_frame(&[3.0, -0.4, 10.0], [0.0, 0.0], 0.0, &cfg);
        assert!(look_at_yaw_rate(e[1], &cfg, 0.5) < 0.0);
    }

    #[test]
    fn the_fov_mid_point_is_where_the_frame_starts() {
        let cfg = LookAtConfig::default();
        let m = &cfg.fls_mounting;
        let ahead = m.position_body_m[0] + cfg.mid_range_m * m.orientation_rad[1].cos();
        let e = look_at_in_fov_frame(&[ahead, 0.0, 0.0], [0.0, 0.0], 0.0, &cfg);
        assert!(e[0].abs() < 1e-12 && e[1].abs() < 1e-12, "{e:?}");
        // A sonar yawed 90 deg to starboard looks east: a point due east is centred.
        let mut cfg = cfg;
        cfg.fls_mounting.position_body_m = [0.0; 3];
        cfg.fls_mounting.orientation_rad = [0.0, 0.0, PI / 2.0];
        let e = look_at_in_fov_frame(&[0.0, 4.0, 0.0], [0.0, 0.0], 0.0, &cfg);
        assert!(e[1].abs() < 1e-12, "{e:?}");
    }

    #[test]
    fn line_law_goes_at_speed_and_slows_at_the_end() {
        let cfg = WaypointConfig::default();
        let line = Line {
            anchor_xy: [0.0, 0.0],
            target_xy: [10.0, 0.0],
        };
        let c = line.command([1.0, 0.0], 0.3, &cfg);
        assert!((c.velocity_ned_m_s[0] - 0.3).abs() < 1e-12);
        assert_eq!(c.tangent_yaw_rad, Some(0.0));
        let c = line.command([9.9, 0.0], 0.3, &cfg);
        assert!((c.velocity_ned_m_s[0] - 0.05).abs() < 1e-9);
        // Past the waypoint: comes back.
        let c = line.command([10.2, 0.0], 0.3, &cfg);
        assert!(c.velocity_ned_m_s[0] < 0.0);
        // Off the line to the right (east of a northward line): corrects to the west, and the
        // speed over the ground stays within the limit.
        let c = line.command([5.0, 1.0], 0.3, &cfg);
        assert!(c.cross_track_m > 0.0);
        assert!(c.velocity_ned_m_s[1] < 0.0);
        let n = (c.velocity_ned_m_s[0].powi(2) + c.velocity_ned_m_s[1].powi(2)).sqrt();
        assert!(n <= 0.3 + 1e-12);
        // Scaled along-track (turning first): only the cross-track correction remains.
        let c = line.command_scaled([5.0, 1.0], 0.3, 0.0, &cfg);
        assert_eq!(c.velocity_ned_m_s[0], 0.0);
        assert!((c.velocity_ned_m_s[1] + 0.3).abs() < 1e-12);
    }

    #[test]
    fn alignment_fades_the_speed_out_with_the_heading_error() {
        let cfg = WaypointConfig::default();
        assert_eq!(alignment_scale(0.0, &cfg), 1.0);
        assert_eq!(alignment_scale(-cfg.align_full_speed_rad, &cfg), 1.0);
        assert_eq!(alignment_scale(cfg.align_stop_rad, &cfg), 0.0);
        assert_eq!(alignment_scale(PI, &cfg), 0.0);
        let mid = 0.5 * (cfg.align_full_speed_rad + cfg.align_stop_rad);
        assert!((alignment_scale(-mid, &cfg) - 0.5).abs() < 1e-12);
        assert_eq!(alignment_scale(f64::NAN, &cfg), 0.0);
    }
}
