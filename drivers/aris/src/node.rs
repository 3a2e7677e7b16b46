//! `catena node aris-replay`: publishes a recorded `.aris` file on the FLS service
//! ([`catena_bus::services::FLS`]) as if the sonar were pinging now.
//!
//! Parameters (`--param key=value`):
//! - `file` (required): the recording.
//! - `rate` (default 1): playback speed; frame `k` goes out when `(t_k - t_0) / rate` of bus
//!   time has passed since the first step (`t_k` = recorded ping time). Recorded times that go
//!   backwards or jump by more than 10 s are replaced by one frame period (`1 / FrameRate`).
//! - `loop` (default false): start again after the last frame; otherwise the node keeps
//!   stepping and publishes nothing more.
//! - `start_frame` (default 0), `end_frame` (default: the last frame): the frames played.
//! - `tilt_deg` (default 15), `aperture_deg` (default 14), `mount_x_m`, `mount_y_m`,
//!   `mount_z_m` (default 0): the mounting of the sonar on the vehicle, which a recording does
//!   not store; they go into every [`FlsFrameHeader`].
//!
//! The latest navigation estimate ([`catena_bus::services::NAV`]) is stamped into each frame
//! header when one is being published. Frames that fail to read are logged, counted in the
//! node status and skipped.

use std::path::PathBuf;

use catena_bus::msg::{FlsFrameHeader, Mounting, NavState, FLS_MAX_BEAMS, FLS_MAX_SAMPLES};
use catena_bus::{services, BusError, BusNode, NodeConfig, ParamError, Params};

use crate::file::{ArisError, ArisFile, ArisFrame};

