//! The navigator against a synthetic vehicle moving on a known path with noisy sensors.

use catena_bus::msg::{Ahrs, Depth, Dvl, Header, NavState};
use catena_navigator::{Navigator, NavigatorConfig, Outcome, Rejection};
use nalgebra::{Rotation3, Vector3};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

const DT_NS: u64 = 10_000_000; // 100 Hz truth

/// Sensor noise of the synthetic vehicle (std dev).
#[derive(Clone, Copy)]
struct Noise {
    dvl_m_s: f64,
    depth_m: f64,
    yaw_rad: f64,
}

const NOISE: Noise = Noise {
    dvl_m_s: 0.01,
    depth_m: 0.01,
    yaw_rad: 1e-3,
};

/// True vehicle: body velocity and yaw rate as functions of time; integrated at 100 Hz.
struct Truth {
    t_ns: u64,
    pos: Vector3<f64>,
    rpy: [f64; 3],
    vel_body: Vector3<f64>,
    yaw_rate: f64,
    seabed_m: f64,
}

impl Truth {
    fn new() -> Self {
        Self {
            t_ns: 0,
            pos: Vector3::new(0.0, 0.0, 10.0),
            rpy: [0.0, 0.0, 0.3],
            vel_body: Vector3::new(0.3, 0.0, 0.0),
            yaw_rate: 0.0,
            seabed_m: 12.0,
        }
    }

    /// A lawnmower-like path: straight legs, turns, a gentle sway and heave.
    fn controls(t: f64) -> (Vector3<f64>, f64) {
        let u = 0.3 + 0.05 * (0.05 * t).sin();
        let v = 0.04 * (0.11 * t).sin();
        let w = 0.03 * (0.07 * t).sin();
        let leg = (t / 40.0) as u64;
        let in_turn = t % 40.0 > 30.0;
        let r = if in_turn {
            if leg.is_multiple_of(2) {
                std::f64::consts::PI / 10.0
            } else {
                -std::f64::consts::PI / 10.0
            }
        } else {
            0.0
        };
        (Vector3::new(u, v, w), r)
    }

    fn step(&mut self) {
        let t = self.t_ns as f64 * 1e-9;
        let (v, r) = Self::controls(t);
        self.vel_body = v;
        self.yaw_rate = r;
        let dt = DT_NS as f64 * 1e-9;
        let rot = Rotation3::from_euler_angles(self.rpy[0], self.rpy[1], self.rpy[2]);
        self.pos += rot * v * dt;
        self.rpy[2] += r * dt;
        self.rpy[0] = 0.01 * (0.3 * t).sin();
        self.rpy[1] = 0.01 * (0.2 * t).cos();
        self.t_ns += DT_NS;
    }
}

struct Sensors {
    rng: ChaCha8Rng,
    noise: Noise,
}

impl Sensors {
    fn n(&mut self, std: f64) -> f64 {
        Normal::new(0.0, std)
            .map(|d| d.sample(&mut self.rng))
            .unwrap_or(0.0)
    }
    fn header(t: &Truth) -> Header {
        Header {
            step: 0,
            stamp_ns: t.t_ns,
            seq: 0,
        }
    }
    fn ahrs(&mut self, t: &Truth) -> Ahrs {
        let s = self.noise.yaw_rad;
        Ahrs {
            header: Self::header(t),
            roll_rad: t.rpy[0] + self.n(s),
            pitch_rad: t.rpy[1] + self.n(s),
            yaw_rad: t.rpy[2] + self.n(s),
            rate_body_rad_s: [0.0, 0.0, t.yaw_rate],
            orientation_std_rad: [s; 3],
        }
    }
    fn dvl(&mut self, t: &Truth) -> Dvl {
        let s = self.noise.dvl_m_s;
        Dvl {
            header: Self::header(t),
            velocity_body_m_s: [
                t.vel_body.x + self.n(s),
                t.vel_body.y + self.n(s),
                t.vel_body.z + self.n(s),
            ],
            velocity_std_m_s: [s; 3],
            altitude_m: t.seabed_m - t.pos.z + self.n(0.01),
            beam_altitude_m: [0.0; 4],
            velocity_valid: 1,
            altitude_valid: 1,
        }
    }
    fn depth(&mut self, t: &Truth) -> Depth {
        let s = self.noise.depth_m;
        Depth {
            header: Self::header(t),
            depth_m: t.pos.z + self.n(s),
            depth_std_m: s,
        }
    }
}

