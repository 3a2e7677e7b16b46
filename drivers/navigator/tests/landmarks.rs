//! Chain landmarks against a synthetic vehicle that follows a straight chain at 0.1 m/s with
//! a biased DVL, seeing the links ahead through a simulated detector (noisy, delayed).

use std::collections::VecDeque;

use catena_bus::msg::{Ahrs, Depth, Dvl, Header, LinkDetection, LinkDetections, MAX_DETECTIONS};
use catena_navigator::node::{apply_step, StepInputs};
use catena_navigator::{Navigator, NavigatorConfig};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

const STEP_NS: u64 = 10_000_000;
/// The chain: links every 0.52 m along north-east-ish, starting 3 m ahead of the vehicle.
const PITCH_M: f64 = 0.52;
const LINKS: usize = 30;
const YAW_RAD: f64 = 0.6;
const SPEED_M_S: f64 = 0.1;
/// DVL surge bias: 3 mm/s (0.3 m of drift over 100 s of following).
const BIAS_M_S: f64 = 0.003;
/// Detector latency: ping to message.
const LATENCY_NS: u64 = 270_000_000;

fn header(stamp_ns: u64) -> Header {
    Header {
        step: stamp_ns / STEP_NS,
        stamp_ns,
        seq: stamp_ns / STEP_NS,
    }
}

fn links() -> Vec<[f64; 2]> {
    let (s, c) = YAW_RAD.sin_cos();
    (0..LINKS)
        .map(|k| {
            let d = 3.0 + k as f64 * PITCH_M;
            [d * c, d * s]
        })
        .collect()
}

struct Outcome {
    /// Horizontal error of the published estimate: at the first detection, and the largest
    /// change of it afterwards (drift while following), m.
    error_at_first_m: f64,
    max_drift_m: f64,
    /// Largest step-to-step change of the published position beyond the vehicle's own motion, m.
    max_jump_m: f64,
    landmarks: usize,
    landmark_positions: Vec<[f64; 2]>,
    /// Identities of the published map at the end, in map order, and landmarks ever added.
    landmark_ids: Vec<u32>,
    landmarks_added: u64,
    /// Detections that updated the filter through a landmark.
    landmark_updates: u64,
}

/// 100 s along the chain. `false_at`: one spurious detection at this world point every
/// 10 s (a lone echo); `landmarks`: the navigator's switch.
fn follow(landmarks: bool, seed: u64, false_at: Option<[f64; 2]>) -> Outcome {
    let cfg = NavigatorConfig {
        landmarks,
        ..Default::default()
    };
    follow_with(cfg, seed, false_at)
}

