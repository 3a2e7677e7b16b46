//! Every controller parameter, in one YAML document (`--param config=FILE`).
//!
//! Defaults are the Girona 500 / COLA2 figures of `../shared/notes/vehicle-and-sensors.md`
//! (cited per field). Frames: body x forward, y starboard, z down; world NED. SI units.
//! The four controlled degrees of freedom are always ordered surge (x / u / X), sway
//! (y / v / Y), heave (z / w / Z), yaw (psi / r / N).
//!
//! A file may give any subset of the fields: the rest keep their defaults. Unknown fields are
//! an error (a misspelt gain must not be silently ignored).

use std::path::Path;

use catena_bus::msg::{Mounting, NUM_THRUSTERS};
use serde::{Deserialize, Serialize};

use crate::error::ConfigError;

/// A value per controlled DOF, ordered surge, sway, heave, yaw.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PerDof<T> {
    pub surge: T,
    pub sway: T,
    pub heave: T,
    pub yaw: T,
}

impl<T: Copy> PerDof<T> {
    /// The four values in DOF order.
    pub fn to_array(&self) -> [T; 4] {
        [self.surge, self.sway, self.heave, self.yaw]
    }
}

/// Gains of one PID in ideal (ISA) form:
/// `u = kp * (e + (1/ti) * integral(e) - td * d(measurement)/dt) + feedforward`, saturated to
/// `[-output_limit, output_limit]`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PidGains {
    /// Proportional gain, output units per error unit.
    pub kp: f64,
    /// Integral time, s; 0 disables the integral action.
    pub ti_s: f64,
    /// Derivative time, s (derivative acts on the measurement, not the error).
    pub td_s: f64,
    /// Clamp of the integral term, output units (>= 0).
    pub integral_limit: f64,
    /// Back-calculation tracking time, s: the integral is pulled towards the saturated output
    /// with this time constant. 0 = use `ti_s` (the usual choice when `td_s` is 0).
    pub tracking_time_s: f64,
    /// Derivative filter: the derivative is low-pass filtered with time constant `td_s / n`.
    pub derivative_filter_n: f64,
}

impl Default for PidGains {
    fn default() -> Self {
        Self {
            kp: 0.0,
            ti_s: 0.0,
            td_s: 0.0,
            integral_limit: 0.0,
            tracking_time_s: 0.0,
            derivative_filter_n: 10.0,
        }
    }
}

impl PidGains {
    /// A proportional-only controller.
    pub fn p(kp: f64) -> Self {
        Self {
            kp,
            ..Self::default()
        }
    }

    /// A PI controller with integral time `ti_s` and integral clamp `integral_limit`.
    pub fn pi(kp: f64, ti_s: f64, integral_limit: f64) -> Self {
        Self {
            kp,
            ti_s,
            integral_limit,
            ..Self::default()
        }
    }
}

/// Open-loop (feed-forward) model of one DOF: `sign(v) * (a + b*|v| + c*v^2)`, in N (N m for
/// yaw) for a desired velocity `v` in m/s (rad/s).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct OpenLoopModel {
    pub a: f64,
    pub b: f64,
    pub c: f64,
}

impl Default for OpenLoopModel {
    fn default() -> Self {
        Self {
            a: 0.0,
            b: 0.0,
            c: 0.0,
        }
    }
}

/// One thruster: where it is and which way it pushes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ThrusterConfig {
    /// Name for logs and errors.
    pub name: String,
    /// Point of application in the body frame, m.
    pub position_body_m: [f64; 3],
    /// Direction of the force for a positive setpoint, body frame (normalised on load).
    pub direction_body: [f64; 3],
    /// Thrust at setpoint 1, N. Thrust is `max_thrust_n * u * |u|`.
    pub max_thrust_n: f64,
}

/// The cascade's saturations and the wrench scaling.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Limits {
    /// Twist request saturation: u, v, w in m/s, r in rad/s (COLA2: 0.3, 0.2, 0.2, 0.5; yaw
    /// 0.2 here).
    pub max_velocity: PerDof<f64>,
    /// Scale of the twist PID's normalised output: X, Y, Z in N, N in N m (COLA2: 100).
    pub max_wrench: PerDof<f64>,
}

