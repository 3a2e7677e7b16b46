//! `catena node navigator`: the [`Navigator`] on the bus.
//!
//! Every step: take the DVL, AHRS and depth messages of the step, apply them in stamp order
//! (AHRS, then depth, then DVL on equal stamps, so that the orientation is current for the
//! prediction), predict to the step time, apply the step's link detections (chain landmarks,
//! stamped at their ping in the past) and publish the estimate on [`services::NAV`].

use catena_bus::msg::{Ahrs, Depth, Dvl, LandmarkMap, LinkDetections, NavState};
use catena_bus::{services, BusError, BusNode, ClockSource, NodeConfig, ParamError, Params};

use crate::filter::{ConfigError, Navigator, NavigatorConfig, Outcome};

/// Inputs stamped further than this after the step time are dropped, ns.
const MAX_FUTURE_NS: u64 = 1_000_000_000;

/// Default shortest interval between two warnings of one kind, s of bus time.
pub const DEFAULT_WARN_INTERVAL_S: f64 = 10.0;

/// Rate limit for one kind of warning, on bus time: the first event warns, later ones within
/// `interval_ns` are only counted, and the next warning says how many were held back. A
/// vehicle log stays readable when a sensor misbehaves for minutes.
#[derive(Debug, Clone)]
pub struct WarnLimiter {
    interval_ns: u64,
    last_ns: Option<u64>,
    held: u64,
}

impl WarnLimiter {
    pub fn new(interval_ns: u64) -> Self {
        Self {
            interval_ns,
            last_ns: None,
            held: 0,
        }
    }

    /// An event at bus time `now_ns`: `Some(n)` when it should be logged now (`n` = events
    /// held back since the last warning), `None` when it is only counted.
    pub fn event(&mut self, now_ns: u64) -> Option<u64> {
        match self.last_ns {
            Some(t) if now_ns.saturating_sub(t) < self.interval_ns => {
                self.held += 1;
                None
            }
            _ => {
                self.last_ns = Some(now_ns);
                Some(std::mem::take(&mut self.held))
            }
        }
    }
}

/// What one step did besides updating the filter.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct StepReport {
    /// Inputs dropped because they were stamped more than 1 s after the step time.
    pub dropped_future: usize,
    /// Sensors whose states were reset this step (`"depth"` or `"dvl"`), in input order.
    pub resets: Vec<&'static str>,
    /// What the link detections of the step did (summed over the messages).
    pub landmarks: crate::LandmarkReport,
}

