//! Limits the controller enforces whatever the goal asks: maximum depth, minimum altitude,
//! the geofence. Each limit acts twice: targets beyond it are clamped (or, for the geofence,
//! refused), and the twist request is clipped so that the vehicle approaches a boundary no
//! faster than `limit_gain * distance` — and is pushed back at that rate once beyond it.

use catena_bus::msg::{ControlMode, ControllerGoal, SafetyFlag};

use crate::config::{Geofence, SafetyConfig};

/// The deepest depth allowed now and which limit sets it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DepthLimit {
    /// Deepest allowed z (NED, m).
    pub max_z_m: f64,
    /// The flag of the limit that sets `max_z_m`.
    pub flag: SafetyFlag,
    /// Shallowest allowed z (geofence top), m, if any.
    pub min_z_m: Option<f64>,
}

/// Deepest allowed depth: the smaller of the maximum depth, the depth at which the altitude
/// would reach its minimum (when the altitude is valid), and the geofence bottom.
pub fn depth_limit(cfg: &SafetyConfig, z_m: f64, altitude_m: Option<f64>) -> DepthLimit {
    let mut lim = DepthLimit {
        max_z_m: cfg.max_depth_m,
        flag: SafetyFlag::MaxDepth,
        min_z_m: None,
    };
    if let Some(a) = altitude_m {
        let z_floor = z_m + a - cfg.min_altitude_m;
        if z_floor < lim.max_z_m {
            lim.max_z_m = z_floor;
            lim.flag = SafetyFlag::MinAltitude;
        }
    }
    if let Some(f) = &cfg.geofence {
        if f.max_ned_m[2] < lim.max_z_m {
            lim.max_z_m = f.max_ned_m[2];
            lim.flag = SafetyFlag::Geofence;
        }
        lim.min_z_m = Some(f.min_ned_m[2]);
    }
    lim
}

/// Clips the heave velocity request `w` (m/s, + down) at depth `z`. Returns the clipped
/// request and the flag of the limit that acted (or is violated), if any.
pub fn clip_heave(
    w_m_s: f64,
    z_m: f64,
    lim: &DepthLimit,
    gain_per_s: f64,
    max_w_m_s: f64,
) -> (f64, Option<SafetyFlag>) {
    let mut w = w_m_s;
    let mut flag = None;
    let w_max = (gain_per_s * (lim.max_z_m - z_m)).clamp(-max_w_m_s, max_w_m_s);
    if w > w_max || z_m > lim.max_z_m {
        w = w.min(w_max);
        flag = Some(lim.flag);
    }
    if let Some(zmin) = lim.min_z_m {
        let w_min = (gain_per_s * (zmin - z_m)).clamp(-max_w_m_s, max_w_m_s);
        if w < w_min || z_m < zmin {
            w = w.max(w_min);
            flag = Some(SafetyFlag::Geofence);
        }
    }
    (w, flag)
}

/// Clips a horizontal world-frame velocity (north, east; m/s) at position `p` so that the
/// vehicle approaches each fence side at most `gain * distance` and is pushed back when
/// outside. Returns the clipped velocity and whether the fence acted.
pub fn clip_fence_xy(
    v_ned_m_s: [f64; 2],
    p: &[f64; 3],
    fence: &Geofence,
    gain_per_s: f64,
) -> ([f64; 2], bool) {
    let mut v = v_ned_m_s;
    let mut acted = false;
    for i in 0..2 {
        let upper = gain_per_s * (fence.max_ned_m[i] - p[i]);
        let lower = gain_per_s * (fence.min_ned_m[i] - p[i]);
        if v[i] > upper {
            v[i] = upper;
            acted = true;
        }
        if v[i] < lower {
            v[i] = lower;
            acted = true;
        }
    }
    (v, acted)
}

/// Why a goal was refused.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Refusal {
    /// The target lies outside the geofence.
    OutsideGeofence { target_ned_m: [f64; 3] },
}