fn follow_with(cfg: NavigatorConfig, seed: u64, false_at: Option<[f64; 2]>) -> Outcome {
    let mut nav = Navigator::new(cfg).expect("config");
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let dvl_noise = Normal::new(0.0, 0.01).expect("normal");
    let det_noise = Normal::new(0.0, 0.03).expect("normal");
    let chain = links();
    let (s, c) = YAW_RAD.sin_cos();
    // Published estimates, for the pings' navigation.
    let mut published: VecDeque<(u64, [f64; 3])> = VecDeque::new();
    let mut pending: VecDeque<(u64, LinkDetections)> = VecDeque::new();
    let mut first: Option<f64> = None;
    let mut max_drift: f64 = 0.0;
    let mut max_jump: f64 = 0.0;
    let mut last_pub: Option<[f64; 2]> = None;
    for k in 0..10_000u64 {
        let t_ns = k * STEP_NS;
        let t = t_ns as f64 * 1e-9;
        let truth = [SPEED_M_S * t * c, SPEED_M_S * t * s];
        let mut inputs = StepInputs::default();
        if k.is_multiple_of(5) {
            inputs.ahrs.push(Ahrs {
                header: header(t_ns),
                yaw_rad: YAW_RAD,
                ..Default::default()
            });
        }
        if k.is_multiple_of(20) {
            inputs.depth.push(Depth {
                header: header(t_ns),
                depth_m: 14.0,
                depth_std_m: 0.01,
            });
            inputs.dvl.push(Dvl {
                header: header(t_ns),
                velocity_body_m_s: [
                    SPEED_M_S + BIAS_M_S + dvl_noise.sample(&mut rng),
                    dvl_noise.sample(&mut rng),
                    dvl_noise.sample(&mut rng),
                ],
                velocity_std_m_s: [0.01; 3],
                velocity_valid: 1,
                altitude_m: 1.0,
                beam_altitude_m: [0.0; 4],
                altitude_valid: 1,
            });
        }
        // A ping every 125 ms: links 1.2-3.5 m ahead within +-15 deg, published later.
        if k.is_multiple_of(12) && k > 0 {
            if let Some(&(_, nav_at_ping)) = published.back() {
                let mut m = LinkDetections {
                    header: header(t_ns),
                    nav_position_ned_m: nav_at_ping,
                    nav_orientation_rad: [0.0, 0.0, YAW_RAD],
                    ..Default::default()
                };
                let push = |rel: [f64; 2], m: &mut LinkDetections| {
                    let n = m.count as usize;
                    if n < MAX_DETECTIONS {
                        m.detections[n] = LinkDetection {
                            center_world_ned_m: [
                                nav_at_ping[0] + rel[0],
                                nav_at_ping[1] + rel[1],
                                15.0,
                            ],
                            score: 0.8,
                            ..Default::default()
                        };
                        m.count += 1;
                    }
                };
                for l in &chain {
                    let rel = [l[0] - truth[0], l[1] - truth[1]];
                    let ahead = rel[0] * c + rel[1] * s;
                    let side = -rel[0] * s + rel[1] * c;
                    if (1.2..3.5).contains(&ahead)
                        && side.abs() < ahead * 0.27
                        && rng.gen::<f64>() < 0.5
                    {
                        let noisy = [
                            rel[0] + det_noise.sample(&mut rng),
                            rel[1] + det_noise.sample(&mut rng),
                        ];
                        push(noisy, &mut m);
                    }
                }
                if let Some(f) = false_at {
                    if k.is_multiple_of(1000) {
                        push([f[0] - truth[0], f[1] - truth[1]], &mut m);
                    }
                }
                pending.push_back((t_ns + LATENCY_NS, m));
            }
        }
        while pending.front().is_some_and(|(due, _)| *due <= t_ns) {
            if let Some((_, m)) = pending.pop_front() {
                if m.count > 0 && first.is_none() {
                    first = Some(-1.0);
                }
                inputs.links.push(m);
            }
        }
        apply_step(&mut nav, t_ns, inputs);
        if !nav.is_initialised() {
            continue;
        }
        let p = nav.state().position_ned_m;
        published.push_back((t_ns, p));
        while published.len() > 200 {
            published.pop_front();
        }
        let e = (p[0] - truth[0]).hypot(p[1] - truth[1]);
        match first {
            Some(f) if f < 0.0 => first = Some(e),
            Some(f) => max_drift = max_drift.max((e - f).abs()),
            None => {}
        }
        if let Some(q) = last_pub {
            let own = SPEED_M_S * STEP_NS as f64 * 1e-9;
            let jump = ((p[0] - q[0]).hypot(p[1] - q[1]) - own).abs();
            max_jump = max_jump.max(jump);
        }
        last_pub = Some([p[0], p[1]]);
    }
    Outcome {
        error_at_first_m: first.unwrap_or(f64::NAN),
        max_drift_m: max_drift,
        max_jump_m: max_jump,
        landmarks: nav.landmark_count(),
        landmark_positions: nav.landmark_positions(),
        landmark_ids: nav.landmark_map().as_slice().iter().map(|l| l.id).collect(),
        landmarks_added: nav.counters().landmarks_added,
        landmark_updates: nav.counters().landmark_updates,
    }
}

