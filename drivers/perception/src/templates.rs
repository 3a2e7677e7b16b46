//! Link-part templates (the paper's "pattern matching" templates), generated from the known link
//! dimensions and the image resolution: the four link corners and the straight side (left and
//! right), each in K orientations.
//!
//! Image convention (that of [`crate::polar`]): row 0 is the far end of the fan and rows grow
//! towards the sonar; columns grow to starboard. In sonar metres (x forward, y starboard) a
//! template pixel `(row, col)` is at `x = -(row - anchor_row) * res`, `y = (col - anchor_col) * res`
//! from the part's anchor.
//!
//! Orientation `phi` of a link (sonar frame, rad): angle of its long axis from the sonar's x axis,
//! positive towards starboard, taken in [-pi/2, pi/2). With `a = (cos phi, sin phi)` and
//! `b = (-sin phi, cos phi)` a link-frame point `(X, Y)` is at `centre + X a + Y b`. "Lower" parts
//! are at negative X (nearer the sonar when phi = 0), "left" parts at negative Y (port). A link is
//! symmetric under a half turn, so a part at `phi` is its half-turn counterpart
//! ([`PartType::rotated_half_turn`]) at `phi + pi`: the 6 types over half a turn cover every
//! appearance once.
//!
//! Each part has an *anchor* on the bar centre-line: the corners at the tangency point between the
//! end arc and the straight side `(±s, ±c)`, the straight sides at their middle `(0, ±c)`
//! (`s` = half straight length, `c` = end-arc radius; see [`LinkDimensions`]). So the three parts
//! of one side are collinear on the side line, which is what the orientation fit needs. The
//! template window (the same size for every template) is centred on the corner's arc or on the
//! side's middle.
//!
//! What a link looks like (the echo model, [`render_link`]): the sonar sees a flat link as a ring
//! of round bar (diameter d) lying on the seabed, from a low grazing angle `g`, from the bottom of
//! the image. The tube surface facing the sonar echoes with strength `max(0, -n.u)^p` (n the
//! surface normal, u the ray) unless another part of the ring hides it; each surface point is
//! drawn where the detector will look for it: at the image position of the same slant range on
//! the plane at the part height (elevation projection: higher points appear nearer the sonar by
//! `dz tan g`). The seabed is lit except where the ring's acoustic shadow falls (behind the bars
//! and inside the ring). The energy is blurred by the sonar's point spread and log-compressed like
//! the sonar's 8-bit image: lit seabed 0 dB, echo peak `echo_db`, shadow `-shadow_db`.

use crate::config::{LinkDimensions, TemplateConfig};
use std::f64::consts::{FRAC_PI_2, FRAC_PI_4, PI};

/// The template types (link parts) of a studless link.
///
/// A flat link (lying in the seabed plane) shows four corners and two straight sides; a link
/// on edge (its plane vertical, as every other link of a chain lying on the seabed) shows its
/// two ends and its middle (the top bar) along its long axis.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum PartType {
    CornerLowerLeft,
    CornerUpperLeft,
    CornerLowerRight,
    CornerUpperRight,
    StraightLeft,
    StraightRight,
    /// Link on edge: the end at negative X (nearer the sonar at orientation 0).
    EdgeLowerEnd,
    /// Link on edge: the end at positive X.
    EdgeUpperEnd,
    /// Link on edge: the middle of its top bar (the link centre in the ground plane).
    EdgeMiddle,
}

/// How a link lies.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum LinkPose {
    /// In the seabed plane.
    Flat,
    /// Standing on edge: its plane vertical through its long axis.
    OnEdge,
}

/// Which side of the link a part is on (`Y < 0` left/port, `Y > 0` right/starboard).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Side {
    Left,
    Right,
    /// On the long axis (parts of a link on edge).
    Axis,
}

/// Bus bits of the on-edge parts (requested as `catena_bus::msg::LinkPart::{EdgeLowerEnd,
/// EdgeUpperEnd, EdgeMiddle}`; the numeric values are fixed here until then).
pub const BIT_EDGE_LOWER_END: u32 = 64;
pub const BIT_EDGE_UPPER_END: u32 = 128;
pub const BIT_EDGE_MIDDLE: u32 = 256;

impl PartType {
    /// Every template type, in a fixed order.
    pub const ALL: [PartType; 9] = [
        PartType::CornerLowerLeft,
        PartType::CornerUpperLeft,
        PartType::CornerLowerRight,
        PartType::CornerUpperRight,
        PartType::StraightLeft,
        PartType::StraightRight,
        PartType::EdgeLowerEnd,
        PartType::EdgeUpperEnd,
        PartType::EdgeMiddle,
    ];

    /// The parts of a flat link (the paper's template set: four corners and the straight side).
    pub const FLAT: [PartType; 6] = [
        PartType::CornerLowerLeft,
        PartType::CornerUpperLeft,
        PartType::CornerLowerRight,
        PartType::CornerUpperRight,
        PartType::StraightLeft,
        PartType::StraightRight,
    ];

    /// The parts of a link on edge.
    pub const ON_EDGE: [PartType; 3] = [
        PartType::EdgeLowerEnd,
        PartType::EdgeUpperEnd,
        PartType::EdgeMiddle,
    ];