/// One sample of a run: truth and estimate at the same time.
struct Sample {
    t_s: f64,
    truth: Vector3<f64>,
    nav: NavState,
    dead_reckoning: Vector3<f64>,
}

/// Runs the synthetic vehicle for `duration_s`; `tamper` may change or drop a DVL reading.
fn run(
    seed: u64,
    duration_s: f64,
    mut tamper: impl FnMut(f64, &mut Dvl) -> bool,
) -> (Vec<Sample>, Navigator) {
    let mut truth = Truth::new();
    let mut sensors = Sensors {
        rng: ChaCha8Rng::seed_from_u64(seed),
        noise: NOISE,
    };
    let cfg = NavigatorConfig {
        initial_position_ne_m: [truth.pos.x, truth.pos.y],
        ..Default::default()
    };
    let mut nav = Navigator::new(cfg).expect("default config is valid");
    let mut out = Vec::new();
    // Naive dead reckoning of the same DVL readings, for comparison.
    let mut dr = truth.pos;
    let mut dr_last: Option<(u64, Vector3<f64>)> = None;
    let mut yaw_meas = truth.rpy;
    let steps = (duration_s / (DT_NS as f64 * 1e-9)) as u64;
    for k in 0..steps {
        truth.step();
        if k % 5 == 0 {
            let a = sensors.ahrs(&truth);
            yaw_meas = [a.roll_rad, a.pitch_rad, a.yaw_rad];
            nav.on_ahrs(&a);
        }
        if k % 20 == 0 {
            let d = sensors.depth(&truth);
            nav.on_depth(&d);
            let mut dvl = sensors.dvl(&truth);
            let t_s = truth.t_ns as f64 * 1e-9;
            if tamper(t_s, &mut dvl) {
                nav.on_dvl(&dvl);
            }
            if dvl.velocity_valid == 1 && dvl.velocity_body_m_s.iter().all(|v| v.is_finite()) {
                let rot = Rotation3::from_euler_angles(yaw_meas[0], yaw_meas[1], yaw_meas[2]);
                if let Some((t0, v0)) = dr_last {
                    dr += v0 * ((truth.t_ns - t0) as f64 * 1e-9);
                }
                dr_last = Some((truth.t_ns, rot * Vector3::from(dvl.velocity_body_m_s)));
            }
        }
        nav.predict_to(truth.t_ns);
        if k % 100 == 0 {
            out.push(Sample {
                t_s: truth.t_ns as f64 * 1e-9,
                truth: truth.pos,
                nav: nav.state(),
                dead_reckoning: dr,
            });
        }
    }
    (out, nav)
}

fn horizontal_error(s: &Sample) -> f64 {
    let p = s.nav.position_ned_m;
    ((p[0] - s.truth.x).powi(2) + (p[1] - s.truth.y).powi(2)).sqrt()
}

fn dr_error(s: &Sample) -> f64 {
    ((s.dead_reckoning.x - s.truth.x).powi(2) + (s.dead_reckoning.y - s.truth.y).powi(2)).sqrt()
}

