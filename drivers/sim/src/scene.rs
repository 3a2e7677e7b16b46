//! The geometric scene every simulated sensor sees: seabed, chain links and other objects,
//! all in the world NED frame (metres, radians).
//!
//! `world.rs` builds a [`Scene`] from a world file; `fls.rs` and `multibeam.rs` cast rays
//! into it. Ray/scene intersection lives here so that every sensor agrees on the geometry.

use nalgebra::{Rotation3, Vector3};

/// What a ray hit.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum HitKind {
    Seabed,
    /// Chain link with its index in [`Scene::links`].
    Link(usize),
    /// Extra object with its index in [`Scene::objects`].
    Object(usize),
}

/// A ray/scene intersection.
#[derive(Debug, Clone, Copy)]
pub struct Hit {
    /// Distance along the (unit) ray direction, m.
    pub t: f64,
    /// Unit surface normal at the hit, facing the ray origin.
    pub normal: Vector3<f64>,
    pub kind: HitKind,
    /// Acoustic reflectivity of the surface, 0..1.
    pub reflectivity: f64,
    /// Surface roughness 0 (specular) .. 1 (Lambertian).
    pub roughness: f64,
}

/// The seabed: a plane `z = depth_m + slope[0] * x + slope[1] * y` (NED, z down) plus rocks.
#[derive(Debug, Clone)]
pub struct Seabed {
    /// Depth of the seabed at the world origin, m.
    pub depth_m: f64,
    /// dz/dx and dz/dy (dimensionless).
    pub slope: [f64; 2],
    pub reflectivity: f64,
    pub roughness: f64,
    /// Amplitude of the small-scale texture (grain, ripples) as relative reflectivity
    /// variation 0..1; the texture is a deterministic function of position and `texture_seed`.
    pub texture_amplitude: f64,
    /// Spatial scale of the texture, m.
    pub texture_scale_m: f64,
    pub texture_seed: u64,
}

/// One studless chain link: a stadium-shaped ring of round bar.
///
/// Link frame: origin at the link centre, x along the long axis, y along the width, z normal
/// to the link's plane. `rotation` maps link-frame vectors to world NED.
/// The bar's centreline is a stadium: two straight segments of length
/// `outer_length_m - outer_width_m` at y = +-(outer_width_m - bar_diameter_m) / 2, joined by
/// half-circles of radius (outer_width_m - bar_diameter_m) / 2.
#[derive(Debug, Clone)]
pub struct Link {
    pub id: usize,
    pub center_ned_m: Vector3<f64>,
    pub rotation: Rotation3<f64>,
    /// Nominal bar diameter d, m.
    pub bar_diameter_m: f64,
    /// Outer length (6 d for studless), m.
    pub outer_length_m: f64,
    /// Outer width (3.35 d for studless), m.
    pub outer_width_m: f64,
    pub reflectivity: f64,
    pub roughness: f64,
    /// Marine-growth amplitude on the bar surface, m (0 = clean steel).
    pub growth_m: f64,
}

/// Shapes of extra objects.
#[derive(Debug, Clone)]
pub enum Shape {
    Sphere {
        center_ned_m: Vector3<f64>,
        radius_m: f64,
    },
    /// Cylinder (rope, pile) between two points.
    Cylinder {
        a_ned_m: Vector3<f64>,
        b_ned_m: Vector3<f64>,
        radius_m: f64,
    },
    /// Oriented box (wall, vehicle hull). `rotation` maps box frame to world.
    Box {
        center_ned_m: Vector3<f64>,
        half_extents_m: Vector3<f64>,
        rotation: Rotation3<f64>,
    },
}

/// What an extra object is (for ground truth and reports).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ObjectKind {
    Buoy,
    Wall,
    Rope,
    Vehicle,
    Fish,
    Rock,
}

/// An extra object. Moving objects (fish, vehicles) move at `velocity_ned_m_s` from their
/// position at time 0; [`Scene::at_time`] gives a frozen snapshot of the scene at a given time
/// and [`Scene::intersect_at`] casts a ray into the scene at a given time.
#[derive(Debug, Clone)]
pub struct Object {
    pub kind: ObjectKind,
    pub shape: Shape,
    pub reflectivity: f64,
    pub roughness: f64,
    pub velocity_ned_m_s: Vector3<f64>,
    /// Time window in which the object exists, s (transient targets); `None` = always.
    pub visible_s: Option<(f64, f64)>,
}

/// Everything the sensors can see.
#[derive(Debug, Clone)]
pub struct Scene {
    pub seabed: Seabed,
    pub links: Vec<Link>,
    pub objects: Vec<Object>,
}

// ---------------------------------------------------------------------------------------------
// Ray intersection
// ---------------------------------------------------------------------------------------------

/// Rays closer than this to their origin do not count as hits, m (avoids self-hits).
const MIN_T_M: f64 = 1e-6;

/// Number of straight pieces that approximate each half-circle of a link's centre-line.
///
/// With 6 pieces the chord deviates from the true arc by 3.4 % of the arc radius
/// (about 0.04 d for a studless link), well below the 5 mm range resolution of the FLS for
/// chains up to d = 0.12 m.
pub const LINK_ARC_SEGMENTS: usize = 6;

/// Vertices of the closed centre-line polyline of a link.
pub const LINK_VERTICES: usize = 2 * (LINK_ARC_SEGMENTS + 1);

/// cos and sin of -90, -60, ..., +90 deg (half-circle split into [`LINK_ARC_SEGMENTS`] pieces).
const HALF_CIRCLE: [(f64, f64); LINK_ARC_SEGMENTS + 1] = [
    (0.0, -1.0),
    (0.5, -0.866_025_403_784_438_6),
    (0.866_025_403_784_438_6, -0.5),
    (1.0, 0.0),
    (0.866_025_403_784_438_6, 0.5),
    (0.5, 0.866_025_403_784_438_6),
    (0.0, 1.0),
];

