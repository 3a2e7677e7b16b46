//! Navigation sensors: DVL (with altitude from its beams), AHRS and pressure depth.
//!
//! Each sensor is a model with its own seeded RNG stream; it produces the raw bus messages a
//! real driver would (no filtering: the vehicle's navigator fuses them). Noise figures from
//! `../shared/notes/vehicle-and-sensors.md` (public Girona 500 simulators: DVL 0.0015-0.02 m/s,
//! depth 0.01 m, AHRS 1e-4 rad + a slow yaw drift); rates from the same notes (DVL and depth
//! 5 Hz, AHRS 20 Hz). Time is simulated time in seconds; `stamp_ns` is set from it.

use nalgebra::{Rotation3, Vector3};
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use serde::Serialize;

use catena_bus::msg::{Ahrs, Depth, Dvl, Header};

use crate::scene::Scene;
use crate::vehicle::{wrap_pi, VehicleState};

fn gauss(rng: &mut ChaCha8Rng, std: f64) -> f64 {
    let z: f64 = StandardNormal.sample(rng);
    z * std
}

fn header_at(t_s: f64) -> Header {
    Header {
        step: 0,
        stamp_ns: (t_s.max(0.0) * 1e9).round() as u64,
        seq: 0,
    }
}

/// A fixed-rate schedule that stays exact over long runs (no float accumulation).
#[derive(Debug, Clone)]
pub struct Schedule {
    period_s: f64,
    count: u64,
}

impl Schedule {
    pub fn new(rate_hz: f64) -> Schedule {
        Schedule {
            period_s: 1.0 / rate_hz.max(1e-6),
            count: 0,
        }
    }

    /// `true` (once) when time `t_s` has reached the next sample time; the first sample is at 0.
    pub fn due(&mut self, t_s: f64) -> bool {
        let next = self.count as f64 * self.period_s;
        if t_s + 1e-9 >= next {
            // Skip missed samples if the caller stepped over several periods.
            self.count = ((t_s + 1e-9) / self.period_s).floor() as u64 + 1;
            true
        } else {
            false
        }
    }

    pub fn period_s(&self) -> f64 {
        self.period_s
    }
}

/// DVL model settings.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct DvlConfig {
    pub rate_hz: f64,
    /// White noise on each velocity axis, m/s.
    pub velocity_noise_m_s: f64,
    /// Standard deviation of the constant per-run bias drawn on each axis, m/s.
    pub bias_std_m_s: f64,
    /// Probability that a ping has no bottom lock.
    pub dropout_probability: f64,
    /// Bottom-lock range of the beams (RDI Explorer: ~80 m), m.
    pub max_range_m: f64,
    /// Below this altitude the DVL loses lock (blanking), m.
    pub min_altitude_m: f64,
    /// Noise on each beam range, m.
    pub range_noise_m: f64,
    /// Janus beam angle from the vertical, rad (RDI Explorer: 30 deg).
    pub beam_angle_rad: f64,
    /// DVL position in the body frame, m.
    pub position_body_m: [f64; 3],
}

impl Default for DvlConfig {
    fn default() -> Self {
        DvlConfig {
            rate_hz: 5.0,
            velocity_noise_m_s: 0.01,
            bias_std_m_s: 0.003,
            dropout_probability: 0.02,
            max_range_m: 80.0,
            min_altitude_m: 0.3,
            range_noise_m: 0.01,
            beam_angle_rad: 30f64.to_radians(),
            position_body_m: [0.0, 0.0, 0.4],
        }
    }
}

/// AHRS model settings.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct AhrsConfig {
    pub rate_hz: f64,
    /// White noise on roll and pitch, rad.
    pub roll_pitch_noise_rad: f64,
    /// White noise on yaw, rad.
    pub yaw_noise_rad: f64,
    /// Slow yaw drift: constant rate drawn per run with this standard deviation, rad/s.
    pub yaw_drift_std_rad_s: f64,
    /// Random walk of the yaw error, rad/sqrt(s).
    pub yaw_random_walk_rad_sqrt_s: f64,
    /// White noise on the angular rates, rad/s.
    pub rate_noise_rad_s: f64,
}