#[test]
fn error_stays_small_and_drifts_like_dead_reckoning() {
    for seed in [1, 2, 3] {
        let (samples, nav) = run(seed, 600.0, |_, _| true);
        assert!(nav.is_initialised());
        let last = samples.last().expect("samples");
        let mut dr_worst = 0.0f64;
        let mut ekf_worst = 0.0f64;
        for s in &samples {
            assert_eq!(s.nav.valid, 1, "valid from the first sample on");
            let e = horizontal_error(s);
            let ez = (s.nav.position_ned_m[2] - s.truth.z).abs();
            assert!(ez < 0.03, "seed {seed} t={:.0}: depth error {ez}", s.t_s);
            // The covariance is consistent with the error (4 sigma in the worse axis, plus
            // the discretisation of the 100 Hz truth by 5 Hz DVL readings).
            let sigma = s.nav.position_std_m[0].max(s.nav.position_std_m[1]);
            assert!(
                e < 4.0 * sigma * std::f64::consts::SQRT_2 + 0.03,
                "seed {seed} t={:.0}: error {e:.3} m vs std {sigma:.3} m",
                s.t_s
            );
            dr_worst = dr_worst.max(dr_error(s));
            ekf_worst = ekf_worst.max(e);
        }
        eprintln!(
            "seed {seed}: worst EKF {ekf_worst:.3} m, worst DR {dr_worst:.3} m, final std {:.3} m",
            last.nav.position_std_m[0]
        );
        // 600 s at ~0.3 m/s (180 m) with 1 cm/s DVL noise: decimetres at most.
        assert!(ekf_worst < 0.3, "seed {seed}: worst error {ekf_worst:.3} m");
        // Without absolute position fixes the filter is a dead reckoner: not better than
        // integrating the DVL by much, and not worse.
        assert!(
            ekf_worst < 1.5 * dr_worst + 0.03,
            "seed {seed}: EKF {ekf_worst:.3} m vs dead reckoning {dr_worst:.3} m"
        );
        // The horizontal uncertainty grows without bound (dead reckoning), depth does not.
        let early = &samples[30];
        assert!(last.nav.position_std_m[0] > 1.5 * early.nav.position_std_m[0]);
        assert!(last.nav.position_std_m[2] < 0.02);
        // Velocity is tracked, within the DVL noise (the filter follows the DVL closely:
        // its process noise must admit full-thrust accelerations).
        let v = last.nav.velocity_body_m_s;
        let (tv, _) = Truth::controls(last.t_s);
        assert!(
            (v[0] - tv.x).abs() < 3.5 * NOISE.dvl_m_s,
            "surge {} vs {}",
            v[0],
            tv.x
        );
    }
}

#[test]
fn altitude_is_passed_through() {
    let (samples, _) = run(4, 60.0, |_, _| true);
    let last = samples.last().expect("samples");
    assert_eq!(last.nav.altitude_valid, 1);
    let true_alt = 12.0 - last.truth.z;
    assert!((last.nav.altitude_m - true_alt).abs() < 0.05);
}

#[test]
fn dvl_outliers_are_gated_and_do_not_move_the_state() {
    let mut spikes = 0;
    let (with, nav) = run(5, 120.0, |t, d| {
        // 0.8 m/s in one 0.2 s DVL period: 4 m/s^2, three times what the thrusters can do
        // (a jump of ~0.3 m/s is a real full-thrust manoeuvre and must pass the gate).
        if t > 5.0 && (t as u64).is_multiple_of(10) && t.fract() < 0.15 {
            d.velocity_body_m_s[0] += 0.8;
            spikes += 1;
        }
        true
    });
    assert!(spikes >= 10);
    assert!(
        nav.counters().dvl_rejected >= spikes,
        "{:?} vs {spikes} spikes",
        nav.counters()
    );
    let (without, _) = run(5, 120.0, |_, _| true);
    let (a, b) = (with.last().expect("s"), without.last().expect("s"));
    let d = ((a.nav.position_ned_m[0] - b.nav.position_ned_m[0]).powi(2)
        + (a.nav.position_ned_m[1] - b.nav.position_ned_m[1]).powi(2))
    .sqrt();
    // Rejected spikes leave only the missing information of those readings.
    assert!(d < 0.02, "outliers moved the estimate by {d:.3} m");
}

#[test]
fn dropouts_are_bridged_by_the_constant_velocity_model() {
    // DVL bottom lock lost between 100 s and 130 s.
    let (samples, nav) = run(6, 200.0, |t, d| {
        if (100.0..130.0).contains(&t) {
            d.velocity_valid = 0;
        }
        true
    });
    assert!(nav.counters().dvl_rejected >= 140);
    let at = |t: f64| {
        samples
            .iter()
            .find(|s| s.t_s >= t)
            .expect("sample at that time")
    };
    let before = at(99.0);
    let during = at(129.0);
    // Uncertainty grows during the dropout ...
    assert!(during.nav.position_std_m[0] > 2.0 * before.nav.position_std_m[0]);
    // ... the estimate coasts on the last body velocity through a 180 deg turn (the surge
    // speed changes by ~0.05 m/s and the sway by ~0.04 m/s over the dropout: ~1 m at most)
    // and the filter takes the DVL back afterwards.
    assert!(
        horizontal_error(during) < 1.2,
        "{}",
        horizontal_error(during)
    );
    let after = at(140.0);
    let (tv, _) = Truth::controls(after.t_s);
    assert!((after.nav.velocity_body_m_s[0] - tv.x).abs() < 0.02);
    assert_eq!(after.nav.valid, 1);
}

