//! Imagenex DeltaT-like multibeam: a fan of beams in the sonar's x-y plane, first strong
//! return per beam.
//!
//! Figures (notes, paper section 4.1/4.2.2): 480 beams over 120 deg, beam width 0.25 deg,
//! 10 Hz, range setting 10 m (tank) or 20 m (harbour). Each beam is cast as a few rays across
//! its vertical (out-of-fan) beam width (DeltaT: ~3 deg) and the nearest hit above the
//! detection threshold is reported. Intensity = reflectivity x incidence term x Rayleigh
//! speckle x spreading loss; range noise is Gaussian. Occasional spurious returns (particles,
//! bubbles) appear at random ranges.
//!
//! Sonar frame: x along the fan centre, y to starboard, z down; beam angle 0 = x, positive to
//! starboard. The mounting (body frame) is configurable; the default looks forward in the
//! body's horizontal plane, which is what the vertical-chain scenario needs.

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

use catena_bus::msg::{Header, Mounting, MultibeamBeam, MultibeamScan, MB_MAX_BEAMS};

use crate::scene::Scene;
use crate::sensors::Schedule;

/// Multibeam settings.
#[derive(Debug, Clone, PartialEq)]
pub struct MultibeamConfig {
    pub enabled: bool,
    pub num_beams: usize,
    /// Full swath, rad.
    pub swath_rad: f64,
    pub rate_hz: f64,
    /// Range setting, m.
    pub max_range_m: f64,
    /// Returns nearer than this are blanked, m.
    pub min_range_m: f64,
    /// In-fan beam width, rad (sampled by `rays_per_beam_in_fan` rays).
    pub beam_width_rad: f64,
    /// Out-of-fan (vertical) beam width, rad.
    pub vertical_beam_width_rad: f64,
    /// Rays per beam across the vertical beam width (1 = a single ray in the fan plane).
    pub rays_across: usize,
    /// Gaussian range noise, m (plus `range_noise_fraction` x range).
    pub range_noise_m: f64,
    pub range_noise_fraction: f64,
    /// Returns weaker than this (0..1) are not reported.
    pub detection_threshold: f64,
    /// Probability per beam and scan of a spurious return at a random range.
    pub spurious_probability: f64,
    pub mounting: Mounting,
}

impl Default for MultibeamConfig {
    fn default() -> Self {
        MultibeamConfig {
            enabled: true,
            num_beams: 480,
            swath_rad: 120f64.to_radians(),
            rate_hz: 10.0,
            max_range_m: 20.0,
            min_range_m: 0.3,
            beam_width_rad: 0.25f64.to_radians(),
            vertical_beam_width_rad: 3f64.to_radians(),
            rays_across: 3,
            range_noise_m: 0.02,
            range_noise_fraction: 0.002,
            detection_threshold: 0.02,
            spurious_probability: 0.002,
            mounting: Mounting {
                position_body_m: [0.55, 0.0, -0.25],
                orientation_rad: [0.0, 0.0, 0.0],
            },
        }
    }
}

impl MultibeamConfig {
    /// Beam `i`'s angle in the fan, rad (evenly spaced, beam 0 the port-most).
    pub fn beam_angle_rad(&self, i: usize) -> f64 {
        let n = self.num_beams.max(1);
        if n == 1 {
            return 0.0;
        }
        -self.swath_rad / 2.0 + self.swath_rad * i as f64 / (n - 1) as f64
    }
}

/// Pose of a sensor in the world from the vehicle pose and its mounting.
///
/// Mounting convention (shared with the FLS, `catena_bus::msg::Mounting`): body-to-sensor
/// rotation Rz(yaw) Ry(-pitch) Rx(roll), so a *positive pitch tilts the sensor down*.
pub fn sensor_pose(vehicle_world: &Isometry3<f64>, mounting: &Mounting) -> Isometry3<f64> {
    let [r, p, y] = mounting.orientation_rad;
    let q = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), y)
        * UnitQuaternion::from_axis_angle(&Vector3::y_axis(), -p)
        * UnitQuaternion::from_axis_angle(&Vector3::x_axis(), r);
    let m = Isometry3::from_parts(
        Translation3::from(Vector3::from(mounting.position_body_m)),
        q,
    );
    vehicle_world * m
}

/// The multibeam model.
pub struct Multibeam {
    pub config: MultibeamConfig,
    rng: ChaCha8Rng,
    schedule: Schedule,
    scan_index: u64,
    /// Unit ray directions in the sonar frame, `rays_across` per beam.
    dirs: Vec<Vector3<f64>>,
}

impl Multibeam {
    pub fn new(config: MultibeamConfig, rng: ChaCha8Rng) -> Multibeam {
        let n = config.num_beams.min(MB_MAX_BEAMS);
        let k = config.rays_across.max(1);
        let mut dirs = Vec::with_capacity(n * k);
        for i in 0..n {
            let a = config.beam_angle_rad(i);
            for j in 0..k {
                let e = if k == 1 {
                    0.0
                } else {
                    -config.vertical_beam_width_rad / 2.0
                        + config.vertical_beam_width_rad * j as f64 / (k - 1) as f64
                };
                dirs.push(Vector3::new(a.cos() * e.cos(), a.sin() * e.cos(), e.sin()));
            }
        }
        let schedule = Schedule::new(config.rate_hz);
        Multibeam {
            config,
            rng,
            schedule,
            scan_index: 0,
            dirs,
        }
    }