/// Why the navigator node stopped.
#[derive(Debug, thiserror::Error)]
pub enum NavigatorError {
    #[error(transparent)]
    Bus(#[from] BusError),
    #[error(transparent)]
    Param(#[from] ParamError),
    #[error(transparent)]
    Config(#[from] ConfigError),
}

/// Every parameter the node reads (see the crate README); any other is refused.
pub const PARAMS: &[&str] = &[
    "initial_north_m",
    "initial_east_m",
    "initial_position_std_m",
    "accel_noise_m_s2",
    "default_depth_std_m",
    "min_depth_std_m",
    "default_dvl_std_m_s",
    "min_dvl_std_m_s",
    "dvl_max_speed_m_s",
    "depth_gate_chi2",
    "dvl_gate_chi2",
    "reset_after_rejections",
    "max_measurement_lag_s",
    "altitude_timeout_s",
    "dvl_beam_pair_gate_m",
    "dvl_max_seabed_slope",
    "max_prediction_step_s",
    "ahrs_timeout_s",
    "dvl_bias_std_m_s",
    "dvl_bias_walk_m_s_sqrt_s",
    "landmarks",
    "landmark_std_m",
    "landmark_gate_chi2",
    "landmark_associate_max_m",
    "landmark_new_min_m",
    "landmark_candidate_radius_m",
    "landmark_promote_count",
    "landmark_candidate_timeout_s",
    "max_landmarks",
    "landmark_max_lag_s",
    "landmark_max_yaw_rate_deg_s",
    "landmark_window_s",
    "landmark_min_interval_s",
    "landmark_max_correction_rate_m_s",
    "warn_interval_s",
    "wall_publish_period_s",
];

/// Builds the filter configuration from `--param` values (see the crate README). A parameter
/// the node does not read is an error that names it (a typo must not pass silently).
pub fn config_from_params(p: &Params) -> Result<NavigatorConfig, NavigatorError> {
    p.check_known(PARAMS)?;
    let d = NavigatorConfig::default();
    let accel = p.get_list("accel_noise_m_s2", &[])?;
    let accel_noise_m_s2 = match accel.len() {
        0 => d.accel_noise_m_s2,
        1 | 3 => {
            let mut v = [0.0; 3];
            for (i, slot) in v.iter_mut().enumerate() {
                let text = &accel[i.min(accel.len() - 1)];
                *slot = text
                    .parse::<f64>()
                    .ok()
                    .filter(|x| x.is_finite())
                    .ok_or_else(|| ParamError::Type {
                        key: "accel_noise_m_s2".into(),
                        expected: "one or three finite numbers (ax,ay,az)",
                        value: p.get("accel_noise_m_s2").unwrap_or_default().to_string(),
                    })?;
            }
            v
        }
        _ => {
            return Err(ParamError::Type {
                key: "accel_noise_m_s2".into(),
                expected: "one or three finite numbers (ax,ay,az)",
                value: p.get("accel_noise_m_s2").unwrap_or_default().to_string(),
            }
            .into())
        }
    };
    let reset = p.get_u64("reset_after_rejections", d.reset_after_rejections as u64)?;
    let cfg = NavigatorConfig {
        initial_position_ne_m: [
            p.get_f64("initial_north_m", d.initial_position_ne_m[0])?,
            p.get_f64("initial_east_m", d.initial_position_ne_m[1])?,
        ],
        initial_position_std_m: p.get_f64("initial_position_std_m", d.initial_position_std_m)?,
        accel_noise_m_s2,
        default_depth_std_m: p.get_f64("default_depth_std_m", d.default_depth_std_m)?,
        min_depth_std_m: p.get_f64("min_depth_std_m", d.min_depth_std_m)?,
        default_dvl_std_m_s: p.get_f64("default_dvl_std_m_s", d.default_dvl_std_m_s)?,
        min_dvl_std_m_s: p.get_f64("min_dvl_std_m_s", d.min_dvl_std_m_s)?,
        dvl_max_speed_m_s: p.get_f64("dvl_max_speed_m_s", d.dvl_max_speed_m_s)?,
        depth_gate_chi2: p.get_f64("depth_gate_chi2", d.depth_gate_chi2)?,
        dvl_gate_chi2: p.get_f64("dvl_gate_chi2", d.dvl_gate_chi2)?,
        reset_after_rejections: u32::try_from(reset).unwrap_or(u32::MAX),
        max_measurement_lag_s: p.get_f64("max_measurement_lag_s", d.max_measurement_lag_s)?,
        altitude_timeout_s: p.get_f64("altitude_timeout_s", d.altitude_timeout_s)?,
        dvl_beam_pair_gate_m: p.get_f64("dvl_beam_pair_gate_m", d.dvl_beam_pair_gate_m)?,
        dvl_max_seabed_slope: p.get_f64("dvl_max_seabed_slope", d.dvl_max_seabed_slope)?,
        max_prediction_step_s: p.get_f64("max_prediction_step_s", d.max_prediction_step_s)?,
        ahrs_timeout_s: p.get_f64("ahrs_timeout_s", d.ahrs_timeout_s)?,
        dvl_bias_std_m_s: p.get_f64("dvl_bias_std_m_s", d.dvl_bias_std_m_s)?,
        dvl_bias_walk_m_s_sqrt_s: p
            .get_f64("dvl_bias_walk_m_s_sqrt_s", d.dvl_bias_walk_m_s_sqrt_s)?,
        landmarks: p.get_bool("landmarks", d.landmarks)?,
        landmark_std_m: p.get_f64("landmark_std_m", d.landmark_std_m)?,
        landmark_gate_chi2: p.get_f64("landmark_gate_chi2", d.landmark_gate_chi2)?,
        landmark_associate_max_m: p
            .get_f64("landmark_associate_max_m", d.landmark_associate_max_m)?,
        landmark_new_min_m: p.get_f64("landmark_new_min_m", d.landmark_new_min_m)?,
        landmark_candidate_radius_m: p
            .get_f64("landmark_candidate_radius_m", d.landmark_candidate_radius_m)?,
        landmark_promote_count: u32::try_from(
            p.get_u64("landmark_promote_count", d.landmark_promote_count.into())?,
        )
        .unwrap_or(u32::MAX),
        landmark_candidate_timeout_s: p.get_f64(
            "landmark_candidate_timeout_s",
            d.landmark_candidate_timeout_s,
        )?,
        max_landmarks: u32::try_from(p.get_u64("max_landmarks", d.max_landmarks.into())?)
            .unwrap_or(u32::MAX),
        landmark_max_lag_s: p.get_f64("landmark_max_lag_s", d.landmark_max_lag_s)?,
        landmark_max_yaw_rate_rad_s: p
            .get_f64(
                "landmark_max_yaw_rate_deg_s",
                d.landmark_max_yaw_rate_rad_s.to_degrees(),
            )?
            .to_radians(),
        landmark_window_s: p.get_f64("landmark_window_s", d.landmark_window_s)?,
        landmark_max_correction_rate_m_s: p.get_f64(
            "landmark_max_correction_rate_m_s",
            d.landmark_max_correction_rate_m_s,
        )?,
        landmark_min_interval_s: p.get_f64("landmark_min_interval_s", d.landmark_min_interval_s)?,
    };
    cfg.validate()?;
    Ok(cfg)
}

/// One input of a step, for ordering.
#[derive(Debug, Clone, Copy)]
enum Input {
    Ahrs(Ahrs),
    Depth(Depth),
    Dvl(Dvl),
}

impl Input {
    fn key(&self) -> (u64, u8, u64) {
        match self {
            Input::Ahrs(m) => (m.header.stamp_ns, 0, m.header.seq),
            Input::Depth(m) => (m.header.stamp_ns, 1, m.header.seq),
            Input::Dvl(m) => (m.header.stamp_ns, 2, m.header.seq),
        }
    }
}

/// One step's inputs.
#[derive(Debug, Clone, Default)]
pub struct StepInputs {
    pub ahrs: Vec<Ahrs>,
    pub depth: Vec<Depth>,
    pub dvl: Vec<Dvl>,
    pub links: Vec<LinkDetections>,
}

/// Applies one step's sensor inputs to the filter in stamp order, predicts to `time_ns`,
/// then applies the link detections (in stamp order). Inputs stamped more than 1 s after
/// `time_ns` are dropped (counted in the report).
pub fn apply_step(nav: &mut Navigator, time_ns: u64, step: StepInputs) -> StepReport {
    let StepInputs {
        ahrs,
        depth,
        dvl,
        mut links,
    } = step;
    let mut inputs: Vec<Input> = ahrs
        .into_iter()
        .map(Input::Ahrs)
        .chain(depth.into_iter().map(Input::Depth))
        .chain(dvl.into_iter().map(Input::Dvl))
        .collect();
    inputs.sort_by_key(Input::key);
    let mut report = StepReport::default();
    for input in inputs {
        if input.key().0 > time_ns.saturating_add(MAX_FUTURE_NS) {
            report.dropped_future += 1;
            continue;
        }
        let out = match input {
            Input::Ahrs(m) => nav.on_ahrs(&m),
            Input::Depth(m) => nav.on_depth(&m),
            Input::Dvl(m) => nav.on_dvl(&m),
        };
        match out {
            Outcome::Rejected(r) => tracing::debug!(?r, ?input, "navigator: input rejected"),
            Outcome::Initialised => tracing::info!(time_ns, "navigator: filter initialised"),
            Outcome::Reset => {
                tracing::debug!(?input, "navigator: states reset");
                report.resets.push(match input {
                    Input::Depth(_) => "depth",
                    _ => "dvl",
                });
            }
            Outcome::Accepted | Outcome::Buffered => {}
        }
    }
    nav.predict_to(time_ns);
    links.sort_by_key(|m| (m.header.stamp_ns, m.header.seq));
    for m in &links {
        if m.header.stamp_ns > time_ns.saturating_add(MAX_FUTURE_NS) {
            report.dropped_future += 1;
            continue;
        }
        let r = nav.on_links(m);
        report.landmarks.updates += r.updates;
        report.landmarks.candidates += r.candidates;
        report.landmarks.added += r.added;
        report.landmarks.rejected += r.rejected;
        if r.added > 0 {
            tracing::debug!(
                landmarks = nav.landmark_count(),
                "navigator: landmark added"
            );
        }
    }
    report
}

/// The estimate as published: the filter state, stamped with the filter time (or the step
/// time before initialisation).
pub fn estimate(nav: &Navigator) -> NavState {
    let mut s = nav.state();
    s.header.step = 0;
    s.header.seq = 0;
    if !nav.is_initialised() {
        s.header.stamp_ns = 0; // the publisher stamps it with the step time
    }
    s
}

/// Publication period on the wall clock (`wall_publish_period_s`, default 0.02 s = 50 Hz),
/// ns; 0 in lockstep, where the estimate goes out every step.
pub fn publish_period_ns(cfg: &NodeConfig, params: &Params) -> Result<u64, NavigatorError> {
    let period_s = params.get_f64("wall_publish_period_s", 0.02)?;
    if !(0.0..=1.0).contains(&period_s) {
        return Err(ParamError::Type {
            key: "wall_publish_period_s".into(),
            expected: "a period within 0..=1 s",
            value: period_s.to_string(),
        }
        .into());
    }
    Ok(match cfg.clock {
        ClockSource::Lockstep => 0,
        ClockSource::Wall { .. } => (period_s * 1e9) as u64,
    })
}

/// Runs the navigator node until the bus shuts down.
pub fn run_node(cfg: &NodeConfig, params: &Params) -> Result<(), NavigatorError> {
    let mut nav = Navigator::new(config_from_params(params)?)?;
    let period_ns = publish_period_ns(cfg, params)?;
    let mut last_publish_ns: Option<u64> = None;
    let mut node = BusNode::open(cfg)?;
    let mut dvl_sub = node.subscriber::<Dvl>(services::DVL)?;
    let mut ahrs_sub = node.subscriber::<Ahrs>(services::AHRS)?;
    let mut depth_sub = node.subscriber::<Depth>(services::DEPTH)?;
    let mut links_sub = node.subscriber::<LinkDetections>(services::LINK_DETECTIONS)?;
    let mut nav_pub = node.publisher::<NavState>(services::NAV)?;
    let mut map_pub = node.publisher::<LandmarkMap>(services::NAV_LANDMARKS)?;
    node.ready()?;
    // The landmark map: when a detection changed it, and at least every second.
    let mut last_map_ns: Option<u64> = None;
    let warn_interval_s = params.get_f64("warn_interval_s", DEFAULT_WARN_INTERVAL_S)?;
    if !(warn_interval_s.is_finite() && warn_interval_s >= 0.0) {
        return Err(ParamError::Type {
            key: "warn_interval_s".into(),
            expected: "a finite interval >= 0 s",
            value: warn_interval_s.to_string(),
        }
        .into());
    }
    let mut reset_warnings = WarnLimiter::new((warn_interval_s * 1e9) as u64);
    let mut dropped_future = 0usize;
    let mut last_status = String::new();
    loop {
        let step = match node.next_step() {
            Ok(Some(step)) => step,
            Ok(None) => break,
            Err(e) if e.is_shutdown() => break,
            Err(e) => return Err(e.into()),
        };
        let inputs = StepInputs {
            ahrs: ahrs_sub.take(&step),
            depth: depth_sub.take(&step),
            dvl: dvl_sub.take(&step),
            links: links_sub.take(&step),
        };
        let report = apply_step(&mut nav, step.time_ns, inputs);
        dropped_future += report.dropped_future;
        for sensor in &report.resets {
            if let Some(held) = reset_warnings.event(step.time_ns) {
                let c = nav.counters();
                tracing::warn!(
                    "navigator: {} consecutive {sensor} readings outside the gate; took the \
                     reading and reset the states it observes ({} resets so far, {held} more \
                     since the last warning; next warning in {warn_interval_s} s at the earliest)",
                    nav.config().reset_after_rejections,
                    c.resets,
                );
            }
        }
        // Wall clock: at the publication rate (half a step early is on time).
        let due = match last_publish_ns {
            None => true,
            Some(t) => step.time_ns.saturating_sub(t) + step.dt_ns / 2 >= period_ns,
        };
        if due {
            nav_pub.publish(&step, &estimate(&nav))?;
            last_publish_ns = Some(step.time_ns);
        }
        let map_changed = report.landmarks.updates > 0 || report.landmarks.added > 0;
        let map_due = last_map_ns.is_none_or(|t| step.time_ns.saturating_sub(t) >= 1_000_000_000);
        if nav.is_initialised() && (map_changed || map_due) {
            map_pub.publish(&step, &nav.landmark_map())?;
            last_map_ns = Some(step.time_ns);
        }
        let c = nav.counters();
        let status = if nav.is_initialised() {
            format!(
                "dvl {}/{} depth {}/{} resets {} future {} landmarks {}",
                c.dvl_accepted,
                c.dvl_accepted + c.dvl_rejected,
                c.depth_accepted,
                c.depth_accepted + c.depth_rejected,
                c.resets,
                dropped_future,
                nav.landmark_count(),
            )
        } else {
            "waiting for depth, AHRS and DVL".to_string()
        };
        if status != last_status {
            node.set_status(&status);
            last_status = status;
        }
        node.step_done(&step)?;
    }
    tracing::info!(counters = ?nav.counters(), "navigator: stopped");
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use catena_bus::msg::Header;

    #[test]
    fn params_build_the_config_and_name_bad_values() {
        let p =
            Params::parse(["initial_north_m=10", "accel_noise_m_s2=0.2,0.3,0.4"]).expect("params");
        let c = config_from_params(&p).expect("config");
        assert_eq!(c.initial_position_ne_m, [10.0, 0.0]);
        assert_eq!(c.accel_noise_m_s2, [0.2, 0.3, 0.4]);
        let p = Params::parse(["accel_noise_m_s2=0.5"]).expect("params");
        assert_eq!(
            config_from_params(&p).expect("config").accel_noise_m_s2,
            [0.5; 3]
        );
        for bad in [
            "accel_noise_m_s2=1,2",
            "accel_noise_m_s2=x",
            "dvl_gate_chi2=abc",
        ] {
            let p = Params::parse([bad]).expect("params");
            let key = bad.split('=').next().unwrap_or_default();
            let err = config_from_params(&p).expect_err(bad).to_string();
            assert!(err.contains(key), "{err}");
        }
        let p = Params::parse(["landmark_std=0.1"]).expect("params");
        let err = config_from_params(&p).expect_err("typo").to_string();
        assert!(
            err.contains("'landmark_std'") && err.contains("landmark_std_m"),
            "{err}"
        );
        let p = Params::parse(["seed=4", "world=harbor-horizontal"]).expect("params");
        assert!(config_from_params(&p).is_ok(), "launcher params pass");
        let p = Params::parse(["altitude_timeout_s=-1"]).expect("params");
        assert!(config_from_params(&p)
            .expect_err("negative")
            .to_string()
            .contains("altitude_timeout_s"));
        let wall = NodeConfig::new(
            "navigator",
            "t",
            ClockSource::Wall {
                period: std::time::Duration::from_millis(10),
            },
        );
        let lock = NodeConfig::lockstep("navigator", "t");
        assert_eq!(
            publish_period_ns(&wall, &Params::new()).expect("ok"),
            20_000_000
        );
        assert_eq!(publish_period_ns(&lock, &Params::new()).expect("ok"), 0);
        let p = Params::parse(["wall_publish_period_s=5"]).expect("params");
        assert!(publish_period_ns(&wall, &p).is_err());
    }

    #[test]
    fn warnings_are_rate_limited_on_bus_time() {
        let mut w = WarnLimiter::new(10_000_000_000);
        assert_eq!(w.event(1_000_000_000), Some(0));
        assert_eq!(w.event(2_000_000_000), None);
        assert_eq!(w.event(10_999_999_999), None);
        assert_eq!(w.event(11_000_000_000), Some(2));
        assert_eq!(w.event(12_000_000_000), None);
        assert_eq!(w.event(30_000_000_000), Some(1));
        // Interval 0: every event warns.
        let mut all = WarnLimiter::new(0);
        assert_eq!(all.event(5), Some(0));
        assert_eq!(all.event(5), Some(0));
    }

    #[test]
    fn a_step_reports_the_sensors_it_reset() {
        let mut nav = Navigator::new(NavigatorConfig::default()).expect("config");
        let h = |ns| Header {
            step: 1,
            stamp_ns: ns,
            seq: 0,
        };
        let dvl = |ns| Dvl {
            header: h(ns),
            velocity_valid: 1,
            ..Default::default()
        };
        let depth = |ns, d| Depth {
            header: h(ns),
            depth_m: d,
            depth_std_m: 0.01,
        };
        let ahrs = |ns| Ahrs {
            header: h(ns),
            ..Default::default()
        };
        let inputs = |t, d| StepInputs {
            ahrs: vec![ahrs(t)],
            depth: vec![depth(t, d)],
            dvl: vec![dvl(t)],
            links: Vec::new(),
        };
        apply_step(&mut nav, 0, inputs(0, 5.0));
        // A depth sensor that jumps by 2 m and stays there: rejected, then trusted.
        let mut resets = Vec::new();
        for k in 1..=12u64 {
            let t = k * 200_000_000;
            let r = apply_step(&mut nav, t, inputs(t, 7.0));
            resets.extend(r.resets);
        }
        assert_eq!(resets, vec!["depth"]);
        assert!((estimate(&nav).position_ned_m[2] - 7.0).abs() < 0.05);
    }

    #[test]
    fn a_step_applies_inputs_in_stamp_order_and_drops_future_ones() {
        let mut nav = Navigator::new(NavigatorConfig::default()).expect("config");
        let h = |ns| Header {
            step: 1,
            stamp_ns: ns,
            seq: 0,
        };
        let ahrs = vec![Ahrs {
            header: h(10),
            yaw_rad: 0.5,
            ..Default::default()
        }];
        let depth = vec![
            Depth {
                header: h(10),
                depth_m: 3.0,
                depth_std_m: 0.01,
            },
            Depth {
                header: h(5_000_000_000),
                depth_m: 99.0,
                depth_std_m: 0.01,
            },
        ];
        let dvl = vec![Dvl {
            header: h(10),
            velocity_body_m_s: [0.1, 0.0, 0.0],
            velocity_valid: 1,
            ..Default::default()
        }];
        let inputs = StepInputs {
            ahrs,
            depth,
            dvl,
            links: Vec::new(),
        };
        let report = apply_step(&mut nav, 100_000_000, inputs);
        assert_eq!(report.dropped_future, 1);
        assert!(report.resets.is_empty());
        let s = estimate(&nav);
        assert_eq!(s.valid, 1);
        assert_eq!(s.header.stamp_ns, 100_000_000);
        assert!((s.position_ned_m[2] - 3.0).abs() < 1e-9);
        // Moved 0.1 m/s for ~0.1 s along yaw 0.5.
        assert!((s.position_ned_m[0] - 0.01 * 0.5f64.cos()).abs() < 1e-4);
        assert!((s.position_ned_m[1] - 0.01 * 0.5f64.sin()).abs() < 1e-4);
    }
}
