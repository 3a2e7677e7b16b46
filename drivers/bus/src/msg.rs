//! Every message that crosses the bus.
//!
//! Conventions, for every type here:
//! - World frame: NED (x north, y east, z down), metres. Body frame: x forward, y right
//!   (starboard), z down. Angles in radians; yaw is the heading, 0 = north, positive clockwise
//!   seen from above (towards east). Bearings in the sonar frame are positive to starboard.
//! - Time: `stamp_ns` is bus-clock time in nanoseconds (simulated time in simulation, wall time
//!   on the vehicle) at which the measurement was taken.
//! - Every message starts with a [`Header`]. `Header::step` is the lockstep step from which the
//!   message may be consumed (see the crate README): a subscriber in step `k` handles only
//!   messages with `step <= k`. Outside lockstep it is 0 and ignored.
//! - All types are `#[repr(C)]`, fixed size and self-contained (no pointers), so they travel
//!   zero-copy. Variable-length data (sonar samples) travels as a slice after a user header.
//! - Receivers check every message with [`Validate`] and drop (and count) bad ones.

use iceoryx2::prelude::ZeroCopySend;

/// Maximum number of FLS beams a frame can carry (ARIS 3000: 128).
pub const FLS_MAX_BEAMS: usize = 128;
/// Maximum number of samples per FLS beam (ARIS: 4000).
pub const FLS_MAX_SAMPLES: usize = 4000;
/// Maximum number of multibeam beams (Imagenex DeltaT: 480).
pub const MB_MAX_BEAMS: usize = 480;
/// Maximum link detections in one [`LinkDetections`] message.
pub const MAX_DETECTIONS: usize = 16;
/// Maximum waypoints in one [`Waypoints`] message.
pub const MAX_WAYPOINTS: usize = 128;
/// Landmarks in one [`LandmarkMap`].
pub const MAX_LANDMARKS: usize = 64;
/// Maximum blob hypotheses in one [`BlobHypotheses`] message.
pub const MAX_BLOBS: usize = 32;
/// Number of thrusters of the Girona 500-class vehicle.
pub const NUM_THRUSTERS: usize = 5;
/// Maximum number of chain links the simulator's ground truth can flag.
pub const MAX_TRUTH_LINKS: usize = 256;
/// Length of fixed-size names (node names, phases, reason codes), UTF-8, NUL padded.
pub const NAME_LEN: usize = 32;
/// Length of fixed-size free text (messages), UTF-8, NUL padded.
pub const TEXT_LEN: usize = 128;

/// A problem found in a received message.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum InvalidMessage {
    /// A floating-point field holds NaN or infinity.
    #[error("field `{0}` is not finite")]
    NotFinite(&'static str),
    /// A size or count field is outside what the message can hold.
    #[error("field `{field}` = {value} is outside 0..={max}")]
    OutOfRange {
        field: &'static str,
        value: u64,
        max: u64,
    },
    /// The payload slice length does not match the header.
    #[error("payload holds {actual} bytes but the header announces {expected}")]
    PayloadSize { expected: usize, actual: usize },
}

/// Checks a received message before anything uses it.
pub trait Validate {
    /// `Ok` if every float is finite and every count fits its array.
    fn validate(&self) -> Result<(), InvalidMessage>;
}

fn finite(name: &'static str, values: &[f64]) -> Result<(), InvalidMessage> {
    if values.iter().all(|v| v.is_finite()) {
        Ok(())
    } else {
        Err(InvalidMessage::NotFinite(name))
    }
}

fn finite32(name: &'static str, values: &[f32]) -> Result<(), InvalidMessage> {
    if values.iter().all(|v| v.is_finite()) {
        Ok(())
    } else {
        Err(InvalidMessage::NotFinite(name))
    }
}

fn count(field: &'static str, value: u32, max: usize) -> Result<(), InvalidMessage> {
    if (value as usize) <= max {
        Ok(())
    } else {
        Err(InvalidMessage::OutOfRange {
            field,
            value: value as u64,
            max: max as u64,
        })
    }
}

/// Writes `s` into a fixed, NUL-padded buffer, cut at a char boundary if too long.
pub fn put_str<const N: usize>(buf: &mut [u8; N], s: &str) {
    *buf = [0; N];
    let mut end = s.len().min(N);
    while !s.is_char_boundary(end) {
        end -= 1;
    }
    buf[..end].copy_from_slice(&s.as_bytes()[..end]);
}

/// Builds a fixed, NUL-padded buffer from `s` (see [`put_str`]).
pub fn fixed_str<const N: usize>(s: &str) -> [u8; N] {
    let mut buf = [0u8; N];
    put_str(&mut buf, s);
    buf
}

/// Reads a NUL-padded buffer as text; invalid UTF-8 is replaced, never a panic.
pub fn get_str(buf: &[u8]) -> String {
    let end = buf.iter().position(|&b| b == 0).unwrap_or(buf.len());
    String::from_utf8_lossy(&buf[..end]).into_owned()
}

/// Common first field of every message.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[repr(C)]
pub struct Header {
    /// Lockstep step from which the message may be consumed (0 outside lockstep).
    pub step: u64,
    /// Bus-clock time of the measurement or decision, ns.
    pub stamp_ns: u64,
    /// Per-publisher sequence number, starting at 0.
    pub seq: u64,
}

