//! Studless chain geometry: where every link is and how it is turned.
//!
//! A studless link of nominal bar diameter `d` is a stadium-shaped ring with outer length
//! 6 d, outer width 3.35 d, and the chain pitch (distance between the centres of
//! consecutive links, the link's inner length) is 4 d (figures in
//! `../shared/notes/vehicle-and-sensors.md`). Consecutive links lie in perpendicular planes:
//! on the seabed one flat, the next on edge; hanging, alternately facing the two horizontal
//! axes.
//!
//! Every pose here is in the world NED frame (m, rad). The link frame is that of
//! [`crate::scene::Link`]: x along the long axis, y across, z normal to the link's plane.

use std::f64::consts::PI;

use nalgebra::{Rotation3, Unit, Vector2, Vector3};
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

use crate::scene::{Link, Seabed};

/// Outer length / d of a studless link.
pub const OUTER_LENGTH_PER_D: f64 = 6.0;
/// Outer width / d of a studless link.
pub const OUTER_WIDTH_PER_D: f64 = 3.35;
/// Pitch / d of a studless chain.
pub const PITCH_PER_D: f64 = 4.0;

/// The horizontal path of a chain lying on the seabed (NED x, y in m; headings in rad,
/// 0 = north, positive towards east).
#[derive(Debug, Clone, PartialEq)]
pub enum ChainPath {
    /// A straight line from `start` along `heading_rad`.
    Straight { start: [f64; 2], heading_rad: f64 },
    /// Straight segments through `points` (the chain may be shorter than the polyline).
    Polyline { points: Vec<[f64; 2]> },
    /// A circular arc from `start`, initially along `heading_rad`, turning with `radius_m`
    /// (positive = turning to starboard / clockwise seen from above).
    Arc {
        start: [f64; 2],
        heading_rad: f64,
        signed_radius_m: f64,
    },
    /// Straight, then a turn of `bend_rad` (positive to starboard) on a circle of
    /// `radius_m` starting after `bend_at_m` of path, then straight again.
    Bend {
        start: [f64; 2],
        heading_rad: f64,
        bend_at_m: f64,
        bend_rad: f64,
        radius_m: f64,
    },
}

/// How the chain is laid out.
#[derive(Debug, Clone, PartialEq)]
pub enum ChainLayout {
    /// Lying on the seabed along a path.
    Seabed { path: ChainPath },
    /// Hanging vertically below `top_ned_m` (the attachment point of the first link's end).
    Hanging {
        top_ned_m: [f64; 3],
        /// Heading of the first link's plane, rad (the next link is turned 90 deg).
        heading_rad: f64,
        /// Horizontal swing amplitude at the bottom end, m (0 = still).
        swing_amplitude_m: f64,
        swing_period_s: f64,
        /// Direction of the swing, rad from north.
        swing_heading_rad: f64,
    },
}

/// Everything needed to generate a chain.
#[derive(Debug, Clone, PartialEq)]
pub struct ChainSpec {
    /// Nominal bar diameter d, m.
    pub nominal_diameter_m: f64,
    pub num_links: usize,
    pub layout: ChainLayout,
    /// Standard deviation of the random tilt of each link about its long axis, rad.
    pub tilt_std_rad: f64,
    /// Standard deviation of the random twist of each link about the vertical, rad.
    pub twist_std_rad: f64,
    pub reflectivity: f64,
    pub roughness: f64,
    /// Mean marine-growth thickness, m (each link gets 0.5..1.5 times this).
    pub marine_growth_m: f64,
}

impl ChainSpec {
    pub fn outer_length_m(&self) -> f64 {
        OUTER_LENGTH_PER_D * self.nominal_diameter_m
    }
    pub fn outer_width_m(&self) -> f64 {
        OUTER_WIDTH_PER_D * self.nominal_diameter_m
    }
    pub fn pitch_m(&self) -> f64 {
        PITCH_PER_D * self.nominal_diameter_m
    }
    /// End-to-end length of the chain, m: (n - 1) pitches plus one outer length.
    pub fn length_m(&self) -> f64 {
        (self.num_links.max(1) - 1) as f64 * self.pitch_m() + self.outer_length_m()
    }
}

