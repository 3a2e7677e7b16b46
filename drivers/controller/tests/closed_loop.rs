//! Closed-loop tests: the controller against the test-only plant of `plant/mod.rs`, with the
//! lockstep timing of the real system (100 Hz steps; the controller sees the navigation of the
//! previous step and its setpoints act one step later; goals at 10 Hz like the executive).
//!
//! Run with `--nocapture` to see the figures each test measures.

mod plant;

use catena_bus::msg::{ControlMode, ControllerGoal, NavState, SafetyFlag, YawMode};
use catena_controller::config::Geofence;
use catena_controller::guidance::look_at_in_fov_frame;
use catena_controller::{ControlOutput, Controller, ControllerConfig};
use plant::{Plant, PlantParams};
use rand_chacha::ChaCha8Rng;

const DT: f64 = 0.01;

struct Loop {
    plant: Plant,
    ctl: Controller,
    step: u64,
    nav_prev: Option<NavState>,
    setpoints_prev: [f64; 5],
    noise: Option<(ChaCha8Rng, [f64; 3])>,
}

impl Loop {
    fn new(cfg: ControllerConfig, params: PlantParams, eta: [f64; 4]) -> Self {
        Self {
            plant: Plant::new(params, eta),
            ctl: Controller::new(cfg).unwrap(),
            step: 0,
            nav_prev: None,
            setpoints_prev: [0.0; 5],
            noise: None,
        }
    }

    fn time_s(&self) -> f64 {
        self.step as f64 * DT
    }

    /// One 10 ms step; `goal` is sent only on every 10th step (10 Hz) when given.
    fn step(&mut self, goal: Option<&ControllerGoal>) -> ControlOutput {
        // Plant integrates with last step's setpoints, then "sensors + navigator" publish.
        self.plant.step(&self.setpoints_prev, DT);
        self.step += 1;
        let now = self.time_s();
        let nav_now = match self.noise.as_mut() {
            Some((rng, s)) => self.plant.nav(Some((rng, *s))),
            None => self.plant.nav(None),
        };
        if let Some(n) = self.nav_prev {
            self.ctl.on_nav(&n, now);
        }
        self.nav_prev = Some(nav_now);
        if let Some(g) = goal {
            if self.step % 10 == 1 {
                self.ctl.on_goal(g, now);
            }
        }
        let out = self.ctl.update(now);
        self.setpoints_prev = out.thrusters.setpoints;
        out
    }

    fn pos(&self) -> [f64; 3] {
        [self.plant.eta[0], self.plant.eta[1], self.plant.eta[2]]
    }
}

fn waypoint_goal(id: u64, target: [f64; 3], speed: f64) -> ControllerGoal {
    ControllerGoal {
        goal_id: id,
        mode: ControlMode::Waypoint as u8,
        yaw_mode: YawMode::PathTangent as u8,
        pose: [target[0], target[1], target[2], 0.0],
        max_speed_m_s: speed,
        tolerance_m: 0.3,
        ..Default::default()
    }
}

fn hdist(a: &[f64; 3], b: &[f64; 3]) -> f64 {
    (a[0] - b[0]).hypot(a[1] - b[1])
}

/// Figures of one straight waypoint approach.
#[derive(Debug)]
struct Approach {
    reached_s: Option<f64>,
    /// Farthest the vehicle went past the waypoint along the line, m.
    overshoot_m: f64,
    final_error_m: f64,
    max_cross_track_m: f64,
    /// Mean speed over the ground in the middle half of the approach, m/s.
    cruise_speed_m_s: f64,
    max_depth_error_m: f64,
}