impl Header {
    /// Stamp in seconds.
    pub fn stamp_s(&self) -> f64 {
        self.stamp_ns as f64 * 1e-9
    }
}

// ---------------------------------------------------------------------------------------------
// Clock and liveness
// ---------------------------------------------------------------------------------------------

/// One step of the simulation clock, published by the clock owner (the simulator).
///
/// Service [`crate::services::CLOCK`]. In lockstep, every participant handles step `k`
/// (all messages with `header.step <= k`), publishes what it has to, then answers with a
/// [`StepDone`] for `k`; the clock owner publishes step `k + 1` only when every participant
/// has answered.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("catena::ClockStep")]
pub struct ClockStep {
    pub header: Header,
    /// Step index, starting at 1.
    pub step: u64,
    /// Simulated time at the end of this step, ns.
    pub time_ns: u64,
    /// Step length, ns.
    pub dt_ns: u64,
    /// 1 when the clock owner is shutting down (last step).
    pub shutdown: u8,
}

/// A participant's answer to a [`ClockStep`]. Service [`crate::services::CLOCK_DONE`].
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("catena::StepDone")]
pub struct StepDone {
    pub header: Header,
    /// The step that was handled.
    pub step: u64,
    /// Participant name (NUL-padded UTF-8), as given to the clock owner.
    pub participant: [u8; NAME_LEN],
}

/// Node life-cycle state in a [`Heartbeat`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u8)]
pub enum NodeState {
    Starting = 0,
    Ready = 1,
    Running = 2,
    Stopping = 3,
    Failed = 4,
}

impl NodeState {
    pub fn from_u8(v: u8) -> Option<Self> {
        Some(match v {
            0 => Self::Starting,
            1 => Self::Ready,
            2 => Self::Running,
            3 => Self::Stopping,
            4 => Self::Failed,
            _ => return None,
        })
    }
}

/// Published by every process at 10 Hz of wall time (from a thread of its own, so it keeps
/// beating while the node computes or waits for a step), and at once on every state change.
/// Service [`crate::services::HEARTBEAT`]. `header.stamp_ns` is wall time (ns since the UNIX
/// epoch): liveness is a wall-clock matter even in simulation. Not recorded in `log.mcap`.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("catena::Heartbeat")]
pub struct Heartbeat {
    pub header: Header,
    /// Node name, NUL-padded UTF-8.
    pub node: [u8; NAME_LEN],
    pub pid: u32,
    /// A [`NodeState`] as u8.
    pub state: u8,
    /// Messages rejected by [`Validate`] since start, all services together.
    pub rejected_messages: u64,
    /// Messages handled since start.
    pub handled_messages: u64,
    /// Short status text (last problem), NUL-padded UTF-8.
    pub status: [u8; TEXT_LEN],
    /// Messages known to be lost since start: sequence gaps seen by this node's subscribers plus
    /// sends that reached fewer subscribers than were registered. 0 in a healthy lockstep run.
    pub dropped_messages: u64,
    /// Last lockstep step this node finished (0 before the first).
    pub last_step: u64,
    /// Wall time since the node's main thread last called into the bus, ms. A node that computes
    /// (or hangs) without calling `next_step`/`publish`/`take` lets this grow while its
    /// heartbeat thread keeps beating.
    pub idle_ms: u64,
}

impl Default for Heartbeat {
    fn default() -> Self {
        Self {
            header: Header::default(),
            node: [0; NAME_LEN],
            pid: 0,
            state: 0,
            rejected_messages: 0,
            handled_messages: 0,
            status: [0; TEXT_LEN],
            dropped_messages: 0,
            last_step: 0,
            idle_ms: 0,
        }
    }
}

// ---------------------------------------------------------------------------------------------
// Raw navigation sensors (simulator or vehicle drivers -> navigator)
// ---------------------------------------------------------------------------------------------

/// Doppler velocity log bottom-track reading. Service [`crate::services::DVL`], 5 Hz.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("catena::Dvl")]
pub struct Dvl {
    pub header: Header,
    /// Velocity over the ground in the body frame, m/s.
    pub velocity_body_m_s: [f64; 3],
    /// Measurement standard deviation per axis, m/s.
    pub velocity_std_m_s: [f64; 3],
    /// Altitude of the vehicle origin above the seabed, m (valid when `altitude_valid == 1`):
    /// the mean of the beams' values below, as a DVL reports it.
    pub altitude_m: f64,
    /// The same altitude from each beam alone, m: the vertical (world z) extent of the beam's
    /// slant range to its bottom hit, referred to the vehicle origin like `altitude_m`; 0 when
    /// the beam has no return. Janus order: beam `k` points at body azimuth 45 + 90 k deg, so
    /// beams `k` and `k + 2` look opposite ways and their mean is the altitude under the DVL on
    /// any plane seabed. An object on the seabed (a chain link, a rock) shortens the beams
    /// that hit it, and only them.
    pub beam_altitude_m: [f64; 4],
    /// 1 when the velocity is a valid bottom lock, 0 on a dropout.
    pub velocity_valid: u8,
    /// 1 when `altitude_m` holds a valid reading.
    pub altitude_valid: u8,
}

/// Attitude and heading reference system reading. Service [`crate::services::AHRS`], 20 Hz.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("catena::Ahrs")]
pub struct Ahrs {
    pub header: Header,
    pub roll_rad: f64,
    pub pitch_rad: f64,
    /// Heading, 0 = north, positive towards east, wrapped to (-pi, pi].
    pub yaw_rad: f64,
    /// Angular rate in the body frame (p, q, r), rad/s.
    pub rate_body_rad_s: [f64; 3],
    /// Standard deviation of roll, pitch and yaw, rad.
    pub orientation_std_rad: [f64; 3],
}

