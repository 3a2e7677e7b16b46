//! Shared helpers of the perception benches: a synthetic FLS stream (speckled seabed, the
//! paper's geometry) with bus headers, and thread CPU time.
#![allow(dead_code)]

use catena_bus::msg::FlsFrameHeader;
use catena_perception::polar::synthetic::{SeabedTexture, SyntheticSonar};
use std::time::{Duration, Instant};

/// CPU time consumed by this thread (`clock_gettime(CLOCK_THREAD_CPUTIME_ID)`), if available.
/// Unlike wall time it does not grow while other processes use the (shared) cores.
pub fn thread_cpu() -> Option<Duration> {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: `ts` is a valid, writable timespec; the call only writes into it.
    let rc = unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut ts) };
    (rc == 0).then(|| Duration::new(ts.tv_sec as u64, ts.tv_nsec as u32))
}

/// Runs `f` `iters` times; returns (thread CPU time, wall time). CPU time falls back to wall
/// time when the kernel does not expose it.
pub fn timed<R>(iters: u64, mut f: impl FnMut() -> R) -> (Duration, Duration) {
    let (c0, w0) = (thread_cpu(), Instant::now());
    for _ in 0..iters {
        std::hint::black_box(f());
    }
    let wall = w0.elapsed();
    let cpu = match (c0, thread_cpu()) {
        (Some(a), Some(b)) => b.saturating_sub(a),
        _ => wall,
    };
    (cpu, wall)
}

/// A synthetic FLS stream at the paper's geometry (128 beams x 500 samples, 1-3.5 m, 15 deg
/// tilt, 8 fps), the vehicle moving at `speed_m_s` straight north with a slow yaw drift.
pub struct Stream {
    pub sonar: SyntheticSonar,
    pub frames: Vec<(FlsFrameHeader, Vec<u8>)>,
}

impl Stream {
    pub fn new(n: usize, speed_m_s: f64, seed: u64) -> Stream {
        let sonar = SyntheticSonar::aris_like(128, 500);
        let tex = SeabedTexture::new(
            seed,
            (-1.0, 4.0 + speed_m_s * n as f64 / 8.0),
            (-2.5, 2.5),
            0.005,
        );
        let tilt = 15f64.to_radians();
        let mut frames = Vec::with_capacity(n);
        for k in 0..n {
            let t = k as f64 / 8.0;
            let yaw = 0.02 * (0.5 * t).sin();
            let north = speed_m_s * t;
            // The synthetic fan is in the plane: use the in-plane share of the motion.
            let pose = (north * tilt.cos(), 0.0, yaw);
            let samples = sonar.render(&tex, pose, seed * 1000 + k as u64);
            let mut h = FlsFrameHeader::default();
            h.header.stamp_ns = (t * 1e9) as u64;
            h.frame_index = k as u64;
            h.num_beams = 128;
            h.num_samples = 500;
            h.range_start_m = sonar.range_start_m;
            h.range_end_m = sonar.range_end_m;
            h.beam_bearing_rad[..128].copy_from_slice(&sonar.bearings_rad);
            h.elevation_aperture_rad = 14f64.to_radians();
            h.tilt_rad = tilt;
            h.mounting.orientation_rad = [0.0, tilt, 0.0];
            h.nav_position_ned_m = [north, 0.0, 0.0];
            h.nav_orientation_rad = [0.0, 0.0, yaw];
            h.nav_valid = 1;
            h.nav_altitude_m = 1.0 * tilt.sin() + 1.2;
            h.nav_altitude_valid = 1;
            frames.push((h, samples));
        }
        Stream { sonar, frames }
    }
}
