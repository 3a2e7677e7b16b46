//! FLS image formation by ray casting.
//!
//! For every beam, `azimuth_subrays x elevation_rays` rays leave the sonar origin across the
//! beam width and across 1.8 x the elevation aperture. Each ray stops at the first surface it
//! meets (so objects cast acoustic shadows) and returns an energy
//! `pattern(el) * dOmega * sigma(beta) / cos(beta)` (backscatter per unit area times the
//! area `r^2 dOmega / cos(beta)` a ray covers, see [`BackscatterConfig`]). Consecutive rays of
//! one fan that hit the same continuous surface spread their energy over the range interval
//! between them, so a grazing seabed fills every range bin and a surface facing the sonar
//! piles its energy into one or two bins (bright). All elevations land in the same range
//! profile: elevation ambiguity. Then, per beam: the pulse (range PSF), cross-talk, spreading
//! and absorption loss, TVG, fan taper, noise (see [`crate::noise`]) and log compression to
//! u8 (0..255 ~ 0..80 dB, like ARIS).

use catena_bus::msg::{FlsFrameHeader, FLS_MAX_BEAMS};
use nalgebra::{Isometry3, Matrix3, Vector3};
use rand::RngCore;

use super::config::{BackscatterConfig, FlsConfig, FlsConfigError};
use crate::noise::{self, QuantileTable};
use crate::scene::{Hit, HitKind, PreparedLink, Scene, Shape};

/// Dynamic range of the u8 image: 0..255 maps to 0..`IMAGE_DB_RANGE` dB (ARIS: 80 dB).
pub const IMAGE_DB_RANGE: f64 = 80.0;

/// Rays span this multiple of the -3 dB elevation aperture (the two-way beam pattern falls to
/// -32 dB at the edge of the cast fan, so the seabed fades in instead of starting at a line).
const FAN_SPAN: f64 = 1.8;

/// One rendered frame, polar, in the bus layout.
#[derive(Debug, Clone, PartialEq)]
pub struct FlsImage {
    /// `samples[sample * num_beams + beam]`, beam 0 the right-most (starboard) beam;
    /// 0..255 ~ 0..80 dB.
    pub samples: Vec<u8>,
    pub num_beams: usize,
    pub num_samples: usize,
    /// Bearing of each beam centre, + starboard, beam 0 first, rad.
    pub beam_bearing_rad: Vec<f64>,
    /// Range window, m: sample `i` is centred at `start + (i + 0.5) * (end - start) / n`.
    pub range_start_m: f64,
    pub range_end_m: f64,
    pub elevation_aperture_rad: f64,
    /// Tilt below the horizontal, rad.
    pub tilt_rad: f64,
    /// Simulated time of the ping, s.
    pub time_s: f64,
}

impl FlsImage {
    /// Intensity of `beam` at range sample `sample`.
    pub fn at(&self, beam: usize, sample: usize) -> u8 {
        self.samples[sample * self.num_beams + beam]
    }

    /// Centre range of sample `i`, m.
    pub fn sample_range_m(&self, i: usize) -> f64 {
        self.range_start_m
            + (i as f64 + 0.5) * (self.range_end_m - self.range_start_m) / self.num_samples as f64
    }

    /// Bus header with the geometry of this frame filled in (beams, window, aperture, tilt);
    /// the caller sets `header`, `frame_index`, `mounting` and the navigation fields.
    pub fn header(&self) -> FlsFrameHeader {
        let mut h = FlsFrameHeader {
            num_beams: self.num_beams.min(FLS_MAX_BEAMS) as u32,
            num_samples: self.num_samples as u32,
            range_start_m: self.range_start_m,
            range_end_m: self.range_end_m,
            elevation_aperture_rad: self.elevation_aperture_rad,
            tilt_rad: self.tilt_rad,
            ..FlsFrameHeader::default()
        };
        for (dst, b) in h.beam_bearing_rad.iter_mut().zip(&self.beam_bearing_rad) {
            *dst = *b as f32;
        }
        h
    }
}

/// A precomputed ray of the fan, sonar frame.
#[derive(Debug, Clone, Copy)]
struct FanRay {
    dir: Vector3<f64>,
    /// Beam pattern times solid angle, sr.
    weight: f64,
}

/// The simulated sonar: configuration plus everything precomputed from it.
#[derive(Debug, Clone)]
pub struct FlsRenderer {
    cfg: FlsConfig,
    bearings: Vec<f64>,
    /// Per beam: (most starboard, most port) bearing of its rays, rad.
    beam_span: Vec<(f64, f64)>,
    /// `rays[(beam * az + k) * el + j]`.
    rays: Vec<FanRay>,
    /// One fan per beam along its centre bearing, weighted for the whole beam: used for
    /// beams in which no link or object can appear (the seabed varies slowly across a beam).
    centre_rays: Vec<FanRay>,
    el_min: f64,
    el_max: f64,
    /// Per sample: linear gain (system gain, TVG, spreading and absorption).
    range_gain: Vec<f32>,
    /// Per sample: mean electronic noise intensity.
    noise_level: Vec<f32>,
    /// Per beam: fan taper and ripple, linear.
    beam_gain: Vec<f32>,
    /// Range point-spread function (odd length, sums to 1).
    psf: Vec<f32>,
    crosstalk: [f32; 3],
    arc: f32,
    speckle: QuantileTable,
    expo: QuantileTable,
    /// Threads a frame is rendered on (the caller's included); any count gives the same bytes.
    threads: usize,
}

