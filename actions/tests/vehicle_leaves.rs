//! The vehicle leaves in small trees, with the vehicle link fed by hand as the executive's
//! step loop would feed it from the bus.

use std::cell::RefCell;
use std::path::Path;
use std::rc::Rc;

use catena_actions::vehicle::{MotionRequest, Shared, VehicleLink};
use catena_bus::msg::{
    ControlMode, ControllerStatus, LinkDetections, NavState, Waypoint, Waypoints, YawMode,
};
use catena_engine::{LoadOptions, Mission, Status, Tree, Value};

fn tree(yaml: &str) -> (Tree, Shared) {
    let link: Shared = Rc::new(RefCell::new(VehicleLink::new()));
    let reg = catena_actions::registry_with_link(&link);
    let opts = LoadOptions::default();
    let m = Mission::from_source(Path::new("test.yaml"), yaml, &reg, &opts)
        .unwrap_or_else(|e| panic!("{e}"));
    (m.build(&reg, &opts).unwrap_or_else(|e| panic!("{e}")), link)
}

fn nav(x: f64, y: f64, yaw: f64) -> NavState {
    NavState {
        position_ned_m: [x, y, 14.0],
        orientation_rad: [0.0, 0.0, yaw],
        altitude_m: 1.0,
        altitude_valid: 1,
        valid: 1,
        ..Default::default()
    }
}

fn waypoints(points: &[[f64; 2]], current: u32) -> Waypoints {
    let mut w = Waypoints {
        count: points.len() as u32,
        current,
        ..Default::default()
    };
    for (i, p) in points.iter().enumerate() {
        w.waypoints[i] = Waypoint {
            position_ned_m: [p[0], p[1], 15.0],
            support: 5,
            visited: u8::from((i as u32) < current),
        };
    }
    w
}

/// Ticks a `TurnAround` tree every 0.5 s from t = 1 s (at most `max_ticks` times) with the
/// vehicle at the origin turning at once to every heading asked, and returns the headings asked
/// in turn, in whole degrees.
fn sweep_headings_deg(t: &mut Tree, link: &Shared, max_ticks: usize) -> Vec<i64> {
    sweep_headings_deg_from(t, link, 1.0, max_ticks)
}

/// As [`sweep_headings_deg`], from `start_s`.
fn sweep_headings_deg_from(
    t: &mut Tree,
    link: &Shared,
    start_s: f64,
    max_ticks: usize,
) -> Vec<i64> {
    let mut headings: Vec<f64> = Vec::new();
    let mut time = start_s;
    for _ in 0..max_ticks {
        time += 0.5;
        link.borrow_mut().set_time(time);
        if t.tick(time).status != Status::Running {
            break;
        }
        let goal = link.borrow_mut().take_outbox().goal.unwrap();
        if goal.mode == ControlMode::Pose as u8 && headings.last() != Some(&goal.pose[3]) {
            headings.push(goal.pose[3]);
            link.borrow_mut().on_nav(&nav(0.0, 0.0, goal.pose[3]));
        }
    }
    headings
        .iter()
        .map(|h| h.to_degrees().round() as i64)
        .collect()
}

fn still() -> ControllerStatus {
    ControllerStatus {
        stopped: 1,
        ..Default::default()
    }
}

#[test]
fn lawnmower_flies_the_legs_and_ends_with_chain_not_found() {
    let (mut t, link) = tree(
        "mission: t\nmain:\n  LawnmowerSearch: { area: [[0, 0], [4, 2]], spacing_m: 2.0, tolerance_m: 0.5 }\n",
    );
    let legs = [[0.0, 0.0], [4.0, 0.0], [4.0, 2.0], [0.0, 2.0]];
    let mut time = 0.0;
    link.borrow_mut().on_nav(&nav(-1.0, 0.0, 0.0));
    for leg in legs {
        time += 1.0;
        link.borrow_mut().set_time(time);
        let r = t.tick(time);
        assert_eq!(r.status, Status::Running);
        let goal = link.borrow_mut().take_outbox().goal.unwrap();
        assert_eq!(goal.mode, ControlMode::Waypoint as u8);
        assert_eq!(goal.altitude_mode, 1);
        assert_eq!([goal.pose[0], goal.pose[1]], leg, "survey leg order");
        link.borrow_mut().on_nav(&nav(leg[0], leg[1], 0.0));
    }
    let r = t.tick(time + 1.0);
    assert_eq!(r.status, Status::Failure);
    assert_eq!(r.failure.unwrap().code, "chain_not_found");
}

#[test]
fn lawnmower_succeeds_when_the_planner_has_a_waypoint() {
    let (mut t, link) =
        tree("mission: t\nmain:\n  LawnmowerSearch: { area: [[0, 0], [10, 10]] }\n");
    link.borrow_mut().on_nav(&nav(0.0, 0.0, 0.0));
    assert_eq!(t.tick(0.1).status, Status::Running);
    link.borrow_mut().on_waypoints(&waypoints(&[[3.0, 3.0]], 0));
    assert_eq!(t.tick(0.2).status, Status::Success);
}

fn sighting(p: [f64; 2]) -> LinkDetections {
    let mut d = LinkDetections {
        count: 1,
        ..Default::default()
    };
    d.detections[0].center_world_ned_m = [p[0], p[1], 15.0];
    d
}

/// Ticks at `time` and returns the goal's mode, position and heading.
fn tick_goal(t: &mut Tree, link: &Shared, time: f64) -> (Status, u8, [f64; 2], f64) {
    link.borrow_mut().set_time(time);
    let status = t.tick(time).status;
    let goal = link.borrow_mut().take_outbox().goal.unwrap();
    (
        status,
        goal.mode,
        [goal.pose[0], goal.pose[1]],
        goal.pose[3],
    )
}

