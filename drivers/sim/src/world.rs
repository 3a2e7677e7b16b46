//! World files: YAML descriptions of a simulated site, validated with located errors.
//!
//! The schema is documented in `drivers/sim/README.md` (section "World files"). A world is
//! read into a marked tree ([`crate::yaml`]); every problem (syntax, unknown key, wrong type,
//! physically impossible value with the allowed range, inconsistent combination) is collected
//! and reported together as `file:line:col: message` lines, and nothing is built.
//!
//! The world's `seed` drives everything random in the *geometry* (link tilt/twist, rocks,
//! fish, seabed texture), so a world always has the same ground truth; the simulator's run
//! seed drives the sensor noise (see [`crate::Simulator`]).

use std::f64::consts::PI;
use std::path::Path;

use nalgebra::{Rotation3, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::chain::{self, Chain, ChainLayout, ChainPath, ChainSpec};
use crate::fls::{BackscatterConfig, BeamTable, FlsConfig};
use crate::multibeam::MultibeamConfig;
use crate::noise::NoiseConfig;
use crate::scene::{Object, ObjectKind, Scene, Seabed, Shape};
use crate::sensors::{AhrsConfig, DepthConfig, DvlConfig};
use crate::vehicle::VehicleState;
use crate::yaml::{self, range, Issue, Issues, MapReader, Node, Pos, Range};

/// The worlds shipped with the crate (embedded, usable from any directory).
pub const BUILTIN: &[(&str, &str)] = &[
    (
        "tank-horizontal",
        include_str!("../worlds/tank-horizontal.yaml"),
    ),
    (
        "harbor-horizontal",
        include_str!("../worlds/harbor-horizontal.yaml"),
    ),
    (
        "harbor-horizontal-bend",
        include_str!("../worlds/harbor-horizontal-bend.yaml"),
    ),
    (
        "harbor-horizontal-outside",
        include_str!("../worlds/harbor-horizontal-outside.yaml"),
    ),
    (
        "tank-vertical-chain",
        include_str!("../worlds/tank-vertical-chain.yaml"),
    ),
    (
        "tank-vertical-chain-buoy",
        include_str!("../worlds/tank-vertical-chain-buoy.yaml"),
    ),
    (
        "tank-vertical-buoy",
        include_str!("../worlds/tank-vertical-buoy.yaml"),
    ),
    (
        "tank-vertical-empty",
        include_str!("../worlds/tank-vertical-empty.yaml"),
    ),
    (
        "harbor-vertical",
        include_str!("../worlds/harbor-vertical.yaml"),
    ),
];

/// Why a world could not be loaded.
#[derive(Debug, thiserror::Error)]
pub enum WorldError {
    #[error("{path}: {source}")]
    Io {
        path: String,
        source: std::io::Error,
    },
    /// Every problem found, each located in `file`.
    #[error("{}", format_issues(file, issues))]
    Invalid { file: String, issues: Vec<Issue> },
    #[error("unknown world {name:?}: no such file, and not a built-in world (built-in: {})", builtin_names().join(", "))]
    Unknown { name: String },
}

impl WorldError {
    /// Each problem as one `file:line:col: message` line.
    pub fn lines(&self) -> Vec<String> {
        match self {
            WorldError::Invalid { file, issues } => issues
                .iter()
                .map(|i| format!("{file}:{}:{}: {}", i.pos.line, i.pos.col, i.message))
                .collect(),
            other => vec![other.to_string()],
        }
    }
}

fn format_issues(file: &str, issues: &[Issue]) -> String {
    let mut s = String::new();
    for (k, i) in issues.iter().enumerate() {
        if k > 0 {
            s.push('\n');
        }
        s.push_str(&format!(
            "{file}:{}:{}: {}",
            i.pos.line, i.pos.col, i.message
        ));
    }
    s
}

/// Names of the built-in worlds.
pub fn builtin_names() -> Vec<&'static str> {
    BUILTIN.iter().map(|(n, _)| *n).collect()
}

/// Sensor settings of a world.
#[derive(Debug, Clone, PartialEq)]
pub struct SensorSettings {
    /// `false` turns the FLS off (no frames published).
    pub fls_enabled: bool,
    /// The ARIS-like FLS (geometry, rays, backscatter and noise: see [`FlsConfig`]). World
    /// default mounting: body (0.6, 0, 0.4) m (bottom front of the payload bay), tilt 15 deg.
    pub fls: FlsConfig,
    pub multibeam: MultibeamConfig,
    pub dvl: DvlConfig,
    pub ahrs: AhrsConfig,
    pub depth: DepthConfig,
}

impl Default for SensorSettings {
    fn default() -> Self {
        SensorSettings {
            fls_enabled: true,
            fls: FlsConfig {
                mounting_position_body_m: [0.6, 0.0, 0.4],
                ..FlsConfig::default()
            },
            multibeam: MultibeamConfig::default(),
            dvl: DvlConfig::default(),
            ahrs: AhrsConfig::default(),
            depth: DepthConfig::default(),
        }
    }
}

/// A horizontal rectangle (NED x, y), m.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Area {
    pub min_ned_m: [f64; 2],
    pub max_ned_m: [f64; 2],
}

impl Area {
    pub fn contains(&self, x: f64, y: f64) -> bool {
        x >= self.min_ned_m[0]
            && x <= self.max_ned_m[0]
            && y >= self.min_ned_m[1]
            && y <= self.max_ned_m[1]
    }
}

/// A loaded, validated world.
#[derive(Debug, Clone)]
pub struct World {
    pub name: String,
    pub description: String,
    /// Where it came from: a file path or `builtin:<name>`.
    pub source: String,
    /// Seed of the world's random geometry (and the default run seed).
    pub seed: u64,
    /// Seabed depth at the origin, m.
    pub water_depth_m: f64,
    /// Water current (constant, world frame), m/s.
    pub current_ned_m_s: Vector3<f64>,
    /// The scene at time 0.
    pub scene: Scene,
    pub chain: Option<Chain>,
    /// Tank walls, when the world is a tank.
    pub tank: Option<Area>,
    /// The area a search mission is expected to survey (metadata for missions and tests;
    /// vehicle software gets it from its mission file, not from here).
    pub survey_area: Option<Area>,
    pub vehicle_start: VehicleState,
    pub sensors: SensorSettings,
}