/// A generated chain: its links (at time 0) and its centre-line.
#[derive(Debug, Clone)]
pub struct Chain {
    pub spec: ChainSpec,
    pub links: Vec<Link>,
    /// Polyline through the link centres, NED m.
    pub centreline_ned_m: Vec<Vector3<f64>>,
}

/// A path problem found while generating (reported by the world loader at the path's position).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ChainError {
    #[error("the polyline is {available_m:.2} m long but the chain needs {needed_m:.2} m")]
    PolylineTooShort { available_m: f64, needed_m: f64 },
    #[error("a polyline needs at least 2 distinct points")]
    DegeneratePolyline,
}

/// Arc-length parametrised 2-D polyline.
struct Path2 {
    pts: Vec<Vector2<f64>>,
    /// Cumulative length at each point.
    cum: Vec<f64>,
}

impl Path2 {
    fn new(pts: Vec<Vector2<f64>>) -> Option<Path2> {
        let mut clean: Vec<Vector2<f64>> = Vec::with_capacity(pts.len());
        for p in pts {
            if clean.last().is_none_or(|q| (p - q).norm() > 1e-9) {
                clean.push(p);
            }
        }
        if clean.len() < 2 {
            return None;
        }
        let mut cum = vec![0.0];
        for w in clean.windows(2) {
            let l = cum.last().copied().unwrap_or(0.0) + (w[1] - w[0]).norm();
            cum.push(l);
        }
        Some(Path2 { pts: clean, cum })
    }

    fn length(&self) -> f64 {
        self.cum.last().copied().unwrap_or(0.0)
    }

    /// Point at arc length `s` (extrapolated along the end segments outside 0..length).
    fn at(&self, s: f64) -> Vector2<f64> {
        let n = self.pts.len();
        let i = match self.cum.partition_point(|&c| c <= s) {
            0 => 0,
            k if k >= n => n - 2,
            k => k - 1,
        };
        let seg = self.pts[i + 1] - self.pts[i];
        let len = self.cum[i + 1] - self.cum[i];
        self.pts[i] + seg * ((s - self.cum[i]) / len)
    }
}

fn heading_dir(h: f64) -> Vector2<f64> {
    Vector2::new(h.cos(), h.sin())
}

/// Densely samples a path to a polyline long enough for `needed_m`.
fn sample_path(path: &ChainPath, needed_m: f64) -> Result<Path2, ChainError> {
    const STEP: f64 = 0.01;
    let pts = match path {
        ChainPath::Straight { start, heading_rad } => {
            let a = Vector2::new(start[0], start[1]);
            vec![a, a + heading_dir(*heading_rad) * needed_m]
        }
        ChainPath::Polyline { points } => {
            let p = Path2::new(points.iter().map(|q| Vector2::new(q[0], q[1])).collect())
                .ok_or(ChainError::DegeneratePolyline)?;
            if p.length() + 1e-6 < needed_m {
                return Err(ChainError::PolylineTooShort {
                    available_m: p.length(),
                    needed_m,
                });
            }
            return Ok(p);
        }
        ChainPath::Arc {
            start,
            heading_rad,
            signed_radius_m,
        } => {
            let n = (needed_m / STEP).ceil().max(2.0) as usize;
            arc_points(
                Vector2::new(start[0], start[1]),
                *heading_rad,
                *signed_radius_m,
                needed_m,
                n,
            )
        }
        ChainPath::Bend {
            start,
            heading_rad,
            bend_at_m,
            bend_rad,
            radius_m,
        } => {
            let a = Vector2::new(start[0], start[1]);
            let mut pts = vec![a];
            let b = a + heading_dir(*heading_rad) * *bend_at_m;
            pts.push(b);
            let arc_len = radius_m * bend_rad.abs();
            let signed_r = radius_m * bend_rad.signum();
            let n = (arc_len / STEP).ceil().max(2.0) as usize;
            let arc = arc_points(b, *heading_rad, signed_r, arc_len, n);
            pts.extend(arc.into_iter().skip(1));
            let end = pts.last().copied().unwrap_or(b);
            let rest = (needed_m - bend_at_m - arc_len).max(0.0) + 1.0;
            pts.push(end + heading_dir(heading_rad + bend_rad) * rest);
            pts
        }
    };
    Path2::new(pts).ok_or(ChainError::DegeneratePolyline)
}