    /// Short name for logs and reports.
    pub fn name(self) -> &'static str {
        match self {
            PartType::CornerLowerLeft => "corner-lower-left",
            PartType::CornerUpperLeft => "corner-upper-left",
            PartType::CornerLowerRight => "corner-lower-right",
            PartType::CornerUpperRight => "corner-upper-right",
            PartType::StraightLeft => "straight-left",
            PartType::StraightRight => "straight-right",
            PartType::EdgeLowerEnd => "edge-lower-end",
            PartType::EdgeUpperEnd => "edge-upper-end",
            PartType::EdgeMiddle => "edge-middle",
        }
    }

    pub fn is_corner(self) -> bool {
        matches!(
            self,
            PartType::CornerLowerLeft
                | PartType::CornerUpperLeft
                | PartType::CornerLowerRight
                | PartType::CornerUpperRight
        )
    }

    /// How the link this part belongs to lies.
    pub fn pose(self) -> LinkPose {
        match self {
            PartType::EdgeLowerEnd | PartType::EdgeUpperEnd | PartType::EdgeMiddle => {
                LinkPose::OnEdge
            }
            _ => LinkPose::Flat,
        }
    }

    /// The same physical part seen with the link orientation turned by pi (the middle of a
    /// link on edge is its own counterpart).
    pub fn rotated_half_turn(self) -> PartType {
        match self {
            PartType::CornerLowerLeft => PartType::CornerUpperRight,
            PartType::CornerUpperRight => PartType::CornerLowerLeft,
            PartType::CornerUpperLeft => PartType::CornerLowerRight,
            PartType::CornerLowerRight => PartType::CornerUpperLeft,
            PartType::StraightLeft => PartType::StraightRight,
            PartType::StraightRight => PartType::StraightLeft,
            PartType::EdgeLowerEnd => PartType::EdgeUpperEnd,
            PartType::EdgeUpperEnd => PartType::EdgeLowerEnd,
            PartType::EdgeMiddle => PartType::EdgeMiddle,
        }
    }

    pub fn side(self) -> Side {
        match self {
            PartType::CornerLowerLeft | PartType::CornerUpperLeft | PartType::StraightLeft => {
                Side::Left
            }
            PartType::CornerLowerRight | PartType::CornerUpperRight | PartType::StraightRight => {
                Side::Right
            }
            _ => Side::Axis,
        }
    }

    /// Anchor of the part in the link frame `(X, Y)` (ground plane), m.
    pub fn anchor_link_frame(self, link: &LinkDimensions) -> [f64; 2] {
        let s = link.half_straight_m();
        let c = link.centreline_radius_m();
        match self {
            PartType::CornerLowerLeft => [-s, -c],
            PartType::CornerUpperLeft => [s, -c],
            PartType::CornerLowerRight => [-s, c],
            PartType::CornerUpperRight => [s, c],
            PartType::StraightLeft => [0.0, -c],
            PartType::StraightRight => [0.0, c],
            PartType::EdgeLowerEnd => [-s - c, 0.0],
            PartType::EdgeUpperEnd => [s + c, 0.0],
            PartType::EdgeMiddle => [0.0, 0.0],
        }
    }

    /// Centre of the part's template window in the link frame, m: the middle of the corner's
    /// quarter arc, or the anchor of the other parts.
    pub fn window_centre_link_frame(self, link: &LinkDimensions) -> [f64; 2] {
        let s = link.half_straight_m();
        let c = link.centreline_radius_m();
        let (dx, dy) = (c * FRAC_PI_4.cos(), c * FRAC_PI_4.sin());
        match self {
            PartType::CornerLowerLeft => [-s - dx, -dy],
            PartType::CornerUpperLeft => [s + dx, -dy],
            PartType::CornerLowerRight => [-s - dx, dy],
            PartType::CornerUpperRight => [s + dx, dy],
            _ => self.anchor_link_frame(link),
        }
    }

    /// The bus bit ([`catena_bus::msg::LinkPart`]) of this part.
    pub fn bus_bit(self) -> u32 {
        use catena_bus::msg::LinkPart as P;
        match self {
            PartType::CornerLowerLeft => P::CornerLowerLeft as u32,
            PartType::CornerUpperLeft => P::CornerUpperLeft as u32,
            PartType::CornerLowerRight => P::CornerLowerRight as u32,
            PartType::CornerUpperRight => P::CornerUpperRight as u32,
            PartType::StraightLeft => P::StraightLeft as u32,
            PartType::StraightRight => P::StraightRight as u32,
            PartType::EdgeLowerEnd => BIT_EDGE_LOWER_END,
            PartType::EdgeUpperEnd => BIT_EDGE_UPPER_END,
            PartType::EdgeMiddle => BIT_EDGE_MIDDLE,
        }
    }
}

/// One template.
#[derive(Debug, Clone)]
pub struct Template {
    pub part: PartType,
    /// Link orientation this template is drawn for, rad, in [-pi/2, pi/2).
    pub orientation_rad: f64,
    pub rows: usize,
    pub cols: usize,
    /// Row-major intensities, dB relative to the lit seabed.
    pub data: Vec<f32>,
    /// Position of the part's anchor in template pixels (sub-pixel).
    pub anchor_row: f64,
    pub anchor_col: f64,
}

