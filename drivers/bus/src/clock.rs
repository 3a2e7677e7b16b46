//! The lockstep clock owner (the simulator, or the diagnostic `clock` node).

use std::collections::{BTreeMap, BTreeSet};
use std::rc::Rc;
use std::time::{Duration, Instant};

use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher as IoxPublisher;
use iceoryx2::port::subscriber::Subscriber as IoxSubscriber;
use iceoryx2::prelude::*;

use crate::error::BusError;
use crate::msg::{get_str, ClockStep, Heartbeat, NodeState, StepDone, Validate};
use crate::node::{open_event, open_pubsub, validate_node_name, BusNode, Shared, Step};
use crate::os;
use crate::services::{self, qos};

/// Owns simulated time: hands out steps and waits for every participant to finish each one.
///
/// ```text
/// let mut owner = ClockOwner::new(&mut node, &participants, dt, realtime)?; // waits until all are ready
/// loop {
///     let step = owner.begin_step();          // step k, time k*dt
///     // consume inputs stamped <= k (published by the participants in step k-1),
///     // integrate to t_k, publish sensor messages (stamped k)
///     owner.finish_step(&step)?;              // ClockStep k out, wait for every StepDone k
/// }
/// ```
/// `finish_step` returns [`BusError::Shutdown`] when the process is asked to stop.
pub struct ClockOwner {
    shared: Rc<Shared>,
    participants: Vec<String>,
    dt_ns: u64,
    realtime: bool,
    step_pub: IoxPublisher<ipc::Service, ClockStep, ()>,
    step_notifier: Notifier<ipc::Service>,
    done_sub: IoxSubscriber<ipc::Service, StepDone, ()>,
    done_listener: Listener<ipc::Service>,
    hb_sub: IoxSubscriber<ipc::Service, Heartbeat, ()>,
    last_heartbeat: BTreeMap<String, Heartbeat>,
    index: u64,
    pace_origin: Option<Instant>,
    seq: u64,
    spin: Duration,
    shut: bool,
    unknown: BTreeSet<String>,
}

impl ClockOwner {
    /// Makes `node` the clock owner (it stops being a participant and is marked ready), then
    /// waits until every participant has announced `Ready` (its ports exist): from then on
    /// nothing published is lost. `participants` are node names; duplicates are ignored. With
    /// `realtime`, `begin_step` paces steps at wall-clock speed.
    pub fn new(
        node: &mut BusNode,
        participants: &[String],
        dt: Duration,
        realtime: bool,
    ) -> Result<ClockOwner, BusError> {
        if dt.is_zero() {
            return Err(BusError::Usage("clock step dt must be > 0".into()));
        }
        for p in participants {
            validate_node_name(p)?;
            if p == node.name() {
                return Err(BusError::Usage(format!(
                    "the clock owner '{p}' cannot also be a participant"
                )));
            }
        }
        let participants: Vec<String> = participants
            .iter()
            .cloned()
            .collect::<BTreeSet<_>>()
            .into_iter()
            .collect();
        node.become_owner()?;
        let clock_name = node.service_name(services::CLOCK);
        let clock = open_pubsub::<ClockStep>(node.iox(), &clock_name, services::CLOCK)?;
        let step_pub = clock
            .publisher_builder()
            .create()
            .map_err(|e| BusError::iox(format!("clock publisher on {clock_name}"), e))?;
        let step_notifier = open_event(node.iox(), &clock_name)?
            .notifier_builder()
            .create()
            .map_err(|e| BusError::iox(format!("clock notifier on {clock_name}"), e))?;
        let done_name = node.service_name(services::CLOCK_DONE);
        let done = open_pubsub::<StepDone>(node.iox(), &done_name, services::CLOCK_DONE)?;
        let done_sub = done
            .subscriber_builder()
            .buffer_size(qos(services::CLOCK_DONE).subscriber_buffer)
            .create()
            .map_err(|e| BusError::iox(format!("step-done subscriber on {done_name}"), e))?;
        let done_listener = open_event(node.iox(), &done_name)?
            .listener_builder()
            .create()
            .map_err(|e| BusError::iox(format!("step-done listener on {done_name}"), e))?;
        let hb_name = node.service_name(services::HEARTBEAT);
        let hb = open_pubsub::<Heartbeat>(node.iox(), &hb_name, services::HEARTBEAT)?;
        let hb_sub = hb
            .subscriber_builder()
            .buffer_size(qos(services::HEARTBEAT).subscriber_buffer)
            .create()
            .map_err(|e| BusError::iox(format!("heartbeat subscriber on {hb_name}"), e))?;
        let mut owner = ClockOwner {
            shared: node.shared().clone(),
            participants,
            dt_ns: dt.as_nanos() as u64,
            realtime,
            step_pub,
            step_notifier,
            done_sub,
            done_listener,
            hb_sub,
            last_heartbeat: BTreeMap::new(),
            index: 0,
            pace_origin: None,
            seq: 0,
            spin: crate::node::spin_duration(),
            shut: false,
            unknown: BTreeSet::new(),
        };
        owner.wait_for_participants()?;
        Ok(owner)
    }

