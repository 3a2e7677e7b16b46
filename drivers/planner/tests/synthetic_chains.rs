//! The planner on synthetic chains: link centres on a known line, detections scattered around
//! them with noise, plus isolated outliers.

use catena_bus::msg::{
    Header, Landmark, LandmarkMap, LinkDetection, LinkDetections, NavState, PlannerCommand,
    Validate, MAX_DETECTIONS, MAX_WAYPOINTS,
};
use catena_planner::{Command, MeanShift, Planner, PlannerConfig};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

const PITCH: f64 = 0.48;
const SEABED_Z: f64 = 15.0;

/// Link centres of a chain starting at `start`, heading `heading_rad`, turning by `bend_rad`
/// after `bend_after` links.
fn chain(
    n: usize,
    start: [f64; 2],
    heading_rad: f64,
    bend_after: usize,
    bend_rad: f64,
) -> Vec<[f64; 3]> {
    let mut out = Vec::new();
    let (mut x, mut y, mut h) = (start[0], start[1], heading_rad);
    for i in 0..n {
        out.push([x, y, SEABED_Z]);
        if i + 1 == bend_after {
            h += bend_rad;
        }
        x += PITCH * h.cos();
        y += PITCH * h.sin();
    }
    out
}

/// `per_link` detections around each centre (std `sigma` horizontally, 2 cm vertically) and
/// `outliers` isolated detections in the box around the chain, at least 1 m from every link
/// and from each other, in a shuffled order.
fn scatter(
    links: &[[f64; 3]],
    per_link: usize,
    sigma: f64,
    outliers: usize,
    rng: &mut ChaCha8Rng,
) -> Vec<[f64; 3]> {
    let n = Normal::new(0.0, sigma).expect("sigma");
    let nz = Normal::new(0.0, 0.02).expect("sigma");
    let mut pts = Vec::new();
    for c in links {
        for _ in 0..per_link {
            pts.push([
                c[0] + n.sample(rng),
                c[1] + n.sample(rng),
                c[2] + nz.sample(rng),
            ]);
        }
    }
    let (x0, x1) = links
        .iter()
        .fold((f64::MAX, f64::MIN), |(a, b), c| (a.min(c[0]), b.max(c[0])));
    let (y0, y1) = links
        .iter()
        .fold((f64::MAX, f64::MIN), |(a, b), c| (a.min(c[1]), b.max(c[1])));
    let mut placed: Vec<[f64; 3]> = Vec::new();
    while placed.len() < outliers {
        let p = [
            rng.gen_range(x0 - 5.0..x1 + 5.0),
            rng.gen_range(y0 - 5.0..y1 + 5.0),
            SEABED_Z,
        ];
        let far = |q: &[f64; 3]| ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2)).sqrt() > 1.0;
        if links.iter().all(far) && placed.iter().all(far) {
            placed.push(p);
        }
    }
    pts.extend(placed);
    // Shuffle (Fisher-Yates with the seeded generator).
    for i in (1..pts.len()).rev() {
        let j = rng.gen_range(0..=i);
        pts.swap(i, j);
    }
    pts
}

fn hdist(a: [f64; 3], b: [f64; 3]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt()
}

fn header(stamp_ns: u64) -> Header {
    Header {
        step: 0,
        stamp_ns,
        seq: 0,
    }
}

/// A detection message; its viewpoint (the vehicle's position in the message) moves 0.5 m
/// every 0.1 s of stamp, so each message is a distinct viewpoint for the planner (see
/// `a_rock_looked_at_from_one_place_gives_no_waypoint` for one viewpoint).
fn detections_msg(pts: &[[f64; 3]], stamp_ns: u64) -> LinkDetections {
    seen_from(pts, stamp_ns, [5.0 * stamp_ns as f64 * 1e-9, -3.0, 14.0])
}

fn seen_from(pts: &[[f64; 3]], stamp_ns: u64, vehicle_ned_m: [f64; 3]) -> LinkDetections {
    let mut m = LinkDetections {
        header: header(stamp_ns),
        nav_position_ned_m: vehicle_ned_m,
        ..Default::default()
    };
    for (slot, p) in m.detections.iter_mut().zip(pts) {
        *slot = LinkDetection {
            center_world_ned_m: *p,
            score: 0.8,
            support: 4,
            ..Default::default()
        };
    }
    m.count = pts.len().min(MAX_DETECTIONS) as u32;
    m
}

fn nav(p: [f64; 3], stamp_ns: u64) -> NavState {
    NavState {
        header: header(stamp_ns),
        position_ned_m: p,
        valid: 1,
        ..Default::default()
    }
}

/// Feeds the detections in messages of up to 4, one message per 0.1 s.
fn feed(planner: &mut Planner, pts: &[[f64; 3]], t0_ns: u64) -> u64 {
    let mut t = t0_ns;
    for chunk in pts.chunks(4) {
        t += 100_000_000;
        planner
            .on_detections(&detections_msg(chunk, t))
            .expect("valid message");
    }
    t
}

/// Each true link has exactly one waypoint within `tol` and every waypoint is such a match.
fn assert_one_waypoint_per_link(planner: &Planner, links: &[[f64; 3]], tol: f64) {
    let wps = planner.waypoints();
    assert_eq!(
        wps.len(),
        links.len(),
        "waypoints {:?}",
        wps.iter().map(|w| w.position_ned_m).collect::<Vec<_>>()
    );
    for (k, l) in links.iter().enumerate() {
        let near: Vec<_> = wps
            .iter()
            .filter(|w| hdist(w.position_ned_m, *l) < PITCH / 2.0)
            .collect();
        assert_eq!(
            near.len(),
            1,
            "link {k} has {} waypoints near it",
            near.len()
        );
        let e = hdist(near[0].position_ned_m, *l);
        assert!(e < tol, "link {k}: waypoint {e:.3} m from the centre");
        assert!(
            (near[0].position_ned_m[2] - SEABED_Z).abs() < 0.02,
            "z is the cluster mean"
        );
    }
}

