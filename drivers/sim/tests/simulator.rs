//! The simulator: sensor rates and noise, multibeam geometry, thrust timeout, FLS pipeline,
//! frame dropping and determinism.

use catena_bus::msg::{NavState, ThrusterSetpoints};
use catena_sim::world::World;
use catena_sim::{SimConfig, Simulator, StepOutput};

fn no_fls() -> SimConfig {
    SimConfig {
        fls_enabled: false,
        ..Default::default()
    }
}

fn run(sim: &mut Simulator, steps: usize) -> Vec<StepOutput> {
    (0..steps).map(|_| sim.step().unwrap()).collect()
}

fn std_dev(v: &[f64]) -> (f64, f64) {
    let n = v.len() as f64;
    let m = v.iter().sum::<f64>() / n;
    (
        m,
        (v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (n - 1.0)).sqrt(),
    )
}

/// Keeps the (positively buoyant) vehicle still with a little down thrust.
fn hover(sim: &mut Simulator) {
    sim.command(&[0.0, 0.0, 0.313, 0.313, 0.0]);
}

#[test]
fn sensors_come_at_their_rates() {
    let mut sim = Simulator::new(World::builtin("tank-horizontal").unwrap(), no_fls()).unwrap();
    let out = run(&mut sim, 1000); // 10 s
    let count = |f: &dyn Fn(&StepOutput) -> bool| out.iter().filter(|o| f(o)).count();
    let near = |n: usize, want: usize| n.abs_diff(want) <= 1;
    assert!(near(count(&|o| o.ahrs.is_some()), 200), "AHRS 20 Hz");
    assert!(near(count(&|o| o.dvl.is_some()), 50), "DVL 5 Hz");
    assert!(near(count(&|o| o.depth.is_some()), 50), "depth 5 Hz");
    assert!(
        near(count(&|o| o.multibeam.is_some()), 100),
        "multibeam 10 Hz"
    );
    assert_eq!(count(&|o| o.fls.is_some()), 0, "FLS disabled");
    for o in &out {
        assert_eq!(o.truth.header.step, o.step);
        if let Some(d) = &o.dvl {
            assert_eq!(d.header.step, o.step);
            assert_eq!(d.header.stamp_ns, (o.time_s * 1e9).round() as u64);
        }
    }
}

#[test]
fn sensor_noise_matches_the_configured_statistics() {
    let world = World::builtin("harbor-horizontal").unwrap();
    let dvl_cfg = world.sensors.dvl.clone();
    let mut sim = Simulator::new(
        world,
        SimConfig {
            seed: 5,
            ..no_fls()
        },
    )
    .unwrap();
    let (mut dz, mut du, mut dalt, mut dyaw, mut dropouts, mut dvl_n) =
        (vec![], vec![], vec![], vec![], 0, 0);
    for _ in 0..60_000 {
        hover(&mut sim);
        let o = sim.step().unwrap();
        if let Some(d) = &o.depth {
            dz.push(d.depth_m - o.truth.position_ned_m[2]);
        }
        if let Some(a) = &o.ahrs {
            dyaw.push(a.yaw_rad - o.truth.orientation_rad[2]);
        }
        if let Some(d) = &o.dvl {
            dvl_n += 1;
            if d.velocity_valid == 1 {
                du.push(d.velocity_body_m_s[0] - o.truth.velocity_body_m_s[0]);
            } else {
                dropouts += 1;
            }
            assert_eq!(d.altitude_valid, 1);
            dalt.push(d.altitude_m - o.truth.altitude_m);
            // Every beam returns over the open seabed, and the altitude is their mean.
            let beams = d.beam_altitude_m;
            assert!(beams.iter().all(|&b| b > 0.0), "{beams:?}");
            let mean = beams.iter().sum::<f64>() / 4.0;
            assert!(
                (mean - d.altitude_m).abs() < 1e-9,
                "{beams:?} {}",
                d.altitude_m
            );
        }
    }
    let (mz, sz) = std_dev(&dz);
    assert!(
        mz.abs() < 0.002 && (sz - 0.01).abs() < 0.001,
        "depth {mz} {sz}"
    );
    let (mu, su) = std_dev(&du);
    let bias = sim.truth().dvl_bias_m_s[0];
    assert!((mu - bias).abs() < 0.001, "DVL bias {mu} vs {bias}");
    assert!(
        (su - dvl_cfg.velocity_noise_m_s).abs() < 0.001,
        "DVL noise {su}"
    );
    let rate = dropouts as f64 / dvl_n as f64;
    assert!(
        (rate - dvl_cfg.dropout_probability).abs() < 0.01,
        "dropouts {rate}"
    );
    let (ma, sa) = std_dev(&dalt);
    assert!(
        ma.abs() < 0.02 && sa < 0.03,
        "altitude from the beams {ma} {sa}"
    );
    // 10 minutes: the yaw error drifts slowly (a few mrad), white noise ~1 mrad
    let first = std_dev(&dyaw[..200]).0;
    let last = std_dev(&dyaw[dyaw.len() - 200..]).0;
    assert!((last - first).abs() < 0.1, "slow drift {first} -> {last}");
    assert!(last != first);
}

