//! `catena node perception`: the FLS link detector on the bus.
//!
//! Inputs: `sensors/fls` ([`FlsFrameHeader`] + samples), `nav/state` ([`NavState`], only for
//! the altitude when a frame carries none). Output: `perception/links` ([`LinkDetections`])
//! after every detector cycle, also with `count == 0`, stamped with the ping time of the
//! newest frame of the cycle.
//!
//! Pipelining (`pipeline_steps = L`, default 16): a frame taken in step k is processed by a
//! worker thread while the simulator renders the next frames, and its result is published in
//! step k + L — the node blocks in that step until the worker is done, so the output schedule
//! depends only on the inputs and every lockstep run is identical. `L = 0` processes in the
//! step itself.
//!
//! Parameters (`--param key=value`):
//! - `config`: YAML file with a [`DetectorConfig`] (any subset of fields; default: the paper's);
//! - `det.<section>.<field>`: overrides one config field (e.g. `det.grouping.min_detections=3`);
//! - `pipeline_steps`: L (0..=1000);
//! - `altitude_m`: altitude used when neither the frame nor `nav/state` gives one (default:
//!   the config's `projection.default_altitude_m`);
//! - `threads`: threads of the template matching (1..=64; default 0: the machine's
//!   parallelism, at most 4); the detections do not depend on it.

use crate::config::{ConfigError, DetectorConfig};
use crate::detector::{FrameError, LinkDetector};
use catena_bus::msg::{FlsFrameHeader, LinkDetection, LinkDetections, NavState, MAX_DETECTIONS};
use catena_bus::{services, BusError, BusNode, NodeConfig, ParamError, Params, Step};
use std::collections::VecDeque;
use std::sync::mpsc;

