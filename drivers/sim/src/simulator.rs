//! The simulator: world + vehicle + sensors + FLS renderer, stepped at a fixed `dt`.
//!
//! Step `k` (k = 1, 2, ...) integrates the vehicle from `t_{k-1}` to `t_k = k dt` with the
//! thruster setpoints received so far, then samples every sensor that is due at `t_k` and
//! returns the messages stamped `t_k` (and `header.step = k`). The FLS frame's navigation
//! fields come from the latest [`NavState`] given with [`Simulator::set_nav`] (the vehicle's
//! estimate, never the truth).
//!
//! Determinism: every sensor has its own ChaCha8 stream of the run seed (adding or disabling
//! one sensor does not change the others); the FLS renders in a fixed order, either inline or
//! in a worker thread whose frame is collected in the fixed step `k + fls_latency_steps`.

use std::sync::mpsc::{self, Receiver, Sender};
use std::sync::Arc;
use std::thread::JoinHandle;

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use catena_bus::msg::{
    Ahrs, Depth, Dvl, FlsFrameHeader, Header, MultibeamScan, NavState, SimTruth, ThrusterSetpoints,
    Validate, NUM_THRUSTERS,
};

use crate::fls::{FlsConfigError, FlsRenderer};
use crate::multibeam::Multibeam;
use crate::scene::Scene;
use crate::sensors::{AhrsSensor, DepthSensor, DvlSensor, Schedule};
use crate::truth::{self, FlsFrameTruth, GroundTruth, PoseTruth};
use crate::vehicle::{Vehicle, VehicleParams, VehicleState};
use crate::world::World;

/// Run options (everything else comes from the world).
#[derive(Debug, Clone, PartialEq)]
pub struct SimConfig {
    /// Seed of the sensor noise streams.
    pub seed: u64,
    /// Step length, s (lockstep default 0.01).
    pub dt_s: f64,
    /// FLS frame rate override (1..15), frames/s; `None` = the world's.
    pub fls_fps: Option<f64>,
    /// Probability of dropping an FLS frame (reliability tests), 0..1.
    pub fls_drop: f64,
    /// 0: render the FLS inside the step. L > 0: render in a worker thread and deliver the
    /// frame (stamped with its ping time) in step `k + L`.
    pub fls_latency_steps: u64,
    /// `false`: no FLS at all (faster tests of the other sensors).
    pub fls_enabled: bool,
    /// Nice increment of the FLS worker thread ([`catena_bus::os::make_background_thread`];
    /// 0 = none): a lockstep run sets it, a wall-clock one does not.
    pub fls_worker_nice: i32,
    /// Rate of the true trajectory kept in the ground truth, Hz.
    pub trajectory_rate_hz: f64,
}

impl Default for SimConfig {
    fn default() -> Self {
        SimConfig {
            seed: 1,
            dt_s: 0.01,
            fls_fps: None,
            fls_drop: 0.0,
            fls_latency_steps: 0,
            fls_worker_nice: 0,
            fls_enabled: true,
            trajectory_rate_hz: 10.0,
        }
    }
}

/// Why a simulator could not be built.
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    #[error("FLS settings: {0}")]
    Fls(#[from] FlsConfigError),
    #[error("{0}")]
    Config(String),
    #[error("the FLS render worker stopped unexpectedly")]
    Worker,
}

/// One FLS frame ready for the bus.
#[derive(Debug, Clone, PartialEq)]
pub struct FlsFrameOut {
    pub header: FlsFrameHeader,
    pub samples: Vec<u8>,
    /// Links inside the footprint at ping time (ground truth, not for the vehicle).
    pub links_in_footprint: Vec<usize>,
}

/// What one step produced.
#[derive(Debug, Clone, Default)]
pub struct StepOutput {
    pub step: u64,
    pub time_s: f64,
    pub dvl: Option<Dvl>,
    pub ahrs: Option<Ahrs>,
    pub depth: Option<Depth>,
    pub multibeam: Option<Box<MultibeamScan>>,
    pub fls: Option<FlsFrameOut>,
    /// True state now (sim-only).
    pub truth: SimTruth,
}

struct FlsJob {
    scene: Arc<Scene>,
    sonar_pose: Isometry3<f64>,
    time_s: f64,
    header: FlsFrameHeader,
    links: Vec<usize>,
}

struct Worker {
    jobs: Sender<FlsJob>,
    results: Receiver<FlsFrameOut>,
    handle: Option<JoinHandle<()>>,
}