/// All templates of a link at one resolution.
#[derive(Debug, Clone)]
pub struct TemplateSet {
    pub resolution_m: f64,
    pub link: LinkDimensions,
    pub templates: Vec<Template>,
}

/// The K orientations, rad, evenly spread over [-pi/2, pi/2) starting at -pi/2 (so 0, the link
/// pointing away from the sonar, is among them for even K).
pub fn orientations(k: usize) -> Vec<f64> {
    let k = k.max(1);
    (0..k)
        .map(|i| -FRAC_PI_2 + PI * i as f64 / k as f64)
        .collect()
}

/// Wraps an axial angle into [-pi/2, pi/2).
pub fn wrap_axial(a: f64) -> f64 {
    let mut x = (a + FRAC_PI_2).rem_euclid(PI) - FRAC_PI_2;
    if x >= FRAC_PI_2 {
        x -= PI;
    }
    x
}

/// True when `a` and `b` differ by an odd number of half turns (`a - b` ≈ (2k+1) pi), i.e.
/// when wrapping an orientation moved it to the other labelling of the link.
pub fn is_odd_half_turn(a: f64, b: f64) -> bool {
    (((a - b) / PI).round() as i64).rem_euclid(2) == 1
}

/// Side of the (square) template window, px.
pub fn window_px(link: &LinkDimensions, cfg: &TemplateConfig, res: f64) -> usize {
    ((cfg.window_d * link.bar_diameter_m / res).round() as usize).max(3)
}

/// Generates every part in every orientation at `resolution_m` per pixel.
pub fn generate(link: &LinkDimensions, cfg: &TemplateConfig, resolution_m: f64) -> TemplateSet {
    let mut templates = Vec::new();
    let n = window_px(link, cfg, resolution_m);
    let phis = orientations(cfg.orientations);
    let mut poses = vec![LinkPose::Flat];
    if cfg.on_edge_parts {
        poses.push(LinkPose::OnEdge);
    }
    for pose in poses {
        let rendered: Vec<LinkImage> = phis
            .iter()
            .map(|&phi| render_link(pose, phi, link, cfg, resolution_m))
            .collect();
        for part in PartType::ALL.iter().filter(|p| p.pose() == pose) {
            for (phi, img) in phis.iter().zip(&rendered) {
                templates.push(crop(img, *part, *phi, link, n));
            }
        }
    }
    // The last link of a chain (nothing beyond it): its upper parts look different.
    if cfg.chain_end_variants && cfg.context_links > 0 {
        let mut poses = vec![LinkPose::Flat];
        if cfg.on_edge_parts {
            poses.push(LinkPose::OnEdge);
        }
        for pose in poses {
            let rendered: Vec<LinkImage> = phis
                .iter()
                .map(|&phi| {
                    render_link_in_chain(pose, phi, link, cfg, resolution_m, cfg.context_links, 0)
                })
                .collect();
            let upper: &[PartType] = match pose {
                LinkPose::Flat => &[PartType::CornerUpperLeft, PartType::CornerUpperRight],
                LinkPose::OnEdge => &[PartType::EdgeUpperEnd],
            };
            for part in upper {
                for (phi, img) in phis.iter().zip(&rendered) {
                    templates.push(crop(img, *part, *phi, link, n));
                }
            }
        }
    }
    TemplateSet {
        resolution_m,
        link: *link,
        templates,
    }
}

/// A rendered flat link at one orientation (dB, see the module documentation), centred on the
/// link centre: pixel `(row, col)` is at `x = (centre_row - row) * res`,
/// `y = (col - centre_col) * res` from the centre.
#[derive(Debug, Clone)]
pub struct LinkImage {
    pub rows: usize,
    pub cols: usize,
    pub data: Vec<f32>,
    pub centre_row: f64,
    pub centre_col: f64,
    pub resolution_m: f64,
}

/// Cuts the window of `part` out of a rendered link.
fn crop(img: &LinkImage, part: PartType, phi: f64, link: &LinkDimensions, n: usize) -> Template {
    let (sp, cp) = phi.sin_cos();
    let to_px = |v: [f64; 2]| {
        let x = v[0] * cp - v[1] * sp;
        let y = v[0] * sp + v[1] * cp;
        (
            img.centre_row - x / img.resolution_m,
            img.centre_col + y / img.resolution_m,
        )
    };
    let (wr, wc) = to_px(part.window_centre_link_frame(link));
    let r0 = (wr - 0.5 * (n as f64 - 1.0)).round() as i64;
    let c0 = (wc - 0.5 * (n as f64 - 1.0)).round() as i64;
    let mut data = vec![0f32; n * n];
    for r in 0..n {
        for c in 0..n {
            let rr = r0 + r as i64;
            let cc = c0 + c as i64;
            if rr >= 0 && cc >= 0 && (rr as usize) < img.rows && (cc as usize) < img.cols {
                data[r * n + c] = img.data[rr as usize * img.cols + cc as usize];
            }
        }
    }
    let (ar, ac) = to_px(part.anchor_link_frame(link));
    Template {
        part,
        orientation_rad: wrap_axial(phi),
        rows: n,
        cols: n,
        data,
        anchor_row: ar - r0 as f64,
        anchor_col: ac - c0 as f64,
    }
}