impl Default for AhrsConfig {
    fn default() -> Self {
        AhrsConfig {
            rate_hz: 20.0,
            roll_pitch_noise_rad: 1e-3,
            yaw_noise_rad: 1e-3,
            yaw_drift_std_rad_s: 3e-5,
            yaw_random_walk_rad_sqrt_s: 2e-4,
            rate_noise_rad_s: 2e-3,
        }
    }
}

/// Pressure depth sensor settings.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct DepthConfig {
    pub rate_hz: f64,
    pub noise_m: f64,
}

impl Default for DepthConfig {
    fn default() -> Self {
        DepthConfig {
            rate_hz: 5.0,
            noise_m: 0.01,
        }
    }
}

/// The DVL: bottom velocity in the body frame at the vehicle origin (the lever arm is
/// compensated, as drivers do) and the altitude of the vehicle origin above the seabed,
/// from the four Janus beams cast into the scene (so rocks and the chain shorten them).
pub struct DvlSensor {
    pub config: DvlConfig,
    rng: ChaCha8Rng,
    bias: [f64; 3],
    schedule: Schedule,
}

impl DvlSensor {
    pub fn new(config: DvlConfig, mut rng: ChaCha8Rng) -> DvlSensor {
        let bias = [
            gauss(&mut rng, config.bias_std_m_s),
            gauss(&mut rng, config.bias_std_m_s),
            gauss(&mut rng, config.bias_std_m_s),
        ];
        let schedule = Schedule::new(config.rate_hz);
        DvlSensor {
            config,
            rng,
            bias,
            schedule,
        }
    }

    /// The constant velocity bias of this run, m/s (ground truth for evaluation).
    pub fn bias_m_s(&self) -> [f64; 3] {
        self.bias
    }

    /// `true` (once) when a reading is due at `t_s`; then call [`DvlSensor::measure`].
    pub fn schedule_due(&mut self, t_s: f64) -> bool {
        self.schedule.due(t_s)
    }

    /// A reading if one is due at `t_s`.
    pub fn sample(&mut self, t_s: f64, truth: &VehicleState, scene: &Scene) -> Option<Dvl> {
        if !self.schedule.due(t_s) {
            return None;
        }
        Some(self.measure(t_s, truth, scene))
    }

    /// One reading now, regardless of the schedule.
    pub fn measure(&mut self, t_s: f64, truth: &VehicleState, scene: &Scene) -> Dvl {
        let c = &self.config;
        let rot = truth.rotation();
        let origin = Vector3::from(truth.position_ned_m) + rot * Vector3::from(c.position_body_m);
        let (sa, ca) = c.beam_angle_rad.sin_cos();
        // Altitude of the vehicle origin: the DVL sits `position_body_m` below it.
        let below = (rot * Vector3::from(c.position_body_m)).z;
        let mut beams = [0.0; 4];
        let mut hits = 0usize;
        let mut alt_sum = 0.0;
        for (k, beam) in beams.iter_mut().enumerate() {
            let az = std::f64::consts::FRAC_PI_4 + k as f64 * std::f64::consts::FRAC_PI_2;
            let dir_body = Vector3::new(sa * az.cos(), sa * az.sin(), ca);
            let dir = rot * dir_body;
            if let Some(hit) = scene.intersect(&origin, &dir, c.max_range_m) {
                let r = hit.t + gauss(&mut self.rng, c.range_noise_m);
                *beam = (r * dir.z + below).max(f64::MIN_POSITIVE);
                alt_sum += r * dir.z;
                hits += 1;
            }
        }
        let dropout = self.rng.gen::<f64>() < c.dropout_probability;
        let mut msg = Dvl {
            header: header_at(t_s),
            velocity_std_m_s: [c.velocity_noise_m_s; 3],
            ..Default::default()
        };
        if hits >= 3 {
            let alt_dvl = alt_sum / hits as f64;
            msg.altitude_m = alt_dvl + below;
            msg.beam_altitude_m = beams;
            msg.altitude_valid = 1;
            if !dropout && alt_dvl >= c.min_altitude_m {
                let v = truth.velocity_body_m_s;
                for ((out, v), b) in msg.velocity_body_m_s.iter_mut().zip(v).zip(self.bias) {
                    *out = v + b + gauss(&mut self.rng, c.velocity_noise_m_s);
                }
                msg.velocity_valid = 1;
            }
        }
        msg
    }
}

