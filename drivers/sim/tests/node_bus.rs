//! The simulator node on a real bus: it owns the lockstep clock, consumes thruster setpoints
//! and the navigation estimate of the previous step, publishes every sensor at its rate, the
//! ground truth every step, and writes truth.json.

use catena_bus::msg::{Ahrs, Depth, Dvl, MultibeamScan, NavState, SimTruth, ThrusterSetpoints};
use catena_bus::{services, BusNode, NodeConfig, Params};

#[test]
fn the_sim_node_drives_a_participant_in_lockstep() {
    let ns = format!("simtest-{}", std::process::id());
    let dir = std::env::temp_dir().join(format!("catena-sim-node-{}", std::process::id()));
    let node_ns = ns.clone();
    let out = dir.display().to_string();
    let worker = std::thread::spawn(move || {
        let params = Params::parse([
            "world=tank-horizontal".to_string(),
            "participants=probe".to_string(),
            "duration_s=2".to_string(),
            "seed=3".to_string(),
            format!("out={out}"),
        ])
        .unwrap();
        catena_sim::node::run_node(&NodeConfig::lockstep("sim", node_ns), &params)
    });

    let mut probe = BusNode::open(&NodeConfig::lockstep("probe", ns)).unwrap();
    let mut thr = probe
        .publisher::<ThrusterSetpoints>(services::THRUSTERS)
        .unwrap();
    let mut nav = probe.publisher::<NavState>(services::NAV).unwrap();
    let mut ahrs = probe.subscriber::<Ahrs>(services::AHRS).unwrap();
    let mut dvl = probe.subscriber::<Dvl>(services::DVL).unwrap();
    let mut depth = probe.subscriber::<Depth>(services::DEPTH).unwrap();
    let mut mb = probe
        .subscriber::<MultibeamScan>(services::MULTIBEAM)
        .unwrap();
    let mut truth = probe.subscriber::<SimTruth>(services::SIM_TRUTH).unwrap();
    let mut fls = probe.fls_subscriber().unwrap();
    probe.ready().unwrap();

    let estimate = NavState {
        position_ned_m: [0.5, -0.25, 4.0],
        valid: 1,
        ..Default::default()
    };
    let (mut n_ahrs, mut n_dvl, mut n_depth, mut n_mb, mut n_fls) = (0, 0, 0, 0, 0);
    let mut truths = Vec::new();
    while let Some(step) = probe.next_step().unwrap() {
        n_ahrs += ahrs.take(&step).len();
        n_dvl += dvl.take(&step).len();
        n_depth += depth.take(&step).len();
        n_mb += mb.take(&step).len();
        for f in fls.take(&step) {
            // The first ping (step 1) precedes any estimate; then the estimate, not the truth.
            if f.header.frame_index == 0 {
                assert_eq!(f.header.nav_valid, 0);
            } else {
                assert_eq!(f.header.nav_valid, 1);
                assert_eq!(f.header.nav_position_ned_m, estimate.position_ned_m);
            }
            assert_eq!(f.samples.len(), f.header.payload_len());
            n_fls += 1;
        }
        for t in truth.take(&step) {
            assert_eq!(t.header.step, step.index);
            truths.push(t);
        }
        let sp = ThrusterSetpoints {
            setpoints: [0.6, 0.6, 0.3, 0.3, 0.0],
            ..Default::default()
        };
        thr.publish(&step, &sp).unwrap();
        nav.publish(&step, &estimate).unwrap();
        probe.step_done(&step).unwrap();
    }
    worker.join().unwrap().unwrap();

    assert_eq!(truths.len(), 200, "one truth per step over 2 s");
    assert!((39..=41).contains(&n_ahrs), "AHRS {n_ahrs}");
    assert!((9..=11).contains(&n_dvl) && (9..=11).contains(&n_depth));
    assert!((19..=21).contains(&n_mb), "multibeam {n_mb}");
    assert!((15..=17).contains(&n_fls), "FLS {n_fls}");
    let last = truths.last().unwrap();
    assert!(
        last.velocity_body_m_s[0] > 0.2,
        "the setpoints drove the vehicle: {last:?}"
    );
    let t = catena_sim::truth::GroundTruth::load(&dir.join("truth.json")).unwrap();
    assert_eq!(t.steps, 200);
    assert_eq!(t.links.len(), 13);
    assert_eq!(t.run_seed, 3);
    std::fs::remove_dir_all(&dir).unwrap();
}
