//! Planner recomputation cost: mean shift over all detections plus matching and sorting.
//!
//! Target (issue 6): 1,000 detections in at most 5 ms. scikit-learn's `MeanShift` takes about
//! 1 s for 400 points on the reference machine (`shared/notes/peers-measured.md`).

use catena_planner::{MeanShift, Planner, PlannerConfig};
use criterion::{black_box, criterion_group, criterion_main, BenchmarkId, Criterion};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

/// `n` detections of a chain of 0.48 m pitch with a bend: 95 % around 20 link centres
/// (5 cm scatter), 5 % uniform outliers over a 20 m x 20 m box.
fn detections(n: usize, seed: u64) -> Vec<[f64; 3]> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let noise = Normal::new(0.0, 0.05).expect("sigma");
    let mut links = Vec::new();
    let (mut x, mut y, mut h) = (0.0f64, 0.0f64, 0.3f64);
    for i in 0..20 {
        links.push([x, y]);
        if i == 10 {
            h += 0.8;
        }
        x += 0.48 * h.cos();
        y += 0.48 * h.sin();
    }
    (0..n)
        .map(|i| {
            if i % 20 == 19 {
                [rng.gen_range(-5.0..15.0), rng.gen_range(-5.0..15.0), 15.0]
            } else {
                let l = links[rng.gen_range(0..links.len())];
                [
                    l[0] + noise.sample(&mut rng),
                    l[1] + noise.sample(&mut rng),
                    15.0,
                ]
            }
        })
        .collect()
}

fn bench(c: &mut Criterion) {
    let mut g = c.benchmark_group("planner");
    for n in [400usize, 1000, 5000] {
        let pts = detections(n, 1);
        let xy: Vec<[f64; 2]> = pts.iter().map(|p| [p[0], p[1]]).collect();
        g.bench_with_input(BenchmarkId::new("mean_shift", n), &xy, |b, xy| {
            let ms = MeanShift::new(0.24);
            b.iter(|| black_box(ms.cluster(black_box(xy))))
        });
        let mut planner = Planner::new(PlannerConfig::default()).expect("default config");
        for (i, p) in pts.iter().enumerate() {
            planner.insert(*p, i as u64 * 10_000_000);
        }
        g.bench_function(BenchmarkId::new("recompute", n), |b| {
            b.iter(|| {
                planner.recompute();
                black_box(planner.waypoints().len())
            })
        });
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
