//! Pictures of the simulation for people (`catena sim render`): the polar FLS frame, the
//! Cartesian fan (the paper's 350 x 497-type view, 5 mm/px), a multibeam scan and a top-down
//! map of the world with the FLS footprint and the vehicle. PNG bytes are a pure function of
//! the inputs (no timestamps), so the same seed gives identical files.

use nalgebra::{Isometry3, Point3, Vector3};

use catena_bus::msg::MultibeamScan;

use crate::chain;
use crate::fls::{FlsConfig, FlsImage};
use crate::scene::{ObjectKind, Scene, Shape};
use crate::world::World;

/// An 8-bit image, grey or RGB.
#[derive(Debug, Clone, PartialEq)]
pub struct Image {
    pub width: usize,
    pub height: usize,
    /// 1 (grey) or 3 (RGB).
    pub channels: usize,
    pub data: Vec<u8>,
}

/// PNG encoding failed (only on impossible sizes).
#[derive(Debug, thiserror::Error)]
#[error("PNG encoding: {0}")]
pub struct VizError(String);

impl Image {
    pub fn new(width: usize, height: usize, channels: usize, fill: &[u8]) -> Image {
        let mut data = Vec::with_capacity(width * height * channels);
        for _ in 0..width * height {
            data.extend_from_slice(&fill[..channels]);
        }
        Image {
            width,
            height,
            channels,
            data,
        }
    }

    /// Sets a pixel (ignored outside the image).
    pub fn put(&mut self, x: i64, y: i64, c: &[u8]) {
        if x < 0 || y < 0 || x >= self.width as i64 || y >= self.height as i64 {
            return;
        }
        let i = (y as usize * self.width + x as usize) * self.channels;
        self.data[i..i + self.channels].copy_from_slice(&c[..self.channels]);
    }

    pub fn line(&mut self, a: (f64, f64), b: (f64, f64), c: &[u8]) {
        let n = ((b.0 - a.0).abs().max((b.1 - a.1).abs()).ceil() as usize).max(1);
        for i in 0..=n {
            let t = i as f64 / n as f64;
            let x = a.0 + (b.0 - a.0) * t;
            let y = a.1 + (b.1 - a.1) * t;
            self.put(x.round() as i64, y.round() as i64, c);
        }
    }

    pub fn disc(&mut self, cx: f64, cy: f64, r: f64, c: &[u8]) {
        let r = r.max(0.5);
        let (x0, x1) = ((cx - r).floor() as i64, (cx + r).ceil() as i64);
        let (y0, y1) = ((cy - r).floor() as i64, (cy + r).ceil() as i64);
        for y in y0..=y1 {
            for x in x0..=x1 {
                let (dx, dy) = (x as f64 - cx, y as f64 - cy);
                if dx * dx + dy * dy <= r * r {
                    self.put(x, y, c);
                }
            }
        }
    }

    /// PNG bytes.
    pub fn png(&self) -> Result<Vec<u8>, VizError> {
        let mut out = Vec::new();
        {
            let mut enc = png::Encoder::new(&mut out, self.width as u32, self.height as u32);
            enc.set_color(if self.channels == 3 {
                png::ColorType::Rgb
            } else {
                png::ColorType::Grayscale
            });
            enc.set_depth(png::BitDepth::Eight);
            let mut w = enc.write_header().map_err(|e| VizError(e.to_string()))?;
            w.write_image_data(&self.data)
                .map_err(|e| VizError(e.to_string()))?;
        }
        Ok(out)
    }
}

/// The polar frame as recorded: one column per beam (port on the left, so beam 0, the
/// starboard-most, is the right-most column), range increasing upwards; each beam drawn
/// `beam_px` pixels wide.
pub fn polar_image(img: &FlsImage, beam_px: usize) -> Image {
    let nb = img.num_beams;
    let ns = img.num_samples;
    let bw = beam_px.max(1);
    let mut out = Image::new(nb * bw, ns, 1, &[0]);
    for s in 0..ns {
        let row = ns - 1 - s;
        for b in 0..nb {
            let v = img.samples[s * nb + b];
            let col = (nb - 1 - b) * bw;
            for k in 0..bw {
                out.data[row * out.width + col + k] = v;
            }
        }
    }
    out
}

