//! `catena eval ...`: offline evaluation against simulated ground truth (owner: PERC-DET).
//!
//! `eval detector --world W [--seed S] [--speed V] [--altitude A] [--json]`: the paper's
//! Table 2 for one simulated pass along the chain. The vehicle is moved kinematically (no
//! controller, no bus, no detector in the loop) along the chain's centre-line at constant speed
//! and altitude, looking along it; every FLS frame is rendered by `catena_sim::fls` and given to
//! the detector ([`catena_perception::LinkDetector`]) with the true pose as the navigation
//! estimate. Each link detection is matched to the nearest true link centre (horizontal
//! distance); farther than half a link length from every link it is a false detection. Links
//! "in view" are those whose centre entered the FLS footprint in at least one frame.
//!
//! Only evaluation code touches the simulator and its ground truth: the detector sees frames
//! and headers, as on the vehicle.

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Instant;

use anyhow::{bail, Context};
use catena_bus::msg::FlsFrameHeader;
use catena_perception::projection::SonarPose;
use catena_perception::templates::{wrap_axial, PartType};
use catena_perception::{DetectorConfig, LinkDetector};
use catena_sim::fls::FlsRenderer;
use catena_sim::simulator::rng_stream;
use catena_sim::world::World;
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector2, Vector3};
use std::collections::BTreeMap;

/// RNG stream id of the FLS in `catena_sim::simulator` (same seed, same speckle as a run).
const FLS_STREAM: u64 = 14;

#[derive(clap::Subcommand)]
pub enum EvalCommand {
    /// Run the FLS link detector on a simulated pass along the chain and print the paper's
    /// Table 2 (detections and centre error per link, false detections, frames/s).
    Detector(DetectorArgs),
    /// Run a mission over several seeds (and worlds) and print one table of their reports:
    /// links visited, false waypoints, waypoint error, cross-track RMS (`summary.json` too).
    Mission(super::batch::MissionArgs),
}

#[derive(clap::Args)]
pub struct DetectorArgs {
    /// Built-in world name or world file (it must have a chain).
    #[arg(long)]
    pub world: String,
    /// Run seed (sensor noise); default: the world's seed.
    #[arg(long)]
    pub seed: Option<u64>,
    /// Vehicle speed along the chain, m/s (0.01..=2).
    #[arg(long = "speed", default_value_t = 0.1)]
    pub speed_m_s: f64,
    /// Vehicle altitude above the seabed, m; default: the world's start altitude.
    #[arg(long = "altitude")]
    pub altitude_m: Option<f64>,
    /// Detector configuration (YAML, any subset of the fields); default: the paper's values.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Drive parallel to the chain at this lateral offset, m (+ = to starboard of the chain's
    /// direction): with an offset beyond the swath no link is in view and every detection
    /// is false (rocks, ropes, seabed texture).
    #[arg(long = "offset", default_value_t = 0.0, allow_negative_numbers = true)]
    pub offset_m: f64,
    /// Cross the chain instead of following it: the straight course makes this angle (deg)
    /// with the chain's direction at `--cross-link` and passes through that link's centre
    /// (90 = the chain crosses the sonar's view broadside; 0 = along it).
    #[arg(long = "heading-deg", allow_negative_numbers = true)]
    pub heading_deg: Option<f64>,
    /// Crossing: the link the course passes through (world id, from 0); default: the middle one.
    #[arg(long = "cross-link")]
    pub cross_link: Option<usize>,
    /// Crossing: distance (m, along the course) of the vehicle before that link at the start;
    /// default: FLS mounting + range end + half a link (the link enters at the far edge).
    #[arg(long = "start-m", allow_negative_numbers = true)]
    pub start_m: Option<f64>,
    /// Crossing: distance (m) before the link where the vehicle stops (negative: past it).
    #[arg(long = "stop-m", default_value_t = 0.0, allow_negative_numbers = true)]
    pub stop_m: f64,
    /// Crossing: seconds the vehicle stays at the stop point (rotating with `--sweep-deg`).
    /// `--start-m D --stop-m D --dwell-s T` = stationary at D m for T s.
    #[arg(long = "dwell-s", default_value_t = 0.0)]
    pub dwell_s: f64,
    /// Yaw sweep about the course, amplitude in degrees (0 = none): the heading goes
    /// course -> +A -> -A -> course ... at `--sweep-rate-deg-s`, holding at each extreme
    /// `--sweep-hold-s` seconds (the turn-around in place of the mission).
    #[arg(long = "sweep-deg", default_value_t = 0.0)]
    pub sweep_deg: f64,
    /// Yaw rate of the sweep, deg/s.
    #[arg(long = "sweep-rate-deg-s", default_value_t = 10.0)]
    pub sweep_rate_deg_s: f64,
    /// Hold at each extreme of the sweep, s.
    #[arg(long = "sweep-hold-s", default_value_t = 0.0)]
    pub sweep_hold_s: f64,
    /// Print the result as JSON.
    #[arg(long)]
    pub json: bool,
    /// Write every enhanced image of a detector cycle as PNG (detections and truth marked) here.
    #[arg(long)]
    pub dump: Option<PathBuf>,
    /// Also report the link parts (grouped template detections) against the true parts of the
    /// links: how many are where a part of their type is, and how far.
    #[arg(long)]
    pub parts: bool,
    /// Development aid: write the average appearance of the flat links and of the links on
    /// edge (enhanced-image patches around the true centres, 5 mm pixels) to this directory.
    #[arg(long)]
    pub mean_link: Option<PathBuf>,
}