/// Pressure-sensor depth. Service [`crate::services::DEPTH`], 5 Hz.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("catena::Depth")]
pub struct Depth {
    pub header: Header,
    /// Depth of the vehicle origin below the surface (NED z), m.
    pub depth_m: f64,
    /// Measurement standard deviation, m.
    pub depth_std_m: f64,
}

// ---------------------------------------------------------------------------------------------
// Navigation estimate (navigator -> everyone)
// ---------------------------------------------------------------------------------------------

/// The vehicle's own navigation estimate. Service [`crate::services::NAV`].
///
/// This is what every vehicle-side process uses as "where am I": it drifts from the truth.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("catena::NavState")]
pub struct NavState {
    pub header: Header,
    /// Vehicle origin in the world NED frame, m.
    pub position_ned_m: [f64; 3],
    /// Velocity in the body frame (u, v, w), m/s.
    pub velocity_body_m_s: [f64; 3],
    /// Roll, pitch, yaw, rad (yaw as in [`Ahrs`]).
    pub orientation_rad: [f64; 3],
    /// Angular rate in the body frame (p, q, r), rad/s.
    pub rate_body_rad_s: [f64; 3],
    /// Altitude above what the DVL sees below, m (valid when `altitude_valid == 1`): the
    /// clearance, objects on the seabed included (a chain under the DVL lowers it). The
    /// controller's altitude hold and minimum-altitude limit act on it.
    pub altitude_m: f64,
    /// Altitude above the seabed plane itself, m (valid with `altitude_valid`): objects under
    /// some DVL beams left out (`catena_navigator::filter::seabed_altitude`). What a sonar
    /// image is projected on; 0 from a navigator that does not compute it.
    pub seabed_altitude_m: f64,
    /// Standard deviation of the position estimate, m.
    pub position_std_m: [f64; 3],
    pub altitude_valid: u8,
    /// 1 once the filter has been initialised with depth, AHRS and DVL.
    pub valid: u8,
}

// ---------------------------------------------------------------------------------------------
// Control (executive -> controller -> thrusters)
// ---------------------------------------------------------------------------------------------

/// Controller modes in a [`ControllerGoal`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u8)]
pub enum ControlMode {
    /// Keep the current pose (the pose at the moment hold began).
    Hold = 0,
    /// Go to `pose` (x, y, z, yaw) and stay there.
    Pose = 1,
    /// Track the body-frame twist `twist` (u, v, w, r).
    Twist = 2,
    /// Go to `pose` x, y, z at `max_speed_m_s` along the straight line; yaw from `yaw_mode`.
    Waypoint = 3,
    /// No thrust at all (only valid at the surface or in tests).
    Off = 4,
}

impl ControlMode {
    pub fn from_u8(v: u8) -> Option<Self> {
        Some(match v {
            0 => Self::Hold,
            1 => Self::Pose,
            2 => Self::Twist,
            3 => Self::Waypoint,
            4 => Self::Off,
            _ => return None,
        })
    }
}

/// How yaw is controlled in [`ControlMode::Waypoint`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u8)]
pub enum YawMode {
    /// Face the direction of travel to the waypoint.
    PathTangent = 0,
    /// Hold the absolute yaw `pose[3]`.
    Absolute = 1,
    /// Keep `look_at_ned_m` in the middle of the FLS field of view (the paper's
    /// yaw-rate controller on the farthest perceivable link).
    LookAt = 2,
    /// Track the yaw rate `twist[3]`.
    Rate = 3,
}

impl YawMode {
    pub fn from_u8(v: u8) -> Option<Self> {
        Some(match v {
            0 => Self::PathTangent,
            1 => Self::Absolute,
            2 => Self::LookAt,
            3 => Self::Rate,
            _ => return None,
        })
    }
}

/// A goal for the controller. Service [`crate::services::CONTROLLER_GOAL`].
///
/// The controller holds position when no goal has arrived for 1 s, so a client re-sends its
/// goal at least every 0.5 s.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("catena::ControllerGoal")]
pub struct ControllerGoal {
    pub header: Header,
    /// Client-chosen goal id, echoed in [`ControllerStatus`].
    pub goal_id: u64,
    /// A [`ControlMode`] as u8.
    pub mode: u8,
    /// A [`YawMode`] as u8 (waypoint mode only).
    pub yaw_mode: u8,
    /// 1 to control depth through altitude: `pose[2]` is then the altitude above the seabed, m.
    pub altitude_mode: u8,
    /// Target x, y, z (NED, m) and yaw (rad).
    pub pose: [f64; 4],
    /// Target twist u, v, w (body, m/s) and yaw rate r (rad/s).
    pub twist: [f64; 4],
    /// World point kept in the middle of the FLS view in [`YawMode::LookAt`], NED m.
    pub look_at_ned_m: [f64; 3],
    /// Speed limit along the path, m/s (0 = controller default).
    pub max_speed_m_s: f64,
    /// Distance within which a pose/waypoint counts as reached, m.
    pub tolerance_m: f64,
}

