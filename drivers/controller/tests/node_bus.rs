//! The controller node on a real bus, in lockstep: a stand-in clock owner (the simulator's
//! role) publishes the navigation estimate and a goal; the node answers every step with
//! thruster setpoints and a status stamped for the next step.

use std::time::Duration;

use catena_bus::msg::{
    ControlMode, ControllerGoal, ControllerStatus, NavState, ThrusterSetpoints, YawMode,
};
use catena_bus::{services, BusNode, ClockOwner, NodeConfig, Params};

#[test]
fn the_node_answers_every_step_in_lockstep() {
    let ns = format!("ctltest-{}", std::process::id());
    let node_ns = ns.clone();
    let worker = std::thread::spawn(move || {
        let params = Params::parse(["safety.max_depth_m=40"]).unwrap();
        catena_controller::node::run_node(&NodeConfig::lockstep("controller", node_ns), &params)
    });

    let mut sim = BusNode::open(&NodeConfig::lockstep("sim", ns.clone())).unwrap();
    let mut nav_pub = sim.publisher::<NavState>(services::NAV).unwrap();
    let mut goal_pub = sim
        .publisher::<ControllerGoal>(services::CONTROLLER_GOAL)
        .unwrap();
    let mut thr_sub = sim
        .subscriber::<ThrusterSetpoints>(services::THRUSTERS)
        .unwrap();
    let mut status_sub = sim
        .subscriber::<ControllerStatus>(services::CONTROLLER_STATUS)
        .unwrap();
    let mut owner = ClockOwner::new(
        &mut sim,
        &["controller".to_string()],
        Duration::from_millis(10),
        false,
    )
    .unwrap();

    let nav = NavState {
        position_ned_m: [0.0, 0.0, 10.0],
        altitude_m: 5.0,
        altitude_valid: 1,
        valid: 1,
        ..Default::default()
    };
    let goal = ControllerGoal {
        goal_id: 42,
        mode: ControlMode::Waypoint as u8,
        yaw_mode: YawMode::PathTangent as u8,
        pose: [5.0, 0.0, 10.0, 0.0],
        max_speed_m_s: 0.2,
        tolerance_m: 0.3,
        ..Default::default()
    };
    let mut statuses = Vec::new();
    let mut setpoints = Vec::new();
    for k in 1..=30u64 {
        let step = owner.begin_step();
        assert_eq!(step.index, k);
        for s in thr_sub.take(&step) {
            setpoints.push((k, s));
        }
        for s in status_sub.take(&step) {
            statuses.push((k, s));
        }
        nav_pub.publish(&step, &nav).unwrap();
        if k % 10 == 1 {
            goal_pub.publish(&step, &goal).unwrap();
        }
        owner.finish_step(&step).unwrap();
    }
    owner.shutdown().unwrap();
    worker.join().unwrap().unwrap();

    // One answer per step from step 2 on (each published in step k-1, stamped k).
    assert_eq!(setpoints.len(), 29, "{setpoints:?}");
    assert_eq!(statuses.len(), 29);
    for (k, s) in &statuses {
        assert_eq!(s.header.step, *k);
    }
    // Step 1's answer already saw the nav and goal of step 1.
    let (_, first) = statuses[0];
    assert_eq!(first.goal_id, 42);
    assert_eq!(first.mode, ControlMode::Waypoint as u8);
    assert!((first.distance_m - 5.0).abs() < 1e-9);
    let (_, sp) = setpoints[5];
    assert!(sp.setpoints[0] > 0.0 && sp.setpoints[1] > 0.0, "{sp:?}");
}
