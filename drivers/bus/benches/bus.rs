//! Cross-process bus benchmark (a bench binary; it re-runs itself as the child processes).
//!
//! ```text
//! cargo bench -p catena-bus --bench bus [--profile dev]            # all cases
//! cargo bench -p catena-bus --bench bus -- lockstep                 # only cases containing "lockstep"
//! ```
//! Cases:
//! - `fls_latency`: one 128 x 2000 FLS frame every 2 ms from a child process; latency from
//!   the publish call (frame in a user buffer, copied once into shared memory) to the frame
//!   being in the subscriber's hands (zero-copy view; subscriber busy-polls), p50/p99/max.
//! - `fls_latency_copy`: the same, the subscriber copying each frame out (`take`).
//! - `small_latency`: a `NavState` (~220 B) every 1 ms.
//! - `fls_throughput` / `small_throughput`: the child publishes flat out for 2 s; frames
//!   delivered per second (safe overflow: what a slow reader misses is counted, not queued).
//! - `lockstep_N`: a clock owner (this process) and N participant processes that do nothing
//!   but answer; wall time per step = the lockstep overhead.
//!
//! Speed is measured here, never asserted in tests.

use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use catena_bus::diag::{fill_fls_pattern, fls_pattern_header};
use catena_bus::msg::NavState;
use catena_bus::{os, services, BusNode, ClockOwner, ClockSource, NodeConfig, Step};

const WALL: ClockSource = ClockSource::Wall {
    period: Duration::from_micros(100),
};

fn percentile(sorted: &[u64], p: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let i = ((sorted.len() - 1) as f64 * p).round() as usize;
    sorted[i] as f64 / 1000.0
}

fn report_latency(name: &str, mut lat_ns: Vec<u64>, sent: u64) {
    lat_ns.sort_unstable();
    println!(
        "{name:<18} n={:<6} (sent {sent})  p50 {:>8.1} us  p99 {:>8.1} us  max {:>8.1} us",
        lat_ns.len(),
        percentile(&lat_ns, 0.5),
        percentile(&lat_ns, 0.99),
        percentile(&lat_ns, 1.0),
    );
}

fn spawn_child(args: &[&str]) -> Child {
    let exe = std::env::current_exe().expect("bench executable path");
    let mut c = Command::new(exe);
    c.arg("--child").args(args).stdin(Stdio::null());
    os::configure_child(&mut c);
    c.spawn().expect("spawning a bench child")
}

fn ns(tag: &str) -> String {
    format!("bench{}-{tag}", std::process::id())
}

/// Waits until the publisher side sees `n` subscribers (they exist before the first send).
fn wait_subscribers(count: impl Fn() -> usize, n: usize) {
    let t0 = Instant::now();
    while count() < n {
        assert!(
            t0.elapsed() < Duration::from_secs(20),
            "subscriber never came"
        );
        std::thread::sleep(Duration::from_millis(1));
    }
    std::thread::sleep(Duration::from_millis(100));
}

/// The event service beside a pub/sub service (same settings as the runtime's own).
fn event(
    node: &BusNode,
    service: &str,
) -> iceoryx2::service::port_factory::event::PortFactory<iceoryx2::prelude::ipc::Service> {
    let name = iceoryx2::prelude::ServiceName::new(&node.service_name(service)).unwrap();
    node.iceoryx_node()
        .service_builder(&name)
        .event()
        .max_listeners(64)
        .max_notifiers(64)
        .max_nodes(128)
        .open_or_create()
        .unwrap()
}

// ------------------------------------------------------------------------------------------
// Children
// ------------------------------------------------------------------------------------------