/// A link or object that may be seen in a frame, with its bounding cone in the sonar frame.
#[derive(Debug, Clone, Copy)]
struct Candidate {
    /// Bearing and elevation intervals the bounding sphere can cover, rad.
    brg_lo: f64,
    brg_hi: f64,
    el_lo: f64,
    el_hi: f64,
}

const EVERYWHERE: Candidate = Candidate {
    brg_lo: f64::NEG_INFINITY,
    brg_hi: f64::INFINITY,
    el_lo: f64::NEG_INFINITY,
    el_hi: f64::INFINITY,
};

fn bounding_cone(c_s: &Vector3<f64>, radius: f64) -> Candidate {
    let dist = c_s.norm();
    if dist <= radius * 1.0001 {
        return EVERYWHERE;
    }
    let alpha = (radius / dist).asin();
    let el = (c_s.z / dist).clamp(-1.0, 1.0).asin();
    let brg = c_s.y.atan2(c_s.x);
    if el.abs() + alpha >= std::f64::consts::FRAC_PI_2 {
        return EVERYWHERE;
    }
    // Longitude half-width of a spherical cap of radius alpha centred at latitude el.
    let beta = (alpha.sin() / el.cos()).min(1.0).asin();
    Candidate {
        brg_lo: brg - beta,
        brg_hi: brg + beta,
        el_lo: el - alpha,
        el_hi: el + alpha,
    }
}

/// What every beam of one frame shares: the sonar pose and the surfaces that can appear.
struct Frame<'a> {
    scene: &'a Scene,
    /// Links that may appear, nearest first, with their bounding cones and glint factors.
    links: Vec<(PreparedLink, Candidate, f64)>,
    /// Objects present at the ping (index into `scene.objects`), with their bounding cones.
    objects: Vec<(usize, Shape, Candidate)>,
    /// Sonar -> world rotation and the sonar origin in the world, NED m.
    rot: Matrix3<f64>,
    origin: Vector3<f64>,
    /// Seabed plane seen from the sonar: a ray `d` (sonar frame) meets it at
    /// `t = num / (n_s . d)`; `seabed_normal` faces the sonar (world frame).
    n_s: Vector3<f64>,
    num: f64,
    seabed_normal: Vector3<f64>,
    /// Rays stop here, m.
    max_t: f64,
}

/// Per-thread buffers of [`FlsRenderer::trace_beam`], reused from beam to beam.
struct BeamScratch {
    beam_links: Vec<usize>,
    beam_objs: Vec<usize>,
    hits: Vec<(f64, u32, f64, f64)>,
    first_hits: Vec<(f64, u32, f64, f64)>,
    need: Vec<bool>,
}

impl BeamScratch {
    fn new(nel: usize) -> BeamScratch {
        BeamScratch {
            beam_links: Vec::new(),
            beam_objs: Vec::new(),
            hits: Vec::with_capacity(nel),
            first_hits: Vec::with_capacity(nel),
            need: Vec::with_capacity(nel),
        }
    }
}

/// Beams per unit of work handed to a render thread.
const BEAM_CHUNK: usize = 8;

/// Runs `work(first_beam, chunk)` over `data`, beam-major with `n` values per beam, cut into
/// chunks of [`BEAM_CHUNK`] beams, on up to `threads` threads (the calling one included),
/// each taking the next chunk when it is free. Every chunk is written by one call from
/// read-only inputs, so the result is the same for any thread count; a thread that cannot be
/// started leaves its share to the others.
fn for_each_beam_chunk<T: Send>(
    threads: usize,
    data: &mut [T],
    n: usize,
    work: impl Fn(usize, &mut [T]) + Sync,
) {
    let chunks = data
        .chunks_mut((BEAM_CHUNK * n).max(1))
        .enumerate()
        .map(|(i, c)| (i * BEAM_CHUNK, c));
    if threads <= 1 {
        for (first, chunk) in chunks {
            work(first, chunk);
        }
        return;
    }
    let queue = std::sync::Mutex::new(chunks);
    let run = || loop {
        // A poisoned lock means another thread panicked; the scope re-raises that panic.
        let next = match queue.lock() {
            Ok(mut q) => q.next(),
            Err(_) => None,
        };
        match next {
            Some((first, chunk)) => work(first, chunk),
            None => break,
        }
    };
    std::thread::scope(|s| {
        for _ in 1..threads {
            if std::thread::Builder::new()
                .name("fls-render-beams".into())
                .spawn_scoped(s, run)
                .is_err()
            {
                break;
            }
        }
        run();
    });
}

/// The default thread count of a renderer: the machine's parallelism, at most 4.
fn default_threads() -> usize {
    std::thread::available_parallelism().map_or(1, |n| n.get().min(4))
}