/// The AHRS: roll, pitch, yaw (with a slow drift) and body rates.
pub struct AhrsSensor {
    pub config: AhrsConfig,
    rng: ChaCha8Rng,
    drift_rate_rad_s: f64,
    walk_rad: f64,
    last_t_s: Option<f64>,
    schedule: Schedule,
}

impl AhrsSensor {
    pub fn new(config: AhrsConfig, mut rng: ChaCha8Rng) -> AhrsSensor {
        let drift_rate_rad_s = gauss(&mut rng, config.yaw_drift_std_rad_s);
        let schedule = Schedule::new(config.rate_hz);
        AhrsSensor {
            config,
            rng,
            drift_rate_rad_s,
            walk_rad: 0.0,
            last_t_s: None,
            schedule,
        }
    }

    /// Current yaw error (drift + random walk, without the white noise), rad.
    pub fn yaw_error_rad(&self, t_s: f64) -> f64 {
        self.drift_rate_rad_s * t_s + self.walk_rad
    }

    pub fn sample(&mut self, t_s: f64, truth: &VehicleState) -> Option<Ahrs> {
        if !self.schedule.due(t_s) {
            return None;
        }
        let c = &self.config;
        let dt = self.last_t_s.map_or(0.0, |l| (t_s - l).max(0.0));
        self.last_t_s = Some(t_s);
        self.walk_rad += gauss(&mut self.rng, c.yaw_random_walk_rad_sqrt_s * dt.sqrt());
        let [r, p, y] = truth.orientation_rad;
        let yaw_err = self.yaw_error_rad(t_s);
        let roll_n = gauss(&mut self.rng, c.roll_pitch_noise_rad);
        let pitch_n = gauss(&mut self.rng, c.roll_pitch_noise_rad);
        let yaw_n = gauss(&mut self.rng, c.yaw_noise_rad);
        let mut rate = truth.rate_body_rad_s;
        for v in rate.iter_mut() {
            *v += gauss(&mut self.rng, c.rate_noise_rad_s);
        }
        Some(Ahrs {
            header: header_at(t_s),
            roll_rad: r + roll_n,
            pitch_rad: p + pitch_n,
            yaw_rad: wrap_pi(y + yaw_err + yaw_n),
            rate_body_rad_s: rate,
            orientation_std_rad: [
                c.roll_pitch_noise_rad,
                c.roll_pitch_noise_rad,
                c.yaw_noise_rad,
            ],
        })
    }
}

/// Pressure depth of the vehicle origin.
pub struct DepthSensor {
    pub config: DepthConfig,
    rng: ChaCha8Rng,
    schedule: Schedule,
}

impl DepthSensor {
    pub fn new(config: DepthConfig, rng: ChaCha8Rng) -> DepthSensor {
        let schedule = Schedule::new(config.rate_hz);
        DepthSensor {
            config,
            rng,
            schedule,
        }
    }

    pub fn sample(&mut self, t_s: f64, truth: &VehicleState) -> Option<Depth> {
        if !self.schedule.due(t_s) {
            return None;
        }
        let z = truth.position_ned_m[2] + gauss(&mut self.rng, self.config.noise_m);
        Some(Depth {
            header: header_at(t_s),
            depth_m: z.max(0.0),
            depth_std_m: self.config.noise_m,
        })
    }
}

/// Rotation of a sensor mounted with (roll, pitch, yaw) on the body.
pub fn mounting_rotation(orientation_rad: [f64; 3]) -> Rotation3<f64> {
    Rotation3::from_euler_angles(orientation_rad[0], orientation_rad[1], orientation_rad[2])
}