impl Default for Limits {
    fn default() -> Self {
        Self {
            max_velocity: PerDof {
                surge: 0.3,
                sway: 0.2,
                heave: 0.2,
                // COLA2's 0.5 rad/s is beyond what the surge pair can hold against the yaw
                // damping (52 N m: ~0.29 rad/s): a turn at the limit saturates both surge
                // thrusters, nothing is left to hold the position against the current, and the
                // vehicle drifted 0.18 m during a 45 deg look-around in catena-sim. At 0.2 rad/s
                // the turn needs ~33 N m, 64 % of the pair.
                yaw: 0.2,
            },
            max_wrench: PerDof {
                surge: 100.0,
                sway: 100.0,
                heave: 100.0,
                yaw: 100.0,
            },
        }
    }
}

/// The line-following law of waypoint mode.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct WaypointConfig {
    /// Speed along the line when the goal gives `max_speed_m_s = 0`, m/s.
    pub default_speed_m_s: f64,
    /// Along-track speed is `min(speed, approach_gain * remaining distance)`, 1/s: the vehicle
    /// starts to slow down `speed / approach_gain` metres before the waypoint.
    pub approach_gain_per_s: f64,
    /// Cross-track correction velocity per metre off the line, 1/s.
    pub cross_track_gain_per_s: f64,
    /// The line is re-anchored at the vehicle when the target moves more than this, m.
    pub retarget_distance_m: f64,
    /// Below this line length the path-tangent yaw keeps the current heading, m.
    pub min_tangent_length_m: f64,
    /// Path-tangent yaw: full along-track speed while the heading error is at most this, rad.
    pub align_full_speed_rad: f64,
    /// Path-tangent yaw: no along-track speed (turn on the spot, the cross-track correction
    /// still acts) from this heading error on, rad; linear in between.
    pub align_stop_rad: f64,
}

impl Default for WaypointConfig {
    fn default() -> Self {
        Self {
            default_speed_m_s: 0.1,
            approach_gain_per_s: 0.5,
            cross_track_gain_per_s: 0.5,
            retarget_distance_m: 0.05,
            min_tangent_length_m: 0.3,
            align_full_speed_rad: 0.1,
            align_stop_rad: 0.35,
        }
    }
}

/// The paper's yaw-rate controller on a world point (`YawMode::LookAt`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LookAtConfig {
    /// Proportional gain from the point's y in the FoV mid-point frame to yaw rate, rad/s per m.
    pub gain_rad_s_per_m: f64,
    /// FLS mounting on the vehicle (as in `FlsFrameHeader::mounting`; pitch + = tilted down).
    pub fls_mounting: SensorMounting,
    /// Slant range of the middle of the FLS window, m (paper: window 1-3.5 m -> 2.25 m).
    pub mid_range_m: f64,
}

impl Default for LookAtConfig {
    fn default() -> Self {
        Self {
            gain_rad_s_per_m: 0.5,
            // As the simulated vehicle carries it (catena-sim world defaults): 0.6 m ahead,
            // 0.4 m below the origin, tilted 15 deg down (paper).
            fls_mounting: SensorMounting {
                position_body_m: [0.6, 0.0, 0.4],
                orientation_rad: [0.0, 15f64.to_radians(), 0.0],
            },
            mid_range_m: 2.25,
        }
    }
}

/// A rigid sensor mounting: position of the sensor origin in the body frame (m) and its
/// orientation relative to the body (roll, pitch, yaw; rad). Same content as the bus's
/// [`Mounting`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SensorMounting {
    pub position_body_m: [f64; 3],
    pub orientation_rad: [f64; 3],
}

impl From<Mounting> for SensorMounting {
    fn from(m: Mounting) -> Self {
        Self {
            position_body_m: m.position_body_m,
            orientation_rad: m.orientation_rad,
        }
    }
}

/// An axis-aligned box in the world NED frame, m.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Geofence {
    pub min_ned_m: [f64; 3],
    pub max_ned_m: [f64; 3],
}

impl Geofence {
    /// True when `p` is inside or on the box.
    pub fn contains(&self, p: &[f64; 3]) -> bool {
        (0..3).all(|i| p[i] >= self.min_ned_m[i] && p[i] <= self.max_ned_m[i])
    }