/// Surface id of a hit, for the continuity test between neighbouring rays.
fn surface_id(kind: HitKind) -> u32 {
    match kind {
        HitKind::Seabed => 1,
        HitKind::Link(i) => 2 + i as u32,
        HitKind::Object(i) => 0x8000_0000 | i as u32,
    }
}

impl FlsRenderer {
    /// Validates `cfg` and precomputes the fan of rays and the gain tables.
    pub fn new(cfg: FlsConfig) -> Result<FlsRenderer, FlsConfigError> {
        cfg.validate()?;
        let bearings = cfg.beam_bearing_rad();
        let edges = cfg.beams.beam_edges_rad();
        let nb = bearings.len();
        let naz = cfg.azimuth_subrays;
        let nel = cfg.elevation_rays;
        let half_ap = 0.5 * cfg.elevation_aperture_rad;
        let el_max = FAN_SPAN * half_ap;
        let el_min = -el_max;
        let del = (el_max - el_min) / nel as f64;
        let mut rays = Vec::with_capacity(nb * naz * nel);
        let mut beam_span = Vec::with_capacity(nb);
        // Ray weights are fractions of the nominal solid angle of one beam (mean beam width x
        // aperture), so a unit-intensity return fills one beam with backscatter 1.
        let mean_width = edges.iter().map(|e| (e.0 - e.1).abs()).sum::<f64>() / nb as f64;
        let beam_solid_angle = mean_width * cfg.elevation_aperture_rad;
        let mut centre_rays = Vec::with_capacity(nb * nel);
        for (beam, &(stbd, port)) in edges.iter().enumerate() {
            let width = (stbd - port).abs();
            for j in 0..nel {
                let el = el_min + (j as f64 + 0.5) * del;
                let brg = bearings[beam];
                let pattern = (-std::f64::consts::LN_2 * (el / half_ap).powi(4)).exp();
                centre_rays.push(FanRay {
                    dir: Vector3::new(el.cos() * brg.cos(), el.cos() * brg.sin(), el.sin()),
                    weight: pattern * del * width * el.cos() / beam_solid_angle,
                });
            }
            let daz = width / naz as f64;
            let mut lo = f64::INFINITY;
            let mut hi = f64::NEG_INFINITY;
            for k in 0..naz {
                let brg = stbd + (port - stbd) * (k as f64 + 0.5) / naz as f64;
                lo = lo.min(brg);
                hi = hi.max(brg);
                for j in 0..nel {
                    let el = el_min + (j as f64 + 0.5) * del;
                    // Two-way elevation pattern: super-Gaussian, -3 dB at +-aperture/2.
                    let pattern = (-std::f64::consts::LN_2 * (el / half_ap).powi(4)).exp();
                    rays.push(FanRay {
                        dir: Vector3::new(el.cos() * brg.cos(), el.cos() * brg.sin(), el.sin()),
                        weight: pattern * del * daz * el.cos() / beam_solid_angle,
                    });
                }
            }
            beam_span.push((lo, hi));
        }
        let b = &cfg.backscatter;
        let n = cfg.num_samples;
        let bin = cfg.sample_len_m();
        let tvg_db = |r: f64| b.tvg_db_per_decade * r.log10() + 2.0 * b.tvg_absorption_db_per_m * r;
        let mut range_gain = Vec::with_capacity(n);
        let mut noise_level = Vec::with_capacity(n);
        for i in 0..n {
            let r = cfg.range_start_m + (i as f64 + 0.5) * bin;
            let db = b.gain_db + tvg_db(r) - 2.0 * b.absorption_db_per_m * r;
            range_gain.push((10f64.powf(db / 10.0) / (r * r)) as f32);
            let ndb = cfg.noise.noise_floor_db + tvg_db(r) - tvg_db(1.0);
            noise_level.push(10f64.powf(ndb / 10.0) as f32);
        }
        let max_brg = bearings.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        let beam_gain = bearings
            .iter()
            .enumerate()
            .map(|(i, brg)| {
                let db = -cfg.noise.fan_edge_loss_db * (brg / max_brg).powi(2)
                    + noise::beam_ripple_db(i, cfg.noise.beam_gain_ripple_db);
                10f64.powf(db / 10.0) as f32
            })
            .collect();
        // Gaussian range PSF with the configured FWHM, in bins.
        let sigma = b.range_resolution_m / bin / 2.3548;
        let psf = if sigma < 0.2 {
            vec![1.0]
        } else {
            let half = (3.0 * sigma).ceil() as i64;
            let w: Vec<f64> = (-half..=half)
                .map(|k| (-0.5 * (k as f64 / sigma).powi(2)).exp())
                .collect();
            let s: f64 = w.iter().sum();
            w.iter().map(|v| (v / s) as f32).collect()
        };
        let db_lin = |db: f64| {
            if db <= -199.0 {
                0.0
            } else {
                10f64.powf(db / 10.0) as f32
            }
        };
        let crosstalk = [
            db_lin(cfg.noise.crosstalk_db[0]),
            db_lin(cfg.noise.crosstalk_db[1]),
            db_lin(cfg.noise.crosstalk_db[2]),
        ];
        let arc = db_lin(cfg.noise.arc_db);
        let speckle = QuantileTable::speckle(cfg.noise.speckle_looks, cfg.noise.pixel_jitter_db);
        Ok(FlsRenderer {
            bearings,
            beam_span,
            rays,
            centre_rays,
            el_min,
            el_max,
            range_gain,
            noise_level,
            beam_gain,
            psf,
            crosstalk,
            arc,
            speckle,
            expo: QuantileTable::exponential(),
            threads: default_threads(),
            cfg,
        })
    }