enum FlsEngine {
    Inline(Box<FlsRenderer>, Box<ChaCha8Rng>),
    Threaded(Worker),
}

fn render_job(renderer: &FlsRenderer, rng: &mut ChaCha8Rng, job: FlsJob) -> FlsFrameOut {
    let img = renderer.render(&job.scene, &job.sonar_pose, job.time_s, rng);
    FlsFrameOut {
        header: job.header,
        samples: img.samples,
        links_in_footprint: job.links,
    }
}

/// The simulator.
pub struct Simulator {
    world: World,
    cfg: SimConfig,
    vehicle: Vehicle,
    dvl: DvlSensor,
    ahrs: AhrsSensor,
    depth: DepthSensor,
    multibeam: Multibeam,
    renderer: Option<Box<FlsRenderer>>,
    fls: Option<FlsEngine>,
    fls_schedule: Schedule,
    drop_rng: ChaCha8Rng,
    /// Frames submitted to the worker: (delivery step, frame index).
    in_flight: std::collections::VecDeque<u64>,
    /// Wall time the step loop waited for the FLS worker, and in how many frames (a
    /// diagnostic of what bounds the speed-up; no logic depends on it).
    fls_wait: (std::time::Duration, u64),
    fls_frame_index: u64,
    last_links_in_fls: Vec<usize>,
    inline_ready: Option<FlsFrameOut>,
    static_scene: Option<Arc<Scene>>,
    scene_cache: Option<(u64, Arc<Scene>)>,
    nav: Option<NavState>,
    step: u64,
    truth: GroundTruth,
    trajectory_schedule: Schedule,
}

/// An RNG stream `id` of `seed`.
pub fn rng_stream(seed: u64, id: u64) -> ChaCha8Rng {
    let mut r = ChaCha8Rng::seed_from_u64(seed);
    r.set_stream(id);
    r
}

/// Stream ids (stable: never renumber).
mod streams {
    pub const DVL: u64 = 10;
    pub const AHRS: u64 = 11;
    pub const DEPTH: u64 = 12;
    pub const MULTIBEAM: u64 = 13;
    pub const FLS: u64 = 14;
    pub const FLS_DROP: u64 = 15;
}

impl Simulator {
    pub fn new(world: World, cfg: SimConfig) -> Result<Simulator, SimError> {
        if !(cfg.dt_s > 0.0 && cfg.dt_s <= 0.1) {
            return Err(SimError::Config(format!(
                "dt_s = {} is outside the allowed range 0 < dt <= 0.1 s",
                cfg.dt_s
            )));
        }
        if !(0.0..=1.0).contains(&cfg.fls_drop) {
            return Err(SimError::Config(format!(
                "fls_drop = {} is outside the allowed range 0..1",
                cfg.fls_drop
            )));
        }
        let mut fls_cfg = world.sensors.fls.clone();
        if let Some(fps) = cfg.fls_fps {
            fls_cfg.fps = fps;
        }
        let fls_on = cfg.fls_enabled && world.sensors.fls_enabled;
        // Always validated (bad fps override is an error even with the FLS off).
        let renderer = Box::new(FlsRenderer::new(fls_cfg.clone())?);
        let fls_rng = rng_stream(cfg.seed, streams::FLS);
        let fls = if !fls_on {
            None
        } else if cfg.fls_latency_steps == 0 {
            Some(FlsEngine::Inline(renderer.clone(), Box::new(fls_rng)))
        } else {
            let (jtx, jrx) = mpsc::channel::<FlsJob>();
            let (rtx, rrx) = mpsc::channel::<FlsFrameOut>();
            let r = renderer.clone();
            let mut rng = fls_rng;
            let nice = cfg.fls_worker_nice;
            let handle = std::thread::Builder::new()
                .name("fls-render".into())
                .spawn(move || {
                    catena_bus::os::background_worker("fls-render", nice);
                    while let Ok(job) = jrx.recv() {
                        if rtx.send(render_job(&r, &mut rng, job)).is_err() {
                            break;
                        }
                    }
                })
                .map_err(|e| SimError::Config(format!("cannot start the FLS worker: {e}")))?;
            Some(FlsEngine::Threaded(Worker {
                jobs: jtx,
                results: rrx,
                handle: Some(handle),
            }))
        };
        let mut vehicle = Vehicle::new(VehicleParams::default(), world.vehicle_start);
        vehicle.set_current(world.current_ned_m_s);
        let dvl = DvlSensor::new(
            world.sensors.dvl.clone(),
            rng_stream(cfg.seed, streams::DVL),
        );
        let mut truth = GroundTruth::of_world(&world, cfg.seed);
        truth.dvl_bias_m_s = dvl.bias_m_s();
        truth.trajectory_rate_hz = cfg.trajectory_rate_hz;
        let static_scene = (!world.is_dynamic()).then(|| Arc::new(world.scene.clone()));
        Ok(Simulator {
            ahrs: AhrsSensor::new(
                world.sensors.ahrs.clone(),
                rng_stream(cfg.seed, streams::AHRS),
            ),
            depth: DepthSensor::new(
                world.sensors.depth.clone(),
                rng_stream(cfg.seed, streams::DEPTH),
            ),
            multibeam: Multibeam::new(
                world.sensors.multibeam.clone(),
                rng_stream(cfg.seed, streams::MULTIBEAM),
            ),
            dvl,
            fls_schedule: Schedule::new(fls_cfg.fps),
            renderer: Some(renderer),
            fls,
            drop_rng: rng_stream(cfg.seed, streams::FLS_DROP),
            in_flight: Default::default(),
            fls_wait: Default::default(),
            fls_frame_index: 0,
            last_links_in_fls: Vec::new(),
            inline_ready: None,
            static_scene,
            scene_cache: None,
            nav: None,
            step: 0,
            trajectory_schedule: Schedule::new(cfg.trajectory_rate_hz),
            truth,
            vehicle,
            world,
            cfg,
        })
    }