/// Geometry of one link in its own frame, ready for many ray casts.
///
/// The link surface is modelled as a sphere of radius `radius_m` swept along the closed
/// centre-line polyline (a chain of capsules): exact for the straight sides, a 12-gon for the
/// two half-circles.
#[derive(Debug, Clone)]
pub struct LinkShape {
    /// Centre-line vertices, link frame, m.
    pub vertices: [Vector3<f64>; LINK_VERTICES],
    /// Unit direction of the segment from vertex `k` to vertex `k + 1` (cyclic).
    pub seg_dir: [Vector3<f64>; LINK_VERTICES],
    /// Length of each segment, m.
    pub seg_len: [f64; LINK_VERTICES],
    /// Midpoint of each segment and radius of the sphere around it that holds the segment's
    /// capsule, m.
    pub seg_mid: [Vector3<f64>; LINK_VERTICES],
    pub seg_bound: [f64; LINK_VERTICES],
    /// The four parts of the link (right arc, upper straight side, left arc, lower straight
    /// side) as segment ranges with a bounding sphere (centre, radius) each.
    pub groups: [(std::ops::Range<usize>, Vector3<f64>, f64); 4],
    /// Swept radius: half the bar diameter plus marine growth, m.
    pub radius_m: f64,
    /// Half extents of the tight link-frame bounding box, m.
    pub half_extents_m: Vector3<f64>,
}

impl LinkShape {
    fn new(link: &Link) -> LinkShape {
        let growth = link.growth_m.max(0.0);
        let radius = 0.5 * link.bar_diameter_m + growth;
        // Straight part half-length and arc radius of the centre-line.
        let a = 0.5 * (link.outer_length_m - link.outer_width_m).max(0.0);
        let r = 0.5 * (link.outer_width_m - link.bar_diameter_m).max(0.0);
        let mut vertices = [Vector3::zeros(); LINK_VERTICES];
        // Right arc (x > 0), from -y to +y, then left arc from +y to -y.
        for (k, &(c, s)) in HALF_CIRCLE.iter().enumerate() {
            vertices[k] = Vector3::new(a + r * c, r * s, 0.0);
            vertices[LINK_ARC_SEGMENTS + 1 + k] = Vector3::new(-a - r * c, -r * s, 0.0);
        }
        let mut seg_dir = [Vector3::zeros(); LINK_VERTICES];
        let mut seg_len = [0.0; LINK_VERTICES];
        let mut seg_mid = [Vector3::zeros(); LINK_VERTICES];
        let mut seg_bound = [0.0; LINK_VERTICES];
        for k in 0..LINK_VERTICES {
            let d = vertices[(k + 1) % LINK_VERTICES] - vertices[k];
            let len = d.norm();
            seg_len[k] = len;
            seg_dir[k] = if len > 0.0 { d / len } else { Vector3::x() };
            seg_mid[k] = vertices[k] + 0.5 * d;
            seg_bound[k] = 0.5 * len + radius;
        }
        // Segments 0..6 form the right arc, 6 the straight side at +y, 7..13 the left arc,
        // 13 the straight side at -y.
        let arc = LINK_ARC_SEGMENTS;
        let groups = [
            (0..arc, Vector3::new(a, 0.0, 0.0), r + radius),
            (arc..arc + 1, seg_mid[arc], seg_bound[arc]),
            (arc + 1..2 * arc + 1, Vector3::new(-a, 0.0, 0.0), r + radius),
            (
                2 * arc + 1..LINK_VERTICES,
                seg_mid[LINK_VERTICES - 1],
                seg_bound[LINK_VERTICES - 1],
            ),
        ];
        LinkShape {
            vertices,
            seg_dir,
            seg_len,
            seg_mid,
            seg_bound,
            groups,
            radius_m: radius,
            half_extents_m: Vector3::new(a + r + radius, r + radius, radius),
        }
    }

    /// Nearest hit of the ray `o + t d` (link frame, `d` unit) with `MIN_T_M < t <= max_t`:
    /// `(t, outward normal in the link frame)`.
    pub fn intersect_local(
        &self,
        o: &Vector3<f64>,
        d: &Vector3<f64>,
        max_t: f64,
    ) -> Option<(f64, Vector3<f64>)> {
        let (t0, t1) = slab(o, d, &self.half_extents_m)?;
        if t1 < MIN_T_M || t0 > max_t {
            return None;
        }
        let mut best_t = max_t;
        let mut best_n: Option<Vector3<f64>> = None;
        for (range, centre, rb) in &self.groups {
            let wm = centre - o;
            let tc = wm.dot(d);
            if tc + rb < 0.0 || tc - rb > best_t || wm.norm_squared() - tc * tc > rb * rb {
                continue;
            }
            self.intersect_segments(range.clone(), o, d, &mut best_t, &mut best_n);
        }
        best_n.map(|n| (best_t, n))
    }

    /// Nearest hit with the capsules of `segments` that is nearer than `best_t`.
    #[inline]
    fn intersect_segments(
        &self,
        segments: std::ops::Range<usize>,
        o: &Vector3<f64>,
        d: &Vector3<f64>,
        best_t: &mut f64,
        best_n: &mut Option<Vector3<f64>>,
    ) {
        let rr = self.radius_m * self.radius_m;
        for k in segments {
            // Cheap reject: the capsule of segment k lies inside the sphere around its
            // midpoint of radius len / 2 + radius (its end spheres included).
            let mid = &self.seg_mid[k];
            let wm = mid - o;
            let tc = wm.dot(d);
            let rb = self.seg_bound[k];
            if tc + rb < 0.0 || tc - rb > *best_t || wm.norm_squared() - tc * tc > rb * rb {
                continue;
            }
            let p0 = &self.vertices[k];
            let w = o - p0;
            // Sphere at the vertex.
            let b = w.dot(d);
            let c = w.norm_squared() - rr;
            let disc = b * b - c;
            if disc >= 0.0 {
                let t = -b - disc.sqrt();
                if t > MIN_T_M && t < *best_t {
                    *best_t = t;
                    *best_n = Some((w + d * t) / self.radius_m);
                }
            }
            // Cylinder along the segment.
            let u = &self.seg_dir[k];
            let du = d.dot(u);
            let wu = w.dot(u);
            let qa = 1.0 - du * du;
            if qa < 1e-12 {
                continue;
            }
            let qb = b - wu * du;
            let qc = c - wu * wu;
            let disc = qb * qb - qa * qc;
            if disc < 0.0 {
                continue;
            }
            let t = (-qb - disc.sqrt()) / qa;
            if t > MIN_T_M && t < *best_t {
                let s = wu + t * du;
                if (0.0..=self.seg_len[k]).contains(&s) {
                    *best_t = t;
                    let q = w + d * t;
                    *best_n = Some((q - u * s) / self.radius_m);
                }
            }
        }
    }
}