    /// True when the horizontal part of `p` is inside or on the box.
    pub fn contains_xy(&self, p: &[f64; 3]) -> bool {
        (0..2).all(|i| p[i] >= self.min_ned_m[i] && p[i] <= self.max_ned_m[i])
    }

    /// The nearest point of the box.
    pub fn clamp(&self, p: &[f64; 3]) -> [f64; 3] {
        let mut q = *p;
        for (i, v) in q.iter_mut().enumerate() {
            *v = v.clamp(self.min_ned_m[i], self.max_ned_m[i]);
        }
        q
    }
}

/// Limits the controller enforces whatever the goal asks.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SafetyConfig {
    /// Deepest allowed depth, m. Site-specific: the default covers the paper's 15 m harbour.
    pub max_depth_m: f64,
    /// Lowest allowed altitude above the seabed, m (used while the altitude is valid).
    pub min_altitude_m: f64,
    /// Box the vehicle must stay in; `null` (the default) = no fence.
    pub geofence: Option<Geofence>,
    /// Gain of the velocity limit towards a boundary: the vehicle may approach a depth,
    /// altitude or fence limit at most `limit_gain * distance`, 1/s (and is pushed back
    /// at that rate when beyond it).
    pub limit_gain_per_s: f64,
    /// Hold when no goal has arrived for this long (bus time), s.
    pub goal_timeout_s: f64,
    /// No thrust (and the NavInvalid flag) when no valid navigation for this long, s.
    pub nav_timeout_s: f64,
}

impl Default for SafetyConfig {
    fn default() -> Self {
        Self {
            max_depth_m: 30.0,
            min_altitude_m: 0.5,
            geofence: None,
            limit_gain_per_s: 0.5,
            goal_timeout_s: 1.0,
            nav_timeout_s: 0.5,
        }
    }
}

/// Tolerances used in [`ControllerStatus`](catena_bus::msg::ControllerStatus).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct StatusConfig {
    /// Position tolerance when the goal gives `tolerance_m = 0`, m (paper: 0.3 m).
    pub default_tolerance_m: f64,
    /// Yaw tolerance of pose goals, rad.
    pub yaw_tolerance_rad: f64,
    /// "Stopped" when |(u, v, w)| is below this, m/s.
    pub stopped_speed_m_s: f64,
    /// ... and |r| below this, rad/s.
    pub stopped_yaw_rate_rad_s: f64,
}

impl Default for StatusConfig {
    fn default() -> Self {
        Self {
            default_tolerance_m: 0.3,
            yaw_tolerance_rad: 0.1,
            stopped_speed_m_s: 0.02,
            stopped_yaw_rate_rad_s: 0.02,
        }
    }
}

/// The whole controller configuration.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ControllerConfig {
    /// Pose PID: position/yaw error (m, rad) -> twist request (m/s, rad/s).
    pub pose_pid: PerDof<PidGains>,
    /// Twist PID: velocity error -> normalised wrench (-1..1, times `limits.max_wrench`).
    pub twist_pid: PerDof<PidGains>,
    /// Open-loop model added to the twist PID, N / N m.
    pub open_loop: PerDof<OpenLoopModel>,
    /// Constant wrench added to the twist stage of every active DOF to offset known static
    /// loads, N / N m (heave + down: a positively buoyant vehicle needs a positive heave
    /// trim). The twist integral takes up whatever the trim misses.
    pub trim: PerDof<f64>,
    pub limits: Limits,
    pub waypoint: WaypointConfig,
    pub look_at: LookAtConfig,
    pub safety: SafetyConfig,
    pub status: StatusConfig,
    /// Thrusters in the order of `ThrusterSetpoints` (exactly 5).
    pub thrusters: Vec<ThrusterConfig>,
    /// Order in which the allocator serves the DOFs when thrust is short (COLA2: yaw, surge,
    /// sway, heave). Each of "surge", "sway", "heave", "yaw" exactly once.
    pub allocation_priority: Vec<String>,
}