#[test]
fn lawnmower_looks_at_a_sighting_that_gives_no_waypoint_from_two_oblique_viewpoints_then_resumes_the_leg(
) {
    let (mut t, link) = tree(
        "mission: t\nmain:\n  LawnmowerSearch: { area: [[0, 0], [10, 4]], spacing_m: 4.0, look_s: 60.0, look_delay_s: 1.0, look_dwell_s: 2.0, look_distance_m: 2.5, look_angle_deg: 30.0 }\n",
    );
    link.borrow_mut().on_nav(&nav(0.0, 0.0, 0.0));
    assert_eq!(tick_goal(&mut t, &link, 0.5).1, ControlMode::Waypoint as u8);
    // A link 3 m ahead, at (3, 0): no waypoint from it.
    link.borrow_mut().set_time(1.0);
    link.borrow_mut().on_detections(&sighting([3.0, 0.0]));
    tick_goal(&mut t, &link, 1.0);
    let (_, mode, target, _) = tick_goal(&mut t, &link, 1.5);
    assert_eq!(
        mode,
        ControlMode::Waypoint as u8,
        "the planner gets look_delay_s first"
    );
    assert_eq!(target, [10.0, 0.0]);
    // The look: 2.5 m from the sighting, facing it, turned 30 deg about it from the bearing it
    // was seen on, to the left, then to the right.
    let mut viewpoints = Vec::new();
    let mut time = 2.0;
    let mut last = None;
    while time < 40.0 {
        let (status, mode, xy, yaw) = tick_goal(&mut t, &link, time);
        assert_eq!(status, Status::Running);
        if mode == ControlMode::Waypoint as u8 {
            break;
        }
        assert_eq!(mode, ControlMode::Pose as u8);
        if last != Some((xy, yaw)) {
            viewpoints.push((xy, yaw));
            last = Some((xy, yaw));
            link.borrow_mut().on_nav(&nav(xy[0], xy[1], yaw));
        }
        time += 0.5;
    }
    assert_eq!(viewpoints.len(), 2, "{viewpoints:?}");
    for (k, (xy, yaw)) in viewpoints.iter().enumerate() {
        let (dx, dy) = (3.0 - xy[0], 0.0 - xy[1]);
        assert!(
            (dx.hypot(dy) - 2.5).abs() < 1e-9,
            "viewpoint {k} 2.5 m off: {xy:?}"
        );
        assert!(
            (dy.atan2(dx) - yaw).abs() < 1e-9,
            "viewpoint {k} faces the sighting"
        );
    }
    let deg: Vec<i64> = viewpoints
        .iter()
        .map(|v| v.1.to_degrees().round() as i64)
        .collect();
    assert_eq!(deg, vec![-30, 30]);
    // Two dwells of 2 s (plus a tick each to get there), then back to the leg it left.
    assert!((6.0..=8.0).contains(&time), "look over at {time} s");
    let (_, mode, target, _) = tick_goal(&mut t, &link, time + 0.5);
    assert_eq!((mode, target), (ControlMode::Waypoint as u8, [10.0, 0.0]));
    // Another sighting of the same link gives no second look.
    link.borrow_mut().on_detections(&sighting([3.5, 0.5]));
    for k in 1..10 {
        let (_, mode, _, _) = tick_goal(&mut t, &link, time + 0.5 + k as f64);
        assert_eq!(mode, ControlMode::Waypoint as u8);
    }
}

#[test]
fn a_look_ends_with_success_when_the_planner_confirms_the_link_and_is_cut_at_look_s() {
    let yaml = "mission: t\nmain:\n  LawnmowerSearch: { area: [[0, 0], [10, 4]], look_s: 5.0, look_delay_s: 0.0, look_dwell_s: 100.0 }\n";
    let (mut t, link) = tree(yaml);
    link.borrow_mut().on_nav(&nav(0.0, 0.0, 0.0));
    tick_goal(&mut t, &link, 0.5);
    link.borrow_mut().on_detections(&sighting([3.0, 0.0]));
    assert_eq!(tick_goal(&mut t, &link, 1.0).1, ControlMode::Pose as u8);
    link.borrow_mut().on_waypoints(&waypoints(&[[3.0, 0.0]], 0));
    link.borrow_mut().set_time(1.5);
    assert_eq!(t.tick(1.5).status, Status::Success);
    // No confirmation: the look stops after look_s, however long its dwells.
    let (mut t, link) = tree(yaml);
    link.borrow_mut().on_nav(&nav(0.0, 0.0, 0.0));
    tick_goal(&mut t, &link, 0.5);
    link.borrow_mut().on_detections(&sighting([3.0, 0.0]));
    let modes: Vec<u8> = (2..16)
        .map(|k| tick_goal(&mut t, &link, k as f64 * 0.5).1)
        .collect();
    let pose = ControlMode::Pose as u8;
    let waypoint = ControlMode::Waypoint as u8;
    assert!(modes[..10].iter().all(|&m| m == pose), "{modes:?}");
    assert!(modes[11..].iter().all(|&m| m == waypoint), "{modes:?}");
}

#[test]
fn lawnmower_without_look_s_goes_on_surveying_past_a_sighting() {
    let (mut t, link) = tree("mission: t\nmain:\n  LawnmowerSearch: { area: [[0, 0], [10, 4]] }\n");
    link.borrow_mut().on_nav(&nav(0.0, 0.0, 0.0));
    tick_goal(&mut t, &link, 0.5);
    link.borrow_mut().on_detections(&sighting([3.0, 0.0]));
    for k in 1..20 {
        let (_, mode, target, _) = tick_goal(&mut t, &link, 0.5 + k as f64);
        assert_eq!((mode, target), (ControlMode::Waypoint as u8, [10.0, 0.0]));
    }
}

#[test]
fn following_goes_to_the_current_waypoint_and_settles_at_the_last() {
    let (mut t, link) = tree(
        "mission: t\nmain:\n  Parallel:\n    success_count: 1\n    children:\n      - CenterLastLinkInView\n      - FollowLinkWaypoints: { speed_m_s: 0.2, settle_s: 2.0 }\n",
    );
    {
        let mut l = link.borrow_mut();
        l.on_nav(&nav(0.0, 0.0, 0.0));
        let mut w = waypoints(&[[1.0, 0.0], [2.0, 0.0]], 0);
        w.has_farthest = 1;
        w.farthest_ned_m = [2.0, 0.0, 15.0];
        l.on_waypoints(&w);
    }
    assert_eq!(t.tick(0.0).status, Status::Running);
    let goal = link.borrow_mut().take_outbox().goal.unwrap();
    assert_eq!(goal.mode, ControlMode::Waypoint as u8);
    assert_eq!(
        goal.yaw_mode,
        YawMode::LookAt as u8,
        "dual controller: waypoint + look-at"
    );
    assert_eq!(goal.pose[0], 1.0);
    assert_eq!(goal.look_at_ned_m, [2.0, 0.0, 15.0]);
    assert_eq!(goal.max_speed_m_s, 0.2);

    // All visited (the planner's 0.3 m tolerance): settle on top of the last waypoint, hold
    // there, then succeed after settle_s without new waypoints.
    link.borrow_mut().set_time(1.0);
    link.borrow_mut().on_nav(&nav(1.75, 0.0, 0.0));
    link.borrow_mut()
        .on_waypoints(&waypoints(&[[1.0, 0.0], [2.0, 0.0]], 2));
    assert_eq!(t.tick(1.0).status, Status::Running);
    let goal = link.borrow_mut().take_outbox().goal.unwrap();
    assert_eq!(goal.mode, ControlMode::Waypoint as u8);
    assert_eq!(goal.pose[0], 2.0);
    link.borrow_mut().on_nav(&nav(1.95, 0.0, 0.0));
    link.borrow_mut().set_time(1.5);
    assert_eq!(t.tick(1.5).status, Status::Running);
    assert_eq!(
        link.borrow_mut().take_outbox().goal.unwrap().mode,
        ControlMode::Hold as u8
    );
    link.borrow_mut().set_time(2.0);
    link.borrow_mut()
        .on_waypoints(&waypoints(&[[1.0, 0.0], [2.0, 0.0]], 2));
    assert_eq!(t.tick(2.0).status, Status::Running);
    link.borrow_mut().set_time(3.1);
    link.borrow_mut()
        .on_waypoints(&waypoints(&[[1.0, 0.0], [2.0, 0.0]], 2));
    assert_eq!(t.tick(3.1).status, Status::Success);
}