/// Controller feedback. Service [`crate::services::CONTROLLER_STATUS`], every control cycle.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("catena::ControllerStatus")]
pub struct ControllerStatus {
    pub header: Header,
    /// Id of the goal being executed (0 = none, holding after a timeout).
    pub goal_id: u64,
    /// The [`ControlMode`] in force.
    pub mode: u8,
    /// 1 when the pose/waypoint goal is within its tolerance.
    pub reached: u8,
    /// 1 when the vehicle is practically still (|velocity| < 0.02 m/s, |r| < 0.02 rad/s).
    pub stopped: u8,
    /// Bit set of [`SafetyFlag`]s active now.
    pub safety_flags: u32,
    /// Distance to the pose/waypoint goal, m.
    pub distance_m: f64,
    /// Requested wrench X, Y, Z (N) and N (N m), after saturation.
    pub wrench: [f64; 4],
}

/// Bits of [`ControllerStatus::safety_flags`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u32)]
pub enum SafetyFlag {
    MaxDepth = 1,
    MinAltitude = 2,
    Geofence = 4,
    GoalTimeout = 8,
    NavInvalid = 16,
}

/// Thruster setpoints, normalised to [-1, 1] of each thruster's maximum.
/// Service [`crate::services::THRUSTERS`].
///
/// Thruster order (Girona 500): surge port, surge starboard, heave bow, heave stern, sway.
/// The vehicle side zeroes thrust when setpoints stop for 0.5 s.
///
/// Sign convention: setpoint `u` in [-1, 1] gives the thrust `f = f_max * u * |u|` along the
/// thruster's direction, and a positive `u` pushes the vehicle along that direction. Directions
/// (body frame): surge port and surge starboard +x (forward), heave bow and heave stern +z
/// (pushes the vehicle down), sway +y (to starboard). So forward thrust on the port surge
/// thruster alone turns the vehicle to starboard (positive yaw rate in NED). `f_max` and the
/// thruster positions are the controller's and simulator's configuration (100 N by default).
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("catena::ThrusterSetpoints")]
pub struct ThrusterSetpoints {
    pub header: Header,
    pub setpoints: [f64; NUM_THRUSTERS],
}

// ---------------------------------------------------------------------------------------------
// Sonars (simulator or sonar drivers -> perception)
// ---------------------------------------------------------------------------------------------

/// A rigid mounting of a sensor on the vehicle: position of the sensor origin in the body
/// frame (m) and its orientation (roll, pitch, yaw, rad) relative to the body. Positive pitch
/// tilts the sensor DOWN (the paper's 15 deg FLS tilt is `pitch = +0.26`), so the rotation from
/// sensor to body axes is `Rz(yaw) * Ry(-pitch) * Rx(roll)` (note the minus: in a z-down frame a
/// plain `Ry(+pitch)` would tilt the x axis up).
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[repr(C)]
pub struct Mounting {
    pub position_body_m: [f64; 3],
    pub orientation_rad: [f64; 3],
}

/// User header of an FLS frame. Service [`crate::services::FLS`]; the payload is a `[u8]`
/// slice of `num_samples * num_beams` intensities.
///
/// Sample layout is that of a real `.aris` frame: row = range sample (0 = nearest, at
/// `range_start_m`), column = beam, beam 0 the right-most (starboard) beam:
/// `samples[sample * num_beams + beam]`. Sample `i` is at range
/// `range_start_m + (i + 0.5) * (range_end_m - range_start_m) / num_samples`.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("catena::FlsFrameHeader")]
pub struct FlsFrameHeader {
    pub header: Header,
    /// Frame index since the sonar started.
    pub frame_index: u64,
    pub num_beams: u32,
    pub num_samples: u32,
    /// Range window, m (slant range from the sonar origin).
    pub range_start_m: f64,
    pub range_end_m: f64,
    /// Bearing of each beam centre in the sonar frame, positive to starboard, rad
    /// (so beam 0, the right-most, has the largest bearing). Only `num_beams` are used.
    pub beam_bearing_rad: [f32; FLS_MAX_BEAMS],
    /// Elevation aperture (full angle), rad.
    pub elevation_aperture_rad: f64,
    /// Tilt of the sonar below the horizontal, rad (equals `mounting.orientation_rad[1]`).
    pub tilt_rad: f64,
    /// Sonar mounting on the vehicle.
    pub mounting: Mounting,
    /// The vehicle navigation estimate at ping time (what the vehicle believed, not truth).
    pub nav_position_ned_m: [f64; 3],
    pub nav_orientation_rad: [f64; 3],
    /// 1 when the navigation estimate above was valid at ping time.
    pub nav_valid: u8,
    /// Altitude above the seabed from the navigation estimate at ping time, m
    /// (valid when `nav_altitude_valid == 1`): with slant range and bearing it places an echo
    /// on the seabed.
    pub nav_altitude_m: f64,
    pub nav_altitude_valid: u8,
}

impl Default for FlsFrameHeader {
    fn default() -> Self {
        Self {
            header: Header::default(),
            frame_index: 0,
            num_beams: 0,
            num_samples: 0,
            range_start_m: 0.0,
            range_end_m: 0.0,
            beam_bearing_rad: [0.0; FLS_MAX_BEAMS],
            elevation_aperture_rad: 0.0,
            tilt_rad: 0.0,
            mounting: Mounting::default(),
            nav_position_ned_m: [0.0; 3],
            nav_orientation_rad: [0.0; 3],
            nav_valid: 0,
            nav_altitude_m: 0.0,
            nav_altitude_valid: 0,
        }
    }
}

