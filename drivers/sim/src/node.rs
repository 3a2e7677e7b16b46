//! `catena node sim`: the simulator on the bus, and the lockstep clock owner.
//!
//! In step k it takes the thruster setpoints and the latest navigation estimate published
//! in step k-1, integrates the vehicle to t_k, publishes the sensor messages stamped k (DVL,
//! AHRS, depth, multibeam, FLS frames, and the sim-only ground truth), then
//! `ClockOwner::finish_step` hands step k to every participant and waits for them.
//! With `--clock wall` it steps on wall time instead (no clock ownership).
//!
//! Parameters (`--param key=value`):
//! | key | default | meaning |
//! |---|---|---|
//! | `world` | required | built-in world name or path to a world file |
//! | `seed` | the world's seed | run seed (sensor noise) |
//! | `out` | none | run directory: `truth.json` is written there (at start and at the end) |
//! | `participants` | empty | comma list of lockstep participants to wait for |
//! | `dt_s` | 0.01 | step length, s (0.001..0.1) |
//! | `realtime` | false | pace steps at wall-clock speed |
//! | `fls_fps` | the world's | FLS frame rate, 1..15 |
//! | `fls_drop` | 0 | probability of dropping an FLS frame |
//! | `fls_latency_steps` | 10 | FLS frames render in a worker and go out this many steps after the ping (0 = inline) |
//! | `duration_s` | 0 | stop after this much simulated time (0 = until shut down) |

use std::path::PathBuf;
use std::time::Duration;

use catena_bus::msg::{NavState, ThrusterSetpoints};
use catena_bus::{
    services, BusError, BusNode, ClockOwner, ClockSource, NodeConfig, ParamError, Params, Step,
};

use crate::simulator::{SimConfig, SimError, Simulator, StepOutput};
use crate::truth::TruthError;
use crate::world::{World, WorldError};