    pub fn world(&self) -> &World {
        &self.world
    }

    pub fn config(&self) -> &SimConfig {
        &self.cfg
    }

    /// Index of the last completed step (0 before the first).
    pub fn step_index(&self) -> u64 {
        self.step
    }

    /// Simulated time of the last completed step, s.
    pub fn time_s(&self) -> f64 {
        self.step as f64 * self.cfg.dt_s
    }

    pub fn vehicle(&self) -> &Vehicle {
        &self.vehicle
    }

    /// True vehicle state.
    pub fn vehicle_state(&self) -> &VehicleState {
        self.vehicle.state()
    }

    /// Sets the step counter (and so the simulated time) without integrating: kinematic use
    /// (`catena sim render`), where the caller places the vehicle itself.
    pub fn set_step_index(&mut self, k: u64) {
        self.step = k;
    }

    /// Places the vehicle (kinematic use: `catena sim render`, tests).
    pub fn set_vehicle_state(&mut self, s: VehicleState) {
        self.vehicle.set_state(s);
    }

    /// Thruster setpoints from the controller (invalid messages are ignored and counted by
    /// the caller; here they are simply not applied).
    pub fn set_thrusters(&mut self, sp: &ThrusterSetpoints) -> bool {
        if sp.validate().is_err() {
            return false;
        }
        self.vehicle.command(&sp.setpoints);
        true
    }

    /// Raw setpoints (library use).
    pub fn command(&mut self, setpoints: &[f64; NUM_THRUSTERS]) {
        self.vehicle.command(setpoints);
    }

    /// The latest navigation estimate (stamps the FLS frames' nav fields).
    pub fn set_nav(&mut self, nav: &NavState) {
        if nav.validate().is_ok() {
            self.nav = Some(*nav);
        }
    }

    /// Ground truth accumulated so far.
    pub fn truth(&self) -> &GroundTruth {
        &self.truth
    }

    /// Ground truth with the run totals filled in (call at the end).
    pub fn final_truth(&self) -> GroundTruth {
        let mut t = self.truth.clone();
        t.steps = self.step;
        t.duration_s = self.time_s();
        t.seabed_contacts = self.vehicle.seabed_contacts();
        t
    }

    /// The FLS renderer (configuration, footprint).
    pub fn fls_renderer(&self) -> Option<&FlsRenderer> {
        self.renderer.as_deref()
    }

    /// True vehicle pose as an isometry (body -> world).
    pub fn vehicle_pose(&self) -> Isometry3<f64> {
        pose_of(self.vehicle.state())
    }

    /// True altitude of the vehicle origin above the seabed plane, m.
    pub fn altitude_m(&self) -> f64 {
        let p = self.vehicle.state().position_ned_m;
        self.world.seabed_z(p[0], p[1]) - p[2]
    }