impl World {
    /// Loads and validates a world file.
    pub fn load(path: &Path) -> Result<World, WorldError> {
        let text = catena_bus::os::read_text_file(path).map_err(|e| WorldError::Io {
            path: path.display().to_string(),
            source: e,
        })?;
        World::from_yaml(&text, &path.display().to_string())
    }

    /// A built-in world by name.
    pub fn builtin(name: &str) -> Result<World, WorldError> {
        let text = BUILTIN
            .iter()
            .find(|(n, _)| *n == name)
            .map(|(_, t)| *t)
            .ok_or_else(|| WorldError::Unknown {
                name: name.to_string(),
            })?;
        let mut w = World::from_yaml(text, &format!("builtin:{name}"))?;
        w.source = format!("builtin:{name}");
        Ok(w)
    }

    /// A built-in world name, or else a path to a world file.
    pub fn resolve(name_or_path: &str) -> Result<World, WorldError> {
        if BUILTIN.iter().any(|(n, _)| *n == name_or_path) {
            return World::builtin(name_or_path);
        }
        let p = Path::new(name_or_path);
        if p.exists() {
            return World::load(p);
        }
        Err(WorldError::Unknown {
            name: name_or_path.to_string(),
        })
    }

    /// Parses and validates world text; `file` names it in error messages.
    pub fn from_yaml(text: &str, file: &str) -> Result<World, WorldError> {
        let invalid = |issues: Vec<Issue>| WorldError::Invalid {
            file: file.to_string(),
            issues,
        };
        let root = match yaml::parse(text) {
            Ok(Some(r)) => r,
            Ok(None) => {
                return Err(invalid(vec![Issue {
                    pos: Pos { line: 1, col: 1 },
                    message: "the world file is empty".into(),
                }]))
            }
            Err(e) => {
                return Err(invalid(vec![Issue {
                    pos: e.pos,
                    message: format!("YAML syntax error: {}", e.message),
                }]))
            }
        };
        let issues = Issues::default();
        let world = read_world(&root, &issues, file);
        if !issues.is_empty() {
            return Err(invalid(issues.into_sorted()));
        }
        world.ok_or_else(|| {
            invalid(vec![Issue {
                pos: root.pos,
                message: "the world could not be built".into(),
            }])
        })
    }

    /// Links at time `t_s` (a hanging chain may swing); empty without a chain.
    pub fn links_at(&self, t_s: f64) -> Vec<crate::scene::Link> {
        match &self.chain {
            Some(c) => c.links_at(t_s).unwrap_or_else(|| c.links.clone()),
            None => Vec::new(),
        }
    }

    /// `true` when anything in the scene moves (swinging chain, moving or transient objects).
    pub fn is_dynamic(&self) -> bool {
        let swing = self
            .chain
            .as_ref()
            .is_some_and(|c| c.links_at(0.0).is_some());
        swing
            || self
                .scene
                .objects
                .iter()
                .any(|o| o.velocity_ned_m_s != Vector3::zeros() || o.visible_s.is_some())
    }

    /// A frozen snapshot of the scene at time `t_s`: swinging links posed, moving objects
    /// moved, transient objects only inside their time window (see [`Scene::at_time`]).
    pub fn scene_at(&self, t_s: f64) -> Scene {
        Scene {
            seabed: self.scene.seabed.clone(),
            links: self.links_at(t_s),
            objects: self.scene.objects.clone(),
        }
        .at_time(t_s)
    }

    /// Seabed depth (plane, without rocks) at (x, y), m.
    pub fn seabed_z(&self, x: f64, y: f64) -> f64 {
        self.scene.seabed.depth_at(x, y)
    }
}

// -------------------------------------------------------------------------------------------
// Reading
// -------------------------------------------------------------------------------------------

const COORD: Range = range(-10_000.0, 10_000.0, "m");
const UNIT: Range = range(0.0, 1.0, "");
const HEADING: Range = range(-360.0, 360.0, "deg");