/// The Cartesian fan at `res_m` per pixel: the sonar at the bottom centre, forward up,
/// starboard to the right; bilinear in range and bearing; outside the fan is black.
pub fn fan_image(img: &FlsImage, res_m: f64) -> Image {
    let nb = img.num_beams;
    let ns = img.num_samples;
    // bearings in increasing order with their beam index
    let mut order: Vec<(f64, usize)> = img
        .beam_bearing_rad
        .iter()
        .copied()
        .enumerate()
        .map(|(i, b)| (b, i))
        .collect();
    order.sort_by(|a, b| a.0.total_cmp(&b.0));
    let (bmin, bmax) = (order[0].0, order[order.len() - 1].0);
    let (r0, r1) = (img.range_start_m, img.range_end_m);
    let half_w = r1 * bmax.abs().max(bmin.abs()).sin();
    let y_near = r0 * bmax.abs().max(bmin.abs()).cos();
    let width = ((2.0 * half_w) / res_m).ceil() as usize;
    let height = ((r1 - y_near) / res_m).ceil() as usize;
    let mut out = Image::new(width.max(1), height.max(1), 1, &[0]);
    let dr = (r1 - r0) / ns as f64;
    for row in 0..out.height {
        let fwd = r1 - (row as f64 + 0.5) * res_m;
        for col in 0..out.width {
            let stbd = -half_w + (col as f64 + 0.5) * res_m;
            let r = (fwd * fwd + stbd * stbd).sqrt();
            let brg = stbd.atan2(fwd);
            if r < r0 || r > r1 || brg < bmin || brg > bmax {
                continue;
            }
            let fs = ((r - r0) / dr - 0.5).clamp(0.0, (ns - 1) as f64);
            let s0 = fs.floor() as usize;
            let s1 = (s0 + 1).min(ns - 1);
            let ts = fs - s0 as f64;
            let k = order
                .partition_point(|o| o.0 <= brg)
                .clamp(1, order.len() - 1);
            let (ba, ia) = order[k - 1];
            let (bb, ib) = order[k];
            let tb = if bb > ba {
                ((brg - ba) / (bb - ba)).clamp(0.0, 1.0)
            } else {
                0.0
            };
            let at = |s: usize, b: usize| img.samples[s * nb + b] as f64;
            let va = at(s0, ia) * (1.0 - ts) + at(s1, ia) * ts;
            let vb = at(s0, ib) * (1.0 - ts) + at(s1, ib) * ts;
            let v = va * (1.0 - tb) + vb * tb;
            out.data[row * out.width + col] = v.round().clamp(0.0, 255.0) as u8;
        }
    }
    out
}

/// A multibeam scan seen from above in the sonar frame: the sonar at the bottom centre,
/// range rings every `ring_m`, each return a dot (brighter = stronger).
pub fn multibeam_image(scan: &MultibeamScan, size_px: usize) -> Image {
    let mut out = Image::new(size_px, size_px, 3, &[12, 16, 28]);
    let max_r = scan.max_range_m.max(1.0) as f64;
    let scale = (size_px as f64 * 0.95) / max_r;
    let cx = size_px as f64 / 2.0;
    let cy = size_px as f64 - 4.0;
    let ring = if max_r > 12.0 { 5.0 } else { 2.0 };
    let mut r = ring;
    while r <= max_r + 1e-9 {
        for i in 0..720 {
            let a = (i as f64 / 720.0 - 0.5) * 2.2;
            out.put(
                (cx + r * scale * a.sin()).round() as i64,
                (cy - r * scale * a.cos()).round() as i64,
                &[45, 55, 80],
            );
        }
        r += ring;
    }
    let n = scan.num_beams as usize;
    if n > 0 {
        for b in [&scan.beams[0], &scan.beams[n - 1]] {
            let a = b.angle_rad as f64;
            out.line(
                (cx, cy),
                (cx + max_r * scale * a.sin(), cy - max_r * scale * a.cos()),
                &[60, 70, 100],
            );
        }
    }
    for b in scan.beams.iter().take(n) {
        if b.range_m <= 0.0 {
            continue;
        }
        let a = b.angle_rad as f64;
        let r = b.range_m as f64;
        let v = (80.0 + 175.0 * (b.intensity as f64).sqrt()).min(255.0) as u8;
        out.disc(
            cx + r * scale * a.sin(),
            cy - r * scale * a.cos(),
            1.2,
            &[v, v, 40],
        );
    }
    out
}