/// Distance from the link-frame point `(x, y)` (in the link's plane) to the stadium
/// centre-line of half straight length `s` and arc radius `c`.
fn stadium_distance(x: f64, y: f64, s: f64, c: f64) -> f64 {
    let ax = x.abs();
    if ax <= s {
        (y.abs() - c).abs()
    } else {
        ((ax - s).hypot(y) - c).abs()
    }
}

/// One ring of bar in the local template frame (x forward, y starboard, z up, m).
struct Ring {
    centre: [f64; 3],
    /// Columns: the link frame's X (long axis), Y (across) and Z (normal) in local axes.
    axes: [[f64; 3]; 3],
}

impl Ring {
    fn to_link(&self, p: [f64; 3]) -> [f64; 3] {
        let d = [
            p[0] - self.centre[0],
            p[1] - self.centre[1],
            p[2] - self.centre[2],
        ];
        let dot = |a: [f64; 3]| a[0] * d[0] + a[1] * d[1] + a[2] * d[2];
        [dot(self.axes[0]), dot(self.axes[1]), dot(self.axes[2])]
    }

    fn to_local(&self, q: [f64; 3]) -> [f64; 3] {
        let mut p = self.centre;
        for (k, a) in self.axes.iter().enumerate() {
            for i in 0..3 {
                p[i] += q[k] * a[i];
            }
        }
        p
    }

    fn axis_local(&self, q: [f64; 3]) -> [f64; 3] {
        let mut v = [0.0; 3];
        for (k, a) in self.axes.iter().enumerate() {
            for i in 0..3 {
                v[i] += q[k] * a[i];
            }
        }
        v
    }
}

/// The rings of a chain around a link of `pose` centred at the origin with its long axis at
/// `phi`: the link itself (first) and `below` / `above` neighbours towards -X / +X, one pitch
/// (4 d) apart along the axis, alternately in the other pose (a chain on the seabed alternates
/// flat and on edge).
fn chain_rings(
    pose: LinkPose,
    phi: f64,
    link: &LinkDimensions,
    below: usize,
    above: usize,
) -> Vec<Ring> {
    let (sp, cp) = phi.sin_cos();
    let ax = [cp, sp, 0.0];
    let across = [-sp, cp, 0.0];
    let up = [0.0, 0.0, 1.0];
    let ring = |pose: LinkPose, along: f64| {
        let (height, axes) = match pose {
            LinkPose::Flat => (0.5 * link.bar_diameter_m, [ax, across, up]),
            // On edge: the across axis points up; the normal is horizontal.
            LinkPose::OnEdge => (0.5 * link.outer_width_m, [ax, up, [sp, -cp, 0.0]]),
        };
        Ring {
            centre: [along * cp, along * sp, height],
            axes,
        }
    };
    let mut v = vec![ring(pose, 0.0)];
    let other = match pose {
        LinkPose::Flat => LinkPose::OnEdge,
        LinkPose::OnEdge => LinkPose::Flat,
    };
    let pitch = 4.0 * link.bar_diameter_m;
    for k in 1..=below.max(above) {
        let p = if k % 2 == 1 { other } else { pose };
        if k <= below {
            v.push(ring(p, -(k as f64) * pitch));
        }
        if k <= above {
            v.push(ring(p, k as f64 * pitch));
        }
    }
    v
}

/// Renders a link (and `cfg.context_links` neighbours on each side in the chain) lying on the
/// seabed with its long axis at `phi_rad`, seen from the bottom of the image at the grazing
/// angle of `cfg` (see the module documentation). The image is centred on the link's centre.
pub fn render_link(
    pose: LinkPose,
    phi_rad: f64,
    link: &LinkDimensions,
    cfg: &TemplateConfig,
    res: f64,
) -> LinkImage {
    render_link_in_chain(
        pose,
        phi_rad,
        link,
        cfg,
        res,
        cfg.context_links,
        cfg.context_links,
    )
}

