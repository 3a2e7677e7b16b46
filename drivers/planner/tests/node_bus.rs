//! The planner node on a real bus, in lockstep: a stand-in clock owner publishes the vehicle's
//! navigation estimate and link detections of three links; the node publishes the waypoints
//! on every recomputation and at least at 2 Hz, and obeys the advance command.

use std::time::Duration;

use catena_bus::cleanup::clean_namespace;
use catena_bus::msg::{LinkDetection, LinkDetections, NavState, PlannerCommand, Waypoints};
use catena_bus::{services, BusNode, ClockOwner, NodeConfig, Params};

#[test]
fn the_node_publishes_waypoints_on_change_and_at_two_hertz() {
    let ns = format!("plantest-{}", std::process::id());
    let node_ns = ns.clone();
    let worker = std::thread::spawn(move || {
        catena_planner::node::run_node(&NodeConfig::lockstep("planner", node_ns), &Params::new())
    });
    let mut sim = BusNode::open(&NodeConfig::lockstep("sim", ns.clone())).expect("open");
    let mut nav_pub = sim.publisher::<NavState>(services::NAV).expect("pub");
    let mut det_pub = sim
        .publisher::<LinkDetections>(services::LINK_DETECTIONS)
        .expect("pub");
    let mut cmd_pub = sim
        .publisher::<PlannerCommand>(services::PLANNER_COMMAND)
        .expect("pub");
    let mut wp_sub = sim
        .subscriber::<Waypoints>(services::WAYPOINTS)
        .expect("sub");
    let mut owner = ClockOwner::new(
        &mut sim,
        &["planner".to_string()],
        Duration::from_millis(10),
        false,
    )
    .expect("owner");
    let links = [[1.0, 0.0, 15.0], [1.48, 0.0, 15.0], [1.96, 0.0, 15.0]];
    let mut received = Vec::new();
    for k in 1..=300u64 {
        let step = owner.begin_step();
        for w in wp_sub.take(&step) {
            received.push((k, w));
        }
        let nav = NavState {
            position_ned_m: [0.0, 0.0, 13.5],
            valid: 1,
            ..Default::default()
        };
        nav_pub.publish(&step, &nav).expect("publish");
        // Detections of all three links in steps 10, 20, 30 (3 detections each: support 3).
        if k % 10 == 0 && k <= 30 {
            // Seen from three places 0.4 m apart (a waypoint needs distinct viewpoints).
            let mut m = LinkDetections {
                count: 3,
                nav_position_ned_m: [0.04 * k as f64 - 1.2, 0.0, 13.5],
                ..Default::default()
            };
            for (slot, l) in m.detections.iter_mut().zip(&links) {
                *slot = LinkDetection {
                    center_world_ned_m: [l[0], l[1] + 0.01 * k as f64 / 10.0, l[2]],
                    ..Default::default()
                };
            }
            det_pub.publish(&step, &m).expect("publish");
        }
        if k == 200 {
            let c = PlannerCommand {
                command: 2,
                ..Default::default()
            };
            cmd_pub.publish(&step, &c).expect("publish");
        }
        owner.finish_step(&step).expect("finish");
    }
    owner.shutdown().expect("shutdown");
    worker.join().expect("thread").expect("node");
    drop((nav_pub, det_pub, cmd_pub, wp_sub, owner, sim));
    let _ = clean_namespace(&ns);

    // The third recomputation (step 30) is answered in step 31 with three waypoints.
    let (_, w31) = received
        .iter()
        .find(|(k, _)| *k == 31)
        .copied()
        .expect("waypoints after the third detection message");
    assert_eq!(w31.count, 3);
    assert_eq!(w31.current, 0);
    assert_eq!(w31.detections_total, 9);
    assert_eq!(w31.last_detection_ns, 300_000_000);
    assert_eq!(w31.has_farthest, 1);
    assert!((w31.farthest_ned_m[0] - 1.96).abs() < 1e-9);
    assert!(
        (w31.waypoints[0].position_ned_m[0] - 1.0).abs() < 1e-9,
        "nearest first"
    );
    // Never more than 0.5 s without a publication.
    let ks: Vec<u64> = received.iter().map(|(k, _)| *k).collect();
    assert!(ks.windows(2).all(|p| p[1] - p[0] <= 50), "{ks:?}");
    assert!(ks.len() < 20, "not every step: {}", ks.len());
    // The advance command of step 200 is published in step 201.
    let (_, w201) = received
        .iter()
        .find(|(k, _)| *k == 201)
        .copied()
        .expect("answer to the command");
    assert_eq!(w201.current, 1);
    assert_eq!(w201.waypoints[0].visited, 1);
}