#[test]
fn following_fails_when_the_planner_goes_silent() {
    let (mut t, link) =
        tree("mission: t\nmain:\n  FollowLinkWaypoints: { planner_timeout_s: 5.0 }\n");
    link.borrow_mut().on_waypoints(&waypoints(&[[1.0, 0.0]], 0));
    assert_eq!(t.tick(0.0).status, Status::Running);
    link.borrow_mut().set_time(6.0);
    let r = t.tick(6.0);
    assert_eq!(r.status, Status::Failure);
    assert_eq!(r.failure.unwrap().code, "planner_silent");
}

#[test]
fn following_crosses_a_gap_at_a_bend_by_the_corner() {
    // Visited (0, 0), its link along east; the next waypoint (1, 1.5), past a gap of 1.8 m,
    // its link along north: the two stretches meet at (0, 1.5), 1 m from the far side.
    let (mut t, link) = tree("mission: t\nmain:\n  FollowLinkWaypoints: {}\n");
    let east = 90f64.to_radians();
    let goal_at = |t: &mut Tree, time: f64, p: [f64; 2]| {
        let mut l = link.borrow_mut();
        l.set_time(time);
        l.on_nav(&nav(p[0], p[1], east));
        l.on_waypoints(&waypoints(&[[0.0, 0.0], [1.0, 1.5]], 1));
        drop(l);
        assert_eq!(t.tick(time).status, Status::Running);
        let g = link.borrow_mut().take_outbox().goal.unwrap();
        ([g.pose[0], g.pose[1]], g.tolerance_m)
    };
    link.borrow_mut()
        .on_detections(&detections_with_orientations(&[
            ([0.02, 0.0], east),
            ([-0.02, 0.01], east + 0.03),
            ([1.0, 1.52], 0.0),
            ([1.01, 1.5], 0.02),
        ]));
    let (g, _) = goal_at(&mut t, 1.0, [0.0, 0.0]);
    assert!(
        g[0].abs() < 0.05 && (g[1] - 1.5).abs() < 0.05,
        "the corner: {g:?}"
    );
    // Within a hop of the far side: the far side (a bend is an arc inside the corner of its
    // two straight stretches; heading on to the corner point overshoots it).
    let (g, _) = goal_at(&mut t, 2.0, [0.0, 1.0]);
    assert_eq!(g, [1.0, 1.5]);
    // A straight chain across the same gap: straight there.
    let (mut t2, link2) = tree("mission: t\nmain:\n  FollowLinkWaypoints: {}\n");
    {
        let mut l = link2.borrow_mut();
        l.set_time(1.0);
        l.on_detections(&detections_with_orientations(&[
            ([0.0, 0.0], 0.98),
            ([0.01, 0.0], 0.98),
            ([1.0, 1.5], 0.98),
            ([1.0, 1.51], 0.98),
        ]));
        l.on_nav(&nav(0.0, 0.0, east));
        l.on_waypoints(&waypoints(&[[0.0, 0.0], [1.0, 1.5]], 1));
    }
    assert_eq!(t2.tick(1.0).status, Status::Running);
    let g = link2.borrow_mut().take_outbox().goal.unwrap();
    assert_eq!([g.pose[0], g.pose[1]], [1.0, 1.5]);
}

#[test]
fn bad_routing_and_look_at_settings_fail_with_bad_input() {
    for yaml in [
        // Written at run time (a literal or an initial value out of range fails at load).
        "mission: t\nmain:\n  FollowLinkWaypoints: { route_hop_m: \"{hop}\" }\n",
        "mission: t\nmain:\n  CenterLastLinkInView: { max_offset_deg: 90.0 }\n",
        "mission: t\nmain:\n  CenterLastLinkInView: { span_gap_m: -0.5 }\n",
    ] {
        let (mut t, link) = tree(yaml);
        t.blackboard_mut().set("hop", -1.0);
        link.borrow_mut().on_waypoints(&waypoints(&[[1.0, 0.0]], 0));
        let r = t.tick(0.0);
        assert_eq!(r.status, Status::Failure, "{yaml}");
        let f = r.failure.unwrap();
        assert_eq!(f.code, "bad_input", "{yaml}");
    }
    let reg = catena_actions::registry_with_link(&Rc::new(RefCell::new(VehicleLink::new())));
    let e = Mission::from_source(
        Path::new("test.yaml"),
        "mission: t\nmain:\n  FollowLinkWaypoints: { route_hop_m: -1.0 }\n",
        &reg,
        &LoadOptions::default(),
    )
    .err()
    .expect("caught at load")
    .to_string();
    assert!(
        e.contains("test.yaml:3:39: error: port 'route_hop_m' of FollowLinkWaypoints: -1 is outside 0..=1000"),
        "{e}"
    );
}