#[test]
fn chain_landmarks_stop_the_dead_reckoning_drift() {
    for seed in [1, 2, 3] {
        let dr = follow(false, seed, None);
        let lm = follow(true, seed, None);
        eprintln!(
            "seed {seed}: dead reckoning drift {:.3} m (jump {:.4}), with landmarks {:.3} m ({} landmarks, \
             error at first detection {:.3} m, largest jump {:.4} m)",
            dr.max_drift_m, dr.max_jump_m, lm.max_drift_m, lm.landmarks, lm.error_at_first_m, lm.max_jump_m
        );
        // 3 mm/s over ~70 s of following: ~0.2 m.
        assert!(dr.max_drift_m > 0.15, "seed {seed}: {}", dr.max_drift_m);
        assert!(lm.max_drift_m < 0.06, "seed {seed}: {}", lm.max_drift_m);
        assert_eq!(dr.landmarks, 0);
        assert!(
            lm.landmarks >= 15,
            "seed {seed}: {} landmarks",
            lm.landmarks
        );
        // Corrections are released at 2 cm/s, 0.2 mm per 10 ms step: the published position
        // moves no more abruptly than plain dead reckoning does on its DVL updates.
        assert!(
            lm.max_jump_m < dr.max_jump_m + 0.002,
            "seed {seed}: jump {} vs {}",
            lm.max_jump_m,
            dr.max_jump_m
        );
    }
}

#[test]
fn corrections_released_at_once_would_jump() {
    let cfg = NavigatorConfig {
        landmark_max_correction_rate_m_s: 100.0,
        ..Default::default()
    };
    let dr = follow(false, 1, None);
    let raw = follow_with(cfg, 1, None);
    assert!(
        raw.max_jump_m > dr.max_jump_m + 0.005,
        "{} vs {}",
        raw.max_jump_m,
        dr.max_jump_m
    );
}

#[test]
fn landmarks_sit_on_the_links_and_a_lone_echo_never_becomes_one() {
    let (s, c) = YAW_RAD.sin_cos();
    // 1.5 m to the side of the chain, 5 m along: seen once every 10 s.
    let echo = [5.0 * c - 1.5 * s, 5.0 * s + 1.5 * c];
    let lm = follow(true, 4, Some(echo));
    let chain = links();
    for p in &lm.landmark_positions {
        let d = chain
            .iter()
            .map(|l| (l[0] - p[0]).hypot(l[1] - p[1]))
            .fold(f64::INFINITY, f64::min);
        // The map carries the error at first sighting plus a few cm.
        assert!(
            d < lm.error_at_first_m + 0.1,
            "landmark {p:?} is {d:.3} m from every link"
        );
        assert!(
            (p[0] - echo[0]).hypot(p[1] - echo[1]) > 0.5,
            "the echo became a landmark"
        );
    }
}

#[test]
fn a_landmark_keeps_its_identity_and_a_dropped_one_is_never_renamed() {
    // Room for 3: the chain has more links, so the oldest are dropped as the vehicle goes.
    let cfg = NavigatorConfig {
        max_landmarks: 3,
        ..Default::default()
    };
    let out = follow_with(cfg, 1, None);
    assert!(out.landmarks_added > 3, "{}", out.landmarks_added);
    assert_eq!(out.landmark_ids.len(), 3);
    // Distinct, in the order they entered, the newest the last one given.
    assert!(
        out.landmark_ids.windows(2).all(|w| w[0] < w[1]),
        "{:?}",
        out.landmark_ids
    );
    assert_eq!(
        u64::from(*out.landmark_ids.last().expect("three")),
        out.landmarks_added - 1
    );
}

#[test]
fn a_landmark_updates_at_most_once_per_min_interval() {
    let every = follow(true, 1, None);
    let spaced = follow_with(
        NavigatorConfig {
            landmark_min_interval_s: 2.0,
            ..Default::default()
        },
        1,
        None,
    );
    // ~100 s with a few links in view at a time: fewer updates, drift still held.
    assert!(
        spaced.landmark_updates * 2 < every.landmark_updates,
        "{} vs {}",
        spaced.landmark_updates,
        every.landmark_updates
    );
    assert!(spaced.landmark_updates > 0);
    assert!(spaced.max_drift_m < 0.1, "{}", spaced.max_drift_m);
    assert!(NavigatorConfig {
        landmark_min_interval_s: -1.0,
        ..Default::default()
    }
    .validate()
    .is_err());
}