/// Why the simulator node stopped with an error.
#[derive(Debug, thiserror::Error)]
pub enum SimNodeError {
    #[error(transparent)]
    Param(#[from] ParamError),
    #[error(transparent)]
    World(#[from] WorldError),
    #[error(transparent)]
    Sim(#[from] SimError),
    #[error(transparent)]
    Bus(#[from] BusError),
    #[error(transparent)]
    Truth(#[from] TruthError),
    #[error("param '{key}': {message}")]
    Range { key: &'static str, message: String },
}

/// Node settings read from the parameters.
#[derive(Debug, Clone, PartialEq)]
pub struct SimNodeParams {
    pub world: String,
    pub seed: Option<u64>,
    pub out: Option<PathBuf>,
    pub participants: Vec<String>,
    pub dt_s: f64,
    pub realtime: bool,
    pub fls_fps: Option<f64>,
    pub fls_drop: f64,
    pub fls_latency_steps: u64,
    pub duration_s: f64,
}

/// Every parameter the node reads; any other is refused (a misspelt one must not pass).
pub const PARAMS: &[&str] = &[
    "world",
    "seed",
    "out",
    "participants",
    "dt_s",
    "realtime",
    "fls_fps",
    "fls_drop",
    "fls_latency_steps",
    "duration_s",
];

impl SimNodeParams {
    pub fn from_params(p: &Params) -> Result<SimNodeParams, SimNodeError> {
        p.check_known(PARAMS)?;
        let range = |key: &'static str, v: f64, lo: f64, hi: f64| {
            if v >= lo && v <= hi {
                Ok(v)
            } else {
                Err(SimNodeError::Range {
                    key,
                    message: format!("{v} is outside the allowed range {lo}..{hi}"),
                })
            }
        };
        let fls_fps = if p.contains("fls_fps") {
            Some(range("fls_fps", p.get_f64("fls_fps", 8.0)?, 1.0, 15.0)?)
        } else {
            None
        };
        let out = p.get_str("out", "")?;
        Ok(SimNodeParams {
            world: p.require_str("world")?,
            seed: if p.contains("seed") {
                Some(p.get_u64("seed", 0)?)
            } else {
                None
            },
            out: (!out.is_empty()).then(|| PathBuf::from(out)),
            participants: p.get_list("participants", &[])?,
            dt_s: range("dt_s", p.get_f64("dt_s", 0.01)?, 0.001, 0.1)?,
            realtime: p.get_bool("realtime", false)?,
            fls_fps,
            fls_drop: range("fls_drop", p.get_f64("fls_drop", 0.0)?, 0.0, 1.0)?,
            fls_latency_steps: p.get_u64("fls_latency_steps", 10)?.min(1000),
            duration_s: range("duration_s", p.get_f64("duration_s", 0.0)?, 0.0, 1e7)?,
        })
    }
}

/// Publishers of the simulator.
struct Ports {
    dvl: catena_bus::Publisher<catena_bus::msg::Dvl>,
    ahrs: catena_bus::Publisher<catena_bus::msg::Ahrs>,
    depth: catena_bus::Publisher<catena_bus::msg::Depth>,
    multibeam: catena_bus::Publisher<catena_bus::msg::MultibeamScan>,
    truth: catena_bus::Publisher<catena_bus::msg::SimTruth>,
    fls: catena_bus::FlsPublisher,
    thrusters: catena_bus::Subscriber<ThrusterSetpoints>,
    nav: catena_bus::Subscriber<NavState>,
}

impl Ports {
    fn open(node: &BusNode) -> Result<Ports, BusError> {
        Ok(Ports {
            dvl: node.publisher(services::DVL)?,
            ahrs: node.publisher(services::AHRS)?,
            depth: node.publisher(services::DEPTH)?,
            multibeam: node.publisher(services::MULTIBEAM)?,
            truth: node.publisher(services::SIM_TRUTH)?,
            fls: node.fls_publisher()?,
            thrusters: node.subscriber(services::THRUSTERS)?,
            nav: node.subscriber(services::NAV)?,
        })
    }

    /// Inputs of step `step` into the simulator.
    fn consume(&mut self, step: &Step, sim: &mut Simulator) {
        for m in self.thrusters.take(step) {
            sim.set_thrusters(&m);
        }
        if let Some(n) = self.nav.latest(step) {
            sim.set_nav(&n);
        }
    }

    fn publish(&mut self, step: &Step, out: &StepOutput) -> Result<(), BusError> {
        if let Some(m) = &out.dvl {
            self.dvl.publish(step, m)?;
        }
        if let Some(m) = &out.ahrs {
            self.ahrs.publish(step, m)?;
        }
        if let Some(m) = &out.depth {
            self.depth.publish(step, m)?;
        }
        if let Some(m) = &out.multibeam {
            self.multibeam.publish(step, m)?;
        }
        if let Some(f) = &out.fls {
            self.fls.publish(step, &f.header, &f.samples)?;
        }
        self.truth.publish(step, &out.truth)
    }
}

/// Runs the simulator node until the duration limit or a shutdown.
pub fn run_node(cfg: &NodeConfig, params: &Params) -> Result<(), SimNodeError> {
    let p = SimNodeParams::from_params(params)?;
    let world = World::resolve(&p.world)?;
    let seed = p.seed.unwrap_or(world.seed);
    let dt_s = match cfg.clock {
        ClockSource::Lockstep => p.dt_s,
        ClockSource::Wall { period } => period.as_secs_f64().clamp(0.001, 0.1),
    };
    let sim_cfg = SimConfig {
        seed,
        dt_s,
        fls_fps: p.fls_fps,
        fls_drop: p.fls_drop,
        fls_latency_steps: p.fls_latency_steps,
        // A lockstep step waits for every main thread in turn: the renderer yields to them.
        fls_worker_nice: cfg.clock.worker_nice(),
        ..SimConfig::default()
    };
    tracing::info!(
        "sim: world '{}' ({}), seed {seed}, dt {dt_s} s, {} links, {} objects",
        world.name,
        world.source,
        world.scene.links.len(),
        world.scene.objects.len()
    );
    let mut sim = Simulator::new(world, sim_cfg)?;
    if let Some(dir) = &p.out {
        std::fs::create_dir_all(dir).map_err(|e| TruthError::Io {
            path: dir.display().to_string(),
            source: e,
        })?;
        sim.final_truth().write_atomic(&dir.join("truth.json"))?;
    }
    let mut node = BusNode::open(cfg)?;
    let mut ports = Ports::open(&node)?;
    let max_steps = if p.duration_s > 0.0 {
        (p.duration_s / dt_s).round() as u64
    } else {
        u64::MAX
    };
    let result = match cfg.clock {
        ClockSource::Lockstep => run_lockstep(&mut node, &mut ports, &mut sim, &p, max_steps),
        ClockSource::Wall { .. } => run_wall(&mut node, &mut ports, &mut sim, max_steps),
    };
    let (wait, frames) = sim.fls_wait();
    if frames > 0 {
        tracing::info!(
            "sim: the steps waited {:.2} s of wall time for the FLS renderer, in {frames} frames",
            wait.as_secs_f64()
        );
    }
    if let Some(dir) = &p.out {
        let t = sim.final_truth();
        t.write_atomic(&dir.join("truth.json"))?;
        tracing::info!(
            "sim: wrote {} ({} steps, {:.1} s, {} FLS frames)",
            dir.join("truth.json").display(),
            t.steps,
            t.duration_s,
            t.fls_frames.len()
        );
    }
    result
}

fn run_lockstep(
    node: &mut BusNode,
    ports: &mut Ports,
    sim: &mut Simulator,
    p: &SimNodeParams,
    max_steps: u64,
) -> Result<(), SimNodeError> {
    let mut owner = ClockOwner::new(
        node,
        &p.participants,
        Duration::from_secs_f64(p.dt_s),
        p.realtime,
    )?;
    loop {
        let step = owner.begin_step();
        ports.consume(&step, sim);
        let out = sim.step()?;
        ports.publish(&step, &out)?;
        if step.index % 100 == 0 {
            node.set_status(&format!("t = {:.1} s", out.time_s));
        }
        match owner.finish_step(&step) {
            Ok(()) => {}
            Err(e) if e.is_shutdown() => break,
            Err(e) => return Err(e.into()),
        }
        if step.index >= max_steps {
            break;
        }
    }
    owner.shutdown()?;
    Ok(())
}

fn run_wall(
    node: &mut BusNode,
    ports: &mut Ports,
    sim: &mut Simulator,
    max_steps: u64,
) -> Result<(), SimNodeError> {
    node.ready()?;
    while let Some(step) = node.next_step()? {
        ports.consume(&step, sim);
        let out = sim.step()?;
        ports.publish(&step, &out)?;
        node.step_done(&step)?;
        if sim.step_index() >= max_steps {
            break;
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn params_are_checked_with_their_ranges() {
        let p = Params::parse(["world=tank-horizontal", "fls_drop=2"]).unwrap();
        let e = SimNodeParams::from_params(&p).unwrap_err();
        assert!(e.to_string().contains("fls_drop"), "{e}");
        assert!(e.to_string().contains("0..1"), "{e}");
        let p = Params::parse(["world=tank-horizontal", "fls_dorp=0.1"]).unwrap();
        let err = SimNodeParams::from_params(&p).unwrap_err().to_string();
        assert!(
            err.contains("'fls_dorp'") && err.contains("fls_drop"),
            "{err}"
        );
        let p = Params::parse(["fls_drop=0.1"]).unwrap();
        assert!(SimNodeParams::from_params(&p).is_err(), "world is required");
        let p = Params::parse([
            "world=harbor-horizontal",
            "seed=7",
            "participants=navigator,controller",
            "out=/tmp/x",
        ])
        .unwrap();
        let s = SimNodeParams::from_params(&p).unwrap();
        assert_eq!(s.seed, Some(7));
        assert_eq!(s.participants, vec!["navigator", "controller"]);
        assert_eq!(s.fls_latency_steps, 10);
        assert_eq!(s.fls_fps, None);
    }
}