#[test]
fn turn_around_sweeps_left_then_right_and_reports_no_new_links() {
    let (mut t, link) = tree(
        "mission: t\nblackboard: { found: true }\nmain:\n  TurnAround: { angle_deg: 45.0, dwell_s: 1.0, new_links: \"{found}\" }\n",
    );
    let yaw0 = 0.3;
    {
        let mut l = link.borrow_mut();
        l.on_nav(&nav(5.0, 5.0, yaw0));
        l.on_controller_status(&still());
        l.on_waypoints(&waypoints(&[[5.0, 5.0]], 1));
    }
    let mut time = 0.0;
    let mut headings = Vec::new();
    let mut status = Status::Running;
    for _ in 0..40 {
        time += 0.5;
        link.borrow_mut().set_time(time);
        status = t.tick(time).status;
        let goal = link.borrow_mut().take_outbox().goal.unwrap();
        if status != Status::Running {
            break;
        }
        if goal.mode == ControlMode::Pose as u8 {
            let h = goal.pose[3];
            if headings.last() != Some(&h) {
                headings.push(h);
            }
            // The vehicle turns at once in this test.
            link.borrow_mut().on_nav(&nav(5.0, 5.0, h));
        }
    }
    assert_eq!(status, Status::Success);
    let deg: Vec<f64> = headings
        .iter()
        .map(|h| ((h - yaw0).to_degrees() * 10.0).round() / 10.0)
        .collect();
    assert_eq!(
        deg,
        vec![-45.0, 45.0, 0.0],
        "left (smaller NED heading), right, back"
    );
    assert_eq!(t.blackboard().get("found"), Some(&Value::Bool(false)));
}

#[test]
fn turn_around_stops_early_when_a_new_waypoint_appears() {
    let (mut t, link) = tree(
        "mission: t\nblackboard: { found: false }\nmain:\n  TurnAround: { new_links: \"{found}\" }\n",
    );
    {
        let mut l = link.borrow_mut();
        l.on_nav(&nav(0.0, 0.0, 0.0));
        l.on_controller_status(&still());
        l.on_waypoints(&waypoints(&[[0.0, 0.0]], 1));
    }
    assert_eq!(t.tick(0.0).status, Status::Running);
    link.borrow_mut()
        .on_waypoints(&waypoints(&[[0.0, 0.0], [1.0, 0.0]], 1));
    assert_eq!(t.tick(0.5).status, Status::Success);
    assert_eq!(t.blackboard().get("found"), Some(&Value::Bool(true)));
}

#[test]
fn links_in_view_ignores_links_already_visited() {
    let (mut t, link) = tree("mission: t\nmain:\n  LinksInView: { window_s: 3.0 }\n");
    let mut d = LinkDetections {
        count: 1,
        ..Default::default()
    };
    d.detections[0].center_world_ned_m = [1.0, 0.0, 15.0];
    {
        let mut l = link.borrow_mut();
        l.set_time(10.0);
        l.on_waypoints(&waypoints(&[[1.0, 0.05]], 1)); // visited, 5 cm from the detection
        l.on_detections(&d);
    }
    assert_eq!(t.tick(10.0).status, Status::Failure);
    d.detections[0].center_world_ned_m = [2.0, 0.0, 15.0];
    link.borrow_mut().on_detections(&d);
    assert_eq!(t.tick(10.1).status, Status::Success);
    link.borrow_mut().set_time(14.0); // older than the window
    assert_eq!(t.tick(14.0).status, Status::Failure);
}

#[test]
fn turn_around_also_looks_along_the_detected_chain_axis() {
    let (mut t, link) =
        tree("mission: t\nmain:\n  TurnAround: { angle_deg: 45.0, dwell_s: 0.5 }\n");
    let axis = 70f64.to_radians();
    let mut d = LinkDetections {
        count: 2,
        ..Default::default()
    };
    d.detections[0].orientation_world_rad = axis + 0.05;
    d.detections[1].orientation_world_rad = axis - 0.05 + std::f64::consts::PI; // modulo pi
    {
        let mut l = link.borrow_mut();
        l.set_time(1.0);
        l.on_detections(&d);
        l.on_nav(&nav(0.0, 0.0, 0.0));
        l.on_controller_status(&still());
        l.on_waypoints(&waypoints(&[[0.0, 0.0]], 1));
    }
    let deg = sweep_headings_deg(&mut t, &link, 60);
    assert_eq!(
        deg,
        vec![-45, 45, 70, -110, 0],
        "left, right, along the chain both ways, back"
    );
}

#[test]
fn turn_around_takes_the_axis_from_the_visited_links_own_old_detections() {
    // The first link reached after a survey crossing: its detections are older than the
    // recent window (30 s) when the turn-around starts; their orientation still gives the axis.
    let (mut t, link) =
        tree("mission: t\nmain:\n  TurnAround: { angle_deg: 45.0, dwell_s: 0.5 }\n");
    let axis = 70f64.to_radians();
    {
        let mut l = link.borrow_mut();
        l.set_time(1.0);
        l.on_detections(&detections_with_orientations(&[
            ([0.05, 0.0], axis + 0.03),
            ([-0.05, 0.05], axis - 0.03),
            // Another link 2 m away, across: not the visited link's own.
            ([2.0, 0.0], 0.0),
        ]));
        l.set_time(60.0);
        l.on_nav(&nav(0.0, 0.0, 0.0));
        l.on_controller_status(&still());
        l.on_waypoints(&waypoints(&[[0.0, 0.0]], 1));
    }
    assert_eq!(
        sweep_headings_deg_from(&mut t, &link, 60.0, 60),
        vec![-45, 45, 70, -110, 0],
        "along the link's axis both ways"
    );
    // Without them (forgotten after LINK_MEMORY_S), only the paper's left and right.
    let (mut t, link) =
        tree("mission: t\nmain:\n  TurnAround: { angle_deg: 45.0, dwell_s: 0.5 }\n");
    {
        let mut l = link.borrow_mut();
        l.set_time(1.0);
        l.on_nav(&nav(0.0, 0.0, 0.0));
        l.on_controller_status(&still());
        l.on_waypoints(&waypoints(&[[0.0, 0.0]], 1));
    }
    assert_eq!(sweep_headings_deg(&mut t, &link, 60), vec![-45, 45, 0]);
}

fn detections_with_orientations(points: &[([f64; 2], f64)]) -> LinkDetections {
    let mut d = LinkDetections {
        count: points.len() as u32,
        ..Default::default()
    };
    for (i, (p, o)) in points.iter().enumerate() {
        d.detections[i].center_world_ned_m = [p[0], p[1], 15.0];
        d.detections[i].orientation_world_rad = *o;
    }
    d
}