#[test]
fn straight_chain_gives_one_waypoint_per_link_and_none_from_outliers() {
    for seed in 0..5 {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let links = chain(13, [10.0, -3.0], 0.4, 0, 0.0);
        let pts = scatter(&links, 30, 0.04, 40, &mut rng);
        let mut p = Planner::new(PlannerConfig::default()).expect("config");
        feed(&mut p, &pts, 0);
        // 30 detections with 4 cm scatter: the centroid is within ~3 std errors (2 cm).
        assert_one_waypoint_per_link(&p, &links, 0.03);
        assert_eq!(p.detections().len(), pts.len());
        let m = p.message();
        assert_eq!(m.count, 13);
        assert_eq!(m.detections_total as usize, pts.len());
    }
}

#[test]
fn chain_with_a_bend_gives_one_waypoint_per_link() {
    for (seed, bend) in [(10u64, 1.2f64), (11, -0.9), (12, 1.57)] {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let links = chain(14, [0.0, 0.0], 0.0, 7, bend);
        let pts = scatter(&links, 20, 0.04, 20, &mut rng);
        let mut p = Planner::new(PlannerConfig::default()).expect("config");
        feed(&mut p, &pts, 0);
        assert_one_waypoint_per_link(&p, &links, 0.035);
    }
}

#[test]
fn isolated_outliers_and_small_clusters_give_no_waypoint() {
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let links = chain(5, [0.0, 0.0], 1.0, 0, 0.0);
    let mut pts = scatter(&links, 10, 0.03, 60, &mut rng);
    // A pair of spurious detections close together: still below min_support (3).
    pts.push([20.0, 20.0, SEABED_Z]);
    pts.push([20.05, 20.0, SEABED_Z]);
    // (Without the chain-continuity check, which would hold back a cluster that far away.)
    let no_gap_check = PlannerConfig {
        max_chain_gap_m: Some(0.0),
        ..Default::default()
    };
    let mut p = Planner::new(no_gap_check.clone()).expect("config");
    feed(&mut p, &pts, 0);
    assert_one_waypoint_per_link(&p, &links, 0.04);
    // A third one makes it a cluster.
    let t = feed(&mut p, &[[20.0, 20.05, SEABED_Z]], 1_000_000_000_000);
    assert_eq!(p.waypoints().len(), 6);
    // Raising min_support removes it again.
    let cfg = PlannerConfig {
        min_support: 4,
        ..no_gap_check
    };
    let mut q = Planner::new(cfg).expect("config");
    feed(&mut q, &pts, 0);
    feed(&mut q, &[[20.0, 20.05, SEABED_Z]], t);
    assert_eq!(q.waypoints().len(), 5);
}

#[test]
fn waypoints_are_sorted_by_distance_and_advance_on_arrival() {
    let mut rng = ChaCha8Rng::seed_from_u64(4);
    let links = chain(8, [0.0, 0.0], 0.0, 0, 0.0); // along +x
    let pts = scatter(&links, 15, 0.03, 0, &mut rng);
    let mut p = Planner::new(PlannerConfig::default()).expect("config");
    let mut t = feed(&mut p, &pts, 0);
    // Vehicle behind link 0, 1.5 m above the seabed.
    t += 1;
    p.on_nav(&nav([-1.0, 0.1, SEABED_Z - 1.5], t))
        .expect("valid");
    // The same estimate again changes nothing.
    assert!(!p
        .on_nav(&nav([-1.0, 0.1, SEABED_Z - 1.5], t))
        .expect("valid"));
    let order: Vec<f64> = p.waypoints().iter().map(|w| w.position_ned_m[0]).collect();
    assert!(
        order.windows(2).all(|w| w[0] < w[1]),
        "nearest first: {order:?}"
    );
    assert_eq!(p.current_index(), 0);
    // Visit every link: fly to the current waypoint (horizontally), 1.5 m above it.
    let mut visited_ids = Vec::new();
    for (k, link) in links.iter().enumerate() {
        let cur = *p.current().expect("a current waypoint");
        assert!(
            hdist(cur.position_ned_m, *link) < 0.05,
            "link {k} is current"
        );
        // Outside the tolerance: not reached.
        t += 1;
        let mut at = cur.position_ned_m;
        at[0] -= 0.35;
        at[2] -= 1.5;
        p.on_nav(&nav(at, t)).expect("valid");
        assert_eq!(p.current().map(|w| w.id), Some(cur.id));
        // Within 0.3 m horizontally (despite 1.5 m vertically): reached.
        at[0] += 0.1;
        t += 1;
        assert!(p.on_nav(&nav(at, t)).expect("valid"));
        assert_eq!(p.current_index(), k + 1);
        visited_ids.push(cur.id);
        let m = p.message();
        assert_eq!(m.current as usize, k + 1);
        assert!(m.as_slice()[..=k].iter().all(|w| w.visited == 1));
        assert!(m.as_slice()[k + 1..].iter().all(|w| w.visited == 0));
    }
    assert!(p.current().is_none());
    assert_eq!(p.message().current, p.message().count);
    // Visited first, in visit order.
    let ids: Vec<u64> = p.waypoints().iter().map(|w| w.id).collect();
    assert_eq!(ids, visited_ids);
}