fn child_fls_pub(ns: &str, count: u64, period_us: u64) {
    let node = BusNode::open(&NodeConfig::new("fls-pub", ns, WALL)).unwrap();
    let mut publ = node.fls_publisher().unwrap();
    let notifier = event(&node, services::FLS)
        .notifier_builder()
        .create()
        .unwrap();
    wait_subscribers(|| publ.subscriber_count(), 1);
    let step = Step::default();
    let mut frame = vec![0u8; 128 * 2000];
    let t0 = Instant::now();
    let flat_out = period_us == 0;
    let deadline = t0 + Duration::from_secs(2);
    let mut i = 0u64;
    while flat_out || i < count {
        if flat_out && Instant::now() >= deadline {
            break;
        }
        if !flat_out {
            let target = t0 + Duration::from_micros(period_us * i);
            let now = Instant::now();
            if target > now {
                std::thread::sleep(target - now);
            }
        }
        fill_fls_pattern(1, i, &mut frame[..64]); // a little change per frame
        let mut h = fls_pattern_header(i, 128, 2000);
        h.header.stamp_ns = os::monotonic_ns();
        publ.publish(&step, &h, &frame).unwrap();
        notifier.notify().unwrap();
        i += 1;
    }
    // End marker: frame_index = u64::MAX.
    let mut h = fls_pattern_header(u64::MAX, 128, 2000);
    h.header.stamp_ns = os::monotonic_ns();
    publ.publish(&step, &h, &frame).unwrap();
    notifier.notify().unwrap();
    std::thread::sleep(Duration::from_millis(200));
    drop(node);
}

fn child_small_pub(ns: &str, count: u64, period_us: u64) {
    let node = BusNode::open(&NodeConfig::new("small-pub", ns, WALL)).unwrap();
    let mut publ = node.publisher::<NavState>(services::NAV).unwrap();
    let notifier = event(&node, services::NAV)
        .notifier_builder()
        .create()
        .unwrap();
    wait_subscribers(|| publ.subscriber_count(), 1);
    let step = Step::default();
    let t0 = Instant::now();
    let flat_out = period_us == 0;
    let deadline = t0 + Duration::from_secs(2);
    let mut i = 0u64;
    while flat_out || i < count {
        if flat_out && Instant::now() >= deadline {
            break;
        }
        if !flat_out {
            let target = t0 + Duration::from_micros(period_us * i);
            let now = Instant::now();
            if target > now {
                std::thread::sleep(target - now);
            }
        }
        let mut m = NavState::default();
        m.position_ned_m[0] = i as f64;
        m.header.stamp_ns = os::monotonic_ns();
        publ.publish(&step, &m).unwrap();
        notifier.notify().unwrap();
        i += 1;
    }
    let mut m = NavState::default();
    m.position_ned_m[0] = -1.0;
    m.header.stamp_ns = os::monotonic_ns();
    publ.publish(&step, &m).unwrap();
    notifier.notify().unwrap();
    std::thread::sleep(Duration::from_millis(200));
    drop(node);
}

fn child_participant(ns: &str, name: &str) {
    let mut node = BusNode::open(&NodeConfig::lockstep(name, ns)).unwrap();
    node.ready().unwrap();
    while let Some(step) = node.next_step().unwrap() {
        node.step_done(&step).unwrap();
    }
}

// ------------------------------------------------------------------------------------------
// Cases (parent side)
// ------------------------------------------------------------------------------------------

/// How the subscriber waits: busy polling, or blocking on the event the publisher notifies.
#[derive(Clone, Copy, PartialEq)]
enum Wake {
    Spin,
    Event,
}

fn fls_latency(copy: bool, wake: Wake) {
    let name = match (copy, wake) {
        (false, Wake::Spin) => "fls_latency",
        (true, Wake::Spin) => "fls_latency_copy",
        (false, Wake::Event) => "fls_latency_event",
        (true, Wake::Event) => "fls_latency_copy_ev",
    };
    let ns = ns(&name.replace('_', ""));
    let count = 2000u64;
    let node = BusNode::open(&NodeConfig::new("sub", &ns, WALL)).unwrap();
    let mut sub = node.fls_subscriber().unwrap();
    let listener = event(&node, services::FLS)
        .listener_builder()
        .create()
        .unwrap();
    let mut child = spawn_child(&["fls-pub", &ns, &count.to_string(), "2000"]);
    let step = Step::default();
    let mut lat = Vec::with_capacity(count as usize);
    let mut done = false;
    let mut checksum = 0u64;
    let t0 = Instant::now();
    while !done && t0.elapsed() < Duration::from_secs(60) {
        if wake == Wake::Event {
            let _ = listener.timed_wait(|_| {}, Duration::from_millis(100));
        }
        if copy {
            for f in sub.take(&step) {
                let now = os::monotonic_ns();
                if f.header.frame_index == u64::MAX {
                    done = true;
                } else {
                    lat.push(now.saturating_sub(f.header.header.stamp_ns));
                    checksum += f.samples[f.samples.len() - 1] as u64;
                }
            }
        } else {
            sub.visit(&step, |h, s| {
                let now = os::monotonic_ns();
                if h.frame_index == u64::MAX {
                    done = true;
                } else {
                    lat.push(now.saturating_sub(h.header.stamp_ns));
                    checksum += s[s.len() - 1] as u64;
                }
            });
        }
    }
    let _ = child.wait();
    report_latency(name, lat, count);
    std::hint::black_box(checksum);
}