impl Default for ControllerConfig {
    fn default() -> Self {
        Self {
            // COLA2 generic pose gains (notes): kp 0.15, 0.2, 0.5, 1.5. Proportional only: the
            // twist loop's integral already removes steady errors (a still vehicle asks zero
            // velocity only at zero pose error).
            pose_pid: PerDof {
                surge: PidGains::p(0.15),
                sway: PidGains::p(0.2),
                heave: PidGains::p(0.5),
                yaw: PidGains::p(1.5),
            },
            // COLA2 generic twist gains (notes): kp 5.0, 0.2, 0.5, 1.5 (normalised wrench per
            // m/s or rad/s), except heave: 2.0 instead of 0.5. With 0.5 (50 N per m/s, and no
            // linear heave damping) the velocity loop's bandwidth, 50 / 147 kg = 0.34 rad/s, is
            // below the outer depth gain 0.5 1/s and depth oscillates (damping ratio < 0.1 with
            // any integral; measured on the test plant: 17 cm overshoot on a 1 m step, +-6 cm
            // still after 40 s). Sway: 2.0 instead of 0.2 for the same reason: with 0.2 (20 N
            // per m/s against 147 kg) a 4 cm/s cross current took ~10 s to be countered and the
            // line was flown 6-15 cm off in catena-sim (see the README, "in the loop").
            // Integral times are not in the notes: chosen slow against each loop's bandwidth;
            // the clamp is 50% of the wrench range.
            twist_pid: PerDof {
                surge: PidGains::pi(5.0, 5.0, 0.5),
                sway: PidGains::pi(2.0, 5.0, 0.5),
                heave: PidGains::pi(2.0, 5.0, 0.5),
                yaw: PidGains::pi(1.5, 5.0, 0.5),
            },
            // Damping of the COLA2 / UWSim Girona 500 dynamics (notes): linear [0, 65, 0, 130],
            // quadratic [148, 148, 148, 180]; no static term.
            open_loop: PerDof {
                surge: OpenLoopModel {
                    a: 0.0,
                    b: 0.0,
                    c: 148.0,
                },
                sway: OpenLoopModel {
                    a: 0.0,
                    b: 65.0,
                    c: 148.0,
                },
                heave: OpenLoopModel {
                    a: 0.0,
                    b: 0.0,
                    c: 148.0,
                },
                yaw: OpenLoopModel {
                    a: 0.0,
                    b: 130.0,
                    c: 180.0,
                },
            },
            // Net buoyancy of the Girona 500 as COLA2's simulator has it (notes): buoyancy 100 kg
            // vs weight 98 kg -> 2 kg * 9.81 = 19.62 N upwards, offset by thrusting down.
            trim: PerDof {
                surge: 0.0,
                sway: 0.0,
                heave: 2.0 * 9.81,
                yaw: 0.0,
            },
            limits: Limits::default(),
            waypoint: WaypointConfig::default(),
            look_at: LookAtConfig::default(),
            safety: SafetyConfig::default(),
            status: StatusConfig::default(),
            thrusters: girona500_thrusters(),
            allocation_priority: ["yaw", "surge", "sway", "heave"]
                .iter()
                .map(|s| s.to_string())
                .collect(),
        }
    }
}

/// The Girona 500's five thrusters: positions from the Stonefish Girona 500 model (notes),
/// directions physical (positive setpoint pushes along +x, +z (down), +y), 100 N each
/// (notes: "max ~100-150 N"; the lower end).
pub fn girona500_thrusters() -> Vec<ThrusterConfig> {
    let t = |name: &str, p: [f64; 3], d: [f64; 3]| ThrusterConfig {
        name: name.to_string(),
        position_body_m: p,
        direction_body: d,
        max_thrust_n: 100.0,
    };
    vec![
        t("surge_port", [-0.33, -0.26, -0.02], [1.0, 0.0, 0.0]),
        t("surge_starboard", [-0.33, 0.26, -0.02], [1.0, 0.0, 0.0]),
        t("heave_bow", [0.53, 0.0, -0.31], [0.0, 0.0, 1.0]),
        t("heave_stern", [-0.58, 0.0, -0.31], [0.0, 0.0, 1.0]),
        t("sway", [-0.06, 0.03, -0.02], [0.0, 1.0, 0.0]),
    ]
}

/// DOF names in order, as used in `allocation_priority` and error messages.
pub const DOF_NAMES: [&str; 4] = ["surge", "sway", "heave", "yaw"];

