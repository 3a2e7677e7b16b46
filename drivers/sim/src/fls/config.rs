//! FLS configuration: sonar geometry (ARIS 3000-like), ray sampling, backscatter and noise.

use catena_aris::BeamTable;
use catena_bus::msg::Mounting;
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

use crate::noise::{check_range, NoiseConfig, RangeError};

/// Every out-of-range field of an [`FlsConfig`].
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("invalid FLS configuration: {}", .0.iter().map(|e| e.to_string()).collect::<Vec<_>>().join("; "))]
pub struct FlsConfigError(pub Vec<RangeError>);

/// How surfaces send sound back, and the receiver's range-dependent gain.
///
/// Backscatter of a surface with reflectivity `rho` and roughness `k` at incidence `beta`
/// (angle between the ray and the surface normal), per unit area and solid angle:
/// `sigma = rho * (k * cos^2(beta) + (1 - k) * specular_gain * exp(-beta^2 / (2 w^2)) / (2 pi w^2))`
/// with the lobe width `w = specular_lobe_rad * (1 + 4 k)`: a Lambertian part (Lambert's law,
/// `sin^2` of the grazing angle) and a specular lobe, narrow and bright for smooth steel,
/// wide and weak for rough mud.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct BackscatterConfig {
    /// System gain: image level, dB, of a return of unit linear intensity. Allowed -40..=120.
    pub gain_db: f64,
    /// Specular lobe half-width of a perfectly smooth surface, rad. Allowed 0.01..=0.5.
    pub specular_lobe_rad: f64,
    /// Scale of the specular lobe. Allowed 0..=10.
    pub specular_gain: f64,
    /// One-way absorption of sound in water, dB/m (3 MHz: ~0.2 fresh water, ~0.8 sea water).
    /// Allowed 0..=5.
    pub absorption_db_per_m: f64,
    /// Time-varied gain: `tvg_db_per_decade * log10(r / 1 m) + 2 * tvg_absorption_db_per_m * r`
    /// dB is added at range r. Allowed 0..=40 and 0..=5.
    pub tvg_db_per_decade: f64,
    pub tvg_absorption_db_per_m: f64,
    /// Range resolution (pulse length), m: the range profile of every beam is smoothed by a
    /// Gaussian of this full width at half maximum. Allowed 0..=0.5.
    pub range_resolution_m: f64,
}

impl Default for BackscatterConfig {
    fn default() -> Self {
        BackscatterConfig {
            gain_db: 74.0,
            specular_lobe_rad: 0.06,
            specular_gain: 2.0,
            absorption_db_per_m: 0.5,
            tvg_db_per_decade: 20.0,
            tvg_absorption_db_per_m: 0.5,
            range_resolution_m: 0.005,
        }
    }
}

/// Configuration of the simulated forward-looking imaging sonar (ARIS Explorer 3000-like).
///
/// Sonar frame: x boresight, y starboard, z down. A ray at bearing `brg` (+ starboard) and
/// elevation `el` (+ below the boresight) has direction
/// `(cos el cos brg, cos el sin brg, sin el)`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FlsConfig {
    /// Beam-angle table (real ARIS per-beam angles): `aris3000_128` (default),
    /// `aris3000_64`, `aris_telephoto_48`.
    pub beams: BeamTable,
    /// Full elevation aperture at -3 dB (two-way), rad. ARIS 3000: 14 deg. Allowed 1..=30 deg.
    pub elevation_aperture_rad: f64,
    /// Range window (slant range), m. Allowed 0.5 <= start < end <= 20.
    pub range_start_m: f64,
    pub range_end_m: f64,
    /// Samples per beam. Allowed 200..=4000 (ARIS).
    pub num_samples: usize,
    /// Frames per second. Allowed 1..=15 (ARIS).
    pub fps: f64,
    /// Sonar origin in the vehicle body frame, m. The default is an assumed placement at the
    /// front of the Girona 500 payload bay (no public source); worlds set their own.
    pub mounting_position_body_m: [f64; 3],
    /// Mounting (roll, tilt, yaw) relative to the body, rad; tilt > 0 looks DOWN (the bus
    /// `Mounting` convention), allowed 0..=90 deg; roll and yaw -180..=180 deg.
    /// Body->sonar rotation: `Rz(yaw) * Ry(-tilt) * Rx(roll)` (see [`FlsConfig::sonar_pose_world`]).
    pub mounting_orientation_rad: [f64; 3],
    /// Rays across the elevation fan of each beam (covering 1.8 x the aperture). Allowed 16..=1024.
    pub elevation_rays: usize,
    /// Rays across the width of each beam. Allowed 1..=8.
    pub azimuth_subrays: usize,
    pub backscatter: BackscatterConfig,
    pub noise: NoiseConfig,
}

impl Default for FlsConfig {
    fn default() -> Self {
        FlsConfig {
            beams: BeamTable::Aris3000_128,
            elevation_aperture_rad: 14f64.to_radians(),
            range_start_m: 1.0,
            range_end_m: 3.5,
            num_samples: 500,
            fps: 8.0,
            mounting_position_body_m: [0.6, 0.0, 0.3],
            mounting_orientation_rad: [0.0, 15f64.to_radians(), 0.0],
            elevation_rays: 144,
            azimuth_subrays: 2,
            backscatter: BackscatterConfig::default(),
            noise: NoiseConfig::default(),
        }
    }
}