/// Entry and exit parameters of the ray `o + t d` through the box `|p_i| <= h_i`.
fn slab(o: &Vector3<f64>, d: &Vector3<f64>, h: &Vector3<f64>) -> Option<(f64, f64)> {
    let mut t0 = f64::NEG_INFINITY;
    let mut t1 = f64::INFINITY;
    for i in 0..3 {
        if d[i].abs() < 1e-15 {
            if o[i].abs() > h[i] {
                return None;
            }
        } else {
            let inv = 1.0 / d[i];
            let ta = (-h[i] - o[i]) * inv;
            let tb = (h[i] - o[i]) * inv;
            let (lo, hi) = if ta < tb { (ta, tb) } else { (tb, ta) };
            t0 = t0.max(lo);
            t1 = t1.min(hi);
            if t0 > t1 {
                return None;
            }
        }
    }
    Some((t0, t1))
}

/// A link with its world transform, ready for many ray casts (see [`Link::prepare`]).
#[derive(Debug, Clone)]
pub struct PreparedLink {
    pub index: usize,
    pub center_ned_m: Vector3<f64>,
    /// World -> link frame rotation (transpose of `Link::rotation`).
    pub world_to_link: nalgebra::Matrix3<f64>,
    pub link_to_world: nalgebra::Matrix3<f64>,
    pub shape: LinkShape,
    /// Radius of the bounding sphere around `center_ned_m`, m.
    pub bound_radius_m: f64,
    pub reflectivity: f64,
    pub roughness: f64,
    pub growth_m: f64,
}

impl Link {
    /// Precomputes what ray casting needs. `index` is the link's position in [`Scene::links`].
    pub fn prepare(&self, index: usize) -> PreparedLink {
        let shape = LinkShape::new(self);
        // The farthest surface point from the centre is the end of the long axis.
        let bound_radius_m = shape.half_extents_m.x;
        PreparedLink {
            index,
            center_ned_m: self.center_ned_m,
            world_to_link: self.rotation.matrix().transpose(),
            link_to_world: *self.rotation.matrix(),
            shape,
            bound_radius_m,
            reflectivity: self.reflectivity,
            roughness: self.roughness,
            growth_m: self.growth_m.max(0.0),
        }
    }
}

impl PreparedLink {
    /// Nearest hit with `t <= max_t` (world ray, `dir` unit). The normal faces the ray origin;
    /// marine growth perturbs it and raises the roughness.
    pub fn intersect(&self, origin: &Vector3<f64>, dir: &Vector3<f64>, max_t: f64) -> Option<Hit> {
        if !sphere_may_hit(origin, dir, &self.center_ned_m, self.bound_radius_m, max_t) {
            return None;
        }
        let o = self.world_to_link * (origin - self.center_ned_m);
        let d = self.world_to_link * dir;
        let (t, n_local) = self.shape.intersect_local(&o, &d, max_t)?;
        let mut roughness = self.roughness;
        let mut n_local = n_local;
        if self.growth_m > 0.0 {
            // Lumpy growth: a smooth random tilt of the normal, fixed to the link surface.
            let p = (o + d * t) / (0.5 * self.shape.radius_m);
            let k = (self.growth_m / self.shape.radius_m * 3.0).min(0.8);
            let seed = self.index as u64;
            let jitter = Vector3::new(
                value_noise3(&p, seed.wrapping_mul(3)),
                value_noise3(&p, seed.wrapping_mul(3) + 1),
                value_noise3(&p, seed.wrapping_mul(3) + 2),
            );
            n_local = (n_local + jitter * k).normalize();
            roughness += (1.0 - roughness) * (self.growth_m / self.shape.radius_m).min(1.0);
        }
        let mut normal = self.link_to_world * n_local;
        if normal.dot(dir) > 0.0 {
            normal = -normal;
        }
        Some(Hit {
            t,
            normal,
            kind: HitKind::Link(self.index),
            reflectivity: self.reflectivity,
            roughness,
        })
    }
}

/// Cheap reject: `false` when the ray `o + t d`, `0 < t <= max_t`, cannot touch the sphere.
#[inline]
pub fn sphere_may_hit(
    o: &Vector3<f64>,
    d: &Vector3<f64>,
    center: &Vector3<f64>,
    radius: f64,
    max_t: f64,
) -> bool {
    let w = center - o;
    let tc = w.dot(d);
    if tc + radius < 0.0 || tc - radius > max_t {
        return false;
    }
    w.norm_squared() - tc * tc <= radius * radius
}

impl Seabed {
    /// Depth of the seabed plane below (x, y), m.
    pub fn depth_at(&self, x: f64, y: f64) -> f64 {
        self.depth_m + self.slope[0] * x + self.slope[1] * y
    }

    /// Acoustic reflectivity of the seabed at (x, y): the nominal value modulated by the
    /// texture (two octaves of smooth value noise), clamped to 0..1. Deterministic.
    pub fn reflectivity_at(&self, x: f64, y: f64) -> f64 {
        let amp = self.texture_amplitude.clamp(0.0, 1.0);
        if amp == 0.0 || self.texture_scale_m <= 0.0 {
            return self.reflectivity.clamp(0.0, 1.0);
        }
        let s = 1.0 / self.texture_scale_m;
        let n = 0.65 * value_noise2(x * s, y * s, self.texture_seed)
            + 0.35 * value_noise2(x * s * 2.7, y * s * 2.7, self.texture_seed ^ 0x9e37_79b9);
        (self.reflectivity * (1.0 + amp * n)).clamp(0.0, 1.0)
    }

