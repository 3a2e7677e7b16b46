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
/// position at time 0; [`Scene::at_time`] gives the scene at a given time.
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
