//! Real data: the ARIS recording `../shared/data/aris/sample.aris` (an ARIS 1200, 48 beams x
//! 2000 samples, 3.3-23.4 m, no chain in it). The whole detector runs on it — every frame
//! accepted, registration on every pair, full detector cycles — and finds no link.

use catena_bus::msg::{FlsFrameHeader, Mounting, FLS_MAX_BEAMS};
use catena_perception::{DetectorConfig, LinkDetector};

fn header(f: &catena_aris::ArisFrame, index: u64, t_s: f64) -> FlsFrameHeader {
    let mut h = FlsFrameHeader {
        frame_index: index,
        num_beams: f.num_beams.min(FLS_MAX_BEAMS) as u32,
        num_samples: f.num_samples as u32,
        range_start_m: f.range_start_m,
        range_end_m: f.range_end_m,
        elevation_aperture_rad: 14f64.to_radians(),
        tilt_rad: 15f64.to_radians(),
        mounting: Mounting {
            position_body_m: [0.6, 0.0, 0.4],
            orientation_rad: [0.0, 15f64.to_radians(), 0.0],
        },
        // The recording has no navigation: a still vehicle 2 m above a flat bottom, so that
        // detections (if any) could be placed on the seabed.
        nav_position_ned_m: [0.0, 0.0, 10.0],
        nav_orientation_rad: [0.0, 0.0, 0.0],
        nav_valid: 1,
        nav_altitude_m: 2.0,
        nav_altitude_valid: 1,
        ..Default::default()
    };
    h.header.stamp_ns = (t_s * 1e9) as u64;
    for (dst, b) in h.beam_bearing_rad.iter_mut().zip(&f.beam_bearing_rad) {
        *dst = *b as f32;
    }
    h
}

#[test]
fn no_link_in_the_real_recording() {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../../shared/data/aris/sample.aris"
    );
    let mut file = catena_aris::ArisFile::open(path)
        .unwrap_or_else(|e| panic!("real-data fixture {path} is required: {e}"));
    let frames: Vec<catena_aris::ArisFrame> = file
        .frames()
        .map(|f| f.expect("fixture frames are valid"))
        .collect();
    assert!(frames.len() >= 4, "{} frames", frames.len());
    // The recording is short: play it forwards and backwards (a continuous, if reversing,
    // motion) until the detector has run several full cycles.
    let cfg = DetectorConfig::default();
    let per_cycle = cfg.image.frames_per_enhanced * cfg.grouping.images;
    let mut order: Vec<usize> = Vec::new();
    while order.len() < 3 * per_cycle {
        order.extend(0..frames.len());
        order.extend((1..frames.len() - 1).rev());
    }
    let mut det = LinkDetector::new(cfg);
    let mut links = 0;
    let mut cycles = 0;
    let mut parts = 0;
    for (k, &i) in order.iter().enumerate() {
        let f = &frames[i];
        let t = k as f64 / f.frame_rate_hz.max(1.0);
        let out = det
            .process_frame(&header(f, k as u64, t), &f.samples)
            .unwrap_or_else(|e| panic!("frame {k} (recording frame {i}) rejected: {e}"));
        if k > 0 {
            assert!(out.registration.is_some(), "frame {k} was not registered");
        }
        if let Some(c) = out.cycle {
            cycles += 1;
            parts += c.parts.len();
            links += c.detections.len();
        }
    }
    let s = det.stats();
    assert_eq!(s.frames_rejected, 0);
    assert!(cycles >= 2, "{cycles} cycles");
    assert!(
        s.template_detections > 0,
        "the templates never matched anything: {s:?}"
    );
    assert_eq!(
        links, 0,
        "{links} links detected in a recording without a chain ({parts} parts, {s:?})"
    );
}