fn read_world(root: &Node, issues: &Issues, _file: &str) -> Option<World> {
    let m = MapReader::new(root, "", issues)?;
    let name = m.str_opt("name").map(str::to_string);
    if name.is_none() && !m.has("name") {
        issues.push(m.pos, "world: missing required key `name`");
    }
    let description = m.str_opt("description").unwrap_or_default().to_string();
    let seed = m.u64_or("seed", 1, 0, u64::MAX);

    // water
    let (water_depth, current) = match m.map("water") {
        Some(w) => {
            let d = w.f64_req("depth_m", range(0.5, 11_000.0, "m"));
            let c = w.vec_or::<3>("current_ned_m_s", [0.0; 3], range(-3.0, 3.0, "m/s"));
            w.finish();
            (d, c)
        }
        None => {
            issues.push(m.pos, "world: missing required key `water`");
            (None, [0.0; 3])
        }
    };
    let depth = water_depth.unwrap_or(10.0);

    // seabed
    let mut rocks_spec = None;
    let seabed = {
        let s = m.map("seabed");
        let sb = Seabed {
            depth_m: depth,
            slope: s.as_ref().map_or([0.0; 2], |s| {
                s.vec_or::<2>("slope", [0.0; 2], range(-0.5, 0.5, ""))
            }),
            reflectivity: s
                .as_ref()
                .map_or(0.3, |s| s.f64_or("reflectivity", 0.3, UNIT)),
            roughness: s.as_ref().map_or(0.9, |s| s.f64_or("roughness", 0.9, UNIT)),
            texture_amplitude: s
                .as_ref()
                .map_or(0.3, |s| s.f64_or("texture_amplitude", 0.3, UNIT)),
            texture_scale_m: s.as_ref().map_or(0.15, |s| {
                s.f64_or("texture_scale_m", 0.15, range(0.005, 10.0, "m"))
            }),
            texture_seed: seed,
        };
        if let Some(s) = s {
            if let Some(r) = s.map("rocks") {
                rocks_spec = read_rocks(&r);
                r.finish();
            }
            s.finish();
        }
        sb
    };

    // tank
    let tank = m.map("tank").and_then(|t| {
        let a = read_area(&t, "min_ned_m", "max_ned_m");
        let refl = t.f64_or("wall_reflectivity", 0.8, UNIT);
        let pos = t.pos;
        t.finish();
        a.map(|a| (a, refl, pos))
    });

    // chain
    let mut chain_rng = stream(seed, 1);
    let mut chain_issue_pos = None;
    let chain_spec = m.map("chain").and_then(|c| {
        chain_issue_pos = Some(c.pos);
        let r = read_chain(&c, depth);
        c.finish();
        r
    });
    let mut extra_objects = Vec::new();
    let chain = chain_spec.and_then(|(spec, pos, hanging_extras)| {
        extra_objects.extend(hanging_extras);
        match chain::generate(&spec, &seabed, &mut chain_rng) {
            Ok(c) => Some(c),
            Err(e) => {
                issues.push(pos, format!("chain.seabed.path: {e}"));
                None
            }
        }
    });

    // objects
    if let Some(items) = m.seq("objects") {
        for (i, node) in items.iter().enumerate() {
            if let Some(o) = read_object(node, i, issues) {
                extra_objects.push(o);
            }
        }
    }
    if let Some(f) = m.map("fish_school") {
        let mut rng = stream(seed, 3);
        extra_objects.extend(read_fish_school(&f, &mut rng));
        f.finish();
    }

    // vehicle
    let vehicle_start = match m.map("vehicle") {
        Some(v) => {
            let p = v.vec_req::<3>("position_ned_m", COORD);
            let yaw = v.f64_or("yaw_deg", 0.0, HEADING).to_radians();
            if let Some(p) = p {
                if p[2] < 0.0 {
                    issues.push(
                        v.get("position_ned_m").map_or(v.pos, |n| n.pos),
                        format!("vehicle.position_ned_m: depth {} m is above the surface (allowed 0..{} m)", p[2], depth),
                    );
                } else if p[2] > seabed.depth_at(p[0], p[1]) - 0.5 {
                    issues.push(
                        v.get("position_ned_m").map_or(v.pos, |n| n.pos),
                        format!(
                            "vehicle.position_ned_m: depth {} m leaves less than 0.5 m to the seabed at {:.2} m (allowed 0..{:.2} m)",
                            p[2],
                            seabed.depth_at(p[0], p[1]),
                            seabed.depth_at(p[0], p[1]) - 0.5
                        ),
                    );
                }
            }
            v.finish();
            VehicleState {
                position_ned_m: p.unwrap_or([0.0, 0.0, 0.0]),
                orientation_rad: [0.0, 0.0, crate::vehicle::wrap_pi(yaw)],
                ..Default::default()
            }
        }
        None => {
            issues.push(m.pos, "world: missing required key `vehicle`");
            VehicleState::default()
        }
    };

    // sensors
    let sensors = match m.map("sensors") {
        Some(s) => {
            let r = read_sensors(&s);
            s.finish();
            r
        }
        None => SensorSettings::default(),
    };

    let survey_area = m.map("survey_area").and_then(|a| {
        let r = read_area(&a, "min_ned_m", "max_ned_m");
        a.finish();
        r
    });
    m.finish();

    // Cross checks.
    if let Some((t, _, pos)) = &tank {
        let [x, y, _] = vehicle_start.position_ned_m;
        if !t.contains(x, y) {
            issues.push(
                *pos,
                format!("tank: the vehicle start ({x}, {y}) is outside the tank"),
            );
        }
        if let Some(c) = &chain {
            if c.links
                .iter()
                .any(|l| !t.contains(l.center_ned_m.x, l.center_ned_m.y))
            {
                issues.push(*pos, "tank: part of the chain lies outside the tank walls");
            }
        }
    }

    // Scene assembly.
    let mut objects = Vec::new();
    if let Some((t, refl, _)) = &tank {
        objects.extend(tank_walls(t, depth, *refl));
    }
    objects.extend(extra_objects);
    if let Some(rs) = rocks_spec {
        let mut rng = stream(seed, 2);
        objects.extend(scatter_rocks(&rs, &seabed, chain.as_ref(), &mut rng));
    }
    let links = chain.as_ref().map(|c| c.links.clone()).unwrap_or_default();
    Some(World {
        name: name?,
        description,
        source: String::new(),
        seed,
        water_depth_m: depth,
        current_ned_m_s: Vector3::from(current),
        scene: Scene {
            seabed,
            links,
            objects,
        },
        chain,
        tank: tank.map(|(t, _, _)| t),
        survey_area,
        vehicle_start,
        sensors,
    })
}

/// An independent RNG stream of the world seed (1 chain, 2 rocks, 3 fish).
fn stream(seed: u64, id: u64) -> ChaCha8Rng {
    let mut r = ChaCha8Rng::seed_from_u64(seed);
    r.set_stream(id);
    r
}

fn read_area(m: &MapReader, min_key: &'static str, max_key: &'static str) -> Option<Area> {
    let a = m.vec_req::<2>(min_key, COORD);
    let b = m.vec_req::<2>(max_key, COORD);
    let (a, b) = (a?, b?);
    if a[0] >= b[0] || a[1] >= b[1] {
        m.issues.push(
            m.get(max_key).map_or(m.pos, |n| n.pos),
            format!(
                "{}: {max_key} must be larger than {min_key} on both axes",
                m.path
            ),
        );
        return None;
    }
    Some(Area {
        min_ned_m: a,
        max_ned_m: b,
    })
}