impl FlsFrameHeader {
    /// Number of payload bytes the header announces.
    pub fn payload_len(&self) -> usize {
        self.num_beams as usize * self.num_samples as usize
    }

    /// Checks the header and that `payload_len` bytes of samples came with it.
    pub fn validate_with_payload(&self, payload_len: usize) -> Result<(), InvalidMessage> {
        self.validate()?;
        if payload_len != self.payload_len() {
            return Err(InvalidMessage::PayloadSize {
                expected: self.payload_len(),
                actual: payload_len,
            });
        }
        Ok(())
    }
}

/// One multibeam beam return.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[repr(C)]
pub struct MultibeamBeam {
    /// Beam angle in the sonar's fan plane, rad, 0 = sonar x axis, positive to starboard.
    pub angle_rad: f32,
    /// Range of the first strong return, m (0 = no return).
    pub range_m: f32,
    /// Return intensity, 0..1.
    pub intensity: f32,
}

/// A multibeam (DeltaT-like) scan. Service [`crate::services::MULTIBEAM`], 10 Hz.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("catena::MultibeamScan")]
pub struct MultibeamScan {
    pub header: Header,
    pub scan_index: u64,
    pub num_beams: u32,
    /// Maximum range setting, m.
    pub max_range_m: f32,
    pub beams: [MultibeamBeam; MB_MAX_BEAMS],
    pub mounting: Mounting,
    /// Vehicle navigation estimate at ping time.
    pub nav_position_ned_m: [f64; 3],
    pub nav_orientation_rad: [f64; 3],
    pub nav_valid: u8,
}

impl Default for MultibeamScan {
    fn default() -> Self {
        Self {
            header: Header::default(),
            scan_index: 0,
            num_beams: 0,
            max_range_m: 0.0,
            beams: [MultibeamBeam::default(); MB_MAX_BEAMS],
            mounting: Mounting::default(),
            nav_position_ned_m: [0.0; 3],
            nav_orientation_rad: [0.0; 3],
            nav_valid: 0,
        }
    }
}

// ---------------------------------------------------------------------------------------------
// Perception and planning
// ---------------------------------------------------------------------------------------------

/// Bits of [`LinkDetection::parts`]: which template types made the link.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u32)]
pub enum LinkPart {
    CornerLowerLeft = 1,
    CornerUpperLeft = 2,
    CornerLowerRight = 4,
    CornerUpperRight = 8,
    StraightLeft = 16,
    StraightRight = 32,
}

/// One chain link found by the FLS detector.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[repr(C)]
pub struct LinkDetection {
    /// Link centre in the sonar frame projected on the sonar's horizontal plane:
    /// x forward, y starboard, m.
    pub center_sonar_m: [f64; 2],
    /// Link centre in the world (NED, m), through the navigation estimate at ping time,
    /// on the seabed plane below the vehicle (z = vehicle depth + altitude).
    pub center_world_ned_m: [f64; 3],
    /// Orientation of the link's long axis, rad: in the sonar frame (0 = pointing away from
    /// the sonar) and in the world (0 = north). Modulo pi.
    pub orientation_sonar_rad: f64,
    pub orientation_world_rad: f64,
    /// Mean normalised cross-correlation of the parts, 0..1.
    pub score: f64,
    /// Bit set of [`LinkPart`]s.
    pub parts: u32,
    /// Number of grouped template detections behind this link.
    pub support: u32,
}

/// The link detections of one enhanced image. Service [`crate::services::LINK_DETECTIONS`].
/// Published after every detector cycle, also with `count == 0`, so that "no link in view"
/// is observable.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("catena::LinkDetections")]
pub struct LinkDetections {
    pub header: Header,
    /// Index of the last FLS frame that went into this result.
    pub frame_index: u64,
    pub count: u32,
    pub detections: [LinkDetection; MAX_DETECTIONS],
    /// Vehicle navigation estimate at the time of the last frame.
    pub nav_position_ned_m: [f64; 3],
    pub nav_orientation_rad: [f64; 3],
}

impl Default for LinkDetections {
    fn default() -> Self {
        Self {
            header: Header::default(),
            frame_index: 0,
            count: 0,
            detections: [LinkDetection::default(); MAX_DETECTIONS],
            nav_position_ned_m: [0.0; 3],
            nav_orientation_rad: [0.0; 3],
        }
    }
}

impl LinkDetections {
    pub fn as_slice(&self) -> &[LinkDetection] {
        &self.detections[..(self.count as usize).min(MAX_DETECTIONS)]
    }
}

/// One link waypoint of the planner.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[repr(C)]
pub struct Waypoint {
    /// Waypoint (cluster centroid) in the world, NED m.
    pub position_ned_m: [f64; 3],
    /// Number of detections in the cluster.
    pub support: u32,
    /// 1 once the vehicle has been within the arrival tolerance of it.
    pub visited: u8,
}

/// One chain landmark of the navigation filter.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[repr(C)]
pub struct Landmark {
    /// Centre `(north, east)` in the world, m, in the frame of the published `nav/state`
    /// (the filter's estimate minus the correction not yet released to `nav/state`), so that
    /// a landmark minus the published position is the filter's vehicle-to-link offset.
    pub position_ne_m: [f64; 2],
    /// Standard deviation of the centre per axis (covariance diagonal), m.
    pub std_m: [f64; 2],
    /// Detections that updated the filter through it.
    pub updates: u32,
    /// Identity of the landmark: given when it enters the filter, never reused by the same
    /// navigator, so that a listener can tell how each landmark moved between two maps
    /// (positions and order change as landmarks are corrected and dropped).
    pub id: u32,
}

