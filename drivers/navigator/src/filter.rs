//! The navigation filter: an extended Kalman filter in the style of COLA2's navigator.
//!
//! State `x = [x y z u v w]`: vehicle origin position in the world NED frame (m) and the
//! vehicle velocity in the **body** frame (m/s). Orientation is not a state: it is an input
//! taken from the AHRS, as on the Girona 500.
//!
//! - Prediction (constant velocity): `p' = p + R(rpy) v dt`, `v' = v`, with continuous white
//!   body-frame acceleration noise of spectral density `diag(sigma_a^2)` (velocity variance
//!   grows by `sigma_a^2` per second, independent of the prediction step). The orientation used over an interval is the latest AHRS reading at its
//!   start (piecewise constant; every AHRS message first predicts up to its own stamp).
//! - Updates: depth (`z`), DVL bottom velocity (`u v w`), each checked by a Mahalanobis gate
//!   (`y^T S^-1 y <= chi2`). DVL readings faster than `dvl_max_speed_m_s` or without bottom
//!   lock are rejected before the gate. After `reset_after_rejections` consecutive gate
//!   rejections of one sensor the filter trusts that sensor again and re-initialises the
//!   corresponding states (a filter that rejects everything forever is worse than a jump).
//! - Initialisation: once a depth, an AHRS and a valid DVL velocity have been seen. Horizontal
//!   position starts at [`NavigatorConfig::initial_position_ne_m`] (a surface GPS fix on the
//!   real vehicle) with [`NavigatorConfig::initial_position_std_m`]. Before that the published
//!   state has `valid = 0`.
//! - Altitude, two of them. `altitude_m` is the DVL's (the mean of its beams: the clearance
//!   over whatever lies below, a chain included); `seabed_altitude_m` is the seabed plane's,
//!   from the beams ([`seabed_altitude`]: the mean of an opposite pair is exact on any plane
//!   seabed; when the beams disagree, an object shortened those that hit it and the two
//!   deepest are used). A valid reading fixes both depths (`z + altitude`); for `altitude_timeout_s` after it the altitude is derived from that
//!   seabed depth and the current depth estimate (flat-seabed hold), then it is flagged invalid.
//!
//! Invariant: the state and covariance are always finite; every input goes through
//! [`Validate`] and a rejected input leaves the filter unchanged.

use catena_bus::msg::{Ahrs, Depth, Dvl, Header, NavState, Validate};

use nalgebra::{DMatrix, DVector, Matrix3, Rotation3, SMatrix, SVector, Vector3};
use serde::{Deserialize, Serialize};

type Vec9 = SVector<f64, 9>;
type Mat9 = SMatrix<f64, 9, 9>;

/// Process noise of one prediction step of `dt_s` for body-frame white acceleration noise of
/// spectral density `sigma^2` per axis (continuous white-noise acceleration model, discretised
/// exactly for a constant rotation `r`): `Q_vv = S dt`, `Q_pv = R S dt^2/2`,
/// `Q_pp = R S R^T dt^3/3`. The covariance added over an interval does not depend on how it is
/// split into steps (the node predicts every 10 ms lockstep step; a per-step "piecewise constant
/// acceleration" noise would shrink with the step and lock the DVL out behind the gate).
/// The DVL bias states random-walk with `bias_walk^2 dt` per axis.
fn process_noise(r: &Matrix3<f64>, sigma: &[f64; 3], bias_walk: f64, dt_s: f64) -> Mat9 {
    let s = Matrix3::from_diagonal(&Vector3::from(*sigma).map(|v| v * v));
    let mut q = Mat9::zeros();
    let pv = r * s * (0.5 * dt_s * dt_s);
    q.fixed_view_mut::<3, 3>(0, 0)
        .copy_from(&(r * s * r.transpose() * (dt_s * dt_s * dt_s / 3.0)));
    q.fixed_view_mut::<3, 3>(0, 3).copy_from(&pv);
    q.fixed_view_mut::<3, 3>(3, 0).copy_from(&pv.transpose());
    q.fixed_view_mut::<3, 3>(3, 3).copy_from(&(s * dt_s));
    q.fixed_view_mut::<3, 3>(6, 6)
        .copy_from(&(Matrix3::identity() * (bias_walk * bias_walk * dt_s)));
    q
}

/// One measurement against the joint state: what the gate and the update both need, computed
/// once (`P H^T` is the costly part, `n^2 m` for `n` states and `m` measured values).
pub(crate) struct Innovation {
    /// `y = z - h(x)`.
    pub(crate) y: DVector<f64>,
    pht: DMatrix<f64>,
    s: DMatrix<f64>,
    s_inv: DMatrix<f64>,
    /// Squared Mahalanobis distance `y^T S^-1 y`.
    pub(crate) d2: f64,
}

impl Innovation {
    /// `None` when `S = H P H^T + R` cannot be inverted or the distance is not finite.
    pub(crate) fn new(
        p: &DMatrix<f64>,
        h: &DMatrix<f64>,
        r: &DMatrix<f64>,
        y: DVector<f64>,
    ) -> Option<Innovation> {
        let pht = p * h.transpose();
        let s = h * &pht + r;
        let s_inv = s.clone().try_inverse()?;
        let d2 = (y.transpose() * &s_inv * &y)[(0, 0)];
        d2.is_finite().then_some(Innovation {
            y,
            pht,
            s,
            s_inv,
            d2,
        })
    }
}

/// Upper bound on the substeps of one prediction.
const MAX_SUBSTEPS: f64 = 1000.0;

/// Chi-square value of 1 degree of freedom at 99.9 %.
pub const CHI2_1DOF_999: f64 = 10.828;
/// Chi-square value of 2 degrees of freedom at 99.9 %.
pub const CHI2_2DOF_999: f64 = 13.816;
/// Chi-square value of 3 degrees of freedom at 99.9 %.
pub const CHI2_3DOF_999: f64 = 16.266;

