//! Ground truth of a simulated run: links, objects, the chain centre-line, the true vehicle
//! trajectory and which links were inside the FLS footprint at each frame.
//!
//! Evaluation only (reports, `catena eval`): vehicle software never reads it. Written to
//! `RUN_DIR/truth.json` (atomically: temp file + rename) and, per step, published on the
//! sim-only service `sim/truth` ([`catena_bus::msg::SimTruth`]).
//!
//! Frames: world NED (m), angles rad; link orientation as a rotation matrix (rows of the
//! link-to-world matrix; columns are the link's long axis, across axis and normal).

use std::io::Write;
use std::path::Path;

use nalgebra::{Isometry3, Vector3};
use serde::{Deserialize, Serialize};

use catena_bus::msg::{SimTruth, MAX_TRUTH_LINKS};

use crate::chain::ChainLayout;
use crate::scene::{Link, ObjectKind, Scene, Shape};
use crate::world::World;

/// One link.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LinkTruth {
    pub id: usize,
    pub center_ned_m: [f64; 3],
    /// Link-to-world rotation, row-major.
    pub rotation: [[f64; 3]; 3],
    /// Unit long axis in the world.
    pub long_axis_ned: [f64; 3],
    /// Unit normal of the link's plane in the world.
    pub normal_ned: [f64; 3],
    /// Heading of the long axis, rad from north (modulo pi).
    pub heading_rad: f64,
    /// `true` when the link lies flat (normal within 45 deg of the vertical).
    pub flat: bool,
    pub bar_diameter_m: f64,
    pub outer_length_m: f64,
    pub outer_width_m: f64,
    pub growth_m: f64,
}

impl LinkTruth {
    pub fn from_link(l: &Link) -> LinkTruth {
        let m = l.rotation.matrix();
        let x = m.column(0).into_owned();
        let z = m.column(2).into_owned();
        LinkTruth {
            id: l.id,
            center_ned_m: l.center_ned_m.into(),
            rotation: [
                [m[(0, 0)], m[(0, 1)], m[(0, 2)]],
                [m[(1, 0)], m[(1, 1)], m[(1, 2)]],
                [m[(2, 0)], m[(2, 1)], m[(2, 2)]],
            ],
            long_axis_ned: x.into(),
            normal_ned: z.into(),
            heading_rad: x.y.atan2(x.x),
            flat: z.z.abs() > std::f64::consts::FRAC_1_SQRT_2,
            bar_diameter_m: l.bar_diameter_m,
            outer_length_m: l.outer_length_m,
            outer_width_m: l.outer_width_m,
            growth_m: l.growth_m,
        }
    }
}

/// The chain as a whole.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ChainTruth {
    pub nominal_diameter_m: f64,
    pub num_links: usize,
    pub pitch_m: f64,
    pub outer_length_m: f64,
    pub outer_width_m: f64,
    /// `seabed` or `hanging`.
    pub layout: String,
    /// Polyline through the link centres (at time 0), NED m.
    pub centreline_ned_m: Vec<[f64; 3]>,
    pub length_m: f64,
}

/// An extra object (buoy, wall, rope, vehicle, fish, rock) at time 0.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ObjectTruth {
    pub kind: String,
    /// Centre (sphere, box) or midpoint (cylinder), NED m.
    pub center_ned_m: [f64; 3],
    /// Bounding radius, m.
    pub radius_m: f64,
    pub velocity_ned_m_s: [f64; 3],
    pub visible_s: Option<[f64; 2]>,
}

/// A true vehicle pose sample.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PoseTruth {
    pub step: u64,
    pub time_s: f64,
    pub position_ned_m: [f64; 3],
    pub orientation_rad: [f64; 3],
    pub velocity_body_m_s: [f64; 3],
    pub altitude_m: f64,
}