    /// The scene as the sensors see it at time `t_s` (shared, built at most once per step).
    pub fn scene_now(&mut self) -> Arc<Scene> {
        if let Some(s) = &self.static_scene {
            return s.clone();
        }
        match &self.scene_cache {
            Some((k, s)) if *k == self.step => s.clone(),
            _ => {
                let s = Arc::new(self.world.scene_at(self.time_s()));
                self.scene_cache = Some((self.step, s.clone()));
                s
            }
        }
    }

    /// Advances one step and returns what the sensors produced.
    pub fn step(&mut self) -> Result<StepOutput, SimError> {
        let p = self.vehicle.state().position_ned_m;
        let floor = self.world.seabed_z(p[0], p[1]);
        self.vehicle.step(self.cfg.dt_s, floor);
        self.step += 1;
        let k = self.step;
        let t = self.time_s();
        let state = *self.vehicle.state();
        let mut out = StepOutput {
            step: k,
            time_s: t,
            ..Default::default()
        };
        let stamp = |h: &mut Header| h.step = k;

        out.ahrs = self.ahrs.sample(t, &state).map(|mut m| {
            stamp(&mut m.header);
            m
        });
        out.depth = self.depth.sample(t, &state).map(|mut m| {
            stamp(&mut m.header);
            m
        });
        let dvl_due = self.dvl.schedule_due(t);
        let mb_due = self.multibeam.config.enabled && self.multibeam.schedule_due(t);
        let fls_due = self.fls.is_some() && self.fls_schedule.due(t);
        if dvl_due || mb_due || fls_due {
            let scene = self.scene_now();
            if dvl_due {
                let mut m = self.dvl.measure(t, &state, &scene);
                stamp(&mut m.header);
                out.dvl = Some(m);
            }
            let pose = pose_of(&state);
            if mb_due {
                let mut m = self.multibeam.scan(t, &pose, &scene);
                stamp(&mut m.header);
                self.stamp_nav_mb(&mut m);
                out.multibeam = Some(m);
            }
            if fls_due {
                self.submit_fls(k, t, &pose, scene)?;
            }
        }
        out.fls = self.collect_fls(k, &mut out)?;

        if self.trajectory_schedule.due(t) {
            self.truth.trajectory.push(PoseTruth {
                step: k,
                time_s: t,
                position_ned_m: state.position_ned_m,
                orientation_rad: state.orientation_rad,
                velocity_body_m_s: state.velocity_body_m_s,
                altitude_m: self.altitude_m(),
            });
        }
        let mut truth = truth::sim_truth_message(
            state.position_ned_m,
            state.orientation_rad,
            state.velocity_body_m_s,
            state.rate_body_rad_s[2],
            self.altitude_m(),
            &self.last_links_in_fls,
            self.world.scene.links.len(),
            self.fls_frame_index.saturating_sub(1),
        );
        truth.header = Header {
            step: k,
            stamp_ns: (t * 1e9).round() as u64,
            seq: 0,
        };
        out.truth = truth;
        Ok(out)
    }

    fn stamp_nav_mb(&self, m: &mut MultibeamScan) {
        if let Some(n) = &self.nav {
            m.nav_position_ned_m = n.position_ned_m;
            m.nav_orientation_rad = n.orientation_rad;
            m.nav_valid = n.valid;
        }
    }

    fn submit_fls(
        &mut self,
        k: u64,
        t: f64,
        vehicle_pose: &Isometry3<f64>,
        scene: Arc<Scene>,
    ) -> Result<(), SimError> {
        let Some(renderer) = self.renderer.as_deref() else {
            return Ok(());
        };
        let index = self.fls_frame_index;
        self.fls_frame_index += 1;
        let sonar_pose = renderer.config().sonar_pose_world(vehicle_pose);
        let links = renderer.links_in_footprint(&scene, &sonar_pose);
        self.last_links_in_fls = links.clone();
        let dropped = self.cfg.fls_drop > 0.0 && self.drop_rng.gen::<f64>() < self.cfg.fls_drop;
        self.truth.fls_frames.push(FlsFrameTruth {
            frame_index: index,
            step: k,
            time_s: t,
            published: !dropped,
            sonar_position_ned_m: sonar_pose.translation.vector.into(),
            sonar_boresight_ned: truth::boresight(&sonar_pose).into(),
            links_in_footprint: links.clone(),
        });
        if dropped {
            return Ok(());
        }
        let cfg = renderer.config();
        let mut header = FlsFrameHeader {
            header: Header {
                step: k + self.cfg.fls_latency_steps,
                stamp_ns: (t * 1e9).round() as u64,
                seq: 0,
            },
            frame_index: index,
            num_beams: cfg.num_beams() as u32,
            num_samples: cfg.num_samples as u32,
            range_start_m: cfg.range_start_m,
            range_end_m: cfg.range_end_m,
            elevation_aperture_rad: cfg.elevation_aperture_rad,
            tilt_rad: cfg.tilt_rad(),
            mounting: cfg.mounting(),
            ..Default::default()
        };
        for (dst, b) in header
            .beam_bearing_rad
            .iter_mut()
            .zip(renderer.beam_bearing_rad())
        {
            *dst = *b as f32;
        }
        if let Some(n) = &self.nav {
            header.nav_position_ned_m = n.position_ned_m;
            header.nav_orientation_rad = n.orientation_rad;
            header.nav_valid = n.valid;
            header.nav_altitude_m = n.projection_altitude_m();
            header.nav_altitude_valid = n.altitude_valid;
        }
        let job = FlsJob {
            scene,
            sonar_pose,
            time_s: t,
            header,
            links,
        };
        match &mut self.fls {
            Some(FlsEngine::Inline(r, rng)) => {
                let f = render_job(r, rng, job);
                self.inline_ready = Some(f);
            }
            Some(FlsEngine::Threaded(w)) => {
                w.jobs.send(job).map_err(|_| SimError::Worker)?;
                self.in_flight.push_back(k + self.cfg.fls_latency_steps);
            }
            None => {}
        }
        Ok(())
    }