#[test]
fn visited_flags_survive_recomputation_with_new_detections() {
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let links = chain(10, [0.0, 0.0], 0.3, 0, 0.0);
    // First only the first 5 links are seen.
    let pts = scatter(&links[..5], 12, 0.04, 0, &mut rng);
    let mut p = Planner::new(PlannerConfig::default()).expect("config");
    let mut t = feed(&mut p, &pts, 0);
    for l in &links[..3] {
        t += 1;
        p.on_nav(&nav([l[0], l[1], SEABED_Z - 1.5], t))
            .expect("valid");
    }
    assert_eq!(p.current_index(), 3);
    let visited: Vec<u64> = p.waypoints()[..3].iter().map(|w| w.id).collect();
    // Many more detections of every link (also the visited ones) and of the new links.
    let more = scatter(&links, 25, 0.04, 10, &mut rng);
    t = feed(&mut p, &more, t);
    assert_one_waypoint_per_link(&p, &links, 0.03);
    let still: Vec<u64> = p.waypoints()[..3].iter().map(|w| w.id).collect();
    assert_eq!(still, visited, "same waypoints, still visited, still first");
    assert_eq!(p.current_index(), 3);
    assert!(p.waypoints()[3..].iter().all(|w| !w.visited()));
    // The next one is the nearest unvisited (link 3), with the vehicle at link 2.
    t += 1;
    p.on_nav(&nav([links[2][0], links[2][1], 13.5], t))
        .expect("valid");
    let cur = p.current().expect("current");
    assert!(hdist(cur.position_ned_m, links[3]) < 0.05);
}

#[test]
fn a_visited_waypoint_that_vanishes_and_reappears_stays_visited() {
    // Two sparse links 0.3 m apart merge into one waypoint; it is visited; detections of the
    // second link then split it again: the part where the visited one was stays visited.
    let cfg = PlannerConfig::default();
    let mut p = Planner::new(cfg).expect("config");
    let a = [0.0, 0.0, SEABED_Z];
    let mut t = feed(&mut p, &[a, a, a, [0.1, 0.0, SEABED_Z]], 0);
    assert_eq!(p.waypoints().len(), 1);
    t += 1;
    p.on_nav(&nav([0.0, 0.0, 13.5], t)).expect("valid");
    assert_eq!(p.current_index(), 1);
    let b = [0.6, 0.0, SEABED_Z];
    feed(&mut p, &[b; 12], t);
    assert_eq!(p.waypoints().len(), 2);
    let near_a = p
        .waypoints()
        .iter()
        .find(|w| hdist(w.position_ned_m, a) < 0.1)
        .expect("a");
    assert!(near_a.visited());
    let near_b = p
        .waypoints()
        .iter()
        .find(|w| hdist(w.position_ned_m, b) < 0.1)
        .expect("b");
    assert!(!near_b.visited());
}

#[test]
fn advance_and_reset_commands() {
    let mut rng = ChaCha8Rng::seed_from_u64(6);
    let links = chain(4, [0.0, 0.0], 0.0, 0, 0.0);
    let pts = scatter(&links, 10, 0.03, 0, &mut rng);
    let mut p = Planner::new(PlannerConfig::default()).expect("config");
    let t = feed(&mut p, &pts, 0);
    p.on_nav(&nav([-2.0, 0.0, 13.5], t + 1)).expect("valid");
    let first = p.current().expect("current").id;
    let cmd = |c| PlannerCommand {
        header: header(t + 2),
        command: c,
    };
    assert_eq!(p.on_command(&cmd(2)).expect("valid"), Command::Advance);
    assert_eq!(p.current_index(), 1);
    assert_eq!(p.waypoints()[0].id, first);
    assert!(p.waypoints()[0].visited());
    assert_eq!(p.on_command(&cmd(0)).expect("valid"), Command::None);
    assert_eq!(p.current_index(), 1);
    assert!(p.on_command(&cmd(3)).is_err(), "unknown command refused");
    assert_eq!(p.on_command(&cmd(1)).expect("valid"), Command::Reset);
    assert!(p.waypoints().is_empty());
    let m = p.message();
    assert_eq!(
        (m.count, m.current, m.detections_total, m.last_detection_ns),
        (0, 0, 0, 0)
    );
    assert_eq!(m.has_farthest, 0);
}

#[test]
fn farthest_perceivable_link_is_the_farthest_recently_detected() {
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let links = chain(6, [0.0, 0.0], 0.0, 0, 0.0);
    let mut p = Planner::new(PlannerConfig::default()).expect("config");
    // Links 0..6 seen long ago, then links 2 and 3 seen now.
    let old = scatter(&links, 8, 0.02, 0, &mut rng);
    let t = feed(&mut p, &old, 0);
    let recent = scatter(&links[2..4], 4, 0.02, 0, &mut rng);
    let t = feed(&mut p, &recent, t + 60_000_000_000);
    p.on_nav(&nav([-1.0, 0.0, 13.5], t)).expect("valid");
    let f = p.farthest().expect("farthest");
    assert!(hdist(f, links[3]) < 0.05, "{f:?}");
    let m = p.message();
    assert_eq!(m.has_farthest, 1);
    assert!(hdist(m.farthest_ned_m, links[3]) < 0.05);
    assert_eq!(m.last_detection_ns, t);
    // Nothing seen for a while: the farthest unvisited.
    p.set_time(t + 10_000_000_000);
    let f = p.farthest().expect("farthest");
    assert!(hdist(f, links[5]) < 0.05, "{f:?}");
    // Everything visited and nothing in view: none.
    for _ in 0..6 {
        p.advance();
    }
    assert_eq!(p.farthest(), None);
}