#[test]
fn thrust_is_cut_half_a_second_after_the_last_setpoint() {
    let mut sim = Simulator::new(World::builtin("tank-horizontal").unwrap(), no_fls()).unwrap();
    let sp = ThrusterSetpoints {
        setpoints: [0.8, 0.8, 0.0, 0.0, 0.0],
        ..Default::default()
    };
    assert!(sim.set_thrusters(&sp));
    run(&mut sim, 50);
    assert!(sim.vehicle().effective_setpoints()[0] > 0.0);
    run(&mut sim, 1);
    assert_eq!(sim.vehicle().effective_setpoints(), [0.0; 5]);
    let bad = ThrusterSetpoints {
        setpoints: [f64::NAN, 0.0, 0.0, 0.0, 0.0],
        ..Default::default()
    };
    assert!(!sim.set_thrusters(&bad), "invalid setpoints are rejected");
}

#[test]
fn multibeam_sees_a_wall_at_the_right_range_and_beam() {
    let text = "name: wall\nwater: {depth_m: 30}\nseabed: {reflectivity: 0.0}\n\
                vehicle: {position_ned_m: [0, 0, 10], yaw_deg: 0}\n\
                objects:\n  - {type: wall, center_ned_m: [6.0, 0.0, 10.0], size_m: [1.0, 40.0, 8.0], reflectivity: 1.0}\n\
                sensors:\n  multibeam: {spurious_probability: 0, range_noise_m: 0.005}\n";
    let world = World::from_yaml(text, "wall.yaml").unwrap();
    let mount_x = world.sensors.multibeam.mounting.position_body_m[0];
    let mut sim = Simulator::new(world, no_fls()).unwrap();
    let scan = sim.scan_multibeam_now();
    assert_eq!(scan.num_beams, 480);
    let d = 5.5 - mount_x; // wall face at x = 5.5
    let centre = &scan.beams[239..241];
    for b in centre {
        assert!(b.angle_rad.abs() < 0.005);
        assert!((b.range_m as f64 - d).abs() < 0.03, "{b:?} vs {d}");
    }
    let mut hits = 0;
    for b in scan.beams.iter().take(480) {
        if b.range_m > 0.0 {
            hits += 1;
            let expect = d / (b.angle_rad as f64).cos();
            assert!(
                (b.range_m as f64 - expect).abs() < 0.05 + 0.01 * expect,
                "{b:?} vs {expect}"
            );
        }
    }
    // beyond +-60 deg the wall would be > 9.9 m: inside 20 m range, so (almost) all beams hit
    assert!(hits > 450, "{hits}");
    assert!((scan.beams[0].angle_rad as f64 + 60f64.to_radians()).abs() < 1e-4);
    assert!((scan.beams[479].angle_rad as f64 - 60f64.to_radians()).abs() < 1e-4);
}

#[test]
fn multibeam_sees_the_hanging_chain_and_the_buoy() {
    let mut sim = Simulator::new(
        World::builtin("tank-vertical-chain-buoy").unwrap(),
        no_fls(),
    )
    .unwrap();
    let w = sim.world().clone();
    let chain_xy = w.scene.links[0].center_ned_m.xy();
    let scan = sim.scan_multibeam_now();
    let pose = sim.vehicle_pose();
    let m = &w.sensors.multibeam.mounting;
    let origin = pose * nalgebra::Point3::from(nalgebra::Vector3::from(m.position_body_m));
    let mut near_chain = 0;
    let mut near_buoy = 0;
    for b in scan.beams.iter().take(scan.num_beams as usize) {
        if b.range_m <= 0.0 {
            continue;
        }
        let dir = pose.rotation
            * nalgebra::Vector3::new((b.angle_rad as f64).cos(), (b.angle_rad as f64).sin(), 0.0);
        let p = origin.coords + dir * b.range_m as f64;
        if (p.xy() - chain_xy).norm() < 0.4 {
            near_chain += 1;
        }
        if (p.xy() - nalgebra::Vector2::new(7.0, -1.5)).norm() < 0.4 {
            near_buoy += 1;
        }
    }
    assert!(near_chain >= 3, "returns on the chain: {near_chain}");
    assert!(near_buoy >= 3, "returns on the buoy: {near_buoy}");
}

