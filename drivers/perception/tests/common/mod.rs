//! A small ray-casting FLS for the perception tests: a studless chain lying on a flat,
//! textured seabed, seen by an ARIS-like fan (not the catena simulator — perception never
//! depends on it). Deterministic for a given seed.
//!
//! Geometry (NED, m): seabed plane at `seabed_z`; links of bar diameter d, outer 6d x 3.35d,
//! pitch 4d, alternately flat and on edge, along a straight line. Echoes: every tube surface
//! hit returns `link_reflectivity * max(0, -n.u)`, the seabed `seabed_reflectivity * texture *
//! max(0, -n.u)` unless a link shadows it; the elevation beam pattern is Gaussian; speckle is
//! multiplicative exponential noise per sample; intensities are compressed to u8.

#![allow(dead_code)]

use catena_bus::msg::{FlsFrameHeader, Mounting, FLS_MAX_BEAMS};
use nalgebra::{Isometry3, Rotation3, Translation3, UnitQuaternion, Vector3};
use rand::Rng;
use rand_chacha::ChaCha8Rng;

pub struct SynthLink {
    pub centre: Vector3<f64>,
    /// Centre-line segments (world), each a capsule of radius d/2.
    pub segments: Vec<(Vector3<f64>, Vector3<f64>)>,
    pub radius: f64,
    pub bound: f64,
    /// Long axis (world, horizontal for a straight chain).
    pub axis: Vector3<f64>,
}

pub struct Scene {
    pub seabed_z: f64,
    pub links: Vec<SynthLink>,
    pub link_reflectivity: f64,
    pub seabed_reflectivity: f64,
    pub texture_seed: u64,
}

/// A straight chain of `n` links starting at `start` (NED x, y) heading `heading` (rad), bar
/// diameter `d`, on a seabed at depth `seabed_z`. Even links lie flat, odd ones on edge.
pub fn straight_chain(n: usize, d: f64, start: [f64; 2], heading: f64, seabed_z: f64) -> Scene {
    let l = 6.0 * d;
    let w = 3.35 * d;
    let pitch = 4.0 * d;
    let s = 0.5 * (l - w);
    let c = 0.5 * (w - d);
    // Link-frame centre-line (X along, Y across), 64 points around the stadium.
    let mut outline = Vec::new();
    let arc = 24;
    for i in 0..=arc {
        let b = -std::f64::consts::FRAC_PI_2 + std::f64::consts::PI * i as f64 / arc as f64;
        outline.push((s + c * b.cos(), c * b.sin()));
    }
    for i in 0..=arc {
        let b = std::f64::consts::FRAC_PI_2 + std::f64::consts::PI * i as f64 / arc as f64;
        outline.push((-s + c * b.cos(), c * b.sin()));
    }
    outline.push(outline[0]);
    let axis = Vector3::new(heading.cos(), heading.sin(), 0.0);
    let across_h = Vector3::new(-heading.sin(), heading.cos(), 0.0);
    let down = Vector3::new(0.0, 0.0, 1.0);
    let mut links = Vec::new();
    for k in 0..n {
        let along = 0.5 * l + k as f64 * pitch;
        let flat = k % 2 == 0;
        let across = if flat { across_h } else { -down };
        let height = if flat { 0.5 * d } else { 0.5 * w };
        let centre = Vector3::new(start[0], start[1], seabed_z) + axis * along - down * height;
        let pts: Vec<Vector3<f64>> = outline
            .iter()
            .map(|&(x, y)| centre + axis * x + across * y)
            .collect();
        let segments = pts.windows(2).map(|p| (p[0], p[1])).collect();
        links.push(SynthLink {
            centre,
            segments,
            radius: 0.5 * d,
            bound: 0.5 * l + d,
            axis,
        });
    }
    Scene {
        seabed_z,
        links,
        link_reflectivity: 1.0,
        seabed_reflectivity: 0.12,
        texture_seed: 99,
    }
}