#[test]
fn same_input_gives_the_same_output() {
    let run = || {
        let mut rng = ChaCha8Rng::seed_from_u64(8);
        let links = chain(13, [3.0, 4.0], -0.7, 6, 0.8);
        let pts = scatter(&links, 25, 0.05, 30, &mut rng);
        let mut p = Planner::new(PlannerConfig::default()).expect("config");
        let t = feed(&mut p, &pts, 0);
        p.on_nav(&nav([3.0, 4.0, 13.5], t + 1)).expect("valid");
        p.message()
    };
    let (a, b) = (run(), run());
    assert_eq!(a, b);
    assert_eq!(a.count, 13);
}

#[test]
fn invalid_messages_are_refused_and_change_nothing() {
    let mut p = Planner::new(PlannerConfig::default()).expect("config");
    let mut m = detections_msg(&[[0.0, 0.0, 1.0]; 3], 1);
    m.detections[1].center_world_ned_m[0] = f64::NAN;
    assert!(p.on_detections(&m).is_err());
    m.detections[1].center_world_ned_m[0] = 0.0;
    m.count = MAX_DETECTIONS as u32 + 1;
    assert!(p.on_detections(&m).is_err());
    assert_eq!(p.detections().len(), 0);
    let mut n = nav([0.0, 0.0, 0.0], 2);
    n.position_ned_m[1] = f64::INFINITY;
    assert!(p.on_nav(&n).is_err());
    // An invalid nav estimate (filter not initialised) is not used for sorting.
    let mut n = nav([5.0, 5.0, 0.0], 3);
    n.valid = 0;
    assert!(!p.on_nav(&n).expect("well-formed"));
    assert_eq!(p.farthest(), None);
    // An empty message records nothing but is not an error.
    assert!(!p.on_detections(&detections_msg(&[], 4)).expect("valid"));
    assert_eq!(p.message().last_detection_ns, 0);
}

#[test]
fn more_clusters_than_a_message_holds_drop_the_oldest_visited() {
    // Clusters 1 m apart (detached from each other), of 3 detections in one message each.
    let cfg = PlannerConfig {
        detached_min_support: 3,
        detached_min_views: 1,
        ..PlannerConfig::default()
    };
    let mut p = Planner::new(cfg).expect("config");
    // 140 well separated clusters on a line.
    let mut pts = Vec::new();
    for i in 0..140 {
        for _ in 0..3 {
            pts.push([i as f64, 0.0, SEABED_Z]);
        }
    }
    let mut t = feed(&mut p, &pts, 0);
    for i in 0..20 {
        t += 1;
        p.on_nav(&nav([i as f64, 0.0, 13.5], t)).expect("valid");
    }
    assert_eq!(p.waypoints().len(), 140);
    assert_eq!(p.current_index(), 20);
    let m = p.message();
    assert_eq!(m.count as usize, MAX_WAYPOINTS);
    // 12 oldest visited left out: 8 visited remain, then the current one (x = 20).
    assert_eq!(m.current, 8);
    assert_eq!(m.as_slice()[0].position_ned_m[0], 12.0);
    assert_eq!(m.as_slice()[8].position_ned_m[0], 20.0);
    assert!(m.validate().is_ok());
}

/// The paper's loop, kinematically: the vehicle flies to the current waypoint at 0.1 m/s and
/// the "sonar" detects links 1-3.5 m ahead of it. Every link is visited, in chain order.
#[test]
fn following_visits_every_link_in_chain_order() {
    let mut rng = ChaCha8Rng::seed_from_u64(9);
    let links = chain(13, [0.0, 0.0], 0.2, 7, 0.5);
    let noise = Normal::new(0.0, 0.03).expect("sigma");
    let mut p = Planner::new(PlannerConfig::default()).expect("config");
    let mut v = [-2.5, -0.5, SEABED_Z - 1.5];
    let mut heading: f64 = 0.2;
    let dt: f64 = 0.1;
    let mut t_ns = 0u64;
    for step in 0..20_000 {
        t_ns += 100_000_000;
        p.on_nav(&nav(v, t_ns)).expect("valid");
        if step % 2 == 0 {
            // Links in a 30 deg wedge, 1-3.5 m ahead (the sonar footprint), detected with
            // probability 0.5 and 3 cm noise.
            let seen: Vec<[f64; 3]> = links
                .iter()
                .filter(|l| {
                    let (dx, dy) = (l[0] - v[0], l[1] - v[1]);
                    let r = (dx * dx + dy * dy).sqrt();
                    let bearing = (dy.atan2(dx) - heading + std::f64::consts::PI)
                        .rem_euclid(2.0 * std::f64::consts::PI)
                        - std::f64::consts::PI;
                    (1.0..3.5).contains(&r) && bearing.abs() < 0.26
                })
                .copied()
                .collect::<Vec<_>>()
                .into_iter()
                .filter(|_| rng.gen_bool(0.5))
                .collect::<Vec<_>>()
                .into_iter()
                .map(|l| {
                    [
                        l[0] + noise.sample(&mut rng),
                        l[1] + noise.sample(&mut rng),
                        l[2],
                    ]
                })
                .collect();
            p.on_detections(&detections_msg(&seen, t_ns))
                .expect("valid");
        }
        // Yaw towards the farthest perceivable link, move towards the current waypoint.
        if let Some(f) = p.farthest() {
            heading = (f[1] - v[1]).atan2(f[0] - v[0]);
        }
        let target = match p.current() {
            Some(w) => w.position_ned_m,
            None if p.waypoints().is_empty() => {
                // Survey: straight ahead until the first detection.
                [v[0] + heading.cos(), v[1] + heading.sin(), v[2]]
            }
            None => break,
        };
        let (dx, dy) = (target[0] - v[0], target[1] - v[1]);
        let d = (dx * dx + dy * dy).sqrt().max(1e-9);
        let s = (0.1 * dt).min(d);
        v[0] += dx / d * s;
        v[1] += dy / d * s;
    }
    assert!(
        p.current().is_none(),
        "the mission ended with every waypoint visited"
    );
    assert_one_waypoint_per_link(&p, &links, 0.05);
    // Visit order (waypoints are listed in visit order) follows the chain.
    let order: Vec<usize> = p
        .waypoints()
        .iter()
        .map(|w| {
            (0..links.len())
                .min_by(|&a, &b| {
                    hdist(w.position_ned_m, links[a]).total_cmp(&hdist(w.position_ned_m, links[b]))
                })
                .expect("links")
        })
        .collect();
    assert_eq!(order, (0..links.len()).collect::<Vec<_>>());
}