impl ControllerConfig {
    /// Parses a YAML document (`origin` names it in errors) and validates it.
    pub fn from_yaml_str(text: &str, origin: &str) -> Result<Self, ConfigError> {
        let cfg: ControllerConfig = serde_yaml::from_str(text).map_err(|e| ConfigError::Parse {
            origin: origin.to_string(),
            message: located_message(&e),
        })?;
        cfg.validate().map_err(|problems| ConfigError::Invalid {
            origin: origin.to_string(),
            problems,
        })?;
        Ok(cfg)
    }

    /// Reads and validates a YAML file.
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        let text = catena_bus::os::read_text_file(path).map_err(|e| ConfigError::Read {
            path: path.display().to_string(),
            message: e.to_string(),
        })?;
        Self::from_yaml_str(&text, &path.display().to_string())
    }

    /// The configuration of `catena node controller`: the file given as `config` (or the
    /// defaults), then every other `key=value` as an override of one field, addressed by its
    /// dotted path and parsed as YAML (`safety.max_depth_m=20`,
    /// `safety.geofence={min_ned_m: [-50, -50, 0], max_ned_m: [50, 50, 30]}`,
    /// `look_at.fls_mounting.orientation_rad=[0, 0.26, 0]`). Keys in `ignore` are skipped
    /// (node-level parameters).
    pub fn from_params<'a>(
        entries: impl IntoIterator<Item = (&'a str, &'a str)>,
        ignore: &[&str],
    ) -> Result<Self, ConfigError> {
        let entries: Vec<(&str, &str)> = entries.into_iter().collect();
        let file = entries
            .iter()
            .find(|(k, _)| *k == "config")
            .map(|(_, v)| *v);
        let base = match file {
            Some(path) => Self::load(Path::new(path))?,
            None => Self::default(),
        };
        let overrides: Vec<(&str, &str)> = entries
            .iter()
            .copied()
            .filter(|(k, _)| *k != "config" && !ignore.contains(k))
            .collect();
        if overrides.is_empty() {
            return Ok(base);
        }
        let origin = match file {
            Some(p) => format!("{p} with --param overrides"),
            None => "--param overrides".to_string(),
        };
        let mut doc = serde_yaml::to_value(&base).map_err(|e| ConfigError::Parse {
            origin: origin.clone(),
            message: e.to_string(),
        })?;
        for (key, text) in overrides {
            let value: serde_yaml::Value =
                serde_yaml::from_str(text).map_err(|e| ConfigError::Parse {
                    origin: format!("param '{key}'"),
                    message: format!("value \"{text}\" is not YAML: {}", located_message(&e)),
                })?;
            set_path(&mut doc, key, value).map_err(|message| ConfigError::Parse {
                origin: format!("param '{key}'"),
                message,
            })?;
            // Type-check after each override so that the error names its parameter.
            serde_yaml::from_value::<ControllerConfig>(doc.clone()).map_err(|e| {
                ConfigError::Parse {
                    origin: format!("param '{key}'"),
                    message: format!("value \"{text}\": {e}"),
                }
            })?;
        }
        let cfg: ControllerConfig =
            serde_yaml::from_value(doc).map_err(|e| ConfigError::Parse {
                origin: origin.clone(),
                message: e.to_string(),
            })?;
        cfg.validate()
            .map_err(|problems| ConfigError::Invalid { origin, problems })?;
        Ok(cfg)
    }

    /// The default configuration as YAML (the documented template).
    pub fn default_yaml() -> String {
        // Serialising plain structs of numbers, strings and vectors cannot fail.
        serde_yaml::to_string(&Self::default()).unwrap_or_default()
    }

    /// Index of each DOF in allocation priority order (validated).
    pub fn priority_indices(&self) -> Result<[usize; 4], String> {
        let mut out = [0usize; 4];
        if self.allocation_priority.len() != 4 {
            return Err(format!(
                "allocation_priority: expected the 4 DOFs surge, sway, heave, yaw once each, got {} entries",
                self.allocation_priority.len()
            ));
        }
        let mut seen = [false; 4];
        for (k, name) in self.allocation_priority.iter().enumerate() {
            let Some(i) = DOF_NAMES.iter().position(|n| n == name) else {
                return Err(format!(
                    "allocation_priority[{k}]: unknown DOF \"{name}\" (expected surge, sway, heave or yaw)"
                ));
            };
            if seen[i] {
                return Err(format!("allocation_priority[{k}]: \"{name}\" given twice"));
            }
            seen[i] = true;
            out[k] = i;
        }
        Ok(out)
    }

    /// Every problem of the configuration, each naming its field.
    pub fn validate(&self) -> Result<(), Vec<String>> {
        let mut p = Vec::new();
        let mut nonneg = |field: String, v: f64| {
            if !(v.is_finite() && v >= 0.0) {
                p.push(format!("{field}: must be a finite number >= 0, got {v}"));
            }
        };
        for (group, gains) in [("pose_pid", &self.pose_pid), ("twist_pid", &self.twist_pid)] {
            for (dof, g) in DOF_NAMES.iter().zip(gains.to_array()) {
                nonneg(format!("{group}.{dof}.kp"), g.kp);
                nonneg(format!("{group}.{dof}.ti_s"), g.ti_s);
                nonneg(format!("{group}.{dof}.td_s"), g.td_s);
                nonneg(format!("{group}.{dof}.integral_limit"), g.integral_limit);
                nonneg(format!("{group}.{dof}.tracking_time_s"), g.tracking_time_s);
                nonneg(
                    format!("{group}.{dof}.derivative_filter_n"),
                    g.derivative_filter_n,
                );
            }
        }
        for (dof, m) in DOF_NAMES.iter().zip(self.open_loop.to_array()) {
            nonneg(format!("open_loop.{dof}.a"), m.a);
            nonneg(format!("open_loop.{dof}.b"), m.b);
            nonneg(format!("open_loop.{dof}.c"), m.c);
        }
        for (dof, v) in DOF_NAMES.iter().zip(self.limits.max_velocity.to_array()) {
            nonneg(format!("limits.max_velocity.{dof}"), v);
        }
        for (dof, v) in DOF_NAMES.iter().zip(self.limits.max_wrench.to_array()) {
            nonneg(format!("limits.max_wrench.{dof}"), v);
        }
        let w = &self.waypoint;
        nonneg("waypoint.default_speed_m_s".into(), w.default_speed_m_s);
        nonneg("waypoint.approach_gain_per_s".into(), w.approach_gain_per_s);
        nonneg(
            "waypoint.cross_track_gain_per_s".into(),
            w.cross_track_gain_per_s,
        );
        nonneg("waypoint.retarget_distance_m".into(), w.retarget_distance_m);
        nonneg(
            "waypoint.min_tangent_length_m".into(),
            w.min_tangent_length_m,
        );
        nonneg(
            "waypoint.align_full_speed_rad".into(),
            w.align_full_speed_rad,
        );
        nonneg("waypoint.align_stop_rad".into(), w.align_stop_rad);
        let l = &self.look_at;
        nonneg("look_at.gain_rad_s_per_m".into(), l.gain_rad_s_per_m);
        nonneg("look_at.mid_range_m".into(), l.mid_range_m);
        let s = &self.safety;
        nonneg("safety.min_altitude_m".into(), s.min_altitude_m);
        nonneg("safety.limit_gain_per_s".into(), s.limit_gain_per_s);
        nonneg("safety.goal_timeout_s".into(), s.goal_timeout_s);
        nonneg("safety.nav_timeout_s".into(), s.nav_timeout_s);
        let st = &self.status;
        nonneg("status.default_tolerance_m".into(), st.default_tolerance_m);
        nonneg("status.yaw_tolerance_rad".into(), st.yaw_tolerance_rad);
        nonneg("status.stopped_speed_m_s".into(), st.stopped_speed_m_s);
        nonneg(
            "status.stopped_yaw_rate_rad_s".into(),
            st.stopped_yaw_rate_rad_s,
        );
        let finite = |v: &[f64]| v.iter().all(|x| x.is_finite());
        for (dof, v) in DOF_NAMES.iter().zip(self.trim.to_array()) {
            if !v.is_finite() {
                p.push(format!("trim.{dof}: must be finite, got {v}"));
            }
        }
        if !finite(&l.fls_mounting.position_body_m) || !finite(&l.fls_mounting.orientation_rad) {
            p.push("look_at.fls_mounting: every value must be finite".into());
        }
        if !s.max_depth_m.is_finite() {
            p.push(format!(
                "safety.max_depth_m: must be finite, got {}",
                s.max_depth_m
            ));
        }
        if s.limit_gain_per_s == 0.0 {
            p.push("safety.limit_gain_per_s: must be > 0 (0 would disable every limit)".into());
        }
        if let Some(g) = &s.geofence {
            for i in 0..3 {
                if !(g.min_ned_m[i].is_finite()
                    && g.max_ned_m[i].is_finite()
                    && g.min_ned_m[i] < g.max_ned_m[i])
                {
                    p.push(format!(
                        "safety.geofence: axis {}: need finite min < max, got {} .. {}",
                        ["x", "y", "z"][i],
                        g.min_ned_m[i],
                        g.max_ned_m[i]
                    ));
                }
            }
        }
        if self.thrusters.len() != NUM_THRUSTERS {
            p.push(format!(
                "thrusters: expected {NUM_THRUSTERS} (surge port, surge starboard, heave bow, heave stern, sway), got {}",
                self.thrusters.len()
            ));
        }
        for (i, t) in self.thrusters.iter().enumerate() {
            if !finite(&t.position_body_m) || !finite(&t.direction_body) {
                p.push(format!(
                    "thrusters[{i}] ({}): position and direction must be finite",
                    t.name
                ));
            }
            let n = t.direction_body.iter().map(|v| v * v).sum::<f64>().sqrt();
            if n.is_nan() || n <= 1e-9 {
                p.push(format!(
                    "thrusters[{i}] ({}): direction_body must not be zero",
                    t.name
                ));
            }
            if !(t.max_thrust_n.is_finite() && t.max_thrust_n > 0.0) {
                p.push(format!(
                    "thrusters[{i}] ({}): max_thrust_n must be > 0, got {}",
                    t.name, t.max_thrust_n
                ));
            }
        }
        if let Err(e) = self.priority_indices() {
            p.push(e);
        }
        if p.is_empty() {
            Ok(())
        } else {
            Err(p)
        }
    }
}