fn approach(speed: f64, params: PlantParams, noise: bool) -> Approach {
    let start = [0.0, 0.0, 15.0];
    let target = [8.0, 4.0, 15.0];
    let mut lp = Loop::new(ControllerConfig::default(), params, [0.0, 0.0, 15.0, 0.0]);
    if noise {
        lp.noise = Some((plant::rng(7), [0.005, 0.003, 0.002]));
    }
    let goal = waypoint_goal(1, target, speed);
    let len = hdist(&start, &target);
    let t_hat = [(target[0] - start[0]) / len, (target[1] - start[1]) / len];
    let mut a = Approach {
        reached_s: None,
        overshoot_m: 0.0,
        final_error_m: 0.0,
        max_cross_track_m: 0.0,
        cruise_speed_m_s: 0.0,
        max_depth_error_m: 0.0,
    };
    let duration = len / speed + 60.0;
    let mut cruise = (0.0, 0usize);
    while lp.time_s() < duration {
        let out = lp.step(Some(&goal));
        let p = lp.pos();
        let d = [p[0] - start[0], p[1] - start[1]];
        let along = d[0] * t_hat[0] + d[1] * t_hat[1];
        let cross = (-d[0] * t_hat[1] + d[1] * t_hat[0]).abs();
        a.overshoot_m = a.overshoot_m.max(along - len);
        a.max_cross_track_m = a.max_cross_track_m.max(cross);
        a.max_depth_error_m = a.max_depth_error_m.max((p[2] - target[2]).abs());
        if along > 0.25 * len && along < 0.75 * len {
            cruise.0 += lp.plant.nu[0].hypot(lp.plant.nu[1]);
            cruise.1 += 1;
        }
        if out.status.reached == 1 && a.reached_s.is_none() {
            a.reached_s = Some(lp.time_s());
        }
    }
    a.final_error_m = hdist(&lp.pos(), &target);
    a.cruise_speed_m_s = cruise.0 / cruise.1.max(1) as f64;
    eprintln!("approach at {speed} m/s (noise {noise}): {a:?}");
    a
}

fn check_approach(a: &Approach, speed: f64) {
    let len = 80f64.sqrt();
    let reached = a.reached_s.expect("waypoint never reached");
    assert!(
        reached < len / speed + 20.0,
        "reached after {reached} s (straight line takes {} s)",
        len / speed
    );
    assert!(a.final_error_m < 0.05, "{a:?}");
    assert!(a.overshoot_m < 0.1, "{a:?}");
    assert!(a.max_cross_track_m < 0.15, "{a:?}");
    assert!(
        (a.cruise_speed_m_s - speed).abs() < 0.1 * speed,
        "cruise {} m/s for {speed}",
        a.cruise_speed_m_s
    );
    assert!(a.max_depth_error_m < 0.1, "{a:?}");
}

#[test]
fn waypoint_converges_at_0_1_m_s() {
    check_approach(&approach(0.1, PlantParams::default(), false), 0.1);
}

#[test]
fn waypoint_converges_at_0_3_m_s() {
    check_approach(&approach(0.3, PlantParams::default(), false), 0.3);
}

#[test]
fn waypoint_converges_with_navigation_noise() {
    check_approach(&approach(0.1, PlantParams::default(), true), 0.1);
}

#[test]
fn waypoint_converges_on_a_mismatched_vehicle_in_a_current() {
    // 30% more drag than the controller's model, the simulators' low yaw inertia (8 kg m^2 plus
    // 50% added), and a 5 cm/s cross current.
    let mut p = PlantParams::default();
    for d in p
        .linear_damping
        .iter_mut()
        .chain(p.quadratic_damping.iter_mut())
    {
        *d *= 1.3;
    }
    p.izz_kg_m2 = 12.0;
    p.current_ned_m_s = [0.0, 0.05, 0.0];
    // 3 kg positive instead of the 2 kg the trim assumes: the heave integral takes up 10 N.
    p.buoyancy_kg = 101.0;
    let a = approach(0.3, p, false);
    assert!(a.reached_s.is_some());
    assert!(a.final_error_m < 0.1, "{a:?}");
    assert!(a.overshoot_m < 0.15, "{a:?}");
    assert!(a.max_cross_track_m < 0.3, "{a:?}");
}

#[test]
fn depth_is_held_against_buoyancy() {
    let mut lp = Loop::new(
        ControllerConfig::default(),
        PlantParams::default(),
        [0.0, 0.0, 15.0, 0.0],
    );
    let goal = ControllerGoal {
        goal_id: 1,
        mode: ControlMode::Pose as u8,
        pose: [0.0, 0.0, 16.0, 0.0],
        tolerance_m: 0.1,
        ..Default::default()
    };
    let mut max_z: f64 = 0.0;
    let mut worst_late: f64 = 0.0;
    let mut reached = None;
    while lp.time_s() < 120.0 {
        let out = lp.step(Some(&goal));
        max_z = max_z.max(lp.plant.eta[2]);
        if lp.time_s() > 40.0 {
            worst_late = worst_late.max((lp.plant.eta[2] - 16.0).abs());
        }
        if out.status.reached == 1 && reached.is_none() {
            reached = Some(lp.time_s());
        }
    }
    eprintln!(
        "depth step 15 -> 16 m: reached {reached:?} s, overshoot {:.3} m, error after 40 s <= {worst_late:.4} m",
        max_z - 16.0
    );
    assert!(reached.is_some_and(|t| t < 30.0));
    assert!(max_z - 16.0 < 0.1);
    assert!(worst_late < 0.02);
}

