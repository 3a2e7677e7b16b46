//! Typed publishers and subscribers with header stamping, validation and lockstep ordering.

use std::collections::{BTreeMap, VecDeque};
use std::fmt::Debug;
use std::rc::Rc;
use std::sync::atomic::Ordering;

use iceoryx2::port::publisher::Publisher as IoxPublisher;
use iceoryx2::port::subscriber::Subscriber as IoxSubscriber;
use iceoryx2::prelude::*;
use iceoryx2::service::port_factory::publish_subscribe::PortFactory as PubSubFactory;

use crate::error::BusError;
use crate::msg::*;
use crate::node::{open_fls, open_pubsub, BusNode, RateLimit, Role, Shared, Step};
use crate::services::qos;

/// A bus message: fixed-size, `#[repr(C)]`, validated on receipt, starting with a [`Header`].
pub trait Message: Copy + Validate + ZeroCopySend + Debug + 'static {
    fn header(&self) -> &Header;
    fn header_mut(&mut self) -> &mut Header;
}

macro_rules! impl_message {
    ($($t:ty),* $(,)?) => {
        $(impl Message for $t {
            fn header(&self) -> &Header { &self.header }
            fn header_mut(&mut self) -> &mut Header { &mut self.header }
        })*
    };
}

impl_message!(
    ClockStep,
    StepDone,
    Heartbeat,
    Dvl,
    Ahrs,
    Depth,
    NavState,
    LandmarkMap,
    ControllerGoal,
    ControllerStatus,
    ThrusterSetpoints,
    FlsFrameHeader,
    MultibeamScan,
    LinkDetections,
    Waypoints,
    PlannerCommand,
    BlobHypotheses,
    MissionStatus,
    SimTruth,
);

/// Counts the subscribers a send missed (full buffers) and warns, rate limited.
fn count_short_delivery(
    shared: &Shared,
    warn: &mut RateLimit,
    service: &str,
    what: &str,
    delivered: usize,
    expected: usize,
) {
    if delivered < expected {
        shared
            .status
            .dropped
            .fetch_add((expected - delivered) as u64, Ordering::Relaxed);
        if let Some(n) = warn.allow() {
            tracing::warn!(
                "'{}' on '{service}': {what} reached {delivered} of {expected} subscribers ({n} more not shown)",
                shared.node_name
            );
        }
    }
}

/// The `header.step` a message published now by a node in `role` carries.
fn publish_step(role: Role, step: &Step) -> u64 {
    match role {
        Role::Participant => step.index + 1,
        Role::Owner => step.index,
        Role::Wall => 0,
    }
}

/// True when a message stamped `msg_step` may be handed out in `step`.
fn consumable(role: Role, msg_step: u64, step: &Step) -> bool {
    role == Role::Wall || msg_step <= step.index
}

/// Publishes `T` on one service.
pub struct Publisher<T: Message> {
    inner: IoxPublisher<ipc::Service, T, ()>,
    factory: PubSubFactory<ipc::Service, T, ()>,
    shared: Rc<Shared>,
    service: String,
    seq: u64,
    warn_short: RateLimit,
    warn_invalid: RateLimit,
}

impl<T: Message> Publisher<T> {
    pub(crate) fn create(node: &BusNode, service: &str) -> Result<Self, BusError> {
        let full = node.service_name(service);
        let factory = open_pubsub::<T>(node.iox(), &full, service)?;
        let inner = factory
            .publisher_builder()
            .create()
            .map_err(|e| BusError::iox(format!("publisher on {full}"), e))?;
        Ok(Self {
            inner,
            factory,
            shared: node.shared().clone(),
            service: service.to_string(),
            seq: 0,
            warn_short: RateLimit::new(),
            warn_invalid: RateLimit::new(),
        })
    }

    /// Publishes `msg` in `step`: fills `header.step` (lockstep: `k + 1` for a participant,
    /// `k` for the clock owner; 0 on wall time), `header.seq` (per publisher, from 0) and
    /// `header.stamp_ns` (`step.time_ns` when 0). An invalid message is still sent (receivers
    /// reject and count it) with a warning here. Returns an error only if iceoryx2 fails.
    pub fn publish(&mut self, step: &Step, msg: &T) -> Result<(), BusError> {
        self.shared.status.touch();
        let mut m = *msg;
        {
            let h = m.header_mut();
            h.step = publish_step(self.shared.role.get(), step);
            if h.stamp_ns == 0 {
                h.stamp_ns = step.time_ns;
            }
            h.seq = self.seq;
        }
        self.seq += 1;
        if let Err(e) = m.validate() {
            if let Some(n) = self.warn_invalid.allow() {
                tracing::warn!(
                    "'{}' publishes an invalid message on '{}': {e} ({n} more not shown)",
                    self.shared.node_name,
                    self.service
                );
            }
        }
        let sample = self
            .inner
            .loan_uninit()
            .map_err(|e| BusError::iox(format!("loaning a sample on {}", self.service), e))?;
        let delivered = sample
            .write_payload(m)
            .send()
            .map_err(|e| BusError::iox(format!("sending on {}", self.service), e))?;
        self.check_delivery(delivered);
        Ok(())
    }

