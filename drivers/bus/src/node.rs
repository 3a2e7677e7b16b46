//! [`BusNode`]: one process's presence on the bus (ports, heartbeat, clock).

use std::cell::Cell;
use std::fmt::Debug;
use std::rc::Rc;
use std::sync::atomic::{AtomicBool, AtomicU64, AtomicU8, Ordering};
use std::sync::{Arc, Condvar, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use iceoryx2::config::Config;
use iceoryx2::node::Node;
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher as IoxPublisher;
use iceoryx2::port::subscriber::Subscriber as IoxSubscriber;
use iceoryx2::prelude::*;
use iceoryx2::service::port_factory::event::PortFactory as EventFactory;
use iceoryx2::service::port_factory::publish_subscribe::PortFactory as PubSubFactory;

use crate::error::BusError;
use crate::msg::{put_str, ClockStep, FlsFrameHeader, Heartbeat, NodeState, StepDone, NAME_LEN};
use crate::os;
use crate::pubsub::{FlsPublisher, FlsSubscriber, Message, Publisher, Subscriber};
use crate::services::{self, qos, Qos};

/// Where a node's time comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ClockSource {
    /// Simulated time from the clock owner (see the crate README): deterministic.
    Lockstep,
    /// Wall time: a step every `period`.
    Wall { period: Duration },
}

impl ClockSource {
    /// Nice increment for this clock's CPU-bound worker threads
    /// ([`crate::os::make_background_thread`]): [`crate::os::worker_nice`] in lockstep, where
    /// every step waits for the main threads in turn; 0 on a wall clock (on a vehicle the
    /// workers keep their priority).
    pub fn worker_nice(&self) -> i32 {
        match self {
            ClockSource::Lockstep => crate::os::worker_nice(),
            ClockSource::Wall { .. } => 0,
        }
    }
}

/// How a node joins the bus.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct NodeConfig {
    /// Node (and lockstep participant) name: 1..=32 bytes of `[A-Za-z0-9_.-]`.
    pub name: String,
    /// Run namespace: 1..=32 characters of `[A-Za-z0-9-]`. Nodes in different namespaces never
    /// see each other (separate iceoryx2 file prefix and service names).
    pub namespace: String,
    pub clock: ClockSource,
}

impl NodeConfig {
    pub fn new(name: impl Into<String>, namespace: impl Into<String>, clock: ClockSource) -> Self {
        Self {
            name: name.into(),
            namespace: namespace.into(),
            clock,
        }
    }

    /// A lockstep participant.
    pub fn lockstep(name: impl Into<String>, namespace: impl Into<String>) -> Self {
        Self::new(name, namespace, ClockSource::Lockstep)
    }
}

/// One step of a node's loop. In lockstep, `index` counts from 1 and `time_ns = index * dt_ns`
/// (simulated time at the end of the step); on wall time, `time_ns` is wall time (ns since the
/// UNIX epoch) and `index` counts the node's own periods.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Step {
    pub index: u64,
    pub time_ns: u64,
    pub dt_ns: u64,
}

impl Step {
    pub fn time_s(&self) -> f64 {
        self.time_ns as f64 * 1e-9
    }
    pub fn dt_s(&self) -> f64 {
        self.dt_ns as f64 * 1e-9
    }
}

/// Result of [`BusNode::wait_step`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StepWait {
    /// The next step.
    Step(Step),
    /// No step within the timeout.
    Timeout,
    /// Shut down (signal, or the clock owner stopped).
    Shutdown,
}

/// What a node is in its clock: decides the `header.step` its publishers stamp.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Role {
    /// Lockstep participant: outputs of step k are stamped k + 1.
    Participant,
    /// Lockstep clock owner: what it publishes in step k is stamped k.
    Owner,
    /// Wall clock: stamped 0 (consumed at once).
    Wall,
}

/// Counters and state shared between the main thread and the heartbeat thread.
pub(crate) struct Status {
    state: AtomicU8,
    pub(crate) rejected: AtomicU64,
    pub(crate) handled: AtomicU64,
    pub(crate) dropped: AtomicU64,
    last_step: AtomicU64,
    /// Monotonic ms at the last call of the main thread into the bus.
    last_touch_ms: AtomicU64,
    text: Mutex<String>,
    stop: AtomicBool,
    wake: (Mutex<bool>, Condvar),
}

impl Status {
    fn new() -> Self {
        Self {
            state: AtomicU8::new(NodeState::Starting as u8),
            rejected: AtomicU64::new(0),
            handled: AtomicU64::new(0),
            dropped: AtomicU64::new(0),
            last_step: AtomicU64::new(0),
            last_touch_ms: AtomicU64::new(os::monotonic_ns() / 1_000_000),
            text: Mutex::new(String::new()),
            stop: AtomicBool::new(false),
            wake: (Mutex::new(false), Condvar::new()),
        }
    }

    pub(crate) fn touch(&self) {
        self.last_touch_ms
            .store(os::monotonic_ns() / 1_000_000, Ordering::Relaxed);
    }