/// An independent, exhaustive flat-kernel mean shift (every point a seed, all pairs), the
/// textbook algorithm: the grid/binned version must find the same modes.
fn reference_modes(pts: &[[f64; 2]], h: f64) -> Vec<([f64; 2], usize)> {
    let mut modes: Vec<([f64; 2], usize)> = Vec::new();
    for &s in pts {
        let mut c = s;
        let mut n = 0;
        for _ in 0..300 {
            let inside: Vec<[f64; 2]> = pts
                .iter()
                .copied()
                .filter(|p| (p[0] - c[0]).powi(2) + (p[1] - c[1]).powi(2) <= h * h)
                .collect();
            n = inside.len();
            let next = [
                inside.iter().map(|p| p[0]).sum::<f64>() / n as f64,
                inside.iter().map(|p| p[1]).sum::<f64>() / n as f64,
            ];
            let moved = ((next[0] - c[0]).powi(2) + (next[1] - c[1]).powi(2)).sqrt();
            c = next;
            if moved < h * 1e-3 {
                break;
            }
        }
        modes.push((c, n));
    }
    modes.sort_by_key(|m| std::cmp::Reverse(m.1));
    let mut kept: Vec<([f64; 2], usize)> = Vec::new();
    for m in modes {
        if kept
            .iter()
            .all(|k| ((k.0[0] - m.0[0]).powi(2) + (k.0[1] - m.0[1]).powi(2)).sqrt() > h / 2.0)
        {
            kept.push(m);
        }
    }
    kept
}

#[test]
fn grid_mean_shift_finds_the_modes_of_the_exhaustive_algorithm() {
    let mut rng = ChaCha8Rng::seed_from_u64(10);
    let links = chain(10, [0.0, 0.0], 0.9, 5, -0.7);
    let pts3 = scatter(&links, 15, 0.04, 10, &mut rng);
    let pts: Vec<[f64; 2]> = pts3.iter().map(|p| [p[0], p[1]]).collect();
    let h = 0.24;
    let reference: Vec<[f64; 2]> = reference_modes(&pts, h)
        .into_iter()
        .filter(|m| m.1 >= 3)
        .map(|m| m.0)
        .collect();
    let ours = MeanShift::new(h).cluster(&pts);
    let ours: Vec<[f64; 2]> = ours
        .clusters
        .iter()
        .filter(|c| c.members.len() >= 3)
        .map(|c| c.mode)
        .collect();
    assert_eq!(ours.len(), reference.len());
    for m in &ours {
        let d = reference
            .iter()
            .map(|r| ((r[0] - m[0]).powi(2) + (r[1] - m[1]).powi(2)).sqrt())
            .fold(f64::INFINITY, f64::min);
        assert!(d < 0.005, "mode {m:?} is {d} m from the reference");
    }
}

#[test]
fn a_link_like_cluster_away_from_the_chain_gives_no_waypoint_until_the_chain_reaches_it() {
    let mut rng = ChaCha8Rng::seed_from_u64(21);
    let links = chain(8, [0.0, 0.0], 0.0, 0, 0.0);
    let mut pts = scatter(&links, 12, 0.03, 0, &mut rng);
    // A rock seen as a link ten times, 2.7 m beyond the chain's last link, to the side.
    let last = links[links.len() - 1];
    let rock = [last[0] + 1.0, last[1] + 2.5, SEABED_Z];
    pts.extend((0..10).map(|i| [rock[0] + 0.01 * i as f64, rock[1], SEABED_Z]));
    let base = PlannerConfig::default();
    let mut p = Planner::new(base.clone()).expect("config");
    feed(&mut p, &pts, 0);
    assert_one_waypoint_per_link(&p, &links, 0.03);
    assert!(p
        .waypoints()
        .iter()
        .all(|w| hdist(w.position_ned_m, rock) > 1.0));

    // The same rock with the continuity check off is a waypoint.
    let cfg = PlannerConfig {
        max_chain_gap_m: Some(0.0),
        ..base
    };
    let mut q = Planner::new(cfg).expect("config");
    feed(&mut q, &pts, 0);
    assert_eq!(q.waypoints().len(), links.len() + 1);

    // Links detected between the chain and the "rock" join them: it is now part of the chain.
    let bridge: Vec<[f64; 3]> = (1..=4)
        .flat_map(|k| {
            let f = k as f64 / 5.0;
            let c = [
                last[0] + f * (rock[0] - last[0]),
                last[1] + f * (rock[1] - last[1]),
                SEABED_Z,
            ];
            [c, c, c, c]
        })
        .collect();
    feed(&mut p, &bridge, 10_000_000_000);
    assert_eq!(p.waypoints().len(), links.len() + 4 + 1);
}

#[test]
fn a_bad_chain_gap_is_a_config_error() {
    let cfg = PlannerConfig {
        max_chain_gap_m: Some(f64::NAN),
        ..PlannerConfig::default()
    };
    assert!(Planner::new(cfg).is_err());
}