    fn check_delivery(&mut self, delivered: usize) {
        let expected = self.factory.dynamic_config().number_of_subscribers();
        count_short_delivery(
            &self.shared,
            &mut self.warn_short,
            &self.service,
            "sample",
            delivered,
            expected,
        );
    }

    /// Subscribers currently registered on the service.
    pub fn subscriber_count(&self) -> usize {
        self.factory.dynamic_config().number_of_subscribers()
    }

    pub fn service(&self) -> &str {
        &self.service
    }
}

/// Receive-side bookkeeping shared by both subscriber kinds.
struct Intake {
    shared: Rc<Shared>,
    service: String,
    last_seq: BTreeMap<u128, u64>,
    warn_invalid: RateLimit,
    warn_gap: RateLimit,
    warn_recv: RateLimit,
}

impl Intake {
    fn new(shared: Rc<Shared>, service: &str) -> Self {
        Self {
            shared,
            service: service.to_string(),
            last_seq: BTreeMap::new(),
            warn_invalid: RateLimit::new(),
            warn_gap: RateLimit::new(),
            warn_recv: RateLimit::new(),
        }
    }

    fn reject(&mut self, err: &InvalidMessage) {
        self.shared.status.rejected.fetch_add(1, Ordering::Relaxed);
        let text = format!("rejected on {}: {err}", self.service);
        self.shared.status.set_text(&text);
        if let Some(n) = self.warn_invalid.allow() {
            tracing::warn!(
                "'{}' {text} (dropped; {n} more not shown)",
                self.shared.node_name
            );
        }
    }

    fn sequence(&mut self, origin: u128, seq: u64) {
        if let Some(last) = self.last_seq.insert(origin, seq) {
            if seq > last + 1 {
                let lost = seq - last - 1;
                self.shared
                    .status
                    .dropped
                    .fetch_add(lost, Ordering::Relaxed);
                if let Some(n) = self.warn_gap.allow() {
                    tracing::warn!(
                        "'{}' on '{}': {lost} message(s) lost (sequence {last} -> {seq}; {n} more not shown)",
                        self.shared.node_name,
                        self.service
                    );
                }
            }
        }
    }

    fn receive_error(&mut self, e: impl Debug) {
        if let Some(n) = self.warn_recv.allow() {
            tracing::warn!(
                "'{}' receiving on '{}': {e:?} ({n} more not shown)",
                self.shared.node_name,
                self.service
            );
        }
    }
}

/// Receives `T` from one service.
pub struct Subscriber<T: Message> {
    inner: IoxSubscriber<ipc::Service, T, ()>,
    intake: Intake,
    /// Received, valid, not yet consumable (stamped for a later step), in arrival order.
    pending: VecDeque<T>,
    last: Option<T>,
}

impl<T: Message> Subscriber<T> {
    pub(crate) fn create(node: &BusNode, service: &str) -> Result<Self, BusError> {
        let full = node.service_name(service);
        let factory = open_pubsub::<T>(node.iox(), &full, service)?;
        let inner = factory
            .subscriber_builder()
            .buffer_size(qos(service).subscriber_buffer)
            .create()
            .map_err(|e| BusError::iox(format!("subscriber on {full}"), e))?;
        Ok(Self {
            inner,
            intake: Intake::new(node.shared().clone(), service),
            pending: VecDeque::new(),
            last: None,
        })
    }

    fn receive_all(&mut self) {
        loop {
            match self.inner.receive() {
                Ok(Some(sample)) => {
                    let m = *sample.payload();
                    let origin = sample.header().publisher_id().value();
                    drop(sample);
                    self.intake.sequence(origin, m.header().seq);
                    match m.validate() {
                        Ok(()) => self.pending.push_back(m),
                        Err(e) => self.intake.reject(&e),
                    }
                }
                Ok(None) => break,
                Err(e) => {
                    self.intake.receive_error(e);
                    break;
                }
            }
        }
    }

