//! The navigator node on a real bus, in lockstep: a stand-in clock owner (the simulator's
//! role) publishes AHRS at 20 Hz and DVL and depth at 5 Hz for a vehicle going north-east at
//! 0.2 m/s; the node answers every step with a navigation estimate stamped for the next step.

use std::time::Duration;

use catena_bus::cleanup::clean_namespace;
use catena_bus::msg::{Ahrs, Depth, Dvl, NavState};
use catena_bus::{services, BusNode, ClockOwner, NodeConfig, Params};

#[test]
fn the_node_publishes_an_estimate_every_step() {
    let ns = format!("navtest-{}", std::process::id());
    let node_ns = ns.clone();
    let worker = std::thread::spawn(move || {
        let params = Params::parse(["initial_north_m=2", "initial_east_m=-1"]).expect("params");
        catena_navigator::node::run_node(&NodeConfig::lockstep("navigator", node_ns), &params)
    });
    let mut sim = BusNode::open(&NodeConfig::lockstep("sim", ns.clone())).expect("open");
    let mut ahrs_pub = sim.publisher::<Ahrs>(services::AHRS).expect("pub");
    let mut dvl_pub = sim.publisher::<Dvl>(services::DVL).expect("pub");
    let mut depth_pub = sim.publisher::<Depth>(services::DEPTH).expect("pub");
    let mut nav_sub = sim.subscriber::<NavState>(services::NAV).expect("sub");
    let mut owner = ClockOwner::new(
        &mut sim,
        &["navigator".to_string()],
        Duration::from_millis(10),
        false,
    )
    .expect("owner");
    let yaw = std::f64::consts::FRAC_PI_4;
    let mut estimates = Vec::new();
    for k in 1..=400u64 {
        let step = owner.begin_step();
        for n in nav_sub.take(&step) {
            estimates.push((k, n));
        }
        if k % 5 == 1 {
            let a = Ahrs {
                yaw_rad: yaw,
                orientation_std_rad: [1e-3; 3],
                ..Default::default()
            };
            ahrs_pub.publish(&step, &a).expect("publish");
        }
        if k % 20 == 1 {
            let d = Depth {
                depth_m: 8.0,
                depth_std_m: 0.01,
                ..Default::default()
            };
            depth_pub.publish(&step, &d).expect("publish");
            // A NaN reading in the middle: dropped by the bus or the filter, never used.
            let v = if k == 201 { f64::NAN } else { 0.2 };
            let m = Dvl {
                velocity_body_m_s: [v, 0.0, 0.0],
                velocity_std_m_s: [0.01; 3],
                altitude_m: 2.0,
                velocity_valid: 1,
                altitude_valid: 1,
                ..Default::default()
            };
            dvl_pub.publish(&step, &m).expect("publish");
        }
        owner.finish_step(&step).expect("finish");
    }
    owner.shutdown().expect("shutdown");
    worker.join().expect("thread").expect("node");
    drop((ahrs_pub, dvl_pub, depth_pub, nav_sub, owner, sim));
    let _ = clean_namespace(&ns);

    // One estimate per step from step 2 on, each stamped for the step it is consumed in.
    assert_eq!(estimates.len(), 399);
    for (k, n) in &estimates {
        assert_eq!(n.header.step, *k);
        assert_eq!(n.header.stamp_ns, (k - 1) * 10_000_000);
    }
    // Step 1 had all three sensors: valid from the first estimate.
    assert_eq!(estimates[0].1.valid, 1);
    // After 3.99 s at 0.2 m/s heading north-east from (2, -1).
    let (_, last) = estimates[estimates.len() - 1];
    let t = 3.99;
    let d = 0.2 * (t - 0.01);
    assert!(
        (last.position_ned_m[0] - (2.0 + d * yaw.cos())).abs() < 0.01,
        "{last:?}"
    );
    assert!(
        (last.position_ned_m[1] - (-1.0 + d * yaw.sin())).abs() < 0.01,
        "{last:?}"
    );
    assert!((last.position_ned_m[2] - 8.0).abs() < 0.01);
    assert_eq!(last.altitude_valid, 1);
    assert!((last.altitude_m - 2.0).abs() < 0.01);
    assert!(estimates
        .iter()
        .all(|(_, n)| n.position_ned_m.iter().all(|v| v.is_finite())));
}