    /// `true` (once) when a scan is due at `t_s`; then call [`Multibeam::scan`].
    pub fn schedule_due(&mut self, t_s: f64) -> bool {
        self.schedule.due(t_s)
    }

    /// A scan if one is due at `t_s`. `vehicle_world` is the true vehicle pose.
    pub fn sample(
        &mut self,
        t_s: f64,
        vehicle_world: &Isometry3<f64>,
        scene: &Scene,
    ) -> Option<Box<MultibeamScan>> {
        if !self.config.enabled || !self.schedule.due(t_s) {
            return None;
        }
        Some(self.scan(t_s, vehicle_world, scene))
    }

    /// One scan now.
    pub fn scan(
        &mut self,
        t_s: f64,
        vehicle_world: &Isometry3<f64>,
        scene: &Scene,
    ) -> Box<MultibeamScan> {
        let c = &self.config;
        let pose = sensor_pose(vehicle_world, &c.mounting);
        let origin = pose.translation.vector;
        // Only what can be inside the fan's slab and range is worth casting against.
        let local = cull_to_fan(
            scene,
            &origin,
            &(pose.rotation * Vector3::z()),
            c.max_range_m,
            c.vertical_beam_width_rad / 2.0,
        );
        let scene = &local;
        let n = c.num_beams.min(MB_MAX_BEAMS);
        let k = c.rays_across.max(1);
        let mut scan = Box::new(MultibeamScan {
            header: Header {
                step: 0,
                stamp_ns: (t_s.max(0.0) * 1e9).round() as u64,
                seq: 0,
            },
            scan_index: self.scan_index,
            num_beams: n as u32,
            max_range_m: c.max_range_m as f32,
            mounting: c.mounting,
            ..Default::default()
        });
        self.scan_index += 1;
        for i in 0..n {
            let mut best: Option<(f64, f64)> = None; // (range, intensity)
            for j in 0..k {
                let d = pose.rotation * self.dirs[i * k + j];
                if let Some(hit) = scene.intersect(&origin, &d, c.max_range_m) {
                    if hit.t < c.min_range_m {
                        continue;
                    }
                    let cos_inc = hit.normal.dot(&-d).abs();
                    // Rough surfaces scatter back even at grazing incidence; smooth ones
                    // mostly when hit square on.
                    let incidence =
                        hit.roughness * cos_inc + (1.0 - hit.roughness) * cos_inc.powi(8);
                    let speckle = rayleigh(&mut self.rng);
                    let spreading = 1.0 / (1.0 + (hit.t / c.max_range_m).powi(2));
                    let intensity = (hit.reflectivity * incidence * speckle * spreading).min(1.0);
                    if intensity >= c.detection_threshold && best.is_none_or(|b| hit.t < b.0) {
                        best = Some((hit.t, intensity));
                    }
                }
            }
            let angle = c.beam_angle_rad(i) as f32;
            let mut beam = MultibeamBeam {
                angle_rad: angle,
                range_m: 0.0,
                intensity: 0.0,
            };
            if let Some((t, inten)) = best {
                let z: f64 = StandardNormal.sample(&mut self.rng);
                let r = t + z * (c.range_noise_m + c.range_noise_fraction * t);
                if r > c.min_range_m && r < c.max_range_m {
                    beam.range_m = r as f32;
                    beam.intensity = inten as f32;
                }
            }
            if self.rng.gen::<f64>() < c.spurious_probability {
                let r = self.rng.gen_range(c.min_range_m..c.max_range_m);
                if beam.range_m == 0.0 || (r as f32) < beam.range_m {
                    beam.range_m = r as f32;
                    beam.intensity = self.rng.gen_range(0.02..0.2);
                }
            }
            scan.beams[i] = beam;
        }
        scan
    }
}

/// The part of `scene` whose bounding spheres reach into the slab `|normal . (p - origin)| <=
/// max_range sin(half_thickness)` and the sphere of radius `max_range` around `origin`.
pub fn cull_to_fan(
    scene: &Scene,
    origin: &Vector3<f64>,
    normal: &Vector3<f64>,
    max_range_m: f64,
    half_thickness_rad: f64,
) -> Scene {
    let slab = max_range_m * half_thickness_rad.sin().abs();
    let keep = |c: &Vector3<f64>, r: f64| {
        let d = c - origin;
        d.dot(normal).abs() <= slab + r && d.norm() <= max_range_m + r
    };
    Scene {
        seabed: scene.seabed.clone(),
        links: scene
            .links
            .iter()
            .filter(|l| {
                keep(
                    &l.center_ned_m,
                    0.5 * l.outer_length_m + l.growth_m.max(0.0),
                )
            })
            .cloned()
            .collect(),
        objects: scene
            .objects
            .iter()
            .filter(|o| {
                let (c, r) = o.shape.bounding_sphere();
                keep(&c, r)
            })
            .cloned()
            .collect(),
    }
}

/// A unit-mean Rayleigh amplitude.
fn rayleigh(rng: &mut ChaCha8Rng) -> f64 {
    // Rayleigh with sigma s has mean s sqrt(pi/2): sigma = sqrt(2/pi) for unit mean.
    let u: f64 = rng.gen_range(1e-12..1.0);
    (2.0 / std::f64::consts::PI).sqrt() * (-2.0 * u.ln()).sqrt()
}
