//! Issue 3 acceptance: real processes on the bus (`catena node ...`, `catena run ...` with the
//! diagnostic nodes standing in for the simulator).

mod common;

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

use catena_bus::cleanup::namespace_files;
use catena_bus::diag::{fill_fls_pattern, talker_depth_m};
use catena_bus::{services, BusNode, NodeConfig};

fn catena() -> Command {
    Command::new(env!("CARGO_BIN_EXE_catena"))
}

/// A test's scratch directory: removed when the test passes, kept (and named) when it fails.
struct Scratch(PathBuf);

impl std::ops::Deref for Scratch {
    type Target = Path;
    fn deref(&self) -> &Path {
        &self.0
    }
}

impl Drop for Scratch {
    fn drop(&mut self) {
        if std::thread::panicking() {
            eprintln!("kept for inspection: {}", self.0.display());
        } else {
            let _ = std::fs::remove_dir_all(&self.0);
        }
    }
}

fn tmp(tag: &str) -> Scratch {
    let d = std::env::temp_dir().join(format!("catena-bus-it-{}-{tag}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    Scratch(d)
}

fn ns(tag: &str) -> String {
    format!("it{}-{tag}", std::process::id())
}

/// Children killed on drop, so a failing test leaves no processes behind.
struct Kids(Vec<Child>);

impl Drop for Kids {
    fn drop(&mut self) {
        for c in &mut self.0 {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

fn node(name: &str, ns: &str, params: &[&str]) -> Child {
    let mut c = catena();
    c.args(["node", name, "--namespace", ns, "--clock", "lockstep"]);
    for p in params {
        c.args(["--param", p]);
    }
    c.stdin(Stdio::null()).spawn().unwrap()
}

/// `catena run` with the diagnostic nodes.
fn diag_run(out: &Path, namespace: &str, seed: u64, extra: &[&str]) -> Command {
    let mut c = catena();
    c.current_dir(out.parent().unwrap())
        .args([
            "run",
            "diag",
            "--nodes",
            "clock,talker,listener",
            "--clock-owner",
            "clock",
        ])
        .args(["--seed", &seed.to_string(), "--namespace", namespace])
        .arg("--out")
        .arg(out)
        .args(extra)
        .stdin(Stdio::null());
    c
}

fn assert_no_files(namespace: &str) {
    let left = namespace_files(namespace);
    assert!(left.is_empty(), "files of {namespace} left: {left:?}");
}

/// (topic, log_time, json) of every message of an MCAP file.
fn messages(path: &Path) -> Vec<(String, u64, serde_json::Value)> {
    let bytes = std::fs::read(path).unwrap();
    mcap::MessageStream::new(&bytes)
        .unwrap()
        .map(|m| {
            let m = m.unwrap();
            let v = serde_json::from_slice(&m.data).unwrap();
            (m.channel.topic.clone(), m.log_time, v)
        })
        .collect()
}

#[test]
fn a_frame_published_by_one_process_arrives_intact_in_another() {
    let ns = ns("frame");
    // talker -> (this process) and talker -> fls-echo -> (this process).
    let mut kids = Kids(vec![
        node(
            "clock",
            &ns,
            &["participants=talker,fls-echo,test", "dt_s=0.01"],
        ),
        node(
            "talker",
            &ns,
            &["seed=5", "fls_every=2", "beams=128", "samples=2000"],
        ),
        node("fls-echo", &ns, &[]),
    ]);
    let mut bus = BusNode::open(&NodeConfig::lockstep("test", &ns)).unwrap();
    let mut direct = bus.fls_subscriber().unwrap();
    let mut echoed = bus.fls_subscriber_on(services::DIAG_FLS_ECHO).unwrap();
    bus.ready().unwrap();
    let (mut n_direct, mut n_echo) = (0u64, 0u64);
    let mut expect = vec![0u8; 128 * 2000];
    while let Some(step) = bus.next_step().unwrap() {
        for f in direct.take(&step) {
            assert_eq!((f.header.num_beams, f.header.num_samples), (128, 2000));
            fill_fls_pattern(5, f.header.frame_index, &mut expect);
            assert!(
                f.samples == expect,
                "frame {} differs",
                f.header.frame_index
            );
            assert_eq!(f.header.frame_index, n_direct);
            n_direct += 1;
        }
        echoed.visit(&step, |h, s| {
            fill_fls_pattern(5, h.frame_index, &mut expect);
            assert!(
                s == expect.as_slice(),
                "echoed frame {} differs",
                h.frame_index
            );
            n_echo += 1;
        });
        bus.step_done(&step).unwrap();
        if step.index >= 60 {
            break;
        }
    }
    // Frames are published every 2nd step (stamped for the next), echoed one step later.
    assert!(n_direct >= 29, "{n_direct}");
    assert!(n_echo >= 28, "{n_echo}");
    assert_eq!(bus.rejected_messages(), 0);
    assert_eq!(bus.dropped_messages(), 0);
    drop((direct, echoed, bus));
    for c in &kids.0 {
        catena_bus::os::send_signal(c.id(), catena_bus::os::SIGTERM).unwrap();
    }
    for c in &mut kids.0 {
        let st = c.wait().unwrap();
        assert!(st.success(), "a node exited with {st}");
    }
    kids.0.clear();
    let _ = catena_bus::cleanup::clean_namespace(&ns);
    assert_no_files(&ns);
}

#[test]
fn two_runs_started_at_once_do_not_see_each_other() {
    let dir = tmp("iso");
    let (ns_a, ns_b) = (ns("isoa"), ns("isob"));
    let (out_a, out_b) = (dir.join("a"), dir.join("b"));
    let args = ["--set", "duration_s=1.5"];
    // Start both before waiting for either.
    let spawn = |out: &Path, ns: &str, seed: u64| {
        diag_run(out, ns, seed, &args)
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap()
    };
    let ca = spawn(&out_a, &ns_a, 11);
    let cb = spawn(&out_b, &ns_b, 22);
    let a = ca.wait_with_output().unwrap();
    let b = cb.wait_with_output().unwrap();
    for (o, out, seed) in [(&a, &out_a, 11u64), (&b, &out_b, 22u64)] {
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let depths: Vec<(u64, f64)> = messages(&out.join("log.mcap"))
            .into_iter()
            .filter(|(t, ..)| t == "sensors/depth")
            .map(|(_, _, v)| {
                (
                    v["header"]["step"].as_u64().unwrap(),
                    v["depth_m"].as_f64().unwrap(),
                )
            })
            .collect();
        // 150 steps; the talker's output of step k is stamped k + 1 (steps 2..=151, the last
        // recorded after the final hold step).
        assert!(depths.len() >= 149, "{}", depths.len());
        for (i, (step, d)) in depths.iter().enumerate() {
            assert_eq!(*step, i as u64 + 2, "one depth per step, in order");
            let want = talker_depth_m(seed, step - 1);
            assert!(
                (d - want).abs() < 1e-9,
                "depth {d} is not this run's ({want})"
            );
        }
    }
    assert_no_files(&ns_a);
    assert_no_files(&ns_b);
}

/// The PIDs of `parent`'s children whose command line contains `needle`.
fn children_of(parent: u32, needle: &str) -> Vec<u32> {
    let mut v = Vec::new();
    for e in std::fs::read_dir("/proc").unwrap().flatten() {
        let Ok(pid) = e.file_name().to_string_lossy().parse::<u32>() else {
            continue;
        };
        let Ok(stat) = std::fs::read_to_string(format!("/proc/{pid}/stat")) else {
            continue;
        };
        // pid (comm) state ppid ...
        let Some(after) = stat.rsplit_once(')') else {
            continue;
        };
        let ppid: u32 = after
            .1
            .split_whitespace()
            .nth(1)
            .and_then(|s| s.parse().ok())
            .unwrap_or(0);
        let cmd = std::fs::read(format!("/proc/{pid}/cmdline")).unwrap_or_default();
        let cmd = String::from_utf8_lossy(&cmd).replace('\0', " ");
        if ppid == parent && cmd.contains(needle) {
            v.push(pid);
        }
    }
    v
}

fn wait_for<T>(limit: Duration, mut f: impl FnMut() -> Option<T>) -> T {
    let r = wait_for_or(limit, || f().ok_or(()));
    r.unwrap_or_else(|()| panic!("timed out"))
}

/// Polls `f` every 20 ms until it gives `Ok` or `limit` has passed: then its last `Err`.
fn wait_for_or<T, E>(limit: Duration, mut f: impl FnMut() -> Result<T, E>) -> Result<T, E> {
    let t0 = Instant::now();
    loop {
        match f() {
            Ok(v) => return Ok(v),
            Err(e) if t0.elapsed() >= limit => return Err(e),
            Err(_) => std::thread::sleep(Duration::from_millis(20)),
        }
    }
}

/// Waits (up to 5 s) until none of the processes `pids` exists.
fn wait_gone(pids: &[u32]) {
    wait_for(Duration::from_secs(5), || {
        pids.iter()
            .all(|k| !Path::new(&format!("/proc/{k}")).exists())
            .then_some(())
    });
}

/// Waits (up to 20 s) until the run recording `log` has recorded its first steps. A loaded
/// machine can take more than a second to start a run.
fn wait_until_stepping(log: &Path) {
    wait_for(Duration::from_secs(20), || {
        catena_bus::read_log_info(log)
            .ok()
            .filter(|i| {
                i.topics
                    .iter()
                    .any(|t| t.topic == "clock/step" && t.messages > 0)
            })
            .map(|_| ())
    });
}

fn wait_output(mut c: Child, limit: Duration) -> (Output, Duration) {
    let t0 = Instant::now();
    loop {
        if c.try_wait().unwrap().is_some() {
            return (c.wait_with_output().unwrap(), t0.elapsed());
        }
        if t0.elapsed() > limit {
            let _ = c.kill();
            panic!("still running after {limit:?}");
        }
        std::thread::sleep(Duration::from_millis(5));
    }
}

#[test]
fn killing_a_child_fails_the_run_with_process_lost_and_leaves_no_files() {
    let dir = tmp("kill");
    let ns = ns("kill");
    let run = diag_run(
        &dir.join("run"),
        &ns,
        1,
        &["--set", "duration_s=100000", "--realtime"],
    )
    .stdout(Stdio::piped())
    .stderr(Stdio::piped())
    .spawn()
    .unwrap();
    let run_pid = run.id();
    let talker = wait_for(Duration::from_secs(20), || {
        children_of(run_pid, " talker ").first().copied()
    });
    // Let it run a little, then kill the talker hard.
    wait_until_stepping(&dir.join("run").join("log.mcap"));
    assert!(!namespace_files(&ns).is_empty(), "the run has bus files");
    catena_bus::os::send_signal(talker, catena_bus::os::SIGKILL).unwrap();
    let (out, took) = wait_output(run, Duration::from_secs(10));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(stderr.contains("process_lost:talker"), "{stderr}");
    assert!(took < Duration::from_secs(2), "took {took:?}");
    assert!(children_of(run_pid, "catena").is_empty());
    assert_no_files(&ns);
}

#[test]
fn two_lockstep_runs_with_one_seed_record_identical_logs() {
    let dir = tmp("det");
    let args = ["--set", "duration_s=2", "--set", "talker.fls_every=7"];
    let mut logs = Vec::new();
    for (i, seed) in [(0, 3u64), (1, 3), (2, 4)] {
        let out = dir.join(format!("r{i}"));
        let o = diag_run(&out, &ns(&format!("det{i}")), seed, &args)
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        logs.push(std::fs::read(out.join("log.mcap")).unwrap());
    }
    assert!(logs[0].len() > 100_000);
    assert!(logs[0] == logs[1], "same seed, different logs");
    assert!(logs[0] != logs[2], "another seed, same log");

    // `catena log dump` prints exactly the log's messages of the asked topics, in order.
    let log = dir.join("r0").join("log.mcap");
    let all = messages(&log);
    let topic = &all.first().expect("messages").0;
    let o = catena()
        .args(["log", "dump", "--topic", topic.as_str()])
        .arg(&log)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let dumped: Vec<serde_json::Value> = String::from_utf8_lossy(&o.stdout)
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    let expected: Vec<&(String, u64, serde_json::Value)> =
        all.iter().filter(|m| &m.0 == topic).collect();
    assert_eq!(dumped.len(), expected.len(), "topic {topic}");
    for (d, e) in dumped.iter().zip(&expected) {
        assert_eq!(d["topic"], serde_json::json!(topic));
        assert_eq!(d["msg"], e.2);
        assert!((d["t_s"].as_f64().unwrap() - e.1 as f64 * 1e-9).abs() < 1e-9);
    }
    // A prefix pattern and a time window narrow it down; a bad window is an error.
    let o = catena()
        .args(["log", "dump", "-t", "*", "--from-s", "1.0", "--to-s", "1.5"])
        .arg(&log)
        .output()
        .unwrap();
    let n = String::from_utf8_lossy(&o.stdout).lines().count();
    let in_window = all
        .iter()
        .filter(|m| (1.0..=1.5).contains(&(m.1 as f64 * 1e-9)))
        .count();
    assert_eq!(n, in_window);
    let o = catena()
        .args(["log", "dump", "-t", "*", "--from-s", "2", "--to-s", "1"])
        .arg(&log)
        .output()
        .unwrap();
    assert!(!o.status.success());
}

#[test]
fn log_info_reads_a_log_cut_short_by_kill_9_and_the_next_start_cleans_up() {
    let dir = tmp("cut");
    let ns_killed = ns("cut");
    let out = dir.join("run");
    let run = diag_run(
        &out,
        &ns_killed,
        1,
        &["--set", "duration_s=100000", "--set", "talker.fls_every=1"],
    )
    .stdout(Stdio::null())
    .stderr(Stdio::null())
    .spawn()
    .unwrap();
    let log = out.join("log.mcap");
    wait_for(Duration::from_secs(30), || {
        std::fs::metadata(&log)
            .ok()
            .filter(|m| m.len() > 8 << 20)
            .map(|_| ())
    });
    let mut run = run;
    let kids = children_of(run.id(), "catena");
    assert_eq!(kids.len(), 3, "{kids:?}");
    run.kill().unwrap(); // SIGKILL
    run.wait().unwrap();
    // The children stop on their own (parent-death signal).
    wait_gone(&kids);
    let o = catena().args(["log", "info"]).arg(&log).output().unwrap();
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(
        o.status.success(),
        "{}\n{text}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(text.contains("truncated"), "{text}");
    // A topic the log does not have is an error that names the log's topics.
    let o = catena()
        .args(["log", "dump", "-t", "sensors/fl"])
        .arg(&log)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(
        err.contains("no topic 'sensors/fl'") && err.contains("sensors/fls"),
        "{err}"
    );
    let fls_line = text
        .lines()
        .find(|l| l.starts_with("sensors/fls/image"))
        .unwrap_or_else(|| panic!("{text}"));
    let count: u64 = fls_line.split_whitespace().nth(2).unwrap().parse().unwrap();
    assert!(count >= 5, "{fls_line}");

    // The children, stopped by the parent-death signal, removed the dead launcher's files.
    let left = wait_for_or(Duration::from_secs(5), || {
        let left = namespace_files(&ns_killed);
        if left.is_empty() {
            Ok(())
        } else {
            Err(left)
        }
    });
    assert!(left.is_ok(), "files of the killed run left: {left:?}");

    // Now kill a whole run at once (children frozen first, so none can clean up): its files
    // stay until the next start removes them.
    let ns_all = ns("cutall");
    let run = diag_run(
        &dir.join("all"),
        &ns_all,
        1,
        &["--set", "duration_s=100000"],
    )
    .stdout(Stdio::null())
    .stderr(Stdio::null())
    .spawn()
    .unwrap();
    let run_pid = run.id();
    let kids = wait_for(Duration::from_secs(20), || {
        let k = children_of(run_pid, "catena");
        (k.len() == 3).then_some(k)
    });
    // Killed while stepping: a run killed during its start may leave files of a node being
    // created, which a start leaves alone for 1 s (it may be a run starting right now).
    wait_until_stepping(&dir.join("all").join("log.mcap"));
    for k in &kids {
        catena_bus::os::send_signal(*k, catena_bus::os::SIGSTOP).unwrap();
    }
    let mut run = run;
    run.kill().unwrap();
    run.wait().unwrap();
    for k in &kids {
        catena_bus::os::send_signal(*k, catena_bus::os::SIGKILL).unwrap();
    }
    wait_gone(&kids);
    // Its files stay until a start removes them (run alone, this test sees them here; in
    // parallel, another test's run may remove them first).
    let o = diag_run(
        &dir.join("next"),
        &ns("cutnext"),
        1,
        &["--set", "duration_s=0.2"],
    )
    .output()
    .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_no_files(&ns_all);
}

#[test]
fn ctrl_c_holds_the_vehicle_stops_the_children_and_closes_the_log() {
    let dir = tmp("int");
    let ns = ns("int");
    let out = dir.join("run");
    let run = diag_run(&out, &ns, 1, &["--set", "duration_s=100000", "--realtime"])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let run_pid = run.id();
    // Interrupted while stepping (an interrupt during the start has no step to hold in).
    wait_until_stepping(&out.join("log.mcap"));
    catena_bus::os::send_signal(run_pid, catena_bus::os::SIGINT).unwrap();
    let (o, took) = wait_output(run, Duration::from_secs(10));
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(!o.status.success());
    assert!(stdout.contains("failure: interrupted"), "{stdout}");
    assert!(took < Duration::from_secs(3), "took {took:?}");
    assert!(children_of(run_pid, "catena").is_empty());
    assert_no_files(&ns);
    // The log was closed properly and ends with the hold goal.
    let info = catena_bus::read_log_info(&out.join("log.mcap")).unwrap();
    assert!(info.complete, "{:?}", info.problem);
    let msgs = messages(&out.join("log.mcap"));
    let goals: Vec<_> = msgs.iter().filter(|(t, ..)| t == "control/goal").collect();
    assert_eq!(goals.len(), 1);
    assert_eq!(goals[0].2["mode"], serde_json::json!(0), "hold");
    let last_step = msgs
        .iter()
        .filter(|(t, ..)| t == "clock/step")
        .map(|(_, ts, _)| *ts)
        .max()
        .unwrap();
    assert_eq!(
        goals[0].1, last_step,
        "the hold is consumed in the final step"
    );
}

#[test]
fn a_frozen_child_is_lost_when_its_heartbeat_stops() {
    let dir = tmp("stop");
    let ns = ns("stop");
    let run = diag_run(
        &dir.join("run"),
        &ns,
        1,
        &["--set", "duration_s=100000", "--realtime"],
    )
    .stdout(Stdio::piped())
    .stderr(Stdio::piped())
    .spawn()
    .unwrap();
    let run_pid = run.id();
    let listener = wait_for(Duration::from_secs(20), || {
        children_of(run_pid, " listener ").first().copied()
    });
    wait_until_stepping(&dir.join("run").join("log.mcap"));
    // SIGSTOP freezes every thread, the heartbeat thread too: no exit, just silence.
    catena_bus::os::send_signal(listener, catena_bus::os::SIGSTOP).unwrap();
    let (o, took) = wait_output(run, Duration::from_secs(10));
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success());
    assert!(stderr.contains("process_lost:listener"), "{stderr}");
    assert!(stderr.contains("no heartbeat"), "{stderr}");
    // 1 s heartbeat timeout + 1 s grace before SIGKILL of the frozen process.
    assert!(took < Duration::from_secs(4), "took {took:?}");
    assert!(children_of(run_pid, "catena").is_empty());
    assert_no_files(&ns);
}

/// Processes of a namespace stopping together must not trip over each other's shutdown. A node
/// caught between the removal of its details and of its monitor looks dead to a peer's
/// automatic cleanup, which then cleans it with iceoryx2's global configuration; unset, that
/// was loaded with a `WARN No config file was loaded` line (16 such lines in 50 rounds of
/// these six nodes). The bus now sets the namespace's configuration as the global one.
#[test]
fn nodes_stopped_together_print_no_warnings() {
    const NODES: [&str; 6] = [
        "navigator",
        "planner",
        "controller",
        "perception",
        "listener",
        "fls-echo",
    ];
    for round in 0..20 {
        let ns = ns(&format!("stop{round}"));
        let mut kids = Kids(
            NODES
                .iter()
                .map(|name| {
                    catena()
                        .args(["node", name, "--namespace", &ns, "--clock", "lockstep"])
                        .env("RUST_LOG", "warn")
                        .stdin(Stdio::null())
                        .stdout(Stdio::null())
                        .stderr(Stdio::piped())
                        .spawn()
                        .unwrap()
                })
                .collect(),
        );
        // Each process: its bus node and its heartbeat node.
        wait_for(Duration::from_secs(30), || {
            catena_bus::cleanup::alive_nodes(&ns)
                .ok()
                .filter(|&n| n == 2 * NODES.len())
        });
        // Let them connect to each other's ports first: a subscriber connecting to a publisher
        // that is being created is another iceoryx2 warning (of the start, not of the shutdown
        // this test is about).
        std::thread::sleep(Duration::from_millis(500));
        for c in &kids.0 {
            catena_bus::os::send_signal(c.id(), catena_bus::os::SIGTERM).unwrap();
        }
        for (c, name) in kids.0.drain(..).zip(NODES) {
            let out = c.wait_with_output().unwrap();
            common::assert_quiet_success(&out, &format!("round {round}, {name}"));
        }
        assert_no_files(&ns);
    }
}