/// Running sums of image patches around true link centres (fan-plane image, nearest pixel;
/// pixels outside the fan are left out of their average).
struct MeanPatch {
    half: usize,
    sum: Vec<f64>,
    count: Vec<f64>,
    n: usize,
}

impl MeanPatch {
    fn new(half: usize) -> Self {
        let side = 2 * half + 1;
        MeanPatch {
            half,
            sum: vec![0.0; side * side],
            count: vec![0.0; side * side],
            n: 0,
        }
    }

    fn add(
        &mut self,
        img: &catena_perception::polar::Image,
        mask: &catena_perception::polar::Image,
        r0: f64,
        c0: f64,
    ) {
        let side = 2 * self.half + 1;
        if r0 < 0.0 || c0 < 0.0 || r0 >= img.rows as f64 || c0 >= img.cols as f64 {
            return;
        }
        for r in 0..side {
            for c in 0..side {
                let rr = (r0 + r as f64 - self.half as f64).round();
                let cc = (c0 + c as f64 - self.half as f64).round();
                if rr < 0.0 || cc < 0.0 || rr as usize >= img.rows || cc as usize >= img.cols {
                    continue;
                }
                let i = rr as usize * img.cols + cc as usize;
                if mask.data[i] > 0.0 {
                    self.sum[r * side + c] += img.data[i] as f64;
                    self.count[r * side + c] += 1.0;
                }
            }
        }
        self.n += 1;
    }

    fn write(&self, path: &std::path::Path) -> anyhow::Result<()> {
        let side = 2 * self.half + 1;
        let px: Vec<u8> = self
            .sum
            .iter()
            .zip(&self.count)
            .map(|(v, n)| {
                if *n > 0.0 {
                    (v / n).clamp(0.0, 255.0) as u8
                } else {
                    0
                }
            })
            .collect();
        write_gray_png(path, side, side, &px)
    }
}

/// True parts of one link in the sonar's horizontal frame: (type, anchor position).
fn true_parts(
    l: &catena_sim::scene::Link,
    pose: &catena_perception::projection::SonarPose,
    dims: &catena_perception::config::LinkDimensions,
) -> Vec<(PartType, [f64; 2])> {
    let (hx, hy) = pose.horizontal_axes();
    let o = pose.sonar_origin_ned();
    let to_s = |w: Vector3<f64>| {
        let d = w - o;
        [d.x * hx[0] + d.y * hx[1], d.x * hy[0] + d.y * hy[1]]
    };
    let axis = l.rotation * Vector3::x();
    let normal = l.rotation * Vector3::z();
    let on_edge = normal.z.abs() < 0.5;
    let c = to_s(l.center_ned_m);
    let a = to_s(l.center_ned_m + axis);
    let phi = (a[1] - c[1]).atan2(a[0] - c[0]);
    // Parts are labelled in the canonical half turn, as the detector reports them.
    let canonical = wrap_axial(phi);
    let (sp, cp) = canonical.sin_cos();
    let parts: &[PartType] = if on_edge {
        &PartType::ON_EDGE
    } else {
        &PartType::FLAT
    };
    parts
        .iter()
        .map(|&p| {
            // The part labelled p in the canonical orientation.
            let anchor = p.anchor_link_frame(dims);
            (
                p,
                [
                    c[0] + anchor[0] * cp - anchor[1] * sp,
                    c[1] + anchor[0] * sp + anchor[1] * cp,
                ],
            )
        })
        .collect()
}

pub fn run(c: EvalCommand) -> anyhow::Result<ExitCode> {
    match c {
        EvalCommand::Detector(a) => detector(a),
        EvalCommand::Mission(a) => super::batch::run(a),
    }
}

/// The centre-line the vehicle follows: the link centres, extended straight at both ends.
struct Path2 {
    pts: Vec<Vector2<f64>>,
    cum: Vec<f64>,
}

impl Path2 {
    fn new(pts: Vec<Vector2<f64>>) -> Option<Path2> {
        let mut clean: Vec<Vector2<f64>> = Vec::new();
        for p in pts {
            if clean
                .last()
                .is_none_or(|q: &Vector2<f64>| (p - q).norm() > 1e-6)
            {
                clean.push(p);
            }
        }
        if clean.len() < 2 {
            return None;
        }
        let mut cum = vec![0.0];
        for w in clean.windows(2) {
            let last = cum.last().copied().unwrap_or(0.0);
            cum.push(last + (w[1] - w[0]).norm());
        }
        Some(Path2 { pts: clean, cum })
    }

    fn length(&self) -> f64 {
        self.cum.last().copied().unwrap_or(0.0)
    }

    /// Point and unit tangent at arc length `s` (extrapolated straight beyond the ends).
    fn at(&self, s: f64) -> (Vector2<f64>, Vector2<f64>) {
        let n = self.pts.len();
        let seg = if s <= 0.0 {
            0
        } else if s >= self.length() {
            n - 2
        } else {
            self.cum
                .partition_point(|&c| c <= s)
                .saturating_sub(1)
                .min(n - 2)
        };
        let a = self.pts[seg];
        let b = self.pts[seg + 1];
        let t = (b - a).normalize();
        (a + t * (s - self.cum[seg]), t)
    }
}

#[derive(Debug, Default, Clone)]
struct LinkStats {
    in_view: bool,
    errors: Vec<f64>,
    /// Verification scores of its detections.
    scores: Vec<f64>,
    /// Detector cycles whose newest frame had the link in the footprint, and of those the
    /// cycles that detected it (the closed loop needs detections while a link is in view).
    cycles_in_view: usize,
    cycles_detected: usize,
}