/// One FLS frame: where the sonar was and which links it covered.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FlsFrameTruth {
    pub frame_index: u64,
    pub step: u64,
    pub time_s: f64,
    /// `false` when the frame was dropped (`fls_drop`) and never published.
    pub published: bool,
    pub sonar_position_ned_m: [f64; 3],
    /// Unit boresight of the sonar in the world.
    pub sonar_boresight_ned: [f64; 3],
    /// Indices (ids) of the links inside the footprint, sorted.
    pub links_in_footprint: Vec<usize>,
}

/// A search area, NED m.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct AreaTruth {
    pub min_ned_m: [f64; 2],
    pub max_ned_m: [f64; 2],
}

/// Everything the evaluation may compare against.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GroundTruth {
    pub world: String,
    pub world_source: String,
    pub world_seed: u64,
    /// Seed of the run (sensor noise).
    pub run_seed: u64,
    pub water_depth_m: f64,
    pub seabed_slope: [f64; 2],
    pub survey_area: Option<AreaTruth>,
    pub chain: Option<ChainTruth>,
    pub links: Vec<LinkTruth>,
    pub objects: Vec<ObjectTruth>,
    /// Constant DVL velocity bias of the run, m/s (body frame).
    pub dvl_bias_m_s: [f64; 3],
    /// True vehicle poses, at `trajectory_rate_hz`.
    pub trajectory_rate_hz: f64,
    pub trajectory: Vec<PoseTruth>,
    pub fls_frames: Vec<FlsFrameTruth>,
    /// Simulation steps in which the hull touched the seabed.
    pub seabed_contacts: u64,
    pub steps: u64,
    pub duration_s: f64,
}

/// Problems writing or reading `truth.json`.
#[derive(Debug, thiserror::Error)]
pub enum TruthError {
    #[error("{path}: {source}")]
    Io {
        path: String,
        source: std::io::Error,
    },
    #[error("{path}: not a valid truth file: {source}")]
    Json {
        path: String,
        source: serde_json::Error,
    },
}

impl GroundTruth {
    /// Static truth of a world (no trajectory yet).
    pub fn of_world(world: &World, run_seed: u64) -> GroundTruth {
        let chain = world.chain.as_ref().map(|c| ChainTruth {
            nominal_diameter_m: c.spec.nominal_diameter_m,
            num_links: c.links.len(),
            pitch_m: c.spec.pitch_m(),
            outer_length_m: c.spec.outer_length_m(),
            outer_width_m: c.spec.outer_width_m(),
            layout: match c.spec.layout {
                ChainLayout::Seabed { .. } => "seabed".into(),
                ChainLayout::Hanging { .. } => "hanging".into(),
            },
            centreline_ned_m: c.centreline_ned_m.iter().map(|p| (*p).into()).collect(),
            length_m: c.spec.length_m(),
        });
        GroundTruth {
            world: world.name.clone(),
            world_source: world.source.clone(),
            world_seed: world.seed,
            run_seed,
            water_depth_m: world.water_depth_m,
            seabed_slope: world.scene.seabed.slope,
            survey_area: world.survey_area.map(|a| AreaTruth {
                min_ned_m: a.min_ned_m,
                max_ned_m: a.max_ned_m,
            }),
            chain,
            links: world.scene.links.iter().map(LinkTruth::from_link).collect(),
            objects: objects_truth(&world.scene),
            dvl_bias_m_s: [0.0; 3],
            trajectory_rate_hz: 10.0,
            trajectory: Vec::new(),
            fls_frames: Vec::new(),
            seabed_contacts: 0,
            steps: 0,
            duration_s: 0.0,
        }
    }

    /// Writes `path` atomically (a temp file in the same directory, then rename).
    pub fn write_atomic(&self, path: &Path) -> Result<(), TruthError> {
        let io = |e| TruthError::Io {
            path: path.display().to_string(),
            source: e,
        };
        let json = serde_json::to_vec(self).map_err(|e| TruthError::Json {
            path: path.display().to_string(),
            source: e,
        })?;
        write_atomic(path, &json).map_err(io)
    }