struct RockSpec {
    count: usize,
    area: Area,
    radius: [f64; 2],
    reflectivity: f64,
    keep_clear_m: f64,
}

fn read_rocks(r: &MapReader) -> Option<RockSpec> {
    let count = r.u64_or("count", 20, 0, 2000) as usize;
    let area = read_area(r, "area_min_ned_m", "area_max_ned_m");
    let radius = r.vec_or::<2>("radius_m", [0.05, 0.25], range(0.005, 5.0, "m"));
    if radius[0] > radius[1] {
        r.issues.push(
            r.get("radius_m").map_or(r.pos, |n| n.pos),
            format!("{}.radius_m: [min, max] with min <= max", r.path),
        );
    }
    let reflectivity = r.f64_or("reflectivity", 0.5, UNIT);
    let keep_clear_m = r.f64_or("keep_clear_of_chain_m", 0.6, range(0.0, 100.0, "m"));
    Some(RockSpec {
        count,
        area: area?,
        radius,
        reflectivity,
        keep_clear_m,
    })
}

fn scatter_rocks(
    spec: &RockSpec,
    seabed: &Seabed,
    chain: Option<&Chain>,
    rng: &mut ChaCha8Rng,
) -> Vec<Object> {
    let mut out = Vec::with_capacity(spec.count);
    let mut tries = 0;
    while out.len() < spec.count && tries < spec.count * 50 {
        tries += 1;
        let x = rng.gen_range(spec.area.min_ned_m[0]..=spec.area.max_ned_m[0]);
        let y = rng.gen_range(spec.area.min_ned_m[1]..=spec.area.max_ned_m[1]);
        let r = rng.gen_range(spec.radius[0]..=spec.radius[1]);
        let clear = chain.is_none_or(|c| {
            c.links.iter().all(|l| {
                (l.center_ned_m.xy() - nalgebra::Vector2::new(x, y)).norm()
                    > spec.keep_clear_m + r + l.outer_length_m / 2.0
            })
        });
        if !clear {
            continue;
        }
        // Partly buried: the centre sits 40 % of the radius below the seabed plane.
        let z = seabed.depth_at(x, y) + 0.4 * r;
        out.push(Object {
            kind: ObjectKind::Rock,
            shape: Shape::Sphere {
                center_ned_m: Vector3::new(x, y, z),
                radius_m: r,
            },
            reflectivity: spec.reflectivity
                * rng
                    .gen_range(0.6..1.2f64)
                    .min(1.0 / spec.reflectivity.max(1e-6)),
            roughness: 0.9,
            velocity_ned_m_s: Vector3::zeros(),
            visible_s: None,
        });
    }
    out
}

fn tank_walls(t: &Area, depth: f64, reflectivity: f64) -> Vec<Object> {
    const THICK: f64 = 0.3;
    let [x0, y0] = t.min_ned_m;
    let [x1, y1] = t.max_ned_m;
    let (cx, cy) = ((x0 + x1) / 2.0, (y0 + y1) / 2.0);
    let (hx, hy) = ((x1 - x0) / 2.0, (y1 - y0) / 2.0);
    let hz = depth / 2.0 + 0.5;
    let cz = depth / 2.0 - 0.5;
    let wall = |c: Vector3<f64>, h: Vector3<f64>| Object {
        kind: ObjectKind::Wall,
        shape: Shape::Box {
            center_ned_m: c,
            half_extents_m: h,
            rotation: Rotation3::identity(),
        },
        reflectivity,
        roughness: 0.5,
        velocity_ned_m_s: Vector3::zeros(),
        visible_s: None,
    };
    vec![
        wall(
            Vector3::new(x0 - THICK / 2.0, cy, cz),
            Vector3::new(THICK / 2.0, hy + THICK, hz),
        ),
        wall(
            Vector3::new(x1 + THICK / 2.0, cy, cz),
            Vector3::new(THICK / 2.0, hy + THICK, hz),
        ),
        wall(
            Vector3::new(cx, y0 - THICK / 2.0, cz),
            Vector3::new(hx + THICK, THICK / 2.0, hz),
        ),
        wall(
            Vector3::new(cx, y1 + THICK / 2.0, cz),
            Vector3::new(hx + THICK, THICK / 2.0, hz),
        ),
    ]
}