#[test]
fn too_fast_dvl_readings_are_rejected() {
    let (_, nav) = run(7, 30.0, |t, d| {
        if (10.0..12.0).contains(&t) {
            d.velocity_body_m_s = [1.5, 0.0, 0.0];
        }
        true
    });
    assert!(nav.counters().dvl_rejected >= 9, "{:?}", nav.counters());
    let s = nav.state();
    assert!(s.velocity_body_m_s[0] < 0.5);
}

fn initialised_navigator() -> Navigator {
    let mut nav = Navigator::new(NavigatorConfig::default()).expect("config");
    let h = |ns| Header {
        step: 0,
        stamp_ns: ns,
        seq: 0,
    };
    nav.on_depth(&Depth {
        header: h(1_000_000),
        depth_m: 5.0,
        depth_std_m: 0.01,
    });
    nav.on_ahrs(&Ahrs {
        header: h(2_000_000),
        yaw_rad: 1.0,
        orientation_std_rad: [1e-3; 3],
        ..Default::default()
    });
    nav.on_dvl(&Dvl {
        header: h(3_000_000),
        velocity_body_m_s: [0.2, 0.0, 0.0],
        velocity_std_m_s: [0.01; 3],
        altitude_m: 2.0,
        beam_altitude_m: [0.0; 4],
        velocity_valid: 1,
        altitude_valid: 1,
    });
    nav
}

#[test]
fn initialisation_needs_depth_ahrs_and_dvl_in_any_order() {
    let h = |ns| Header {
        step: 0,
        stamp_ns: ns,
        seq: 0,
    };
    let mut nav = Navigator::new(NavigatorConfig::default()).expect("config");
    assert_eq!(nav.state().valid, 0);
    let dvl = Dvl {
        header: h(1),
        velocity_body_m_s: [0.2, 0.0, 0.0],
        velocity_valid: 1,
        ..Default::default()
    };
    assert_eq!(nav.on_dvl(&dvl), Outcome::Buffered);
    assert_eq!(nav.state().valid, 0);
    let ahrs = Ahrs {
        header: h(2),
        ..Default::default()
    };
    assert_eq!(nav.on_ahrs(&ahrs), Outcome::Buffered);
    assert_eq!(nav.state().valid, 0);
    // A DVL dropout does not count as a DVL reading.
    let mut nav2 = Navigator::new(NavigatorConfig::default()).expect("config");
    nav2.on_ahrs(&ahrs);
    nav2.on_depth(&Depth {
        header: h(3),
        depth_m: 4.0,
        depth_std_m: 0.01,
    });
    let dropout = Dvl {
        velocity_valid: 0,
        ..dvl
    };
    assert_eq!(nav2.on_dvl(&dropout), Outcome::Rejected(Rejection::Dropout));
    assert!(!nav2.is_initialised());
    assert_eq!(nav2.state().position_ned_m[2], 4.0);
    assert_eq!(
        nav.on_depth(&Depth {
            header: h(3),
            depth_m: 4.0,
            depth_std_m: 0.01,
        }),
        Outcome::Initialised
    );
    let s = nav.state();
    assert_eq!(s.valid, 1);
    assert_eq!(s.position_ned_m, [0.0, 0.0, 4.0]);
    assert_eq!(s.velocity_body_m_s, [0.2, 0.0, 0.0]);
}