/// Replaces the field at a dotted path of an existing document; every segment must name an
/// existing field (so a misspelt key is an error, not a silently ignored new field), except
/// inside a field that is currently null (an optional section such as the geofence).
fn set_path(
    doc: &mut serde_yaml::Value,
    path: &str,
    value: serde_yaml::Value,
) -> Result<(), String> {
    let mut node = doc;
    let parts: Vec<&str> = path.split('.').collect();
    for (i, part) in parts.iter().enumerate() {
        let last = i + 1 == parts.len();
        if node.is_null() {
            *node = serde_yaml::Value::Mapping(serde_yaml::Mapping::new());
        }
        let serde_yaml::Value::Mapping(map) = node else {
            return Err(format!(
                "'{}' is not a section (no field '{part}' inside it)",
                parts[..i].join(".")
            ));
        };
        let key = serde_yaml::Value::String(part.to_string());
        if !map.contains_key(&key) {
            let known: Vec<String> = map
                .keys()
                .filter_map(|k| k.as_str().map(str::to_string))
                .collect();
            let fresh_section = known.is_empty() && i > 0;
            if !fresh_section {
                return Err(format!(
                    "no field '{}' (known here: {})",
                    parts[..=i].join("."),
                    known.join(", ")
                ));
            }
        }
        if last {
            map.insert(key, value);
            return Ok(());
        }
        node = map.entry(key).or_insert(serde_yaml::Value::Null);
    }
    Err("empty parameter name".to_string())
}