    pub(crate) fn set_text(&self, text: &str) {
        if let Ok(mut t) = self.text.lock() {
            t.clear();
            t.push_str(text);
        }
    }

    pub(crate) fn set_running_state(&self, last_step: u64) {
        self.last_step.store(last_step, Ordering::Relaxed);
        self.set_state(NodeState::Running);
        self.touch();
    }

    fn set_state(&self, state: NodeState) {
        if self.state.swap(state as u8, Ordering::SeqCst) != state as u8 {
            self.wake_heartbeat();
        }
    }

    fn wake_heartbeat(&self) {
        if let Ok(mut flag) = self.wake.0.lock() {
            *flag = true;
            self.wake.1.notify_all();
        }
    }

    fn heartbeat(&self, name: &str) -> Heartbeat {
        let mut hb = Heartbeat::default();
        put_str(&mut hb.node, name);
        hb.pid = std::process::id();
        hb.state = self.state.load(Ordering::SeqCst);
        hb.rejected_messages = self.rejected.load(Ordering::Relaxed);
        hb.handled_messages = self.handled.load(Ordering::Relaxed);
        hb.dropped_messages = self.dropped.load(Ordering::Relaxed);
        hb.last_step = self.last_step.load(Ordering::Relaxed);
        let now_ms = os::monotonic_ns() / 1_000_000;
        hb.idle_ms = now_ms.saturating_sub(self.last_touch_ms.load(Ordering::Relaxed));
        if let Ok(t) = self.text.lock() {
            put_str(&mut hb.status, &t);
        }
        hb.header.stamp_ns = os::wall_ns();
        hb
    }
}

/// State of a node shared (on its thread) with its ports.
pub(crate) struct Shared {
    pub(crate) role: Cell<Role>,
    pub(crate) status: Arc<Status>,
    pub(crate) node_name: String,
}

/// Prints a warning at most once per interval per call site, with the count of the
/// suppressed ones.
pub(crate) struct RateLimit {
    last: Option<Instant>,
    suppressed: u64,
}

impl RateLimit {
    pub(crate) const fn new() -> Self {
        Self {
            last: None,
            suppressed: 0,
        }
    }

    /// `Some(suppressed_since_last)` when a warning may be printed now.
    pub(crate) fn allow(&mut self) -> Option<u64> {
        let now = Instant::now();
        match self.last {
            Some(t) if now.duration_since(t) < Duration::from_secs(5) => {
                self.suppressed += 1;
                None
            }
            _ => {
                self.last = Some(now);
                let s = self.suppressed;
                self.suppressed = 0;
                Some(s)
            }
        }
    }
}

/// The heartbeat thread: its own iceoryx2 node and publisher, 10 Hz and on every state change.
struct HeartbeatThread {
    status: Arc<Status>,
    handle: Option<JoinHandle<()>>,
}

impl HeartbeatThread {
    fn spawn(
        config: Config,
        namespace: &str,
        name: &str,
        status: Arc<Status>,
    ) -> Result<Self, BusError> {
        let (tx, rx) = std::sync::mpsc::channel::<Result<(), BusError>>();
        let service = full_service_name(namespace, services::HEARTBEAT);
        let node_name = format!("{name}.heartbeat");
        let name = name.to_string();
        let st = status.clone();
        let handle = std::thread::Builder::new()
            .name(format!("{name}-heartbeat"))
            .spawn(move || {
                let setup = (|| {
                    let node = create_iox_node(&config, &node_name)?;
                    let factory = open_pubsub::<Heartbeat>(&node, &service, services::HEARTBEAT)?;
                    let publisher = factory.publisher_builder().create().map_err(|e| {
                        BusError::iox(format!("heartbeat publisher on {service}"), e)
                    })?;
                    Ok((node, factory, publisher))
                })();
                let (_node, _factory, publisher) = match setup {
                    Ok(v) => {
                        let _ = tx.send(Ok(()));
                        v
                    }
                    Err(e) => {
                        let _ = tx.send(Err(e));
                        return;
                    }
                };
                let mut seq = 0u64;
                let mut warn = RateLimit::new();
                loop {
                    let stopping = st.stop.load(Ordering::SeqCst);
                    let mut hb = st.heartbeat(&name);
                    if stopping {
                        hb.state = NodeState::Stopping as u8;
                    }
                    hb.header.seq = seq;
                    seq += 1;
                    if let Err(e) = publisher.send_copy(hb) {
                        if let Some(n) = warn.allow() {
                            tracing::warn!("heartbeat of '{name}' not sent: {e:?} ({n} more)");
                        }
                    }
                    if stopping {
                        break;
                    }
                    // Sleep 100 ms or until woken by a state change / stop.
                    let (lock, cv) = &st.wake;
                    if let Ok(mut flag) = lock.lock() {
                        if !*flag {
                            flag = match cv.wait_timeout(flag, Duration::from_millis(100)) {
                                Ok((f, _)) => f,
                                Err(_) => break,
                            };
                        }
                        *flag = false;
                    }
                }
            })
            .map_err(|e| BusError::Io {
                context: "spawning the heartbeat thread".into(),
                error: e,
            })?;
        match rx.recv() {
            Ok(Ok(())) => Ok(Self {
                status,
                handle: Some(handle),
            }),
            Ok(Err(e)) => {
                let _ = handle.join();
                Err(e)
            }
            Err(_) => {
                let _ = handle.join();
                Err(BusError::Usage(
                    "the heartbeat thread ended during setup".into(),
                ))
            }
        }
    }
}