/// Reads `chain`; returns the spec, the position to blame for path errors, and the objects
/// a hanging chain brings (its float and rope).
fn read_chain(c: &MapReader, depth: f64) -> Option<(ChainSpec, Pos, Vec<Object>)> {
    let issues = c.issues;
    let d = c.f64_req("nominal_diameter_m", range(0.005, 0.5, "m"));
    let n = c.u64_opt("links", 1, catena_bus::msg::MAX_TRUTH_LINKS as u64);
    let reflectivity = c.f64_or("reflectivity", 0.9, UNIT);
    let roughness = c.f64_or("roughness", 0.4, UNIT);
    let growth = c.f64_or("marine_growth_m", 0.0, range(0.0, 0.05, "m"));
    let tilt = c
        .f64_or("tilt_std_deg", 3.0, range(0.0, 45.0, "deg"))
        .to_radians();
    let twist = c
        .f64_or("twist_std_deg", 3.0, range(0.0, 45.0, "deg"))
        .to_radians();
    let seabed = c.map("seabed");
    let hanging = c.map("hanging");
    let mut extras = Vec::new();
    let (layout, pos, n) = match (seabed, hanging) {
        (Some(_), Some(h)) => {
            issues.push(h.pos, "chain: give either `seabed` or `hanging`, not both");
            return None;
        }
        (None, None) => {
            issues.push(
                c.pos,
                "chain: missing `seabed` (lying) or `hanging` (vertical) layout",
            );
            return None;
        }
        (Some(s), None) => {
            let path = s.map("path");
            if path.is_none() && !s.has("path") {
                issues.push(s.pos, "chain.seabed: missing required key `path`");
            }
            let p = path.and_then(|p| {
                let r = read_path(&p);
                let pos = p.pos;
                p.finish();
                r.map(|r| (r, pos))
            });
            s.finish();
            if n.is_none() && !c.has("links") {
                issues.push(c.pos, "chain: missing required key `links`");
            }
            let (path, pos) = p?;
            (ChainLayout::Seabed { path }, pos, n?)
        }
        (None, Some(h)) => {
            let top = h.vec_req::<3>("top_ned_m", COORD);
            let bottom = h.f64_opt("bottom_depth_m", range(0.0, 11_000.0, "m"));
            let heading = h.f64_or("heading_deg", 0.0, HEADING).to_radians();
            let amp = h.f64_or("swing_amplitude_m", 0.0, range(0.0, 5.0, "m"));
            let period = h.f64_or("swing_period_s", 12.0, range(1.0, 600.0, "s"));
            let swing_heading = h.f64_or("swing_heading_deg", 0.0, HEADING).to_radians();
            let float_r = h.f64_or("float_radius_m", 0.0, range(0.0, 5.0, "m"));
            let rope_d = h.f64_or("rope_diameter_m", 0.02, range(0.0, 0.5, "m"));
            let pos = h.pos;
            let top = top?;
            let d = d?;
            let pitch = d * chain::PITCH_PER_D;
            let outer = d * chain::OUTER_LENGTH_PER_D;
            let n = match (n, bottom) {
                (Some(n), Some(b)) => {
                    let len = (n as f64 - 1.0) * pitch + outer;
                    if ((top[2] + len) - b).abs() > pitch / 2.0 {
                        issues.push(
                            h.get("bottom_depth_m").map_or(h.pos, |x| x.pos),
                            format!(
                                "chain.hanging.bottom_depth_m = {b} does not match {n} links from {} m (they end at {:.2} m); drop one of the two",
                                top[2],
                                top[2] + len
                            ),
                        );
                    }
                    n
                }
                (Some(n), None) => n,
                (None, Some(b)) => {
                    let k = ((b - top[2] - outer) / pitch).round() + 1.0;
                    if k < 1.0 {
                        issues.push(
                            h.get("bottom_depth_m").map_or(h.pos, |x| x.pos),
                            "chain.hanging.bottom_depth_m: must be at least one link length below top_ned_m",
                        );
                        return None;
                    }
                    k as u64
                }
                (None, None) => {
                    issues.push(c.pos, "chain: give `links` or `hanging.bottom_depth_m`");
                    return None;
                }
            };
            let len = (n as f64 - 1.0) * pitch + outer;
            if top[2] < 0.0 || top[2] + len > depth - 0.05 {
                issues.push(
                    h.get("top_ned_m").map_or(h.pos, |x| x.pos),
                    format!(
                        "chain.hanging: the chain spans {:.2}..{:.2} m but must stay between the surface and the seabed (0..{depth} m)",
                        top[2],
                        top[2] + len
                    ),
                );
            }
            // The float at the surface and the rope down to the top link.
            let surface = Vector3::new(top[0], top[1], 0.0);
            if float_r > 0.0 {
                extras.push(Object {
                    kind: ObjectKind::Buoy,
                    shape: Shape::Sphere {
                        center_ned_m: surface,
                        radius_m: float_r,
                    },
                    reflectivity: 0.6,
                    roughness: 0.5,
                    velocity_ned_m_s: Vector3::zeros(),
                    visible_s: None,
                });
            }
            if rope_d > 0.0 && top[2] > 0.05 {
                extras.push(Object {
                    kind: ObjectKind::Rope,
                    shape: Shape::Cylinder {
                        a_ned_m: surface,
                        b_ned_m: Vector3::from(top),
                        radius_m: rope_d / 2.0,
                    },
                    reflectivity: 0.3,
                    roughness: 0.9,
                    velocity_ned_m_s: Vector3::zeros(),
                    visible_s: None,
                });
            }
            h.finish();
            (
                ChainLayout::Hanging {
                    top_ned_m: top,
                    heading_rad: heading,
                    swing_amplitude_m: amp,
                    swing_period_s: period,
                    swing_heading_rad: swing_heading,
                },
                pos,
                n,
            )
        }
    };
    Some((
        ChainSpec {
            nominal_diameter_m: d?,
            num_links: n as usize,
            layout,
            tilt_std_rad: tilt,
            twist_std_rad: twist,
            reflectivity,
            roughness,
            marine_growth_m: growth,
        },
        pos,
        extras,
    ))
}