fn sloped_seabed(x: f64, _y: f64) -> f64 {
    17.0 + 0.1 * x
}

#[test]
fn altitude_is_held_over_a_slope() {
    let mut lp = Loop::new(
        ControllerConfig::default(),
        PlantParams::default(),
        [0.0, 0.0, 15.5, 0.0],
    );
    lp.plant.seabed = sloped_seabed;
    let mut goal = waypoint_goal(1, [12.0, 0.0, 1.5], 0.2);
    goal.altitude_mode = 1;
    let mut worst: f64 = 0.0;
    let mut min_alt = f64::MAX;
    while lp.time_s() < 100.0 {
        lp.step(Some(&goal));
        min_alt = min_alt.min(lp.plant.altitude_m());
        if lp.time_s() > 10.0 {
            worst = worst.max((lp.plant.altitude_m() - 1.5).abs());
        }
    }
    eprintln!(
        "altitude 1.5 m over a 10% slope at 0.2 m/s: error after 10 s <= {worst:.3} m, min {min_alt:.3} m, final x {:.3}",
        lp.plant.eta[0]
    );
    assert!(worst < 0.1);
    assert!((lp.plant.eta[0] - 12.0).abs() < 0.1);
}

#[test]
fn look_at_keeps_a_point_centred_while_translating() {
    let cfg = ControllerConfig::default();
    let look_cfg = cfg.look_at;
    let mut lp = Loop::new(cfg, PlantParams::default(), [0.0, 0.0, 15.0, 0.0]);
    // Travel 6 m north while looking at a point ahead and to starboard: at the start it is
    // 21 deg off the axis (outside the +-15 deg ARIS view).
    let point = [8.0, 2.5, 17.0];
    let mut goal = waypoint_goal(1, [6.0, 0.0, 15.0], 0.2);
    goal.yaw_mode = YawMode::LookAt as u8;
    goal.look_at_ned_m = point;
    let mut worst_late: f64 = 0.0;
    let mut max_bearing_late: f64 = 0.0;
    let mut first_centred = None;
    let mut max_cross: f64 = 0.0;
    while lp.time_s() < 60.0 {
        lp.step(Some(&goal));
        let e = look_at_in_fov_frame(
            &point,
            [lp.plant.eta[0], lp.plant.eta[1]],
            lp.plant.eta[3],
            &look_cfg,
        );
        if first_centred.is_none() && e[1].abs() < 0.05 {
            first_centred = Some(lp.time_s());
        }
        if lp.time_s() > 10.0 {
            worst_late = worst_late.max(e[1].abs());
            let m = &look_cfg.fls_mounting;
            let sonar_x = lp.plant.eta[3].cos() * m.position_body_m[0];
            let sonar_y = lp.plant.eta[3].sin() * m.position_body_m[0];
            let bearing = (point[1] - lp.plant.eta[1] - sonar_y)
                .atan2(point[0] - lp.plant.eta[0] - sonar_x)
                - lp.plant.eta[3];
            max_bearing_late = max_bearing_late.max(bearing.abs());
        }
        max_cross = max_cross.max(lp.plant.eta[1].abs());
    }
    eprintln!(
        "look-at while translating: centred (|y| < 5 cm) after {first_centred:?} s, |y| after 10 s <= {worst_late:.4} m, bearing <= {:.2} deg, heading {:.1} deg, track off the line <= {max_cross:.3} m",
        max_bearing_late.to_degrees(),
        lp.plant.eta[3].to_degrees()
    );
    assert!(first_centred.is_some_and(|t| t < 10.0));
    assert!(worst_late < 0.1);
    assert!(max_bearing_late < 2f64.to_radians());
    // The translation went on while turning: the sway channel kept the vehicle on the line.
    assert!(max_cross < 0.15);
    assert!(hdist(&lp.pos(), &[6.0, 0.0, 15.0]) < 0.05);
}