fn arc_points(
    start: Vector2<f64>,
    heading: f64,
    signed_r: f64,
    length: f64,
    n: usize,
) -> Vec<Vector2<f64>> {
    if signed_r.abs() < 1e-9 {
        return vec![start, start + heading_dir(heading) * length];
    }
    // Centre of the turning circle: to starboard (heading + 90 deg) for a positive radius.
    let right = heading_dir(heading + PI / 2.0);
    let c = start + right * signed_r;
    (0..=n)
        .map(|i| {
            let s = length * i as f64 / n as f64;
            let dh = s / signed_r; // heading change, positive to starboard
            let h = heading + dh;
            c - heading_dir(h + PI / 2.0) * signed_r
        })
        .collect()
}

/// Points on the centreline of a link's bar (stadium), in the link frame.
pub fn bar_centreline_link_frame(spec: &ChainSpec, n: usize) -> Vec<Vector3<f64>> {
    let d = spec.nominal_diameter_m;
    let r = (spec.outer_width_m() - d) / 2.0;
    let half_straight = (spec.outer_length_m() - spec.outer_width_m()) / 2.0;
    let per_part = (n / 4).max(2);
    let mut v = Vec::with_capacity(4 * per_part);
    // right straight (y = +r), front half circle (x > 0), left straight, back half circle
    for i in 0..per_part {
        let t = i as f64 / per_part as f64;
        v.push(Vector3::new(
            -half_straight + 2.0 * half_straight * t,
            r,
            0.0,
        ));
    }
    for i in 0..per_part {
        let a = PI / 2.0 - PI * i as f64 / per_part as f64;
        v.push(Vector3::new(half_straight + r * a.cos(), r * a.sin(), 0.0));
    }
    for i in 0..per_part {
        let t = i as f64 / per_part as f64;
        v.push(Vector3::new(
            half_straight - 2.0 * half_straight * t,
            -r,
            0.0,
        ));
    }
    for i in 0..per_part {
        let a = -PI / 2.0 - PI * i as f64 / per_part as f64;
        v.push(Vector3::new(-half_straight + r * a.cos(), r * a.sin(), 0.0));
    }
    v
}

/// Rotation whose columns are the link frame axes x (long), y (across), z = x × y.
fn frame_from_axes(x: Vector3<f64>, y: Vector3<f64>) -> Rotation3<f64> {
    let x = x.normalize();
    let y = (y - x * x.dot(&y)).normalize();
    let z = x.cross(&y);
    Rotation3::from_matrix_unchecked(nalgebra::Matrix3::from_columns(&[x, y, z]))
}