fn read_path(p: &MapReader) -> Option<ChainPath> {
    let (kind, _) = p.choice("type", &["straight", "polyline", "arc", "bend"])
        .or_else(|| {
            if !p.has("type") {
                p.issues.push(
                    p.pos,
                    "chain.seabed.path: missing required key `type` (straight, polyline, arc or bend)",
                );
            }
            None
        })?;
    match kind {
        "straight" => {
            let start = p.vec_req::<2>("start_ned_m", COORD);
            let h = p.f64_req("heading_deg", HEADING);
            Some(ChainPath::Straight {
                start: start?,
                heading_rad: h?.to_radians(),
            })
        }
        "polyline" => {
            let items = p.seq("points_ned_m");
            if items.is_none() && !p.has("points_ned_m") {
                p.issues.push(
                    p.pos,
                    "chain.seabed.path: missing required key `points_ned_m`",
                );
            }
            let items = items?;
            let mut pts = Vec::new();
            let mut ok = true;
            for (i, it) in items.iter().enumerate() {
                match yaml::vector::<2>(
                    it,
                    &format!("chain.seabed.path.points_ned_m[{i}]"),
                    COORD,
                    p.issues,
                ) {
                    Some(v) => pts.push(v),
                    None => ok = false,
                }
            }
            if ok && pts.len() < 2 {
                p.issues.push(
                    p.get("points_ned_m").map_or(p.pos, |n| n.pos),
                    "chain.seabed.path.points_ned_m: at least 2 points are needed",
                );
                return None;
            }
            ok.then_some(ChainPath::Polyline { points: pts })
        }
        "arc" => {
            let start = p.vec_req::<2>("start_ned_m", COORD);
            let h = p.f64_req("heading_deg", HEADING);
            let r = p.f64_req("radius_m", range(0.5, 10_000.0, "m"));
            let turn = p
                .choice("turn", &["starboard", "port"])
                .map(|t| t.0)
                .unwrap_or("starboard");
            let sign = if turn == "port" { -1.0 } else { 1.0 };
            Some(ChainPath::Arc {
                start: start?,
                heading_rad: h?.to_radians(),
                signed_radius_m: sign * r?,
            })
        }
        _ => {
            let start = p.vec_req::<2>("start_ned_m", COORD);
            let h = p.f64_req("heading_deg", HEADING);
            let at = p.f64_req("bend_after_m", range(0.0, 10_000.0, "m"));
            let bend = p.f64_req("bend_deg", range(-180.0, 180.0, "deg"));
            let r = p.f64_or("radius_m", 0.3, range(0.0, 1_000.0, "m"));
            Some(ChainPath::Bend {
                start: start?,
                heading_rad: h?.to_radians(),
                bend_at_m: at?,
                bend_rad: bend?.to_radians(),
                radius_m: r,
            })
        }
    }
}

fn read_object(node: &Node, i: usize, issues: &Issues) -> Option<Object> {
    let path = format!("objects[{i}]");
    let m = MapReader::new(node, &path, issues)?;
    let kinds = ["buoy", "wall", "rope", "vehicle", "fish", "rock"];
    let kind = m.choice("type", &kinds).map(|k| k.0);
    if kind.is_none() && !m.has("type") {
        issues.push(
            m.pos,
            format!(
                "{path}: missing required key `type` (one of: {})",
                kinds.join(", ")
            ),
        );
    }
    let reflectivity = m.f64_opt("reflectivity", UNIT);
    let roughness = m.f64_opt("roughness", UNIT);
    let velocity = m.vec_or::<3>("velocity_ned_m_s", [0.0; 3], range(-10.0, 10.0, "m/s"));
    let visible = m.vec_opt::<2>("visible_s", range(0.0, 1e7, "s"));
    if let Some([a, b]) = visible {
        if a >= b {
            issues.push(
                m.get("visible_s").map_or(m.pos, |n| n.pos),
                format!("{path}.visible_s: [from, to] with from < to"),
            );
        }
    }
    let size = |m: &MapReader| m.vec_req::<3>("size_m", range(0.001, 1_000.0, "m"));
    let yaw = |m: &MapReader| m.f64_or("yaw_deg", 0.0, HEADING).to_radians();
    let (shape, kind, refl, rough) = match kind? {
        "buoy" => (
            Shape::Sphere {
                center_ned_m: Vector3::from(m.vec_req::<3>("center_ned_m", COORD)?),
                radius_m: m.f64_or("radius_m", 0.2, range(0.01, 10.0, "m")),
            },
            ObjectKind::Buoy,
            0.7,
            0.4,
        ),
        "rock" => (
            Shape::Sphere {
                center_ned_m: Vector3::from(m.vec_req::<3>("center_ned_m", COORD)?),
                radius_m: m.f64_or("radius_m", 0.2, range(0.005, 10.0, "m")),
            },
            ObjectKind::Rock,
            0.5,
            0.9,
        ),
        "fish" => (
            Shape::Sphere {
                center_ned_m: Vector3::from(m.vec_req::<3>("center_ned_m", COORD)?),
                radius_m: m.f64_or("radius_m", 0.08, range(0.005, 2.0, "m")),
            },
            ObjectKind::Fish,
            0.4,
            0.8,
        ),
        "rope" => {
            let a = m.vec_req::<3>("from_ned_m", COORD);
            let b = m.vec_req::<3>("to_ned_m", COORD);
            let d = m.f64_or("diameter_m", 0.02, range(0.002, 1.0, "m"));
            (
                Shape::Cylinder {
                    a_ned_m: Vector3::from(a?),
                    b_ned_m: Vector3::from(b?),
                    radius_m: d / 2.0,
                },
                ObjectKind::Rope,
                0.3,
                0.9,
            )
        }
        k => {
            let c = m.vec_req::<3>("center_ned_m", COORD);
            let s = size(&m);
            let y = yaw(&m);
            (
                Shape::Box {
                    center_ned_m: Vector3::from(c?),
                    half_extents_m: Vector3::from(s?) / 2.0,
                    rotation: Rotation3::from_axis_angle(&Vector3::z_axis(), y),
                },
                if k == "wall" {
                    ObjectKind::Wall
                } else {
                    ObjectKind::Vehicle
                },
                if k == "wall" { 0.8 } else { 0.7 },
                0.5,
            )
        }
    };
    m.finish();
    Some(Object {
        kind,
        shape,
        reflectivity: reflectivity.unwrap_or(refl),
        roughness: roughness.unwrap_or(rough),
        velocity_ned_m_s: Vector3::from(velocity),
        visible_s: visible.map(|[a, b]| (a, b)),
    })
}