    /// Renders frames on `threads` threads (at least 1; default: the available parallelism,
    /// at most 4). The images do not depend on it.
    pub fn with_threads(mut self, threads: usize) -> FlsRenderer {
        self.threads = threads.max(1);
        self
    }

    pub fn config(&self) -> &FlsConfig {
        &self.cfg
    }

    /// Bearings of the beam centres, bus order, rad.
    pub fn beam_bearing_rad(&self) -> &[f64] {
        &self.bearings
    }

    /// Links whose centre lies inside the sonar's footprint (see [`links_in_footprint`]).
    pub fn links_in_footprint(
        &self,
        scene: &Scene,
        sonar_pose_world: &Isometry3<f64>,
    ) -> Vec<usize> {
        links_in_footprint(scene, sonar_pose_world, &self.cfg)
    }

    /// Renders one frame with noise. `sonar_pose_world` maps the sonar frame to the world
    /// (use [`FlsConfig::sonar_pose_world`]); moving objects are taken where they are at
    /// `time_s`. Every random draw comes from `rng`: the same seed gives the same bytes.
    pub fn render<R: RngCore + ?Sized>(
        &self,
        scene: &Scene,
        sonar_pose_world: &Isometry3<f64>,
        time_s: f64,
        rng: &mut R,
    ) -> FlsImage {
        let clean = self.trace(scene, sonar_pose_world, time_s, Some(&mut *rng));
        let samples = self.finish(clean, Some(rng));
        self.image(samples, time_s)
    }

    /// Renders the expected image: the same geometry and gains, no random term (speckle,
    /// noise, glint flicker, flashes, particles); the noise floor enters with its mean.
    pub fn render_noiseless(
        &self,
        scene: &Scene,
        sonar_pose_world: &Isometry3<f64>,
        time_s: f64,
    ) -> FlsImage {
        let clean = self.trace(
            scene,
            sonar_pose_world,
            time_s,
            None::<&mut rand_chacha::ChaCha8Rng>,
        );
        let samples = self.finish::<rand_chacha::ChaCha8Rng>(clean, None);
        self.image(samples, time_s)
    }

    fn image(&self, samples: Vec<u8>, time_s: f64) -> FlsImage {
        FlsImage {
            samples,
            num_beams: self.bearings.len(),
            num_samples: self.cfg.num_samples,
            beam_bearing_rad: self.bearings.clone(),
            range_start_m: self.cfg.range_start_m,
            range_end_m: self.cfg.range_end_m,
            elevation_aperture_rad: self.cfg.elevation_aperture_rad,
            tilt_rad: self.cfg.tilt_rad(),
            time_s,
        }
    }