#[test]
fn a_followed_part_of_the_chain_is_never_withdrawn_by_the_continuity_check() {
    let mut rng = ChaCha8Rng::seed_from_u64(22);
    // Two parts of one chain 3 m apart (links between them not detected): the first part is
    // seen first and published; the second, seen later, has more detections.
    let a = chain(3, [0.0, 0.0], 0.0, 0, 0.0);
    let b = chain(4, [4.0, 0.0], 0.0, 0, 0.0);
    let mut p = Planner::new(PlannerConfig::default()).expect("config");
    let t = feed(&mut p, &scatter(&a, 6, 0.02, 0, &mut rng), 0);
    assert_eq!(p.waypoints().len(), 3);
    feed(&mut p, &scatter(&b, 12, 0.02, 0, &mut rng), t);
    assert_eq!(p.waypoints().len(), 3 + 4, "both parts kept");
}

#[test]
fn a_lone_far_cluster_seen_long_enough_gives_a_waypoint() {
    let mut rng = ChaCha8Rng::seed_from_u64(23);
    let links = chain(6, [0.0, 0.0], 0.0, 0, 0.0);
    let mut pts = scatter(&links, 12, 0.03, 0, &mut rng);
    // A link beyond a bend, 3 m from the last one found, seen 15 times.
    let far = [links[5][0] + 2.0, links[5][1] + 2.3, SEABED_Z];
    pts.extend((0..15).map(|i| [far[0] + 0.005 * i as f64, far[1], SEABED_Z]));
    let mut p = Planner::new(PlannerConfig::default()).expect("config");
    feed(&mut p, &pts, 0);
    assert_eq!(p.waypoints().len(), links.len() + 1);
    assert!(p
        .waypoints()
        .iter()
        .any(|w| hdist(w.position_ned_m, far) < 0.05));
}

#[test]
fn a_rock_looked_at_from_one_place_gives_no_waypoint() {
    // The vehicle holds still at the end of a followed chain and looks at a link-like rock
    // 1 m beyond the last link (within the chain gap): 20 detections, one viewpoint.
    let mut rng = ChaCha8Rng::seed_from_u64(24);
    let links = chain(5, [0.0, 0.0], 0.0, 0, 0.0);
    let mut p = Planner::new(PlannerConfig::default()).expect("config");
    let mut t = feed(&mut p, &scatter(&links, 8, 0.02, 0, &mut rng), 0);
    assert_one_waypoint_per_link(&p, &links, 0.03);
    let last = links[links.len() - 1];
    let rock = [last[0] + 1.0, last[1] + 0.3, SEABED_Z];
    let here = [last[0] - 1.5, last[1], 14.0];
    for _ in 0..20 {
        t += 375_000_000;
        p.on_detections(&seen_from(&[rock], t, here))
            .expect("valid");
    }
    assert_eq!(
        p.waypoints().len(),
        links.len(),
        "one viewpoint: no waypoint"
    );
    // Seen again from 0.4 m to the side (the vehicle moved): a waypoint.
    for _ in 0..3 {
        t += 375_000_000;
        let there = [here[0], here[1] + 0.4, here[2]];
        p.on_detections(&seen_from(&[rock], t, there))
            .expect("valid");
    }
    assert_eq!(p.waypoints().len(), links.len() + 1);
    // A heading 10 deg or more apart counts as another viewpoint too.
    let mut q = Planner::new(PlannerConfig::default()).expect("config");
    let mut t = feed(&mut q, &scatter(&links, 8, 0.02, 0, &mut rng), 0);
    let n = q.waypoints().len();
    for yaw_deg in [0.0f64, 0.0, 0.0, 0.0, 0.0, 0.0, 12.0] {
        assert_eq!(q.waypoints().len(), n, "one heading so far");
        t += 375_000_000;
        let mut m = seen_from(&[rock], t, here);
        m.nav_orientation_rad[2] = yaw_deg.to_radians();
        q.on_detections(&m).expect("valid");
    }
    assert_eq!(q.waypoints().len(), n + 1);
}

#[test]
fn a_detached_cluster_with_a_low_detector_score_gives_no_waypoint() {
    // Seen from two places, 8 times, 1 m beyond the chain's last link: a waypoint when the
    // detector scored it like a link (0.8), none at a rock's 0.45.
    let rock_run = |score: f64| -> usize {
        let mut rng = ChaCha8Rng::seed_from_u64(25);
        let links = chain(5, [0.0, 0.0], 0.0, 0, 0.0);
        let mut p = Planner::new(PlannerConfig::default()).expect("config");
        let mut t = feed(&mut p, &scatter(&links, 8, 0.02, 0, &mut rng), 0);
        let last = links[links.len() - 1];
        let rock = [last[0] + 1.0, last[1], SEABED_Z];
        for k in 0..8 {
            t += 375_000_000;
            let here = [last[0] - 1.5 - 0.1 * k as f64, last[1], 14.0];
            let mut m = seen_from(&[rock], t, here);
            m.detections[0].score = score;
            p.on_detections(&m).expect("valid");
        }
        p.waypoints().len() - links.len()
    };
    assert_eq!(rock_run(0.8), 1);
    assert_eq!(rock_run(0.45), 0);
}

fn landmark_map(landmarks: &[([f64; 2], u32)]) -> LandmarkMap {
    let mut m = LandmarkMap::default();
    for (k, (slot, &(p, updates))) in m.landmarks.iter_mut().zip(landmarks).enumerate() {
        *slot = Landmark {
            position_ne_m: p,
            std_m: [0.05; 2],
            updates,
            id: k as u32,
        };
    }
    m.count = landmarks.len() as u32;
    m
}