fn read_fish_school(f: &MapReader, rng: &mut ChaCha8Rng) -> Vec<Object> {
    let count = f.u64_or("count", 5, 0, 500) as usize;
    let lo = f.vec_req::<3>("area_min_ned_m", COORD);
    let hi = f.vec_req::<3>("area_max_ned_m", COORD);
    let radius = f.vec_or::<2>("radius_m", [0.05, 0.15], range(0.005, 2.0, "m"));
    let speed = f.f64_or("max_speed_m_s", 0.5, range(0.0, 5.0, "m/s"));
    let life = f.vec_or::<2>("lifetime_s", [2.0, 10.0], range(0.1, 1e6, "s"));
    let window = f.f64_or("appear_within_s", 600.0, range(0.0, 1e7, "s"));
    let (Some(lo), Some(hi)) = (lo, hi) else {
        return Vec::new();
    };
    if (0..3).any(|k| lo[k] > hi[k]) || radius[0] > radius[1] || life[0] > life[1] {
        f.issues.push(
            f.pos,
            "fish_school: every [min, max] pair must have min <= max",
        );
        return Vec::new();
    }
    (0..count)
        .map(|_| {
            let c = Vector3::new(
                rng.gen_range(lo[0]..=hi[0]),
                rng.gen_range(lo[1]..=hi[1]),
                rng.gen_range(lo[2]..=hi[2]),
            );
            let dir = rng.gen_range(-PI..PI);
            let v = rng.gen_range(0.0..=speed);
            let t0 = rng.gen_range(0.0..=window);
            let dur = rng.gen_range(life[0]..=life[1]);
            Object {
                kind: ObjectKind::Fish,
                shape: Shape::Sphere {
                    center_ned_m: c,
                    radius_m: rng.gen_range(radius[0]..=radius[1]),
                },
                reflectivity: 0.4,
                roughness: 0.8,
                // Position at time 0 such that it is at `c` when it appears.
                velocity_ned_m_s: Vector3::new(v * dir.cos(), v * dir.sin(), 0.0),
                visible_s: Some((t0, t0 + dur)),
            }
        })
        .map(|mut o| {
            if let (Shape::Sphere { center_ned_m, .. }, Some((t0, _))) = (&mut o.shape, o.visible_s)
            {
                *center_ned_m -= o.velocity_ned_m_s * t0;
            }
            o
        })
        .collect()
}

fn read_orientation(m: &MapReader, default: [f64; 3]) -> [f64; 3] {
    let d = default.map(f64::to_degrees);
    let o = m.vec_or::<3>("orientation_deg", d, range(-360.0, 360.0, "deg"));
    o.map(f64::to_radians)
}

fn read_sensors(s: &MapReader) -> SensorSettings {
    let mut out = SensorSettings::default();
    if let Some(f) = s.map("fls") {
        read_fls(&f, &mut out);
        f.finish();
    }
    if let Some(mb) = s.map("multibeam") {
        let c = &mut out.multibeam;
        c.enabled = mb.bool_or("enabled", c.enabled);
        c.num_beams = mb.u64_or(
            "beams",
            c.num_beams as u64,
            1,
            catena_bus::msg::MB_MAX_BEAMS as u64,
        ) as usize;
        c.swath_rad = mb
            .f64_or(
                "swath_deg",
                c.swath_rad.to_degrees(),
                range(1.0, 180.0, "deg"),
            )
            .to_radians();
        c.rate_hz = mb.f64_or("rate_hz", c.rate_hz, range(0.5, 40.0, "Hz"));
        c.max_range_m = mb.f64_or("max_range_m", c.max_range_m, range(1.0, 100.0, "m"));
        c.range_noise_m = mb.f64_or("range_noise_m", c.range_noise_m, range(0.0, 1.0, "m"));
        c.spurious_probability = mb.f64_or("spurious_probability", c.spurious_probability, UNIT);
        c.vertical_beam_width_rad = mb
            .f64_or(
                "vertical_beam_width_deg",
                c.vertical_beam_width_rad.to_degrees(),
                range(0.0, 30.0, "deg"),
            )
            .to_radians();
        c.mounting.position_body_m = mb.vec_or::<3>(
            "position_body_m",
            c.mounting.position_body_m,
            range(-2.0, 2.0, "m"),
        );
        c.mounting.orientation_rad = read_orientation(&mb, c.mounting.orientation_rad);
        mb.finish();
    }
    if let Some(d) = s.map("dvl") {
        let c = &mut out.dvl;
        c.rate_hz = d.f64_or("rate_hz", c.rate_hz, range(0.5, 50.0, "Hz"));
        c.velocity_noise_m_s = d.f64_or(
            "velocity_noise_m_s",
            c.velocity_noise_m_s,
            range(0.0, 1.0, "m/s"),
        );
        c.bias_std_m_s = d.f64_or("bias_std_m_s", c.bias_std_m_s, range(0.0, 0.5, "m/s"));
        c.dropout_probability = d.f64_or("dropout_probability", c.dropout_probability, UNIT);
        c.max_range_m = d.f64_or("max_range_m", c.max_range_m, range(1.0, 500.0, "m"));
        c.min_altitude_m = d.f64_or("min_altitude_m", c.min_altitude_m, range(0.0, 10.0, "m"));
        c.range_noise_m = d.f64_or("range_noise_m", c.range_noise_m, range(0.0, 1.0, "m"));
        d.finish();
    }
    if let Some(a) = s.map("ahrs") {
        let c = &mut out.ahrs;
        c.rate_hz = a.f64_or("rate_hz", c.rate_hz, range(1.0, 200.0, "Hz"));
        c.roll_pitch_noise_rad = a.f64_or(
            "roll_pitch_noise_rad",
            c.roll_pitch_noise_rad,
            range(0.0, 0.2, "rad"),
        );
        c.yaw_noise_rad = a.f64_or("yaw_noise_rad", c.yaw_noise_rad, range(0.0, 0.2, "rad"));
        c.yaw_drift_std_rad_s = a.f64_or(
            "yaw_drift_std_rad_s",
            c.yaw_drift_std_rad_s,
            range(0.0, 0.01, "rad/s"),
        );
        c.yaw_random_walk_rad_sqrt_s = a.f64_or(
            "yaw_random_walk_rad_sqrt_s",
            c.yaw_random_walk_rad_sqrt_s,
            range(0.0, 0.01, "rad/sqrt(s)"),
        );
        c.rate_noise_rad_s = a.f64_or(
            "rate_noise_rad_s",
            c.rate_noise_rad_s,
            range(0.0, 1.0, "rad/s"),
        );
        a.finish();
    }
    if let Some(d) = s.map("depth") {
        let c = &mut out.depth;
        c.rate_hz = d.f64_or("rate_hz", c.rate_hz, range(0.5, 100.0, "Hz"));
        c.noise_m = d.f64_or("noise_m", c.noise_m, range(0.0, 1.0, "m"));
        d.finish();
    }
    out
}

