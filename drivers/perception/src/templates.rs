//! Link-part templates (the paper's "pattern matching" templates), generated from the known link
//! dimensions and the image resolution: the four link corners and the straight side, each in K
//! orientations.
//!
//! Image convention (that of [`crate::polar`]): row 0 is the far end of the fan and rows grow
//! towards the sonar; columns grow to starboard. In sonar metres (x forward, y starboard) a
//! template pixel `(row, col)` is at `x = -(row - anchor_row) * res`, `y = (col - anchor_col) * res`
//! from the part's anchor.
//!
//! Orientation `phi` of a link (sonar frame, rad): angle of its long axis from the sonar's x axis,
//! positive towards starboard, taken in [-pi/2, pi/2). With `a = (cos phi, sin phi)` and
//! `b = (-sin phi, cos phi)` a link-frame point `(X, Y)` is at `centre + X a + Y b`. "Lower" parts
//! are at negative X (nearer the sonar when phi = 0), "left" parts at negative Y (port).
//!
//! Each part has an *anchor* on the bar centre-line: the corners at the tangency point between the
//! end arc and the straight side `(±s, ±c)`, the straight side at its middle `(0, ±c)`
//! (`s` = half straight length, `c` = end-arc radius; see [`LinkDimensions`]). So the three parts
//! of one side are collinear on the side line, which is what the orientation fit needs.
//!
//! What a bar looks like (the echo model): the sonar sees each bar as a round tube of diameter d
//! lying on the seabed, from a low grazing angle `g`. Only the half of the tube's surface facing
//! the sonar echoes, with strength `max(0, -n.u)^p` (n the surface normal, u the ray); each
//! surface point appears at the slant range of the point, so the echo is a stripe just in front
//! of the bar's centre-line (elevation-projected: higher points come nearer), brightest where the
//! bar faces the sonar and faint where it runs along the beam. Behind the bar (farther along the
//! beam) the seabed is in the bar's acoustic shadow, darker than the seabed around. The template
//! is rendered by sampling the tube's surface along the part's centre-line, blurred by the sonar's
//! point-spread; the seabed is the zero level.

use crate::config::{LinkDimensions, TemplateConfig};
use std::f64::consts::{FRAC_PI_2, PI};

/// The template types (link parts) of a studless link.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum PartType {
    CornerLowerLeft,
    CornerUpperLeft,
    CornerLowerRight,
    CornerUpperRight,
    /// A straight side; left or right is decided by link identification.
    Straight,
}

/// Which side of the link a part is on (`Y < 0` left/port, `Y > 0` right/starboard).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Side {
    Left,
    Right,
}

impl PartType {
    /// Every template type, in a fixed order.
    pub const ALL: [PartType; 5] = [
        PartType::CornerLowerLeft,
        PartType::CornerUpperLeft,
        PartType::CornerLowerRight,
        PartType::CornerUpperRight,
        PartType::Straight,
    ];