/// Generates the chain. `rng` draws the per-link tilt, twist and growth.
pub fn generate(
    spec: &ChainSpec,
    seabed: &Seabed,
    rng: &mut ChaCha8Rng,
) -> Result<Chain, ChainError> {
    let pitch = spec.pitch_m();
    let half_len = spec.outer_length_m() / 2.0;
    let d = spec.nominal_diameter_m;
    let tilt = Normal::new(0.0, spec.tilt_std_rad.max(0.0)).ok();
    let twist = Normal::new(0.0, spec.twist_std_rad.max(0.0)).ok();
    let bar = bar_centreline_link_frame(spec, 48);
    let mut links = Vec::with_capacity(spec.num_links);

    match &spec.layout {
        ChainLayout::Seabed { path } => {
            let needed = spec.length_m();
            let p = sample_path(path, needed)?;
            for i in 0..spec.num_links {
                // The link's ends rest in its neighbours at s_i -+ pitch/2; its long axis is
                // the chord between them (so links cut the corner of a sharp bend as real ones do).
                let s = half_len + i as f64 * pitch;
                let a = p.at(s - pitch / 2.0);
                let b = p.at(s + pitch / 2.0);
                let mid = (a + b) / 2.0;
                let axis2 = b - a;
                let axis2 = if axis2.norm() > 1e-9 {
                    axis2.normalize()
                } else {
                    Vector2::new(1.0, 0.0)
                };
                let x = Vector3::new(axis2.x, axis2.y, 0.0);
                let down = Vector3::new(0.0, 0.0, 1.0);
                let base = if i % 2 == 0 {
                    // flat: plane horizontal, across-axis horizontal
                    frame_from_axes(x, down.cross(&x))
                } else {
                    // on edge: across-axis vertical
                    frame_from_axes(x, down)
                };
                let tilt_a = tilt.map_or(0.0, |n| n.sample(rng));
                let twist_a = twist.map_or(0.0, |n| n.sample(rng));
                let growth = spec.marine_growth_m * rng.gen_range(0.5..1.5);
                let rot = Rotation3::from_axis_angle(&Vector3::z_axis(), twist_a)
                    * base
                    * Rotation3::from_axis_angle(&Vector3::x_axis(), tilt_a);
                // Rest the link on the seabed: its lowest bar point touches it.
                let lowest = bar
                    .iter()
                    .map(|q| (rot * q).z)
                    .fold(f64::NEG_INFINITY, f64::max);
                let floor_z = seabed.depth_at(mid.x, mid.y);
                let cz = floor_z - lowest - d / 2.0 - growth;
                links.push(Link {
                    id: i,
                    center_ned_m: Vector3::new(mid.x, mid.y, cz),
                    rotation: rot,
                    bar_diameter_m: d,
                    outer_length_m: spec.outer_length_m(),
                    outer_width_m: spec.outer_width_m(),
                    reflectivity: spec.reflectivity,
                    roughness: spec.roughness,
                    growth_m: growth,
                });
            }
        }
        ChainLayout::Hanging {
            top_ned_m,
            heading_rad,
            ..
        } => {
            let top = Vector3::new(top_ned_m[0], top_ned_m[1], top_ned_m[2]);
            let down = Vector3::new(0.0, 0.0, 1.0);
            for i in 0..spec.num_links {
                let h = heading_rad + if i % 2 == 0 { 0.0 } else { PI / 2.0 };
                let across = Vector3::new(h.cos(), h.sin(), 0.0);
                let base = frame_from_axes(down, across);
                let tilt_a = tilt.map_or(0.0, |n| n.sample(rng));
                let twist_a = twist.map_or(0.0, |n| n.sample(rng));
                let growth = spec.marine_growth_m * rng.gen_range(0.5..1.5);
                // Under tension a hanging link only twists about the vertical and leans a
                // little about its across axis.
                let rot = Rotation3::from_axis_angle(&Vector3::z_axis(), twist_a)
                    * base
                    * Rotation3::from_axis_angle(&Vector3::y_axis(), tilt_a * 0.2);
                let c = top + down * (half_len + i as f64 * pitch);
                links.push(Link {
                    id: i,
                    center_ned_m: c,
                    rotation: rot,
                    bar_diameter_m: d,
                    outer_length_m: spec.outer_length_m(),
                    outer_width_m: spec.outer_width_m(),
                    reflectivity: spec.reflectivity,
                    roughness: spec.roughness,
                    growth_m: growth,
                });
            }
        }
    }
    let centreline_ned_m = links.iter().map(|l| l.center_ned_m).collect();
    Ok(Chain {
        spec: spec.clone(),
        links,
        centreline_ned_m,
    })
}