fn read_fls(f: &MapReader, out: &mut SensorSettings) {
    out.fls_enabled = f.bool_or("enabled", out.fls_enabled);
    let c = &mut out.fls;
    let tilt = f.f64_or(
        "tilt_deg",
        c.mounting_orientation_rad[1].to_degrees(),
        range(0.0, 90.0, "deg"),
    );
    let roll = f.f64_or("roll_deg", 0.0, range(-180.0, 180.0, "deg"));
    let yaw = f.f64_or("yaw_deg", 0.0, range(-180.0, 180.0, "deg"));
    c.mounting_orientation_rad = [roll.to_radians(), tilt.to_radians(), yaw.to_radians()];
    c.mounting_position_body_m = f.vec_or::<3>(
        "position_body_m",
        c.mounting_position_body_m,
        range(-2.0, 2.0, "m"),
    );
    c.elevation_aperture_rad = f
        .f64_or(
            "aperture_deg",
            c.elevation_aperture_rad.to_degrees(),
            range(1.0, 30.0, "deg"),
        )
        .to_radians();
    let win = range(0.5, 20.0, "m");
    c.range_start_m = f.f64_or("range_start_m", c.range_start_m, win);
    c.range_end_m = f.f64_or("range_end_m", c.range_end_m, win);
    let window_reported = c.range_start_m >= c.range_end_m;
    if window_reported {
        f.issues.push(
            f.get("range_end_m")
                .or(f.get("range_start_m"))
                .map_or(f.pos, |n| n.pos),
            format!(
                "sensors.fls: range_end_m ({}) must be larger than range_start_m ({})",
                c.range_end_m, c.range_start_m
            ),
        );
    }
    c.num_samples = f.u64_or("samples", c.num_samples as u64, 200, 4000) as usize;
    c.fps = f.f64_or("fps", c.fps, range(1.0, 15.0, "frames/s"));
    c.elevation_rays = f.u64_or("elevation_rays", c.elevation_rays as u64, 16, 1024) as usize;
    c.azimuth_subrays = f.u64_or("azimuth_subrays", c.azimuth_subrays as u64, 1, 8) as usize;
    if let Some((b, _)) = f.choice(
        "beams",
        &["aris3000_128", "aris3000_64", "aris_telephoto_48"],
    ) {
        c.beams = match b {
            "aris3000_64" => BeamTable::Aris3000_64,
            "aris_telephoto_48" => BeamTable::ArisTelephoto48,
            _ => BeamTable::Aris3000_128,
        };
    }
    if let Some(n) = f.get("noise") {
        if let Some(v) = serde_section::<NoiseConfig>(n, "sensors.fls.noise", f.issues) {
            c.noise = v;
        }
    }
    if let Some(n) = f.get("backscatter") {
        if let Some(v) = serde_section::<BackscatterConfig>(n, "sensors.fls.backscatter", f.issues)
        {
            c.backscatter = v;
        }
    }
    // The renderer's own checks (noise and backscatter ranges), located at the field.
    if let Err(e) = c.validate() {
        for r in e.0 {
            if window_reported && r.field == "fls.range_end_m" {
                continue; // said above, at the field
            }
            let key = r.field.rsplit('.').next().unwrap_or("");
            let section = r.field.split('.').nth(1).unwrap_or("");
            let pos = f
                .get_untracked(section)
                .and_then(|n| find_key(n, key))
                .unwrap_or(f.pos);
            f.issues.push(
                pos,
                format!(
                    "sensors.{} = {} is outside the allowed range {}",
                    r.field, r.value, r.allowed
                ),
            );
        }
    }
}

/// Deserialises a subsection with serde (for structs owned elsewhere), located at `node`.
fn serde_section<T: serde::de::DeserializeOwned>(
    node: &Node,
    what: &str,
    issues: &Issues,
) -> Option<T> {
    match serde_yaml::from_value::<T>(to_value(node)) {
        Ok(v) => Some(v),
        Err(e) => {
            let pos = unknown_field_pos(node, &e.to_string()).unwrap_or(node.pos);
            issues.push(pos, format!("{what}: {e}"));
            None
        }
    }
}

/// Position of the key named in a serde "unknown field `x`" message, if any.
fn unknown_field_pos(node: &Node, msg: &str) -> Option<Pos> {
    let start = msg.find('`')? + 1;
    let end = start + msg[start..].find('`')?;
    find_key(node, &msg[start..end])
}

fn find_key(node: &Node, key: &str) -> Option<Pos> {
    match &node.kind {
        yaml::NodeKind::Map(pairs) => pairs.iter().find_map(|(k, v)| {
            if k.scalar() == Some(key) {
                Some(v.pos)
            } else {
                find_key(v, key)
            }
        }),
        _ => None,
    }
}

fn to_value(node: &Node) -> serde_yaml::Value {
    use serde_yaml::Value;
    match &node.kind {
        yaml::NodeKind::Scalar { text, quoted: true } => Value::String(text.clone()),
        yaml::NodeKind::Scalar { text, .. } => {
            serde_yaml::from_str::<Value>(text).unwrap_or_else(|_| Value::String(text.clone()))
        }
        yaml::NodeKind::Seq(items) => Value::Sequence(items.iter().map(to_value).collect()),
        yaml::NodeKind::Map(pairs) => Value::Mapping(
            pairs
                .iter()
                .map(|(k, v)| (to_value(k), to_value(v)))
                .collect(),
        ),
    }
}