impl Drop for HeartbeatThread {
    fn drop(&mut self) {
        self.status.stop.store(true, Ordering::SeqCst);
        self.status.wake_heartbeat();
        if let Some(h) = self.handle.take() {
            let _ = h.join();
        }
    }
}

/// Ports of a lockstep participant.
struct ParticipantPorts {
    clock_sub: IoxSubscriber<ipc::Service, ClockStep, ()>,
    clock_listener: Listener<ipc::Service>,
    done_pub: IoxPublisher<ipc::Service, StepDone, ()>,
    done_notifier: Notifier<ipc::Service>,
    name: [u8; NAME_LEN],
    done_seq: u64,
}

struct WallClock {
    period: Duration,
    start: Instant,
    index: u64,
}

/// One process's presence on the bus. Ports are not `Send`: keep the node and its ports on
/// the thread that opened it.
pub struct BusNode {
    cfg: NodeConfig,
    iox_config: Config,
    iox: Node<ipc::Service>,
    shared: Rc<Shared>,
    participant: Option<ParticipantPorts>,
    wall: Option<WallClock>,
    ready: bool,
    /// Step handed out by `next_step` and not yet finished.
    current: Option<Step>,
    last_done: u64,
    ended: bool,
    spin: Duration,
    warned_auto_done: bool,
    // Declared last: dropped last, so the final "Stopping" heartbeat goes out after the ports
    // are gone.
    _heartbeat: Option<HeartbeatThread>,
}

impl BusNode {
    /// Joins the bus: validates names, creates the iceoryx2 node (files prefixed by the
    /// namespace, dead nodes of the namespace cleaned), starts the heartbeat thread (state
    /// `Starting`) and installs SIGINT/SIGTERM handlers that end the node's waits.
    pub fn open(cfg: &NodeConfig) -> Result<BusNode, BusError> {
        validate_node_name(&cfg.name)?;
        validate_namespace(&cfg.namespace)?;
        if let ClockSource::Wall { period } = cfg.clock {
            if period.is_zero() {
                return Err(BusError::Usage("wall clock period must be > 0".into()));
            }
        }
        init_iceoryx_logging();
        os::install_signal_handlers();
        let iox_config = iceoryx_config(&cfg.namespace)?;
        install_global_config(&iox_config);
        let iox = create_iox_node(&iox_config, &cfg.name)?;
        let status = Arc::new(Status::new());
        let heartbeat = HeartbeatThread::spawn(
            iox_config.clone(),
            &cfg.namespace,
            &cfg.name,
            status.clone(),
        )?;
        let role = match cfg.clock {
            ClockSource::Lockstep => Role::Participant,
            ClockSource::Wall { .. } => Role::Wall,
        };
        let wall = match cfg.clock {
            ClockSource::Wall { period } => Some(WallClock {
                period,
                start: Instant::now(),
                index: 0,
            }),
            ClockSource::Lockstep => None,
        };
        Ok(BusNode {
            cfg: cfg.clone(),
            iox_config,
            iox,
            shared: Rc::new(Shared {
                role: Cell::new(role),
                status,
                node_name: cfg.name.clone(),
            }),
            participant: None,
            wall,
            ready: false,
            current: None,
            last_done: 0,
            ended: false,
            spin: spin_duration(),
            warned_auto_done: false,
            _heartbeat: Some(heartbeat),
        })
    }

    pub fn config(&self) -> &NodeConfig {
        &self.cfg
    }
    pub fn name(&self) -> &str {
        &self.cfg.name
    }
    pub fn namespace(&self) -> &str {
        &self.cfg.namespace
    }

    /// The full iceoryx2 service name of `service` in this node's namespace.
    pub fn service_name(&self, service: &str) -> String {
        full_service_name(&self.cfg.namespace, service)
    }

    /// The iceoryx2 node, for tools that need raw ports (benchmarks). Its ports follow none of
    /// the conventions of this crate.
    pub fn iceoryx_node(&self) -> &Node<ipc::Service> {
        &self.iox
    }

    /// The iceoryx2 configuration of this namespace.
    pub fn iceoryx_config(&self) -> &Config {
        &self.iox_config
    }

    pub(crate) fn shared(&self) -> &Rc<Shared> {
        &self.shared
    }

    pub(crate) fn iox(&self) -> &Node<ipc::Service> {
        &self.iox
    }

    /// A publisher of `T` on `service` (created with the service's [`qos`]).
    pub fn publisher<T: Message>(&self, service: &str) -> Result<Publisher<T>, BusError> {
        self.shared.status.touch();
        Publisher::create(self, service)
    }