/// Filter parameters. Units in the names; defaults documented on [`Default`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct NavigatorConfig {
    /// Initial horizontal position (north, east), world NED m.
    pub initial_position_ne_m: [f64; 2],
    /// Standard deviation of the initial horizontal position, m.
    pub initial_position_std_m: f64,
    /// White acceleration noise of the prediction, per body axis, as the square root of its
    /// spectral density, m/s^2/sqrt(Hz): the velocity variance grows by `accel_noise^2` per
    /// second of prediction, whatever the step.
    pub accel_noise_m_s2: [f64; 3],
    /// Depth standard deviation used when a message carries none (<= 0), m.
    pub default_depth_std_m: f64,
    /// Floor on the depth standard deviation, m.
    pub min_depth_std_m: f64,
    /// DVL standard deviation used when a message carries none (<= 0), m/s.
    pub default_dvl_std_m_s: f64,
    /// Floor on the DVL standard deviation, m/s.
    pub min_dvl_std_m_s: f64,
    /// DVL readings whose speed exceeds this are rejected, m/s (COLA2: 1.2).
    pub dvl_max_speed_m_s: f64,
    /// Mahalanobis gate (squared distance) for depth updates (1 dof).
    pub depth_gate_chi2: f64,
    /// Mahalanobis gate (squared distance) for DVL updates (3 dof).
    pub dvl_gate_chi2: f64,
    /// After this many consecutive gate rejections of one sensor, accept it and reset its states.
    pub reset_after_rejections: u32,
    /// Measurements older than the filter time by more than this are dropped, s; younger
    /// ones are applied at the filter time.
    pub max_measurement_lag_s: f64,
    /// A held altitude is flagged invalid this long after the last valid DVL altitude, s.
    pub altitude_timeout_s: f64,
    /// Tolerance of the plane test on the DVL beams ([`seabed_altitude`]), m: two
    /// opposite-beam pairs whose means differ by more disagree (an object on the seabed
    /// shortened some beams, and only the two deepest are used).
    pub dvl_beam_pair_gate_m: f64,
    /// Steepest seabed the DVL beams are averaged on ([`seabed_altitude`]); a larger spread
    /// of the beams is an object under some of them.
    pub dvl_max_seabed_slope: f64,
    /// A single prediction longer than this is split into steps of at most this length, s.
    pub max_prediction_step_s: f64,
    /// The estimate is flagged invalid while the newest AHRS reading is older than this, s
    /// (without heading the position cannot be propagated; the filter keeps running and
    /// becomes valid again with the next AHRS reading).
    pub ahrs_timeout_s: f64,
    /// Prior standard deviation of the constant DVL velocity bias, per body axis, m/s (a bias
    /// state per axis; unobservable from the DVL alone, it is what makes dead reckoning drift,
    /// and the chain landmarks estimate it).
    pub dvl_bias_std_m_s: f64,
    /// Random walk of the DVL bias, m/s/sqrt(s).
    pub dvl_bias_walk_m_s_sqrt_s: f64,
    /// Chain links as navigation landmarks (see [`crate::landmarks`]): the link detections of
    /// the FLS detector correct the position once a link has been seen again. Only for links
    /// that lie still on the seabed (a hanging chain moves and is not projected on the seabed).
    pub landmarks: bool,
    /// Standard deviation of one link detection relative to the vehicle, per horizontal axis, m.
    pub landmark_std_m: f64,
    /// Mahalanobis gate (squared distance) of a landmark update (2 dof).
    pub landmark_gate_chi2: f64,
    /// A detection is associated with the nearest landmark within this distance, m (the
    /// second nearest must be at least twice as far).
    pub landmark_associate_max_m: f64,
    /// A detection farther than this from every landmark starts or feeds a candidate, m;
    /// between the two distances it is ignored as ambiguous.
    pub landmark_new_min_m: f64,
    /// Detections within this distance of a candidate's mean feed it, m.
    pub landmark_candidate_radius_m: f64,
    /// A candidate seen this many times becomes a landmark.
    pub landmark_promote_count: u32,
    /// A candidate not seen for this long is forgotten, s.
    pub landmark_candidate_timeout_s: f64,
    /// At most this many landmarks in the state; the one seen longest ago is dropped
    /// (marginalised) for a new one.
    pub max_landmarks: u32,
    /// Detections stamped longer than this before the filter time are dropped, s (the
    /// detector's latency; the position history is kept this long).
    pub landmark_max_lag_s: f64,
    /// Detections whose ping, or the `landmark_window_s` before it (the frames the detector
    /// averaged), saw the AHRS yaw rate above this are not used, rad/s.
    pub landmark_max_yaw_rate_rad_s: f64,
    /// See `landmark_max_yaw_rate_rad_s`, s.
    pub landmark_window_s: f64,
    /// Landmark corrections reach the published position at most this fast, m/s.
    pub landmark_max_correction_rate_m_s: f64,
    /// A landmark updates the filter at most once in this long, s (0 = with every detection).
    /// A link's detections from one detector cycle to the next share most of their grouping
    /// window and their range-dependent error, so they are not independent measurements.
    pub landmark_min_interval_s: f64,
}