fn mean_std(v: &[f64]) -> Option<(f64, f64)> {
    if v.is_empty() {
        return None;
    }
    let n = v.len() as f64;
    let m = v.iter().sum::<f64>() / n;
    let var = v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / n;
    Some((m, var.sqrt()))
}

/// Yaw offset (rad) of the sweep at time `t_s`: 0 -> +A -> (hold) -> -A -> (hold) -> 0, repeated.
fn sweep_offset_rad(t_s: f64, amplitude_rad: f64, rate_rad_s: f64, hold_s: f64) -> f64 {
    if amplitude_rad <= 0.0 || rate_rad_s <= 0.0 {
        return 0.0;
    }
    let ramp = amplitude_rad / rate_rad_s;
    let period = 4.0 * ramp + 2.0 * hold_s;
    let u = t_s.rem_euclid(period);
    if u < ramp {
        u * rate_rad_s
    } else if u < ramp + hold_s {
        amplitude_rad
    } else if u < 3.0 * ramp + hold_s {
        amplitude_rad - (u - ramp - hold_s) * rate_rad_s
    } else if u < 3.0 * ramp + 2.0 * hold_s {
        -amplitude_rad
    } else {
        -amplitude_rad + (u - 3.0 * ramp - 2.0 * hold_s) * rate_rad_s
    }
}

/// A straight course through one link's centre at an angle to the chain (eval `--heading-deg`).
struct Crossing {
    centre: Vector2<f64>,
    /// Unit course direction (NED x, y).
    dir: Vector2<f64>,
    start_m: f64,
    stop_m: f64,
    speed_m_s: f64,
}

impl Crossing {
    /// Vehicle position and course at time `t_s`.
    fn at(&self, t_s: f64) -> (Vector2<f64>, f64) {
        let before = (self.start_m - self.speed_m_s * t_s).max(self.stop_m);
        (
            self.centre - self.dir * before,
            self.dir.y.atan2(self.dir.x),
        )
    }
}