    /// Nearest hit of the ray with the seabed plane (from either side).
    pub fn intersect(&self, origin: &Vector3<f64>, dir: &Vector3<f64>, max_t: f64) -> Option<Hit> {
        let denom = dir.z - self.slope[0] * dir.x - self.slope[1] * dir.y;
        if denom.abs() < 1e-15 {
            return None;
        }
        let t = (self.depth_at(origin.x, origin.y) - origin.z) / denom;
        if !(t > MIN_T_M && t <= max_t) {
            return None;
        }
        let mut normal = Vector3::new(-self.slope[0], -self.slope[1], 1.0).normalize();
        if normal.dot(dir) > 0.0 {
            normal = -normal;
        }
        let p = origin + dir * t;
        Some(Hit {
            t,
            normal,
            kind: HitKind::Seabed,
            reflectivity: self.reflectivity_at(p.x, p.y),
            roughness: self.roughness,
        })
    }
}

impl Shape {
    /// Centre and radius of a sphere enclosing the shape, m.
    pub fn bounding_sphere(&self) -> (Vector3<f64>, f64) {
        match self {
            Shape::Sphere {
                center_ned_m,
                radius_m,
            } => (*center_ned_m, *radius_m),
            Shape::Cylinder {
                a_ned_m,
                b_ned_m,
                radius_m,
            } => {
                let half = 0.5 * (b_ned_m - a_ned_m).norm();
                (
                    0.5 * (a_ned_m + b_ned_m),
                    (half * half + radius_m * radius_m).sqrt(),
                )
            }
            Shape::Box {
                center_ned_m,
                half_extents_m,
                ..
            } => (*center_ned_m, half_extents_m.norm()),
        }
    }

    /// The shape moved by `delta`, m.
    pub fn translated(&self, delta: &Vector3<f64>) -> Shape {
        match self {
            Shape::Sphere {
                center_ned_m,
                radius_m,
            } => Shape::Sphere {
                center_ned_m: center_ned_m + delta,
                radius_m: *radius_m,
            },
            Shape::Cylinder {
                a_ned_m,
                b_ned_m,
                radius_m,
            } => Shape::Cylinder {
                a_ned_m: a_ned_m + delta,
                b_ned_m: b_ned_m + delta,
                radius_m: *radius_m,
            },
            Shape::Box {
                center_ned_m,
                half_extents_m,
                rotation,
            } => Shape::Box {
                center_ned_m: center_ned_m + delta,
                half_extents_m: *half_extents_m,
                rotation: *rotation,
            },
        }
    }

    /// Nearest hit `(t, outward normal)` with `MIN_T_M < t <= max_t` (`dir` unit).
    pub fn intersect(
        &self,
        origin: &Vector3<f64>,
        dir: &Vector3<f64>,
        max_t: f64,
    ) -> Option<(f64, Vector3<f64>)> {
        let (c, r) = self.bounding_sphere();
        if !sphere_may_hit(origin, dir, &c, r, max_t) {
            return None;
        }
        match self {
            Shape::Sphere {
                center_ned_m,
                radius_m,
            } => {
                let w = origin - center_ned_m;
                let b = w.dot(dir);
                let c = w.norm_squared() - radius_m * radius_m;
                let disc = b * b - c;
                if disc < 0.0 {
                    return None;
                }
                let sq = disc.sqrt();
                let t = if -b - sq > MIN_T_M { -b - sq } else { -b + sq };
                (t > MIN_T_M && t <= max_t).then(|| (t, (w + dir * t) / *radius_m))
            }
            Shape::Cylinder {
                a_ned_m,
                b_ned_m,
                radius_m,
            } => cylinder_capped(origin, dir, a_ned_m, b_ned_m, *radius_m, max_t),
            Shape::Box {
                center_ned_m,
                half_extents_m,
                rotation,
            } => {
                let m = rotation.matrix();
                let o = m.transpose() * (origin - center_ned_m);
                let d = m.transpose() * dir;
                let (t0, t1) = slab(&o, &d, half_extents_m)?;
                let t = if t0 > MIN_T_M { t0 } else { t1 };
                if !(t > MIN_T_M && t <= max_t) {
                    return None;
                }
                // The face hit is the axis where the hit point touches the box surface.
                let p = o + d * t;
                let mut axis = 0;
                let mut best = f64::INFINITY;
                for i in 0..3 {
                    let gap = (half_extents_m[i] - p[i].abs()).abs();
                    if gap < best {
                        best = gap;
                        axis = i;
                    }
                }
                let mut n = Vector3::zeros();
                n[axis] = p[axis].signum();
                Some((t, m * n))
            }
        }
    }
}

/// Finite cylinder with flat caps between `a` and `b`.
fn cylinder_capped(
    o: &Vector3<f64>,
    d: &Vector3<f64>,
    a: &Vector3<f64>,
    b: &Vector3<f64>,
    radius: f64,
    max_t: f64,
) -> Option<(f64, Vector3<f64>)> {
    let axis = b - a;
    let len = axis.norm();
    if len <= 0.0 || radius <= 0.0 {
        return None;
    }
    let u = axis / len;
    let w = o - a;
    let du = d.dot(&u);
    let wu = w.dot(&u);
    let mut best: Option<(f64, Vector3<f64>)> = None;
    let mut best_t = max_t;
    let qa = 1.0 - du * du;
    if qa > 1e-12 {
        let qb = w.dot(d) - wu * du;
        let qc = w.norm_squared() - wu * wu - radius * radius;
        let disc = qb * qb - qa * qc;
        if disc >= 0.0 {
            let sq = disc.sqrt();
            for t in [(-qb - sq) / qa, (-qb + sq) / qa] {
                let s = wu + t * du;
                if t > MIN_T_M && t <= best_t && (0.0..=len).contains(&s) {
                    let q = w + d * t;
                    best_t = t;
                    best = Some((t, (q - u * s) / radius));
                    break;
                }
            }
        }
    }
    if du.abs() > 1e-15 {
        for (s_cap, n) in [(0.0, -u), (len, u)] {
            let t = (s_cap - wu) / du;
            if t > MIN_T_M && t <= best_t {
                let q = w + d * t - u * s_cap;
                if q.norm_squared() <= radius * radius {
                    best_t = t;
                    best = Some((t, n));
                }
            }
        }
    }
    best
}