    /// Casts every ray and accumulates the clean returns: `acc[beam * n + sample]`, linear,
    /// before range gain.
    fn trace<R: RngCore + ?Sized>(
        &self,
        scene: &Scene,
        pose: &Isometry3<f64>,
        time_s: f64,
        mut rng: Option<&mut R>,
    ) -> Vec<f32> {
        let nb = self.bearings.len();
        let n = self.cfg.num_samples;
        let nel = self.cfg.elevation_rays;
        let bin = self.cfg.sample_len_m();
        let max_t = self.cfg.range_end_m + 2.0 * bin;
        let rot: Matrix3<f64> = *pose.rotation.to_rotation_matrix().matrix();
        let origin = pose.translation.vector;
        let to_sonar = |p: &Vector3<f64>| rot.transpose() * (p - origin);
        let fan_lo = self.beam_span.iter().fold(f64::INFINITY, |m, s| m.min(s.0));
        let fan_hi = self
            .beam_span
            .iter()
            .fold(f64::NEG_INFINITY, |m, s| m.max(s.1));
        let nz = &self.cfg.noise;

        // Links that can appear in this frame, with their glint factor.
        let mut links: Vec<(PreparedLink, Candidate, f64)> = Vec::new();
        for (i, link) in scene.links.iter().enumerate() {
            let radius = 0.5 * link.outer_length_m + link.growth_m.max(0.0);
            let c_s = to_sonar(&link.center_ned_m);
            if c_s.norm() - radius > max_t {
                continue;
            }
            let cand = bounding_cone(&c_s, radius);
            if cand.brg_hi < fan_lo || cand.brg_lo > fan_hi {
                continue;
            }
            let dist = c_s.norm();
            if dist > radius {
                let el = (c_s.z / dist).asin();
                let alpha = (radius / dist).asin();
                if el + alpha < self.el_min || el - alpha > self.el_max {
                    continue;
                }
            }
            let glint = match rng.as_deref_mut() {
                Some(r) => {
                    let mut db = nz.glint_flicker_db * noise::normal(r);
                    if noise::uniform(r) < nz.flash_probability {
                        db += nz.flash_gain_db;
                    }
                    10f64.powf(db / 10.0)
                }
                None => 1.0,
            };
            links.push((link.prepare(i), cand, glint));
        }
        // Nearest first: an early hit shortens the ray and rejects the links behind it.
        links.sort_by(|a, b| {
            let da = to_sonar(&a.0.center_ned_m).norm();
            let db = to_sonar(&b.0.center_ned_m).norm();
            da.total_cmp(&db).then(a.0.index.cmp(&b.0.index))
        });
        // Objects present at time_s.
        let mut objects: Vec<(usize, Shape, Candidate)> = Vec::new();
        for (i, obj) in scene.objects.iter().enumerate() {
            let Some(shape) = obj.shape_at(time_s) else {
                continue;
            };
            let (c, r) = shape.bounding_sphere();
            let c_s = to_sonar(&c);
            if c_s.norm() - r > max_t {
                continue;
            }
            let cand = bounding_cone(&c_s, r);
            if cand.brg_hi < fan_lo || cand.brg_lo > fan_hi {
                continue;
            }
            objects.push((i, shape, cand));
        }

        // Seabed plane n_w . p = depth (n_w = (-sx, -sy, 1)) seen from the sonar: a ray d
        // (sonar frame) meets it at t = num / (n_s . d), with incidence cos = |n_s . d| / |n_w|.
        let sb = &scene.seabed;
        let n_w = Vector3::new(-sb.slope[0], -sb.slope[1], 1.0);
        let n_s = rot.transpose() * n_w;
        let inv_nw = 1.0 / n_w.norm();
        let num = sb.depth_at(origin.x, origin.y) - origin.z;
        let seabed_normal = if num >= 0.0 {
            -n_w * inv_nw
        } else {
            n_w * inv_nw
        };

        let frame = Frame {
            scene,
            links,
            objects,
            rot,
            origin,
            n_s,
            num,
            seabed_normal,
            max_t,
        };
        let mut acc = vec![0.0f32; nb * n];
        for_each_beam_chunk(self.threads, &mut acc, n, |first_beam, chunk| {
            let mut scratch = BeamScratch::new(nel);
            for (i, out) in chunk.chunks_mut(n).enumerate() {
                self.trace_beam(&frame, first_beam + i, out, &mut scratch);
            }
        });
        // Transient particles (no shadow), uniformly in the window.
        if let Some(r) = rng {
            let count = noise::poisson(r, nz.particles_per_frame);
            for _ in 0..count {
                let beam = (noise::uniform(r) * nb as f64) as usize % nb;
                let s = (noise::uniform(r) * n as f64) as usize % n;
                let db = nz.particle_level_db + 4.0 * noise::normal(r);
                let level =
                    10f64.powf(db / 10.0) as f32 / self.range_gain[s].max(f32::MIN_POSITIVE);
                let len = 1 + (noise::uniform(r) * 3.0) as usize;
                for ds in 0..len {
                    if s + ds < n {
                        acc[beam * n + s + ds] += level;
                    }
                }
            }
        }
        acc
    }