    /// Short name for logs and reports.
    pub fn name(self) -> &'static str {
        match self {
            PartType::CornerLowerLeft => "corner-lower-left",
            PartType::CornerUpperLeft => "corner-upper-left",
            PartType::CornerLowerRight => "corner-lower-right",
            PartType::CornerUpperRight => "corner-upper-right",
            PartType::Straight => "straight",
        }
    }

    pub fn is_corner(self) -> bool {
        self != PartType::Straight
    }

    /// The same physical part seen with the link orientation turned by pi (a link is symmetric
    /// under that turn: its lower-left corner becomes the upper-right one).
    pub fn rotated_half_turn(self) -> PartType {
        match self {
            PartType::CornerLowerLeft => PartType::CornerUpperRight,
            PartType::CornerUpperRight => PartType::CornerLowerLeft,
            PartType::CornerUpperLeft => PartType::CornerLowerRight,
            PartType::CornerLowerRight => PartType::CornerUpperLeft,
            PartType::Straight => PartType::Straight,
        }
    }

    /// Anchor of the part in the link frame `(X, Y)`, m. The straight side's anchor depends on
    /// the side it is assigned to; for the corners `side` is ignored.
    pub fn anchor_link_frame(self, link: &LinkDimensions, side: Side) -> [f64; 2] {
        let s = link.half_straight_m();
        let c = link.centreline_radius_m();
        match self {
            PartType::CornerLowerLeft => [-s, -c],
            PartType::CornerUpperLeft => [s, -c],
            PartType::CornerLowerRight => [-s, c],
            PartType::CornerUpperRight => [s, c],
            PartType::Straight => match side {
                Side::Left => [0.0, -c],
                Side::Right => [0.0, c],
            },
        }
    }

    /// Side of a corner (`None` for the straight side, whose side is not known from its look).
    pub fn side(self) -> Option<Side> {
        match self {
            PartType::CornerLowerLeft | PartType::CornerUpperLeft => Some(Side::Left),
            PartType::CornerLowerRight | PartType::CornerUpperRight => Some(Side::Right),
            PartType::Straight => None,
        }
    }

    /// The bus bit ([`catena_bus::msg::LinkPart`]) of this part on `side`.
    pub fn bus_bit(self, side: Side) -> u32 {
        use catena_bus::msg::LinkPart as P;
        (match (self, side) {
            (PartType::CornerLowerLeft, _) => P::CornerLowerLeft,
            (PartType::CornerUpperLeft, _) => P::CornerUpperLeft,
            (PartType::CornerLowerRight, _) => P::CornerLowerRight,
            (PartType::CornerUpperRight, _) => P::CornerUpperRight,
            (PartType::Straight, Side::Left) => P::StraightLeft,
            (PartType::Straight, Side::Right) => P::StraightRight,
        }) as u32
    }

    /// Centre-line of the part in the link frame, relative to the part's anchor, as points with
    /// unit tangents, sampled every `step_m`.
    fn centreline(self, link: &LinkDimensions, lead_m: f64, step_m: f64) -> Vec<([f64; 2], [f64; 2])> {
        let s = link.half_straight_m();
        let c = link.centreline_radius_m();
        let anchor = self.anchor_link_frame(link, Side::Left);
        let mut pts = Vec::new();
        let mut segment = |a: [f64; 2], b: [f64; 2]| {
            let len = ((b[0] - a[0]).powi(2) + (b[1] - a[1]).powi(2)).sqrt();
            let n = (len / step_m).ceil().max(1.0) as usize;
            let t = [(b[0] - a[0]) / len, (b[1] - a[1]) / len];
            for i in 0..=n {
                let f = i as f64 / n as f64;
                pts.push(([a[0] + f * (b[0] - a[0]), a[1] + f * (b[1] - a[1])], t));
            }
        };
        // Straight parts are along X.
        let (arc_centre, arc_from, arc_to, lead_to) = match self {
            PartType::Straight => {
                segment([-s, -c], [s, -c]);
                (None, 0.0, 0.0, None)
            }
            PartType::CornerLowerLeft => (Some([-s, 0.0]), -FRAC_PI_2, -PI, Some([-s + lead_m, -c])),
            PartType::CornerUpperLeft => (Some([s, 0.0]), -FRAC_PI_2, 0.0, Some([s - lead_m, -c])),
            PartType::CornerLowerRight => (Some([-s, 0.0]), FRAC_PI_2, PI, Some([-s + lead_m, c])),
            PartType::CornerUpperRight => (Some([s, 0.0]), FRAC_PI_2, 0.0, Some([s - lead_m, c])),
        };
        if let Some(end) = lead_to {
            if lead_m > 0.0 {
                segment(self.anchor_link_frame(link, Side::Left), end);
            }
        }
        if let Some(o) = arc_centre {
            let sweep = arc_to - arc_from;
            let n = ((sweep.abs() * c) / step_m).ceil().max(1.0) as usize;
            for i in 0..=n {
                let b = arc_from + sweep * i as f64 / n as f64;
                let p = [o[0] + c * b.cos(), o[1] + c * b.sin()];
                // Tangent of the circle (direction does not matter for the echo model).
                pts.push((p, [-b.sin(), b.cos()]));
            }
        }
        pts.into_iter()
            .map(|(p, t)| ([p[0] - anchor[0], p[1] - anchor[1]], t))
            .collect()
    }
}