/// [`render_link`] with `below` / `above` chain neighbours towards -X / +X (0 above: the last
/// link of a chain followed from its -X end).
pub fn render_link_in_chain(
    pose: LinkPose,
    phi_rad: f64,
    link: &LinkDimensions,
    cfg: &TemplateConfig,
    res: f64,
    below: usize,
    above: usize,
) -> LinkImage {
    let d = link.bar_diameter_m;
    let rb = 0.5 * d;
    let s = link.half_straight_m();
    let c = link.centreline_radius_m();
    let h_part = rb; // the detector projects parts at the bar centre-line height of a flat link
    let rings = chain_rings(pose, phi_rad, link, below, above);
    let top = link.outer_width_m + d; // nothing is higher
    let bound = 0.5 * link.outer_length_m + d;
    let g = cfg.grazing_rad;
    let (sg, cg) = g.sin_cos();
    let tg = g.tan();
    // Ray from the sonar (far away towards -x, up) to a point: u = (cos g, 0, -sin g) in
    // (x forward, y starboard, z up).
    let u = [cg, 0.0, -sg];
    // Raster covering the link and a margin.
    let half = 0.5 * link.outer_length_m + 2.0 * d;
    let n = (2.0 * half / res).ceil() as usize + 1;
    let (rows, cols) = (n, n);
    let centre_row = 0.5 * (n as f64 - 1.0);
    let centre_col = centre_row;
    let inside = |p: [f64; 3]| -> bool {
        rings.iter().any(|r| {
            let dx = p[0] - r.centre[0];
            let dy = p[1] - r.centre[1];
            let dz = p[2] - r.centre[2];
            if dx * dx + dy * dy + dz * dz > bound * bound {
                return false;
            }
            let q = r.to_link(p);
            if q[2].abs() >= rb {
                return false;
            }
            let dp = stadium_distance(q[0], q[1], s, c);
            dp * dp + q[2] * q[2] < rb * rb
        })
    };
    // Is the ray from the sonar to p blocked by a ring? March towards the sonar until above
    // every ring.
    let step = 0.25 * res.min(0.1 * d);
    // Clearance of a point from every ring (a lower bound of the distance to the nearest bar
    // surface: the tube's exact distance near a ring, the bounding sphere's farther away).
    let clearance = |q: [f64; 3]| -> f64 {
        rings
            .iter()
            .map(|r| {
                let (dx, dy, dz) = (q[0] - r.centre[0], q[1] - r.centre[1], q[2] - r.centre[2]);
                let far = (dx * dx + dy * dy + dz * dz).sqrt() - bound;
                if far > 0.0 {
                    return far;
                }
                let l = r.to_link(q);
                // stadium_distance with a plain square root (hypot is slow; this only decides
                // how far to skip, with a margin).
                let ax = l[0].abs();
                let dp = if ax <= s {
                    (l[1].abs() - c).abs()
                } else {
                    let ex = ax - s;
                    ((ex * ex + l[1] * l[1]).sqrt() - c).abs()
                };
                (dp * dp + l[2] * l[2]).sqrt() - rb
            })
            .fold(f64::INFINITY, f64::min)
    };
    // The march skips the samples that the clearance proves outside every ring: the same
    // samples are tested as in a plain march (the same result), several times cheaper.
    let blocked = |p: [f64; 3], skip: f64| -> bool {
        let mut t = skip;
        loop {
            let q = [p[0] - u[0] * t, p[1], p[2] - u[2] * t];
            if q[2] >= top {
                return false;
            }
            let jump = ((clearance(q) - 1e-6) / step).min(1e6);
            if jump >= 1.0 {
                // The ray is a unit vector: the next `jump` samples stay clear of every ring
                // (`as` truncates: the floor of a positive number).
                for _ in 0..jump as usize {
                    t += step;
                }
                continue;
            }
            if inside(q) {
                return true;
            }
            t += step;
        }
    };
    let to_px = |x: f64, y: f64| (centre_row - x / res, centre_col + y / res);
    let mut echo = vec![0f64; rows * cols];
    let splat = |buf: &mut Vec<f64>, x: f64, y: f64, w: f64| {
        let (fr, fc) = to_px(x, y);
        let r0 = fr.floor();
        let c0 = fc.floor();
        let (ar, ac) = (fr - r0, fc - c0);
        for (dr, wr) in [(0.0, 1.0 - ar), (1.0, ar)] {
            for (dc, wc) in [(0.0, 1.0 - ac), (1.0, ac)] {
                let r = r0 + dr;
                let cc = c0 + dc;
                if r >= 0.0 && cc >= 0.0 && (r as usize) < rows && (cc as usize) < cols {
                    buf[r as usize * cols + cc as usize] += w * wr * wc;
                }
            }
        }
    };
    // Centre-line samples of the stadium (link frame): point and in-plane outward normal.
    let mut line: Vec<([f64; 2], [f64; 2])> = Vec::new();
    let dl = 0.5 * res;
    let ns = ((2.0 * s) / dl).ceil().max(1.0) as usize;
    for i in 0..ns {
        let x = -s + 2.0 * s * (i as f64 + 0.5) / ns as f64;
        line.push(([x, -c], [0.0, -1.0]));
        line.push(([x, c], [0.0, 1.0]));
    }
    let na = ((PI * c) / dl).ceil().max(1.0) as usize;
    for i in 0..na {
        let b = -FRAC_PI_2 + PI * (i as f64 + 0.5) / na as f64;
        line.push(([s + c * b.cos(), c * b.sin()], [b.cos(), b.sin()]));
        line.push(([-s - c * b.cos(), c * b.sin()], [-b.cos(), b.sin()]));
    }
    let n_alpha = 32;
    for ring in &rings {
        for (p, nrm) in &line {
            let pc = ring.to_local([p[0], p[1], 0.0]);
            let n1 = ring.axis_local([nrm[0], nrm[1], 0.0]);
            let n2 = ring.axis_local([0.0, 0.0, 1.0]);
            for k in 0..n_alpha {
                let alpha = 2.0 * PI * (k as f64 + 0.5) / n_alpha as f64;
                let (sa, ca) = alpha.sin_cos();
                let n3 = [
                    ca * n1[0] + sa * n2[0],
                    ca * n1[1] + sa * n2[1],
                    ca * n1[2] + sa * n2[2],
                ];
                let facing = -(n3[0] * u[0] + n3[1] * u[1] + n3[2] * u[2]);
                if facing <= 0.0 {
                    continue;
                }
                let q = [pc[0] + rb * n3[0], pc[1] + rb * n3[1], pc[2] + rb * n3[2]];
                if q[2] < 0.0 || blocked(q, 2.0 * step) {
                    continue;
                }
                let xi = q[0] - (q[2] - h_part) * tg;
                splat(&mut echo, xi, q[1], facing.powf(cfg.echo_exponent));
            }
        }
    }
    // Seabed: lit or in the rings' shadow. The ground point drawn at image x' is at
    // x = x' - h_part tan g.
    let mut lit = vec![1f64; rows * cols];
    for r in 0..rows {
        for col in 0..cols {
            let x = (centre_row - r as f64) * res - h_part * tg;
            let y = (col as f64 - centre_col) * res;
            if blocked([x, y, 0.0], step) {
                lit[r * cols + col] = 0.0;
            }
        }
    }
    let sigma = cfg.blur_m / res;
    let echo = blur(&echo, rows, cols, sigma);
    let lit = blur(&lit, rows, cols, sigma);
    // The echo scale is that of the centre link (the same for every orientation of a pose).
    let peak = echo.iter().cloned().fold(0.0, f64::max).max(1e-12);
    let gain = 10f64.powf(cfg.echo_db / 10.0) / peak;
    let floor = 10f64.powf(-cfg.shadow_db / 10.0);
    let data = echo
        .iter()
        .zip(&lit)
        .map(|(&e, &l)| (10.0 * (l + gain * e + floor).log10()) as f32)
        .collect();
    LinkImage {
        rows,
        cols,
        data,
        centre_row,
        centre_col,
        resolution_m: res,
    }
}

