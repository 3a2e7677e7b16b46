//! The controller closed through the real navigator (catena-navigator) at the sensor rates of
//! the Girona 500, against the test plant of `plant/mod.rs`: DVL and depth at 5 Hz, AHRS at
//! 20 Hz, with noise and a DVL bias, in a cross current, with the lockstep timing (100 Hz
//! steps, one step from sensors to navigator, one to the controller, one to the thrusters).
//! This is the loop of `catena run` without catena-sim: it failed (heave and surge oscillating,
//! the DVL gated out by the navigator) before the navigator's process noise was a rate.
//!
//! Run with `--nocapture` to see the figures.

mod plant;

use catena_bus::msg::{Ahrs, ControlMode, ControllerGoal, Depth, Dvl, Header, NavState, YawMode};
use catena_controller::{Controller, ControllerConfig};
use catena_navigator::node::{apply_step, estimate, StepInputs};
use catena_navigator::{Navigator, NavigatorConfig};
use plant::{Plant, PlantParams};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

const DT_NS: u64 = 10_000_000;

struct Loop {
    plant: Plant,
    nav: Navigator,
    ctl: Controller,
    rng: ChaCha8Rng,
    k: u64,
    dvl_bias: [f64; 3],
    nav_prev: Option<NavState>,
    setpoints_prev: [f64; 5],
}

impl Loop {
    fn new(eta: [f64; 4], current_ned_m_s: [f64; 3]) -> Self {
        let params = PlantParams {
            current_ned_m_s,
            ..PlantParams::default()
        };
        let nav = Navigator::new(NavigatorConfig {
            initial_position_ne_m: [eta[0], eta[1]],
            ..Default::default()
        })
        .expect("navigator config");
        Self {
            plant: Plant::new(params, eta),
            nav,
            ctl: Controller::new(ControllerConfig::default()).expect("controller config"),
            rng: plant::rng(3),
            k: 0,
            dvl_bias: [0.003, -0.002, 0.002],
            nav_prev: None,
            setpoints_prev: [0.0; 5],
        }
    }

    fn n(&mut self, std: f64) -> f64 {
        Normal::new(0.0, std)
            .map(|d| d.sample(&mut self.rng))
            .unwrap_or(0.0)
    }

    fn time_s(&self) -> f64 {
        (self.k * DT_NS) as f64 * 1e-9
    }

    /// One 10 ms lockstep step: the plant moves under last step's setpoints, the sensors that
    /// are due sample it, the navigator takes them, the controller uses last step's estimate.
    fn step(&mut self, goal: &ControllerGoal) -> NavState {
        self.plant.step(&self.setpoints_prev, 0.01);
        self.k += 1;
        let t_ns = self.k * DT_NS;
        let h = Header {
            step: self.k,
            stamp_ns: t_ns,
            seq: self.k,
        };
        let (mut ahrs, mut depth, mut dvl) = (Vec::new(), Vec::new(), Vec::new());
        if self.k.is_multiple_of(5) {
            let yaw = self.plant.eta[3] + self.n(1e-3);
            let r = self.plant.nu[3] + self.n(2e-3);
            ahrs.push(Ahrs {
                header: h,
                roll_rad: self.n(1e-3),
                pitch_rad: self.n(1e-3),
                yaw_rad: yaw,
                rate_body_rad_s: [0.0, 0.0, r],
                orientation_std_rad: [1e-3; 3],
            });
        }
        if self.k.is_multiple_of(20) {
            let z = self.plant.eta[2] + self.n(0.01);
            depth.push(Depth {
                header: h,
                depth_m: z,
                depth_std_m: 0.01,
            });
            let mut v = [0.0; 3];
            for (i, vi) in v.iter_mut().enumerate() {
                *vi = self.plant.nu[i] + self.dvl_bias[i] + self.n(0.01);
            }
            let alt = self.plant.altitude_m() + self.n(0.005);
            dvl.push(Dvl {
                header: h,
                velocity_body_m_s: v,
                velocity_std_m_s: [0.01; 3],
                altitude_m: alt,
                // This plant's DVL reports only the mean.
                beam_altitude_m: [0.0; 4],
                velocity_valid: 1,
                altitude_valid: 1,
            });
        }
        let inputs = StepInputs {
            ahrs,
            depth,
            dvl,
            links: Vec::new(),
        };
        let report = apply_step(&mut self.nav, t_ns, inputs);
        assert!(report.resets.is_empty(), "navigator reset at {t_ns} ns");
        let now = self.time_s();
        if let Some(n) = self.nav_prev {
            self.ctl.on_nav(&n, now);
        }
        let est = estimate(&self.nav);
        self.nav_prev = Some(est);
        if self.k % 10 == 1 {
            self.ctl.on_goal(goal, now);
        }
        self.setpoints_prev = self.ctl.update(now).thrusters.setpoints;
        est
    }
}