    /// Casts the rays of one beam into `out` (its `num_samples` range bins).
    fn trace_beam(&self, f: &Frame<'_>, beam: usize, out: &mut [f32], scratch: &mut BeamScratch) {
        let naz = self.cfg.azimuth_subrays;
        let nel = self.cfg.elevation_rays;
        let start = self.cfg.range_start_m;
        let bin = self.cfg.sample_len_m();
        let b = &self.cfg.backscatter;
        let (scene, links, objects) = (f.scene, &f.links, &f.objects);
        let (rot, origin, n_s, num, seabed_normal, max_t) =
            (f.rot, f.origin, f.n_s, f.num, f.seabed_normal, f.max_t);
        let sb = &scene.seabed;
        let del = (self.el_max - self.el_min) / nel as f64;
        let BeamScratch {
            beam_links,
            beam_objs,
            hits,
            first_hits,
            need,
        } = scratch;
        let (lo, hi) = self.beam_span[beam];
        beam_links.clear();
        beam_links.extend(
            (0..links.len()).filter(|&k| links[k].1.brg_hi >= lo && links[k].1.brg_lo <= hi),
        );
        beam_objs.clear();
        beam_objs.extend(
            (0..objects.len()).filter(|&k| objects[k].2.brg_hi >= lo && objects[k].2.brg_lo <= hi),
        );
        let nsub = if beam_links.is_empty() && beam_objs.is_empty() {
            1
        } else {
            naz
        };
        // Elevation rays that may meet a link or an object of this beam: only those are
        // cast for every sub-ray; elsewhere (open seabed, water) the sub-rays reuse the
        // first sub-ray's hit, which differs by a fraction of a beam width.
        if nsub > 1 {
            need.clear();
            need.resize(nel, false);
            let cands = beam_links
                .iter()
                .map(|&k| &links[k].1)
                .chain(beam_objs.iter().map(|&k| &objects[k].2));
            for c in cands {
                let j0 = ((c.el_lo - self.el_min) / del).floor() - 1.0;
                let j1 = ((c.el_hi - self.el_min) / del).ceil() + 1.0;
                let j0 = j0.clamp(0.0, nel as f64) as usize;
                let j1 = j1.clamp(0.0, nel as f64) as usize;
                for flag in &mut need[j0..j1] {
                    *flag = true;
                }
            }
        }
        for k in 0..nsub {
            if k == 1 {
                std::mem::swap(hits, first_hits);
            }
            hits.clear();
            let fan = if nsub == 1 {
                &self.centre_rays[beam * nel..(beam + 1) * nel]
            } else {
                &self.rays[(beam * naz + k) * nel..(beam * naz + k + 1) * nel]
            };
            for (j, ray) in fan.iter().enumerate() {
                if k > 0 && !need[j] {
                    hits.push(first_hits[j]);
                    continue;
                }
                let d = rot * ray.dir;
                let mut best: Option<Hit> = None;
                let mut glint = 1.0;
                // The seabed first (cheap): links and objects behind it are then rejected
                // by their bounding spheres.
                let den = n_s.dot(&ray.dir);
                let t_seabed = if den.abs() > 1e-12 { num / den } else { -1.0 };
                let seabed_hit = t_seabed > 1e-6 && t_seabed <= max_t;
                let mut limit = if seabed_hit { t_seabed } else { max_t };
                // Elevation of this ray (all rays of index j share it).
                let el = self.el_min + (j as f64 + 0.5) * del;
                for &li in beam_links.iter() {
                    let c = &links[li].1;
                    if el < c.el_lo || el > c.el_hi {
                        continue;
                    }
                    if let Some(h) = links[li].0.intersect(&origin, &d, limit) {
                        limit = h.t;
                        glint = links[li].2;
                        best = Some(h);
                    }
                }
                for &oi in beam_objs.iter() {
                    let (idx, shape, _) = &objects[oi];
                    if let Some((t, nrm)) = shape.intersect(&origin, &d, limit) {
                        let obj = &scene.objects[*idx];
                        limit = t;
                        glint = 1.0;
                        best = Some(Hit {
                            t,
                            normal: if nrm.dot(&d) > 0.0 { -nrm } else { nrm },
                            kind: HitKind::Object(*idx),
                            reflectivity: obj.reflectivity,
                            roughness: obj.roughness,
                        });
                    }
                }
                if seabed_hit && best.is_none() {
                    let p = origin + d * t_seabed;
                    best = Some(Hit {
                        t: t_seabed,
                        normal: seabed_normal,
                        kind: HitKind::Seabed,
                        reflectivity: sb.reflectivity_at(p.x, p.y),
                        roughness: sb.roughness,
                    });
                }
                match best {
                    Some(h) => {
                        let cos_b = -h.normal.dot(&d);
                        let e = ray.weight * backscatter_over_cos(b, &h, cos_b, glint);
                        let gap = match h.kind {
                            // A plane is continuous between any two of its hits.
                            HitKind::Seabed => f64::INFINITY,
                            HitKind::Link(i) => scene.links[i].bar_diameter_m,
                            HitKind::Object(_) => 0.3,
                        };
                        hits.push((h.t, surface_id(h.kind), e, gap));
                    }
                    None => hits.push((f64::INFINITY, 0, 0.0, 0.0)),
                }
            }
            // Spread each ray's energy over half the way to its neighbours on the same surface.
            for j in 0..hits.len() {
                let (t, id, e, gap) = hits[j];
                if id == 0 || e <= 0.0 {
                    continue;
                }
                let mut r_lo = t;
                let mut r_hi = t;
                for nbr in [j.wrapping_sub(1), j + 1] {
                    if let Some(&(tn, idn, _, _)) = hits.get(nbr) {
                        if idn == id && (tn - t).abs() < gap {
                            let m = 0.5 * (t + tn);
                            r_lo = r_lo.min(m);
                            r_hi = r_hi.max(m);
                        }
                    }
                }
                deposit(out, (r_lo - start) / bin, (r_hi - start) / bin, e as f32);
            }
        }
    }