impl Default for NavigatorConfig {
    /// Defaults for a Girona 500 with an RDI DVL (5 Hz, ~0.01 m/s), a pressure sensor (5 Hz,
    /// ~0.01 m) and a Tritech AHRS (20 Hz), see `shared/notes/vehicle-and-sensors.md`.
    fn default() -> Self {
        Self {
            initial_position_ne_m: [0.0, 0.0],
            initial_position_std_m: 0.01,
            // The vehicle accelerates at up to ~1.4 m/s^2 in surge and heave (2 x 100 N on
            // ~147 kg incl. added mass), 0.7 m/s^2 in sway. With 0.3 m/s^2/sqrt(Hz) the velocity
            // uncertainty grows by 0.13 m/s between two 5 Hz DVL readings, so a full-thrust
            // change (0.27 m/s in 0.2 s) passes the gate (squared distance ~4 per axis), while a
            // jump of 0.8 m/s, beyond what the thrusters can do, does not.
            accel_noise_m_s2: [0.3, 0.3, 0.3],
            default_depth_std_m: 0.02,
            min_depth_std_m: 0.001,
            default_dvl_std_m_s: 0.02,
            min_dvl_std_m_s: 0.001,
            dvl_max_speed_m_s: 1.2,
            depth_gate_chi2: CHI2_1DOF_999,
            dvl_gate_chi2: CHI2_3DOF_999,
            reset_after_rejections: 10,
            max_measurement_lag_s: 0.5,
            altitude_timeout_s: 2.0,
            // Each beam range has ~1 cm of noise: two pair means differ by < 3 cm on a plane
            // seabed; a flat link (0.13 m high) under one beam takes 6 cm off its pair.
            dvl_beam_pair_gate_m: 0.03,
            // 5 % (3 deg): harbour floors; the simulated harbour slopes 0.4 %.
            dvl_max_seabed_slope: 0.05,
            max_prediction_step_s: 0.1,
            ahrs_timeout_s: 1.0,
            // RDI Explorer class DVLs: a few mm/s of bias over a run.
            dvl_bias_std_m_s: 0.005,
            dvl_bias_walk_m_s_sqrt_s: 1e-4,
            // A link centre is found within ~3-4 cm in the simulated harbour (nav-corrected
            // per-link error of the run report); frames of one link are correlated, hence 5 cm.
            landmarks: true,
            landmark_std_m: 0.05,
            landmark_gate_chi2: CHI2_2DOF_999,
            // Links are ~0.5 m apart (pitch 4d, d = 0.13 m): 0.2 m associates, beyond 0.35 m
            // is another link.
            landmark_associate_max_m: 0.2,
            landmark_new_min_m: 0.35,
            landmark_candidate_radius_m: 0.1,
            landmark_promote_count: 3,
            landmark_candidate_timeout_s: 10.0,
            max_landmarks: 48,
            landmark_max_lag_s: 3.0,
            // Detections placed 10-25 cm off (against 4 cm) came from frames averaged while
            // the vehicle yawed at 3-6 deg/s (harbour run, seed 1).
            landmark_max_yaw_rate_rad_s: 3f64.to_radians(),
            landmark_window_s: 1.0,
            // 2.5 mm per frame at 8 frames/s: below what the frame registration notices.
            landmark_max_correction_rate_m_s: 0.02,
            // 1.5 s helps with ideal navigation sensors but, on the README's 14 runs with the
            // realistic ones, visited 163 links of 210 against 182 (README of this crate).
            landmark_min_interval_s: 0.0,
        }
    }
}

/// A problem in a [`NavigatorConfig`].
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ConfigError {
    #[error("navigator config `{field}`: {problem}")]
    Invalid {
        field: &'static str,
        problem: String,
    },
}

impl NavigatorConfig {
    /// Checks that every value is finite and in its meaningful range.
    pub fn validate(&self) -> Result<(), ConfigError> {
        fn positive(field: &'static str, v: f64) -> Result<(), ConfigError> {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(ConfigError::Invalid {
                    field,
                    problem: format!("expected a finite value > 0, got {v}"),
                })
            }
        }
        for v in self.initial_position_ne_m {
            if !v.is_finite() {
                return Err(ConfigError::Invalid {
                    field: "initial_position_ne_m",
                    problem: format!("expected finite values, got {v}"),
                });
            }
        }
        positive("initial_position_std_m", self.initial_position_std_m)?;
        for a in self.accel_noise_m_s2 {
            positive("accel_noise_m_s2", a)?;
        }
        positive("default_depth_std_m", self.default_depth_std_m)?;
        positive("min_depth_std_m", self.min_depth_std_m)?;
        positive("default_dvl_std_m_s", self.default_dvl_std_m_s)?;
        positive("min_dvl_std_m_s", self.min_dvl_std_m_s)?;
        positive("dvl_max_speed_m_s", self.dvl_max_speed_m_s)?;
        positive("depth_gate_chi2", self.depth_gate_chi2)?;
        positive("dvl_gate_chi2", self.dvl_gate_chi2)?;
        positive("max_measurement_lag_s", self.max_measurement_lag_s)?;
        positive("altitude_timeout_s", self.altitude_timeout_s)?;
        positive("dvl_beam_pair_gate_m", self.dvl_beam_pair_gate_m)?;
        positive("dvl_max_seabed_slope", self.dvl_max_seabed_slope)?;
        positive("max_prediction_step_s", self.max_prediction_step_s)?;
        positive("ahrs_timeout_s", self.ahrs_timeout_s)?;
        positive("dvl_bias_std_m_s", self.dvl_bias_std_m_s)?;
        positive("dvl_bias_walk_m_s_sqrt_s", self.dvl_bias_walk_m_s_sqrt_s)?;
        positive("landmark_std_m", self.landmark_std_m)?;
        positive("landmark_gate_chi2", self.landmark_gate_chi2)?;
        positive("landmark_associate_max_m", self.landmark_associate_max_m)?;
        positive(
            "landmark_candidate_radius_m",
            self.landmark_candidate_radius_m,
        )?;
        positive(
            "landmark_candidate_timeout_s",
            self.landmark_candidate_timeout_s,
        )?;
        positive("landmark_max_lag_s", self.landmark_max_lag_s)?;
        positive(
            "landmark_max_yaw_rate_rad_s",
            self.landmark_max_yaw_rate_rad_s,
        )?;
        positive("landmark_window_s", self.landmark_window_s)?;
        if !(self.landmark_min_interval_s.is_finite() && self.landmark_min_interval_s >= 0.0) {
            return Err(ConfigError::Invalid {
                field: "landmark_min_interval_s",
                problem: format!(
                    "expected a finite value >= 0, got {}",
                    self.landmark_min_interval_s
                ),
            });
        }
        positive(
            "landmark_max_correction_rate_m_s",
            self.landmark_max_correction_rate_m_s,
        )?;
        if !(self.landmark_new_min_m.is_finite()
            && self.landmark_new_min_m >= self.landmark_associate_max_m)
        {
            return Err(ConfigError::Invalid {
                field: "landmark_new_min_m",
                problem: format!(
                    "expected a finite value >= landmark_associate_max_m ({}), got {}",
                    self.landmark_associate_max_m, self.landmark_new_min_m
                ),
            });
        }
        for (field, v) in [
            ("landmark_promote_count", self.landmark_promote_count),
            ("max_landmarks", self.max_landmarks),
        ] {
            if v == 0 {
                return Err(ConfigError::Invalid {
                    field,
                    problem: "expected at least 1".into(),
                });
            }
        }
        if self.reset_after_rejections == 0 {
            return Err(ConfigError::Invalid {
                field: "reset_after_rejections",
                problem: "expected at least 1".into(),
            });
        }
        Ok(())
    }
}