#[test]
fn chain_axis_survives_a_few_crosswise_false_detections() {
    let link: Shared = Rc::new(RefCell::new(VehicleLink::new()));
    let axis = 70f64.to_radians();
    let mut l = link.borrow_mut();
    l.set_time(1.0);
    // Five links along the axis (+-3 deg), two false detections across it.
    let mut pts: Vec<([f64; 2], f64)> = (0..5)
        .map(|i| {
            (
                [i as f64 * 0.2, i as f64 * 0.5],
                axis + (i as f64 - 2.0) * 0.025,
            )
        })
        .collect();
    pts.push(([1.0, 1.2], -15f64.to_radians()));
    pts.push(([1.1, 1.2], -14f64.to_radians()));
    l.on_detections(&detections_with_orientations(&pts));
    let got = l.chain_axis_rad(30.0).expect("an axis");
    assert!((got - axis).abs() < 0.02, "{} deg", got.to_degrees());
    // Near the false pair only: they agree with each other but not with a majority there.
    let near = l.chain_axis_near_rad(30.0, Some(([1.05, 1.2, 15.0], 0.3)));
    assert!(
        near.map(|a| (a.to_degrees() + 14.5).abs() < 1.0)
            .unwrap_or(false),
        "{near:?}"
    );
    // Half and half: no majority, no axis.
    l.set_time(100.0);
    l.on_detections(&detections_with_orientations(&[
        ([0.0, 0.0], 0.0),
        ([0.0, 0.5], 0.0),
        ([0.0, 1.0], 1.5),
        ([0.0, 1.5], 1.5),
        ([0.0, 2.0], 0.8),
    ]));
    assert_eq!(l.chain_axis_rad(30.0), None);
}

#[test]
fn centre_last_link_looks_ahead_along_the_chain_when_the_link_is_near() {
    let (mut t, link) = tree("mission: t\nmain:\n  CenterLastLinkInView: { lookahead_m: 2.0 }\n");
    let axis = 70f64.to_radians();
    let farthest = [1.0, 0.2, 15.0];
    {
        let mut l = link.borrow_mut();
        l.set_time(1.0);
        l.on_nav(&nav(0.0, 0.0, 0.0));
        l.on_detections(&detections_with_orientations(&[
            ([1.0, 0.2], axis),
            ([0.9, -0.3], axis + 0.02),
        ]));
        let mut w = waypoints(&[[0.9, -0.3], [1.0, 0.2]], 0);
        w.farthest_ned_m = farthest;
        w.has_farthest = 1;
        l.on_waypoints(&w);
    }
    assert_eq!(t.tick(1.0).status, Status::Running);
    // FollowLinkWaypoints' half of the dual controller, in the same tick.
    link.borrow_mut().request_motion(MotionRequest::Waypoint {
        target_ned_m: [0.9, -0.3, 15.0],
        altitude_m: Some(1.0),
        speed_m_s: 0.1,
        tolerance_m: 0.3,
    });
    let goal = link.borrow_mut().take_outbox().goal.expect("a goal");
    assert_eq!(goal.yaw_mode, YawMode::LookAt as u8);
    let p = goal.look_at_ned_m;
    let r = (p[0].powi(2) + p[1].powi(2)).sqrt();
    assert!((r - 2.0).abs() < 1e-6, "look-at {p:?} at {r} m");
    // On the chain's line through the farthest link, beyond it (away from the vehicle).
    let (dx, dy) = (p[0] - farthest[0], p[1] - farthest[1]);
    assert!((dy.atan2(dx) - axis).abs() < 0.02, "{p:?}");
}

#[test]
fn turn_around_does_not_look_back_along_the_visited_links() {
    let (mut t, link) =
        tree("mission: t\nmain:\n  TurnAround: { angle_deg: 45.0, dwell_s: 0.5 }\n");
    let axis = 70f64.to_radians();
    let (c, s) = (axis.cos(), axis.sin());
    // The links followed so far lie behind the vehicle, along the axis' back direction.
    let behind: Vec<[f64; 2]> = (1..=3)
        .map(|k| [-c * 0.52 * k as f64, -s * 0.52 * k as f64])
        .collect();
    let d = detections_with_orientations(&[(behind[0], axis), (behind[1], axis + 0.03)]);
    {
        let mut l = link.borrow_mut();
        l.set_time(1.0);
        l.on_detections(&d);
        l.on_nav(&nav(0.0, 0.0, 0.0));
        l.on_controller_status(&still());
        l.on_waypoints(&waypoints(&behind, 3));
    }
    let deg = sweep_headings_deg(&mut t, &link, 60);
    assert_eq!(
        deg,
        vec![-45, 45, 71, 0],
        "left, right, ahead along the chain, back"
    );
}

#[test]
fn turn_around_in_steps_sweeps_each_side_out_to_the_angle() {
    let (mut t, link) = tree(
        "mission: t\nmain:\n  TurnAround: { angle_deg: 90.0, step_deg: 30.0, dwell_s: 0.5 }\n",
    );
    {
        let mut l = link.borrow_mut();
        l.set_time(1.0);
        l.on_nav(&nav(0.0, 0.0, 0.0));
        l.on_controller_status(&still());
        l.on_waypoints(&waypoints(&[[0.0, 0.0]], 1));
    }
    let deg = sweep_headings_deg(&mut t, &link, 100);
    assert_eq!(deg, vec![-30, -60, -90, 30, 60, 90, 0]);
}

#[test]
fn turn_around_looks_longer_where_unconfirmed_links_show() {
    // Returns the headings asked (whole degrees) with how long each was asked, until the
    // sweep's second heading (+45 deg).
    let look = |with_detection: bool| -> Vec<(i64, f64)> {
        let (mut t, link) =
            tree("mission: t\nmain:\n  TurnAround: { angle_deg: 45.0, dwell_s: 1.0 }\n");
        {
            let mut l = link.borrow_mut();
            l.set_time(1.0);
            l.on_nav(&nav(0.0, 0.0, 0.0));
            l.on_controller_status(&still());
            l.on_waypoints(&waypoints(&[[0.0, 0.0]], 1));
        }
        let mut asked: Vec<(i64, f64)> = Vec::new();
        let mut time = 1.0;
        for _ in 0..200 {
            time += 0.1;
            link.borrow_mut().set_time(time);
            if t.tick(time).status != Status::Running {
                break;
            }
            let goal = link.borrow_mut().take_outbox().goal.unwrap();
            if goal.mode != ControlMode::Pose as u8 {
                continue;
            }
            link.borrow_mut().on_nav(&nav(0.0, 0.0, goal.pose[3]));
            let deg = goal.pose[3].to_degrees().round() as i64;
            if deg == 45 {
                break;
            }
            match asked.last_mut() {
                Some((d, s)) if *d == deg => *s += 0.1,
                _ => asked.push((deg, 0.1)),
            }
            if with_detection && deg == -45 {
                // A link 2 m ahead-left (bearing -45 deg), far from the only waypoint.
                let d = detections_with_orientations(&[([1.4, -1.4], 0.3)]);
                link.borrow_mut().on_detections(&d);
            }
        }
        asked
    };
    let plain = look(false);
    assert_eq!(plain.len(), 1, "{plain:?}");
    assert_eq!(plain[0].0, -45);
    assert!((1.0..1.5).contains(&plain[0].1), "{plain:?}");
    // With a link no waypoint yet: one dwell at the sweep heading, then one each 6 deg left
    // and right of the link (distinct viewpoints for the planner).
    let longer = look(true);
    let headings: Vec<i64> = longer.iter().map(|a| a.0).collect();
    assert_eq!(headings, vec![-45, -51, -39], "{longer:?}");
    let total: f64 = longer.iter().map(|a| a.1).sum();
    assert!((3.0..3.5).contains(&total), "{longer:?}");
}