/// The navigation filter's chain landmarks (EKF-SLAM over the link centres, see
/// `catena_navigator::landmarks`). Service [`crate::services::NAV_LANDMARKS`], published when
/// the landmarks change and at least every second. Its landmarks move together with the
/// vehicle estimate on every correction, unlike link detections placed in the world with the
/// estimate of their own time.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("catena::LandmarkMap")]
pub struct LandmarkMap {
    pub header: Header,
    pub count: u32,
    pub landmarks: [Landmark; MAX_LANDMARKS],
}

impl Default for LandmarkMap {
    fn default() -> Self {
        Self {
            header: Header::default(),
            count: 0,
            landmarks: [Landmark::default(); MAX_LANDMARKS],
        }
    }
}

impl LandmarkMap {
    pub fn as_slice(&self) -> &[Landmark] {
        &self.landmarks[..(self.count as usize).min(MAX_LANDMARKS)]
    }
}

/// The planner's ordered link waypoints. Service [`crate::services::WAYPOINTS`], published on
/// every recomputation and at least at 2 Hz.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("catena::Waypoints")]
pub struct Waypoints {
    pub header: Header,
    pub count: u32,
    /// Index of the waypoint to go to now (== count when all are visited).
    pub current: u32,
    pub waypoints: [Waypoint; MAX_WAYPOINTS],
    /// The farthest perceivable link (for the yaw controller), NED m, valid when `has_farthest`.
    pub farthest_ned_m: [f64; 3],
    pub has_farthest: u8,
    /// Number of detections clustered so far.
    pub detections_total: u32,
    /// Stamp of the newest detection message that contained at least one link, ns (0 = none).
    pub last_detection_ns: u64,
}

impl Default for Waypoints {
    fn default() -> Self {
        Self {
            header: Header::default(),
            count: 0,
            current: 0,
            waypoints: [Waypoint::default(); MAX_WAYPOINTS],
            farthest_ned_m: [0.0; 3],
            has_farthest: 0,
            detections_total: 0,
            last_detection_ns: 0,
        }
    }
}

impl Waypoints {
    pub fn as_slice(&self) -> &[Waypoint] {
        &self.waypoints[..(self.count as usize).min(MAX_WAYPOINTS)]
    }
}

/// Commands to the planner. Service [`crate::services::PLANNER_COMMAND`].
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("catena::PlannerCommand")]
pub struct PlannerCommand {
    pub header: Header,
    /// 0 = none, 1 = reset (forget all detections), 2 = advance (mark current visited).
    pub command: u8,
}

/// One multibeam blob that may be a hanging chain.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[repr(C)]
pub struct Blob {
    /// Blob centre, world NED m.
    pub center_ned_m: [f64; 3],
    pub area_m2: f64,
    /// 4 pi area / perimeter^2, 0..1.
    pub circularity: f64,
    /// Horizontal distance from the vehicle, m.
    pub distance_m: f64,
    pub num_points: u32,
}

/// Multibeam blob hypotheses. Service [`crate::services::BLOBS`].
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("catena::BlobHypotheses")]
pub struct BlobHypotheses {
    pub header: Header,
    pub count: u32,
    pub blobs: [Blob; MAX_BLOBS],
}

impl Default for BlobHypotheses {
    fn default() -> Self {
        Self {
            header: Header::default(),
            count: 0,
            blobs: [Blob::default(); MAX_BLOBS],
        }
    }
}

/// What the executive is doing. Service [`crate::services::MISSION_STATUS`].
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("catena::MissionStatus")]
pub struct MissionStatus {
    pub header: Header,
    /// Phase name set by the tree (blackboard key `phase`), NUL-padded UTF-8.
    pub phase: [u8; NAME_LEN],
    /// 0 running, 1 success, 2 failure.
    pub outcome: u8,
    /// Failure reason code, NUL-padded UTF-8.
    pub reason: [u8; NAME_LEN],
    pub ticks: u64,
}

/// Request to the controller from the executive when it must stop everything (a lost
/// process, Ctrl-C). Carried as a [`ControllerGoal`] with mode `Hold`; listed here for the
/// recorder's schema table only.
pub type HoldRequest = ControllerGoal;

// ---------------------------------------------------------------------------------------------
// Simulator ground truth (sim-only: never read by vehicle software)
// ---------------------------------------------------------------------------------------------

/// True state of the simulated world at one step. Service [`crate::services::SIM_TRUTH`].
///
/// Only evaluation code (reports, `catena eval`) may read this.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("catena::SimTruth")]
pub struct SimTruth {
    pub header: Header,
    /// True vehicle position NED m and orientation (roll, pitch, yaw) rad.
    pub position_ned_m: [f64; 3],
    pub orientation_rad: [f64; 3],
    /// True body velocity (u, v, w) m/s and yaw rate rad/s.
    pub velocity_body_m_s: [f64; 3],
    pub yaw_rate_rad_s: f64,
    /// True altitude above the seabed, m.
    pub altitude_m: f64,
    /// Bit `i` set when link `i` is inside the FLS footprint (at the last FLS frame).
    pub links_in_fls: [u64; MAX_TRUTH_LINKS / 64],
    pub num_links: u32,
    /// Index of the last FLS frame rendered.
    pub fls_frame_index: u64,
}