    /// A subscriber of `T` on `service`. Create every subscriber before [`BusNode::ready`]:
    /// only then is nothing lost at start.
    pub fn subscriber<T: Message>(&self, service: &str) -> Result<Subscriber<T>, BusError> {
        self.shared.status.touch();
        if self.ready && self.shared.role.get() != Role::Wall {
            tracing::debug!(
                "subscriber on '{service}' created after ready(): messages sent before it exists are not received"
            );
        }
        Subscriber::create(self, service)
    }

    /// The FLS frame publisher ([`services::FLS`]).
    pub fn fls_publisher(&self) -> Result<FlsPublisher, BusError> {
        self.fls_publisher_on(services::FLS)
    }

    /// The FLS frame subscriber ([`services::FLS`]).
    pub fn fls_subscriber(&self) -> Result<FlsSubscriber, BusError> {
        self.fls_subscriber_on(services::FLS)
    }

    /// An FLS-frame publisher on another service of the same type (e.g. [`services::DIAG_FLS_ECHO`]).
    pub fn fls_publisher_on(&self, service: &str) -> Result<FlsPublisher, BusError> {
        self.shared.status.touch();
        FlsPublisher::create(self, service)
    }

    /// An FLS-frame subscriber on another service of the same type.
    pub fn fls_subscriber_on(&self, service: &str) -> Result<FlsSubscriber, BusError> {
        self.shared.status.touch();
        FlsSubscriber::create(self, service)
    }

    /// Declares that every port of this node exists. A lockstep participant creates its clock
    /// ports here and announces `Ready` in its heartbeat; the clock owner starts stepping only
    /// when every participant is ready, so nothing published in step 1 is lost.
    /// Called implicitly by the first [`BusNode::next_step`].
    pub fn ready(&mut self) -> Result<(), BusError> {
        self.shared.status.touch();
        if self.ready {
            return Ok(());
        }
        if self.shared.role.get() == Role::Participant && self.participant.is_none() {
            self.participant = Some(self.create_participant_ports()?);
        }
        self.ready = true;
        self.shared.status.set_state(NodeState::Ready);
        Ok(())
    }

    fn create_participant_ports(&self) -> Result<ParticipantPorts, BusError> {
        let clock_name = self.service_name(services::CLOCK);
        let clock = open_pubsub::<ClockStep>(&self.iox, &clock_name, services::CLOCK)?;
        let clock_sub = clock
            .subscriber_builder()
            .buffer_size(qos(services::CLOCK).subscriber_buffer)
            .create()
            .map_err(|e| BusError::iox(format!("clock subscriber on {clock_name}"), e))?;
        let clock_ev = open_event(&self.iox, &clock_name)?;
        let clock_listener = clock_ev
            .listener_builder()
            .create()
            .map_err(|e| BusError::iox(format!("clock listener on {clock_name}"), e))?;
        let done_name = self.service_name(services::CLOCK_DONE);
        let done = open_pubsub::<StepDone>(&self.iox, &done_name, services::CLOCK_DONE)?;
        let done_pub = done
            .publisher_builder()
            .create()
            .map_err(|e| BusError::iox(format!("step-done publisher on {done_name}"), e))?;
        let done_ev = open_event(&self.iox, &done_name)?;
        let done_notifier = done_ev
            .notifier_builder()
            .create()
            .map_err(|e| BusError::iox(format!("step-done notifier on {done_name}"), e))?;
        let mut name = [0u8; NAME_LEN];
        put_str(&mut name, &self.cfg.name);
        Ok(ParticipantPorts {
            clock_sub,
            clock_listener,
            done_pub,
            done_notifier,
            name,
            done_seq: 0,
        })
    }

    /// Waits for the next step. Lockstep: blocks until the clock owner publishes step k (the
    /// heartbeat keeps beating meanwhile); wall clock: sleeps until the next period.
    /// `Ok(None)` means shut down (SIGINT/SIGTERM, or the clock owner stopped): end the loop.
    /// A step not finished with [`BusNode::step_done`] is finished here.
    pub fn next_step(&mut self) -> Result<Option<Step>, BusError> {
        loop {
            match self.wait_step(Duration::from_millis(100))? {
                StepWait::Step(s) => return Ok(Some(s)),
                StepWait::Shutdown => return Ok(None),
                StepWait::Timeout => {}
            }
        }
    }

    /// Like [`BusNode::next_step`] but gives up after `timeout` (lockstep; a wall-clock node
    /// waits for its period): for callers that must look at other things while they wait
    /// (the launcher watches its children).
    pub fn wait_step(&mut self, timeout: Duration) -> Result<StepWait, BusError> {
        self.shared.status.touch();
        if !self.ready {
            self.ready()?;
        }
        if let Some(step) = self.current {
            if !self.warned_auto_done {
                tracing::warn!(
                    "node '{}': next_step() without step_done() for step {}; finishing it now",
                    self.cfg.name,
                    step.index
                );
                self.warned_auto_done = true;
            }
            self.step_done(&step)?;
        }
        if self.ended {
            return Ok(StepWait::Shutdown);
        }
        match self.shared.role.get() {
            Role::Owner => Err(BusError::Usage(
                "the clock owner steps with ClockOwner::begin_step/finish_step, not next_step"
                    .into(),
            )),
            Role::Wall => Ok(match self.next_wall_step()? {
                Some(s) => StepWait::Step(s),
                None => StepWait::Shutdown,
            }),
            Role::Participant => self.lockstep_wait(timeout),
        }
    }