    /// PSF, cross-talk, gains, noise and log compression; returns bus-layout u8 samples.
    ///
    /// The random draws are made first, in one sequence (beam by beam: that beam's speckle,
    /// then its exponential noise); the beams are then computed independently from them, on
    /// [`FlsRenderer::with_threads`] threads.
    fn finish<R: RngCore + ?Sized>(&self, acc: Vec<f32>, rng: Option<&mut R>) -> Vec<u8> {
        let nb = self.bearings.len();
        let n = self.cfg.num_samples;
        // Range PSF.
        let acc = if self.psf.len() > 1 {
            let half = self.psf.len() / 2;
            let mut out = vec![0.0f32; nb * n];
            for_each_beam_chunk(self.threads, &mut out, n, |first_beam, chunk| {
                for (i, dst) in chunk.chunks_mut(n).enumerate() {
                    let beam = first_beam + i;
                    let src = &acc[beam * n..(beam + 1) * n];
                    for (s, &v) in src.iter().enumerate() {
                        if v == 0.0 {
                            continue;
                        }
                        let lo = s.saturating_sub(half);
                        let hi = (s + half).min(n - 1);
                        let taps = &self.psf[lo + half - s..=hi + half - s];
                        for (d, &w) in dst[lo..=hi].iter_mut().zip(taps) {
                            *d += v * w;
                        }
                    }
                }
            });
            out
        } else {
            acc
        };
        // Arc: the sum over beams of each sample.
        let mut arc = vec![0.0f32; n];
        if self.arc > 0.0 {
            for beam in 0..nb {
                for (a, v) in arc.iter_mut().zip(&acc[beam * n..(beam + 1) * n]) {
                    *a += v;
                }
            }
            for a in arc.iter_mut() {
                *a *= self.arc;
            }
        }
        // Speckle and exponential noise of every sample, beam-major.
        let draws = rng.map(|r| {
            let mut speckle = vec![0.0f32; nb * n];
            let mut expo = vec![0.0f32; nb * n];
            for beam in 0..nb {
                let col = &mut speckle[beam * n..(beam + 1) * n];
                for s in (0..n).step_by(2) {
                    let (u0, u1) = noise::two_u32(r);
                    col[s] = self.speckle.value(u0);
                    if s + 1 < n {
                        col[s + 1] = self.speckle.value(u1);
                    }
                }
                for e in &mut expo[beam * n..(beam + 1) * n] {
                    *e = self.expo.value(r.next_u32());
                }
            }
            (speckle, expo)
        });
        let a = self.cfg.noise.range_correlation as f32;
        let c = self.cfg.noise.beam_correlation as f32;
        let norm = 1.0 / (1.0 + a + c);
        let to_count = (10.0 / std::f64::consts::LN_10 * 255.0 / IMAGE_DB_RANGE) as f32;
        let ones = vec![1.0f32; n];
        let mut beam_major = vec![0u8; nb * n];
        for_each_beam_chunk(self.threads, &mut beam_major, n, |first_beam, chunk| {
            let mut xbuf = vec![0.0f32; n];
            for (i, dst) in chunk.chunks_mut(n).enumerate() {
                let beam = first_beam + i;
                // Own return, arc and leakage from the neighbouring beams, times the gains.
                let gb = self.beam_gain[beam];
                for ((x, &o), (&a, &g)) in xbuf
                    .iter_mut()
                    .zip(&acc[beam * n..(beam + 1) * n])
                    .zip(arc.iter().zip(&self.range_gain))
                {
                    *x = (o + a) * g * gb;
                }
                for (k, &ct) in self.crosstalk.iter().enumerate() {
                    if ct == 0.0 {
                        continue;
                    }
                    let d = k + 1;
                    for nbr in [beam.wrapping_sub(d), beam + d] {
                        if nbr < nb {
                            let f = ct * gb;
                            for ((x, &v), &g) in xbuf
                                .iter_mut()
                                .zip(&acc[nbr * n..(nbr + 1) * n])
                                .zip(&self.range_gain)
                            {
                                *x += f * v * g;
                            }
                        }
                    }
                }
                // Speckle correlated along range (previous sample) and across beams (the
                // previous beam's raw speckle; 1 before the first beam).
                let noise = draws.as_ref().map(|(speckle, expo)| {
                    let prev_col = match beam.checked_sub(1) {
                        Some(p) => &speckle[p * n..(p + 1) * n],
                        None => &ones[..],
                    };
                    (
                        &speckle[beam * n..(beam + 1) * n],
                        prev_col,
                        &expo[beam * n..(beam + 1) * n],
                    )
                });
                let mut prev_s = 1.0f32;
                for s in 0..n {
                    let y = xbuf[s];
                    let intensity = match noise {
                        Some((col, prev_col, expo)) => {
                            let raw = col[s];
                            let sp = (raw + a * prev_s + c * prev_col[s]) * norm;
                            prev_s = raw;
                            y * sp + self.noise_level[s] * expo[s]
                        }
                        None => y + self.noise_level[s],
                    };
                    let v = if intensity > 0.0 {
                        fast_ln(intensity) * to_count + 0.5
                    } else {
                        0.0
                    };
                    dst[s] = v.clamp(0.0, 255.0) as u8;
                }
            }
        });
        // Bus layout: sample-major.
        let mut out = vec![0u8; nb * n];
        for (beam, col) in beam_major.chunks_exact(n).enumerate() {
            for (s, &v) in col.iter().enumerate() {
                out[s * nb + beam] = v;
            }
        }
        out
    }
}

/// Natural logarithm of a positive, finite `x`, to about 2e-4 (0.001 dB, far below the
/// 0.31 dB quantum of the u8 image): the exponent from the bits, log2 of the mantissa in
/// [1, 2) from a least-squares quartic.
#[inline]
fn fast_ln(x: f32) -> f32 {
    let bits = x.to_bits();
    let e = ((bits >> 23) & 0xff) as i32 - 127;
    let m = f32::from_bits((bits & 0x007f_ffff) | 0x3f80_0000) - 1.0;
    let p = m * (1.438_545_4 + m * (-0.678_071_5 + m * (0.323_610_5 + m * -0.084_273_16)));
    (e as f32 + p) * std::f32::consts::LN_2
}