/// What to draw on the map besides the world.
pub struct MapOverlay<'a> {
    /// True vehicle pose (body -> world).
    pub vehicle: Isometry3<f64>,
    /// FLS configuration (footprint), if drawn.
    pub fls: Option<&'a FlsConfig>,
    /// Past vehicle positions.
    pub track_ned_m: &'a [[f64; 3]],
    /// Links inside the FLS footprint (highlighted).
    pub links_in_footprint: &'a [usize],
}

/// Top-down map (north up, east right) of the world around the chain, survey area and
/// vehicle, `px_per_m` pixels per metre (image at most 1600 px on a side).
pub fn map_image(world: &World, scene: &Scene, overlay: &MapOverlay, px_per_m: f64) -> Image {
    // Extent: survey area, chain, vehicle.
    let mut lo = [f64::INFINITY; 2];
    let mut hi = [f64::NEG_INFINITY; 2];
    let mut grow = |x: f64, y: f64| {
        lo[0] = lo[0].min(x);
        lo[1] = lo[1].min(y);
        hi[0] = hi[0].max(x);
        hi[1] = hi[1].max(y);
    };
    if let Some(a) = world.survey_area {
        grow(a.min_ned_m[0], a.min_ned_m[1]);
        grow(a.max_ned_m[0], a.max_ned_m[1]);
    }
    for l in &scene.links {
        grow(l.center_ned_m.x, l.center_ned_m.y);
    }
    let v = overlay.vehicle.translation.vector;
    grow(v.x, v.y);
    lo[0] -= 2.0;
    lo[1] -= 2.0;
    hi[0] += 2.0;
    hi[1] += 2.0;
    let span = (hi[0] - lo[0]).max(hi[1] - lo[1]);
    let ppm = px_per_m.min(1600.0 / span).max(1.0);
    let w = ((hi[1] - lo[1]) * ppm).ceil() as usize;
    let h = ((hi[0] - lo[0]) * ppm).ceil() as usize;
    // north up: row 0 = max x; east right: col 0 = min y
    let to_px = |x: f64, y: f64| ((y - lo[1]) * ppm, (hi[0] - x) * ppm);
    let mut out = Image::new(w.max(1), h.max(1), 3, &[0, 0, 0]);
    // Seabed reflectivity as background.
    for row in 0..out.height {
        for col in 0..out.width {
            let x = hi[0] - (row as f64 + 0.5) / ppm;
            let y = lo[1] + (col as f64 + 0.5) / ppm;
            let r = scene.seabed.reflectivity_at(x, y);
            let g = (40.0 + 120.0 * r) as u8;
            let i = (row * out.width + col) * 3;
            out.data[i..i + 3].copy_from_slice(&[g / 2, g / 2 + 10, g]);
        }
    }
    // Grid every metre, darker every 5 m.
    let mut gx = lo[0].ceil();
    while gx <= hi[0] {
        let c: &[u8] = if gx.rem_euclid(5.0) == 0.0 {
            &[90, 90, 110]
        } else {
            &[55, 60, 80]
        };
        out.line(to_px(gx, lo[1]), to_px(gx, hi[1]), c);
        gx += 1.0;
    }
    let mut gy = lo[1].ceil();
    while gy <= hi[1] {
        let c: &[u8] = if gy.rem_euclid(5.0) == 0.0 {
            &[90, 90, 110]
        } else {
            &[55, 60, 80]
        };
        out.line(to_px(lo[0], gy), to_px(hi[0], gy), c);
        gy += 1.0;
    }
    if let Some(a) = world.survey_area {
        let (x0, y0, x1, y1) = (
            a.min_ned_m[0],
            a.min_ned_m[1],
            a.max_ned_m[0],
            a.max_ned_m[1],
        );
        let c = [230, 200, 60];
        out.line(to_px(x0, y0), to_px(x0, y1), &c);
        out.line(to_px(x0, y1), to_px(x1, y1), &c);
        out.line(to_px(x1, y1), to_px(x1, y0), &c);
        out.line(to_px(x1, y0), to_px(x0, y0), &c);
    }
    // Objects.
    for o in &scene.objects {
        let c: [u8; 3] = match o.kind {
            ObjectKind::Rock => [150, 130, 110],
            ObjectKind::Wall => [200, 200, 200],
            ObjectKind::Rope => [120, 220, 120],
            ObjectKind::Buoy => [250, 120, 40],
            ObjectKind::Vehicle => [200, 80, 200],
            ObjectKind::Fish => [80, 200, 250],
        };
        match &o.shape {
            Shape::Sphere {
                center_ned_m,
                radius_m,
            } => {
                let (px, py) = to_px(center_ned_m.x, center_ned_m.y);
                out.disc(px, py, radius_m * ppm, &c);
            }
            Shape::Cylinder {
                a_ned_m,
                b_ned_m,
                radius_m,
            } => {
                let (pa, pb) = (to_px(a_ned_m.x, a_ned_m.y), to_px(b_ned_m.x, b_ned_m.y));
                out.line(pa, pb, &c);
                out.disc(pa.0, pa.1, (radius_m * ppm).max(1.0), &c);
            }
            Shape::Box {
                center_ned_m,
                half_extents_m,
                rotation,
            } => {
                let h = half_extents_m;
                let corners = [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)];
                let p: Vec<(f64, f64)> = corners
                    .iter()
                    .map(|(sx, sy)| {
                        let q = center_ned_m + rotation * Vector3::new(sx * h.x, sy * h.y, 0.0);
                        to_px(q.x, q.y)
                    })
                    .collect();
                for i in 0..4 {
                    out.line(p[i], p[(i + 1) % 4], &c);
                }
            }
        }
    }
    // Links: their bar centreline, highlighted when in the footprint.
    if let Some(ch) = &world.chain {
        let bar = chain::bar_centreline_link_frame(&ch.spec, 48);
        for (i, l) in scene.links.iter().enumerate() {
            let hot = overlay.links_in_footprint.contains(&i);
            let c: [u8; 3] = if hot { [255, 60, 60] } else { [240, 240, 240] };
            let pts: Vec<(f64, f64)> = bar
                .iter()
                .map(|q| {
                    let p = l.center_ned_m + l.rotation * q;
                    to_px(p.x, p.y)
                })
                .collect();
            for k in 0..pts.len() {
                out.line(pts[k], pts[(k + 1) % pts.len()], &c);
            }
        }
    }
    // Track.
    for w2 in overlay.track_ned_m.windows(2) {
        out.line(
            to_px(w2[0][0], w2[0][1]),
            to_px(w2[1][0], w2[1][1]),
            &[90, 160, 255],
        );
    }
    // FLS footprint on the seabed (or, if the fan misses the seabed, its projection).
    if let Some(cfg) = overlay.fls {
        let sonar = cfg.sonar_pose_world(&overlay.vehicle);
        let outline = footprint_outline(scene, &sonar, cfg);
        for k in 0..outline.len() {
            let a = outline[k];
            let b = outline[(k + 1) % outline.len()];
            out.line(to_px(a.x, a.y), to_px(b.x, b.y), &[255, 230, 0]);
        }
    }
    // Vehicle: a triangle pointing along its heading, 1.5 m x 1 m.
    let tri = [(0.75, 0.0), (-0.75, -0.5), (-0.75, 0.5)];
    let p: Vec<(f64, f64)> = tri
        .iter()
        .map(|(bx, by)| {
            let q = overlay.vehicle * Point3::new(*bx, *by, 0.0);
            to_px(q.x, q.y)
        })
        .collect();
    for i in 0..3 {
        out.line(p[i], p[(i + 1) % 3], &[60, 255, 120]);
    }
    // 1 m scale bar, bottom left.
    let y = out.height as f64 - 6.0;
    out.line((6.0, y), (6.0 + ppm, y), &[255, 255, 255]);
    out
}