impl FlsConfig {
    /// Checks every field; the error lists each bad field with its value and allowed range.
    pub fn validate(&self) -> Result<(), FlsConfigError> {
        let mut e = Vec::new();
        let deg = std::f64::consts::PI / 180.0;
        check_range(
            &mut e,
            "fls.",
            "elevation_aperture_rad",
            self.elevation_aperture_rad,
            deg,
            30.0 * deg,
            " rad (1..=30 deg)",
        );
        check_range(
            &mut e,
            "fls.",
            "range_start_m",
            self.range_start_m,
            0.5,
            20.0,
            " m",
        );
        check_range(
            &mut e,
            "fls.",
            "range_end_m",
            self.range_end_m,
            0.5,
            20.0,
            " m",
        );
        if self.range_start_m.is_finite()
            && self.range_end_m.is_finite()
            && self.range_start_m >= self.range_end_m
        {
            e.push(RangeError {
                field: "fls.range_end_m".into(),
                value: format!("{}", self.range_end_m),
                allowed: format!(
                    "greater than range_start_m = {} (window inside 0.5..=20 m)",
                    self.range_start_m
                ),
            });
        }
        if !(200..=4000).contains(&self.num_samples) {
            e.push(RangeError {
                field: "fls.num_samples".into(),
                value: self.num_samples.to_string(),
                allowed: "200..=4000".into(),
            });
        }
        check_range(&mut e, "fls.", "fps", self.fps, 1.0, 15.0, " frames/s");
        for (i, v) in self.mounting_position_body_m.iter().enumerate() {
            check_range(
                &mut e,
                "fls.",
                &format!("mounting_position_body_m[{i}]"),
                *v,
                -5.0,
                5.0,
                " m",
            );
        }
        let [roll, tilt, yaw] = self.mounting_orientation_rad;
        check_range(
            &mut e,
            "fls.",
            "mounting_orientation_rad[0] (roll)",
            roll,
            -180.0 * deg,
            180.0 * deg,
            " rad (-180..=180 deg)",
        );
        check_range(
            &mut e,
            "fls.",
            "mounting_orientation_rad[1] (tilt)",
            tilt,
            0.0,
            90.0 * deg,
            " rad (0..=90 deg)",
        );
        check_range(
            &mut e,
            "fls.",
            "mounting_orientation_rad[2] (yaw)",
            yaw,
            -180.0 * deg,
            180.0 * deg,
            " rad (-180..=180 deg)",
        );
        if !(16..=1024).contains(&self.elevation_rays) {
            e.push(RangeError {
                field: "fls.elevation_rays".into(),
                value: self.elevation_rays.to_string(),
                allowed: "16..=1024".into(),
            });
        }
        if !(1..=8).contains(&self.azimuth_subrays) {
            e.push(RangeError {
                field: "fls.azimuth_subrays".into(),
                value: self.azimuth_subrays.to_string(),
                allowed: "1..=8".into(),
            });
        }
        let b = &self.backscatter;
        let p = "fls.backscatter.";
        check_range(&mut e, p, "gain_db", b.gain_db, -40.0, 120.0, " dB");
        check_range(
            &mut e,
            p,
            "specular_lobe_rad",
            b.specular_lobe_rad,
            0.01,
            0.5,
            " rad",
        );
        check_range(&mut e, p, "specular_gain", b.specular_gain, 0.0, 10.0, "");
        check_range(
            &mut e,
            p,
            "absorption_db_per_m",
            b.absorption_db_per_m,
            0.0,
            5.0,
            " dB/m",
        );
        check_range(
            &mut e,
            p,
            "tvg_db_per_decade",
            b.tvg_db_per_decade,
            0.0,
            40.0,
            " dB",
        );
        check_range(
            &mut e,
            p,
            "tvg_absorption_db_per_m",
            b.tvg_absorption_db_per_m,
            0.0,
            5.0,
            " dB/m",
        );
        check_range(
            &mut e,
            p,
            "range_resolution_m",
            b.range_resolution_m,
            0.0,
            0.5,
            " m",
        );
        e.extend(self.noise.check("fls.noise."));
        if e.is_empty() {
            Ok(())
        } else {
            Err(FlsConfigError(e))
        }
    }

    pub fn num_beams(&self) -> usize {
        self.beams.num_beams()
    }

    /// Bearing of every beam centre, bus order (beam 0 = right-most), + starboard, rad.
    pub fn beam_bearing_rad(&self) -> Vec<f64> {
        self.beams.bearing_rad()
    }

    /// Tilt below the horizontal, rad (> 0 looks down).
    pub fn tilt_rad(&self) -> f64 {
        self.mounting_orientation_rad[1]
    }

    /// Size of one range sample, m.
    pub fn sample_len_m(&self) -> f64 {
        (self.range_end_m - self.range_start_m) / self.num_samples as f64
    }

    /// The mounting as the bus carries it (pitch = tilt, + down).
    pub fn mounting(&self) -> Mounting {
        Mounting {
            position_body_m: self.mounting_position_body_m,
            orientation_rad: self.mounting_orientation_rad,
        }
    }

    /// Body -> sonar transform: `Rz(yaw) * Ry(-tilt) * Rx(roll)` and the mounting offset.
    /// (A rotation of +p about the body y axis raises the x axis in a z-down frame, hence
    /// the minus: a positive tilt looks down.)
    pub fn mounting_isometry(&self) -> Isometry3<f64> {
        let [roll, tilt, yaw] = self.mounting_orientation_rad;
        Isometry3::from_parts(
            Translation3::from(Vector3::from(self.mounting_position_body_m)),
            UnitQuaternion::from_euler_angles(roll, -tilt, yaw),
        )
    }

    /// Sonar pose in the world (sonar -> world) from the vehicle pose (body -> world NED).
    pub fn sonar_pose_world(&self, vehicle_pose_world: &Isometry3<f64>) -> Isometry3<f64> {
        vehicle_pose_world * self.mounting_isometry()
    }
}