/// What the filter did with one input.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Outcome {
    /// Used to update the state (or the orientation input).
    Accepted,
    /// Stored; the filter is waiting for the other sensors to initialise.
    Buffered,
    /// The filter was initialised with this input.
    Initialised,
    /// Accepted after `reset_after_rejections` consecutive rejections: states reset.
    Reset,
    /// Not used; the state is unchanged.
    Rejected(Rejection),
}

/// Why an input was not used.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Rejection {
    /// A field was NaN/infinite or a count out of range ([`Validate`]).
    Invalid,
    /// DVL without bottom lock.
    Dropout,
    /// DVL speed above `dvl_max_speed_m_s`.
    TooFast { speed_m_s: f64 },
    /// Outside the Mahalanobis gate.
    Gated { mahalanobis2: f64 },
    /// Stamped more than `max_measurement_lag_s` before the filter time.
    Stale { lag_s: f64 },
    /// The innovation covariance could not be inverted or the update was not finite.
    Numerical,
}

/// Counters of what happened to the inputs, for the node's status line and tests.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Counters {
    pub dvl_accepted: u64,
    pub dvl_rejected: u64,
    pub depth_accepted: u64,
    pub depth_rejected: u64,
    pub ahrs_accepted: u64,
    pub ahrs_rejected: u64,
    pub resets: u64,
    /// Link detections that updated the position through a landmark.
    pub landmark_updates: u64,
    /// Link detections refused: outside the gate, ambiguous, stale or invalid.
    pub landmark_rejected: u64,
    /// Candidates promoted to landmarks.
    pub landmarks_added: u64,
}

#[derive(Debug, Clone, Copy)]
struct Orientation {
    rpy: [f64; 3],
    rate: [f64; 3],
    stamp_ns: u64,
}

/// The joint state: the 6 vehicle states, then 2 per chain landmark (north, east, m).
#[derive(Debug, Clone)]
pub(crate) struct Filter {
    pub(crate) x: DVector<f64>,
    pub(crate) p: DMatrix<f64>,
    pub(crate) t_ns: u64,
}

/// Number of vehicle states at the head of the joint state: position (3), body velocity (3),
/// DVL velocity bias (3, body frame).
pub(crate) const NV: usize = 9;

/// The vehicle navigator. Feed it sensor messages in stamp order and ask for the state.
#[derive(Debug, Clone)]
pub struct Navigator {
    pub(crate) cfg: NavigatorConfig,
    pub(crate) filter: Option<Filter>,
    orientation: Option<Orientation>,
    /// Latest depth (value, std, stamp) seen before initialisation.
    first_depth: Option<(f64, f64, u64)>,
    /// Latest valid DVL (velocity, std, stamp) seen before initialisation.
    first_dvl: Option<([f64; 3], [f64; 3], u64)>,
    /// What the last valid DVL altitude says lies below.
    seabed: Option<SeabedFix>,
    depth_rejections_in_row: u32,
    dvl_rejections_in_row: u32,
    pub(crate) counters: Counters,
    /// Chain landmarks in the state (same order as the state blocks) and their candidates.
    pub(crate) landmarks: crate::landmarks::LandmarkMap,
}

fn stamp_s(ns: u64) -> f64 {
    ns as f64 * 1e-9
}

fn rotation(rpy: [f64; 3]) -> Matrix3<f64> {
    *Rotation3::from_euler_angles(rpy[0], rpy[1], rpy[2]).matrix()
}

fn wrap_pi(a: f64) -> f64 {
    let w =
        (a + std::f64::consts::PI).rem_euclid(2.0 * std::f64::consts::PI) - std::f64::consts::PI;
    if w <= -std::f64::consts::PI {
        w + 2.0 * std::f64::consts::PI
    } else {
        w
    }
}

impl Navigator {
    /// A navigator waiting for its first depth, AHRS and DVL readings.
    pub fn new(cfg: NavigatorConfig) -> Result<Self, ConfigError> {
        cfg.validate()?;
        Ok(Self {
            cfg,
            filter: None,
            orientation: None,
            first_depth: None,
            first_dvl: None,
            seabed: None,
            depth_rejections_in_row: 0,
            dvl_rejections_in_row: 0,
            counters: Counters::default(),
            landmarks: crate::landmarks::LandmarkMap::default(),
        })
    }

    pub fn config(&self) -> &NavigatorConfig {
        &self.cfg
    }

    /// True once depth, AHRS and DVL have initialised the filter.
    pub fn is_initialised(&self) -> bool {
        self.filter.is_some()
    }

    pub fn counters(&self) -> Counters {
        self.counters
    }

    /// Filter time, ns (None before initialisation).
    pub fn time_ns(&self) -> Option<u64> {
        self.filter.as_ref().map(|f| f.t_ns)
    }

    /// Estimated DVL velocity bias, body frame, m/s (None before initialisation).
    pub fn dvl_bias_m_s(&self) -> Option<[f64; 3]> {
        self.filter.as_ref().map(|f| [f.x[6], f.x[7], f.x[8]])
    }

    /// State vector `[x y z u v w]` (None before initialisation).
    pub fn state_vector(&self) -> Option<[f64; 6]> {
        self.filter.as_ref().map(|f| {
            let mut out = [0.0; 6];
            out.copy_from_slice(&f.x.as_slice()[..6]);
            out
        })
    }