#[test]
fn waypoints_take_the_position_of_a_nearby_landmark_and_follow_it_when_it_moves() {
    // Snapping alone: anchored detections would move with the landmark too, and stay moved
    // when it leaves the map (anchoring has its own test below).
    let mut planner = Planner::new(PlannerConfig {
        landmark_anchor_m: 0.0,
        ..PlannerConfig::default()
    })
    .expect("config");
    // Two links 0.48 m apart, each detected 8 times 4 cm off the landmark the filter holds.
    let mut pts = Vec::new();
    for _ in 0..8 {
        pts.push([10.04, 5.0, SEABED_Z]);
        pts.push([10.52, 5.0, SEABED_Z]);
    }
    feed(&mut planner, &pts, 0);
    let xs = sorted_waypoints;
    let before = xs(&planner);
    assert_eq!(before.len(), 2);
    assert!((before[0][0] - 10.04).abs() < 1e-6, "{before:?}");
    // Landmark of the first link (well established), a young one at the second: only the
    // first waypoint moves.
    let map = landmark_map(&[([10.0, 5.0], 40), ([10.5, 5.0], 2)]);
    assert!(planner.on_landmarks(&map).expect("valid"));
    let snapped = xs(&planner);
    assert_eq!(snapped[0], [10.0, 5.0]);
    assert!((snapped[1][0] - 10.52).abs() < 1e-6, "{snapped:?}");
    // A correction moves the landmark by 3 cm: the waypoint goes with it.
    let map = landmark_map(&[([10.03, 5.01], 41), ([10.5, 5.0], 2)]);
    assert!(planner.on_landmarks(&map).expect("valid"));
    assert_eq!(xs(&planner)[0], [10.03, 5.01]);
    // Farther than landmark_snap_m (0.2 m) from every cluster: no effect.
    let map = landmark_map(&[([10.3, 5.3], 50)]);
    planner.on_landmarks(&map).expect("valid");
    let far = xs(&planner);
    assert!((far[0][0] - 10.04).abs() < 1e-6, "{far:?}");
    // Snapping off: the map is ignored.
    let mut off = Planner::new(PlannerConfig {
        landmark_snap_m: 0.0,
        ..PlannerConfig::default()
    })
    .expect("config");
    feed(&mut off, &pts, 0);
    assert!(!off
        .on_landmarks(&landmark_map(&[([10.0, 5.0], 40)]))
        .expect("valid"));
    assert!((xs(&off)[0][0] - 10.04).abs() < 1e-6);
}

/// A map of established landmarks (`landmark_snap_min_updates`) with the given identities.
fn landmark_map_with_ids(landmarks: &[(u32, [f64; 2])]) -> LandmarkMap {
    let mut m = LandmarkMap::default();
    for (slot, &(id, p)) in m.landmarks.iter_mut().zip(landmarks) {
        *slot = Landmark {
            position_ne_m: p,
            std_m: [0.3; 2],
            updates: PlannerConfig::default().landmark_snap_min_updates,
            id,
        };
    }
    m.count = landmarks.len() as u32;
    m
}

/// Waypoints sorted north-first, `(north, east)`.
fn sorted_waypoints(p: &Planner) -> Vec<[f64; 2]> {
    let mut v: Vec<[f64; 2]> = p
        .waypoints()
        .iter()
        .map(|w| [w.position_ned_m[0], w.position_ned_m[1]])
        .collect();
    v.sort_by(|a, b| a[0].total_cmp(&b[0]));
    v
}

/// Anchors alone (no snapping of waypoints onto the landmarks), of radius `anchor_m`.
fn anchoring_planner(anchor_m: f64) -> Planner {
    Planner::new(PlannerConfig {
        landmark_anchor_m: anchor_m,
        landmark_snap_m: 0.0,
        ..PlannerConfig::default()
    })
    .expect("config")
}

#[test]
fn detections_near_a_landmark_move_with_it_so_a_second_pass_after_a_correction_joins_the_first() {
    let run = |anchor_m: f64| {
        let mut planner = anchoring_planner(anchor_m);
        // The filter holds landmark 7 at the first link; the second link has none.
        planner
            .on_landmarks(&landmark_map_with_ids(&[(7, [10.0, 5.0])]))
            .expect("valid");
        let mut first_pass = Vec::new();
        for _ in 0..8 {
            first_pass.push([10.04, 5.0, SEABED_Z]);
            first_pass.push([10.52, 5.0, SEABED_Z]);
        }
        feed(&mut planner, &first_pass, 0);
        assert_eq!(planner.waypoints().len(), 2);
        // A learnt DVL bias corrects the vehicle and its map by (0.3, 0.2) m.
        planner
            .on_landmarks(&landmark_map_with_ids(&[(7, [10.3, 5.2])]))
            .expect("valid");
        let moved = sorted_waypoints(&planner);
        // The second pass sees the first link where the corrected navigation puts it.
        feed(&mut planner, &[[10.34, 5.2, SEABED_Z]; 8], 1_000_000_000);
        (moved, sorted_waypoints(&planner))
    };
    let (moved, after) = run(0.2);
    // The first link's detections went with their landmark; the second link's stayed.
    assert!((moved[0][0] - 10.34).abs() < 1e-9 && (moved[0][1] - 5.2).abs() < 1e-9);
    assert!((moved[1][0] - 10.52).abs() < 1e-9 && (moved[1][1] - 5.0).abs() < 1e-9);
    assert_eq!(after.len(), 2, "{after:?}");
    assert!((after[0][0] - 10.34).abs() < 1e-6, "{after:?}");
    // Without anchors the two passes leave the first link twice, 0.36 m apart.
    let (_, unanchored) = run(0.0);
    assert_eq!(unanchored.len(), 3, "{unanchored:?}");
}