/// Checks a goal against the geofence: pose and waypoint targets must lie inside it (only the
/// horizontal part when `pose[2]` is an altitude).
pub fn check_goal(goal: &ControllerGoal, cfg: &SafetyConfig) -> Result<(), Refusal> {
    let Some(fence) = &cfg.geofence else {
        return Ok(());
    };
    let mode = ControlMode::from_u8(goal.mode);
    if !matches!(mode, Some(ControlMode::Pose) | Some(ControlMode::Waypoint)) {
        return Ok(());
    }
    let t = [goal.pose[0], goal.pose[1], goal.pose[2]];
    let inside = if goal.altitude_mode == 1 {
        fence.contains_xy(&t)
    } else {
        fence.contains(&t)
    };
    if inside {
        Ok(())
    } else {
        Err(Refusal::OutsideGeofence { target_ned_m: t })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cfg() -> SafetyConfig {
        SafetyConfig {
            max_depth_m: 20.0,
            min_altitude_m: 1.0,
            geofence: Some(Geofence {
                min_ned_m: [-10.0, -10.0, 0.5],
                max_ned_m: [10.0, 10.0, 25.0],
            }),
            ..SafetyConfig::default()
        }
    }

    #[test]
    fn the_tightest_depth_limit_wins() {
        let c = cfg();
        let l = depth_limit(&c, 15.0, None);
        assert_eq!((l.max_z_m, l.flag), (20.0, SafetyFlag::MaxDepth));
        // Seabed 3 m below, min altitude 1 m -> limit 17 m.
        let l = depth_limit(&c, 15.0, Some(3.0));
        assert_eq!((l.max_z_m, l.flag), (17.0, SafetyFlag::MinAltitude));
        let mut c2 = c;
        c2.max_depth_m = 40.0;
        let l = depth_limit(&c2, 15.0, None);
        assert_eq!((l.max_z_m, l.flag), (25.0, SafetyFlag::Geofence));
    }

    #[test]
    fn heave_is_clipped_near_and_pushed_up_beyond_a_limit() {
        let c = cfg();
        // 2 m above the max depth: descending at 0.2 is fine (limit 0.5 * 2 = 1.0 -> 0.2).
        let l = depth_limit(&c, 18.0, None);
        assert_eq!(clip_heave(0.2, 18.0, &l, 0.5, 0.2), (0.2, None));
        // 0.1 m above: only 0.05 m/s down.
        let l = depth_limit(&c, 19.9, None);
        let (w, f) = clip_heave(0.2, 19.9, &l, 0.5, 0.2);
        assert!((w - 0.05).abs() < 1e-12);
        assert_eq!(f, Some(SafetyFlag::MaxDepth));
        // Beyond it, even a "hold depth" request is turned into an ascent.
        let l = depth_limit(&c, 20.4, None);
        let (w, f) = clip_heave(0.0, 20.4, &l, 0.5, 0.2);
        assert!(w < 0.0);
        assert_eq!(f, Some(SafetyFlag::MaxDepth));
        // Too close to the seabed: pushed up, flagged as minimum altitude.
        let l = depth_limit(&c, 15.0, Some(0.6));
        let (w, f) = clip_heave(0.0, 15.0, &l, 0.5, 0.2);
        assert!((w + 0.2).abs() < 1e-12, "{w}");
        assert_eq!(f, Some(SafetyFlag::MinAltitude));
        // Above the fence top: pushed down.
        let l = depth_limit(&c, 0.2, None);
        let (w, f) = clip_heave(-0.1, 0.2, &l, 0.5, 0.2);
        assert!(w > 0.0);
        assert_eq!(f, Some(SafetyFlag::Geofence));
    }

    #[test]
    fn fence_slows_the_approach_and_pushes_back() {
        let f = cfg().geofence.unwrap();
        assert_eq!(
            clip_fence_xy([0.3, 0.0], &[0.0, 0.0, 5.0], &f, 0.5),
            ([0.3, 0.0], false)
        );
        let (v, acted) = clip_fence_xy([0.3, 0.1], &[9.9, 0.0, 5.0], &f, 0.5);
        assert!(acted && (v[0] - 0.05).abs() < 1e-9 && v[1] == 0.1);
        let (v, acted) = clip_fence_xy([0.0, 0.0], &[0.0, -10.4, 5.0], &f, 0.5);
        assert!(acted && v[1] > 0.0);
    }

    #[test]
    fn goals_beyond_the_fence_are_refused() {
        let c = cfg();
        let mut g = ControllerGoal {
            mode: ControlMode::Waypoint as u8,
            pose: [5.0, 5.0, 10.0, 0.0],
            ..Default::default()
        };
        assert_eq!(check_goal(&g, &c), Ok(()));
        g.pose[0] = 12.0;
        assert!(check_goal(&g, &c).is_err());
        // Altitude goals: only x, y are checked (1.5 m altitude is not a depth).
        g.pose = [5.0, 5.0, 0.2, 0.0];
        g.altitude_mode = 1;
        assert_eq!(check_goal(&g, &c), Ok(()));
        // Twist goals carry no target.
        g.mode = ControlMode::Twist as u8;
        g.pose[0] = 100.0;
        assert_eq!(check_goal(&g, &c), Ok(()));
    }
}