    /// Covariance, row-major (None before initialisation).
    pub fn covariance(&self) -> Option<[[f64; 6]; 6]> {
        self.filter.as_ref().map(|f| {
            let mut out = [[0.0; 6]; 6];
            for (i, row) in out.iter_mut().enumerate() {
                for (j, v) in row.iter_mut().enumerate() {
                    *v = f.p[(i, j)];
                }
            }
            out
        })
    }

    /// Predicts the state forward to `t_ns` (no-op when `t_ns` is not after the filter time
    /// or before initialisation).
    pub fn predict_to(&mut self, t_ns: u64) {
        let Some(o) = self.orientation else { return };
        let Some(f) = self.filter.as_mut() else {
            return;
        };
        if t_ns <= f.t_ns {
            return;
        }
        let total = stamp_s(t_ns - f.t_ns);
        // Substeps of at most max_prediction_step_s, but never more than MAX_SUBSTEPS (a long
        // gap is then predicted with longer substeps rather than stalling the process).
        let steps = (total / self.cfg.max_prediction_step_s)
            .ceil()
            .clamp(1.0, MAX_SUBSTEPS);
        let dt = total / steps;
        let r = rotation(o.rpy);
        let mut fm = Mat9::identity();
        fm.fixed_view_mut::<3, 3>(0, 3).copy_from(&(r * dt));
        let q = process_noise(
            &r,
            &self.cfg.accel_noise_m_s2,
            self.cfg.dvl_bias_walk_m_s_sqrt_s,
            dt,
        );
        // Only the vehicle block moves: P_vv -> F P_vv F^T + Q, P_vl -> F P_vl (landmarks
        // are static), applied over the substeps.
        let mut x = Vec9::from_iterator(f.x.rows(0, NV).iter().copied());
        let mut p = Mat9::from_iterator(f.p.view((0, 0), (NV, NV)).iter().copied());
        let mut f_total = Mat9::identity();
        for _ in 0..steps as u64 {
            x = fm * x;
            p = fm * p * fm.transpose() + q;
            f_total = fm * f_total;
        }
        p = (p + p.transpose()) * 0.5;
        let n = f.x.len();
        let cross = if n > NV {
            Some(f_total * f.p.view((0, NV), (NV, n - NV)))
        } else {
            None
        };
        let finite = x.iter().all(|v| v.is_finite())
            && p.iter().all(|v| v.is_finite())
            && cross
                .as_ref()
                .is_none_or(|c| c.iter().all(|v| v.is_finite()));
        if finite {
            f.x.rows_mut(0, NV).copy_from(&x);
            f.p.view_mut((0, 0), (NV, NV)).copy_from(&p);
            if let Some(c) = cross {
                f.p.view_mut((0, NV), (NV, n - NV)).copy_from(&c);
                f.p.view_mut((NV, 0), (n - NV, NV))
                    .copy_from(&c.transpose());
            }
        } else {
            tracing::error!(
                "navigator: prediction produced a non-finite state; kept the previous one"
            );
        }
        f.t_ns = t_ns;
        let position_ne_m = [f.x[0], f.x[1]];
        self.landmarks
            .release(self.cfg.landmark_max_correction_rate_m_s * total);
        let keep_ns = ((self.cfg.landmark_max_lag_s + self.cfg.landmark_window_s) * 1e9) as u64;
        self.landmarks
            .record(t_ns, position_ne_m, o.rate[2], keep_ns);
    }

    /// Brings the filter to a measurement stamp: predicts forward, or accepts a small lag.
    fn align(&mut self, stamp_ns: u64) -> Result<(), Rejection> {
        if let Some(t_ns) = self.time_ns() {
            if stamp_ns < t_ns {
                let lag_s = stamp_s(t_ns - stamp_ns);
                if lag_s > self.cfg.max_measurement_lag_s {
                    return Err(Rejection::Stale { lag_s });
                }
            } else {
                self.predict_to(stamp_ns);
            }
        }
        Ok(())
    }

    /// AHRS reading: the orientation input of the prediction.
    pub fn on_ahrs(&mut self, m: &Ahrs) -> Outcome {
        if m.validate().is_err() {
            self.counters.ahrs_rejected += 1;
            return Outcome::Rejected(Rejection::Invalid);
        }
        if let Err(r) = self.align(m.header.stamp_ns) {
            self.counters.ahrs_rejected += 1;
            return Outcome::Rejected(r);
        }
        self.orientation = Some(Orientation {
            rpy: [
                wrap_pi(m.roll_rad),
                wrap_pi(m.pitch_rad),
                wrap_pi(m.yaw_rad),
            ],
            rate: m.rate_body_rad_s,
            stamp_ns: m.header.stamp_ns,
        });
        self.counters.ahrs_accepted += 1;
        if self.filter.is_none() {
            return self.try_initialise(m.header.stamp_ns);
        }
        Outcome::Accepted
    }

    /// Pressure depth: updates `z`.
    pub fn on_depth(&mut self, m: &Depth) -> Outcome {
        if m.validate().is_err() {
            self.counters.depth_rejected += 1;
            return Outcome::Rejected(Rejection::Invalid);
        }
        let std = if m.depth_std_m > 0.0 {
            m.depth_std_m.max(self.cfg.min_depth_std_m)
        } else {
            self.cfg.default_depth_std_m
        };
        if self.filter.is_none() {
            self.first_depth = Some((m.depth_m, std, m.header.stamp_ns));
            self.counters.depth_accepted += 1;
            return self.try_initialise(m.header.stamp_ns);
        }
        if let Err(r) = self.align(m.header.stamp_ns) {
            self.counters.depth_rejected += 1;
            return Outcome::Rejected(r);
        }
        let h = self.selector(&[2]);
        let z = DVector::from_element(1, m.depth_m);
        let r = DMatrix::from_element(1, 1, std * std);
        let out = self.update(&h, &z, &r, self.cfg.depth_gate_chi2, |nav| {
            &mut nav.depth_rejections_in_row
        });
        self.count(out, true);
        out
    }