    /// Every valid message that may be consumed in `step` (lockstep: `header.step <= k`; wall
    /// clock: all), oldest first, ordered by (`header.step`, `stamp_ns`, `seq`) so that
    /// several publishers interleave the same way in every run. Invalid messages are dropped,
    /// counted and reported in the heartbeat status.
    pub fn take(&mut self, step: &Step) -> Vec<T> {
        self.intake.shared.status.touch();
        self.receive_all();
        let role = self.intake.shared.role.get();
        let mut out = Vec::new();
        let mut keep = VecDeque::new();
        for m in self.pending.drain(..) {
            if consumable(role, m.header().step, step) {
                out.push(m);
            } else {
                keep.push_back(m);
            }
        }
        self.pending = keep;
        out.sort_by_key(|m| (m.header().step, m.header().stamp_ns, m.header().seq));
        if let Some(m) = out.last() {
            self.last = Some(*m);
        }
        self.intake
            .shared
            .status
            .handled
            .fetch_add(out.len() as u64, Ordering::Relaxed);
        out
    }

    /// The newest message consumable in `step`, kept between calls: it stays the answer until
    /// a newer one arrives (check `header.stamp_ns` for its age). `None` before the first.
    /// Messages in between are consumed (as by [`Subscriber::take`]).
    pub fn latest(&mut self, step: &Step) -> Option<T> {
        self.take(step);
        self.last
    }

    pub fn service(&self) -> &str {
        &self.intake.service
    }
}

/// An FLS frame copied out of shared memory.
#[derive(Debug, Clone, PartialEq)]
pub struct FlsFrame {
    pub header: FlsFrameHeader,
    /// `samples[sample * num_beams + beam]`, `header.payload_len()` bytes.
    pub samples: Vec<u8>,
}

/// Publishes FLS frames: a [`FlsFrameHeader`] user header and the samples as a `[u8]` slice
/// loaned from shared memory (written there once, read there by the subscribers).
pub struct FlsPublisher {
    inner: IoxPublisher<ipc::Service, [u8], FlsFrameHeader>,
    factory: PubSubFactory<ipc::Service, [u8], FlsFrameHeader>,
    shared: Rc<Shared>,
    service: String,
    seq: u64,
    warn_short: RateLimit,
    warn_invalid: RateLimit,
}

/// Slice length the FLS segment is first sized for (128 beams x 2000 samples); it grows by
/// powers of two for larger frames.
const FLS_INITIAL_SLICE: usize = 128 * 2000;

impl FlsPublisher {
    pub(crate) fn create(node: &BusNode, service: &str) -> Result<Self, BusError> {
        let full = node.service_name(service);
        let factory = open_fls(node.iox(), &full, service)?;
        let inner = factory
            .publisher_builder()
            .initial_max_slice_len(FLS_INITIAL_SLICE)
            .allocation_strategy(AllocationStrategy::PowerOfTwo)
            .create()
            .map_err(|e| BusError::iox(format!("FLS publisher on {full}"), e))?;
        Ok(Self {
            inner,
            factory,
            shared: node.shared().clone(),
            service: service.to_string(),
            seq: 0,
            warn_short: RateLimit::new(),
            warn_invalid: RateLimit::new(),
        })
    }

    fn stamp(&mut self, step: &Step, header: &FlsFrameHeader) -> FlsFrameHeader {
        let mut h = *header;
        h.header.step = publish_step(self.shared.role.get(), step);
        if h.header.stamp_ns == 0 {
            h.header.stamp_ns = step.time_ns;
        }
        h.header.seq = self.seq;
        self.seq += 1;
        h
    }

    fn check(&mut self, h: &FlsFrameHeader, len: usize) {
        if let Err(e) = h.validate_with_payload(len) {
            if let Some(n) = self.warn_invalid.allow() {
                tracing::warn!(
                    "'{}' publishes an invalid FLS frame on '{}': {e} ({n} more not shown)",
                    self.shared.node_name,
                    self.service
                );
            }
        }
    }

    /// Publishes a frame: the header (stamped as by [`Publisher::publish`]) and `samples`,
    /// copied once, straight into the loaned shared-memory slice.
    pub fn publish(
        &mut self,
        step: &Step,
        header: &FlsFrameHeader,
        samples: &[u8],
    ) -> Result<(), BusError> {
        self.shared.status.touch();
        let h = self.stamp(step, header);
        self.check(&h, samples.len());
        let mut sample = self
            .inner
            .loan_slice_uninit(samples.len())
            .map_err(|e| BusError::iox(format!("loaning an FLS slice on {}", self.service), e))?;
        *sample.user_header_mut() = h;
        let sample = sample.write_from_slice(samples);
        let delivered = sample
            .send()
            .map_err(|e| BusError::iox(format!("sending on {}", self.service), e))?;
        self.check_delivery(delivered);
        Ok(())
    }