/// Why the perception node stopped.
#[derive(Debug, thiserror::Error)]
pub enum NodeError {
    #[error(transparent)]
    Bus(#[from] BusError),
    #[error(transparent)]
    Param(#[from] ParamError),
    #[error(transparent)]
    Config(#[from] ConfigError),
    /// The worker thread ended without answering (it panicked).
    #[error("perception: the detector worker thread stopped unexpectedly")]
    Worker,
}

/// The node's own parameters besides the `det.*` overrides; any other is refused.
pub const PARAMS: &[&str] = &["config", "pipeline_steps", "altitude_m", "threads"];

/// The detector configuration from the node parameters: `config` file, then `det.*` overrides.
/// A key that is neither a `det.*` override nor in [`PARAMS`] is an error that names it.
pub fn config_from_params(params: &Params) -> Result<DetectorConfig, NodeError> {
    let mut own = Params::new();
    for (k, v) in params.iter().filter(|(k, _)| !k.starts_with("det.")) {
        own.set(k, v);
    }
    own.check_known(PARAMS)?;
    let path = params.get_str("config", "")?;
    if !path.is_empty() && !params.iter().any(|(k, _)| k.starts_with("det.")) {
        // The file alone: its errors are located in it (`file:line:col`).
        return Ok(DetectorConfig::from_file(std::path::Path::new(&path))?);
    }
    let mut doc: serde_yaml::Value = if path.is_empty() {
        serde_yaml::Value::Mapping(Default::default())
    } else {
        let text = catena_bus::os::read_text_file(std::path::Path::new(&path)).map_err(|e| {
            ConfigError::Io {
                path: path.clone(),
                message: e.to_string(),
            }
        })?;
        if text.trim().is_empty() {
            serde_yaml::Value::Mapping(Default::default())
        } else {
            serde_yaml::from_str(&text).map_err(|e| ConfigError::Parse(format!("{path}: {e}")))?
        }
    };
    for (key, value) in params.iter() {
        let Some(rest) = key.strip_prefix("det.") else {
            continue;
        };
        let parsed: serde_yaml::Value = serde_yaml::from_str(value)
            .unwrap_or_else(|_| serde_yaml::Value::String(value.to_string()));
        let mut node = &mut doc;
        let parts: Vec<&str> = rest.split('.').collect();
        for (i, part) in parts.iter().enumerate() {
            if !node.is_mapping() {
                *node = serde_yaml::Value::Mapping(Default::default());
            }
            let serde_yaml::Value::Mapping(map) = node else {
                break;
            };
            let k = serde_yaml::Value::String(part.to_string());
            if i + 1 == parts.len() {
                map.insert(k, parsed.clone());
                break;
            }
            node = map
                .entry(k)
                .or_insert_with(|| serde_yaml::Value::Mapping(Default::default()));
        }
    }
    let text = serde_yaml::to_string(&doc).map_err(|e| ConfigError::Parse(e.to_string()))?;
    Ok(DetectorConfig::from_yaml_str(&text)?)
}

/// Work for the detector thread.
struct Job {
    header: FlsFrameHeader,
    samples: Vec<u8>,
    altitude_m: Option<f64>,
}

/// What the worker sends back for one job.
struct Done {
    frame_index: u64,
    result: Result<Option<(FlsFrameHeader, Vec<LinkDetection>)>, FrameError>,
    stats: crate::detector::DetectorStats,
}

/// The bus message of one detector cycle.
pub fn detections_message(header: &FlsFrameHeader, dets: &[LinkDetection]) -> LinkDetections {
    let mut msg = LinkDetections {
        frame_index: header.frame_index,
        ..Default::default()
    };
    msg.header.stamp_ns = header.header.stamp_ns;
    let n = dets.len().min(MAX_DETECTIONS);
    msg.detections[..n].copy_from_slice(&dets[..n]);
    msg.count = n as u32;
    if header.nav_valid == 1 {
        msg.nav_position_ned_m = header.nav_position_ned_m;
        msg.nav_orientation_rad = header.nav_orientation_rad;
    }
    msg
}

/// Runs the perception node until the bus shuts down.
pub fn run_node(cfg: &NodeConfig, params: &Params) -> Result<(), NodeError> {
    let config = config_from_params(params)?;
    // 16 steps (160 ms at the default 10 ms step) is beyond the next frame at 8 frames/s, so
    // the detector of one frame runs while the simulator renders the next: on the main job,
    // side by side, 11.0x real time against 9.7-10.1x with 4 steps.
    let pipeline = params.get_u64("pipeline_steps", 16)?.min(1000);
    let fallback_altitude = params.get_f64("altitude_m", config.projection.default_altitude_m)?;
    let threads = params.get_u64("threads", 0)?.min(64) as usize;
    // A lockstep step waits for every main thread in turn: the detector yields to them (on a
    // vehicle, wall clock, it keeps its priority).
    let nice = cfg.clock.worker_nice();
    // One log line: the whole configuration (60 lines of YAML) would bury a failed run's
    // error on the console; it is there at debug level, on one line.
    tracing::info!(
        pipeline_steps = pipeline,
        "perception: detector config: link bar diameter {} m, {} frames per enhanced image, grouping {} images (min {} detections), min score {}",
        config.link.bar_diameter_m,
        config.image.frames_per_enhanced,
        config.grouping.images,
        config.grouping.min_detections,
        config.matching.min_score,
    );
    tracing::debug!(
        "perception: detector config (full): {}",
        serde_json::to_string(&config).unwrap_or_default()
    );

    let mut node = BusNode::open(cfg)?;
    let mut fls = node.fls_subscriber()?;
    let mut nav = node.subscriber::<NavState>(services::NAV)?;
    let mut links = node.publisher::<LinkDetections>(services::LINK_DETECTIONS)?;
    node.ready()?;

    let (job_tx, job_rx) = mpsc::channel::<Job>();
    let (done_tx, done_rx) = mpsc::channel::<Done>();
    let worker = std::thread::Builder::new()
        .name("perception-detector".into())
        .spawn(move || {
            catena_bus::os::background_worker("perception-detector", nice);
            let mut det = LinkDetector::new(config);
            if threads > 0 {
                det = det.with_threads(threads);
            }
            for job in job_rx {
                det.set_altitude(job.altitude_m);
                let frame_index = job.header.frame_index;
                let result = det
                    .process_frame(&job.header, &job.samples)
                    .map(|out| out.cycle.map(|c| (job.header, c.detections)));
                if done_tx
                    .send(Done {
                        frame_index,
                        result,
                        stats: det.stats(),
                    })
                    .is_err()
                {
                    break;
                }
            }
        })
        .map_err(|_| NodeError::Worker)?;

    let mut altitude = None::<f64>;
    // Due step of every job sent, oldest first.
    let mut due: VecDeque<u64> = VecDeque::new();
    let mut rejected_logged = 0u32;
    // Wall time the steps waited for the worker, and in how many frames (diagnostic only).
    let mut wait = (std::time::Duration::ZERO, 0u64);
    let outcome = (|| -> Result<(), NodeError> {
        while let Some(step) = node.next_step()? {
            if let Some(n) = nav.latest(&step) {
                let a = n.projection_altitude_m();
                if n.altitude_valid == 1 && a.is_finite() {
                    altitude = Some(a);
                }
            }
            for f in fls.take(&step) {
                let job = Job {
                    header: f.header,
                    samples: f.samples,
                    altitude_m: altitude.or(Some(fallback_altitude)),
                };
                job_tx.send(job).map_err(|_| NodeError::Worker)?;
                due.push_back(step.index + pipeline);
            }
            publish_due(
                &step,
                &mut due,
                &done_rx,
                &mut links,
                &mut node,
                &mut rejected_logged,
                &mut wait,
            )?;
            node.step_done(&step)?;
        }
        Ok(())
    })();
    drop(job_tx);
    let _ = worker.join();
    if wait.1 > 0 {
        tracing::info!(
            "perception: the steps waited {:.2} s of wall time for the detector, in {} frames",
            wait.0.as_secs_f64(),
            wait.1
        );
    }
    outcome
}

/// Collects (blocking) every result due in `step` and publishes the completed cycles.
fn publish_due(
    step: &Step,
    due: &mut VecDeque<u64>,
    done_rx: &mpsc::Receiver<Done>,
    links: &mut catena_bus::Publisher<LinkDetections>,
    node: &mut BusNode,
    rejected_logged: &mut u32,
    wait: &mut (std::time::Duration, u64),
) -> Result<(), NodeError> {
    while due.front().is_some_and(|&d| d <= step.index) {
        due.pop_front();
        let done = match done_rx.try_recv() {
            Ok(d) => d,
            Err(_) => {
                let t0 = std::time::Instant::now();
                let d = done_rx.recv().map_err(|_| NodeError::Worker)?;
                wait.0 += t0.elapsed();
                wait.1 += 1;
                d
            }
        };
        match done.result {
            Ok(Some((header, dets))) => {
                let msg = detections_message(&header, &dets);
                links.publish(step, &msg)?;
                tracing::debug!(
                    frame = done.frame_index,
                    links = msg.count,
                    "link detections"
                );
            }
            Ok(None) => {}
            Err(e) => {
                if *rejected_logged < 10 {
                    tracing::warn!("perception: {e} (frame skipped)");
                    *rejected_logged += 1;
                } else {
                    tracing::debug!("perception: {e} (frame skipped)");
                }
            }
        }
        let s = done.stats;
        node.set_status(&format!(
            "frames {} rejected {} cycles {} links {}",
            s.frames, s.frames_rejected, s.cycles, s.links
        ));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn config_file_and_overrides() {
        let dir = std::env::temp_dir().join(format!("percdet-node-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("det.yaml");
        std::fs::write(&path, "grouping: { images: 6, stride: 3 }\n").unwrap();
        let p = Params::new()
            .with("config", path.display().to_string())
            .with("det.grouping.min_detections", "2")
            .with("det.link.bar_diameter_m", "0.1");
        let c = config_from_params(&p).unwrap();
        assert_eq!(c.grouping.images, 6);
        assert_eq!(c.grouping.stride, 3);
        assert_eq!(c.grouping.min_detections, 2);
        assert!((c.link.outer_length_m - 0.6).abs() < 1e-12);
        // A bad override is a located config error.
        let bad = Params::new().with("det.grouping.imags", "2");
        let e = config_from_params(&bad).unwrap_err().to_string();
        assert!(e.contains("imags"), "{e}");
        // A key that is neither an override nor the node's own is refused by name.
        let typo = Params::new().with("pipline_steps", "4").with("seed", "1");
        let e = config_from_params(&typo).unwrap_err().to_string();
        assert!(
            e.contains("'pipline_steps'") && e.contains("pipeline_steps"),
            "{e}"
        );
        let missing = Params::new().with("config", "/nonexistent/det.yaml");
        assert!(config_from_params(&missing).is_err());
        // The file alone: its errors are at their place in it.
        std::fs::write(&path, "# det\ngrouping: { images: 6, imags: 3 }\n").unwrap();
        let file = Params::new().with("config", path.display().to_string());
        let e = config_from_params(&file).unwrap_err().to_string();
        assert!(
            e.starts_with(&format!(
                "{}:2:24: error: detector config: grouping: unknown field `imags`",
                path.display()
            )),
            "{e}"
        );
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn message_carries_the_cycle() {
        let mut h = FlsFrameHeader {
            frame_index: 42,
            nav_valid: 1,
            nav_position_ned_m: [1.0, 2.0, 3.0],
            ..Default::default()
        };
        h.header.stamp_ns = 123;
        let d = LinkDetection {
            score: 0.5,
            ..Default::default()
        };
        let m = detections_message(&h, &vec![d; 20]);
        assert_eq!(m.count as usize, MAX_DETECTIONS);
        assert_eq!(m.frame_index, 42);
        assert_eq!(m.header.stamp_ns, 123);
        assert_eq!(m.nav_position_ned_m, [1.0, 2.0, 3.0]);
        use catena_bus::Validate;
        assert!(m.validate().is_ok());
        let empty = detections_message(&h, &[]);
        assert_eq!(empty.count, 0);
    }
}