/// A `TurnAround` with a back-off, at the end of four waypoints visited eastwards (NED yaw
/// 90 deg), the vehicle on the last one. Ticks every 0.5 s; the vehicle reaches each pose goal
/// at once. Returns the distinct goals `(north, east, heading deg)` until the leaf ends or
/// `new_waypoint_after` goals, when the planner publishes a new waypoint; and the leaf's
/// `new_links`.
fn backoff_goals(new_waypoint_after: Option<usize>) -> (Vec<(f64, f64, i64)>, Option<bool>) {
    let visited = vec![[0.0, 0.0], [0.0, 0.5], [0.0, 1.0], [0.0, 1.5]];
    backoff_goals_from(visited, new_waypoint_after, None, [0.0, 2.5])
}

/// [`backoff_goals`] with these waypoints visited (the vehicle on the last, heading east),
/// and a link detected 2.5 m east of the last one, no waypoint, on every tick while the leaf
/// is at goal `detect_at` (1 = the first).
fn backoff_goals_from(
    visited: Vec<[f64; 2]>,
    new_waypoint_after: Option<usize>,
    detect_at: Option<usize>,
    seen_from_last_m: [f64; 2],
) -> (Vec<(f64, f64, i64)>, Option<bool>) {
    let last = visited[visited.len() - 1];
    turn_goals(TurnScene {
        leaf: "TurnAround: { angle_deg: 30.0, step_deg: 15.0, backoff_m: 1.5, dwell_s: 0.5, new_links: \"{found}\" }",
        visited,
        start: [last[0], last[1], 90f64.to_radians()],
        seen: detect_at.map(|k| (k, [last[0] + seen_from_last_m[0], last[1] + seen_from_last_m[1]])),
        new_waypoint: new_waypoint_after.map(|k| (k, [0.0, 3.0])),
    })
}

/// A `TurnAround` scene: the leaf's YAML (writing `new_links` to `found`), the waypoints
/// visited, the vehicle's start `[north, east, yaw rad]`, a link (no waypoint) detected at a
/// point on every tick while the leaf is at goal `k` (1 = the first), and a new waypoint the
/// planner publishes after `k` distinct goals.
struct TurnScene {
    leaf: &'static str,
    visited: Vec<[f64; 2]>,
    start: [f64; 3],
    seen: Option<(usize, [f64; 2])>,
    new_waypoint: Option<(usize, [f64; 2])>,
}

/// Ticks the scene every 0.5 s, the vehicle reaching each pose goal at once. Returns the
/// distinct pose goals `(north, east, heading deg)` until the leaf ends, and `new_links`.
fn turn_goals(scene: TurnScene) -> (Vec<(f64, f64, i64)>, Option<bool>) {
    let TurnScene {
        leaf,
        mut visited,
        start,
        seen,
        new_waypoint,
    } = scene;
    let (mut t, link) = tree(&format!(
        "mission: t\nmain:\n  Sequence:\n    children:\n      - {leaf}\n"
    ));
    let n = visited.len() as u32;
    {
        let mut l = link.borrow_mut();
        l.set_time(1.0);
        l.on_nav(&nav(start[0], start[1], start[2]));
        l.on_controller_status(&still());
        l.on_waypoints(&waypoints(&visited, n));
    }
    let mut goals: Vec<(f64, f64, i64)> = Vec::new();
    let mut time = 1.0;
    for _ in 0..400 {
        time += 0.5;
        link.borrow_mut().set_time(time);
        if t.tick(time).status != Status::Running {
            break;
        }
        if let Some((_, at)) = seen.filter(|(k, _)| *k == goals.len()) {
            let mut d = LinkDetections {
                count: 1,
                ..Default::default()
            };
            d.detections[0].center_world_ned_m = [at[0], at[1], 15.0];
            link.borrow_mut().on_detections(&d);
        }
        let Some(g) = link.borrow_mut().take_outbox().goal else {
            continue;
        };
        if g.mode != ControlMode::Pose as u8 {
            continue;
        }
        let goal = (
            (g.pose[0] * 100.0).round() / 100.0 + 0.0,
            (g.pose[1] * 100.0).round() / 100.0 + 0.0,
            g.pose[3].to_degrees().round() as i64,
        );
        if goals.last() != Some(&goal) {
            goals.push(goal);
            link.borrow_mut()
                .on_nav(&nav(g.pose[0], g.pose[1], g.pose[3]));
            if let Some((_, w)) = new_waypoint.filter(|(k, _)| *k == goals.len()) {
                visited.push(w);
                link.borrow_mut().on_waypoints(&waypoints(&visited, n));
            }
        }
    }
    let found = t.blackboard().get("found").and_then(|v| match v {
        Value::Bool(b) => Some(*b),
        _ => None,
    });
    (goals, found)
}

/// The back-off of [`backoff_goals`]: 1.5 m west over the visited waypoints, facing the end
/// (east).
const BACK_OFF: [(f64, f64, i64); 3] = [(0.0, 1.0, 90), (0.0, 0.5, 90), (0.0, 0.0, 90)];

#[test]
fn turn_around_at_the_last_waypoint_backs_off_along_the_chain_before_sweeping() {
    let (goals, found) = backoff_goals(None);
    // The back-off, then the sweep from there: first facing the end, then each side, and
    // back to facing the end.
    let sweep = [
        (0.0, 0.0, 75),
        (0.0, 0.0, 60),
        (0.0, 0.0, 105),
        (0.0, 0.0, 120),
        (0.0, 0.0, 90),
    ];
    assert_eq!(goals, [&BACK_OFF[..], &sweep[..]].concat());
    assert_eq!(found, Some(false));
}

#[test]
fn turn_around_that_backed_off_comes_back_the_same_way_when_it_finds_links() {
    // A new waypoint appears while looking at the end from the sweep point: back over the
    // visited waypoints to where the turn-around began, then new_links.
    let (goals, found) = backoff_goals(Some(3));
    let back = [(0.0, 0.5, 90), (0.0, 1.0, 90), (0.0, 1.5, 90)];
    assert_eq!(goals, [&BACK_OFF[..], &back[..]].concat());
    assert_eq!(found, Some(true));
}