    /// Publishes a frame whose samples `fill` writes in place, in shared memory (zero copy):
    /// the slice has `header.payload_len()` bytes, zeroed before `fill` runs.
    pub fn publish_in_place(
        &mut self,
        step: &Step,
        header: &FlsFrameHeader,
        fill: impl FnOnce(&mut [u8]),
    ) -> Result<(), BusError> {
        self.shared.status.touch();
        let h = self.stamp(step, header);
        let len = h.payload_len();
        self.check(&h, len);
        let mut sample = self
            .inner
            .loan_slice_uninit(len)
            .map_err(|e| BusError::iox(format!("loaning an FLS slice on {}", self.service), e))?;
        *sample.user_header_mut() = h;
        let slice = sample.payload_mut();
        // SAFETY: `slice` is `len` elements of loaned memory; zeroing every byte initialises it
        // (u8 has no invalid bit patterns), which is what `assume_init` requires.
        let mut sample = unsafe {
            std::ptr::write_bytes(slice.as_mut_ptr(), 0, slice.len());
            sample.assume_init()
        };
        fill(sample.payload_mut());
        let delivered = sample
            .send()
            .map_err(|e| BusError::iox(format!("sending on {}", self.service), e))?;
        self.check_delivery(delivered);
        Ok(())
    }

    fn check_delivery(&mut self, delivered: usize) {
        let expected = self.factory.dynamic_config().number_of_subscribers();
        count_short_delivery(
            &self.shared,
            &mut self.warn_short,
            &self.service,
            "frame",
            delivered,
            expected,
        );
    }

    pub fn subscriber_count(&self) -> usize {
        self.factory.dynamic_config().number_of_subscribers()
    }
}

/// Receives FLS frames.
pub struct FlsSubscriber {
    inner: IoxSubscriber<ipc::Service, [u8], FlsFrameHeader>,
    intake: Intake,
    /// Frames stamped for a later step (rare: only when a participant publishes frames),
    /// copied out so the shared-memory sample can be returned.
    pending: VecDeque<FlsFrame>,
}

impl FlsSubscriber {
    pub(crate) fn create(node: &BusNode, service: &str) -> Result<Self, BusError> {
        let full = node.service_name(service);
        let factory = open_fls(node.iox(), &full, service)?;
        let inner = factory
            .subscriber_builder()
            .buffer_size(qos(service).subscriber_buffer)
            .create()
            .map_err(|e| BusError::iox(format!("FLS subscriber on {full}"), e))?;
        Ok(Self {
            inner,
            intake: Intake::new(node.shared().clone(), service),
            pending: VecDeque::new(),
        })
    }

    /// Calls `f(header, samples)` for every valid frame consumable in `step`, oldest first,
    /// reading the samples in place in shared memory (zero copy). Invalid frames (bad header
    /// or a slice that does not match `num_beams * num_samples`) are dropped and counted.
    pub fn visit(&mut self, step: &Step, mut f: impl FnMut(&FlsFrameHeader, &[u8])) -> usize {
        self.intake.shared.status.touch();
        let role = self.intake.shared.role.get();
        let mut n = 0;
        // Frames held from earlier calls come first (they are older).
        let mut keep = VecDeque::new();
        for fr in self.pending.drain(..) {
            if consumable(role, fr.header.header.step, step) {
                f(&fr.header, &fr.samples);
                n += 1;
            } else {
                keep.push_back(fr);
            }
        }
        self.pending = keep;
        loop {
            match self.inner.receive() {
                Ok(Some(sample)) => {
                    let h = *sample.user_header();
                    let origin = sample.header().publisher_id().value();
                    self.intake.sequence(origin, h.header.seq);
                    let payload = sample.payload();
                    if let Err(e) = h.validate_with_payload(payload.len()) {
                        drop(sample);
                        self.intake.reject(&e);
                        continue;
                    }
                    if consumable(role, h.header.step, step) {
                        f(&h, payload);
                        n += 1;
                    } else {
                        self.pending.push_back(FlsFrame {
                            header: h,
                            samples: payload.to_vec(),
                        });
                    }
                }
                Ok(None) => break,
                Err(e) => {
                    self.intake.receive_error(e);
                    break;
                }
            }
        }
        self.intake
            .shared
            .status
            .handled
            .fetch_add(n as u64, Ordering::Relaxed);
        n
    }

    /// Every valid frame consumable in `step`, copied out of shared memory.
    pub fn take(&mut self, step: &Step) -> Vec<FlsFrame> {
        let mut out = Vec::new();
        self.visit(step, |h, s| {
            out.push(FlsFrame {
                header: *h,
                samples: s.to_vec(),
            })
        });
        out
    }

    pub fn service(&self) -> &str {
        &self.intake.service
    }
}