    /// DVL reading: updates the body velocity; the altitude feeds the seabed-depth hold.
    pub fn on_dvl(&mut self, m: &Dvl) -> Outcome {
        if m.validate().is_err() {
            self.counters.dvl_rejected += 1;
            return Outcome::Rejected(Rejection::Invalid);
        }
        let out = self.dvl_velocity(m);
        if m.altitude_valid == 1 && m.altitude_m > 0.0 {
            // After the velocity update, so that the held seabed depth uses the newest depth.
            let z = match (self.filter.as_ref(), self.first_depth) {
                (Some(f), _) => Some(f.x[2]),
                (None, Some((d, _, _))) => Some(d),
                _ => None,
            };
            if let Some(z) = z {
                let plane_m = seabed_altitude(
                    m,
                    self.cfg.dvl_beam_pair_gate_m,
                    self.cfg.dvl_max_seabed_slope,
                )
                .unwrap_or(m.altitude_m);
                self.seabed = Some(SeabedFix {
                    below_depth_m: z + m.altitude_m,
                    plane_depth_m: z + plane_m,
                    stamp_ns: m.header.stamp_ns,
                });
            }
        }
        out
    }

    fn dvl_velocity(&mut self, m: &Dvl) -> Outcome {
        if m.velocity_valid != 1 {
            self.counters.dvl_rejected += 1;
            return Outcome::Rejected(Rejection::Dropout);
        }
        let v = Vector3::from(m.velocity_body_m_s);
        let speed = v.norm();
        if speed > self.cfg.dvl_max_speed_m_s {
            self.counters.dvl_rejected += 1;
            return Outcome::Rejected(Rejection::TooFast { speed_m_s: speed });
        }
        let mut std = [0.0; 3];
        for (s, &ms) in std.iter_mut().zip(&m.velocity_std_m_s) {
            *s = if ms > 0.0 {
                ms.max(self.cfg.min_dvl_std_m_s)
            } else {
                self.cfg.default_dvl_std_m_s
            };
        }
        if self.filter.is_none() {
            self.first_dvl = Some((m.velocity_body_m_s, std, m.header.stamp_ns));
            self.counters.dvl_accepted += 1;
            return self.try_initialise(m.header.stamp_ns);
        }
        if let Err(r) = self.align(m.header.stamp_ns) {
            self.counters.dvl_rejected += 1;
            return Outcome::Rejected(r);
        }
        // The DVL measures velocity plus its bias.
        let mut h = self.selector(&[3, 4, 5]);
        for k in 0..3 {
            h[(k, 6 + k)] = 1.0;
        }
        let r = DMatrix::from_diagonal(&DVector::from_iterator(3, std.iter().map(|s| s * s)));
        let z = DVector::from_column_slice(v.as_slice());
        let out = self.update(&h, &z, &r, self.cfg.dvl_gate_chi2, |nav| {
            &mut nav.dvl_rejections_in_row
        });
        self.count(out, false);
        out
    }

    fn count(&mut self, out: Outcome, depth: bool) {
        let accepted = matches!(out, Outcome::Accepted | Outcome::Reset);
        match (depth, accepted) {
            (true, true) => self.counters.depth_accepted += 1,
            (true, false) => self.counters.depth_rejected += 1,
            (false, true) => self.counters.dvl_accepted += 1,
            (false, false) => self.counters.dvl_rejected += 1,
        }
        if out == Outcome::Reset {
            self.counters.resets += 1;
        }
    }

    /// A measurement matrix that selects the given states of the joint state, one per row.
    fn selector(&self, states: &[usize]) -> DMatrix<f64> {
        let n = self.filter.as_ref().map_or(NV, |f| f.x.len());
        let mut h = DMatrix::zeros(states.len(), n);
        for (row, &col) in states.iter().enumerate() {
            h[(row, col)] = 1.0;
        }
        h
    }

    /// Gated linear update of a measurement that observes states directly (`h` is a selector
    /// over the joint state). A reset re-initialises the selected states only.
    fn update(
        &mut self,
        h: &DMatrix<f64>,
        z: &DVector<f64>,
        r: &DMatrix<f64>,
        gate: f64,
        in_row: impl Fn(&mut Self) -> &mut u32,
    ) -> Outcome {
        let Some(f) = self.filter.as_ref() else {
            return Outcome::Rejected(Rejection::Numerical);
        };
        let Some(innovation) = Innovation::new(&f.p, h, r, z - h * &f.x) else {
            return Outcome::Rejected(Rejection::Numerical);
        };
        let d2 = innovation.d2;
        if d2 > gate {
            let limit = self.cfg.reset_after_rejections;
            let n = in_row(self);
            *n += 1;
            if *n < limit {
                return Outcome::Rejected(Rejection::Gated { mahalanobis2: d2 });
            }
            *n = 0;
            // Persistent disagreement: the filter, not the sensor, is wrong. Take the
            // measurement as the new value of the observed states. (The node reports resets
            // at WARN level, rate-limited.)
            tracing::debug!(
                mahalanobis2 = d2,
                "navigator: {limit} consecutive gate rejections; resetting the observed states"
            );
            let Some(f) = self.filter.as_mut() else {
                return Outcome::Rejected(Rejection::Numerical);
            };
            let dim = f.x.len();
            for k in 0..h.nrows() {
                let Some(i) = (0..dim).find(|&i| h[(k, i)] != 0.0) else {
                    continue;
                };
                f.x[i] = z[k];
                f.p.row_mut(i).fill(0.0);
                f.p.column_mut(i).fill(0.0);
                f.p[(i, i)] = r[(k, k)];
            }
            return Outcome::Reset;
        }
        *in_row(self) = 0;
        match self.apply_update(&innovation) {
            Some(_) => Outcome::Accepted,
            None => Outcome::Rejected(Rejection::Numerical),
        }
    }