/// Ray (origin o, unit dir u) vs capsule (a, b, radius r): nearest t > 0 and the outward normal.
fn ray_capsule(
    o: &Vector3<f64>,
    u: &Vector3<f64>,
    a: &Vector3<f64>,
    b: &Vector3<f64>,
    r: f64,
) -> Option<(f64, Vector3<f64>)> {
    // Cylinder part.
    let ba = b - a;
    let oa = o - a;
    let baba = ba.dot(&ba);
    let bard = ba.dot(u);
    let baoa = ba.dot(&oa);
    let rdoa = u.dot(&oa);
    let oaoa = oa.dot(&oa);
    let aa = baba - bard * bard;
    let bb = baba * rdoa - baoa * bard;
    let cc = baba * oaoa - baoa * baoa - r * r * baba;
    let h = bb * bb - aa * cc;
    if h < 0.0 {
        return None;
    }
    let t = (-bb - h.sqrt()) / aa;
    let y = baoa + t * bard;
    if y > 0.0 && y < baba && t > 0.0 {
        let p = o + u * t;
        let q = a + ba * (y / baba);
        return Some((t, (p - q) / r));
    }
    // Caps (spheres at the ends).
    let mut best: Option<(f64, Vector3<f64>)> = None;
    for cpt in [a, b] {
        let oc = o - cpt;
        let bq = oc.dot(u);
        let cq = oc.dot(&oc) - r * r;
        let hq = bq * bq - cq;
        if hq >= 0.0 {
            let t = -bq - hq.sqrt();
            if t > 0.0 && best.is_none_or(|(bt, _)| t < bt) {
                best = Some((t, (o + u * t - cpt) / r));
            }
        }
    }
    best
}

impl Scene {
    /// First link hit along the ray.
    fn hit_link(
        &self,
        o: &Vector3<f64>,
        u: &Vector3<f64>,
        max_t: f64,
    ) -> Option<(f64, Vector3<f64>)> {
        let mut best: Option<(f64, Vector3<f64>)> = None;
        for l in &self.links {
            // Bounding sphere.
            let oc = o - l.centre;
            let b = oc.dot(u);
            let c = oc.dot(&oc) - l.bound * l.bound;
            if b * b - c < 0.0 {
                continue;
            }
            for (a, bb) in &l.segments {
                if let Some((t, n)) = ray_capsule(o, u, a, bb, l.radius) {
                    if t < max_t && best.is_none_or(|(bt, _)| t < bt) {
                        best = Some((t, n));
                    }
                }
            }
        }
        best
    }

    /// Persistent seabed texture, mean ~1.
    fn texture(&self, x: f64, y: f64) -> f64 {
        let cell = 0.02;
        let (fx, fy) = (x / cell, y / cell);
        let (ix, iy) = (fx.floor(), fy.floor());
        let (tx, ty) = (fx - ix, fy - iy);
        let hash = |i: f64, j: f64| -> f64 {
            let mut h = (i as i64 as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15)
                ^ (j as i64 as u64).wrapping_mul(0xC2B2_AE3D_27D4_EB4F)
                ^ self.texture_seed;
            h ^= h >> 31;
            h = h.wrapping_mul(0xBF58_476D_1CE4_E5B9);
            h ^= h >> 29;
            (h >> 11) as f64 / (1u64 << 53) as f64
        };
        let v = (1.0 - tx) * (1.0 - ty) * hash(ix, iy)
            + tx * (1.0 - ty) * hash(ix + 1.0, iy)
            + (1.0 - tx) * ty * hash(ix, iy + 1.0)
            + tx * ty * hash(ix + 1.0, iy + 1.0);
        0.4 + 1.2 * v
    }
}

/// The FLS: bearings (bus order: beam 0 starboard-most), range window, aperture, mounting.
pub struct Fls {
    pub bearings: Vec<f32>,
    pub num_samples: usize,
    pub range_start_m: f64,
    pub range_end_m: f64,
    pub aperture_rad: f64,
    pub mounting: Mounting,
}