#[test]
fn turn_around_at_the_only_waypoint_sweeps_on_the_spot_then_from_backed_off() {
    // The first link reached, alone: the chain's direction is unknown. Sweep on the spot
    // first; nothing at all in view: done.
    let (goals, found) = backoff_goals_from(vec![[0.0, 1.5]], None, None, [0.0, 2.5]);
    let on_the_spot = [
        (0.0, 1.5, 75),
        (0.0, 1.5, 60),
        (0.0, 1.5, 105),
        (0.0, 1.5, 120),
        (0.0, 1.5, 90),
    ];
    assert_eq!(goals, on_the_spot);
    assert_eq!(found, Some(false));
    // A link seen that gave no waypoint (the sweep looks longer there), ahead of the vehicle:
    // back straight off away from it (west, the way the vehicle came), and sweep again from
    // there, facing the link (east).
    let (goals, found) = backoff_goals_from(vec![[0.0, 1.5]], None, Some(1), [0.0, 2.5]);
    let k = goals
        .iter()
        .position(|g| *g == (0.0, 0.0, 90))
        .expect("backed off to 1.5 m west");
    assert!(
        goals[..k].iter().all(|g| (g.0, g.1) == (0.0, 1.5)),
        "{goals:?}"
    );
    let after: Vec<i64> = goals[k..].iter().map(|g| g.2).collect();
    assert!(
        goals[k..].iter().all(|g| (g.0, g.1) == (0.0, 0.0)),
        "{goals:?}"
    );
    // (Then along the axis of the detected link, north-south, and back to facing it.)
    assert_eq!(after[..5], [90, 75, 60, 105, 120], "{goals:?}");
    assert_eq!(after.last(), Some(&90), "{goals:?}");
    assert_eq!(found, Some(false));
    // Seen north of the link, the vehicle heading east: the back-off goes south of the link
    // (away from what it saw, not the way it came), facing north.
    let (goals, found) = backoff_goals_from(vec![[0.0, 1.5]], None, Some(1), [2.5, 0.0]);
    let k = goals
        .iter()
        .position(|g| *g == (-1.5, 1.5, 0))
        .expect("backed off to 1.5 m south, facing north");
    assert!(
        goals[..k].iter().all(|g| (g.0, g.1) == (0.0, 1.5)),
        "{goals:?}"
    );
    assert_eq!(found, Some(false));
    // A new waypoint during the sweep on the spot ends it there, with no back-off.
    let (goals, found) = backoff_goals_from(vec![[0.0, 1.5]], Some(2), Some(1), [0.0, 2.5]);
    assert!(goals.iter().all(|g| (g.0, g.1) == (0.0, 1.5)), "{goals:?}");
    assert_eq!(found, Some(true));
}

/// A `TurnAround` with `approach_m: 2`, as the look at the chain start makes it: five
/// waypoints visited eastwards from (0, 0), the vehicle stopped on the chain 1.5 m east of the
/// first, facing it (west). A link 4.5 m west of the vehicle, no waypoint, is detected on every
/// tick of the first dwell when `seen`; the planner publishes a new waypoint after
/// `new_waypoint_after` distinct goals. Returns the distinct pose goals `(north, east, heading
/// deg)` and `new_links`.
fn approach_goals(
    seen: bool,
    new_waypoint_after: Option<usize>,
) -> (Vec<(f64, f64, i64)>, Option<bool>) {
    turn_goals(TurnScene {
        leaf: "TurnAround: { angle_deg: 30.0, step_deg: 15.0, approach_m: 2.0, dwell_s: 0.5, new_links: \"{found}\" }",
        visited: (0..5).map(|k| [0.0, 0.5 * k as f64]).collect(),
        start: [0.0, 1.5, -90f64.to_radians()],
        seen: seen.then_some((1, [0.0, -3.0])),
        new_waypoint: new_waypoint_after.map(|k| (k, [0.0, -1.5])),
    })
}

#[test]
fn turn_around_with_an_approach_moves_towards_links_it_saw_unconfirmed() {
    // Nothing seen: the sweep on the spot, and no approach.
    let (goals, found) = approach_goals(false, None);
    assert!(goals.iter().all(|g| (g.0, g.1) == (0.0, 1.5)), "{goals:?}");
    assert_eq!(found, Some(false));
    // The link seen 4.5 m west, no waypoint of it: after the sweep, straight towards it to
    // 2 m short of it (0, -1), facing it (west), and a sweep again from there.
    let (goals, found) = approach_goals(true, None);
    let k = goals
        .iter()
        .position(|g| (g.0, g.1) != (0.0, 1.5))
        .expect("an approach");
    assert_eq!(goals[k], (0.0, -1.0, -90), "{goals:?}");
    let after: Vec<i64> = goals[k..].iter().map(|g| g.2).collect();
    assert!(
        goals[k..].iter().all(|g| (g.0, g.1) == (0.0, -1.0)),
        "{goals:?}"
    );
    assert_eq!(after[..5], [-90, -105, -120, -75, -60], "{goals:?}");
    assert_eq!(after.last(), Some(&-90), "{goals:?}");
    assert_eq!(found, Some(false));
    // A waypoint that comes on the way ends the leaf there: no way back to the stop.
    let (goals, found) = approach_goals(true, Some(k + 1));
    assert_eq!(goals.last(), Some(&(0.0, -1.0, -90)), "{goals:?}");
    assert_eq!(found, Some(true));
}

