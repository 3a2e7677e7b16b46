//! Simulator step cost (everything but the FLS image) and its parts.
//!
//! Run: `cargo bench -p catena-sim --bench step`. The whole mission must run >= 10x faster
//! than real time on 2 cores with every process, so a 10 ms step without FLS rendering
//! should cost well under 100 us (averaged over the sensor rates).

use catena_sim::vehicle::{Vehicle, VehicleParams};
use catena_sim::world::World;
use catena_sim::{SimConfig, Simulator};
use criterion::{criterion_group, criterion_main, Criterion};

fn bench(c: &mut Criterion) {
    let world = World::builtin("harbor-horizontal").expect("builtin world");
    let start = world.vehicle_start;

    c.bench_function("vehicle_step_10ms", |b| {
        let mut v = Vehicle::new(VehicleParams::default(), start);
        b.iter(|| {
            v.command(&[0.3, 0.3, 0.3, 0.3, 0.0]);
            v.step(0.01, 15.0);
        })
    });

    // 100 steps = 1 s of simulated time: 20 AHRS, 5 DVL (4 beams), 5 depth, 10 multibeam scans.
    c.bench_function("sim_1s_no_fls_harbor_horizontal", |b| {
        let mut sim = Simulator::new(
            world.clone(),
            SimConfig {
                fls_enabled: false,
                ..SimConfig::default()
            },
        )
        .expect("simulator");
        b.iter(|| {
            for _ in 0..100 {
                sim.command(&[0.0, 0.0, 0.31, 0.31, 0.0]);
                let _ = sim.step().expect("step");
            }
        })
    });

    let vertical = World::builtin("harbor-vertical").expect("builtin world");
    c.bench_function("multibeam_scan_harbor_vertical", |b| {
        let mut sim = Simulator::new(
            vertical.clone(),
            SimConfig {
                fls_enabled: false,
                ..SimConfig::default()
            },
        )
        .expect("simulator");
        b.iter(|| sim.scan_multibeam_now())
    });

    c.bench_function("sim_1s_no_fls_harbor_vertical", |b| {
        let mut sim = Simulator::new(
            vertical.clone(),
            SimConfig {
                fls_enabled: false,
                ..SimConfig::default()
            },
        )
        .expect("simulator");
        b.iter(|| {
            for _ in 0..100 {
                let _ = sim.step().expect("step");
            }
        })
    });
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(20);
    targets = bench
}
criterion_main!(benches);