#[test]
fn nan_and_infinite_inputs_never_reach_the_state() {
    let mut nav = initialised_navigator();
    nav.predict_to(100_000_000);
    let before = nav.state_vector().expect("initialised");
    let h = Header {
        step: 0,
        stamp_ns: 200_000_000,
        seq: 0,
    };
    let bad_dvl = [
        Dvl {
            header: h,
            velocity_body_m_s: [f64::NAN, 0.0, 0.0],
            velocity_valid: 1,
            ..Default::default()
        },
        Dvl {
            header: h,
            velocity_body_m_s: [0.2, 0.0, 0.0],
            velocity_std_m_s: [f64::INFINITY, 0.01, 0.01],
            velocity_valid: 1,
            ..Default::default()
        },
        Dvl {
            header: h,
            velocity_body_m_s: [0.2, 0.0, 0.0],
            altitude_m: f64::NAN,
            velocity_valid: 1,
            altitude_valid: 1,
            ..Default::default()
        },
    ];
    for d in &bad_dvl {
        assert_eq!(nav.on_dvl(d), Outcome::Rejected(Rejection::Invalid));
    }
    for depth in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
        let m = Depth {
            header: h,
            depth_m: depth,
            depth_std_m: 0.01,
        };
        assert_eq!(nav.on_depth(&m), Outcome::Rejected(Rejection::Invalid));
    }
    let m = Depth {
        header: h,
        depth_m: 5.0,
        depth_std_m: f64::NAN,
    };
    assert_eq!(nav.on_depth(&m), Outcome::Rejected(Rejection::Invalid));
    let a = Ahrs {
        header: h,
        yaw_rad: f64::NAN,
        ..Default::default()
    };
    assert_eq!(nav.on_ahrs(&a), Outcome::Rejected(Rejection::Invalid));
    // Rejected inputs did not even advance the filter.
    assert_eq!(nav.state_vector(), Some(before));
    let s = nav.state();
    assert!(s.orientation_rad.iter().all(|v| v.is_finite()));
    assert!((s.orientation_rad[2] - 1.0).abs() < 1e-12);
    // Extreme but finite values are handled without producing NaN either.
    let huge = Depth {
        header: h,
        depth_m: 1e300,
        depth_std_m: 1e-300,
    };
    nav.on_depth(&huge);
    nav.predict_to(u64::MAX / 2);
    let x = nav.state_vector().expect("initialised");
    assert!(x.iter().all(|v| v.is_finite()), "{x:?}");
    let c = nav.covariance().expect("initialised");
    assert!(c.iter().flatten().all(|v| v.is_finite()));
}

#[test]
fn depth_outliers_are_gated_and_a_persistent_offset_resets() {
    let mut nav = initialised_navigator();
    let limit = nav.config().reset_after_rejections;
    let mut t = 3_000_000u64;
    let mut next = |nav: &mut Navigator, depth_m: f64| {
        t += 200_000_000;
        // The DVL keeps the velocity known (as on the vehicle): without it the depth
        // uncertainty grows with the unobserved heave velocity and a 1 m step is plausible.
        nav.on_dvl(&Dvl {
            header: Header {
                step: 0,
                stamp_ns: t,
                seq: 0,
            },
            velocity_body_m_s: [0.2, 0.0, 0.0],
            velocity_std_m_s: [0.01; 3],
            altitude_m: 2.0,
            beam_altitude_m: [0.0; 4],
            velocity_valid: 1,
            altitude_valid: 1,
        });
        nav.on_depth(&Depth {
            header: Header {
                step: 0,
                stamp_ns: t,
                seq: 0,
            },
            depth_m,
            depth_std_m: 0.01,
        })
    };
    assert_eq!(next(&mut nav, 5.0), Outcome::Accepted);
    // One spike: gated.
    assert!(matches!(
        next(&mut nav, 7.0),
        Outcome::Rejected(Rejection::Gated { .. })
    ));
    assert!((nav.state().position_ned_m[2] - 5.0).abs() < 0.01);
    assert_eq!(next(&mut nav, 5.0), Outcome::Accepted);
    // A real step (e.g. the sensor was re-zeroed): rejected until the limit, then trusted.
    for _ in 1..limit {
        assert!(matches!(
            next(&mut nav, 6.0),
            Outcome::Rejected(Rejection::Gated { .. })
        ));
    }
    assert_eq!(next(&mut nav, 6.0), Outcome::Reset);
    assert!((nav.state().position_ned_m[2] - 6.0).abs() < 1e-9);
    assert_eq!(next(&mut nav, 6.0), Outcome::Accepted);
    assert_eq!(nav.counters().resets, 1);
}