    fn next_wall_step(&mut self) -> Result<Option<Step>, BusError> {
        let Some(w) = self.wall.as_mut() else {
            return Err(BusError::Usage("wall clock not configured".into()));
        };
        w.index += 1;
        let mut target = w.start + w.period.mul_f64(w.index as f64);
        let now = Instant::now();
        if now > target + w.period {
            // Fell behind by more than a period: skip ahead instead of bursting.
            let behind = now.duration_since(w.start).as_secs_f64() / w.period.as_secs_f64();
            w.index = behind.floor() as u64 + 1;
            target = w.start + w.period.mul_f64(w.index as f64);
        }
        let period = w.period;
        let index = w.index;
        loop {
            if os::shutdown_requested() {
                self.shared.status.set_state(NodeState::Stopping);
                return Ok(None);
            }
            self.shared.status.touch();
            let now = Instant::now();
            if now >= target {
                break;
            }
            std::thread::sleep((target - now).min(Duration::from_millis(100)));
        }
        let step = Step {
            index,
            time_ns: os::wall_ns(),
            dt_ns: period.as_nanos() as u64,
        };
        self.current = Some(step);
        self.shared.status.set_state(NodeState::Running);
        Ok(Some(step))
    }

    fn lockstep_wait(&mut self, timeout: Duration) -> Result<StepWait, BusError> {
        let spin = self.spin;
        let deadline = Instant::now() + timeout;
        loop {
            if os::shutdown_requested() {
                // Not final: a launcher may clear the flag to run its last step.
                self.shared.status.set_state(NodeState::Stopping);
                return Ok(StepWait::Shutdown);
            }
            self.shared.status.touch();
            let Some(ports) = self.participant.as_ref() else {
                return Err(BusError::Usage("participant ports missing".into()));
            };
            // Drain the clock queue: normally exactly one new step.
            loop {
                let sample = match ports.clock_sub.receive() {
                    Ok(Some(s)) => s,
                    Ok(None) => break,
                    Err(e) => return Err(BusError::iox("receiving the clock", e)),
                };
                let cs = *sample.payload();
                drop(sample);
                if cs.validate_clock().is_err() {
                    self.shared.status.rejected.fetch_add(1, Ordering::Relaxed);
                    continue;
                }
                if cs.shutdown == 1 {
                    tracing::debug!("node '{}': clock owner shut down", self.cfg.name);
                    self.end();
                    return Ok(StepWait::Shutdown);
                }
                if cs.step <= self.last_done {
                    continue; // old or repeated
                }
                if cs.step != self.last_done + 1 && self.last_done != 0 {
                    tracing::warn!(
                        "node '{}': clock jumped from step {} to {}",
                        self.cfg.name,
                        self.last_done,
                        cs.step
                    );
                }
                let step = Step {
                    index: cs.step,
                    time_ns: cs.time_ns,
                    dt_ns: cs.dt_ns,
                };
                self.current = Some(step);
                self.shared.status.set_state(NodeState::Running);
                return Ok(StepWait::Step(step));
            }
            // Nothing yet: spin briefly (cheap when the owner answers fast), then block on the
            // clock event with a timeout (to look at the shutdown flag).
            if !spin.is_zero() {
                let until = Instant::now() + spin;
                let mut seen = false;
                while Instant::now() < until {
                    if matches!(ports.clock_sub.has_samples(), Ok(true)) {
                        seen = true;
                        break;
                    }
                    std::thread::yield_now();
                }
                if seen {
                    continue;
                }
            }
            let now = Instant::now();
            if now >= deadline {
                return Ok(StepWait::Timeout);
            }
            let wait = listener_wait(deadline - now);
            if let Err(e) = ports.clock_listener.timed_wait(|_| {}, wait) {
                tracing::debug!("clock listener wait: {e:?}");
                std::thread::sleep(Duration::from_millis(1));
            }
        }
    }