/// `sigma(beta) / cos(beta)` of the surface hit (see [`BackscatterConfig`]); `glint` scales
/// the specular lobe (per-link flicker and flashes).
#[inline]
fn backscatter_over_cos(b: &BackscatterConfig, h: &Hit, cos_b: f64, glint: f64) -> f64 {
    if cos_b <= 0.0 {
        return 0.0;
    }
    let k = h.roughness.clamp(0.0, 1.0);
    let w = b.specular_lobe_rad * (1.0 + 4.0 * k);
    // beta^2 ~ 2 (1 - cos beta) (exact to 1 % up to 30 deg, where the lobe is negligible).
    let beta2 = 2.0 * (1.0 - cos_b);
    let x = beta2 / (2.0 * w * w);
    let spec = if x > 30.0 {
        0.0
    } else {
        (1.0 - k) * b.specular_gain * (-x).exp() / (std::f64::consts::TAU * w * w)
    };
    h.reflectivity * (k * cos_b + glint * spec / cos_b.max(0.05))
}

/// Adds energy `e` spread uniformly over the range interval `[u_lo, u_hi]` (in bins; bin `k`
/// covers `[k, k + 1)`), at least one bin wide, to `out`.
#[inline]
fn deposit(out: &mut [f32], u_lo: f64, u_hi: f64, e: f32) {
    let (mut lo, mut hi) = (u_lo, u_hi);
    if hi - lo < 1.0 {
        let mid = 0.5 * (lo + hi);
        lo = mid - 0.5;
        hi = mid + 0.5;
    }
    let n = out.len() as f64;
    if hi <= 0.0 || lo >= n {
        return;
    }
    let scale = e as f64 / (hi - lo);
    let k0 = lo.max(0.0).floor() as usize;
    let k1 = (hi.min(n).ceil() as usize).min(out.len());
    for (k, slot) in out.iter_mut().enumerate().take(k1).skip(k0) {
        let a = lo.max(k as f64);
        let b = hi.min(k as f64 + 1.0);
        if b > a {
            *slot += (scale * (b - a)) as f32;
        }
    }
}

/// Indices (sorted) of the links of `scene` whose centre lies inside the footprint of the
/// sonar at `sonar_pose_world`: slant range inside the window, bearing between the outer beam
/// edges, elevation within +-aperture/2. Purely geometric (occlusion is not considered).
pub fn links_in_footprint(
    scene: &Scene,
    sonar_pose_world: &Isometry3<f64>,
    cfg: &FlsConfig,
) -> Vec<usize> {
    let edges = cfg.beams.beam_edges_rad();
    let lo = edges.iter().fold(f64::INFINITY, |m, e| m.min(e.1));
    let hi = edges.iter().fold(f64::NEG_INFINITY, |m, e| m.max(e.0));
    let half_ap = 0.5 * cfg.elevation_aperture_rad;
    let inv = sonar_pose_world.inverse();
    let mut out: Vec<usize> = scene
        .links
        .iter()
        .enumerate()
        .filter_map(|(i, l)| {
            let p = inv.transform_point(&l.center_ned_m.into());
            let r = p.coords.norm();
            if !(r >= cfg.range_start_m && r <= cfg.range_end_m) {
                return None;
            }
            let brg = p.y.atan2(p.x);
            let el = (p.z / r).asin();
            (brg >= lo && brg <= hi && el.abs() <= half_ap).then_some(i)
        })
        .collect();
    out.sort_unstable();
    out
}

#[cfg(test)]
mod unit_tests {
    use super::*;

    #[test]
    fn fast_ln_is_accurate() {
        let mut worst = 0.0f32;
        let mut x = 1e-6f32;
        while x < 1e9 {
            worst = worst.max((fast_ln(x) - x.ln()).abs());
            x *= 1.0137;
        }
        assert!(worst < 2e-4, "worst error {worst}");
    }

    #[test]
    fn deposit_conserves_energy_and_clips_to_the_window() {
        let mut out = vec![0.0f32; 10];
        deposit(&mut out, 2.2, 5.7, 3.5);
        assert!((out.iter().sum::<f32>() - 3.5).abs() < 1e-5);
        assert!(out[0] == 0.0 && out[1] == 0.0 && out[6] == 0.0);
        assert!((out[3] - 1.0).abs() < 1e-5);
        // A point deposit splits between the two nearest bins.
        let mut out = vec![0.0f32; 10];
        deposit(&mut out, 4.25, 4.25, 1.0);
        assert!((out[3] - 0.25).abs() < 1e-6 && (out[4] - 0.75).abs() < 1e-6);
        // Half outside the window: only the inside part lands.
        let mut out = vec![0.0f32; 10];
        deposit(&mut out, 8.0, 12.0, 4.0);
        assert!((out.iter().sum::<f32>() - 2.0).abs() < 1e-5);
    }
}