#[test]
fn stale_measurements_are_dropped_and_small_lags_accepted() {
    let mut nav = initialised_navigator();
    nav.predict_to(2_000_000_000);
    let m = |ns| Depth {
        header: Header {
            step: 0,
            stamp_ns: ns,
            seq: 0,
        },
        depth_m: 5.0,
        depth_std_m: 0.01,
    };
    assert!(matches!(
        nav.on_depth(&m(1_000_000_000)),
        Outcome::Rejected(Rejection::Stale { .. })
    ));
    assert_eq!(nav.on_depth(&m(1_900_000_000)), Outcome::Accepted);
    assert_eq!(nav.time_ns(), Some(2_000_000_000));
}

#[test]
fn altitude_is_held_then_flagged_invalid() {
    let mut nav = initialised_navigator(); // depth 5, altitude 2 at 3 ms
    nav.predict_to(1_000_000_000);
    let s = nav.state();
    assert_eq!(s.altitude_valid, 1);
    assert!((s.altitude_m - 2.0).abs() < 1e-6);
    // Lost altitude but the vehicle keeps moving; the hold follows the depth estimate.
    nav.on_depth(&Depth {
        header: Header {
            step: 0,
            stamp_ns: 1_500_000_000,
            seq: 0,
        },
        depth_m: 5.03,
        depth_std_m: 0.001,
    });
    let s = nav.state();
    assert_eq!(s.altitude_valid, 1);
    assert!((s.altitude_m - (7.0 - s.position_ned_m[2])).abs() < 1e-9);
    assert!(s.altitude_m < 2.0);
    nav.predict_to(2_100_000_000);
    assert_eq!(nav.state().altitude_valid, 0);
    // A DVL without altitude keeps it invalid; a valid one brings it back.
    let mut d = Dvl {
        header: Header {
            step: 0,
            stamp_ns: 2_200_000_000,
            seq: 0,
        },
        velocity_body_m_s: [0.2, 0.0, 0.0],
        velocity_std_m_s: [0.01; 3],
        altitude_m: 0.0,
        beam_altitude_m: [0.0; 4],
        velocity_valid: 1,
        altitude_valid: 0,
    };
    nav.on_dvl(&d);
    assert_eq!(nav.state().altitude_valid, 0);
    d.header.stamp_ns = 2_400_000_000;
    d.altitude_m = 1.5;
    d.altitude_valid = 1;
    nav.on_dvl(&d);
    let s = nav.state();
    assert_eq!(s.altitude_valid, 1);
    assert!((s.altitude_m - 1.5).abs() < 1e-9);
}

#[test]
fn a_silent_ahrs_invalidates_the_estimate_until_it_returns() {
    let mut nav = initialised_navigator(); // AHRS at 2 ms
    nav.predict_to(900_000_000);
    assert_eq!(nav.state().valid, 1);
    nav.predict_to(1_100_000_000);
    assert_eq!(nav.state().valid, 0, "AHRS older than 1 s");
    assert!(nav.is_initialised(), "the filter keeps running");
    nav.on_ahrs(&Ahrs {
        header: Header {
            step: 0,
            stamp_ns: 1_200_000_000,
            seq: 0,
        },
        yaw_rad: 1.0,
        ..Default::default()
    });
    assert_eq!(nav.state().valid, 1);
}

#[test]
fn the_prediction_noise_does_not_depend_on_the_step() {
    // One prediction of 1 s and a hundred of 10 ms (the lockstep node) give the same
    // covariance: the process noise is a rate, not a per-call amount.
    let mut one = initialised_navigator();
    let mut many = initialised_navigator();
    let t0 = one.time_ns().expect("initialised");
    one.predict_to(t0 + 1_000_000_000);
    for k in 1..=100u64 {
        many.predict_to(t0 + k * 10_000_000);
    }
    let (a, b) = (
        one.covariance().expect("cov"),
        many.covariance().expect("cov"),
    );
    for i in 0..6 {
        for j in 0..6 {
            assert!(
                (a[i][j] - b[i][j]).abs() <= 1e-9 + 1e-6 * a[i][j].abs(),
                "P[{i}][{j}]: {} vs {}",
                a[i][j],
                b[i][j]
            );
        }
    }
    // Velocity variance grows by accel_noise^2 per second, from the first reading's
    // variance plus the bias prior (velocity = reading - bias).
    let q = one.config().accel_noise_m_s2[0].powi(2);
    let b2 = one.config().dvl_bias_std_m_s.powi(2);
    assert!((a[3][3] - (1e-4 + b2 + q)).abs() < 1e-6, "{}", a[3][3]);
}