#[test]
fn go_to_chain_start_goes_back_along_a_bent_chain_corner_to_corner() {
    // Visited in this order: north from (0, 0) to (3, 0), then east to (3, 3); pitch 0.5 m.
    let mut visited: Vec<[f64; 2]> = (0..=6).map(|i| [0.5 * i as f64, 0.0]).collect();
    visited.extend((1..=6).map(|i| [3.0, 0.5 * i as f64]));
    let (mut t, link) = tree(
        "mission: t\nmain:\n  GoToChainStart: { standoff_m: 1.0, face_within_deg: 90.0, speed_m_s: 0.3, tolerance_m: 0.3 }\n",
    );
    let at = |t: &mut Tree, time: f64, p: [f64; 2], yaw: f64| {
        let mut l = link.borrow_mut();
        l.set_time(time);
        l.on_nav(&nav(p[0], p[1], yaw));
        l.on_waypoints(&waypoints(&visited, visited.len() as u32));
        drop(l);
        let status = t.tick(time).status;
        let goal = link.borrow_mut().take_outbox().goal;
        (status, goal)
    };
    // From the far end, the vehicle reaching each goal in turn: round the corner (not to the
    // stop straight across the bend), then the stop 1 m short of the start, on the chain; it
    // arrives heading north, away from the start, and turns there to face it (south, pi)
    // before it succeeds.
    let (mut p, mut yaw) = ([3.1, 3.1], 0.0);
    let mut goals = Vec::new();
    let mut turns = Vec::new();
    for k in 0..10 {
        let (s, g) = at(&mut t, 1.0 + k as f64, p, yaw);
        if s == Status::Success {
            break;
        }
        assert_eq!(s, Status::Running);
        let g = g.unwrap();
        if g.mode == ControlMode::Pose as u8 {
            turns.push(g.pose);
            yaw = g.pose[3];
            continue;
        }
        goals.push([g.pose[0], g.pose[1]]);
        p = [g.pose[0] + 0.1, g.pose[1]];
    }
    assert!((2..=4).contains(&goals.len()), "corners only: {goals:?}");
    assert_eq!(goals.last(), Some(&[1.0, 0.0]), "the stop last: {goals:?}");
    let near_corner = goals.iter().any(|g| (g[0] - 3.0).hypot(g[1]) < 0.55);
    assert!(near_corner, "round the corner at (3, 0): {goals:?}");
    assert_eq!(turns.len(), 1, "one turn at the stop: {turns:?}");
    assert_eq!([turns[0][0], turns[0][1]], [1.0, 0.0]);
    assert!(
        (turns[0][3].abs() - std::f64::consts::PI).abs() < 1e-9,
        "facing the start: {turns:?}"
    );
    // At the stop already, heading within face_within_deg (90 here) of the start: no turn
    // (the look-around's sweep covers it); farther off: the turn. Output `turned` says which,
    // from the first tick on (it starts true: written false at the start).
    for (yaw, turns) in [(2.2, false), (-2.2, false), (0.5, true), (-1.4, true)] {
        let (mut t2, link2) = tree(
            "mission: t\nblackboard: { turned: true }\nmain:\n  GoToChainStart: { standoff_m: 1.0, face_within_deg: 90.0, speed_m_s: 0.3, tolerance_m: 0.3, turned: \"{turned}\" }\n",
        );
        let mut l = link2.borrow_mut();
        l.set_time(1.0);
        l.on_nav(&nav(1.1, 0.0, yaw));
        l.on_waypoints(&waypoints(&visited, visited.len() as u32));
        drop(l);
        let s = t2.tick(1.0).status;
        let goal = link2.borrow_mut().take_outbox().goal;
        assert_eq!(
            t2.blackboard().get("turned"),
            Some(&Value::Bool(turns)),
            "heading {yaw}"
        );
        if turns {
            assert_eq!(s, Status::Running, "heading {yaw}");
            let g = goal.unwrap();
            assert_eq!(g.mode, ControlMode::Pose as u8);
            assert!((g.pose[3].abs() - std::f64::consts::PI).abs() < 1e-9);
            // Facing the start: success, and it still says it turned.
            link2.borrow_mut().on_nav(&nav(1.1, 0.0, g.pose[3]));
            assert_eq!(t2.tick(2.0).status, Status::Success, "heading {yaw}");
            assert_eq!(t2.blackboard().get("turned"), Some(&Value::Bool(true)));
        } else {
            assert_eq!(s, Status::Success, "heading {yaw}: {goal:?}");
        }
    }
    // By default it never turns: at the stop heading away from the start, success.
    let (mut t2, link2) = tree(
        "mission: t\nmain:\n  GoToChainStart: { standoff_m: 1.0, speed_m_s: 0.3, tolerance_m: 0.3 }\n",
    );
    link2.borrow_mut().set_time(1.0);
    link2.borrow_mut().on_nav(&nav(1.1, 0.0, 0.0));
    link2
        .borrow_mut()
        .on_waypoints(&waypoints(&visited, visited.len() as u32));
    assert_eq!(t2.tick(1.0).status, Status::Success);
    // Ticked again after its success, it starts over from where the vehicle is: from the
    // middle of the second stretch, the corner again.
    let (s, g) = at(&mut t, 20.0, [3.0, 1.2], yaw);
    let g = g.map(|g| [g.pose[0], g.pose[1]]);
    let g = g.unwrap();
    assert_eq!(s, Status::Running);
    assert!((g[0] - 3.0).hypot(g[1]) < 0.55, "{g:?}");

    // route_gap_m: 0, the straight line of before.
    let (mut t, link) =
        tree("mission: t\nmain:\n  GoToChainStart: { standoff_m: 1.0, route_gap_m: 0.0 }\n");
    {
        let mut l = link.borrow_mut();
        l.set_time(1.0);
        l.on_nav(&nav(3.1, 3.1, 0.0));
        l.on_waypoints(&waypoints(&visited, visited.len() as u32));
    }
    assert_eq!(t.tick(1.0).status, Status::Running);
    let g = link.borrow_mut().take_outbox().goal.unwrap();
    assert_eq!([g.pose[0], g.pose[1]], [1.0, 0.0]);
}

#[test]
fn a_gap_is_crossed_by_the_corner_from_the_visited_link_nearest_not_the_last() {
    // Visited east of (0, 0) first... then, after a turn-around, back west over them: the last
    // visited waypoint is (0, -3), 3 m behind. From (0, 0) (its link along east) the next
    // waypoint (1, 1.5), its link along north, is across a gap at a bend: by the corner (0, 1.5).
    let (mut t, link) = tree("mission: t\nmain:\n  FollowLinkWaypoints: {}\n");
    let east = 90f64.to_radians();
    let mut points: Vec<[f64; 2]> = (0..=6).map(|i| [0.0, -0.5 * i as f64]).collect();
    points.push([1.0, 1.5]);
    {
        let mut l = link.borrow_mut();
        l.set_time(1.0);
        l.on_detections(&detections_with_orientations(&[
            ([0.02, 0.0], east),
            ([-0.02, 0.01], east + 0.03),
            ([1.0, 1.52], 0.0),
            ([1.01, 1.5], 0.02),
        ]));
        l.on_nav(&nav(0.0, 0.0, east));
        l.on_waypoints(&waypoints(&points, 7));
    }
    assert_eq!(t.tick(1.0).status, Status::Running);
    let g = link.borrow_mut().take_outbox().goal.unwrap();
    assert!(
        g.pose[0].abs() < 0.05 && (g.pose[1] - 1.5).abs() < 0.05,
        "the corner, not straight to the far side: {:?}",
        &g.pose[..2]
    );
}