impl Object {
    /// The object's shape at `time_s`, or `None` when it does not exist then.
    pub fn shape_at(&self, time_s: f64) -> Option<Shape> {
        if let Some((t0, t1)) = self.visible_s {
            if time_s < t0 || time_s > t1 {
                return None;
            }
        }
        if self.velocity_ned_m_s == Vector3::zeros() {
            return Some(self.shape.clone());
        }
        Some(self.shape.translated(&(self.velocity_ned_m_s * time_s)))
    }
}

fn object_hit(
    index: usize,
    obj: &Object,
    shape: &Shape,
    origin: &Vector3<f64>,
    dir: &Vector3<f64>,
    max_t: f64,
) -> Option<Hit> {
    let (t, n) = shape.intersect(origin, dir, max_t)?;
    let normal = if n.dot(dir) > 0.0 { -n } else { n };
    Some(Hit {
        t,
        normal,
        kind: HitKind::Object(index),
        reflectivity: obj.reflectivity,
        roughness: obj.roughness,
    })
}

fn nearer(best: Option<Hit>, cand: Option<Hit>) -> Option<Hit> {
    match (best, cand) {
        (Some(b), Some(c)) if c.t < b.t => Some(c),
        (None, c) => c,
        (b, _) => b,
    }
}

impl Scene {
    /// Nearest hit of the ray `origin + t dir` (world NED, `dir` a unit vector) with
    /// `0 < t <= max_t`, over the seabed, every link and every object, with objects where
    /// they are stored (their t = 0 position; visibility windows ignored). The first surface
    /// along the ray wins, which is also the acoustic shadow test.
    pub fn intersect(&self, origin: &Vector3<f64>, dir: &Vector3<f64>, max_t: f64) -> Option<Hit> {
        let mut best = self.seabed.intersect(origin, dir, max_t);
        best = nearer(
            best,
            self.intersect_links(origin, dir, best.map_or(max_t, |h| h.t)),
        );
        for (i, obj) in self.objects.iter().enumerate() {
            let limit = best.map_or(max_t, |h| h.t);
            best = nearer(best, object_hit(i, obj, &obj.shape, origin, dir, limit));
        }
        best
    }

    /// Like [`Scene::intersect`], with moving objects where they are at `time_s` and objects
    /// outside their visibility window left out.
    pub fn intersect_at(
        &self,
        origin: &Vector3<f64>,
        dir: &Vector3<f64>,
        max_t: f64,
        time_s: f64,
    ) -> Option<Hit> {
        let mut best = self.seabed.intersect(origin, dir, max_t);
        best = nearer(
            best,
            self.intersect_links(origin, dir, best.map_or(max_t, |h| h.t)),
        );
        for (i, obj) in self.objects.iter().enumerate() {
            if let Some(shape) = obj.shape_at(time_s) {
                let limit = best.map_or(max_t, |h| h.t);
                best = nearer(best, object_hit(i, obj, &shape, origin, dir, limit));
            }
        }
        best
    }

    /// Nearest link hit only.
    fn intersect_links(
        &self,
        origin: &Vector3<f64>,
        dir: &Vector3<f64>,
        max_t: f64,
    ) -> Option<Hit> {
        let mut best: Option<Hit> = None;
        let mut limit = max_t;
        for (i, link) in self.links.iter().enumerate() {
            let r = 0.5 * link.outer_length_m + link.growth_m.max(0.0);
            if !sphere_may_hit(origin, dir, &link.center_ned_m, r, limit) {
                continue;
            }
            if let Some(h) = link.prepare(i).intersect(origin, dir, limit) {
                limit = h.t;
                best = Some(h);
            }
        }
        best
    }

    /// A frozen snapshot of the scene at `time_s`: moving objects displaced by
    /// `velocity * time_s`, objects outside their visibility window removed, every velocity
    /// zeroed and every window cleared, so that `at_time` of a snapshot is the snapshot.
    /// Links are copied as they are (swinging chains are posed by the world).
    pub fn at_time(&self, time_s: f64) -> Scene {
        let objects = self
            .objects
            .iter()
            .filter_map(|o| {
                o.shape_at(time_s).map(|shape| Object {
                    kind: o.kind,
                    shape,
                    reflectivity: o.reflectivity,
                    roughness: o.roughness,
                    velocity_ned_m_s: Vector3::zeros(),
                    visible_s: None,
                })
            })
            .collect();
        Scene {
            seabed: self.seabed.clone(),
            links: self.links.clone(),
            objects,
        }
    }
}

// ---------------------------------------------------------------------------------------------
// Deterministic noise functions of position (textures)
// ---------------------------------------------------------------------------------------------