fn small_latency(wake: Wake) {
    let name = match wake {
        Wake::Spin => "small_latency",
        Wake::Event => "small_latency_event",
    };
    let ns = ns(&name.replace('_', ""));
    let count = 10_000u64;
    let node = BusNode::open(&NodeConfig::new("sub", &ns, WALL)).unwrap();
    let mut sub = node.subscriber::<NavState>(services::NAV).unwrap();
    let listener = event(&node, services::NAV)
        .listener_builder()
        .create()
        .unwrap();
    let mut child = spawn_child(&["small-pub", &ns, &count.to_string(), "1000"]);
    let step = Step::default();
    let mut lat = Vec::with_capacity(count as usize);
    let t0 = Instant::now();
    'outer: while t0.elapsed() < Duration::from_secs(60) {
        if wake == Wake::Event {
            let _ = listener.timed_wait(|_| {}, Duration::from_millis(100));
        }
        for m in sub.take(&step) {
            let now = os::monotonic_ns();
            if m.position_ned_m[0] < 0.0 {
                break 'outer;
            }
            lat.push(now.saturating_sub(m.header.stamp_ns));
        }
    }
    let _ = child.wait();
    report_latency(name, lat, count);
}

fn fls_throughput() {
    let ns = ns("flst");
    let node = BusNode::open(&NodeConfig::new("sub", &ns, WALL)).unwrap();
    let mut sub = node.fls_subscriber().unwrap();
    let mut child = spawn_child(&["fls-pub", &ns, "0", "0"]);
    let step = Step::default();
    let (mut n, mut bytes, mut first, mut last) = (0u64, 0u64, 0u64, 0u64);
    let mut done = false;
    let mut sum = 0u64;
    while !done {
        sub.visit(&step, |h, s| {
            if h.frame_index == u64::MAX {
                done = true;
                return;
            }
            if n == 0 {
                first = os::monotonic_ns();
            }
            last = os::monotonic_ns();
            n += 1;
            bytes += s.len() as u64;
            // Touch the frame in place (first and last byte): transport, not memory bandwidth.
            sum = sum.wrapping_add(s[0] as u64 + s[s.len() - 1] as u64);
        });
    }
    let _ = child.wait();
    std::hint::black_box(sum);
    let secs = (last.saturating_sub(first)) as f64 * 1e-9;
    println!(
        "{:<18} {:.0} frames/s ({:.2} GB/s), {} delivered, {} not delivered (publisher faster than the reader: newest wins)",
        "fls_throughput",
        n as f64 / secs,
        bytes as f64 / secs * 1e-9,
        n,
        node.dropped_messages()
    );
}

fn small_throughput() {
    let ns = ns("smallt");
    let node = BusNode::open(&NodeConfig::new("sub", &ns, WALL)).unwrap();
    let mut sub = node.subscriber::<NavState>(services::NAV).unwrap();
    let mut child = spawn_child(&["small-pub", &ns, "0", "0"]);
    let step = Step::default();
    let (mut n, mut first, mut last) = (0u64, 0u64, 0u64);
    'outer: loop {
        for m in sub.take(&step) {
            if m.position_ned_m[0] < 0.0 {
                break 'outer;
            }
            if n == 0 {
                first = os::monotonic_ns();
            }
            last = os::monotonic_ns();
            n += 1;
        }
    }
    let _ = child.wait();
    let secs = (last.saturating_sub(first)) as f64 * 1e-9;
    println!(
        "{:<18} {:.0} msgs/s, {} delivered, {} not delivered (publisher faster than the reader)",
        "small_throughput",
        n as f64 / secs,
        n,
        node.dropped_messages()
    );
}