    fn drain_heartbeats(&mut self) {
        while let Ok(Some(s)) = self.hb_sub.receive() {
            let hb = *s.payload();
            drop(s);
            if hb.validate().is_ok() {
                self.last_heartbeat.insert(get_str(&hb.node), hb);
            }
        }
    }

    fn wait_for_participants(&mut self) -> Result<(), BusError> {
        let start = Instant::now();
        let mut last_report = Instant::now();
        loop {
            if os::shutdown_requested() {
                return Err(BusError::Shutdown);
            }
            self.shared.status.touch();
            self.drain_heartbeats();
            let missing: Vec<&str> = self
                .participants
                .iter()
                .filter(|p| {
                    !self.last_heartbeat.get(p.as_str()).is_some_and(|hb| {
                        hb.state == NodeState::Ready as u8 || hb.state == NodeState::Running as u8
                    })
                })
                .map(String::as_str)
                .collect();
            if missing.is_empty() {
                tracing::debug!(
                    "clock owner: all {} participants ready after {:.3} s",
                    self.participants.len(),
                    start.elapsed().as_secs_f64()
                );
                return Ok(());
            }
            if last_report.elapsed() > Duration::from_secs(5) {
                tracing::info!("clock owner: waiting for participants {:?}", missing);
                last_report = Instant::now();
            }
            std::thread::sleep(Duration::from_millis(2));
        }
    }

    /// Participants (sorted).
    pub fn participants(&self) -> &[String] {
        &self.participants
    }

    /// Index of the last step begun (0 before the first).
    pub fn step_index(&self) -> u64 {
        self.index
    }

    /// Starts step `k = previous + 1` (time `k * dt`). Everything the owner publishes until
    /// [`ClockOwner::finish_step`] is stamped `k` and consumed by the participants in step k.
    /// With `realtime`, waits until wall time reaches `(k - 1) * dt` after step 1.
    pub fn begin_step(&mut self) -> Step {
        self.index += 1;
        if self.realtime {
            let origin = *self.pace_origin.get_or_insert_with(Instant::now);
            let target = origin + Duration::from_nanos(self.dt_ns * (self.index - 1));
            loop {
                let now = Instant::now();
                if now >= target || os::shutdown_requested() {
                    break;
                }
                self.shared.status.touch();
                std::thread::sleep((target - now).min(Duration::from_millis(100)));
            }
        }
        self.shared.status.touch();
        Step {
            index: self.index,
            time_ns: self.index * self.dt_ns,
            dt_ns: self.dt_ns,
        }
    }

    fn send_clock(&mut self, cs: ClockStep) -> Result<(), BusError> {
        self.step_pub
            .send_copy(cs)
            .map_err(|e| BusError::iox("sending ClockStep", e))?;
        self.step_notifier
            .notify()
            .map_err(|e| BusError::iox("notifying ClockStep", e))?;
        Ok(())
    }