/// Chain following as the mission does it: link waypoints 0.5 m apart along a curve, the next
/// one taken when within the 0.3 m tolerance, the yaw kept on the farthest link 2.5 m ahead.
fn follow(speed: f64) -> (f64, f64, f64) {
    let cfg = ControllerConfig::default();
    let look_cfg = cfg.look_at;
    let mut lp = Loop::new(cfg, PlantParams::default(), [0.0, 0.0, 15.5, 0.0]);
    let links: Vec<[f64; 3]> = (1..=30)
        .map(|k| {
            let s = k as f64 * 0.5;
            [s, 1.5 * (s / 6.0).sin(), 17.0]
        })
        .collect();
    let mut current = 0usize;
    let mut id = 1;
    let mut worst_y: f64 = 0.0;
    let mut worst_pass: f64 = 0.0;
    let mut closest = f64::MAX;
    while current < links.len() && lp.time_s() < 600.0 {
        let wp = links[current];
        let far = links[(current + 5).min(links.len() - 1)];
        let mut goal = waypoint_goal(id, [wp[0], wp[1], 1.5], speed);
        goal.altitude_mode = 1;
        goal.yaw_mode = YawMode::LookAt as u8;
        goal.look_at_ned_m = far;
        let out = lp.step(Some(&goal));
        closest = closest.min(hdist(&lp.pos(), &wp));
        if out.status.goal_id == id && out.status.reached == 1 {
            worst_pass = worst_pass.max(closest);
            current += 1;
            id += 1;
            closest = f64::MAX;
        }
        if lp.time_s() > 15.0 {
            let e = look_at_in_fov_frame(
                &far,
                [lp.plant.eta[0], lp.plant.eta[1]],
                lp.plant.eta[3],
                &look_cfg,
            );
            worst_y = worst_y.max(e[1].abs());
        }
    }
    let t = lp.time_s();
    eprintln!(
        "following 30 links at {speed} m/s: {current} visited in {t:.1} s, farthest link |y| after 15 s <= {worst_y:.3} m, worst closest approach {worst_pass:.3} m"
    );
    assert_eq!(current, links.len(), "stalled at link {current}");
    (t, worst_y, worst_pass)
}

#[test]
fn chain_following_at_0_1_m_s() {
    let (t, worst_y, _) = follow(0.1);
    // 15 m of chain at 0.1 m/s is 150 s of travel.
    assert!(t < 200.0, "{t}");
    assert!(worst_y < 0.3, "{worst_y}");
}

#[test]
fn chain_following_at_0_3_m_s() {
    let (t, worst_y, _) = follow(0.3);
    assert!(t < 80.0, "{t}");
    assert!(worst_y < 0.4, "{worst_y}");
}

#[test]
fn maximum_depth_stops_a_descent() {
    let mut cfg = ControllerConfig::default();
    cfg.safety.max_depth_m = 16.0;
    let mut lp = Loop::new(cfg, PlantParams::default(), [0.0, 0.0, 15.0, 0.0]);
    let goal = ControllerGoal {
        goal_id: 1,
        mode: ControlMode::Twist as u8,
        twist: [0.0, 0.0, 0.2, 0.0],
        ..Default::default()
    };
    let mut max_z: f64 = 0.0;
    let mut flagged = false;
    while lp.time_s() < 60.0 {
        let out = lp.step(Some(&goal));
        max_z = max_z.max(lp.plant.eta[2]);
        flagged |= out.status.safety_flags & SafetyFlag::MaxDepth as u32 != 0;
    }
    eprintln!("twist down 0.2 m/s with max depth 16 m: deepest {max_z:.3} m");
    assert!(flagged);
    assert!(max_z < 16.05);
    assert!(lp.plant.eta[2] > 15.8);
}

#[test]
fn minimum_altitude_stops_a_descent_onto_the_seabed() {
    let mut cfg = ControllerConfig::default();
    cfg.safety.min_altitude_m = 1.0;
    let mut lp = Loop::new(cfg, PlantParams::default(), [0.0, 0.0, 14.0, 0.0]);
    // Waypoint at 16.8 m depth over a 17 m seabed: 0.2 m altitude asked.
    let goal = waypoint_goal(1, [4.0, 0.0, 16.8], 0.2);
    let mut min_alt = f64::MAX;
    while lp.time_s() < 60.0 {
        lp.step(Some(&goal));
        min_alt = min_alt.min(lp.plant.altitude_m());
    }
    eprintln!("waypoint at 0.2 m altitude with min altitude 1 m: lowest {min_alt:.3} m");
    assert!(min_alt > 0.95);
    assert!((lp.plant.altitude_m() - 1.0).abs() < 0.05);
}