/// One rendered template.
#[derive(Debug, Clone)]
pub struct Template {
    pub part: PartType,
    /// Link orientation this template is drawn for, rad, in [-pi/2, pi/2).
    pub orientation_rad: f64,
    pub rows: usize,
    pub cols: usize,
    /// Row-major intensities (seabed = 0, echo peak = 1, shadow < 0).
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
    (0..k).map(|i| -FRAC_PI_2 + PI * i as f64 / k as f64).collect()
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

/// Generates every part in every orientation at `resolution_m` per pixel.
pub fn generate(link: &LinkDimensions, cfg: &TemplateConfig, resolution_m: f64) -> TemplateSet {
    let mut templates = Vec::new();
    for part in PartType::ALL {
        for phi in orientations(cfg.orientations) {
            templates.push(render(part, phi, link, cfg, resolution_m));
        }
    }
    TemplateSet {
        resolution_m,
        link: *link,
        templates,
    }
}

/// Renders one part at link orientation `phi_rad` (see the module documentation).
pub fn render(
    part: PartType,
    phi_rad: f64,
    link: &LinkDimensions,
    cfg: &TemplateConfig,
    res: f64,
) -> Template {
    let d = link.bar_diameter_m;
    let r_bar = 0.5 * d;
    let step = (0.25 * res).min(0.05 * d);
    let line = part.centreline(link, cfg.corner_lead_d * d, step);
    let (sp, cp) = phi_rad.sin_cos();
    // Link frame -> sonar metres (relative to the anchor).
    let to_sonar = |v: [f64; 2]| [v[0] * cp - v[1] * sp, v[0] * sp + v[1] * cp];
    let line: Vec<([f64; 2], [f64; 2])> = line
        .into_iter()
        .map(|(p, t)| (to_sonar(p), to_sonar(t)))
        .collect();

    let g = cfg.grazing_rad;
    let (sg, cg) = g.sin_cos();
    // Shadow behind the bar along the beam, from the tangent ray over the tube (ground distance
    // (d/2)(1 + 1/cos g)/tan g from the bar's centre) converted to slant range.
    let shadow_start = r_bar * cg + r_bar * sg;
    let shadow_end = r_bar * (1.0 + 1.0 / cg) / g.tan() * cg + r_bar * sg;

    // Window: bounding box of the centre-line, grown by the bar radius and the margin.
    let grow = r_bar + cfg.margin_d * d;
    let (mut xmin, mut xmax, mut ymin, mut ymax) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
    for (p, _) in &line {
        xmin = xmin.min(p[0]);
        xmax = xmax.max(p[0]);
        ymin = ymin.min(p[1]);
        ymax = ymax.max(p[1]);
    }
    xmin -= grow;
    xmax += grow;
    ymin -= grow;
    ymax += grow;
    let rows = ((xmax - xmin) / res).ceil() as usize + 1;
    let cols = ((ymax - ymin) / res).ceil() as usize + 1;
    // Pixel (row, col) <-> sonar offset: x = xmax - row * res, y = ymin + col * res.
    let anchor_row = xmax / res;
    let anchor_col = -ymin / res;

    let mut echo = vec![0f64; rows * cols];
    let mut shadow = vec![0f64; rows * cols];
    let splat = |buf: &mut Vec<f64>, x: f64, y: f64, w: f64| {
        let fr = (xmax - x) / res;
        let fc = (y - ymin) / res;
        let r0 = fr.floor();
        let c0 = fc.floor();
        let (ar, ac) = (fr - r0, fc - c0);
        for (dr, wr) in [(0.0, 1.0 - ar), (1.0, ar)] {
            for (dc, wc) in [(0.0, 1.0 - ac), (1.0, ac)] {
                let r = r0 + dr;
                let c = c0 + dc;
                if r >= 0.0 && c >= 0.0 && (r as usize) < rows && (c as usize) < cols {
                    buf[r as usize * cols + c as usize] += w * wr * wc;
                }
            }
        }
    };
    // Ray direction u in (x forward, y starboard, h up): forward and down at the grazing angle.
    let n_alpha = 24;
    for (p, t) in &line {
        let nh = [-t[1], t[0]];
        for i in 0..n_alpha {
            let alpha = PI * (i as f64 + 0.5) / n_alpha as f64;
            let (sa, ca) = alpha.sin_cos();
            // Surface normal (horizontal part along nh, vertical part up).
            let n = [ca * nh[0], ca * nh[1], sa];
            let n_dot_u = n[0] * cg - n[2] * sg;
            let facing = -n_dot_u;
            if facing <= 0.0 {
                continue;
            }
            let w = facing.powf(cfg.echo_exponent);
            let dr = r_bar * n_dot_u; // slant-range offset of the surface point
            let dy = r_bar * n[1];
            splat(&mut echo, p[0] + dr, p[1] + dy, w);
        }
        // Shadow footprint behind this centre-line point.
        let mut x = shadow_start;
        while x <= shadow_end {
            let mut y = -r_bar;
            while y <= r_bar {
                splat(&mut shadow, p[0] + x, p[1] + y, 1.0);
                y += 0.5 * res;
            }
            x += 0.5 * res;
        }
    }
    let echo = blur(&echo, rows, cols, cfg.blur_m / res);
    let peak = echo.iter().cloned().fold(0.0, f64::max).max(1e-12);
    let data = echo
        .iter()
        .zip(&shadow)
        .map(|(&e, &s)| {
            let e = e / peak;
            if s > 0.0 && e < 0.05 {
                -(cfg.shadow_contrast as f32)
            } else {
                e as f32
            }
        })
        .collect::<Vec<f32>>();
    // A light blur again so the shadow edge is not sharper than the sonar resolves.
    let data64: Vec<f64> = data.iter().map(|&v| v as f64).collect();
    let data = blur(&data64, rows, cols, 0.5 * cfg.blur_m / res)
        .into_iter()
        .map(|v| v as f32)
        .collect();
    Template {
        part,
        orientation_rad: wrap_axial(phi_rad),
        rows,
        cols,
        data,
        anchor_row,
        anchor_col,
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
            for (k, w) in kernel.iter().enumerate() {
                let cc = c as isize + k as isize - half;
                if cc >= 0 && (cc as usize) < cols {
                    acc += w * src[r * cols + cc as usize];
                }
            }
            tmp[r * cols + c] = acc / ksum;
        }
    }
    let mut out = vec![0.0; rows * cols];
    for r in 0..rows {
        for c in 0..cols {
            let mut acc = 0.0;
            for (k, w) in kernel.iter().enumerate() {
                let rr = r as isize + k as isize - half;
                if rr >= 0 && (rr as usize) < rows {
                    acc += w * tmp[rr as usize * cols + c];
                }
            }
            out[r * cols + c] = acc / ksum;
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

    /// Intensity-weighted centroid of the positive (echo) pixels, in sonar metres from the anchor.
    fn echo_centroid(t: &Template, res: f64) -> [f64; 2] {
        let (mut sx, mut sy, mut sw) = (0.0, 0.0, 0.0);
        for r in 0..t.rows {
            for c in 0..t.cols {
                let v = t.data[r * t.cols + c] as f64;
                if v > 0.2 {
                    sx += v * -(r as f64 - t.anchor_row) * res;
                    sy += v * (c as f64 - t.anchor_col) * res;
                    sw += v;
                }
            }
        }
        [sx / sw, sy / sw]
    }

    #[test]
    fn one_template_per_part_and_orientation() {
        let link = LinkDimensions::studless(0.135);
        let set = generate(&link, &cfg(), 0.01);
        assert_eq!(set.templates.len(), 5 * cfg().orientations);
        for t in &set.templates {
            assert_eq!(t.data.len(), t.rows * t.cols);
            assert!(t.anchor_row >= 0.0 && t.anchor_row < t.rows as f64);
            assert!(t.anchor_col >= 0.0 && t.anchor_col < t.cols as f64);
            assert!(t.data.iter().all(|v| v.is_finite()));
            assert!((-FRAC_PI_2..FRAC_PI_2).contains(&t.orientation_rad));
        }
    }

    #[test]
    fn template_size_scales_with_resolution() {
        let link = LinkDimensions::studless(0.135);
        let a = render(PartType::Straight, 0.0, &link, &cfg(), 0.005);
        let b = render(PartType::Straight, 0.0, &link, &cfg(), 0.01);
        assert!((a.rows as f64 / b.rows as f64 - 2.0).abs() < 0.1);
        assert!((a.cols as f64 / b.cols as f64 - 2.0).abs() < 0.15);
    }

    #[test]
    fn bar_across_the_beam_echoes_in_front_and_casts_a_shadow_behind() {
        // phi = -90 deg: the link lies across the beam; its straight side runs along y.
        let link = LinkDimensions::studless(0.135);
        let res = 0.005;
        let t = render(PartType::Straight, -FRAC_PI_2, &link, &cfg(), res);
        assert!(t.cols > t.rows, "a bar across the beam is wide: {}x{}", t.rows, t.cols);
        // Echo centroid is in front (smaller x = nearer the sonar) of the centre-line, within d/2.
        let cen = echo_centroid(&t, res);
        assert!(cen[0] < 0.0 && cen[0] > -0.5 * link.bar_diameter_m, "{cen:?}");
        assert!(cen[1].abs() < 0.01, "{cen:?}");
        // Behind the bar (x > 0 by about a diameter) the template is below the seabed level.
        let col = t.anchor_col.round() as usize;
        let row_behind = (t.anchor_row - 1.2 * link.bar_diameter_m / res).round() as usize;
        assert!(t.data[row_behind * t.cols + col] < -0.05);
        // In front of the echo the seabed level (0) is kept.
        let row_front = (t.anchor_row + 0.9 * link.bar_diameter_m / res).round() as usize;
        assert!(t.data[row_front * t.cols + col].abs() < 0.05);
    }

    #[test]
    fn bar_along_the_beam_echoes_weaker_than_across() {
        let link = LinkDimensions::studless(0.135);
        let mut c = cfg();
        c.shadow_contrast = 0.0;
        // Raw (un-normalised) comparison through a shared corner: the near arc of a lower corner
        // faces the sonar, the straight lead-in runs along the beam.
        let t = render(PartType::CornerLowerLeft, 0.0, &link, &c, 0.005);
        let res = 0.005;
        let s = link.centreline_radius_m();
        // Sample on the lead-in straight (x > 0 from the anchor, y = 0) and on the arc bottom.
        // Maximum within half a bar diameter (the echo lies up to d/2 in front of the axis).
        let w = (0.5 * link.bar_diameter_m / res).ceil() as i32;
        let at = |x: f64, y: f64| {
            let mut best: f32 = 0.0;
            for dr in -w..=w {
                for dc in -w..=w {
                    let r = (t.anchor_row - x / res).round() as i32 + dr;
                    let cc = (t.anchor_col + y / res).round() as i32 + dc;
                    if r >= 0 && cc >= 0 && (r as usize) < t.rows && (cc as usize) < t.cols {
                        best = best.max(t.data[r as usize * t.cols + cc as usize]);
                    }
                }
            }
            best
        };
        let along = at(0.5 * c.corner_lead_d * link.bar_diameter_m, 0.0);
        let across = at(-s, s);
        assert!(across > 0.9, "arc bottom is the peak: {across}");
        assert!(along < 0.75 * across, "along {along} across {across}");
    }

    #[test]
    fn corners_anchor_at_their_tangency_point_and_curve_inwards() {
        let link = LinkDimensions::studless(0.135);
        let res = 0.005;
        let mut c = cfg();
        c.shadow_contrast = 0.0;
        // Lower-left at phi = 0: the arc goes down (towards the sonar, -x) and to starboard (+y).
        let t = render(PartType::CornerLowerLeft, 0.0, &link, &c, res);
        let cen = echo_centroid(&t, res);
        assert!(cen[0] < 0.0 && cen[1] > 0.0, "{cen:?}");
        // Lower-right mirrors it.
        let t = render(PartType::CornerLowerRight, 0.0, &link, &c, res);
        let cen = echo_centroid(&t, res);
        assert!(cen[0] < 0.0 && cen[1] < 0.0, "{cen:?}");
        // Upper-left: arc goes up (+x) and to starboard.
        let t = render(PartType::CornerUpperLeft, 0.0, &link, &c, res);
        let cen = echo_centroid(&t, res);
        assert!(cen[0] > 0.0 && cen[1] > 0.0, "{cen:?}");
    }

    #[test]
    fn half_turn_maps_parts_and_anchors_consistently() {
        let link = LinkDimensions::studless(0.1);
        for p in PartType::ALL {
            assert_eq!(p.rotated_half_turn().rotated_half_turn(), p);
            if p.is_corner() {
                let a = p.anchor_link_frame(&link, Side::Left);
                let b = p.rotated_half_turn().anchor_link_frame(&link, Side::Left);
                assert!((a[0] + b[0]).abs() < 1e-12 && (a[1] + b[1]).abs() < 1e-12);
            }
        }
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
    }
}