/// serde_yaml's message already carries "at line L column C"; keep it on one line.
fn located_message(e: &serde_yaml::Error) -> String {
    match e.location() {
        Some(loc) => format!(
            "line {}, column {}: {}",
            loc.line(),
            loc.column(),
            e.to_string().split(" at line ").next().unwrap_or_default()
        ),
        None => e.to_string(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_valid_and_round_trip_through_yaml() {
        let cfg = ControllerConfig::default();
        assert_eq!(cfg.validate(), Ok(()));
        let text = ControllerConfig::default_yaml();
        let back = ControllerConfig::from_yaml_str(&text, "default").unwrap();
        assert_eq!(back, cfg);
    }

    #[test]
    fn partial_files_keep_the_other_defaults() {
        let cfg = ControllerConfig::from_yaml_str(
            "safety:\n  max_depth_m: 12.5\npose_pid:\n  surge: {kp: 0.3}\n  sway: {kp: 0.2}\n  heave: {kp: 0.5}\n  yaw: {kp: 1.5}\n",
            "t.yaml",
        )
        .unwrap();
        assert_eq!(cfg.safety.max_depth_m, 12.5);
        assert_eq!(cfg.safety.min_altitude_m, 0.5);
        assert_eq!(cfg.pose_pid.surge.kp, 0.3);
        assert_eq!(cfg.twist_pid, ControllerConfig::default().twist_pid);
    }

    #[test]
    fn unknown_fields_and_bad_values_are_located() {
        let e = ControllerConfig::from_yaml_str("safety:\n  max_depht_m: 3\n", "bad.yaml")
            .unwrap_err()
            .to_string();
        assert!(e.contains("bad.yaml") && e.contains("line 2"), "{e}");
        assert!(e.contains("max_depht_m"), "{e}");

        let e = ControllerConfig::from_yaml_str(
            "safety:\n  min_altitude_m: -1\n  geofence: {min_ned_m: [0, 0, 0], max_ned_m: [10, -5, 20]}\nallocation_priority: [yaw, surge, surge, heave]\n",
            "bad.yaml",
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("safety.min_altitude_m"), "{e}");
        assert!(e.contains("geofence: axis y"), "{e}");
        assert!(e.contains("\"surge\" given twice"), "{e}");
    }

    #[test]
    fn params_load_a_file_and_override_fields() {
        let dir =
            std::env::temp_dir().join(format!("catena-controller-cfg-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let file = dir.join("c.yaml");
        std::fs::write(
            &file,
            "safety:\n  max_depth_m: 12\nlook_at:\n  mid_range_m: 3.0\n",
        )
        .unwrap();
        let path = file.display().to_string();
        let cfg = ControllerConfig::from_params(
            [
                ("config", path.as_str()),
                ("safety.min_altitude_m", "1.2"),
                (
                    "safety.geofence",
                    "{min_ned_m: [-5, -5, 0], max_ned_m: [5, 5, 20]}",
                ),
                ("look_at.fls_mounting.orientation_rad", "[0, 0.3, 0]"),
                ("rate_hz", "20"),
            ],
            &["rate_hz"],
        )
        .unwrap();
        assert_eq!(cfg.safety.max_depth_m, 12.0);
        assert_eq!(cfg.safety.min_altitude_m, 1.2);
        assert_eq!(cfg.look_at.mid_range_m, 3.0);
        assert_eq!(cfg.look_at.fls_mounting.orientation_rad, [0.0, 0.3, 0.0]);
        assert_eq!(cfg.safety.geofence.unwrap().max_ned_m, [5.0, 5.0, 20.0]);

        let e = ControllerConfig::from_params([("safety.max_dept_m", "3")], &[])
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("param 'safety.max_dept_m'") && e.contains("max_depth_m"),
            "{e}"
        );
        let e = ControllerConfig::from_params([("safety.max_depth_m", "deep")], &[])
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("param 'safety.max_depth_m'") && e.contains("deep"),
            "{e}"
        );
        let e = ControllerConfig::from_params([("config", "/nonexistent/c.yaml")], &[])
            .unwrap_err()
            .to_string();
        assert!(e.contains("/nonexistent/c.yaml: cannot read"), "{e}");
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn geofence_clamps_to_the_nearest_point() {
        let g = Geofence {
            min_ned_m: [-10.0, -5.0, 0.0],
            max_ned_m: [10.0, 5.0, 20.0],
        };
        assert!(g.contains(&[0.0, 0.0, 5.0]));
        assert!(!g.contains(&[12.0, 0.0, 5.0]));
        assert_eq!(g.clamp(&[12.0, -7.0, 5.0]), [10.0, -5.0, 5.0]);
    }
}

#[cfg(test)]
mod shipped {
    use super::*;

    /// The documented template next to the crate must be the defaults, field for field.
    #[test]
    fn the_shipped_default_file_is_the_default_configuration() {
        let path = Path::new(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/controller.default.yaml"
        ));
        let cfg = ControllerConfig::load(path).unwrap();
        assert_eq!(cfg, ControllerConfig::default());
    }
}