/// 64-bit mix (SplitMix64 finaliser).
#[inline]
fn mix64(mut z: u64) -> u64 {
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

/// Lattice value in [-1, 1] for integer coordinates.
#[inline]
fn lattice(ix: i64, iy: i64, iz: i64, seed: u64) -> f64 {
    let h = mix64(
        seed.wrapping_mul(0xd6e8_feb8_6659_fd93)
            ^ (ix as u64).wrapping_mul(0x9e37_79b9_7f4a_7c15)
            ^ (iy as u64).wrapping_mul(0xc2b2_ae3d_27d4_eb4f)
            ^ (iz as u64).wrapping_mul(0x1656_67b1_9e37_79f9),
    );
    (h >> 11) as f64 * (2.0 / (1u64 << 53) as f64) - 1.0
}

#[inline]
fn smooth(t: f64) -> f64 {
    t * t * (3.0 - 2.0 * t)
}

/// Smooth 2-D value noise in [-1, 1], unit feature size. Deterministic in (x, y, seed).
/// `floor` without a libm call (baseline x86-64 has no SSE4.1 rounding); exact for
/// |x| < 2^52.
#[inline]
fn fast_floor(x: f64) -> f64 {
    let t = x as i64 as f64;
    if t > x {
        t - 1.0
    } else {
        t
    }
}

pub fn value_noise2(x: f64, y: f64, seed: u64) -> f64 {
    let (fx, fy) = (fast_floor(x), fast_floor(y));
    let (ix, iy) = (fx as i64, fy as i64);
    let (tx, ty) = (smooth(x - fx), smooth(y - fy));
    let v00 = lattice(ix, iy, 0, seed);
    let v10 = lattice(ix + 1, iy, 0, seed);
    let v01 = lattice(ix, iy + 1, 0, seed);
    let v11 = lattice(ix + 1, iy + 1, 0, seed);
    let a = v00 + (v10 - v00) * tx;
    let b = v01 + (v11 - v01) * tx;
    a + (b - a) * ty
}

/// Smooth 3-D value noise in [-1, 1], unit feature size. Deterministic in (p, seed).
pub fn value_noise3(p: &Vector3<f64>, seed: u64) -> f64 {
    let f = p.map(fast_floor);
    let (ix, iy, iz) = (f.x as i64, f.y as i64, f.z as i64);
    let t = (p - f).map(smooth);
    let mut acc = [0.0; 2];
    for (dz, slot) in acc.iter_mut().enumerate() {
        let v00 = lattice(ix, iy, iz + dz as i64, seed);
        let v10 = lattice(ix + 1, iy, iz + dz as i64, seed);
        let v01 = lattice(ix, iy + 1, iz + dz as i64, seed);
        let v11 = lattice(ix + 1, iy + 1, iz + dz as i64, seed);
        let a = v00 + (v10 - v00) * t.x;
        let b = v01 + (v11 - v01) * t.x;
        *slot = a + (b - a) * t.y;
    }
    acc[0] + (acc[1] - acc[0]) * t.z
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn seabed(depth: f64) -> Seabed {
        Seabed {
            depth_m: depth,
            slope: [0.0, 0.0],
            reflectivity: 0.3,
            roughness: 0.9,
            texture_amplitude: 0.0,
            texture_scale_m: 0.5,
            texture_seed: 1,
        }
    }

    fn link(center: Vector3<f64>, rotation: Rotation3<f64>, d: f64) -> Link {
        Link {
            id: 0,
            center_ned_m: center,
            rotation,
            bar_diameter_m: d,
            outer_length_m: 6.0 * d,
            outer_width_m: 3.35 * d,
            reflectivity: 0.9,
            roughness: 0.3,
            growth_m: 0.0,
        }
    }

    fn scene(links: Vec<Link>, objects: Vec<Object>) -> Scene {
        Scene {
            seabed: seabed(10.0),
            links,
            objects,
        }
    }

    const DOWN: Vector3<f64> = Vector3::new(0.0, 0.0, 1.0);

    #[test]
    fn seabed_plane_and_slope() {
        let s = scene(vec![], vec![]);
        let h = s
            .intersect(&Vector3::new(3.0, 4.0, 2.0), &DOWN, 100.0)
            .expect("seabed hit");
        assert!((h.t - 8.0).abs() < 1e-12);
        assert_eq!(h.kind, HitKind::Seabed);
        assert!((h.normal - Vector3::new(0.0, 0.0, -1.0)).norm() < 1e-12);
        assert!(s
            .intersect(&Vector3::new(0.0, 0.0, 2.0), &DOWN, 7.9)
            .is_none());
        assert!(s
            .intersect(&Vector3::new(0.0, 0.0, 2.0), &-DOWN, 100.0)
            .is_none());
        // Sloping seabed: z = 10 + 0.1 x; at x = 5 the depth is 10.5.
        let mut sb = seabed(10.0);
        sb.slope = [0.1, 0.0];
        let h = sb
            .intersect(&Vector3::new(5.0, 0.0, 0.0), &DOWN, 100.0)
            .expect("hit");
        assert!((h.t - 10.5).abs() < 1e-12);
        assert!(
            h.normal.x > 0.0 && h.normal.z < 0.0,
            "normal faces up the slope: {:?}",
            h.normal
        );
    }

    #[test]
    fn seabed_texture_is_deterministic_bounded_and_varies() {
        let mut sb = seabed(10.0);
        sb.texture_amplitude = 0.5;
        sb.texture_scale_m = 0.2;
        let vals: Vec<f64> = (0..400)
            .map(|i| sb.reflectivity_at(i as f64 * 0.037, (i % 17) as f64 * 0.05))
            .collect();
        let again: Vec<f64> = (0..400)
            .map(|i| sb.reflectivity_at(i as f64 * 0.037, (i % 17) as f64 * 0.05))
            .collect();
        assert_eq!(vals, again);
        assert!(vals.iter().all(|v| (0.0..=1.0).contains(v)));
        let (lo, hi) = vals
            .iter()
            .fold((1.0f64, 0.0f64), |(a, b), v| (a.min(*v), b.max(*v)));
        assert!(hi - lo > 0.1, "texture too flat: {lo}..{hi}");
        // Another seed gives another texture.
        sb.texture_seed = 2;
        let other: Vec<f64> = (0..400)
            .map(|i| sb.reflectivity_at(i as f64 * 0.037, (i % 17) as f64 * 0.05))
            .collect();
        assert_ne!(vals, other);
    }

    #[test]
    fn flat_link_bar_top_hole_and_ends() {
        // Flat link (plane = horizontal) centred at (0, 0, 9.9), d = 0.1: long axis along x.
        let d = 0.1;
        let l = link(Vector3::new(0.0, 0.0, 9.9), Rotation3::identity(), d);
        let s = scene(vec![l], vec![]);
        // Straight side centre-line at y = (3.35d - d)/2 = 0.1175; bar top at z = 9.9 - d/2.
        let y_side = (3.35 * d - d) / 2.0;
        let h = s
            .intersect(&Vector3::new(0.0, y_side, 5.0), &DOWN, 100.0)
            .expect("bar");
        assert_eq!(h.kind, HitKind::Link(0));
        assert!((h.t - (4.9 - d / 2.0)).abs() < 1e-9, "t = {}", h.t);
        assert!((h.normal - Vector3::new(0.0, 0.0, -1.0)).norm() < 1e-9);
        // Through the hole (centre): the seabed.
        let h = s
            .intersect(&Vector3::new(0.0, 0.0, 5.0), &DOWN, 100.0)
            .expect("seabed");
        assert_eq!(h.kind, HitKind::Seabed);
        // Outer end of the long axis at x = 3d: a horizontal ray along -x from far away hits at x = 3d.
        let h = s
            .intersect(
                &Vector3::new(2.0, 0.0, 9.9),
                &Vector3::new(-1.0, 0.0, 0.0),
                100.0,
            )
            .expect("end");
        assert!((h.t - (2.0 - 3.0 * d)).abs() < 2e-3, "t = {}", h.t);
        // Width: a horizontal ray along -y at x = 0 hits the outer side at y = 3.35d/2.
        let h = s
            .intersect(
                &Vector3::new(0.0, 2.0, 9.9),
                &Vector3::new(0.0, -1.0, 0.0),
                100.0,
            )
            .expect("side");
        assert!((h.t - (2.0 - 3.35 * d / 2.0)).abs() < 1e-9, "t = {}", h.t);
        // Just outside the outer width: a vertical ray misses the link.
        let h = s
            .intersect(
                &Vector3::new(0.0, 3.35 * d / 2.0 + 0.002, 5.0),
                &DOWN,
                100.0,
            )
            .expect("seabed");
        assert_eq!(h.kind, HitKind::Seabed);
    }

    #[test]
    fn link_on_edge_is_rotated() {
        // Rotate 90 deg about x: the link plane becomes vertical (x-z), width along z.
        let d = 0.1;
        let rot = Rotation3::from_euler_angles(std::f64::consts::FRAC_PI_2, 0.0, 0.0);
        let l = link(Vector3::new(0.0, 0.0, 9.8), rot, d);
        let s = scene(vec![l], vec![]);
        // From above at x = 0: top of the upper straight bar at z = 9.8 - 3.35d/2.
        let h = s
            .intersect(&Vector3::new(0.0, 0.0, 5.0), &DOWN, 100.0)
            .expect("bar");
        assert_eq!(h.kind, HitKind::Link(0));
        assert!((h.t - (4.8 - 3.35 * d / 2.0)).abs() < 1e-9, "t = {}", h.t);
        // At y = d/2 + 1 mm the ray passes beside the bar.
        let h = s
            .intersect(&Vector3::new(0.0, d / 2.0 + 0.001, 5.0), &DOWN, 100.0)
            .expect("hit");
        assert_eq!(h.kind, HitKind::Seabed);
    }

    #[test]
    fn first_hit_wins_and_culling_agrees_with_brute_force() {
        let d = 0.12;
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let links: Vec<Link> = (0..12)
            .map(|i| {
                let rot = Rotation3::from_euler_angles(
                    if i % 2 == 0 {
                        0.0
                    } else {
                        std::f64::consts::FRAC_PI_2
                    },
                    rng.gen_range(-0.2..0.2),
                    rng.gen_range(-0.3..0.3),
                );
                link(Vector3::new(i as f64 * 4.0 * d, 0.0, 9.8), rot, d)
            })
            .collect();
        let s = scene(links, vec![]);
        let mut hits = 0;
        for _ in 0..3000 {
            let o = Vector3::new(
                rng.gen_range(-1.0..6.0),
                rng.gen_range(-1.0..1.0),
                rng.gen_range(8.0..9.5),
            );
            let target = Vector3::new(
                rng.gen_range(-0.5..6.0),
                rng.gen_range(-0.3..0.3),
                rng.gen_range(9.6..10.0),
            );
            let dir = (target - o).normalize();
            let fast = s.intersect(&o, &dir, 50.0);
            // Brute force: every link without any cull, then the seabed.
            let mut best: Option<(f64, HitKind)> =
                s.seabed.intersect(&o, &dir, 50.0).map(|h| (h.t, h.kind));
            for (i, l) in s.links.iter().enumerate() {
                let p = l.prepare(i);
                let ol = p.world_to_link * (o - p.center_ned_m);
                let dl = p.world_to_link * dir;
                if let Some((t, _)) = p.shape.intersect_local(&ol, &dl, 50.0) {
                    if best.is_none_or(|b| t < b.0) {
                        best = Some((t, HitKind::Link(i)));
                    }
                }
            }
            match (fast, best) {
                (Some(h), Some((t, k))) => {
                    assert!(
                        (h.t - t).abs() < 1e-9 && h.kind == k,
                        "{:?} vs {:?}",
                        (h.t, h.kind),
                        (t, k)
                    );
                    if matches!(k, HitKind::Link(_)) {
                        hits += 1;
                    }
                }
                (None, None) => {}
                (a, b) => panic!("mismatch {a:?} vs {b:?}"),
            }
        }
        assert!(hits > 300, "too few link hits to mean anything: {hits}");
    }

    #[test]
    fn normals_face_the_ray_and_are_unit() {
        let d = 0.12;
        let rot = Rotation3::from_euler_angles(0.3, 0.5, 0.7);
        let s = scene(vec![link(Vector3::new(0.0, 0.0, 9.7), rot, d)], vec![]);
        let mut rng = ChaCha8Rng::seed_from_u64(9);
        let mut n_link = 0;
        for _ in 0..2000 {
            let o = Vector3::new(rng.gen_range(-2.0..2.0), rng.gen_range(-2.0..2.0), 8.0);
            let dir = (Vector3::new(rng.gen_range(-0.4..0.4), rng.gen_range(-0.4..0.4), 9.7) - o)
                .normalize();
            if let Some(h) = s.intersect(&o, &dir, 20.0) {
                assert!((h.normal.norm() - 1.0).abs() < 1e-9);
                assert!(h.normal.dot(&dir) <= 0.0);
                if let HitKind::Link(_) = h.kind {
                    n_link += 1;
                    // The hit point is on the surface: its distance to the centre-line is the radius.
                    let p = s.links[0].prepare(0);
                    let q = p.world_to_link * (o + dir * h.t - p.center_ned_m);
                    let dist = (0..LINK_VERTICES)
                        .map(|k| {
                            let a = p.shape.vertices[k];
                            let u = p.shape.seg_dir[k];
                            let s = (q - a).dot(&u).clamp(0.0, p.shape.seg_len[k]);
                            (q - a - u * s).norm()
                        })
                        .fold(f64::INFINITY, f64::min);
                    assert!((dist - d / 2.0).abs() < 1e-9, "{dist}");
                }
            }
        }
        assert!(n_link > 100);
    }

    #[test]
    fn objects_sphere_cylinder_box() {
        let objs = vec![
            Object {
                kind: ObjectKind::Buoy,
                shape: Shape::Sphere {
                    center_ned_m: Vector3::new(0.0, 0.0, 8.0),
                    radius_m: 0.5,
                },
                reflectivity: 0.8,
                roughness: 0.5,
                velocity_ned_m_s: Vector3::zeros(),
                visible_s: None,
            },
            Object {
                kind: ObjectKind::Rope,
                shape: Shape::Cylinder {
                    a_ned_m: Vector3::new(5.0, -1.0, 8.0),
                    b_ned_m: Vector3::new(5.0, 1.0, 8.0),
                    radius_m: 0.02,
                },
                reflectivity: 0.5,
                roughness: 0.8,
                velocity_ned_m_s: Vector3::zeros(),
                visible_s: None,
            },
            Object {
                kind: ObjectKind::Wall,
                shape: Shape::Box {
                    center_ned_m: Vector3::new(10.0, 0.0, 5.0),
                    half_extents_m: Vector3::new(0.1, 5.0, 5.0),
                    rotation: Rotation3::identity(),
                },
                reflectivity: 0.7,
                roughness: 0.6,
                velocity_ned_m_s: Vector3::zeros(),
                visible_s: None,
            },
        ];
        let s = scene(vec![], objs);
        let h = s
            .intersect(&Vector3::new(0.0, 0.0, 0.0), &DOWN, 100.0)
            .expect("sphere");
        assert_eq!(h.kind, HitKind::Object(0));
        assert!((h.t - 7.5).abs() < 1e-9);
        let h = s
            .intersect(&Vector3::new(5.0, 0.5, 0.0), &DOWN, 100.0)
            .expect("rope");
        assert_eq!(h.kind, HitKind::Object(1));
        assert!((h.t - 7.98).abs() < 1e-9);
        // Past the rope's end: seabed.
        let h = s
            .intersect(&Vector3::new(5.0, 1.1, 0.0), &DOWN, 100.0)
            .expect("seabed");
        assert_eq!(h.kind, HitKind::Seabed);
        // Along the rope's axis: the flat cap at y = -1.
        let h = s
            .intersect(&Vector3::new(5.0, -3.0, 8.0), &Vector3::y(), 100.0)
            .expect("cap");
        assert!(
            (h.t - 2.0).abs() < 1e-9 && (h.normal - Vector3::new(0.0, -1.0, 0.0)).norm() < 1e-9
        );
        // Horizontal ray north: the wall's face at x = 9.9 with normal -x.
        let h = s
            .intersect(&Vector3::new(6.0, 0.0, 3.0), &Vector3::x(), 100.0)
            .expect("wall");
        assert_eq!(h.kind, HitKind::Object(2));
        assert!((h.t - 3.9).abs() < 1e-9);
        assert!((h.normal - Vector3::new(-1.0, 0.0, 0.0)).norm() < 1e-9);
    }

    #[test]
    fn moving_and_transient_objects() {
        let fish = Object {
            kind: ObjectKind::Fish,
            shape: Shape::Sphere {
                center_ned_m: Vector3::new(0.0, 0.0, 5.0),
                radius_m: 0.1,
            },
            reflectivity: 0.4,
            roughness: 0.7,
            velocity_ned_m_s: Vector3::new(1.0, 0.0, 0.0),
            visible_s: Some((1.0, 4.0)),
        };
        let s = scene(vec![], vec![fish]);
        let o = Vector3::new(2.0, 0.0, 0.0);
        // At t = 2 s the fish is at x = 2.
        assert_eq!(
            s.intersect_at(&o, &DOWN, 100.0, 2.0).map(|h| h.kind),
            Some(HitKind::Object(0))
        );
        assert_eq!(
            s.intersect_at(&o, &DOWN, 100.0, 3.0).map(|h| h.kind),
            Some(HitKind::Seabed)
        );
        // Outside its window it does not exist.
        let o0 = Vector3::new(0.5, 0.0, 0.0);
        assert_eq!(
            s.intersect_at(&o0, &DOWN, 100.0, 0.5).map(|h| h.kind),
            Some(HitKind::Seabed)
        );
        // Snapshots are frozen and idempotent.
        let snap = s.at_time(2.0);
        assert_eq!(snap.objects.len(), 1);
        assert_eq!(
            snap.intersect(&o, &DOWN, 100.0).map(|h| h.kind),
            Some(HitKind::Object(0))
        );
        let again = snap.at_time(3.0);
        assert_eq!(
            again.intersect(&o, &DOWN, 100.0).map(|h| h.kind),
            Some(HitKind::Object(0))
        );
        assert!(s.at_time(10.0).objects.is_empty());
    }

    #[test]
    fn growth_thickens_and_roughens() {
        let d = 0.1;
        let mut l = link(Vector3::new(0.0, 0.0, 9.9), Rotation3::identity(), d);
        l.growth_m = 0.01;
        let s = scene(vec![l], vec![]);
        let y_side = (3.35 * d - d) / 2.0;
        let h = s
            .intersect(&Vector3::new(0.0, y_side, 5.0), &DOWN, 100.0)
            .expect("bar");
        assert!((h.t - (4.9 - d / 2.0 - 0.01)).abs() < 1e-9, "{}", h.t);
        assert!(h.roughness > 0.3);
    }
}