#[test]
fn legs_and_a_turn_through_the_navigator_at_sensor_rates() {
    // Start 1 m above the 17 m seabed; fly at 0.9 m altitude; 4 cm/s current from the east.
    let mut lp = Loop::new([0.0, 0.0, 15.9, 0.0], [0.0, -0.04, 0.0]);
    let legs: [([f64; 2], f64); 3] = [([6.0, 0.0], 0.3), ([6.0, 6.0], 0.1), ([0.0, 6.0], 0.3)];
    let mut start = [0.0, 0.0];
    for (id, (target, speed)) in (1u64..).zip(legs) {
        let goal = ControllerGoal {
            goal_id: id,
            mode: ControlMode::Waypoint as u8,
            yaw_mode: YawMode::PathTangent as u8,
            altitude_mode: 1,
            pose: [target[0], target[1], 0.9, 0.0],
            max_speed_m_s: speed,
            tolerance_m: 0.1,
            ..Default::default()
        };
        // The controller anchors the line where the estimate is when the goal arrives
        // (within the 0.1 m tolerance of the previous corner).
        if let Some(n) = lp.nav_prev {
            start = [n.position_ned_m[0], n.position_ned_m[1]];
        }
        let len = (target[0] - start[0]).hypot(target[1] - start[1]);
        let t_hat = [(target[0] - start[0]) / len, (target[1] - start[1]) / len];
        let t0 = lp.time_s();
        let (mut cross_max, mut alt_err_max, mut w2, mut n, mut speed_sum) =
            (0.0f64, 0.0f64, 0.0, 0usize, 0.0);
        loop {
            let est = lp.step(&goal);
            let e = est.position_ned_m;
            let along = (e[0] - start[0]) * t_hat[0] + (e[1] - start[1]) * t_hat[1];
            if along > 1.0 && along < len - 1.0 {
                // The line as the controller flies it, on its estimate.
                let de = [e[0] - start[0], e[1] - start[1]];
                cross_max = cross_max.max((-de[0] * t_hat[1] + de[1] * t_hat[0]).abs());
                alt_err_max = alt_err_max.max((lp.plant.altitude_m() - 0.9).abs());
                w2 += lp.plant.nu[2].powi(2);
                speed_sum += lp.plant.nu[0].hypot(lp.plant.nu[1]);
                n += 1;
            }
            if (e[0] - target[0]).hypot(e[1] - target[1]) < 0.1 {
                break;
            }
            assert!(
                lp.time_s() - t0 < len / speed + 40.0,
                "leg {id} not finished"
            );
        }
        let mean_speed = speed_sum / n.max(1) as f64;
        let heave_rms = (w2 / n.max(1) as f64).sqrt();
        eprintln!(
            "leg {id} at {speed} m/s: {:.1} s, speed {mean_speed:.3} m/s, cross-track (estimate) \
             {cross_max:.3} m, altitude error {alt_err_max:.3} m, heave rms {heave_rms:.4} m/s",
            lp.time_s() - t0
        );
        assert!(cross_max < 0.05, "leg {id}: cross-track {cross_max:.3} m");
        assert!(
            (mean_speed - speed).abs() < 0.05 * speed + 0.004,
            "leg {id}: speed {mean_speed:.3} m/s for {speed}"
        );
        assert!(
            alt_err_max < 0.03,
            "leg {id}: altitude error {alt_err_max:.3} m"
        );
        assert!(heave_rms < 0.01, "leg {id}: heave rms {heave_rms:.4} m/s");
    }
    // A 45 deg turn on the spot like TurnAround does it: hold until still, then a pose goal
    // at the estimated position with the heading 45 deg to starboard.
    let hold = ControllerGoal {
        goal_id: 8,
        mode: ControlMode::Hold as u8,
        ..Default::default()
    };
    let t0 = lp.time_s();
    while lp.time_s() - t0 < 5.0 {
        lp.step(&hold);
    }
    let yaw0 = lp.plant.eta[3];
    let p0 = lp.plant.eta;
    let e0 = lp
        .nav_prev
        .map(|n| n.position_ned_m)
        .unwrap_or([p0[0], p0[1], p0[2]]);
    let goal = ControllerGoal {
        goal_id: 9,
        mode: ControlMode::Pose as u8,
        yaw_mode: YawMode::Absolute as u8,
        altitude_mode: 1,
        pose: [e0[0], e0[1], 0.9, yaw0 + 45f64.to_radians()],
        tolerance_m: 0.2,
        ..Default::default()
    };
    let wrap = |a: f64| {
        (a + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI
    };
    let (mut overshoot, mut drift) = (0.0f64, 0.0f64);
    let target = yaw0 + 45f64.to_radians();
    let t0 = lp.time_s();
    let mut reached_s = None;
    while lp.time_s() - t0 < 20.0 {
        lp.step(&goal);
        let e = lp.plant.eta;
        let err = wrap(e[3] - target);
        overshoot = overshoot.max(err);
        // Position kept while turning (afterwards the hold drifts with the estimate, like
        // dead reckoning: the DVL bias).
        if reached_s.is_none_or(|t| lp.time_s() - t0 < t + 1.0) {
            drift = drift.max((e[0] - p0[0]).hypot(e[1] - p0[1]));
        }
        if reached_s.is_none() && err.abs() < 2f64.to_radians() {
            reached_s = Some(lp.time_s() - t0);
        }
    }
    let final_err = wrap(lp.plant.eta[3] - target);
    eprintln!(
        "45 deg turn: within 2 deg after {reached_s:?} s, overshoot {:.2} deg, final error \
         {:.2} deg, drift {drift:.3} m",
        overshoot.to_degrees(),
        final_err.to_degrees()
    );
    assert!(reached_s.is_some_and(|t| t < 8.0), "{reached_s:?}");
    assert!(
        overshoot < 1f64.to_radians(),
        "overshoot {overshoot:.3} rad"
    );
    assert!(
        final_err.abs() < 0.5f64.to_radians(),
        "final error {final_err:.4} rad"
    );
    assert!(drift < 0.05, "drift {drift:.3} m");
    let c = lp.nav.counters();
    assert_eq!(c.dvl_rejected + c.depth_rejected, 0, "{c:?}");
}