    /// Publishes `ClockStep k` and waits until every participant has answered `StepDone k`.
    /// Returns [`BusError::Shutdown`] if the process is asked to stop meanwhile.
    pub fn finish_step(&mut self, step: &Step) -> Result<(), BusError> {
        if step.index != self.index {
            return Err(BusError::Protocol(format!(
                "finish_step({}) but step {} was begun",
                step.index, self.index
            )));
        }
        if self.shut {
            return Err(BusError::Shutdown);
        }
        if os::shutdown_requested() {
            return Err(BusError::Shutdown);
        }
        let mut cs = ClockStep {
            step: step.index,
            time_ns: step.time_ns,
            dt_ns: step.dt_ns,
            shutdown: 0,
            ..Default::default()
        };
        cs.header.step = step.index;
        cs.header.stamp_ns = step.time_ns;
        cs.header.seq = self.seq;
        self.seq += 1;
        self.send_clock(cs)?;
        let mut done: BTreeSet<String> = BTreeSet::new();
        let wait_start = Instant::now();
        let mut last_report = Instant::now();
        loop {
            while let Ok(Some(s)) = self.done_sub.receive() {
                let d = *s.payload();
                drop(s);
                let name = get_str(&d.participant);
                if d.step == step.index {
                    if self.participants.binary_search(&name).is_ok() {
                        done.insert(name);
                    } else if self.unknown.insert(name.clone()) {
                        tracing::debug!(
                            "clock owner: StepDone from '{name}', not a participant (ignored)"
                        );
                    }
                }
            }
            if done.len() == self.participants.len() {
                self.shared
                    .status
                    .handled
                    .fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                self.shared_running(step.index);
                return Ok(());
            }
            if os::shutdown_requested() {
                return Err(BusError::Shutdown);
            }
            self.shared.status.touch();
            if last_report.elapsed() > Duration::from_secs(5) {
                self.drain_heartbeats();
                let missing: Vec<String> = self
                    .participants
                    .iter()
                    .filter(|p| !done.contains(*p))
                    .map(|p| {
                        let age = self.last_heartbeat.get(p).map(|hb| {
                            os::wall_ns().saturating_sub(hb.header.stamp_ns) as f64 * 1e-9
                        });
                        match age {
                            Some(a) => format!("{p} (last heartbeat {a:.1} s ago)"),
                            None => format!("{p} (no heartbeat)"),
                        }
                    })
                    .collect();
                tracing::warn!(
                    "clock owner: step {} waiting {:.0} s for {}",
                    step.index,
                    wait_start.elapsed().as_secs_f64(),
                    missing.join(", ")
                );
                last_report = Instant::now();
            }
            if !self.spin.is_zero() {
                let until = Instant::now() + self.spin;
                let mut seen = false;
                while Instant::now() < until {
                    if matches!(self.done_sub.has_samples(), Ok(true)) {
                        seen = true;
                        break;
                    }
                    std::thread::yield_now();
                }
                if seen {
                    continue;
                }
            }
            if let Err(e) = self
                .done_listener
                .timed_wait(|_| {}, Duration::from_millis(100))
            {
                tracing::debug!("step-done listener wait: {e:?}");
                std::thread::sleep(Duration::from_millis(1));
            }
        }
    }

    fn shared_running(&self, index: u64) {
        self.shared.status.set_running_state(index);
    }

    /// Tells every participant to stop (their `next_step` returns `None`). Also done on drop.
    pub fn shutdown(&mut self) -> Result<(), BusError> {
        if self.shut {
            return Ok(());
        }
        self.shut = true;
        let mut cs = ClockStep {
            step: self.index + 1,
            time_ns: (self.index + 1) * self.dt_ns,
            dt_ns: self.dt_ns,
            shutdown: 1,
            ..Default::default()
        };
        cs.header.step = self.index + 1;
        cs.header.stamp_ns = cs.time_ns;
        cs.header.seq = self.seq;
        self.seq += 1;
        self.send_clock(cs)
    }
}

impl Drop for ClockOwner {
    fn drop(&mut self) {
        if let Err(e) = self.shutdown() {
            tracing::debug!("clock owner shutdown on drop: {e}");
        }
    }
}