impl Chain {
    /// Links at time `t` (s): a hanging chain swings rigidly about its top point as a slow
    /// pendulum; a chain on the seabed does not move.
    pub fn links_at(&self, t_s: f64) -> Option<Vec<Link>> {
        let ChainLayout::Hanging {
            top_ned_m,
            swing_amplitude_m,
            swing_period_s,
            swing_heading_rad,
            ..
        } = &self.spec.layout
        else {
            return None;
        };
        if *swing_amplitude_m <= 0.0 || *swing_period_s <= 0.0 {
            return None;
        }
        let top = Vector3::new(top_ned_m[0], top_ned_m[1], top_ned_m[2]);
        let length = self.spec.length_m();
        let max_angle = (swing_amplitude_m / length).atan();
        let angle = max_angle * (2.0 * PI * t_s / swing_period_s).sin();
        // Swinging towards `swing_heading` is a rotation about the horizontal axis
        // perpendicular to it.
        let dir = Vector3::new(swing_heading_rad.cos(), swing_heading_rad.sin(), 0.0);
        let axis = Unit::new_normalize(Vector3::new(0.0, 0.0, 1.0).cross(&dir));
        let r = Rotation3::from_axis_angle(&axis, angle);
        Some(
            self.links
                .iter()
                .map(|l| {
                    let mut l = l.clone();
                    l.center_ned_m = top + r * (l.center_ned_m - top);
                    l.rotation = r * l.rotation;
                    l
                })
                .collect(),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    fn flat_seabed(depth: f64) -> Seabed {
        Seabed {
            depth_m: depth,
            slope: [0.0, 0.0],
            reflectivity: 0.3,
            roughness: 1.0,
            texture_amplitude: 0.0,
            texture_scale_m: 0.2,
            texture_seed: 1,
        }
    }

    fn spec(layout: ChainLayout) -> ChainSpec {
        ChainSpec {
            nominal_diameter_m: 0.1,
            num_links: 9,
            layout,
            tilt_std_rad: 0.0,
            twist_std_rad: 0.0,
            reflectivity: 0.9,
            roughness: 0.3,
            marine_growth_m: 0.0,
        }
    }

    #[test]
    fn straight_chain_has_pitch_alternation_and_rests_on_the_seabed() {
        let s = spec(ChainLayout::Seabed {
            path: ChainPath::Straight {
                start: [1.0, 2.0],
                heading_rad: PI / 2.0,
            },
        });
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let c = generate(&s, &flat_seabed(10.0), &mut rng).unwrap();
        assert_eq!(c.links.len(), 9);
        for w in c.links.windows(2) {
            let dxy = (w[1].center_ned_m - w[0].center_ned_m).xy().norm();
            assert!((dxy - 0.4).abs() < 1e-9, "pitch {dxy}");
            // perpendicular planes
            let n0 = w[0].rotation * Vector3::z();
            let n1 = w[1].rotation * Vector3::z();
            assert!(n0.dot(&n1).abs() < 1e-9);
        }
        // first link starts at the path start: centre at half an outer length
        assert!((c.links[0].center_ned_m.y - (2.0 + 0.3)).abs() < 1e-9);
        // flat link: normal vertical, centre d/2 above the seabed; edge link: W/2 above
        let n0 = c.links[0].rotation * Vector3::z();
        assert!(n0.z.abs() > 0.999);
        assert!((c.links[0].center_ned_m.z - (10.0 - 0.05)).abs() < 1e-3);
        assert!((c.links[1].center_ned_m.z - (10.0 - 0.335 / 2.0)).abs() < 2e-3);
        // long axis along the path (east)
        let x0 = c.links[0].rotation * Vector3::x();
        assert!((x0.y.abs() - 1.0).abs() < 1e-9);
        assert!((c.links[0].outer_length_m - 0.6).abs() < 1e-12);
        assert!((c.links[0].outer_width_m - 0.335).abs() < 1e-12);
    }

    #[test]
    fn bend_turns_the_chain_by_the_bend_angle() {
        let s = ChainSpec {
            num_links: 20,
            ..spec(ChainLayout::Seabed {
                path: ChainPath::Bend {
                    start: [0.0, 0.0],
                    heading_rad: 0.0,
                    bend_at_m: 4.0,
                    bend_rad: PI / 2.0,
                    radius_m: 0.3,
                },
            })
        };
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let c = generate(&s, &flat_seabed(10.0), &mut rng).unwrap();
        let first = c.links[0].rotation * Vector3::x();
        let last = c.links[19].rotation * Vector3::x();
        assert!(first.x > 0.999, "{first:?}");
        assert!(last.y.abs() > 0.999, "{last:?}");
        // the bend is to starboard (east)
        assert!(c.links[19].center_ned_m.y > 3.0);
    }

    #[test]
    fn arc_keeps_links_on_the_circle() {
        let s = ChainSpec {
            num_links: 12,
            ..spec(ChainLayout::Seabed {
                path: ChainPath::Arc {
                    start: [0.0, 0.0],
                    heading_rad: 0.0,
                    signed_radius_m: -3.0, // to port
                },
            })
        };
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        let c = generate(&s, &flat_seabed(10.0), &mut rng).unwrap();
        // centre of the circle 3 m to port (west) of the start
        for l in &c.links {
            let r = (l.center_ned_m.xy() - nalgebra::Vector2::new(0.0, -3.0)).norm();
            // the chord midpoint lies slightly inside the circle
            let sagitta = 3.0 - (9.0f64 - 0.2f64.powi(2)).sqrt();
            assert!((r - (3.0 - sagitta)).abs() < 1e-3, "{r}");
        }
        assert!(c.links[11].center_ned_m.y < -0.5, "turns to port");
    }

    #[test]
    fn polyline_too_short_is_an_error() {
        let s = spec(ChainLayout::Seabed {
            path: ChainPath::Polyline {
                points: vec![[0.0, 0.0], [1.0, 0.0]],
            },
        });
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        assert!(matches!(
            generate(&s, &flat_seabed(10.0), &mut rng),
            Err(ChainError::PolylineTooShort { .. })
        ));
    }

    #[test]
    fn hanging_chain_is_vertical_and_swings_about_its_top() {
        let s = spec(ChainLayout::Hanging {
            top_ned_m: [3.0, 4.0, 2.0],
            heading_rad: 0.0,
            swing_amplitude_m: 0.5,
            swing_period_s: 10.0,
            swing_heading_rad: 0.0,
        });
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let c = generate(&s, &flat_seabed(10.0), &mut rng).unwrap();
        for (i, l) in c.links.iter().enumerate() {
            assert!((l.center_ned_m.z - (2.3 + 0.4 * i as f64)).abs() < 1e-9);
            assert!(((l.rotation * Vector3::x()).z - 1.0).abs() < 1e-9);
        }
        let n0 = c.links[0].rotation * Vector3::z();
        let n1 = c.links[1].rotation * Vector3::z();
        assert!(n0.dot(&n1).abs() < 1e-9);
        let swung = c.links_at(2.5).unwrap();
        let bottom = swung.last().unwrap().center_ned_m;
        // a quarter period: full amplitude to the north, scaled by the link's depth below the top
        let frac = (bottom.z - 2.0) / s.length_m();
        let expect = s.length_m() * (0.5 / s.length_m()).atan().tan() * frac;
        assert!(
            (bottom.x - 3.0 - expect).abs() < 0.02,
            "{bottom:?} {expect}"
        );
    }
}