impl Default for SimTruth {
    fn default() -> Self {
        Self {
            header: Header::default(),
            position_ned_m: [0.0; 3],
            orientation_rad: [0.0; 3],
            velocity_body_m_s: [0.0; 3],
            yaw_rate_rad_s: 0.0,
            altitude_m: 0.0,
            links_in_fls: [0; MAX_TRUTH_LINKS / 64],
            num_links: 0,
            fls_frame_index: 0,
        }
    }
}

// ---------------------------------------------------------------------------------------------
// Validation
// ---------------------------------------------------------------------------------------------

impl Validate for ClockStep {
    fn validate(&self) -> Result<(), InvalidMessage> {
        if self.shutdown > 1 {
            return Err(InvalidMessage::OutOfRange {
                field: "shutdown",
                value: self.shutdown as u64,
                max: 1,
            });
        }
        Ok(())
    }
}
impl Validate for StepDone {
    fn validate(&self) -> Result<(), InvalidMessage> {
        Ok(())
    }
}
impl Validate for Heartbeat {
    fn validate(&self) -> Result<(), InvalidMessage> {
        if NodeState::from_u8(self.state).is_none() {
            return Err(InvalidMessage::OutOfRange {
                field: "state",
                value: self.state as u64,
                max: NodeState::Failed as u64,
            });
        }
        Ok(())
    }
}
impl Validate for Dvl {
    fn validate(&self) -> Result<(), InvalidMessage> {
        finite("velocity_body_m_s", &self.velocity_body_m_s)?;
        finite("velocity_std_m_s", &self.velocity_std_m_s)?;
        finite("altitude_m", &[self.altitude_m])?;
        finite("beam_altitude_m", &self.beam_altitude_m)
    }
}
impl Validate for Ahrs {
    fn validate(&self) -> Result<(), InvalidMessage> {
        finite(
            "orientation",
            &[self.roll_rad, self.pitch_rad, self.yaw_rad],
        )?;
        finite("rate_body_rad_s", &self.rate_body_rad_s)?;
        finite("orientation_std_rad", &self.orientation_std_rad)
    }
}
impl Validate for Depth {
    fn validate(&self) -> Result<(), InvalidMessage> {
        finite("depth_m", &[self.depth_m, self.depth_std_m])
    }
}
impl NavState {
    /// The altitude a sonar image is projected with, m: the seabed plane's
    /// (`seabed_altitude_m`) when the navigator gives it, else the DVL's `altitude_m` (which
    /// drops over objects on the seabed, such as the chain). Valid with `altitude_valid`.
    pub fn projection_altitude_m(&self) -> f64 {
        if self.seabed_altitude_m > 0.0 {
            self.seabed_altitude_m
        } else {
            self.altitude_m
        }
    }
}
impl Validate for NavState {
    fn validate(&self) -> Result<(), InvalidMessage> {
        finite("position_ned_m", &self.position_ned_m)?;
        finite("velocity_body_m_s", &self.velocity_body_m_s)?;
        finite("orientation_rad", &self.orientation_rad)?;
        finite("rate_body_rad_s", &self.rate_body_rad_s)?;
        finite("altitude_m", &[self.altitude_m, self.seabed_altitude_m])?;
        finite("position_std_m", &self.position_std_m)
    }
}
impl Validate for ControllerGoal {
    fn validate(&self) -> Result<(), InvalidMessage> {
        if ControlMode::from_u8(self.mode).is_none() {
            return Err(InvalidMessage::OutOfRange {
                field: "mode",
                value: self.mode as u64,
                max: 4,
            });
        }
        if YawMode::from_u8(self.yaw_mode).is_none() {
            return Err(InvalidMessage::OutOfRange {
                field: "yaw_mode",
                value: self.yaw_mode as u64,
                max: 3,
            });
        }
        finite("pose", &self.pose)?;
        finite("twist", &self.twist)?;
        finite("look_at_ned_m", &self.look_at_ned_m)?;
        finite("max_speed_m_s", &[self.max_speed_m_s, self.tolerance_m])
    }
}
impl Validate for ControllerStatus {
    fn validate(&self) -> Result<(), InvalidMessage> {
        finite("distance_m", &[self.distance_m])?;
        finite("wrench", &self.wrench)
    }
}
impl Validate for ThrusterSetpoints {
    fn validate(&self) -> Result<(), InvalidMessage> {
        finite("setpoints", &self.setpoints)
    }
}
impl Validate for FlsFrameHeader {
    fn validate(&self) -> Result<(), InvalidMessage> {
        count("num_beams", self.num_beams, FLS_MAX_BEAMS)?;
        if self.num_samples as usize > FLS_MAX_SAMPLES {
            return Err(InvalidMessage::OutOfRange {
                field: "num_samples",
                value: self.num_samples as u64,
                max: FLS_MAX_SAMPLES as u64,
            });
        }
        finite(
            "range window",
            &[self.range_start_m, self.range_end_m, self.tilt_rad],
        )?;
        finite32(
            "beam_bearing_rad",
            &self.beam_bearing_rad[..self.num_beams as usize],
        )?;
        finite("mounting.position_body_m", &self.mounting.position_body_m)?;
        finite("mounting.orientation_rad", &self.mounting.orientation_rad)?;
        if self.nav_valid == 1 {
            finite("nav_position_ned_m", &self.nav_position_ned_m)?;
            finite("nav_orientation_rad", &self.nav_orientation_rad)?;
        }
        if self.nav_altitude_valid == 1 {
            finite("nav_altitude_m", &[self.nav_altitude_m])?;
        }
        Ok(())
    }
}
impl Validate for MultibeamScan {
    fn validate(&self) -> Result<(), InvalidMessage> {
        count("num_beams", self.num_beams, MB_MAX_BEAMS)?;
        for b in &self.beams[..self.num_beams as usize] {
            finite32("beams", &[b.angle_rad, b.range_m, b.intensity])?;
        }
        finite32("max_range_m", &[self.max_range_m])?;
        if self.nav_valid == 1 {
            finite("nav_position_ned_m", &self.nav_position_ned_m)?;
            finite("nav_orientation_rad", &self.nav_orientation_rad)?;
        }
        Ok(())
    }
}
impl Validate for LinkDetections {
    fn validate(&self) -> Result<(), InvalidMessage> {
        count("count", self.count, MAX_DETECTIONS)?;
        for d in self.as_slice() {
            finite("center_sonar_m", &d.center_sonar_m)?;
            finite("center_world_ned_m", &d.center_world_ned_m)?;
            finite(
                "orientation",
                &[d.orientation_sonar_rad, d.orientation_world_rad, d.score],
            )?;
        }
        finite("nav_position_ned_m", &self.nav_position_ned_m)?;
        finite("nav_orientation_rad", &self.nav_orientation_rad)
    }
}
impl Validate for LandmarkMap {
    fn validate(&self) -> Result<(), InvalidMessage> {
        count("count", self.count, MAX_LANDMARKS)?;
        for l in self.as_slice() {
            finite("position_ne_m", &l.position_ne_m)?;
            finite("std_m", &l.std_m)?;
        }
        Ok(())
    }
}
impl Validate for Waypoints {
    fn validate(&self) -> Result<(), InvalidMessage> {
        count("count", self.count, MAX_WAYPOINTS)?;
        if self.current > self.count {
            return Err(InvalidMessage::OutOfRange {
                field: "current",
                value: self.current as u64,
                max: self.count as u64,
            });
        }
        for w in self.as_slice() {
            finite("waypoints", &w.position_ned_m)?;
        }
        finite("farthest_ned_m", &self.farthest_ned_m)
    }
}
impl Validate for PlannerCommand {
    fn validate(&self) -> Result<(), InvalidMessage> {
        if self.command > 2 {
            return Err(InvalidMessage::OutOfRange {
                field: "command",
                value: self.command as u64,
                max: 2,
            });
        }
        Ok(())
    }
}
impl Validate for BlobHypotheses {
    fn validate(&self) -> Result<(), InvalidMessage> {
        count("count", self.count, MAX_BLOBS)?;
        for b in &self.blobs[..self.count as usize] {
            finite("center_ned_m", &b.center_ned_m)?;
            finite("blob", &[b.area_m2, b.circularity, b.distance_m])?;
        }
        Ok(())
    }
}
impl Validate for MissionStatus {
    fn validate(&self) -> Result<(), InvalidMessage> {
        Ok(())
    }
}
impl Validate for SimTruth {
    fn validate(&self) -> Result<(), InvalidMessage> {
        finite("position_ned_m", &self.position_ned_m)?;
        finite("orientation_rad", &self.orientation_rad)?;
        finite("velocity_body_m_s", &self.velocity_body_m_s)?;
        finite("truth", &[self.yaw_rate_rad_s, self.altitude_m])?;
        count("num_links", self.num_links, MAX_TRUTH_LINKS)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nan_is_rejected_and_named() {
        let mut d = Depth {
            depth_m: f64::NAN,
            ..Default::default()
        };
        assert_eq!(d.validate(), Err(InvalidMessage::NotFinite("depth_m")));
        d.depth_m = 3.0;
        assert!(d.validate().is_ok());
    }

    #[test]
    fn counts_beyond_capacity_are_rejected() {
        let w = Waypoints {
            count: MAX_WAYPOINTS as u32 + 1,
            ..Default::default()
        };
        assert!(matches!(
            w.validate(),
            Err(InvalidMessage::OutOfRange { field: "count", .. })
        ));
        let f = FlsFrameHeader {
            num_beams: 128,
            num_samples: 4001,
            ..Default::default()
        };
        assert!(f.validate().is_err());
    }

    #[test]
    fn fls_payload_size_must_match() {
        let f = FlsFrameHeader {
            num_beams: 128,
            num_samples: 500,
            range_start_m: 1.0,
            range_end_m: 3.5,
            ..Default::default()
        };
        assert!(f.validate_with_payload(64_000).is_ok());
        assert_eq!(
            f.validate_with_payload(10),
            Err(InvalidMessage::PayloadSize {
                expected: 64_000,
                actual: 10
            })
        );
    }

    #[test]
    fn fixed_strings_round_trip_and_cut_safely() {
        let b: [u8; 2] = fixed_str("héllo");
        assert_eq!(get_str(&b), "h"); // the two-byte char does not fit: cut before it
        let b: [u8; 32] = fixed_str("perception");
        assert_eq!(get_str(&b), "perception");
    }
}