fn fls_run(cfg: SimConfig, world: &str, steps: usize) -> (Vec<(u64, Vec<u8>)>, Simulator) {
    let mut sim = Simulator::new(World::builtin(world).unwrap(), cfg).unwrap();
    let nav = NavState {
        position_ned_m: [0.1, 0.2, 4.0],
        valid: 1,
        altitude_m: 1.0,
        altitude_valid: 1,
        ..Default::default()
    };
    sim.set_nav(&nav);
    let mut frames = Vec::new();
    for _ in 0..steps {
        hover(&mut sim);
        let o = sim.step().unwrap();
        if let Some(f) = o.fls {
            assert_eq!(f.header.nav_position_ned_m, nav.position_ned_m);
            assert_eq!(f.header.nav_altitude_valid, 1);
            assert_eq!(f.header.header.step, o.step);
            assert!(f.header.validate_with_payload(f.samples.len()).is_ok());
            frames.push((f.header.frame_index, f.samples));
        }
    }
    (frames, sim)
}

#[test]
fn fls_frames_are_deterministic_and_the_worker_matches_inline() {
    let cfg = SimConfig {
        seed: 9,
        ..Default::default()
    };
    let (a, _) = fls_run(cfg.clone(), "tank-horizontal", 130);
    let (b, _) = fls_run(cfg.clone(), "tank-horizontal", 130);
    assert_eq!(a.len(), 11, "8 fps over 1.3 s");
    assert_eq!(a, b, "same seed, same bytes");
    let (c, _) = fls_run(
        SimConfig {
            fls_latency_steps: 5,
            ..cfg.clone()
        },
        "tank-horizontal",
        135,
    );
    assert_eq!(
        a, c,
        "the threaded pipeline delivers the same frames, 5 steps later"
    );
    let (d, _) = fls_run(SimConfig { seed: 10, ..cfg }, "tank-horizontal", 130);
    assert_ne!(a, d, "another seed, other speckle");
}

#[test]
fn sensor_streams_are_independent() {
    let dvl = |mb: bool| {
        let mut w = World::builtin("tank-horizontal").unwrap();
        w.sensors.multibeam.enabled = mb;
        let mut sim = Simulator::new(
            w,
            SimConfig {
                seed: 3,
                ..no_fls()
            },
        )
        .unwrap();
        run(&mut sim, 300)
            .into_iter()
            .filter_map(|o| o.dvl.map(|d| d.velocity_body_m_s))
            .collect::<Vec<_>>()
    };
    assert_eq!(dvl(true), dvl(false));
}

#[test]
fn fls_drop_drops_about_the_requested_fraction() {
    let (frames, sim) = fls_run(
        SimConfig {
            fls_drop: 0.5,
            seed: 4,
            ..Default::default()
        },
        "tank-horizontal",
        500,
    );
    let t = sim.truth();
    assert_eq!(t.fls_frames.len(), 41, "8 fps over 5 s, the first at t = 0");
    let published = t.fls_frames.iter().filter(|f| f.published).count();
    assert_eq!(published, frames.len());
    assert!((10..=30).contains(&published), "{published}");
    // dropped frames leave gaps in frame_index
    assert!(frames.windows(2).any(|w| w[1].0 > w[0].0 + 1));
}

#[test]
fn ground_truth_lists_links_in_the_footprint() {
    let (_, sim) = fls_run(SimConfig::default(), "tank-horizontal", 130);
    let t = sim.final_truth();
    assert_eq!(t.links.len(), 13);
    assert!(t.chain.as_ref().unwrap().centreline_ned_m.len() == 13);
    // the vehicle starts 1.5 m before the chain at 1 m altitude: the first links are in view
    let f = &t.fls_frames[0];
    assert!(!f.links_in_footprint.is_empty(), "{f:?}");
    assert!(f.links_in_footprint.contains(&0) || f.links_in_footprint.contains(&1));
    assert!(t.trajectory.len() >= 12);
    assert_eq!(t.steps, 130);
    let dir = std::env::temp_dir().join(format!("catena-sim-gt-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let p = dir.join("truth.json");
    t.write_atomic(&p).unwrap();
    let back = catena_sim::truth::GroundTruth::load(&p).unwrap();
    assert_eq!(back.links.len(), t.links.len());
    assert_eq!(back.fls_frames.len(), t.fls_frames.len());
    for (a, b) in back.links.iter().zip(&t.links) {
        for k in 0..3 {
            assert!((a.center_ned_m[k] - b.center_ned_m[k]).abs() < 1e-12);
        }
    }
    std::fs::remove_dir_all(&dir).unwrap();
}