/// Outline (world points) of the area the FLS images: along the outer bearings, the
/// shallowest and steepest rays of the elevation aperture, each to its first surface,
/// clamped into the range window.
pub fn footprint_outline(
    scene: &Scene,
    sonar: &Isometry3<f64>,
    cfg: &FlsConfig,
) -> Vec<Point3<f64>> {
    let bearings = cfg.beam_bearing_rad();
    let (bmin, bmax) = bearings
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &x| {
            (a.min(x), b.max(x))
        });
    let half = cfg.elevation_aperture_rad / 2.0;
    let origin = sonar.translation.vector;
    // Along the ray at `brg`, `el`: the first surface, clamped into the range window.
    let point = |brg: f64, el: f64| -> Point3<f64> {
        let d = sonar.rotation * Vector3::new(el.cos() * brg.cos(), el.cos() * brg.sin(), el.sin());
        let t = scene
            .intersect(&origin, &d, cfg.range_end_m)
            .map_or(cfg.range_end_m, |h| h.t)
            .clamp(cfg.range_start_m, cfg.range_end_m);
        Point3::from(origin + d * t)
    };
    let n = 12;
    let mut pts = Vec::new();
    // far edge (shallowest elevation), port to starboard
    for i in 0..=n {
        let b = bmin + (bmax - bmin) * i as f64 / n as f64;
        pts.push(point(b, -half));
    }
    // near edge (steepest elevation), starboard to port
    for i in (0..=n).rev() {
        let b = bmin + (bmax - bmin) * i as f64 / n as f64;
        pts.push(point(b, half));
    }
    pts
}