#[test]
fn a_detection_whose_landmark_leaves_the_map_stays_where_it_was_carried() {
    let mut planner = anchoring_planner(0.2);
    planner
        .on_landmarks(&landmark_map_with_ids(&[(3, [10.0, 5.0])]))
        .expect("valid");
    feed(&mut planner, &[[10.02, 5.0, SEABED_Z]; 8], 0);
    planner
        .on_landmarks(&landmark_map_with_ids(&[(3, [10.1, 5.0])]))
        .expect("valid");
    assert!((sorted_waypoints(&planner)[0][0] - 10.12).abs() < 1e-9);
    // Landmark 3 is dropped (marginalised): its detections stay free where it left them,
    // and a landmark farther than the anchor radius does not carry them.
    planner
        .on_landmarks(&landmark_map_with_ids(&[(4, [10.5, 5.0])]))
        .expect("valid");
    planner
        .on_landmarks(&landmark_map_with_ids(&[(4, [10.9, 5.0])]))
        .expect("valid");
    assert!((sorted_waypoints(&planner)[0][0] - 10.12).abs() < 1e-9);
}

#[test]
fn a_young_landmark_carries_nothing() {
    let mut planner = anchoring_planner(0.2);
    // Promoted a moment ago (updates below landmark_snap_min_updates): it may still be a
    // rock or jump to its link; detections near it are not tied to it.
    let young = |p: [f64; 2]| {
        let mut m = landmark_map_with_ids(&[(9, p)]);
        m.landmarks[0].updates = 1;
        m
    };
    planner.on_landmarks(&young([10.0, 5.0])).expect("valid");
    feed(&mut planner, &[[10.02, 5.0, SEABED_Z]; 8], 0);
    planner.on_landmarks(&young([10.2, 5.0])).expect("valid");
    assert!((sorted_waypoints(&planner)[0][0] - 10.02).abs() < 1e-9);
}

#[test]
fn free_detections_move_with_the_whole_map_and_not_with_one_landmark() {
    // Young landmarks (no anchors) at three links; the detections of a fourth link, 1.2 m on,
    // are anchored to nothing.
    let young = |ps: &[[f64; 2]]| {
        let ids: Vec<(u32, [f64; 2])> =
            ps.iter().enumerate().map(|(k, &p)| (k as u32, p)).collect();
        let mut m = landmark_map_with_ids(&ids);
        for l in m.landmarks.iter_mut().take(ps.len()) {
            l.updates = 1;
        }
        m
    };
    let run = |min: u32, maps: &[Vec<[f64; 2]>]| {
        let mut planner = Planner::new(PlannerConfig {
            landmark_snap_m: 0.0,
            map_shift_min_landmarks: min,
            ..PlannerConfig::default()
        })
        .expect("config");
        planner.on_landmarks(&young(&maps[0])).expect("valid");
        feed(&mut planner, &[[11.44, 5.0, SEABED_Z]; 8], 0);
        for m in &maps[1..] {
            planner.on_landmarks(&young(m)).expect("valid");
        }
        sorted_waypoints(&planner)
    };
    let first = vec![[10.0, 5.0], [10.48, 5.0], [10.96, 5.0]];
    // A learnt DVL bias moves the map by (-0.3, +0.4) m in two steps; one landmark also
    // moves by itself (its own first updates): the median move is the map's.
    let half = vec![[9.85, 5.2], [10.33, 5.2], [11.31, 5.0]];
    let moved = vec![[9.7, 5.4], [10.18, 5.4], [11.46, 5.0]];
    let w = run(3, &[first.clone(), half.clone(), moved.clone()]);
    assert_eq!(w.len(), 1, "{w:?}");
    assert!(
        (w[0][0] - 11.14).abs() < 1e-9 && (w[0][1] - 5.4).abs() < 1e-9,
        "{w:?}"
    );
    // Off: the detections stay where they were placed.
    let off = run(0, &[first.clone(), half, moved]);
    assert!(
        (off[0][0] - 11.44).abs() < 1e-9 && (off[0][1] - 5.0).abs() < 1e-9,
        "{off:?}"
    );
    // One landmark moving alone is no move of the map.
    let alone = run(
        3,
        &[first.clone(), vec![[10.0, 5.0], [10.48, 5.0], [11.5, 5.3]]],
    );
    assert!((alone[0][0] - 11.44).abs() < 1e-9 && (alone[0][1] - 5.0).abs() < 1e-9);
    // Fewer landmarks in both maps than map_shift_min_landmarks: no move either.
    let two = run(3, &[first[..2].to_vec(), vec![[9.7, 5.4], [10.18, 5.4]]]);
    assert!((two[0][0] - 11.44).abs() < 1e-9, "{two:?}");
    // The whole map: landmarks 2.5 m away move it too.
    let far = vec![[14.0, 5.0], [14.48, 5.0], [14.96, 5.0]];
    let distant = run(3, &[far, vec![[13.7, 5.4], [14.18, 5.4], [14.66, 5.4]]]);
    assert!((distant[0][0] - 11.14).abs() < 1e-9, "{distant:?}");
}

#[test]
fn a_snap_or_anchor_radius_of_half_a_pitch_or_more_is_refused() {
    let snap = Planner::new(PlannerConfig {
        landmark_snap_m: 0.24,
        ..PlannerConfig::default()
    })
    .unwrap_err()
    .to_string();
    assert!(snap.contains("landmark_snap_m"), "{snap}");
    let anchor = Planner::new(PlannerConfig {
        landmark_anchor_m: 0.3,
        ..PlannerConfig::default()
    })
    .unwrap_err()
    .to_string();
    assert!(
        anchor.contains("landmark_anchor_m") && anchor.contains("got 0.3"),
        "{anchor}"
    );
}