fn lockstep(participants: usize, spin_us: u64) {
    let ns = ns(&format!("ls{participants}s{spin_us}"));
    let names: Vec<String> = (0..participants).map(|i| format!("p{i}")).collect();
    // Children inherit the spin setting through the environment.
    std::env::set_var("CATENA_BUS_SPIN_US", spin_us.to_string());
    let mut kids: Vec<Child> = names
        .iter()
        .map(|n| spawn_child(&["participant", &ns, n]))
        .collect();
    let mut node = BusNode::open(&NodeConfig::lockstep("owner", &ns)).unwrap();
    let mut owner = ClockOwner::new(&mut node, &names, Duration::from_millis(10), false).unwrap();
    let warmup = 500u64;
    let steps = 5000u64;
    let mut t0 = Instant::now();
    for k in 0..warmup + steps {
        if k == warmup {
            t0 = Instant::now();
        }
        let s = owner.begin_step();
        owner.finish_step(&s).unwrap();
    }
    let el = t0.elapsed();
    owner.shutdown().unwrap();
    for k in &mut kids {
        let _ = k.wait();
    }
    std::env::remove_var("CATENA_BUS_SPIN_US");
    println!(
        "{:<18} {} processes (owner + {participants}), spin {spin_us:>3} us: {:>6.1} us/step ({:.0} steps/s)",
        format!("lockstep_{participants}"),
        participants + 1,
        el.as_secs_f64() * 1e6 / steps as f64,
        steps as f64 / el.as_secs_f64()
    );
}

/// With `--rt` (or env `CATENA_BENCH_RT=1`, inherited by the children) every bench process
/// runs SCHED_FIFO: on a loaded machine this measures the bus, not the time slices of other
/// work (as a vehicle would run its time-critical processes). Needs the privilege to do so.
fn maybe_realtime() -> bool {
    if std::env::var("CATENA_BENCH_RT").ok().as_deref() != Some("1") {
        return false;
    }
    let param = libc::sched_param { sched_priority: 20 };
    // SAFETY: plain syscall on this process.
    let r = unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) };
    if r != 0 {
        eprintln!(
            "SCHED_FIFO not available: {}",
            std::io::Error::last_os_error()
        );
        return false;
    }
    true
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    if args.iter().any(|a| a == "--rt") {
        std::env::set_var("CATENA_BENCH_RT", "1");
    }
    let rt = maybe_realtime();
    if args.first().map(String::as_str) == Some("--child") {
        let a = |i: usize| args.get(i).map(String::as_str).unwrap_or("");
        let num = |i: usize| a(i).parse::<u64>().unwrap_or(0);
        match a(1) {
            "fls-pub" => child_fls_pub(a(2), num(3), num(4)),
            "small-pub" => child_small_pub(a(2), num(3), num(4)),
            "participant" => child_participant(a(2), a(3)),
            other => eprintln!("unknown bench child '{other}'"),
        }
        return;
    }
    let filter: Vec<&String> = args.iter().filter(|a| !a.starts_with("--")).collect();
    let want = |name: &str| filter.is_empty() || filter.iter().any(|f| name.contains(f.as_str()));
    println!(
        "catena-bus cross-process benchmark ({} CPUs, {})",
        num_cpus(),
        if rt { "SCHED_FIFO" } else { "normal priority" }
    );
    for (copy, wake, name) in [
        (false, Wake::Spin, "fls_latency"),
        (true, Wake::Spin, "fls_latency_copy"),
        (false, Wake::Event, "fls_latency_event"),
        (true, Wake::Event, "fls_latency_copy_ev"),
    ] {
        if want(name) {
            fls_latency(copy, wake);
        }
    }
    for (wake, name) in [
        (Wake::Spin, "small_latency"),
        (Wake::Event, "small_latency_event"),
    ] {
        if want(name) {
            small_latency(wake);
        }
    }
    if want("fls_throughput") {
        fls_throughput();
    }
    if want("small_throughput") {
        small_throughput();
    }
    if want("lockstep") {
        for spin in [0u64, 20, 50] {
            lockstep(4, spin);
            lockstep(5, spin);
        }
    }
    for ns in catena_bus::cleanup::namespaces_present() {
        if ns.starts_with(&format!("bench{}-", std::process::id())) {
            let _ = catena_bus::cleanup::clean_namespace(&ns);
        }
    }
}

fn num_cpus() -> usize {
    std::thread::available_parallelism()
        .map(|n| n.get())
        .unwrap_or(1)
}