    /// Finishes `step`: a lockstep participant answers the clock owner (after publishing its
    /// outputs of the step). Wall clock: bookkeeping only.
    pub fn step_done(&mut self, step: &Step) -> Result<(), BusError> {
        self.shared.status.touch();
        match self.current {
            Some(cur) if cur.index == step.index => {}
            Some(cur) => {
                return Err(BusError::Protocol(format!(
                    "step_done({}) but step {} is in progress",
                    step.index, cur.index
                )))
            }
            None if self.shared.role.get() == Role::Owner => return Ok(()),
            None => {
                return Err(BusError::Protocol(format!(
                    "step_done({}) but no step is in progress",
                    step.index
                )))
            }
        }
        self.current = None;
        self.last_done = step.index;
        self.shared
            .status
            .last_step
            .store(step.index, Ordering::Relaxed);
        if let (Role::Participant, Some(ports)) =
            (self.shared.role.get(), self.participant.as_mut())
        {
            let mut done = StepDone {
                step: step.index,
                participant: ports.name,
                ..Default::default()
            };
            done.header.step = step.index;
            done.header.stamp_ns = step.time_ns;
            done.header.seq = ports.done_seq;
            ports.done_seq += 1;
            let n = ports
                .done_pub
                .send_copy(done)
                .map_err(|e| BusError::iox("sending StepDone", e))?;
            if n == 0 {
                tracing::debug!("StepDone {} reached no subscriber", step.index);
            }
            ports
                .done_notifier
                .notify()
                .map_err(|e| BusError::iox("notifying StepDone", e))?;
        }
        Ok(())
    }

    /// Status text for the heartbeat (e.g. the last problem), cut to 128 bytes.
    pub fn set_status(&mut self, text: &str) {
        self.shared.status.set_text(text);
        self.shared.status.touch();
    }

    /// Marks the node as failed in its heartbeat (a launcher reports it).
    pub fn set_failed(&mut self, text: &str) {
        self.shared.status.set_text(text);
        self.shared.status.set_state(NodeState::Failed);
    }

    /// True after the clock owner shut down or a termination signal arrived.
    pub fn is_shut_down(&self) -> bool {
        self.ended || os::shutdown_requested()
    }

    /// Messages rejected by validation, so far.
    pub fn rejected_messages(&self) -> u64 {
        self.shared.status.rejected.load(Ordering::Relaxed)
    }

    /// Messages known lost (sequence gaps, short sends), so far.
    pub fn dropped_messages(&self) -> u64 {
        self.shared.status.dropped.load(Ordering::Relaxed)
    }

    /// Messages handed to this node by its subscribers, so far.
    pub fn handled_messages(&self) -> u64 {
        self.shared.status.handled.load(Ordering::Relaxed)
    }

    fn end(&mut self) {
        self.ended = true;
        self.shared.status.set_state(NodeState::Stopping);
    }

    /// Turns this node into the clock owner (called by `ClockOwner::new`).
    pub(crate) fn become_owner(&mut self) -> Result<(), BusError> {
        if self.shared.role.get() == Role::Wall {
            return Err(BusError::Usage(
                "a clock owner must be a lockstep node (--clock lockstep)".into(),
            ));
        }
        self.shared.role.set(Role::Owner);
        self.participant = None;
        self.ready = true;
        self.shared.status.set_state(NodeState::Ready);
        Ok(())
    }
}

impl Drop for BusNode {
    fn drop(&mut self) {
        self.shared.status.set_state(NodeState::Stopping);
        self.participant = None;
    }
}

impl ClockStep {
    fn validate_clock(&self) -> Result<(), crate::msg::InvalidMessage> {
        use crate::msg::Validate;
        self.validate()
    }
}

// ---------------------------------------------------------------------------------------------
// Names, configuration and port helpers
// ---------------------------------------------------------------------------------------------

/// `catena/<namespace>/<service>`.
pub fn full_service_name(namespace: &str, service: &str) -> String {
    format!("catena/{namespace}/{service}")
}

/// The iceoryx2 file prefix of a namespace: every shared-memory and service file of the run
/// starts with it (`/dev/shm/catena_<ns>_*`, `/tmp/iceoryx2/**/catena_<ns>_*`).
pub fn file_prefix(namespace: &str) -> String {
    format!("catena_{namespace}_")
}

/// Checks a namespace: 1..=32 characters of `[A-Za-z0-9-]` (it becomes part of file names).
pub fn validate_namespace(ns: &str) -> Result<(), BusError> {
    let bad = |reason: &str| BusError::InvalidName {
        what: "namespace",
        value: ns.to_string(),
        reason: reason.to_string(),
    };
    if ns.is_empty() || ns.len() > 32 {
        return Err(bad("must have 1 to 32 characters"));
    }
    if !ns.chars().all(|c| c.is_ascii_alphanumeric() || c == '-') {
        return Err(bad("only letters, digits and '-' are allowed"));
    }
    Ok(())
}

/// Checks a node name: 1..=32 bytes of `[A-Za-z0-9_.-]`.
pub fn validate_node_name(name: &str) -> Result<(), BusError> {
    let bad = |reason: &str| BusError::InvalidName {
        what: "node name",
        value: name.to_string(),
        reason: reason.to_string(),
    };
    if name.is_empty() || name.len() > NAME_LEN {
        return Err(bad("must have 1 to 32 characters"));
    }
    if !name
        .chars()
        .all(|c| c.is_ascii_alphanumeric() || matches!(c, '-' | '_' | '.'))
    {
        return Err(bad("only letters, digits, '-', '_' and '.' are allowed"));
    }
    Ok(())
}