    /// The Kalman update of the joint state (`P -= K S K^T`, symmetrised) with an innovation
    /// computed against the current state. Returns the state correction `K y`, or `None`
    /// (state unchanged) when it is not finite.
    pub(crate) fn apply_update(&mut self, inn: &Innovation) -> Option<DVector<f64>> {
        let f = self.filter.as_mut()?;
        let k = &inn.pht * &inn.s_inv;
        let dx = &k * &inn.y;
        let x = &f.x + &dx;
        let mut p = &f.p - &k * (&inn.s * k.transpose());
        p = (&p + p.transpose()) * 0.5;
        let ok = x.iter().all(|v| v.is_finite())
            && p.iter().all(|v| v.is_finite())
            && (0..p.nrows()).all(|i| p[(i, i)] >= 0.0);
        if !ok {
            return None;
        }
        f.x = x;
        f.p = p;
        Some(dx)
    }

    fn try_initialise(&mut self, stamp_ns: u64) -> Outcome {
        let (Some(_), Some((z, z_std, tz)), Some((v, v_std, tv))) =
            (self.orientation, self.first_depth, self.first_dvl)
        else {
            return Outcome::Buffered;
        };
        let mut x = DVector::zeros(NV);
        x[0] = self.cfg.initial_position_ne_m[0];
        x[1] = self.cfg.initial_position_ne_m[1];
        x[2] = z;
        x[3] = v[0];
        x[4] = v[1];
        x[5] = v[2];
        let ps = self.cfg.initial_position_std_m;
        let b2 = self.cfg.dvl_bias_std_m_s * self.cfg.dvl_bias_std_m_s;
        let p = DMatrix::from_diagonal(&DVector::from_column_slice(&[
            ps * ps,
            ps * ps,
            z_std * z_std,
            v_std[0] * v_std[0] + b2,
            v_std[1] * v_std[1] + b2,
            v_std[2] * v_std[2] + b2,
            b2,
            b2,
            b2,
        ]));
        let mut p = p;
        for k in 0..3 {
            // v = reading - bias: the first velocity is anti-correlated with the bias.
            p[(3 + k, 6 + k)] = -b2;
            p[(6 + k, 3 + k)] = -b2;
        }
        let t_ns = stamp_ns.max(tz).max(tv);
        let (north_m, east_m) = (x[0], x[1]);
        self.filter = Some(Filter { x, p, t_ns });
        tracing::info!(north_m, east_m, depth_m = z, "navigator initialised");
        Outcome::Initialised
    }

    /// The navigation estimate at the filter time (`valid = 0` before initialisation and while
    /// the AHRS is silent for longer than `ahrs_timeout_s`; before initialisation
    /// the position holds the configured initial position and the last depth, if any).
    /// `header` is left at its default except `stamp_ns` (the filter time).
    pub fn state(&self) -> NavState {
        let mut s = NavState::default();
        if let Some(o) = self.orientation {
            s.orientation_rad = o.rpy;
            s.rate_body_rad_s = o.rate;
        }
        match &self.filter {
            Some(f) => {
                s.header = Header {
                    stamp_ns: f.t_ns,
                    ..Header::default()
                };
                let pending = self.landmarks.pending_ne_m();
                s.position_ned_m = [f.x[0] - pending[0], f.x[1] - pending[1], f.x[2]];
                s.velocity_body_m_s = [f.x[3], f.x[4], f.x[5]];
                for i in 0..3 {
                    s.position_std_m[i] = f.p[(i, i)].max(0.0).sqrt();
                }
                let ahrs_age_s = self.orientation.map_or(f64::INFINITY, |o| {
                    stamp_s(f.t_ns.saturating_sub(o.stamp_ns))
                });
                s.valid = u8::from(ahrs_age_s <= self.cfg.ahrs_timeout_s);
                if let Some(fix) = self.seabed {
                    let age_s = stamp_s(f.t_ns.saturating_sub(fix.stamp_ns));
                    (s.altitude_m, s.seabed_altitude_m) = fix.altitudes_at(f.x[2]);
                    s.altitude_valid = u8::from(age_s <= self.cfg.altitude_timeout_s);
                }
            }
            None => {
                s.position_ned_m[0] = self.cfg.initial_position_ne_m[0];
                s.position_ned_m[1] = self.cfg.initial_position_ne_m[1];
                if let Some((z, z_std, t)) = self.first_depth {
                    s.position_ned_m[2] = z;
                    s.position_std_m[2] = z_std;
                    s.header.stamp_ns = t;
                }
                s.position_std_m[0] = self.cfg.initial_position_std_m;
                s.position_std_m[1] = self.cfg.initial_position_std_m;
                if let (Some(fix), Some((z, _, _))) = (self.seabed, self.first_depth) {
                    (s.altitude_m, s.seabed_altitude_m) = fix.altitudes_at(z);
                }
                s.valid = 0;
            }
        }
        s
    }
}

/// Depths (world z, m) fixed by one valid DVL altitude; later altitudes are these minus the
/// current depth estimate (the flat-seabed hold).
#[derive(Debug, Clone, Copy)]
struct SeabedFix {
    /// Of what the DVL saw below, objects on the seabed included (`altitude_m`).
    below_depth_m: f64,
    /// Of the seabed plane, objects left out ([`seabed_altitude`]).
    plane_depth_m: f64,
    stamp_ns: u64,
}

impl SeabedFix {
    /// `(altitude_m, seabed_altitude_m)` of a vehicle at depth `z_m`.
    fn altitudes_at(&self, z_m: f64) -> (f64, f64) {
        (
            (self.below_depth_m - z_m).max(0.0),
            (self.plane_depth_m - z_m).max(0.0),
        )
    }
}

