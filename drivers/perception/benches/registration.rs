//! Criterion benches of the PERC-REG parts at the paper's geometry (128 beams x 500 samples,
//! 1-3.5 m, 5 mm pixels: a 507 x 366 Cartesian image): polar -> Cartesian, FFTs, registration of
//! one frame pair, enhancement of 3 frames. One thread.
//!
//! Times are the benchmark thread's CPU time (`CLOCK_THREAD_CPUTIME_ID`, wall time where it is
//! missing), so that other processes sharing the machine do not inflate them.
//!
//! Run: `cargo bench -p catena-perception --bench registration [-- <filter>]`

use catena_perception::enhance::average_registered;
use catena_perception::fft::Fft2;
use catena_perception::polar::synthetic::{SeabedTexture, SyntheticSonar};
use catena_perception::polar::{Image, PolarToCartesian};
use catena_perception::registration::{Motion2, Registrar, RegistrationConfig};
use criterion::{black_box, criterion_group, criterion_main, Criterion};
use std::time::Duration;

mod common;

/// Runs `f` `iters` times and returns the thread CPU time taken (wall time if unavailable).
fn cpu_timed<R>(iters: u64, mut f: impl FnMut() -> R) -> Duration {
    common::timed(iters, &mut f).0
}

struct Setup {
    p2c: PolarToCartesian,
    polar: Vec<Vec<u8>>,
    cart: Vec<Image>,
}

fn setup() -> Setup {
    let sonar = SyntheticSonar::aris_like(128, 500);
    let tex = SeabedTexture::new(7, (-0.5, 4.5), (-2.0, 2.0), 0.005);
    let p2c = PolarToCartesian::new(&sonar.bearings_rad, 500, 1.0, 3.5, None).expect("geometry");
    let step = Motion2::new(0.015, 0.004, 0.5f64.to_radians());
    let mut pose = (0.5, 0.2, 0.1f64);
    let mut polar = Vec::new();
    for k in 0..3 {
        polar.push(sonar.render(&tex, pose, 40 + k));
        let (s, c) = pose.2.sin_cos();
        pose = (
            pose.0 + c * step.dx_m - s * step.dy_m,
            pose.1 + s * step.dx_m + c * step.dy_m,
            pose.2 + step.dtheta_rad,
        );
    }
    let cart = polar
        .iter()
        .map(|f| p2c.to_image(f).expect("frame"))
        .collect();
    Setup { p2c, polar, cart }
}

fn benches(c: &mut Criterion) {
    let s = setup();
    let g = *s.p2c.grid();
    let mut group = c.benchmark_group("perc_reg");
    group
        .sample_size(30)
        .warm_up_time(Duration::from_millis(500))
        .measurement_time(Duration::from_secs(3));

    let mut out = Image::default();
    group.bench_function("polar_to_cartesian_128x500", |b| {
        b.iter_custom(|n| {
            cpu_timed(n, || {
                s.p2c
                    .convert(black_box(&s.polar[0]), &mut out)
                    .expect("convert")
            })
        })
    });

    let mut fft = Fft2::for_image(g.rows, g.cols).expect("fft");
    let label = format!("fft_real_forward_{}x{}", fft.rows(), fft.cols());
    group.bench_function(&label, |b| {
        b.iter_custom(|n| {
            cpu_timed(n, || {
                fft.forward_padded(black_box(&s.cart[0].data), g.rows, g.cols)
                    .expect("fft")
            })
        })
    });
    let spec = fft
        .forward_padded(&s.cart[0].data, g.rows, g.cols)
        .expect("fft");
    let label = format!("fft_real_inverse_{}x{}", fft.rows(), fft.cols());
    group.bench_function(&label, |b| {
        b.iter_custom(|n| cpu_timed(n, || fft.inverse(black_box(&spec)).expect("ifft")))
    });

    let mut reg = Registrar::new(&s.p2c, RegistrationConfig::default()).expect("registrar");
    let a = reg.prepare(&s.cart[0]).expect("prepare");
    let bp = reg.prepare(&s.cart[1]).expect("prepare");
    group.bench_function("registration_prepare_frame", |b| {
        b.iter_custom(|n| cpu_timed(n, || reg.prepare(black_box(&s.cart[1])).expect("prepare")))
    });
    group.bench_function("registration_pair_prepared", |b| {
        b.iter_custom(|n| {
            cpu_timed(n, || {
                reg.register_prepared(&a, black_box(&bp), None)
                    .expect("register")
            })
        })
    });
    // Streaming cost per new frame: prepare it + register against the previous prepared one.
    group.bench_function("registration_per_frame_streaming", |b| {
        b.iter_custom(|n| {
            cpu_timed(n, || {
                let p = reg.prepare(black_box(&s.cart[1])).expect("prepare");
                reg.register_prepared(&a, &p, None).expect("register")
            })
        })
    });
    let mut fast = Registrar::new(&s.p2c, RegistrationConfig::accurate()).expect("registrar");
    let fa = fast.prepare(&s.cart[0]).expect("prepare");
    group.bench_function("registration_per_frame_streaming_accurate", |b| {
        b.iter_custom(|n| {
            cpu_timed(n, || {
                let p = fast.prepare(black_box(&s.cart[1])).expect("prepare");
                fast.register_prepared(&fa, &p, None).expect("register")
            })
        })
    });
    group.bench_function("registration_pair_from_scratch", |b| {
        b.iter_custom(|n| {
            cpu_timed(n, || {
                reg.register(&s.cart[0], black_box(&s.cart[1]), None)
                    .expect("register")
            })
        })
    });
    let mut tr = Registrar::new(
        &s.p2c,
        RegistrationConfig {
            estimate_rotation: false,
            coarse_round: false,
            ..Default::default()
        },
    )
    .expect("registrar");
    let ta = tr.prepare(&s.cart[0]).expect("prepare");
    // Same as the streaming case, translation only (what cv2.phaseCorrelate estimates).
    group.bench_function("registration_per_frame_translation_only", |b| {
        b.iter_custom(|n| {
            cpu_timed(n, || {
                let p = tr.prepare(black_box(&s.cart[1])).expect("prepare");
                tr.register_prepared(&ta, &p, None).expect("register")
            })
        })
    });

    let m1 = reg
        .register(&s.cart[0], &s.cart[1], None)
        .expect("register")
        .motion;
    let m2 = reg
        .register(&s.cart[1], &s.cart[2], None)
        .expect("register")
        .motion;
    let frames = [&s.cart[0], &s.cart[1], &s.cart[2]];
    let motions = [Motion2::IDENTITY, m1, m2];
    group.bench_function("enhance_3_frames", |b| {
        b.iter_custom(|n| {
            cpu_timed(n, || {
                average_registered(black_box(&frames), &motions, s.p2c.mask(), &g, 0.5)
                    .expect("enhance")
            })
        })
    });
    group.finish();
}

criterion_group!(perc_reg, benches);
criterion_main!(perc_reg);