#[test]
fn the_geofence_stops_a_twist_at_the_boundary() {
    let mut cfg = ControllerConfig::default();
    cfg.safety.geofence = Some(Geofence {
        min_ned_m: [-20.0, -20.0, 0.0],
        max_ned_m: [5.0, 20.0, 30.0],
    });
    let mut lp = Loop::new(cfg, PlantParams::default(), [0.0, 0.0, 15.0, 0.0]);
    let goal = ControllerGoal {
        goal_id: 1,
        mode: ControlMode::Twist as u8,
        twist: [0.3, 0.0, 0.0, 0.0],
        ..Default::default()
    };
    let mut max_x: f64 = 0.0;
    while lp.time_s() < 60.0 {
        lp.step(Some(&goal));
        max_x = max_x.max(lp.plant.eta[0]);
    }
    eprintln!("twist 0.3 m/s towards a fence at x = 5 m: farthest {max_x:.3} m");
    assert!(max_x < 5.05);
    assert!(lp.plant.eta[0] > 4.8);
}

#[test]
fn a_silent_executive_makes_the_vehicle_hold() {
    let mut lp = Loop::new(
        ControllerConfig::default(),
        PlantParams::default(),
        [0.0, 0.0, 15.0, 0.0],
    );
    let goal = waypoint_goal(1, [20.0, 0.0, 15.0], 0.3);
    while lp.time_s() < 20.0 {
        lp.step(Some(&goal));
    }
    let at_silence = lp.pos();
    let mut timeout_s = None;
    let mut out = lp.step(None);
    while lp.time_s() < 60.0 {
        out = lp.step(None);
        if timeout_s.is_none() && out.status.safety_flags & SafetyFlag::GoalTimeout as u32 != 0 {
            timeout_s = Some(lp.time_s() - 20.0);
        }
    }
    let hold = lp.ctl.hold_pose().unwrap();
    let drift = hdist(&lp.pos(), &[hold[0], hold[1], hold[2]]);
    eprintln!(
        "goals stop at 20 s: hold after {timeout_s:?} s, {:.3} m past the last goal position, final distance to the hold pose {drift:.4} m",
        hold[0] - at_silence[0]
    );
    let t = timeout_s.unwrap();
    assert!(t > 0.9 && t < 1.2, "{t}");
    assert_eq!(out.mode, ControlMode::Hold);
    assert_eq!(out.status.goal_id, 0);
    assert_eq!(out.status.stopped, 1);
    assert!(drift < 0.05);
}

#[test]
fn a_turn_on_the_spot_settles_without_large_overshoot() {
    // The turn-around manoeuvre: stop, then yaw 45 deg to one side and to the other in pose mode.
    let mut lp = Loop::new(
        ControllerConfig::default(),
        PlantParams::default(),
        [2.0, 1.0, 15.0, 0.3],
    );
    for (id, target_yaw) in (1..).zip([0.3 + 45f64.to_radians(), 0.3 - 45f64.to_radians()]) {
        let goal = ControllerGoal {
            goal_id: id,
            mode: ControlMode::Pose as u8,
            yaw_mode: YawMode::Absolute as u8,
            pose: [2.0, 1.0, 15.0, target_yaw],
            tolerance_m: 0.3,
            ..Default::default()
        };
        let start_yaw = lp.plant.eta[3];
        let dir = (target_yaw - start_yaw).signum();
        let t0 = lp.time_s();
        let mut overshoot: f64 = 0.0;
        let mut max_rate: f64 = 0.0;
        let mut max_drift: f64 = 0.0;
        let mut reached = None;
        while lp.time_s() - t0 < 30.0 {
            let out = lp.step(Some(&goal));
            overshoot = overshoot.max(dir * (lp.plant.eta[3] - target_yaw));
            max_rate = max_rate.max(lp.plant.nu[3].abs());
            max_drift = max_drift.max(hdist(&lp.pos(), &[2.0, 1.0, 15.0]));
            if reached.is_none() && out.status.reached == 1 {
                reached = Some(lp.time_s() - t0);
            }
        }
        eprintln!(
            "turn {:.0} deg: reached after {reached:?} s, overshoot {:.2} deg, peak rate {:.3} rad/s, drift <= {max_drift:.3} m, final error {:.3} deg",
            (target_yaw - start_yaw).to_degrees(),
            overshoot.to_degrees(),
            max_rate,
            (lp.plant.eta[3] - target_yaw).to_degrees()
        );
        assert!(reached.is_some_and(|t| t < 10.0));
        assert!(overshoot < 3f64.to_radians());
        assert!(max_drift < 0.1);
        assert!((lp.plant.eta[3] - target_yaw).abs() < 0.01);
    }
}