/// Vehicle poses for `catena sim render`: the vehicle moves along the chain so that the
/// middle of the FLS window sweeps it from one end to the other, at the world's start
/// altitude (seabed chain) or at a fixed stand-off facing a hanging chain, going down it.
/// Without a chain it moves straight ahead from the start pose, 0.25 m per frame.
pub fn render_poses(world: &World, frames: usize) -> Vec<crate::vehicle::VehicleState> {
    use crate::chain::ChainLayout;
    use crate::vehicle::VehicleState;
    let start = world.vehicle_start;
    let fls = &world.sensors.fls;
    let n = frames.max(1);
    let frac = |i: usize| {
        if n == 1 {
            0.5
        } else {
            i as f64 / (n - 1) as f64
        }
    };
    let mount = fls.mounting_position_body_m;
    let Some(ch) = world
        .chain
        .as_ref()
        .filter(|c| !c.centreline_ned_m.is_empty())
    else {
        let yaw = start.orientation_rad[2];
        return (0..n)
            .map(|i| {
                let mut s = start;
                s.position_ned_m[0] += 0.25 * i as f64 * yaw.cos();
                s.position_ned_m[1] += 0.25 * i as f64 * yaw.sin();
                s
            })
            .collect();
    };
    let line = &ch.centreline_ned_m;
    match ch.spec.layout {
        ChainLayout::Seabed { .. } => {
            let [sx, sy, sz] = start.position_ned_m;
            let altitude = (world.seabed_z(sx, sy) - sz).max(0.5);
            let sonar_alt = altitude - mount[2];
            let ahead = crate::truth::flat_seabed_footprint(
                sonar_alt,
                fls.tilt_rad(),
                fls.elevation_aperture_rad,
                (fls.range_start_m, fls.range_end_m),
                0.5,
            )
            .map_or(fls.range_start_m, |f| {
                (f.ground_near_m + f.ground_far_m) / 2.0
            }) + mount[0];
            let mut cum = vec![0.0];
            for w in line.windows(2) {
                let l = cum[cum.len() - 1] + (w[1] - w[0]).xy().norm();
                cum.push(l);
            }
            let total = cum[cum.len() - 1];
            (0..n)
                .map(|i| {
                    let s = total * frac(i);
                    let k = cum
                        .partition_point(|&c| c <= s)
                        .clamp(1, line.len().max(2) - 1);
                    let (a, b) = if line.len() >= 2 {
                        (line[k - 1], line[k])
                    } else {
                        (line[0], line[0] + Vector3::x())
                    };
                    let seg = (b - a).xy();
                    let len = seg.norm().max(1e-9);
                    let t = ((s - cum[k - 1]) / len).clamp(0.0, 1.0);
                    let p = a + (b - a) * t;
                    let dir = seg / len;
                    let x = p.x - dir.x * ahead;
                    let y = p.y - dir.y * ahead;
                    VehicleState {
                        position_ned_m: [x, y, world.seabed_z(x, y) - altitude],
                        orientation_rad: [0.0, 0.0, dir.y.atan2(dir.x)],
                        ..Default::default()
                    }
                })
                .collect()
        }
        ChainLayout::Hanging { .. } => {
            let top = line[0];
            let bottom = line[line.len() - 1];
            // The chain in the middle of the range window.
            let standoff = 0.5 * (fls.range_start_m + fls.range_end_m) * fls.tilt_rad().cos();
            let to_chain = (top - Vector3::from(start.position_ned_m)).xy();
            let dir = if to_chain.norm() > 1e-6 {
                to_chain.normalize()
            } else {
                nalgebra::Vector2::new(1.0, 0.0)
            };
            let drop = standoff * fls.tilt_rad().tan() + mount[2];
            (0..n)
                .map(|i| {
                    let z_t = top.z + (bottom.z - top.z) * frac(i);
                    let z = (z_t - drop).clamp(0.3, world.seabed_z(top.x, top.y) - 1.0);
                    let x = top.x - dir.x * (standoff + mount[0]);
                    let y = top.y - dir.y * (standoff + mount[0]);
                    VehicleState {
                        position_ned_m: [x, y, z],
                        orientation_rad: [0.0, 0.0, dir.y.atan2(dir.x)],
                        ..Default::default()
                    }
                })
                .collect()
        }
    }
}