    fn collect_fls(
        &mut self,
        k: u64,
        _out: &mut StepOutput,
    ) -> Result<Option<FlsFrameOut>, SimError> {
        if let Some(f) = self.inline_ready.take() {
            return Ok(Some(f));
        }
        if let Some(FlsEngine::Threaded(w)) = &self.fls {
            if self.in_flight.front().is_some_and(|&due| due <= k) {
                self.in_flight.pop_front();
                let f = match w.results.try_recv() {
                    Ok(f) => f,
                    Err(_) => {
                        let t0 = std::time::Instant::now();
                        let f = w.results.recv().map_err(|_| SimError::Worker)?;
                        self.fls_wait.0 += t0.elapsed();
                        self.fls_wait.1 += 1;
                        f
                    }
                };
                return Ok(Some(f));
            }
        }
        Ok(None)
    }

    /// Wall time the step loop has waited for the FLS render worker, and in how many frames.
    pub fn fls_wait(&self) -> (std::time::Duration, u64) {
        self.fls_wait
    }

    /// Renders one FLS frame now at the current true pose, outside the schedule (for
    /// `catena sim render`); uses the FLS stream, so mixing with `step` changes the noise.
    pub fn render_fls_now(&mut self) -> Option<(FlsFrameOut, crate::fls::FlsImage)> {
        let scene = self.scene_now();
        let renderer = self.renderer.as_deref()?;
        let pose = renderer
            .config()
            .sonar_pose_world(&pose_of(self.vehicle.state()));
        let links = renderer.links_in_footprint(&scene, &pose);
        let rng = match &mut self.fls {
            Some(FlsEngine::Inline(_, rng)) => rng,
            _ => return None,
        };
        let t = self.step as f64 * self.cfg.dt_s;
        let img = renderer.render(&scene, &pose, t, rng);
        let mut header = img.header();
        header.frame_index = self.fls_frame_index;
        header.mounting = renderer.config().mounting();
        header.header.stamp_ns = (t * 1e9).round() as u64;
        self.fls_frame_index += 1;
        Some((
            FlsFrameOut {
                header,
                samples: img.samples.clone(),
                links_in_footprint: links,
            },
            img,
        ))
    }

    /// One multibeam scan now at the current true pose, outside the schedule.
    pub fn scan_multibeam_now(&mut self) -> Box<MultibeamScan> {
        let scene = self.scene_now();
        let pose = pose_of(self.vehicle.state());
        self.multibeam.scan(self.time_s(), &pose, &scene)
    }
}

impl Drop for Simulator {
    fn drop(&mut self) {
        if let Some(FlsEngine::Threaded(mut w)) = self.fls.take() {
            drop(w.jobs);
            if let Some(h) = w.handle.take() {
                let _ = h.join();
            }
        }
    }
}

/// Body -> world isometry of a vehicle state.
pub fn pose_of(s: &VehicleState) -> Isometry3<f64> {
    let [r, p, y] = s.orientation_rad;
    Isometry3::from_parts(
        Translation3::from(Vector3::from(s.position_ned_m)),
        UnitQuaternion::from_euler_angles(r, p, y),
    )
}
