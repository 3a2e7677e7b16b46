//! Per-frame cost of the whole FLS link detector (`LinkDetector::process`: polar to
//! Cartesian, registration, enhancement, all templates, grouping, identification) at 128 x 500
//! with the default configuration and template set: on one thread in thread CPU time, and
//! with the template matching on the default threads (the machine's parallelism, at most 4)
//! in wall time (`_threads`: what the lockstep waits for; noisier on a shared machine).
//!
//! The frames are a synthetic speckled seabed (no chain: the cost does not depend on the
//! content), 8 fps at 0.1 m/s; every benchmark iteration is one frame of the stream, which
//! restarts (detector reset) at its end.
//!
//! Run: `cargo bench -p catena-perception --bench detector`

mod common;

use catena_perception::registration::RegistrationConfig;
use catena_perception::{DetectorConfig, LinkDetector};
use criterion::{criterion_group, criterion_main, Criterion};
use std::time::Duration;

fn bench(c: &mut Criterion) {
    let stream = common::Stream::new(48, 0.1, 3);
    let mut group = c.benchmark_group("detector");
    group
        .sample_size(20)
        .warm_up_time(Duration::from_secs(1))
        .measurement_time(Duration::from_secs(6));
    for (name, reg, one_thread) in [
        ("process_frame_128x500", RegistrationConfig::default(), true),
        (
            "process_frame_128x500_threads",
            RegistrationConfig::default(),
            false,
        ),
        (
            "process_frame_128x500_accurate_registration",
            RegistrationConfig::accurate(),
            true,
        ),
    ] {
        let mut det = LinkDetector::with_registration(DetectorConfig::default(), reg);
        if one_thread {
            det = det.with_threads(1);
        }
        // The first frame builds the geometry (polar map, FFT plans, templates): a one-off
        // cost kept out of the per-frame figure.
        let (h0, s0) = &stream.frames[0];
        det.process(h0, s0).expect("synthetic frame accepted");
        let mut k = 1usize;
        group.bench_function(name, |b| {
            b.iter_custom(|n| {
                let (cpu, wall) = common::timed(n, || {
                    if k == stream.frames.len() {
                        k = 0;
                        det.reset();
                    }
                    let (h, s) = &stream.frames[k];
                    k += 1;
                    // Frames are valid by construction; an error would be a bench bug.
                    det.process(h, s).expect("synthetic frame accepted")
                });
                if one_thread {
                    cpu
                } else {
                    wall
                }
            })
        });
        let t = det.stage_times();
        let st = det.stats();
        let f = st.frames.max(1) as f64 * 1e-3;
        eprintln!(
            "{name}: {} frames, {} enhanced images; per frame (ms, wall, from the detector's stage clocks): polar {:.2} registration {:.2} enhancement {:.2} matching {:.2} grouping+identification {:.2}",
            st.frames, st.enhanced_images, t.polar_s / f, t.registration_s / f, t.enhancement_s / f, t.matching_s / f, t.grouping_identification_s / f
        );
    }
    group.finish();
}

criterion_group!(detector, bench);
criterion_main!(detector);