/// Why the replay node stopped or could not start.
#[derive(Debug, thiserror::Error)]
pub enum ArisNodeError {
    #[error(transparent)]
    Bus(#[from] BusError),
    #[error(transparent)]
    Param(#[from] ParamError),
    #[error(transparent)]
    Aris(#[from] ArisError),
    #[error("param '{key}': {value} {problem}")]
    Config {
        key: &'static str,
        value: String,
        problem: String,
    },
}

/// Replay settings (see the module documentation for the parameters).
#[derive(Debug, Clone, PartialEq)]
pub struct ReplayConfig {
    pub file: PathBuf,
    pub rate: f64,
    pub looping: bool,
    pub start_frame: usize,
    pub end_frame: Option<usize>,
    pub tilt_rad: f64,
    pub aperture_rad: f64,
    pub mount_position_body_m: [f64; 3],
}

fn bad(key: &'static str, value: impl ToString, problem: &str) -> ArisNodeError {
    ArisNodeError::Config {
        key,
        value: value.to_string(),
        problem: problem.to_string(),
    }
}

/// The parameters this node reads (any other is refused by name, the launcher's aside).
pub const PARAMS: &[&str] = &[
    "file",
    "rate",
    "loop",
    "start_frame",
    "end_frame",
    "tilt_deg",
    "aperture_deg",
    "mount_x_m",
    "mount_y_m",
    "mount_z_m",
];

impl ReplayConfig {
    /// Reads and checks the parameters.
    pub fn from_params(p: &Params) -> Result<ReplayConfig, ArisNodeError> {
        p.check_known(PARAMS)?;
        let file = p.get_str("file", "")?;
        if file.is_empty() {
            return Err(ParamError::Missing("file".into()).into());
        }
        let rate = p.get_f64("rate", 1.0)?;
        if !(rate.is_finite() && (0.01..=100.0).contains(&rate)) {
            return Err(bad("rate", rate, "is outside 0.01..=100"));
        }
        let tilt_deg = p.get_f64("tilt_deg", 15.0)?;
        if !(tilt_deg.is_finite() && (0.0..=90.0).contains(&tilt_deg)) {
            return Err(bad("tilt_deg", tilt_deg, "is outside 0..=90 deg"));
        }
        let aperture_deg = p.get_f64("aperture_deg", 14.0)?;
        if !(aperture_deg.is_finite() && (1.0..=30.0).contains(&aperture_deg)) {
            return Err(bad("aperture_deg", aperture_deg, "is outside 1..=30 deg"));
        }
        let mut mount = [0.0; 3];
        for (slot, key) in mount
            .iter_mut()
            .zip(["mount_x_m", "mount_y_m", "mount_z_m"])
        {
            *slot = p.get_f64(key, 0.0)?;
            if !(slot.is_finite() && slot.abs() <= 5.0) {
                let k: &'static str = match key {
                    "mount_x_m" => "mount_x_m",
                    "mount_y_m" => "mount_y_m",
                    _ => "mount_z_m",
                };
                return Err(bad(k, *slot, "is outside -5..=5 m"));
            }
        }
        let start_frame = p.get_u64("start_frame", 0)? as usize;
        let end_frame = if p.contains("end_frame") {
            Some(p.get_u64("end_frame", 0)? as usize)
        } else {
            None
        };
        if let Some(end) = end_frame {
            if end < start_frame {
                return Err(bad(
                    "end_frame",
                    end,
                    &format!("is before start_frame {start_frame}"),
                ));
            }
        }
        Ok(ReplayConfig {
            file: PathBuf::from(file),
            rate,
            looping: p.get_bool("loop", false)?,
            start_frame,
            end_frame,
            tilt_rad: tilt_deg.to_radians(),
            aperture_rad: aperture_deg.to_radians(),
            mount_position_body_m: mount,
        })
    }
}

/// The replay schedule, independent of the bus: which frames are due at a given bus time.
#[derive(Debug)]
pub struct Replay {
    cfg: ReplayConfig,
    file: ArisFile,
    /// Last frame played (inclusive).
    last: usize,
    /// Next frame to read.
    next: usize,
    /// The frame read ahead, with its playback offset from the start of the pass, ns.
    pending: Option<(ArisFrame, u64)>,
    /// Bus time at which the current pass started, ns.
    pass_start_ns: Option<u64>,
    /// Recorded time, playback offset and frame period (ns) of the previous frame of the pass.
    prev: Option<(u64, u64, u64)>,
    /// Frames published and skipped (unreadable), and passes completed.
    pub published: u64,
    pub skipped: u64,
    pub passes: u64,
    frame_index: u64,
}

impl Replay {
    pub fn open(cfg: ReplayConfig) -> Result<Replay, ArisNodeError> {
        let file = ArisFile::open(&cfg.file)?;
        let info = file.info();
        if info.num_beams > FLS_MAX_BEAMS || info.num_samples > FLS_MAX_SAMPLES {
            return Err(bad(
                "file",
                cfg.file.display(),
                &format!(
                    "has {} beams x {} samples; the bus carries at most {FLS_MAX_BEAMS} x {FLS_MAX_SAMPLES}",
                    info.num_beams, info.num_samples
                ),
            ));
        }
        let count = file.frame_count();
        if cfg.start_frame >= count {
            return Err(bad(
                "start_frame",
                cfg.start_frame,
                &format!("is beyond the last frame ({} frames in the file)", count),
            ));
        }
        let last = cfg.end_frame.unwrap_or(count - 1).min(count - 1);
        Ok(Replay {
            next: cfg.start_frame,
            last,
            cfg,
            file,
            pending: None,
            pass_start_ns: None,
            prev: None,
            published: 0,
            skipped: 0,
            passes: 0,
            frame_index: 0,
        })
    }

    pub fn file(&self) -> &ArisFile {
        &self.file
    }

    /// True when every frame has been played and the replay does not loop.
    pub fn finished(&self) -> bool {
        self.pending.is_none() && self.next > self.last && !self.cfg.looping
    }

    /// Reads the next readable frame into `pending`, computing its playback offset.
    fn read_ahead(&mut self) {
        while self.pending.is_none() {
            if self.next > self.last {
                if !self.cfg.looping {
                    return;
                }
                // Next pass: starts one frame period after the last frame of this one.
                self.passes += 1;
                self.next = self.cfg.start_frame;
                if let (Some(start), Some((_, off, period))) = (self.pass_start_ns, self.prev) {
                    self.pass_start_ns = Some(start + off + period);
                }
                self.prev = None;
            }
            let i = self.next;
            self.next += 1;
            match self.file.read_frame(i) {
                Ok(frame) => {
                    let period = self.period_ns(&frame);
                    let offset = match self.prev {
                        None => 0,
                        Some((t_prev, off_prev, _)) => {
                            let dt_us = frame.time_us.wrapping_sub(t_prev);
                            if frame.time_us > t_prev && dt_us <= 10_000_000 {
                                off_prev + (dt_us as f64 * 1e3 / self.cfg.rate) as u64
                            } else {
                                off_prev + period
                            }
                        }
                    };
                    self.prev = Some((frame.time_us, offset, period));
                    self.pending = Some((frame, offset));
                }
                Err(e) => {
                    tracing::warn!("aris-replay: skipping frame: {e}");
                    self.skipped += 1;
                    if self.skipped > 10 * (self.last + 1 - self.cfg.start_frame) as u64 {
                        // Every frame of a loop is bad: stop trying.
                        self.cfg.looping = false;
                        self.next = self.last + 1;
                        return;
                    }
                }
            }
        }
    }

    /// One frame period at the playback rate, ns (from the frame's recorded frame rate, or 8 fps).
    fn period_ns(&self, frame: &ArisFrame) -> u64 {
        let fps = Some(frame.frame_rate_hz)
            .filter(|r| r.is_finite() && (0.1..=100.0).contains(r))
            .unwrap_or(8.0);
        (1e9 / fps / self.cfg.rate) as u64
    }

    /// Every frame due at bus time `time_ns`, as bus headers (without nav) and samples.
    pub fn due(&mut self, time_ns: u64) -> Vec<(FlsFrameHeader, Vec<u8>)> {
        let start = *self.pass_start_ns.get_or_insert(time_ns);
        let mut out = Vec::new();
        loop {
            self.read_ahead();
            let Some((_, offset)) = &self.pending else {
                break;
            };
            let start = self.pass_start_ns.unwrap_or(start);
            if start + offset > time_ns {
                break;
            }
            if let Some((frame, _)) = self.pending.take() {
                out.push((self.header(&frame), frame.samples));
                self.published += 1;
                self.frame_index += 1;
            }
        }
        out
    }

    fn header(&self, f: &ArisFrame) -> FlsFrameHeader {
        let mut h = FlsFrameHeader {
            frame_index: self.frame_index,
            num_beams: f.num_beams as u32,
            num_samples: f.num_samples as u32,
            range_start_m: f.range_start_m,
            range_end_m: f.range_end_m,
            elevation_aperture_rad: self.cfg.aperture_rad,
            tilt_rad: self.cfg.tilt_rad,
            mounting: Mounting {
                position_body_m: self.cfg.mount_position_body_m,
                orientation_rad: [0.0, self.cfg.tilt_rad, 0.0],
            },
            ..FlsFrameHeader::default()
        };
        for (dst, b) in h.beam_bearing_rad.iter_mut().zip(&f.beam_bearing_rad) {
            *dst = *b as f32;
        }
        h
    }
}

/// Copies the navigation estimate into a frame header.
pub fn stamp_nav(h: &mut FlsFrameHeader, nav: &NavState) {
    h.nav_position_ned_m = nav.position_ned_m;
    h.nav_orientation_rad = nav.orientation_rad;
    h.nav_valid = nav.valid;
    h.nav_altitude_m = nav.altitude_m;
    h.nav_altitude_valid = nav.altitude_valid;
}

/// Runs the replay node until the bus shuts down.
pub fn run_node(cfg: &NodeConfig, params: &Params) -> Result<(), ArisNodeError> {
    let rc = ReplayConfig::from_params(params)?;
    let mut replay = Replay::open(rc)?;
    let mut node = BusNode::open(cfg)?;
    let mut fls_pub = node.fls_publisher()?;
    let mut nav_sub = node.subscriber::<NavState>(services::NAV)?;
    node.ready()?;
    let mut nav: Option<NavState> = None;
    let mut reported = (u64::MAX, u64::MAX);
    loop {
        let step = match node.next_step() {
            Ok(Some(step)) => step,
            Ok(None) => break,
            Err(e) if e.is_shutdown() => break,
            Err(e) => return Err(e.into()),
        };
        if let Some(n) = nav_sub.latest(&step) {
            nav = Some(n);
        }
        for (mut header, samples) in replay.due(step.time_ns) {
            if let Some(n) = &nav {
                stamp_nav(&mut header, n);
            }
            fls_pub.publish(&step, &header, &samples)?;
        }
        if (replay.published, replay.skipped) != reported {
            reported = (replay.published, replay.skipped);
            let state = if replay.finished() {
                "finished"
            } else {
                "playing"
            };
            node.set_status(&format!(
                "{state}: {} frames published, {} skipped",
                replay.published, replay.skipped
            ));
        }
        node.step_done(&step)?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use catena_bus::msg::Validate;

    fn sample() -> String {
        format!(
            "{}/../../../shared/data/aris/sample.aris",
            env!("CARGO_MANIFEST_DIR")
        )
    }

    fn params(extra: &[(&str, &str)]) -> Params {
        let mut p = Params::new();
        p.set("file", sample());
        for (k, v) in extra {
            p.set(*k, *v);
        }
        p
    }

    fn replay(extra: &[(&str, &str)]) -> Replay {
        match ReplayConfig::from_params(&params(extra)).and_then(Replay::open) {
            Ok(r) => r,
            Err(e) => panic!("{e}"),
        }
    }

    /// Frame times of sample.aris relative to the first, ns (recorded: ~152.5 ms apart).
    const OFFSETS_NS: [u64; 6] = [
        0,
        152_465_000,
        305_175_000,
        457_855_000,
        610_565_000,
        763_977_000,
    ];

    #[test]
    fn frames_go_out_at_their_recorded_times() {
        let mut r = replay(&[]);
        let t0 = 5_000_000_000u64;
        let mut got = Vec::new();
        for k in 0..100u64 {
            let t = t0 + k * 10_000_000;
            for (h, s) in r.due(t) {
                assert!(h.validate_with_payload(s.len()).is_ok());
                got.push((t - t0, h));
            }
        }
        assert_eq!(got.len(), 6);
        for (i, (t, h)) in got.iter().enumerate() {
            // Published in the first 10 ms step at or after the recorded offset.
            assert!(
                *t >= OFFSETS_NS[i] && *t < OFFSETS_NS[i] + 10_000_000,
                "frame {i} at {t}"
            );
            assert_eq!(h.frame_index, i as u64);
            assert_eq!(h.num_beams, 48);
            assert_eq!(h.num_samples, 2000);
            assert!(h.beam_bearing_rad[0] > 0.0 && h.beam_bearing_rad[47] < 0.0);
            assert!((h.tilt_rad - 15f64.to_radians()).abs() < 1e-12);
        }
        assert!(r.finished());
        assert!(r.due(t0 + 10_000_000_000).is_empty());
    }

    #[test]
    fn rate_loop_and_range() {
        // Twice as fast, frames 2..=3, looping: 2, 3, (period) 2, 3, ...
        let mut r = replay(&[
            ("rate", "2"),
            ("loop", "true"),
            ("start_frame", "2"),
            ("end_frame", "3"),
        ]);
        let mut times = Vec::new();
        for k in 0..200u64 {
            for _ in r.due(k * 5_000_000) {
                times.push(k * 5_000_000);
            }
        }
        assert!(!r.finished());
        assert!(r.passes >= 3, "{}", r.passes);
        // Within a pass: (457.855 - 305.175) / 2 ms = 76.3 ms apart.
        assert!(
            times[1] - times[0] >= 76_340_000 && times[1] - times[0] < 81_340_000,
            "{times:?}"
        );
        // Between passes: one frame period at 2x (6.548 fps recorded -> 76.4 ms).
        let gap = times[2] - times[1];
        assert!((71_000_000..82_000_000).contains(&gap), "{gap}");
    }

    #[test]
    fn bad_parameters_are_named() {
        let e = |extra: &[(&str, &str)]| match ReplayConfig::from_params(&params(extra))
            .and_then(Replay::open)
        {
            Err(e) => e.to_string(),
            Ok(_) => String::new(),
        };
        assert!(e(&[("rate", "0")]).contains("param 'rate'"));
        assert!(e(&[("rate", "x")]).contains("param 'rate'"));
        assert!(e(&[("tilt_deg", "100")]).contains("0..=90"));
        assert!(e(&[("start_frame", "9")]).contains("6 frames"));
        assert!(e(&[("start_frame", "3"), ("end_frame", "1")]).contains("before start_frame"));
        // A misspelt key is refused by name; a launcher key passes.
        assert!(e(&[("tilt_dg", "15")]).contains("param 'tilt_dg': unknown to this node"));
        assert_eq!(e(&[("seed", "3")]), "");
        let mut p = Params::new();
        p.set("file", "/nonexistent.aris");
        let msg = ReplayConfig::from_params(&p)
            .and_then(Replay::open)
            .err()
            .map(|e| e.to_string());
        assert!(msg.unwrap_or_default().contains("/nonexistent.aris"));
        let msg = ReplayConfig::from_params(&Params::new())
            .err()
            .map(|e| e.to_string());
        assert_eq!(msg.as_deref(), Some("param 'file': required but not given"));
    }

    #[test]
    fn nav_is_stamped() {
        let mut r = replay(&[]);
        let (mut h, _) = r.due(0).remove(0);
        let nav = NavState {
            position_ned_m: [1.0, 2.0, 3.0],
            orientation_rad: [0.0, 0.0, 0.5],
            altitude_m: 1.2,
            altitude_valid: 1,
            valid: 1,
            ..NavState::default()
        };
        stamp_nav(&mut h, &nav);
        assert_eq!(h.nav_valid, 1);
        assert_eq!(h.nav_position_ned_m, [1.0, 2.0, 3.0]);
        assert_eq!(h.nav_altitude_m, 1.2);
        assert!(h.validate().is_ok());
    }
}