    pub fn load(path: &Path) -> Result<GroundTruth, TruthError> {
        let text = std::fs::read(path).map_err(|e| TruthError::Io {
            path: path.display().to_string(),
            source: e,
        })?;
        serde_json::from_slice(&text).map_err(|e| TruthError::Json {
            path: path.display().to_string(),
            source: e,
        })
    }
}

/// Writes bytes to `path` through a temporary file in the same directory and a rename, so
/// readers never see a half-written file.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    let dir = path.parent().filter(|p| !p.as_os_str().is_empty());
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| "out".into());
    let tmp = match dir {
        Some(d) => d.join(format!(".{name}.tmp{}", std::process::id())),
        None => std::path::PathBuf::from(format!(".{name}.tmp{}", std::process::id())),
    };
    let result = (|| {
        let mut f = std::fs::File::create(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()?;
        std::fs::rename(&tmp, path)
    })();
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result
}

fn kind_name(k: ObjectKind) -> &'static str {
    match k {
        ObjectKind::Buoy => "buoy",
        ObjectKind::Wall => "wall",
        ObjectKind::Rope => "rope",
        ObjectKind::Vehicle => "vehicle",
        ObjectKind::Fish => "fish",
        ObjectKind::Rock => "rock",
    }
}

fn objects_truth(scene: &Scene) -> Vec<ObjectTruth> {
    scene
        .objects
        .iter()
        .map(|o| {
            let (c, r) = match &o.shape {
                Shape::Sphere {
                    center_ned_m,
                    radius_m,
                } => (*center_ned_m, *radius_m),
                Shape::Cylinder {
                    a_ned_m,
                    b_ned_m,
                    radius_m,
                } => (
                    (a_ned_m + b_ned_m) / 2.0,
                    (b_ned_m - a_ned_m).norm() / 2.0 + radius_m,
                ),
                Shape::Box {
                    center_ned_m,
                    half_extents_m,
                    ..
                } => (*center_ned_m, half_extents_m.norm()),
            };
            ObjectTruth {
                kind: kind_name(o.kind).into(),
                center_ned_m: c.into(),
                radius_m: r,
                velocity_ned_m_s: o.velocity_ned_m_s.into(),
                visible_s: o.visible_s.map(|(a, b)| [a, b]),
            }
        })
        .collect()
}

/// The part of a flat seabed an FLS sees: from `slant_near_m` to `slant_far_m` (within the
/// range window) the elevation fan meets the seabed; `ground_*` are the horizontal distances
/// from the sonar, `width_*` the across-track widths of the footprint at those distances
/// (for an azimuth field of view `azimuth_fov_rad`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Footprint {
    pub slant_near_m: f64,
    pub slant_far_m: f64,
    pub ground_near_m: f64,
    pub ground_far_m: f64,
    pub width_near_m: f64,
    pub width_far_m: f64,
    /// Fraction of the range window that images the seabed, 0..1.
    pub window_fraction: f64,
}

/// Footprint on a flat seabed of an FLS at `sonar_altitude_m`, looking down by `tilt_rad`
/// with elevation aperture `aperture_rad` (full angle) and range window `range_m`.
/// `None` when the seabed is nowhere in the window.
pub fn flat_seabed_footprint(
    sonar_altitude_m: f64,
    tilt_rad: f64,
    aperture_rad: f64,
    range_m: (f64, f64),
    azimuth_fov_rad: f64,
) -> Option<Footprint> {
    let h = sonar_altitude_m;
    let lo = tilt_rad - aperture_rad / 2.0; // shallowest ray below the horizontal
    let hi = tilt_rad + aperture_rad / 2.0; // steepest
    if h <= 0.0 || hi <= 0.0 {
        return None;
    }
    let near = h / hi.sin();
    let far = if lo > 0.0 {
        h / lo.sin()
    } else {
        f64::INFINITY
    };
    let s0 = near.max(range_m.0);
    let s1 = far.min(range_m.1);
    if s0 >= s1 {
        return None;
    }
    let g = |s: f64| (s * s - h * h).max(0.0).sqrt();
    let half = (azimuth_fov_rad / 2.0).tan();
    Some(Footprint {
        slant_near_m: s0,
        slant_far_m: s1,
        ground_near_m: g(s0),
        ground_far_m: g(s1),
        width_near_m: 2.0 * g(s0) * half,
        width_far_m: 2.0 * g(s1) * half,
        window_fraction: (s1 - s0) / (range_m.1 - range_m.0),
    })
}