/// Separable Gaussian blur of standard deviation `sigma_px` (no-op below 0.1 px).
fn blur(src: &[f64], rows: usize, cols: usize, sigma_px: f64) -> Vec<f64> {
    if sigma_px < 0.1 {
        return src.to_vec();
    }
    let half = (3.0 * sigma_px).ceil() as isize;
    let kernel: Vec<f64> = (-half..=half)
        .map(|i| (-(i * i) as f64 / (2.0 * sigma_px * sigma_px)).exp())
        .collect();
    let ksum: f64 = kernel.iter().sum();
    let mut tmp = vec![0.0; rows * cols];
    for r in 0..rows {
        for c in 0..cols {
            let mut acc = 0.0;
            let mut wsum = 0.0;
            for (k, w) in kernel.iter().enumerate() {
                let cc = c as isize + k as isize - half;
                if cc >= 0 && (cc as usize) < cols {
                    acc += w * src[r * cols + cc as usize];
                    wsum += w;
                }
            }
            tmp[r * cols + c] = if wsum > 0.0 { acc / wsum } else { 0.0 };
        }
    }
    let _ = ksum;
    let mut out = vec![0.0; rows * cols];
    for r in 0..rows {
        for c in 0..cols {
            let mut acc = 0.0;
            let mut wsum = 0.0;
            for (k, w) in kernel.iter().enumerate() {
                let rr = r as isize + k as isize - half;
                if rr >= 0 && (rr as usize) < rows {
                    acc += w * tmp[rr as usize * cols + c];
                    wsum += w;
                }
            }
            out[r * cols + c] = if wsum > 0.0 { acc / wsum } else { 0.0 };
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cfg() -> TemplateConfig {
        TemplateConfig::default()
    }

    fn link() -> LinkDimensions {
        LinkDimensions::studless(0.13)
    }

    /// dB value of the rendered link at link-frame point (X, Y) (nearest pixel).
    fn at(img: &LinkImage, phi: f64, x: f64, y: f64) -> f32 {
        let (sp, cp) = phi.sin_cos();
        let lx = x * cp - y * sp;
        let ly = x * sp + y * cp;
        let r = (img.centre_row - lx / img.resolution_m).round() as usize;
        let c = (img.centre_col + ly / img.resolution_m).round() as usize;
        img.data[r * img.cols + c]
    }

    #[test]
    fn one_template_per_part_and_orientation_all_the_same_size() {
        let set = generate(&link(), &cfg(), 0.01);
        assert_eq!(set.templates.len(), 12 * cfg().orientations);
        let n = window_px(&link(), &cfg(), 0.01);
        for t in &set.templates {
            assert_eq!((t.rows, t.cols), (n, n));
            assert_eq!(t.data.len(), n * n);
            assert!(t.anchor_row >= 0.0 && t.anchor_row < n as f64, "{t:?}");
            assert!(t.anchor_col >= 0.0 && t.anchor_col < n as f64);
            assert!(t.data.iter().all(|v| v.is_finite()));
            assert!((-FRAC_PI_2..FRAC_PI_2).contains(&t.orientation_rad));
            // Every template has structure (echo and seabed).
            let max = t.data.iter().cloned().fold(f32::MIN, f32::max);
            let min = t.data.iter().cloned().fold(f32::MAX, f32::min);
            assert!(
                max - min > 10.0,
                "{:?} {}: {min}..{max}",
                t.part,
                t.orientation_rad
            );
        }
    }

    #[test]
    fn template_size_scales_with_resolution() {
        let a = window_px(&link(), &cfg(), 0.005);
        let b = window_px(&link(), &cfg(), 0.01);
        assert!((a as f64 / b as f64 - 2.0).abs() < 0.1);
    }

    fn alone() -> TemplateConfig {
        TemplateConfig {
            context_links: 0,
            ..cfg()
        }
    }

    #[test]
    fn bars_echo_the_interior_is_shadowed_the_seabed_outside_is_lit() {
        let res = 0.005;
        let img = render_link(LinkPose::Flat, 0.0, &link(), &alone(), res);
        let l = link();
        let (s, c, d) = (
            l.half_straight_m(),
            l.centreline_radius_m(),
            l.bar_diameter_m,
        );
        // The near arc faces the sonar: the brightest part, at the echo peak, in front of the
        // bar's axis (the surface facing the sonar is d/2 nearer).
        let near = (0..20)
            .map(|k| at(&img, 0.0, -s - c - k as f64 * 0.05 * d, 0.0))
            .fold(f32::MIN, f32::max);
        assert!(near > cfg().echo_db as f32 - 4.0, "near arc {near}");
        // A straight side (along the beam) still echoes, above the seabed.
        let side = (0..10)
            .map(|k| at(&img, 0.0, 0.0, -c + (k as f64 - 5.0) * 0.1 * d))
            .fold(f32::MIN, f32::max);
        assert!(side > -3.0 && side < near, "side {side} near {near}");
        // The middle of the ring is in the near arc's shadow.
        let inside = at(&img, 0.0, -0.5 * s, 0.0);
        assert!(inside < side - 10.0, "inside {inside}");
        // Beside the link the seabed is lit (0 dB).
        let out = at(&img, 0.0, 0.0, -c - 1.5 * d);
        assert!(out.abs() < 1.0, "outside {out}");
    }

    #[test]
    fn a_link_across_the_beam_shows_its_near_side_and_hides_the_far_one_partly() {
        let res = 0.005;
        let l = link();
        let (c, d) = (l.centreline_radius_m(), l.bar_diameter_m);
        // phi = -90 deg: +X points to port, so the left side (Y < 0) is the one nearer the sonar.
        let phi = -FRAC_PI_2;
        let img = render_link(LinkPose::Flat, phi, &l, &alone(), res);
        let best = |y: f64| {
            (0..12)
                .map(|k| at(&img, phi, 0.0, y + (k as f64 - 6.0) * 0.1 * d))
                .fold(f32::MIN, f32::max)
        };
        let near = best(-c);
        let far = best(c);
        assert!(near > far, "near {near} far {far}");
        assert!(near > cfg().echo_db as f32 - 6.0);
    }

    #[test]
    fn anchors_of_one_side_are_collinear_and_inside_their_windows() {
        let l = link();
        let set = generate(&l, &alone(), 0.01);
        for t in set
            .templates
            .iter()
            .filter(|t| t.part.pose() == LinkPose::Flat)
        {
            // The anchor lies on the bar: the template is bright within a bar radius of it.
            let r = t.anchor_row.round() as i64;
            let c = t.anchor_col.round() as i64;
            let w = (0.5 * l.bar_diameter_m / 0.01).ceil() as i64 + 1;
            let mut best = f32::MIN;
            for dr in -w..=w {
                for dc in -w..=w {
                    let (rr, cc) = (r + dr, c + dc);
                    if rr >= 0 && cc >= 0 && (rr as usize) < t.rows && (cc as usize) < t.cols {
                        best = best.max(t.data[rr as usize * t.cols + cc as usize]);
                    }
                }
            }
            // Bars running along the beam echo about as much as the seabed; bars hidden in the
            // ring's own shadow are dimmer; none is as dark as a shadow.
            assert!(
                best > -6.0,
                "{:?} at {:.0} deg: {best}",
                t.part,
                t.orientation_rad.to_degrees()
            );
        }
        let a = PartType::CornerLowerLeft.anchor_link_frame(&l);
        let b = PartType::StraightLeft.anchor_link_frame(&l);
        let u = PartType::CornerUpperLeft.anchor_link_frame(&l);
        assert!((a[1] - b[1]).abs() < 1e-12 && (b[1] - u[1]).abs() < 1e-12);
    }

    #[test]
    fn a_link_on_edge_shows_its_near_end_brightest_and_its_top_bar() {
        let res = 0.005;
        let l = link();
        let img = render_link(LinkPose::OnEdge, 0.0, &l, &alone(), res);
        let (s, c, d) = (
            l.half_straight_m(),
            l.centreline_radius_m(),
            l.bar_diameter_m,
        );
        let max_near = |x0: f64| {
            (0..20)
                .map(|k| at(&img, 0.0, x0 - k as f64 * 0.05 * d, 0.0))
                .fold(f32::MIN, f32::max)
        };
        // The vertical end arc facing the sonar piles its echo in front of its foot.
        let near_end = max_near(-s - c);
        assert!(near_end > cfg().echo_db as f32 - 3.0, "near end {near_end}");
        // Beside the link (half a width out) the bar shadows nothing: lit seabed.
        let beside = at(&img, 0.0, 0.0, 1.5 * d);
        assert!(beside.abs() < 1.0, "beside {beside}");
        // Behind the tall link the seabed is in shadow.
        let behind = at(&img, 0.0, s + c + 1.5 * d, 0.0);
        assert!(behind < -10.0, "behind {behind}");
        // With its chain neighbours (flat links), their sides appear beside it.
        let ctx = render_link(LinkPose::OnEdge, 0.0, &l, &cfg(), res);
        let pitch = 4.0 * d;
        let side = (0..10)
            .map(|k| at(&ctx, 0.0, pitch - 0.3 * s, -c + (k as f64 - 5.0) * 0.1 * d))
            .fold(f32::MIN, f32::max);
        assert!(side > -3.0, "neighbour's side {side}");
    }

    #[test]
    fn half_turn_maps_parts_and_anchors_consistently() {
        let l = LinkDimensions::studless(0.1);
        for p in PartType::ALL {
            let q = p.rotated_half_turn();
            assert_eq!(q.rotated_half_turn(), p);
            assert_eq!(p.pose(), q.pose());
            if p.side() == Side::Axis {
                assert_eq!(q.side(), Side::Axis);
            } else {
                assert_ne!(p.side(), q.side());
            }
            let a = p.anchor_link_frame(&l);
            let b = q.anchor_link_frame(&l);
            assert!((a[0] + b[0]).abs() < 1e-12 && (a[1] + b[1]).abs() < 1e-12);
            let a = p.window_centre_link_frame(&l);
            let b = q.window_centre_link_frame(&l);
            assert!((a[0] + b[0]).abs() < 1e-12 && (a[1] + b[1]).abs() < 1e-12);
        }
    }

    #[test]
    fn a_half_turn_of_the_link_gives_the_counterpart_template() {
        // The ring at phi + pi is the same image, so LL(phi) = UR(phi + pi) pixel for pixel.
        let l = link();
        let res = 0.01;
        let n = window_px(&l, &cfg(), res);
        let phi = 0.3;
        let a = crop(
            &render_link(LinkPose::Flat, phi, &l, &cfg(), res),
            PartType::CornerLowerLeft,
            phi,
            &l,
            n,
        );
        let b = crop(
            &render_link(LinkPose::Flat, phi + PI, &l, &cfg(), res),
            PartType::CornerUpperRight,
            phi + PI,
            &l,
            n,
        );
        let diff = a
            .data
            .iter()
            .zip(&b.data)
            .map(|(x, y)| (x - y).abs())
            .fold(0f32, f32::max);
        assert!(diff < 0.5, "max difference {diff} dB");
        assert!((a.anchor_row - b.anchor_row).abs() < 1e-6);
    }

    #[test]
    fn wrap_axial_range() {
        for a in [-7.0, -PI, -FRAC_PI_2, 0.0, 1.0, FRAC_PI_2, PI, 9.0] {
            let w = wrap_axial(a);
            assert!((-FRAC_PI_2..FRAC_PI_2).contains(&w), "{a} -> {w}");
            let k = ((a - w) / PI).round();
            assert!((a - w - k * PI).abs() < 1e-9);
        }
        assert_eq!(orientations(4).len(), 4);
        assert!((orientations(4)[2]).abs() < 1e-12);
        assert!(is_odd_half_turn(PI + 0.1, 0.1));
        assert!(!is_odd_half_turn(2.0 * PI + 0.1, 0.1));
        assert!(!is_odd_half_turn(0.1 - 1e-15, 0.1));
    }
}

#[cfg(test)]
mod look {
    use super::*;

    /// Development aid: writes the rendered link at a few orientations to /tmp/percdet.
    #[test]
    #[ignore = "writes images to /tmp/percdet"]
    fn write_rendered_links() {
        let l = LinkDimensions::studless(0.13);
        std::fs::create_dir_all("/tmp/percdet").unwrap();
        for (pose, deg) in [
            (LinkPose::Flat, 0.0f64),
            (LinkPose::Flat, 45.0),
            (LinkPose::Flat, -90.0),
            (LinkPose::OnEdge, 0.0),
            (LinkPose::OnEdge, -45.0),
        ] {
            let img = render_link(
                pose,
                deg.to_radians(),
                &l,
                &TemplateConfig::default(),
                0.005,
            );
            let (lo, hi) = (-20f32, 20f32);
            let px: Vec<u8> = img
                .data
                .iter()
                .map(|&v| (255.0 * ((v - lo) / (hi - lo)).clamp(0.0, 1.0)) as u8)
                .collect();
            let f = std::fs::File::create(format!("/tmp/percdet/link_{pose:?}_{deg}.png")).unwrap();
            let mut e = png::Encoder::new(f, img.cols as u32, img.rows as u32);
            e.set_color(png::ColorType::Grayscale);
            e.set_depth(png::BitDepth::Eight);
            e.write_header().unwrap().write_image_data(&px).unwrap();
        }
    }
}