#[test]
fn full_thrust_manoeuvres_pass_the_gate() {
    // Bang-bang surge and heave at the Girona 500's full thrust (2 x 100 N on ~147 kg:
    // 1.36 m/s^2) between +-0.35 m/s, as an oscillating saturated controller does; predicted
    // every 10 ms like the lockstep node. Every DVL and depth reading must be accepted.
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let noise = Normal::new(0.0, 0.01).expect("normal");
    let cfg = NavigatorConfig {
        initial_position_ne_m: [0.0, 0.0],
        ..Default::default()
    };
    let mut nav = Navigator::new(cfg).expect("config");
    let mut pos = Vector3::new(0.0, 0.0, 10.0);
    let mut vel = Vector3::<f64>::zeros();
    let a_max = 200.0 / 147.0;
    let h = |ns| Header {
        step: 0,
        stamp_ns: ns,
        seq: 0,
    };
    let mut worst_v = 0.0f64;
    let mut s = 1.0;
    for k in 0..6000u64 {
        let t_ns = k * DT_NS;
        if vel.x.abs() > 0.35 {
            s = -vel.x.signum();
        }
        let acc = Vector3::new(s * a_max, 0.0, -s * a_max);
        if k % 5 == 0 {
            nav.on_ahrs(&Ahrs {
                header: h(t_ns),
                orientation_std_rad: [1e-3; 3],
                ..Default::default()
            });
        }
        if k % 20 == 0 {
            nav.on_depth(&Depth {
                header: h(t_ns),
                depth_m: pos.z + noise.sample(&mut rng),
                depth_std_m: 0.01,
            });
            nav.on_dvl(&Dvl {
                header: h(t_ns),
                velocity_body_m_s: [
                    vel.x + noise.sample(&mut rng),
                    vel.y + noise.sample(&mut rng),
                    vel.z + noise.sample(&mut rng),
                ],
                velocity_std_m_s: [0.01; 3],
                altitude_m: 5.0,
                beam_altitude_m: [0.0; 4],
                velocity_valid: 1,
                altitude_valid: 1,
            });
            if let Some(x) = nav.state_vector() {
                worst_v = worst_v.max((x[3] - vel.x).abs()).max((x[5] - vel.z).abs());
            }
        }
        nav.predict_to(t_ns);
        let dt = DT_NS as f64 * 1e-9;
        pos += vel * dt + acc * (0.5 * dt * dt);
        vel += acc * dt;
    }
    let c = nav.counters();
    assert_eq!(c.dvl_rejected, 0, "{c:?}");
    assert_eq!(c.depth_rejected, 0, "{c:?}");
    assert_eq!(c.resets, 0, "{c:?}");
    // Right after an update the velocity is the DVL's, within its noise (1 cm/s; worst of
    // 600 readings) although it changed by 0.27 m/s since the previous one.
    assert!(worst_v < 0.06, "worst velocity error {worst_v:.3} m/s");
}

#[test]
fn a_link_under_two_dvl_beams_lowers_the_clearance_and_not_the_seabed_altitude() {
    let mut nav = initialised_navigator();
    // Both rear beams on an on-edge link (0.4 m off the seabed), the front ones on the seabed
    // 1.0 m below the vehicle origin: the DVL's mean is 0.8 m.
    nav.on_dvl(&Dvl {
        header: Header {
            step: 0,
            stamp_ns: 4_000_000,
            seq: 0,
        },
        velocity_body_m_s: [0.2, 0.0, 0.0],
        velocity_std_m_s: [0.01; 3],
        altitude_m: 0.8,
        beam_altitude_m: [1.0, 0.6, 0.6, 1.0],
        velocity_valid: 1,
        altitude_valid: 1,
    });
    nav.predict_to(5_000_000);
    let s = nav.state();
    assert_eq!(s.altitude_valid, 1);
    assert!(
        (s.altitude_m - 0.8).abs() < 0.01,
        "clearance {}",
        s.altitude_m
    );
    assert!(
        (s.seabed_altitude_m - 1.0).abs() < 0.01,
        "seabed {}",
        s.seabed_altitude_m
    );
}
