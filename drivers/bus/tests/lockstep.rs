//! In-process tests of the runtime: nodes on separate threads (each its own iceoryx2 node),
//! a namespace per test.

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::thread;
use std::time::{Duration, Instant};

use catena_bus::cleanup::{clean_namespace, namespace_files};
use catena_bus::diag::{fill_fls_pattern, fls_pattern_header};
use catena_bus::msg::{Depth, NavState};
use catena_bus::{
    read_log_info, services, BusNode, ClockOwner, ClockSource, NodeConfig, Recorder,
    RecorderOptions,
};

fn ns(tag: &str) -> String {
    format!("t{}-{tag}", std::process::id())
}

/// Removes the namespace's files when the test ends (declare it before the nodes).
struct NsGuard(String);

impl Drop for NsGuard {
    fn drop(&mut self) {
        let _ = clean_namespace(&self.0);
    }
}

fn temp_dir(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("catena-bus-test-{}-{tag}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Owner publishes depth = k in step k and reads the participant's nav; the participant
/// reads depth and answers nav.x = depth it saw. Checks the step semantics of the brief.
#[test]
fn lockstep_messages_are_consumed_in_the_documented_step() {
    let ns = ns("lock");
    let _guard = NsGuard(ns.clone());
    let steps = 30u64;
    let ns2 = ns.clone();
    let participant = thread::spawn(move || {
        let mut node = BusNode::open(&NodeConfig::lockstep("p", &ns2)).unwrap();
        let mut depth = node.subscriber::<Depth>(services::DEPTH).unwrap();
        let mut nav = node.publisher::<NavState>(services::NAV).unwrap();
        node.ready().unwrap();
        let mut seen = Vec::new();
        while let Some(step) = node.next_step().unwrap() {
            let d = depth.take(&step);
            assert_eq!(d.len(), 1, "exactly one depth in step {}", step.index);
            assert_eq!(d[0].header.step, step.index);
            assert_eq!(d[0].depth_m, step.index as f64);
            seen.push(step.index);
            let out = NavState {
                position_ned_m: [d[0].depth_m, 0.0, 0.0],
                ..Default::default()
            };
            nav.publish(&step, &out).unwrap();
            node.step_done(&step).unwrap();
        }
        seen
    });
    let mut node = BusNode::open(&NodeConfig::lockstep("owner", &ns)).unwrap();
    let mut depth = node.publisher::<Depth>(services::DEPTH).unwrap();
    let mut nav = node.subscriber::<NavState>(services::NAV).unwrap();
    let mut owner = ClockOwner::new(
        &mut node,
        &["p".to_string()],
        Duration::from_millis(10),
        false,
    )
    .unwrap();
    for k in 1..=steps {
        let step = owner.begin_step();
        assert_eq!(step.index, k);
        assert_eq!(step.time_ns, k * 10_000_000);
        let n = nav.take(&step);
        if k == 1 {
            assert!(n.is_empty());
        } else {
            // The participant's answer to step k-1, stamped k.
            assert_eq!(n.len(), 1, "step {k}");
            assert_eq!(n[0].header.step, k);
            assert_eq!(n[0].position_ned_m[0], (k - 1) as f64);
            assert_eq!(n[0].header.seq, k - 2);
        }
        depth
            .publish(
                &step,
                &Depth {
                    depth_m: k as f64,
                    ..Default::default()
                },
            )
            .unwrap();
        owner.finish_step(&step).unwrap();
    }
    owner.shutdown().unwrap();
    let seen = participant.join().unwrap();
    assert_eq!(seen, (1..=steps).collect::<Vec<_>>());
    assert_eq!(node.dropped_messages(), 0);
    drop((depth, nav, owner, node));
    let r = clean_namespace(&ns).unwrap();
    assert_eq!(r.alive_nodes, 0);
    assert!(
        namespace_files(&ns).is_empty(),
        "{:?}",
        namespace_files(&ns)
    );
}

#[test]
fn invalid_messages_are_dropped_and_counted() {
    let ns = ns("invalid");
    let _guard = NsGuard(ns.clone());
    let mut pubnode = BusNode::open(&NodeConfig::new(
        "talker",
        &ns,
        ClockSource::Wall {
            period: Duration::from_millis(1),
        },
    ))
    .unwrap();
    let mut subnode = BusNode::open(&NodeConfig::new(
        "listener",
        &ns,
        ClockSource::Wall {
            period: Duration::from_millis(1),
        },
    ))
    .unwrap();
    let mut sub = subnode.subscriber::<Depth>(services::DEPTH).unwrap();
    let mut publ = pubnode.publisher::<Depth>(services::DEPTH).unwrap();
    let step = pubnode.next_step().unwrap().unwrap();
    for v in [1.0, f64::NAN, 2.0, f64::INFINITY, 3.0] {
        publ.publish(
            &step,
            &Depth {
                depth_m: v,
                ..Default::default()
            },
        )
        .unwrap();
    }
    let sstep = subnode.next_step().unwrap().unwrap();
    let got: Vec<f64> = sub.take(&sstep).iter().map(|d| d.depth_m).collect();
    assert_eq!(got, vec![1.0, 2.0, 3.0]);
    assert_eq!(subnode.rejected_messages(), 2);
    assert_eq!(subnode.dropped_messages(), 0);
    // latest() keeps the newest between calls.
    assert_eq!(sub.latest(&sstep).map(|d| d.depth_m), Some(3.0));
}

#[test]
fn fls_frames_arrive_intact_including_larger_than_the_initial_segment() {
    let ns = ns("fls");
    let _guard = NsGuard(ns.clone());
    let wall = ClockSource::Wall {
        period: Duration::from_millis(1),
    };
    let mut a = BusNode::open(&NodeConfig::new("a", &ns, wall)).unwrap();
    let mut b = BusNode::open(&NodeConfig::new("b", &ns, wall)).unwrap();
    let mut sub = b.fls_subscriber().unwrap();
    let mut publ = a.fls_publisher().unwrap();
    let step = a.next_step().unwrap().unwrap();
    let sizes = [(128u32, 2000u32), (64, 500), (128, 4000)];
    for (i, (beams, samples)) in sizes.iter().enumerate() {
        let h = fls_pattern_header(i as u64, *beams, *samples);
        publ.publish_in_place(&step, &h, |buf| fill_fls_pattern(7, i as u64, buf))
            .unwrap();
    }
    // A frame whose slice does not match its header is rejected at the receiver.
    let bad = fls_pattern_header(9, 128, 100);
    publ.publish(&step, &bad, &[0u8; 10]).unwrap();
    let bstep = b.next_step().unwrap().unwrap();
    let frames = sub.take(&bstep);
    assert_eq!(frames.len(), 3);
    for (i, f) in frames.iter().enumerate() {
        let (beams, samples) = sizes[i];
        assert_eq!(f.header.num_beams, beams);
        assert_eq!(f.header.num_samples, samples);
        let mut expect = vec![0u8; (beams * samples) as usize];
        fill_fls_pattern(7, i as u64, &mut expect);
        assert!(f.samples == expect, "frame {i} differs");
    }
    assert_eq!(b.rejected_messages(), 1);
}

/// Records a lockstep run of an owner that publishes depth, nav and FLS frames.
fn record_run(tag: &str, seed: u64, steps: u64) -> (PathBuf, String) {
    let ns = ns(tag);
    let _guard = NsGuard(ns.clone());
    let dir = temp_dir(tag);
    let path = dir.join("log.mcap");
    let ns2 = ns.clone();
    let path2 = path.clone();
    let recorder = thread::spawn(move || {
        let mut node = BusNode::open(&NodeConfig::lockstep("rec", &ns2)).unwrap();
        let meta: BTreeMap<String, String> = [("seed".to_string(), seed.to_string())].into();
        let mut rec = Recorder::create(&node, &path2, RecorderOptions::default(), &meta).unwrap();
        node.ready().unwrap();
        while let Some(step) = node.next_step().unwrap() {
            rec.record(&step).unwrap();
            node.step_done(&step).unwrap();
        }
        rec.finish().unwrap()
    });
    let mut node = BusNode::open(&NodeConfig::lockstep("owner", &ns)).unwrap();
    let mut depth = node.publisher::<Depth>(services::DEPTH).unwrap();
    let mut nav = node.publisher::<NavState>(services::NAV).unwrap();
    let mut fls = node.fls_publisher().unwrap();
    let mut owner = ClockOwner::new(
        &mut node,
        &["rec".to_string()],
        Duration::from_millis(10),
        false,
    )
    .unwrap();
    for _ in 0..steps {
        let step = owner.begin_step();
        let k = step.index;
        depth
            .publish(
                &step,
                &Depth {
                    depth_m: seed as f64 + k as f64 * 0.5,
                    ..Default::default()
                },
            )
            .unwrap();
        nav.publish(
            &step,
            &NavState {
                position_ned_m: [k as f64, 0.0, 1.0],
                ..Default::default()
            },
        )
        .unwrap();
        if k.is_multiple_of(5) {
            let h = fls_pattern_header(k / 5, 128, 500);
            fls.publish_in_place(&step, &h, |b| fill_fls_pattern(seed, k / 5, b))
                .unwrap();
        }
        owner.finish_step(&step).unwrap();
    }
    owner.shutdown().unwrap();
    let summary = recorder.join().unwrap();
    assert_eq!(summary.steps, steps);
    (path, ns)
}

#[test]
fn recorded_logs_are_deterministic_and_readable_when_cut() {
    let steps = 200;
    let (a, ns_a) = record_run("reca", 3, steps);
    let (b, _) = record_run("recb", 3, steps);
    let bytes_a = std::fs::read(&a).unwrap();
    let bytes_b = std::fs::read(&b).unwrap();
    assert!(bytes_a == bytes_b, "two runs with one seed differ");
    let (c, _) = record_run("recc", 4, steps);
    assert!(
        std::fs::read(&c).unwrap() != bytes_a,
        "another seed, same log"
    );

    let info = read_log_info(&a).unwrap();
    assert!(info.complete, "{:?}", info.problem);
    let count = |t: &str| {
        info.topics
            .iter()
            .find(|x| x.topic == t)
            .map(|x| x.messages)
            .unwrap_or(0)
    };
    assert_eq!(count("sensors/depth"), steps);
    assert_eq!(count("nav/state"), steps);
    assert_eq!(count("nav/state/pose"), steps);
    assert_eq!(count("clock/step"), steps);
    assert_eq!(count("sensors/fls"), steps / 5);
    assert_eq!(count("sensors/fls/image"), steps / 5);
    assert_eq!(info.start_ns, Some(10_000_000));
    assert_eq!(info.end_ns, Some(steps * 10_000_000));
    assert_eq!(info.metadata["catena"]["seed"], "3");
    let schema = |t: &str| {
        info.topics
            .iter()
            .find(|x| x.topic == t)
            .map(|x| x.schema.clone())
    };
    assert_eq!(
        schema("sensors/fls/image").as_deref(),
        Some("foxglove.RawImage")
    );
    assert_eq!(
        schema("nav/state/pose").as_deref(),
        Some("foxglove.PoseInFrame")
    );
    assert_eq!(schema("tf").as_deref(), Some("foxglove.FrameTransform"));

    // Cut the file in the middle: still readable, fewer messages, a problem reported.
    let cut = a.with_file_name("cut.mcap");
    std::fs::write(&cut, &bytes_a[..bytes_a.len() * 2 / 3]).unwrap();
    let part = read_log_info(&cut).unwrap();
    assert!(!part.complete);
    assert!(
        part.problem.as_ref().is_some_and(|p| !p.damaged),
        "{:?}",
        part.problem
    );
    assert!(
        part.messages > 0 && part.messages < info.messages,
        "{}",
        part.messages
    );
    // Bytes changed in the middle: read as far as it is sound, and said to be damaged.
    let mut bad = bytes_a.clone();
    let mid = bad.len() / 2;
    for b in &mut bad[mid..mid + 64] {
        *b ^= 0x5a;
    }
    std::fs::write(&cut, &bad).unwrap();
    let part = read_log_info(&cut).unwrap();
    let p = part.problem.expect("a damaged log has a problem");
    assert!(
        p.damaged && p.message.contains("damaged before byte"),
        "{p}"
    );
    assert!(part.messages < info.messages);
    // Not MCAP at all: an error.
    std::fs::write(&cut, b"hello").unwrap();
    assert!(read_log_info(&cut).is_err());
    assert!(namespace_files(&ns_a).len() <= 1); // at most the global management file
    let _ = clean_namespace(&ns_a);
    assert!(namespace_files(&ns_a).is_empty());
    // Passed: the scratch directories go (a failing run keeps them for inspection).
    for log in [&a, &b, &c] {
        if let Some(dir) = log.parent() {
            let _ = std::fs::remove_dir_all(dir);
        }
    }
}

#[test]
fn wall_clock_steps_follow_the_period() {
    let ns = ns("wall");
    let _guard = NsGuard(ns.clone());
    let mut node = BusNode::open(&NodeConfig::new(
        "w",
        &ns,
        ClockSource::Wall {
            period: Duration::from_millis(20),
        },
    ))
    .unwrap();
    let t0 = Instant::now();
    let mut last = 0;
    for _ in 0..5 {
        let s = node.next_step().unwrap().unwrap();
        assert!(s.index > last);
        last = s.index;
        assert_eq!(s.dt_ns, 20_000_000);
        node.step_done(&s).unwrap();
    }
    let el = t0.elapsed();
    assert!(el >= Duration::from_millis(95), "{el:?}");
}

#[test]
fn a_clock_owner_must_be_lockstep_and_steps_must_match() {
    let ns = ns("usage");
    let _guard = NsGuard(ns.clone());
    let mut wall = BusNode::open(&NodeConfig::new(
        "w",
        &ns,
        ClockSource::Wall {
            period: Duration::from_millis(5),
        },
    ))
    .unwrap();
    assert!(ClockOwner::new(&mut wall, &[], Duration::from_millis(10), false).is_err());
    let mut node = BusNode::open(&NodeConfig::lockstep("o", &ns)).unwrap();
    let mut owner = ClockOwner::new(&mut node, &[], Duration::from_millis(10), false).unwrap();
    let s1 = owner.begin_step();
    let s2 = owner.begin_step();
    assert!(owner.finish_step(&s1).is_err());
    assert!(owner.finish_step(&s2).is_ok());
    assert!(BusNode::open(&NodeConfig::lockstep("bad name", &ns)).is_err());
    assert!(BusNode::open(&NodeConfig::lockstep("x", "bad_ns")).is_err());
}
