//! FLS rendering speed: one 128 x 500 frame (paper settings) of a chain on the seabed.
//!
//! Run: `cargo bench -p catena-sim --bench fls`. The floor is 60 frames/s on one core
//! (16.7 ms); the target 5 ms. `_threads`: the same frame on the renderer's default threads
//! (the machine's parallelism, at most 4), wall time.

use catena_sim::fls::{FlsConfig, FlsRenderer};
use catena_sim::scene::{Link, Scene, Seabed};
use criterion::{criterion_group, criterion_main, Criterion};
use nalgebra::{Isometry3, Rotation3, Translation3, UnitQuaternion, Vector3};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// 13 interlaced links of d = 0.13 m along north, at 10 m depth.
fn chain_scene() -> Scene {
    let d = 0.13;
    let links = (0..13)
        .map(|i| {
            let roll = if i % 2 == 0 {
                0.0
            } else {
                std::f64::consts::FRAC_PI_2
            };
            let lift = if i % 2 == 0 { 0.5 * d } else { 0.5 * 3.35 * d };
            Link {
                id: i,
                center_ned_m: Vector3::new(i as f64 * 4.0 * d, 0.0, 10.0 - lift),
                rotation: Rotation3::from_euler_angles(roll, 0.0, 0.0),
                bar_diameter_m: d,
                outer_length_m: 6.0 * d,
                outer_width_m: 3.35 * d,
                reflectivity: 0.9,
                roughness: 0.3,
                growth_m: 0.0,
            }
        })
        .collect();
    Scene {
        seabed: Seabed {
            depth_m: 10.0,
            slope: [0.0, 0.0],
            reflectivity: 0.3,
            roughness: 0.9,
            texture_amplitude: 0.4,
            texture_scale_m: 0.3,
            texture_seed: 7,
        },
        links,
        objects: Vec::new(),
    }
}

fn bench(c: &mut Criterion) {
    let scene = chain_scene();
    let cfg = FlsConfig::default();
    let threaded = match FlsRenderer::new(cfg.clone()) {
        Ok(r) => r,
        Err(e) => panic!("default FLS config rejected: {e}"),
    };
    let renderer = threaded.clone().with_threads(1);
    // Vehicle 1 m above the seabed, 1.5 m behind the first link, looking along the chain.
    let vehicle = Isometry3::from_parts(
        Translation3::new(-1.5, 0.0, 10.0 - 1.0 - cfg.mounting_position_body_m[2]),
        UnitQuaternion::identity(),
    );
    let pose = cfg.sonar_pose_world(&vehicle);
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    c.bench_function("fls_render_128x500_chain", |b| {
        b.iter(|| renderer.render(&scene, &pose, 0.0, &mut rng))
    });
    c.bench_function("fls_render_128x500_chain_threads", |b| {
        b.iter(|| threaded.render(&scene, &pose, 0.0, &mut rng))
    });
    c.bench_function("fls_render_128x500_noiseless", |b| {
        b.iter(|| renderer.render_noiseless(&scene, &pose, 0.0))
    });
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(30);
    targets = bench
}
criterion_main!(benches);