impl Default for Fls {
    fn default() -> Self {
        let nb = 128;
        let half = 15f64.to_radians();
        let bearings = (0..nb)
            .map(|b| (half - 2.0 * half * b as f64 / (nb - 1) as f64) as f32)
            .collect();
        Fls {
            bearings,
            num_samples: 500,
            range_start_m: 1.0,
            range_end_m: 3.5,
            aperture_rad: 14f64.to_radians(),
            mounting: Mounting {
                position_body_m: [0.6, 0.0, 0.2],
                orientation_rad: [0.0, 15f64.to_radians(), 0.0],
            },
        }
    }
}

/// Vehicle pose (truth = navigation in these tests).
#[derive(Debug, Clone, Copy)]
pub struct Pose {
    pub position: [f64; 3],
    pub rpy: [f64; 3],
}

impl Fls {
    /// Sonar pose in the world (mounting: Rz(yaw) Ry(-tilt) Rx(roll), +tilt looks down).
    pub fn sonar_pose(&self, p: &Pose) -> Isometry3<f64> {
        let body = Isometry3::from_parts(
            Translation3::new(p.position[0], p.position[1], p.position[2]),
            UnitQuaternion::from_rotation_matrix(&Rotation3::from_euler_angles(
                p.rpy[0], p.rpy[1], p.rpy[2],
            )),
        );
        let m = self.mounting;
        let mount = Isometry3::from_parts(
            Translation3::new(
                m.position_body_m[0],
                m.position_body_m[1],
                m.position_body_m[2],
            ),
            UnitQuaternion::from_rotation_matrix(&Rotation3::from_euler_angles(
                m.orientation_rad[0],
                -m.orientation_rad[1],
                m.orientation_rad[2],
            )),
        );
        body * mount
    }

    /// Renders one frame (bus layout).
    pub fn render(&self, scene: &Scene, pose: &Pose, rng: &mut ChaCha8Rng) -> Vec<u8> {
        let iso = self.sonar_pose(pose);
        let o = iso.translation.vector;
        let rot = iso.rotation;
        let nb = self.bearings.len();
        let ns = self.num_samples;
        let dr = (self.range_end_m - self.range_start_m) / ns as f64;
        let mut energy = vec![0f64; nb * ns];
        let sigma = self.aperture_rad / 2.0 / (2.0f64.ln()).sqrt(); // -3 dB two-way at the edge
        let pattern = |el: f64| (-(el / sigma).powi(2)).exp();
        let max_el = 0.65 * self.aperture_rad;
        for (b, &brg) in self.bearings.iter().enumerate() {
            let (sb, cb) = (brg as f64).sin_cos();
            // Links: fine elevation sampling.
            let n_el = 240;
            for k in 0..n_el {
                let el = -max_el + 2.0 * max_el * (k as f64 + 0.5) / n_el as f64;
                let dir_s = Vector3::new(el.cos() * cb, el.cos() * sb, el.sin());
                let u = rot * dir_s;
                if let Some((t, n)) = scene.hit_link(&o, &u, self.range_end_m) {
                    if t >= self.range_start_m {
                        // Only count it when the seabed is not nearer.
                        let t_sea = if u.z > 1e-9 {
                            (scene.seabed_z - o.z) / u.z
                        } else {
                            f64::MAX
                        };
                        if t < t_sea {
                            let facing = (-n.dot(&u)).max(0.0);
                            let i = ((t - self.range_start_m) / dr) as usize;
                            if i < ns {
                                energy[i * nb + b] += scene.link_reflectivity
                                    * facing
                                    * pattern(el)
                                    * (2.0 * max_el / n_el as f64)
                                    * 40.0;
                            }
                        }
                    }
                }
            }
            // Seabed: one ray per range bin, at the elevation that reaches the plane.
            for i in 0..ns {
                let r = self.range_start_m + (i as f64 + 0.5) * dr;
                // Solve (o + r u(el)).z = seabed_z.
                let v1 = rot * Vector3::new(cb, sb, 0.0);
                let v2 = rot * Vector3::new(0.0, 0.0, 1.0);
                let (a, bq, c) = (r * v1.z, r * v2.z, scene.seabed_z - o.z);
                let rho = a.hypot(bq);
                if c.abs() > rho {
                    continue;
                }
                let base = bq.atan2(a);
                let dlt = (c / rho).acos();
                let e1 = base + dlt;
                let e2 = base - dlt;
                let el = if e1.abs() < e2.abs() { e1 } else { e2 };
                if el.abs() > max_el {
                    continue;
                }
                let u = rot * Vector3::new(el.cos() * cb, el.cos() * sb, el.sin());
                if scene.hit_link(&o, &u, r - 1e-3).is_some() {
                    continue; // shadow
                }
                let p = o + u * r;
                let facing = u.z.max(0.0); // normal is up (-z)
                energy[i * nb + b] +=
                    scene.seabed_reflectivity * scene.texture(p.x, p.y) * facing * pattern(el);
            }
        }
        energy
            .iter()
            .map(|&e| {
                let speckle: f64 = -(1.0 - rng.gen::<f64>()).ln();
                let noise = 0.004 * rng.gen::<f64>();
                let v = e * speckle + noise;
                (255.0 * v / (v + 0.25)).round().clamp(0.0, 255.0) as u8
            })
            .collect()
    }