/// Packs the per-step truth message.
#[allow(clippy::too_many_arguments)]
pub fn sim_truth_message(
    position: [f64; 3],
    orientation: [f64; 3],
    velocity: [f64; 3],
    yaw_rate: f64,
    altitude: f64,
    links_in_fls: &[usize],
    num_links: usize,
    fls_frame_index: u64,
) -> SimTruth {
    let mut m = SimTruth {
        position_ned_m: position,
        orientation_rad: orientation,
        velocity_body_m_s: velocity,
        yaw_rate_rad_s: yaw_rate,
        altitude_m: altitude,
        num_links: num_links.min(MAX_TRUTH_LINKS) as u32,
        fls_frame_index,
        ..Default::default()
    };
    for &i in links_in_fls {
        if i < MAX_TRUTH_LINKS {
            m.links_in_fls[i / 64] |= 1u64 << (i % 64);
        }
    }
    m
}

/// Boresight (sonar x axis) of a sonar pose, world frame.
pub fn boresight(pose: &Isometry3<f64>) -> Vector3<f64> {
    pose.rotation * Vector3::x()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn footprint_matches_the_paper_geometry() {
        // 15 deg tilt, 14 deg aperture, 1-3.5 m window: the seabed is in the window only
        // below 3.5 sin(22 deg) = 1.31 m of sonar altitude.
        let f = |h: f64| {
            flat_seabed_footprint(
                h,
                15f64.to_radians(),
                14f64.to_radians(),
                (1.0, 3.5),
                30f64.to_radians(),
            )
        };
        assert!(f(1.32).is_none());
        let a = f(1.3).unwrap();
        assert!(a.window_fraction < 0.02);
        let b = f(0.6).unwrap();
        assert!((b.slant_near_m - 0.6 / 22f64.to_radians().sin()).abs() < 1e-9);
        assert_eq!(b.slant_far_m, 3.5);
        // Low down the shallowest ray limits the far end: the seabed never fills the window;
        // the best sonar altitude is 3.5 sin(8 deg) = 0.487 m (88 % of the window).
        let c = f(0.3).unwrap();
        assert_eq!(c.slant_near_m, 1.0);
        assert!((c.slant_far_m - 0.3 / 8f64.to_radians().sin()).abs() < 1e-9);
        let best = f(3.5 * 8f64.to_radians().sin()).unwrap();
        assert!((best.window_fraction - 0.88).abs() < 0.01, "{best:?}");
        for h in [0.2, 0.3, 0.4, 0.6, 0.8, 1.0, 1.2] {
            assert!(f(h).unwrap().window_fraction <= best.window_fraction + 1e-9);
        }
    }

    #[test]
    fn truth_message_sets_link_bits() {
        let m = sim_truth_message([0.0; 3], [0.0; 3], [0.0; 3], 0.0, 1.0, &[0, 3, 70], 80, 5);
        assert_eq!(m.links_in_fls[0], 0b1001);
        assert_eq!(m.links_in_fls[1], 1 << 6);
        assert_eq!(m.num_links, 80);
    }

    #[test]
    fn atomic_write_leaves_no_temp_file() {
        let dir = std::env::temp_dir().join(format!("catena-sim-truth-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("truth.json");
        write_atomic(&p, b"{}").unwrap();
        let names: Vec<_> = std::fs::read_dir(&dir)
            .unwrap()
            .map(|e| e.unwrap().file_name())
            .collect();
        assert_eq!(names.len(), 1);
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
