//! Cost of one second of navigation (100 lockstep steps of 10 ms: 20 AHRS, 5 DVL, 5 depth
//! readings and 8 link-detection messages of 3 detections) with 0, 13 and 48 chain landmarks
//! in the state (48 is `max_landmarks`).

use catena_bus::msg::{Ahrs, Depth, Dvl, Header, LinkDetection, LinkDetections};
use catena_navigator::node::{apply_step, StepInputs};
use catena_navigator::{Navigator, NavigatorConfig};
use criterion::{black_box, criterion_group, criterion_main, BenchmarkId, Criterion};

const STEP_NS: u64 = 10_000_000;

fn header(t_ns: u64) -> Header {
    Header {
        step: t_ns / STEP_NS,
        stamp_ns: t_ns,
        seq: t_ns / STEP_NS,
    }
}

/// Link `j` of a straight row 0.6 m apart, 2 m ahead of the origin.
fn link(j: usize) -> [f64; 2] {
    [2.0 + 0.6 * j as f64, 0.0]
}

fn detections(t_ns: u64, links: &[usize]) -> LinkDetections {
    let mut m = LinkDetections {
        header: header(t_ns),
        ..Default::default()
    };
    for (slot, &j) in m.detections.iter_mut().zip(links) {
        let l = link(j);
        *slot = LinkDetection {
            center_world_ned_m: [l[0], l[1], 15.0],
            score: 0.8,
            ..Default::default()
        };
        m.count += 1;
    }
    m
}

fn inputs(k: u64, links: &[usize]) -> StepInputs {
    let t_ns = k * STEP_NS;
    let mut i = StepInputs::default();
    if k.is_multiple_of(5) {
        i.ahrs.push(Ahrs {
            header: header(t_ns),
            ..Default::default()
        });
    }
    if k.is_multiple_of(20) {
        i.depth.push(Depth {
            header: header(t_ns),
            depth_m: 14.0,
            depth_std_m: 0.01,
        });
        i.dvl.push(Dvl {
            header: header(t_ns),
            velocity_std_m_s: [0.01; 3],
            velocity_valid: 1,
            altitude_m: 1.0,
            altitude_valid: 1,
            ..Default::default()
        });
    }
    if k % 12 == 6 && !links.is_empty() {
        i.links.push(detections(t_ns, links));
    }
    i
}

/// A navigator at rest with `n` landmarks, and the step index it is at.
fn navigator(n: usize) -> (Navigator, u64) {
    let mut nav = Navigator::new(NavigatorConfig::default()).expect("config");
    let mut k = 0u64;
    for j in 0..n {
        // Three detections of link j make it a landmark.
        for _ in 0..36 {
            apply_step(&mut nav, k * STEP_NS, inputs(k, &[j]));
            k += 1;
        }
    }
    for _ in 0..20 {
        apply_step(&mut nav, k * STEP_NS, inputs(k, &[]));
        k += 1;
    }
    assert_eq!(nav.landmark_count(), n);
    (nav, k)
}

fn one_second(c: &mut Criterion) {
    let mut g = c.benchmark_group("navigator_one_second");
    for n in [0usize, 13, 48] {
        let (nav, k0) = navigator(n);
        let seen: Vec<usize> = (0..n.min(3)).collect();
        g.bench_with_input(BenchmarkId::from_parameter(n), &n, |b, _| {
            b.iter_batched(
                || nav.clone(),
                |mut nav| {
                    for k in k0..k0 + 100 {
                        apply_step(&mut nav, k * STEP_NS, inputs(k, &seen));
                    }
                    black_box(nav.state())
                },
                criterion::BatchSize::SmallInput,
            )
        });
    }
    g.finish();
}

criterion_group!(benches, one_second);
criterion_main!(benches);