fn detector(a: DetectorArgs) -> anyhow::Result<ExitCode> {
    if !(a.offset_m.is_finite() && a.offset_m.abs() <= 50.0) {
        bail!("--offset {}: must be within -50..=50 m", a.offset_m);
    }
    if !(a.speed_m_s.is_finite() && (0.01..=2.0).contains(&a.speed_m_s)) {
        bail!("--speed {}: must be within 0.01..=2 m/s", a.speed_m_s);
    }
    let world = World::resolve(&a.world).map_err(|e| anyhow::anyhow!("{e}"))?;
    let Some(chain) = world.chain.as_ref() else {
        bail!("world '{}' has no chain: nothing to evaluate", world.name);
    };
    let config = match &a.config {
        Some(p) => DetectorConfig::from_file(p).map_err(|e| anyhow::anyhow!("{e}"))?,
        None => DetectorConfig::default(),
    };
    let seed = a.seed.unwrap_or(world.seed);
    let fls_cfg = world.sensors.fls.clone();
    let fps = fls_cfg.fps;
    let renderer =
        FlsRenderer::new(fls_cfg.clone()).map_err(|e| anyhow::anyhow!("FLS config: {e}"))?;
    let start = world.vehicle_start;
    let altitude = match a.altitude_m {
        Some(h) => h,
        None => {
            world.seabed_z(start.position_ned_m[0], start.position_ned_m[1])
                - start.position_ned_m[2]
        }
    };
    if !(altitude.is_finite() && altitude > 0.0 && altitude < world.water_depth_m) {
        bail!(
            "--altitude {altitude}: must be positive and less than the water depth ({} m)",
            world.water_depth_m
        );
    }

    // Path: the link centres; start before the first link so that it enters the footprint
    // from the far edge (within the tank), end when the last one has left past the near edge.
    let centres: Vec<Vector2<f64>> = world
        .scene
        .links
        .iter()
        .map(|l| Vector2::new(l.center_ned_m.x, l.center_ned_m.y))
        .collect();
    let path = Path2::new(centres).context("the chain needs at least two distinct link centres")?;
    let mount_x = fls_cfg.mounting_position_body_m[0];
    let link_len = chain.spec.outer_length_m();
    let lead = mount_x + fls_cfg.range_end_m + 0.5 * link_len;
    let mut s0 = -lead;
    if let Some(tank) = &world.tank {
        // Do not start inside a wall: move forward until the start is 0.3 m inside the tank.
        while s0 < 0.0 {
            let (p, _) = path.at(s0);
            let inside = p.x > tank.min_ned_m[0] + 0.3
                && p.x < tank.max_ned_m[0] - 0.3
                && p.y > tank.min_ned_m[1] + 0.3
                && p.y < tank.max_ned_m[1] - 0.3;
            if inside {
                break;
            }
            s0 += 0.05;
        }
    }
    let s1 = path.length() + 0.5 * link_len - mount_x;
    for (name, v) in [
        ("--sweep-deg", a.sweep_deg),
        ("--sweep-hold-s", a.sweep_hold_s),
        ("--dwell-s", a.dwell_s),
    ] {
        if !(v.is_finite() && (0.0..=3600.0).contains(&v)) {
            bail!("{name} {v}: must be within 0..=3600");
        }
    }
    if !(a.sweep_rate_deg_s.is_finite() && a.sweep_rate_deg_s > 0.0) {
        bail!(
            "--sweep-rate-deg-s {}: must be positive",
            a.sweep_rate_deg_s
        );
    }
    let crossing = match a.heading_deg {
        None => {
            if a.cross_link.is_some() || a.start_m.is_some() || a.stop_m != 0.0 || a.dwell_s > 0.0 {
                bail!("--cross-link, --start-m, --stop-m and --dwell-s need --heading-deg");
            }
            None
        }
        Some(h) => {
            if !h.is_finite() {
                bail!("--heading-deg {h}: must be finite");
            }
            let n = world.scene.links.len();
            let i = a.cross_link.unwrap_or(n / 2);
            if i >= n {
                bail!("--cross-link {i}: the chain has links 0..{}", n - 1);
            }
            let c = |j: usize| {
                let l = &world.scene.links[j];
                Vector2::new(l.center_ned_m.x, l.center_ned_m.y)
            };
            let chain_dir = (c((i + 1).min(n - 1)) - c(i.saturating_sub(1))).normalize();
            let chain_yaw = chain_dir.y.atan2(chain_dir.x);
            let course = chain_yaw + h.to_radians();
            let start_m = a.start_m.unwrap_or(lead);
            if !(start_m.is_finite() && a.stop_m.is_finite() && start_m >= a.stop_m) {
                bail!(
                    "--start-m {start_m} must be at least --stop-m {} (both finite)",
                    a.stop_m
                );
            }
            Some(Crossing {
                centre: c(i),
                dir: Vector2::new(course.cos(), course.sin()),
                start_m,
                stop_m: a.stop_m,
                speed_m_s: a.speed_m_s,
            })
        }
    };
    let duration = match &crossing {
        None => (s1 - s0) / a.speed_m_s,
        Some(x) => (x.start_m - x.stop_m) / a.speed_m_s + a.dwell_s,
    };
    let frames = (duration * fps).floor() as u64;
    if frames == 0 {
        bail!("the pass is empty (path {s0:.2}..{s1:.2} m)");
    }
    let ids: Vec<usize> = world.scene.links.iter().map(|l| l.id).collect();
    let truth: Vec<Vector2<f64>> = world
        .scene
        .links
        .iter()
        .map(|l| Vector2::new(l.center_ned_m.x, l.center_ned_m.y))
        .collect();
    let mut stats = vec![LinkStats::default(); truth.len()];
    let mut false_detections = 0usize;
    let mut false_scores: Vec<f64> = Vec::new();
    // The simulator's FLS noise stream of this seed.
    let mut rng = rng_stream(seed, FLS_STREAM);
    let mut det = LinkDetector::new(config);
    let mut busy = std::time::Duration::ZERO;
    let mut prev_header: Option<FlsFrameHeader> = None;
    let mut reg_errors: Vec<f64> = Vec::new();
    // Per part type: (grouped parts, of which on a true part of their type, sum of those errors).
    let mut part_stats: BTreeMap<&'static str, (usize, usize, f64)> = BTreeMap::new();
    // (link id, part) -> (cycles with the link in view, cycles where the part was found).
    let mut link_part_recall: BTreeMap<(usize, &'static str), (usize, usize)> = BTreeMap::new();
    // The same per enhanced image for the template detections (before grouping).
    let mut raw_recall: BTreeMap<(usize, &'static str), (usize, usize)> = BTreeMap::new();
    let mut mean_flat = MeanPatch::new(120);
    let mut mean_edge = MeanPatch::new(120);
    let mut rejected = 0u64;
    if let Some(dir) = &a.dump {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    let lookahead = 1.0;
    for k in 0..frames {
        let t = k as f64 / fps;
        let (p, course) = match &crossing {
            None => {
                let s = s0 + a.speed_m_s * t;
                let (p0, t0) = path.at(s);
                let (q0, t1) = path.at(s + lookahead);
                // Lateral offset to starboard of the local direction (NED: right of (x, y) is
                // (-y, x)).
                let p = p0 + Vector2::new(-t0.y, t0.x) * a.offset_m;
                let q = q0 + Vector2::new(-t1.y, t1.x) * a.offset_m;
                let dir = q - p;
                (p, dir.y.atan2(dir.x))
            }
            Some(x) => {
                let (p, c) = x.at(t);
                // The offset moves the whole course to starboard.
                (p + Vector2::new(-x.dir.y, x.dir.x) * a.offset_m, c)
            }
        };
        let yaw = course
            + sweep_offset_rad(
                t,
                a.sweep_deg.to_radians(),
                a.sweep_rate_deg_s.to_radians(),
                a.sweep_hold_s,
            );
        let z = world.seabed_z(p.x, p.y) - altitude;
        let rpy = [0.0, 0.0, yaw];
        let vehicle = Isometry3::from_parts(
            Translation3::new(p.x, p.y, z),
            UnitQuaternion::from_euler_angles(rpy[0], rpy[1], rpy[2]),
        );
        let sonar = fls_cfg.sonar_pose_world(&vehicle);
        let scene = world.scene_at(t);
        let image = renderer.render(&scene, &sonar, t, &mut rng);
        let footprint = renderer.links_in_footprint(&scene, &sonar);
        for &i in &footprint {
            if let Some(st) = stats.get_mut(i) {
                st.in_view = true;
            }
        }
        let mut header: FlsFrameHeader = image.header();
        header.header.stamp_ns = (t * 1e9).round() as u64;
        header.frame_index = k;
        header.mounting = fls_cfg.mounting();
        header.nav_position_ned_m = [p.x, p.y, z];
        header.nav_orientation_rad = rpy;
        header.nav_valid = 1;
        header.nav_altitude_m = altitude;
        header.nav_altitude_valid = 1;
        let t0 = Instant::now();
        let out = det.process_frame(&header, &image.samples);
        let elapsed = t0.elapsed();
        busy += elapsed;
        let out = match out {
            Ok(o) => o,
            Err(e) => {
                rejected += 1;
                tracing::warn!("{e}");
                continue;
            }
        };
        if let (true, Some(dir)) = (out.enhanced, &a.dump) {
            if let (Some(img), Some(map)) = (det.last_enhanced(), det.polar_map()) {
                let pose = SonarPose {
                    position_ned_m: header.nav_position_ned_m,
                    orientation_rad: header.nav_orientation_rad,
                    mounting: header.mounting,
                    altitude_m: altitude,
                };
                dump_raw(
                    dir,
                    k,
                    img,
                    map,
                    &pose,
                    &world,
                    &det.config().link,
                    det.config().part_height_m(),
                )
                .with_context(|| format!("writing the raw dump of frame {k}"))?;
            }
        }
        if out.enhanced && a.mean_link.is_some() {
            if let (Some(img), Some(map)) = (det.last_enhanced(), det.polar_map()) {
                for l in &world.scene.links {
                    let sc = sonar.inverse_transform_point(&l.center_ned_m.into());
                    let r = sc.coords.norm();
                    let th = sc.y.atan2(sc.x);
                    let (pr, pc) = map.grid().sonar_to_pixel(r * th.cos(), r * th.sin());
                    let on_edge = (l.rotation * Vector3::z()).z.abs() < 0.5;
                    if on_edge {
                        mean_edge.add(img, map.mask(), pr, pc);
                    } else {
                        mean_flat.add(img, map.mask(), pr, pc);
                    }
                }
            }
        }
        // Registration against the true motion (the navigation here is the truth).
        if let (Some(reg), Some(prev)) = (out.registration, prev_header.as_ref()) {
            if let Some(t) = catena_perception::registration::predict_motion(prev, &header) {
                let e = (reg.motion.dx_m - t.dx_m).hypot(reg.motion.dy_m - t.dy_m);
                reg_errors.push(e);
                if e > 0.01 {
                    tracing::debug!(frame = k, error_m = e, source = ?reg.source, "registration error");
                }
            }
        }
        prev_header = Some(header);
        if a.parts && out.enhanced {
            // Template matching alone: is each true part of a link in view among this enhanced
            // image's template detections (same type, fan plane, within d/2)?
            let pose = SonarPose {
                position_ned_m: header.nav_position_ned_m,
                orientation_rad: header.nav_orientation_rad,
                mounting: header.mounting,
                altitude_m: altitude,
            };
            let (hx, hy) = pose.horizontal_axes();
            let o = pose.sonar_origin_ned();
            let zp = pose.seabed_z_ned() - det.config().part_height_m();
            let d = det.config().link.bar_diameter_m;
            for &li in &footprint {
                let Some(l) = world.scene.links.get(li) else {
                    continue;
                };
                for (t, q) in true_parts(l, &pose, &det.config().link) {
                    let w = [
                        o.x + q[0] * hx[0] + q[1] * hy[0],
                        o.y + q[0] * hx[1] + q[1] * hy[1],
                        zp,
                    ];
                    let im = pose.world_to_image(w);
                    let hit = out.template_detections.iter().any(|td| {
                        td.part == t
                            && (td.position_m[0] - im[0]).hypot(td.position_m[1] - im[1]) < 0.5 * d
                    });
                    let e = raw_recall.entry((l.id, t.name())).or_insert((0, 0));
                    e.0 += 1;
                    if hit {
                        e.1 += 1;
                    }
                }
            }
        }
        let Some(cycle) = out.cycle else { continue };
        if a.parts {
            let pose = SonarPose {
                position_ned_m: header.nav_position_ned_m,
                orientation_rad: header.nav_orientation_rad,
                mounting: header.mounting,
                altitude_m: altitude,
            };
            let truths: Vec<(PartType, [f64; 2])> = world
                .scene
                .links
                .iter()
                .flat_map(|l| true_parts(l, &pose, &det.config().link))
                .collect();
            // Per link in view: which of its true parts a grouped part of the same type found.
            let in_view = renderer.links_in_footprint(&scene, &sonar);
            for &li in &in_view {
                let Some(l) = world.scene.links.get(li) else {
                    continue;
                };
                let mut found = String::new();
                for (t, q) in true_parts(l, &pose, &det.config().link) {
                    let hit = cycle.parts.iter().any(|gp| {
                        gp.part == t
                            && (q[0] - gp.position_m[0]).hypot(q[1] - gp.position_m[1])
                                < 0.5 * det.config().link.bar_diameter_m
                    });
                    found.push(if hit { '+' } else { '.' });
                    let e = link_part_recall
                        .entry((l.id, t.name()))
                        .or_insert((0usize, 0usize));
                    e.0 += 1;
                    if hit {
                        e.1 += 1;
                    }
                }
                tracing::debug!(frame = k, link = l.id + 1, found, "true parts found");
            }
            for gp in &cycle.parts {
                let best = truths
                    .iter()
                    .filter(|(t, _)| *t == gp.part)
                    .map(|(_, q)| {
                        ((q[0] - gp.position_m[0]).powi(2) + (q[1] - gp.position_m[1]).powi(2))
                            .sqrt()
                    })
                    .fold(f64::INFINITY, f64::min);
                let any = truths
                    .iter()
                    .map(|(t, q)| {
                        (
                            *t,
                            ((q[0] - gp.position_m[0]).powi(2) + (q[1] - gp.position_m[1]).powi(2))
                                .sqrt(),
                        )
                    })
                    .fold(
                        (gp.part, f64::INFINITY),
                        |b, x| if x.1 < b.1 { x } else { b },
                    );
                let e = part_stats
                    .entry(gp.part.name())
                    .or_insert((0usize, 0usize, 0.0f64));
                e.0 += 1;
                if best < 0.5 * det.config().link.bar_diameter_m {
                    e.1 += 1;
                    e.2 += best;
                }
                tracing::debug!(
                    frame = k,
                    part = gp.part.name(),
                    x = gp.position_m[0],
                    y = gp.position_m[1],
                    orientation_deg = gp.orientation_rad.to_degrees(),
                    support = gp.support,
                    score = gp.score,
                    same_type_m = best,
                    nearest = any.0.name(),
                    nearest_m = any.1,
                    "part"
                );
            }
        }
        let mut marks = Vec::new();
        let mut detected_now = vec![false; truth.len()];
        for d in &cycle.detections {
            let c = Vector2::new(d.center_world_ned_m[0], d.center_world_ned_m[1]);
            let (best, dist) = truth
                .iter()
                .enumerate()
                .map(|(i, tc)| (i, (tc - c).norm()))
                .fold(
                    (usize::MAX, f64::INFINITY),
                    |b, x| if x.1 < b.1 { x } else { b },
                );
            if dist > 0.5 * link_len || best == usize::MAX {
                false_detections += 1;
                false_scores.push(d.score);
                tracing::info!(
                    frame = k,
                    x = c.x,
                    y = c.y,
                    dist,
                    parts = format!("{:09b}", d.parts),
                    orientation_deg = d.orientation_sonar_rad.to_degrees(),
                    "false detection"
                );
            } else {
                stats[best].errors.push(dist);
                stats[best].scores.push(d.score);
                detected_now[best] = true;
                let e = c - truth[best];
                tracing::debug!(
                    frame = k,
                    link = ids[best] + 1,
                    along_m = e.x * yaw.cos() + e.y * yaw.sin(),
                    across_m = -e.x * yaw.sin() + e.y * yaw.cos(),
                    parts = format!("{:06b}", d.parts),
                    orientation_deg = d.orientation_sonar_rad.to_degrees(),
                    "detection"
                );
            }
            marks.push(d.center_sonar_m);
        }
        for &i in &footprint {
            if let Some(st) = stats.get_mut(i) {
                st.cycles_in_view += 1;
                if detected_now[i] {
                    st.cycles_detected += 1;
                }
            }
        }
        if let Some(dir) = &a.dump {
            if let (Some(img), Some(map)) = (det.last_enhanced(), det.polar_map()) {
                let file = dir.join(format!("cycle_{k:05}.png"));
                dump_png(
                    &file,
                    img,
                    map.grid(),
                    &cycle.detections,
                    &sonar,
                    &truth,
                    world.seabed_z(p.x, p.y),
                )
                .with_context(|| format!("writing {}", file.display()))?;
            }
        }
    }
    let frames_run = frames;
    if let Some(dir) = &a.mean_link {
        std::fs::create_dir_all(dir)?;
        mean_flat.write(&dir.join("mean_flat.png"))?;
        mean_edge.write(&dir.join("mean_on_edge.png"))?;
        eprintln!(
            "mean link patches: {} flat, {} on edge",
            mean_flat.n, mean_edge.n
        );
    }
    let ms_per_frame = busy.as_secs_f64() * 1e3 / frames_run as f64;
    let links_in_view = stats.iter().filter(|s| s.in_view).count();
    let links_detected = stats.iter().filter(|s| !s.errors.is_empty()).count();
    let cycles_in_view: usize = stats.iter().map(|s| s.cycles_in_view).sum();
    let cycles_detected: usize = stats.iter().map(|s| s.cycles_detected).sum();
    let cycle_recall = (cycles_in_view > 0).then(|| cycles_detected as f64 / cycles_in_view as f64);
    if a.json {
        let links: Vec<serde_json::Value> = stats
            .iter()
            .zip(&ids)
            .map(|(s, id)| {
                let ms = mean_std(&s.errors);
                serde_json::json!({
                    "id": id,
                    "detections": s.errors.len(),
                    "mean_error_m": ms.map(|m| m.0),
                    "std_error_m": ms.map(|m| m.1),
                    "min_score": s.scores.iter().copied().reduce(f64::min),
                    "cycles_in_view": s.cycles_in_view,
                    "cycles_detected": s.cycles_detected,
                })
            })
            .collect();
        let v = serde_json::json!({
            "links": links,
            "false_detections": false_detections,
            "false_max_score": false_scores.iter().copied().reduce(f64::max),
            "cycle_recall": cycle_recall,
            "links_in_view": links_in_view,
            "links_detected": links_detected,
            "frames": frames_run,
            "detector_ms_per_frame": ms_per_frame,
        });
        outln!("{}", serde_json::to_string_pretty(&v)?);
    } else {
        let ds = det.stats();
        outln!(
            "FLS link detector on '{}' (seed {seed}): {:.2} m/s at {altitude:.2} m altitude, {frames_run} frames at {fps} fps ({:.0} s)",
            world.name, a.speed_m_s, duration
        );
        outln!(
            "detector: {ms_per_frame:.2} ms/frame ({:.0} frames/s), {} enhanced images, {} cycles, {} frames rejected",
            if ms_per_frame > 0.0 { 1e3 / ms_per_frame } else { f64::INFINITY },
            ds.enhanced_images,
            ds.cycles,
            rejected
        );
        outln!(
            "  registration: {} from the images, {} from the navigation prediction, {} unavailable",
            ds.registrations_image,
            ds.registrations_predicted,
            ds.registrations_unavailable
        );
        if let Some((m, sd)) = mean_std(&reg_errors) {
            let max = reg_errors.iter().cloned().fold(0.0, f64::max);
            outln!(
                "  registration translation error vs the true motion: {:.1} ± {:.1} mm (max {:.1} mm)",
                1e3 * m,
                1e3 * sd,
                1e3 * max
            );
        }
        let st = det.stage_times();
        let per = |x: f64| 1e3 * x / frames_run as f64;
        outln!(
            "  per frame: polar {:.2} ms, registration {:.2} ms, enhancement {:.2} ms, matching {:.2} ms, grouping+identification {:.2} ms",
            per(st.polar_s),
            per(st.registration_s),
            per(st.enhancement_s),
            per(st.matching_s),
            per(st.grouping_identification_s)
        );
        outln!();
        outln!("link  in view  detections  cycles detected/in view  min score  mean error (cm)");
        for (s, id) in stats.iter().zip(&ids) {
            let err = match mean_std(&s.errors) {
                Some((m, sd)) => format!("{:.1} ± {:.1}", 100.0 * m, 100.0 * sd),
                None => "–".to_string(),
            };
            let min_score = s
                .scores
                .iter()
                .copied()
                .reduce(f64::min)
                .map_or("–".to_string(), |v| format!("{v:.2}"));
            outln!(
                "{:>4}  {:>7}  {:>10}  {:>23}  {:>9}  {}",
                id + 1,
                if s.in_view { "yes" } else { "no" },
                s.errors.len(),
                format!("{}/{}", s.cycles_detected, s.cycles_in_view),
                min_score,
                err
            );
        }
        let all: Vec<f64> = stats
            .iter()
            .flat_map(|s| s.errors.iter().copied())
            .collect();
        if let Some((m, sd)) = mean_std(&all) {
            outln!(
                "all   {:>7}  {:>10}  {:.1} ± {:.1}",
                "",
                all.len(),
                100.0 * m,
                100.0 * sd
            );
        }
        let never: Vec<String> = stats
            .iter()
            .zip(&ids)
            .filter(|(s, _)| s.in_view && s.errors.is_empty())
            .map(|(_, id)| (id + 1).to_string())
            .collect();
        if a.parts {
            outln!();
            outln!(
                "true parts among the template detections (enhanced images with the link in view):"
            );
            print_recall(&raw_recall)?;
            outln!();
            outln!("true parts found after grouping (cycles with the link in view):");
            let mut last = usize::MAX;
            let mut line = String::new();
            for ((id, name), (n, ok)) in &link_part_recall {
                if *id != last {
                    if !line.is_empty() {
                        outln!("{line}");
                    }
                    line = format!("  link {:>2}:", id + 1);
                    last = *id;
                }
                line.push_str(&format!(" {name} {ok}/{n}"));
            }
            if !line.is_empty() {
                outln!("{line}");
            }
            outln!();
            outln!("part                 grouped  on a true part (< d/2)  mean error (cm)");
            for (name, (n, ok, sum)) in &part_stats {
                outln!(
                    "{name:20} {n:>7}  {ok:>22}  {}",
                    if *ok > 0 {
                        format!("{:.1}", 100.0 * sum / *ok as f64)
                    } else {
                        "–".into()
                    }
                );
            }
        }
        outln!();
        outln!(
            "false detections (farther than half a link from every link): {false_detections}{}",
            false_scores
                .iter()
                .copied()
                .reduce(f64::max)
                .map_or(String::new(), |v| format!(" (max score {v:.2})"))
        );
        if let Some(r) = cycle_recall {
            outln!(
                "cycle recall (cycles detecting a link in the footprint): {cycles_detected}/{cycles_in_view} = {:.0} %",
                100.0 * r
            );
        }
        outln!(
            "links in view {links_in_view}, detected {links_detected}, never detected: {}",
            if never.is_empty() {
                "none".to_string()
            } else {
                never.join(", ")
            }
        );
    }
    Ok(ExitCode::SUCCESS)
}

/// Prints per-link part recall lines (`link L: part found/in view ...`).
fn print_recall(
    r: &BTreeMap<(usize, &'static str), (usize, usize)>,
) -> Result<(), super::StdoutError> {
    let mut last = usize::MAX;
    let mut line = String::new();
    for ((id, name), (n, ok)) in r {
        if *id != last {
            if !line.is_empty() {
                outln!("{line}");
            }
            line = format!("  link {:>2}:", id + 1);
            last = *id;
        }
        line.push_str(&format!(" {name} {ok}/{n}"));
    }
    if !line.is_empty() {
        outln!("{line}");
    }
    Ok(())
}

/// Writes the enhanced image with detections (white crosses) and true link centres (grey
/// circles) marked. True centres are put into the image through the same flat-seabed
/// geometry the detector assumes, at the seabed depth below the vehicle.
fn dump_png(
    path: &std::path::Path,
    img: &catena_perception::polar::Image,
    grid: &catena_perception::polar::CartesianGrid,
    dets: &[catena_bus::msg::LinkDetection],
    sonar: &Isometry3<f64>,
    truth: &[Vector2<f64>],
    seabed_z: f64,
) -> anyhow::Result<()> {
    let mut px: Vec<u8> = img
        .data
        .iter()
        .map(|&v| v.clamp(0.0, 255.0) as u8)
        .collect();
    let (rows, cols) = (img.rows, img.cols);
    let mut put = |r: f64, c: f64, v: u8| {
        if r >= 0.0 && c >= 0.0 && (r as usize) < rows && (c as usize) < cols {
            px[r as usize * cols + c as usize] = v;
        }
    };
    let to_image = |w: Vector3<f64>| -> (f64, f64) {
        let s = sonar.inverse_transform_point(&w.into());
        let r = s.coords.norm();
        let th = s.y.atan2(s.x);
        grid.sonar_to_pixel(r * th.cos(), r * th.sin())
    };
    for t in truth {
        let (r, c) = to_image(Vector3::new(t.x, t.y, seabed_z - 0.065));
        for k in 0..24 {
            let a = k as f64 * std::f64::consts::TAU / 24.0;
            put(r + 6.0 * a.sin(), c + 6.0 * a.cos(), 160);
        }
    }
    for d in dets {
        let w = Vector3::from(d.center_world_ned_m);
        let (r, c) = to_image(Vector3::new(w.x, w.y, seabed_z - 0.065));
        for k in -5..=5 {
            put(r + k as f64, c, 255);
            put(r, c + k as f64, 255);
        }
    }
    write_gray_png(path, rows, cols, &px)?;
    // The middle of the fan (where the chain is) at twice the size.
    let (c0, c1) = (cols / 2 - cols.min(160) / 2, cols / 2 + cols.min(160) / 2);
    let (zr, zc) = (2 * rows, 2 * (c1 - c0));
    let mut zoom = vec![0u8; zr * zc];
    for r in 0..zr {
        for c in 0..zc {
            zoom[r * zc + c] = px[(r / 2) * cols + c0 + c / 2];
        }
    }
    let zpath = path.with_extension("zoom.png");
    write_gray_png(&zpath, zr, zc, &zoom)
}

/// Development dump of one enhanced image: `enh_K.f32` (row-major little-endian f32),
/// `enh_K.json` (size, grid placement and the true link parts in image pixels), and
/// `mask.f32` once.
#[allow(clippy::too_many_arguments)]
fn dump_raw(
    dir: &std::path::Path,
    k: u64,
    img: &catena_perception::polar::Image,
    map: &catena_perception::polar::PolarToCartesian,
    pose: &SonarPose,
    world: &World,
    dims: &catena_perception::config::LinkDimensions,
    part_height_m: f64,
) -> anyhow::Result<()> {
    let bytes: Vec<u8> = img.data.iter().flat_map(|v| v.to_le_bytes()).collect();
    catena_sim::truth::write_atomic(&dir.join(format!("enh_{k:05}.f32")), &bytes)?;
    let mask = dir.join("mask.f32");
    if !mask.exists() {
        let m: Vec<u8> = map
            .mask()
            .data
            .iter()
            .flat_map(|v| v.to_le_bytes())
            .collect();
        catena_sim::truth::write_atomic(&mask, &m)?;
    }
    let grid = map.grid();
    let (hx, hy) = pose.horizontal_axes();
    let o = pose.sonar_origin_ned();
    let z = pose.seabed_z_ned() - part_height_m;
    let mut parts = Vec::new();
    for l in &world.scene.links {
        for (t, q) in true_parts(l, pose, dims) {
            let w = Vector3::new(
                o.x + q[0] * hx[0] + q[1] * hy[0],
                o.y + q[0] * hx[1] + q[1] * hy[1],
                z,
            );
            let im = pose.world_to_image([w.x, w.y, w.z]);
            let (row, col) = grid.sonar_to_pixel(im[0], im[1]);
            let axis = l.rotation * Vector3::x();
            let a = [
                axis.x * hx[0] + axis.y * hx[1],
                axis.x * hy[0] + axis.y * hy[1],
            ];
            parts.push(serde_json::json!({
                "link": l.id, "part": t.name(), "row": row, "col": col,
                "orientation_rad": wrap_axial(a[1].atan2(a[0])),
            }));
        }
    }
    let meta = serde_json::json!({
        "rows": img.rows, "cols": img.cols, "resolution_m": grid.resolution_m,
        "x_top_m": grid.x_top_m, "y_left_m": grid.y_left_m, "parts": parts,
    });
    catena_sim::truth::write_atomic(
        &dir.join(format!("enh_{k:05}.json")),
        serde_json::to_string(&meta)?.as_bytes(),
    )?;
    Ok(())
}

/// Writes an 8-bit grey PNG through a temporary file (never half-written).
fn write_gray_png(
    path: &std::path::Path,
    rows: usize,
    cols: usize,
    px: &[u8],
) -> anyhow::Result<()> {
    let tmp = path.with_extension("png.tmp");
    {
        let file = std::fs::File::create(&tmp)?;
        let mut enc = png::Encoder::new(std::io::BufWriter::new(file), cols as u32, rows as u32);
        enc.set_color(png::ColorType::Grayscale);
        enc.set_depth(png::BitDepth::Eight);
        let mut w = enc.write_header()?;
        w.write_image_data(px)?;
    }
    std::fs::rename(&tmp, path)?;
    Ok(())
}