/// The iceoryx2 configuration of a namespace (its own file prefix; defaults otherwise).
pub fn iceoryx_config(namespace: &str) -> Result<Config, BusError> {
    validate_namespace(namespace)?;
    let mut config = Config::default();
    let prefix = file_prefix(namespace);
    config.global.prefix = FileName::new(prefix.as_bytes()).map_err(|e| BusError::InvalidName {
        what: "namespace",
        value: namespace.to_string(),
        reason: format!("not usable as a file prefix: {e:?}"),
    })?;
    Ok(config)
}

/// Makes `config` (a namespace's, see [`iceoryx_config`]) iceoryx2's process-wide global
/// configuration, once per process; later calls do nothing.
///
/// iceoryx2 falls back on its global configuration when it cleans up a dead node whose details
/// are already gone, which happens when a peer's node is stopping in the same instant (its
/// details are removed before its monitor). Left unset, the global configuration is looked up in
/// config files and, none being there, loaded with defaults and a `WARN No config file was
/// loaded` line; the defaults also carry iceoryx2's own file prefix, not the namespace's, so
/// such a cleanup looked in the wrong place. iceoryx2 0.10 sets its global configuration only
/// from a file: the namespace's prefix is written to a private temporary file, loaded and the
/// file removed. On any failure the global configuration stays unset (iceoryx2's own lookup, as
/// before) and the reason is logged at debug level.
fn install_global_config(config: &Config) {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        if let Err(reason) = write_and_load_global_config(config) {
            tracing::debug!("iceoryx2 global config not set from the namespace: {reason}");
        }
    });
}

/// The TOML of `config`'s settings that differ from iceoryx2's defaults (every section of an
/// iceoryx2 config file defaults field by field).
fn global_config_toml(config: &Config) -> String {
    let prefix = String::from_utf8_lossy(config.global.prefix.as_bytes()).into_owned();
    format!("[global]\nprefix = \"{prefix}\"\n")
}

/// Writes [`global_config_toml`] of `config` to a new private file in the temporary directory
/// and returns its path (the caller removes it).
fn write_global_config_file(config: &Config) -> Result<std::path::PathBuf, String> {
    use std::io::Write;
    let nanos = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.subsec_nanos())
        .unwrap_or(0);
    let path = std::env::temp_dir().join(format!(
        "catena-iceoryx2-{}-{nanos}.toml",
        std::process::id()
    ));
    let written = (|| {
        let mut f = std::fs::OpenOptions::new()
            .write(true)
            .create_new(true)
            .open(&path)?;
        f.write_all(global_config_toml(config).as_bytes())?;
        f.sync_all()
    })();
    match written {
        Ok(()) => Ok(path),
        Err(e) => {
            let _ = std::fs::remove_file(&path);
            Err(format!("writing {}: {e}", path.display()))
        }
    }
}

fn iceoryx_file_path(path: &std::path::Path) -> Result<FilePath, String> {
    FilePath::new(path.as_os_str().as_encoded_bytes())
        .map_err(|e| format!("{} as an iceoryx2 file path: {e:?}", path.display()))
}

fn write_and_load_global_config(config: &Config) -> Result<(), String> {
    let path = write_global_config_file(config)?;
    let loaded = iceoryx_file_path(&path).and_then(|file| {
        Config::setup_global_config_from_file(&file)
            .map(|_| ())
            .map_err(|e| format!("loading {}: {e:?}", path.display()))
    });
    let _ = std::fs::remove_file(&path);
    loaded
}

fn init_iceoryx_logging() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| set_log_level_from_env_or(LogLevel::Warn));
}

/// Spin time before blocking in lockstep waits (env `CATENA_BUS_SPIN_US`, default 0: block at
/// once). A 20 us spin (yielding the CPU between polls) halves the per-step overhead of an idle
/// 5-process lockstep (the bus bench), but in a mission the processes have work for both cores
/// and the spinning takes CPU from it: the horizontal main job ran 12 % faster without it (six
/// runs each, bus README).
pub(crate) fn spin_duration() -> Duration {
    let us = std::env::var("CATENA_BUS_SPIN_US")
        .ok()
        .and_then(|v| v.trim().parse::<u64>().ok())
        .unwrap_or(DEFAULT_SPIN_US);
    Duration::from_micros(us.min(10_000))
}

const DEFAULT_SPIN_US: u64 = 0;

/// How long a lockstep participant blocks on the clock event with `remaining` left before its
/// deadline: at most 100 ms (to look at the shutdown flag), at least 1 ms. iceoryx2 0.10's
/// `Listener::timed_wait` on the unix-datagram event sets the wait as `SO_RCVTIMEO`, whose
/// microseconds truncate a wait under 1 us to 0, and a zero receive timeout blocks for ever:
/// a navigator caught with a few hundred nanoseconds left hung through its SIGTERM (CI,
/// `nodes_stopped_together_print_no_warnings`, 2026-12-24).
fn listener_wait(remaining: Duration) -> Duration {
    remaining.clamp(Duration::from_millis(1), Duration::from_millis(100))
}