    /// The bus header of a frame taken at `pose` (navigation = `pose`, altitude given).
    pub fn header(&self, frame: u64, t_s: f64, pose: &Pose, altitude_m: f64) -> FlsFrameHeader {
        let mut h = FlsFrameHeader {
            frame_index: frame,
            num_beams: self.bearings.len() as u32,
            num_samples: self.num_samples as u32,
            range_start_m: self.range_start_m,
            range_end_m: self.range_end_m,
            elevation_aperture_rad: self.aperture_rad,
            tilt_rad: self.mounting.orientation_rad[1],
            mounting: self.mounting,
            nav_position_ned_m: pose.position,
            nav_orientation_rad: pose.rpy,
            nav_valid: 1,
            nav_altitude_m: altitude_m,
            nav_altitude_valid: 1,
            ..Default::default()
        };
        h.header.stamp_ns = (t_s * 1e9) as u64;
        h.beam_bearing_rad[..self.bearings.len().min(FLS_MAX_BEAMS)]
            .copy_from_slice(&self.bearings[..self.bearings.len().min(FLS_MAX_BEAMS)]);
        h
    }
}

/// Writes a grey image as PNG (for looking at test images by hand), scaled to its maximum.
pub fn write_png(path: &std::path::Path, rows: usize, cols: usize, data: &[f32]) {
    let max = data.iter().cloned().fold(1e-6f32, f32::max);
    let bytes: Vec<u8> = data
        .iter()
        .map(|&v| (255.0 * (v / max).clamp(0.0, 1.0)) as u8)
        .collect();
    let Ok(file) = std::fs::File::create(path) else {
        return;
    };
    let mut enc = png::Encoder::new(std::io::BufWriter::new(file), cols as u32, rows as u32);
    enc.set_color(png::ColorType::Grayscale);
    enc.set_depth(png::BitDepth::Eight);
    if let Ok(mut w) = enc.write_header() {
        let _ = w.write_image_data(&bytes);
    }
}

/// Writes rows r0..r1, cols c0..c1 of an image, each pixel repeated `zoom` times.
#[allow(clippy::too_many_arguments)]
pub fn write_png_crop(
    path: &std::path::Path,
    rows: usize,
    cols: usize,
    data: &[f32],
    r0: usize,
    r1: usize,
    c0: usize,
    c1: usize,
    zoom: usize,
) {
    let (r1, c1) = (r1.min(rows), c1.min(cols));
    let (h, w) = ((r1 - r0) * zoom, (c1 - c0) * zoom);
    let mut out = vec![0f32; h * w];
    for r in 0..h {
        for c in 0..w {
            out[r * w + c] = data[(r0 + r / zoom) * cols + c0 + c / zoom];
        }
    }
    write_png(path, h, w, &out);
}
