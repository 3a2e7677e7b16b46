//! Replays the navigation inputs of a recorded run through the navigator, offline, and prints
//! its error against the simulator's truth (for tuning; the truth never reaches the filter).
//!
//! ```sh
//! catena log dump RUN/log.mcap -t 'sensors/*' -t perception/links -t sim/truth \
//!   | cargo run --release -p catena-navigator --example replay -- [key=value ...]
//! ```
//! Arguments are navigator parameters (`landmarks=false`, `landmark_std_m=0.03`, ...).
//! Prints one line every 10 s of bus time and a summary.

use std::io::BufRead;

use catena_bus::msg::{Ahrs, Depth, Dvl, Header, LinkDetection, LinkDetections, MAX_DETECTIONS};
use catena_bus::Params;
use catena_navigator::node::{apply_step, config_from_params, StepInputs};
use catena_navigator::Navigator;
use serde_json::Value;

fn f(v: &Value) -> f64 {
    v.as_f64().unwrap_or(f64::NAN)
}
fn arr<const N: usize>(v: &Value) -> [f64; N] {
    let mut out = [f64::NAN; N];
    if let Some(a) = v.as_array() {
        for (o, x) in out.iter_mut().zip(a) {
            *o = f(x);
        }
    }
    out
}
fn header(v: &Value) -> Header {
    Header {
        step: v["step"].as_u64().unwrap_or(0),
        stamp_ns: v["stamp_ns"].as_u64().unwrap_or(0),
        seq: v["seq"].as_u64().unwrap_or(0),
    }
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let params = Params::parse(std::env::args().skip(1))?;
    let mut nav = Navigator::new(config_from_params(&params)?)?;
    let mut step_t: Option<f64> = None;
    let mut inputs = StepInputs::default();
    let mut truth: Option<[f64; 3]> = None;
    let mut next_print = 0.0;
    // REPLAY_DETAIL=from,to: a line every 0.5 s in that window.
    let detail: Option<(f64, f64)> = std::env::var("REPLAY_DETAIL").ok().and_then(|v| {
        let (a, b) = v.split_once(',')?;
        Some((a.parse().ok()?, b.parse().ok()?))
    });
    let (mut sum2, mut n, mut max) = (0.0, 0u64, 0.0f64);
    // Error in the steps that received link detections (what places them in the world).
    let (mut det_sum, mut det_n) = (0.0, 0u64);
    let stdin = std::io::stdin();
    for line in stdin.lock().lines() {
        let line = line?;
        let v: Value = serde_json::from_str(&line)?;
        let t = f(&v["t_s"]);
        if step_t.is_some_and(|s| (t - s).abs() > 1e-6) {
            let s = step_t.unwrap_or(t);
            let inputs_links_count: usize = inputs.links.iter().map(|l| l.count as usize).sum();
            apply_step(
                &mut nav,
                (s * 1e9).round() as u64,
                std::mem::take(&mut inputs),
            );
            if let (Some(tr), true) = (truth, nav.is_initialised()) {
                let x = nav.state().position_ned_m;
                let e = (x[0] - tr[0]).hypot(x[1] - tr[1]);
                sum2 += e * e;
                n += 1;
                let dets: usize = inputs_links_count;
                if dets > 0 {
                    det_sum += e * dets as f64;
                    det_n += dets as u64;
                }
                max = max.max(e);
                if s >= next_print {
                    let in_detail = detail.is_some_and(|(a, b)| s >= a && s < b);
                    next_print = s + if in_detail { 0.5 } else { 10.0 };
                    let b = nav.dvl_bias_m_s().unwrap_or_default();
                    let c = nav.counters();
                    println!(
                        "{s:7.1} ex {:+.3} ey {:+.3} |e| {e:.3}  bias {:+.4} {:+.4}  landmarks {} \
                         updates {} rejected {}",
                        x[0] - tr[0],
                        x[1] - tr[1],
                        b[0],
                        b[1],
                        nav.landmark_count(),
                        c.landmark_updates,
                        c.landmark_rejected,
                    );
                }
            }
        }
        step_t = Some(t);
        let m = &v["msg"];
        match v["topic"].as_str().unwrap_or("") {
            "sensors/dvl" => inputs.dvl.push(Dvl {
                header: header(&m["header"]),
                velocity_body_m_s: arr(&m["velocity_body_m_s"]),
                velocity_std_m_s: arr(&m["velocity_std_m_s"]),
                velocity_valid: m["velocity_valid"].as_u64().unwrap_or(0) as u8,
                altitude_m: f(&m["altitude_m"]),
                // Logs from before the per-beam field: the reported mean is used.
                beam_altitude_m: if m["beam_altitude_m"].is_array() {
                    arr(&m["beam_altitude_m"])
                } else {
                    [0.0; 4]
                },
                altitude_valid: m["altitude_valid"].as_u64().unwrap_or(0) as u8,
            }),
            "sensors/ahrs" => inputs.ahrs.push(Ahrs {
                header: header(&m["header"]),
                roll_rad: f(&m["roll_rad"]),
                pitch_rad: f(&m["pitch_rad"]),
                yaw_rad: f(&m["yaw_rad"]),
                rate_body_rad_s: arr(&m["rate_body_rad_s"]),
                orientation_std_rad: arr(&m["orientation_std_rad"]),
            }),
            "sensors/depth" => inputs.depth.push(Depth {
                header: header(&m["header"]),
                depth_m: f(&m["depth_m"]),
                depth_std_m: f(&m["depth_std_m"]),
            }),
            "perception/links" => {
                let mut l = LinkDetections {
                    header: header(&m["header"]),
                    frame_index: m["frame_index"].as_u64().unwrap_or(0),
                    nav_position_ned_m: arr(&m["nav_position_ned_m"]),
                    nav_orientation_rad: arr(&m["nav_orientation_rad"]),
                    ..Default::default()
                };
                if let Some(ds) = m["detections"].as_array() {
                    for (slot, d) in l.detections.iter_mut().zip(ds.iter().take(MAX_DETECTIONS)) {
                        *slot = LinkDetection {
                            center_sonar_m: arr(&d["center_sonar_m"]),
                            center_world_ned_m: arr(&d["center_world_ned_m"]),
                            orientation_sonar_rad: f(&d["orientation_sonar_rad"]),
                            orientation_world_rad: f(&d["orientation_world_rad"]),
                            score: f(&d["score"]),
                            parts: d["parts"].as_u64().unwrap_or(0) as u32,
                            support: d["support"].as_u64().unwrap_or(0) as u32,
                        };
                        l.count += 1;
                    }
                }
                inputs.links.push(l);
            }
            "sim/truth" => truth = Some(arr(&m["position_ned_m"])),
            _ => {}
        }
    }
    let rms = if n > 0 { (sum2 / n as f64).sqrt() } else { 0.0 };
    let det_mean = if det_n > 0 {
        det_sum / det_n as f64
    } else {
        0.0
    };
    println!(
        "horizontal error: rms {rms:.3} m, max {max:.3} m, mean at {det_n} detections \
         {det_mean:.3} m; counters {:?}",
        nav.counters()
    );
    Ok(())
}