pub(crate) fn create_iox_node(config: &Config, name: &str) -> Result<Node<ipc::Service>, BusError> {
    let node_name = NodeName::new(name).map_err(|e| BusError::InvalidName {
        what: "node name",
        value: name.to_string(),
        reason: format!("{e:?}"),
    })?;
    NodeBuilder::new()
        .name(&node_name)
        .config(config)
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<ipc::Service>()
        .map_err(|e| BusError::iox(format!("creating iceoryx2 node '{name}'"), e))
}

pub(crate) fn service_name(full: &str) -> Result<ServiceName, BusError> {
    ServiceName::new(full).map_err(|e| BusError::InvalidName {
        what: "service name",
        value: full.to_string(),
        reason: format!("{e:?}"),
    })
}

fn apply_qos<P, H>(
    b: iceoryx2::service::builder::publish_subscribe::Builder<P, H, ipc::Service>,
    q: Qos,
) -> iceoryx2::service::builder::publish_subscribe::Builder<P, H, ipc::Service>
where
    P: Debug + ?Sized + ZeroCopySend + iceoryx2::prelude::IceoryxSend,
    H: Debug + ZeroCopySend,
{
    b.enable_safe_overflow(true)
        .subscriber_max_buffer_size(q.subscriber_buffer)
        .subscriber_max_borrowed_samples(q.max_borrowed)
        .max_publishers(q.max_publishers)
        .max_subscribers(q.max_subscribers)
        .max_nodes(q.max_nodes)
        .history_size(0)
}

/// Opens (or creates) a fixed-size publish-subscribe service with the QoS of `service`.
pub(crate) fn open_pubsub<T: Debug + ZeroCopySend>(
    node: &Node<ipc::Service>,
    full: &str,
    service: &str,
) -> Result<PubSubFactory<ipc::Service, T, ()>, BusError> {
    let name = service_name(full)?;
    apply_qos(
        node.service_builder(&name).publish_subscribe::<T>(),
        qos(service),
    )
    .open_or_create()
    .map_err(|e| BusError::iox(format!("opening service {full}"), e))
}

/// Opens (or creates) an FLS-frame service: `[u8]` samples after a [`FlsFrameHeader`].
pub(crate) fn open_fls(
    node: &Node<ipc::Service>,
    full: &str,
    service: &str,
) -> Result<PubSubFactory<ipc::Service, [u8], FlsFrameHeader>, BusError> {
    let name = service_name(full)?;
    apply_qos(
        node.service_builder(&name)
            .publish_subscribe::<[u8]>()
            .user_header::<FlsFrameHeader>(),
        qos(service),
    )
    .open_or_create()
    .map_err(|e| BusError::iox(format!("opening service {full}"), e))
}

/// Opens (or creates) the event service that goes with a publish-subscribe service.
pub(crate) fn open_event(
    node: &Node<ipc::Service>,
    full: &str,
) -> Result<EventFactory<ipc::Service>, BusError> {
    let name = service_name(full)?;
    node.service_builder(&name)
        .event()
        .max_listeners(64)
        .max_notifiers(64)
        .max_nodes(128)
        .open_or_create()
        .map_err(|e| BusError::iox(format!("opening event service {full}"), e))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_clock_wait_is_never_under_a_millisecond_nor_over_100() {
        for (left, want) in [
            (Duration::ZERO, Duration::from_millis(1)),
            (Duration::from_nanos(300), Duration::from_millis(1)),
            (Duration::from_micros(999), Duration::from_millis(1)),
            (Duration::from_millis(40), Duration::from_millis(40)),
            (Duration::from_secs(5), Duration::from_millis(100)),
        ] {
            assert_eq!(listener_wait(left), want, "{left:?} left");
        }
    }

    #[test]
    fn names_are_checked() {
        assert!(validate_namespace("run-12ab").is_ok());
        assert!(validate_namespace("").is_err());
        assert!(validate_namespace("a_b").is_err());
        assert!(validate_namespace(&"x".repeat(33)).is_err());
        assert!(validate_node_name("fls-echo").is_ok());
        assert!(validate_node_name("a b").is_err());
        assert_eq!(file_prefix("ns1"), "catena_ns1_");
        assert_eq!(
            full_service_name("ns1", "nav/state"),
            "catena/ns1/nav/state"
        );
    }

    #[test]
    fn the_global_config_file_holds_the_namespace_prefix_and_iceoryx2_defaults_otherwise() {
        let config = iceoryx_config("gcfg-1").expect("valid namespace");
        let path = write_global_config_file(&config).expect("temp file");
        let loaded = iceoryx_file_path(&path).map(|file| Config::from_file(&file));
        let _ = std::fs::remove_file(&path);
        let loaded = loaded.expect("path").expect("iceoryx2 reads the file");
        assert_eq!(loaded.global.prefix.as_bytes(), b"catena_gcfg-1_");
        assert_eq!(loaded, config);
        assert_ne!(loaded, Config::default());
    }

    #[test]
    fn rate_limit_lets_the_first_through() {
        let mut r = RateLimit::new();
        assert_eq!(r.allow(), Some(0));
        assert_eq!(r.allow(), None);
        assert_eq!(r.allow(), None);
    }
}