/// Why `render_files` failed.
#[derive(Debug, thiserror::Error)]
pub enum RenderError {
    #[error(transparent)]
    Sim(#[from] crate::simulator::SimError),
    #[error(transparent)]
    Png(#[from] VizError),
    #[error("world '{0}' has the FLS disabled: nothing to render")]
    NoFls(String),
    #[error("frames.json: {0}")]
    Json(#[from] serde_json::Error),
}

/// Renders `frames` frames of `world` with the run seed `seed` (vehicle moving along the
/// chain, see [`render_poses`]): for each frame `frame-NNN-{polar,fan,multibeam,map}.png`,
/// plus `frames.json` (poses and links in the footprint). Pure: same inputs, same bytes.
pub fn render_files(
    world: &World,
    frames: usize,
    seed: u64,
) -> Result<Vec<(String, Vec<u8>)>, RenderError> {
    use crate::simulator::{pose_of, SimConfig, Simulator};
    if !world.sensors.fls_enabled {
        return Err(RenderError::NoFls(world.name.clone()));
    }
    let poses = render_poses(world, frames);
    let fps = world.sensors.fls.fps;
    let dt = 0.01;
    let mut sim = Simulator::new(
        world.clone(),
        SimConfig {
            seed,
            dt_s: dt,
            ..SimConfig::default()
        },
    )?;
    let mut files: Vec<(String, Vec<u8>)> = Vec::new();
    let mut index = Vec::new();
    let mut track: Vec<[f64; 3]> = Vec::new();
    let fls_cfg = sim.fls_renderer().map(|r| r.config().clone());
    for (i, pose) in poses.iter().enumerate() {
        let step = ((i as f64 / fps) / dt).round() as u64;
        sim.set_step_index(step);
        sim.set_vehicle_state(*pose);
        track.push(pose.position_ned_m);
        let Some((frame, img)) = sim.render_fls_now() else {
            return Err(RenderError::NoFls(world.name.clone()));
        };
        let scan = sim.scan_multibeam_now();
        let scene = sim.scene_now();
        let map = map_image(
            world,
            &scene,
            &MapOverlay {
                vehicle: pose_of(pose),
                fls: fls_cfg.as_ref(),
                track_ned_m: &track,
                links_in_footprint: &frame.links_in_footprint,
            },
            40.0,
        );
        let name = |kind: &str| format!("frame-{i:03}-{kind}.png");
        files.push((name("polar"), polar_image(&img, 3).png()?));
        files.push((name("fan"), fan_image(&img, 0.005).png()?));
        files.push((name("multibeam"), multibeam_image(&scan, 500).png()?));
        files.push((name("map"), map.png()?));
        index.push(serde_json::json!({
            "frame": i,
            "time_s": step as f64 * dt,
            "vehicle_position_ned_m": pose.position_ned_m,
            "vehicle_yaw_rad": pose.orientation_rad[2],
            "links_in_footprint": frame.links_in_footprint,
            "files": [name("polar"), name("fan"), name("multibeam"), name("map")],
        }));
    }
    let summary = serde_json::json!({
        "world": world.name,
        "world_source": world.source,
        "seed": seed,
        "frames": index,
    });
    files.push(("frames.json".into(), serde_json::to_vec_pretty(&summary)?));
    Ok(files)
}