/// Altitude of the vehicle origin above the seabed from one DVL reading, m; `None` when the
/// reading has none.
///
/// On a plane seabed of slope `s` the four Janus beams (30 deg off the vertical) lie within
/// `1.155 x altitude x s` of each other and the mean of each opposite pair (`k`, `k + 2`) is
/// the altitude under the DVL. A chain link or a rock shortens only the beams that hit it
/// (following a chain, one or both rear beams often land on it). So the four are averaged
/// when they look like a plane no steeper than `max_slope` (the two pair means within
/// `gate_m`, the spread within `1.155 x altitude x max_slope + gate_m`); otherwise the two
/// deepest beams are the seabed: exact if they are opposite, off by about
/// `altitude x slope x 0.41` if they are adjacent. With fewer than two beams (a driver that
/// reports only the mean) the reported `altitude_m` is used.
pub fn seabed_altitude(m: &Dvl, gate_m: f64, max_slope: f64) -> Option<f64> {
    if m.altitude_valid != 1 {
        return None;
    }
    let b = m.beam_altitude_m;
    // Beams with a return, deepest first (0 = no return sorts last).
    let mut deep = b;
    deep.sort_by(|x, y| y.total_cmp(x));
    let returns = deep.iter().filter(|&&x| x > 0.0).count();
    let alt = if returns == 4 {
        let mean = 0.25 * deep.iter().sum::<f64>();
        let pairs_agree = (0.5 * (b[0] + b[2]) - 0.5 * (b[1] + b[3])).abs() <= gate_m;
        let spread_ok = deep[0] - deep[3] <= 1.155 * mean * max_slope + gate_m;
        if pairs_agree && spread_ok {
            mean
        } else {
            0.5 * (deep[0] + deep[1])
        }
    } else if returns >= 2 {
        0.5 * (deep[0] + deep[1])
    } else {
        m.altitude_m
    };
    (alt.is_finite() && alt > 0.0).then_some(alt)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A DVL reading over a plane seabed `z = seabed + sx x + sy y` (world = body, level
    /// vehicle, DVL at the origin `altitude` above the seabed), beams at 30 deg from the
    /// vertical; `short[k]` is taken off beam k's vertical range (an object under it).
    fn beams_over_plane(altitude: f64, sx: f64, sy: f64, short: [f64; 4]) -> Dvl {
        let t = 30f64.to_radians().tan();
        let mut b = [0.0; 4];
        for (k, out) in b.iter_mut().enumerate() {
            let az = std::f64::consts::FRAC_PI_4 + k as f64 * std::f64::consts::FRAC_PI_2;
            let (dx, dy) = (t * az.cos(), t * az.sin());
            // Vertical range h along (dx h, dy h, h) to the plane: h = alt + sx dx h + sy dy h.
            *out = altitude / (1.0 - sx * dx - sy * dy) - short[k];
        }
        Dvl {
            altitude_m: b.iter().sum::<f64>() / 4.0,
            beam_altitude_m: b,
            altitude_valid: 1,
            ..Default::default()
        }
    }

    #[test]
    fn seabed_altitude_is_exact_on_a_sloping_plane_and_ignores_an_object_under_one_beam() {
        // 5 % slope: the beams differ by ~6 cm, the opposite pairs agree within 1.5 mm.
        let m = beams_over_plane(1.0, 0.05, -0.03, [0.0; 4]);
        let a = seabed_altitude(&m, 0.03, 0.05).expect("altitude");
        assert!((a - 1.0).abs() < 0.003, "{a}");
        // A link 0.13 m high under beam 1: the DVL's mean is 3 cm short, the estimate is not.
        let m = beams_over_plane(1.0, 0.0, 0.0, [0.0, 0.13, 0.0, 0.0]);
        assert!((m.altitude_m - 0.9675).abs() < 1e-9);
        let a = seabed_altitude(&m, 0.03, 0.05).expect("altitude");
        assert!((a - 1.0).abs() < 1e-9, "{a}");
        // Both rear beams on the chain (one from each pair), 1 % slope: the two front beams.
        let m = beams_over_plane(1.0, 0.01, 0.0, [0.0, 0.4, 0.45, 0.0]);
        let a = seabed_altitude(&m, 0.03, 0.05).expect("altitude");
        assert!((a - 1.0).abs() < 0.006, "{a}");
    }

    #[test]
    fn seabed_altitude_falls_back_to_the_reported_mean_and_refuses_invalid_readings() {
        let only_mean = Dvl {
            altitude_m: 1.2,
            altitude_valid: 1,
            ..Default::default()
        };
        assert_eq!(seabed_altitude(&only_mean, 0.03, 0.05), Some(1.2));
        // One beam: the reported mean.
        let one = Dvl {
            beam_altitude_m: [1.1, 0.0, 0.0, 0.0],
            ..only_mean
        };
        assert_eq!(seabed_altitude(&one, 0.03, 0.05), Some(1.2));
        let invalid = Dvl {
            altitude_valid: 0,
            ..only_mean
        };
        assert_eq!(seabed_altitude(&invalid, 0.03, 0.05), None);
    }

    #[test]
    fn wrap_keeps_angles_in_half_open_interval() {
        use std::f64::consts::PI;
        assert!((wrap_pi(3.0 * PI) - PI).abs() < 1e-12);
        assert!((wrap_pi(-PI) - PI).abs() < 1e-12);
        assert!((wrap_pi(0.5) - 0.5).abs() < 1e-12);
        assert!((wrap_pi(-7.0) - (-7.0 + 2.0 * PI)).abs() < 1e-12);
    }

    #[test]
    fn rotation_matches_ned_yaw_convention() {
        // Yaw +90 deg (facing east): body forward maps to world east.
        let r = rotation([0.0, 0.0, std::f64::consts::FRAC_PI_2]);
        let v = r * Vector3::new(1.0, 0.0, 0.0);
        assert!((v - Vector3::new(0.0, 1.0, 0.0)).norm() < 1e-12);
        // Positive pitch (nose up): forward motion goes up, i.e. negative z (down is +z).
        let r = rotation([0.0, 0.2, 0.0]);
        let v = r * Vector3::new(1.0, 0.0, 0.0);
        assert!(v.z < 0.0);
    }

    #[test]
    fn invalid_config_is_refused_with_the_field_named() {
        let cfg = NavigatorConfig {
            dvl_gate_chi2: f64::NAN,
            ..Default::default()
        };
        let err = Navigator::new(cfg).unwrap_err();
        assert!(err.to_string().contains("dvl_gate_chi2"), "{err}");
    }
}
