//! Tests of the simulated FLS: configuration, geometry (range and bearing sign), shadows,
//! determinism, footprint truth.

use nalgebra::{Isometry3, Rotation3, Translation3, UnitQuaternion, Vector3};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use super::*;
use crate::scene::{Link, Object, ObjectKind, Scene, Seabed, Shape};

fn seabed(depth: f64) -> Seabed {
    Seabed {
        depth_m: depth,
        slope: [0.0, 0.0],
        reflectivity: 0.3,
        roughness: 0.9,
        texture_amplitude: 0.3,
        texture_scale_m: 0.3,
        texture_seed: 3,
    }
}

fn link_at(center: Vector3<f64>, rotation: Rotation3<f64>, d: f64) -> Link {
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

fn renderer(cfg: FlsConfig) -> FlsRenderer {
    match FlsRenderer::new(cfg) {
        Ok(r) => r,
        Err(e) => panic!("{e}"),
    }
}

/// Sonar at the origin of the world, boresight north, tilted down by `tilt_rad`.
fn sonar_pose(tilt_rad: f64, depth: f64) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::new(0.0, 0.0, depth),
        UnitQuaternion::from_euler_angles(0.0, -tilt_rad, 0.0),
    )
}

/// World point at slant range r, bearing brg (+ starboard), elevation el (+ down) of `pose`.
fn point_at(pose: &Isometry3<f64>, r: f64, brg: f64, el: f64) -> Vector3<f64> {
    let d = Vector3::new(el.cos() * brg.cos(), el.cos() * brg.sin(), el.sin());
    pose.transform_point(&(d * r).into()).coords
}

/// Beam whose centre bearing is nearest to `brg`.
fn nearest_beam(bearings: &[f64], brg: f64) -> usize {
    (0..bearings.len())
        .min_by(|&a, &b| {
            (bearings[a] - brg)
                .abs()
                .total_cmp(&(bearings[b] - brg).abs())
        })
        .unwrap_or(0)
}

#[test]
fn default_config_is_the_paper_setting_and_valid() {
    let c = FlsConfig::default();
    assert!(c.validate().is_ok());
    assert_eq!(c.num_beams(), 128);
    assert_eq!(c.num_samples, 500);
    assert!((c.sample_len_m() - 0.005).abs() < 1e-12);
    assert!((c.tilt_rad().to_degrees() - 15.0).abs() < 1e-9);
    assert!((c.elevation_aperture_rad.to_degrees() - 14.0).abs() < 1e-9);
    assert_eq!(c.fps, 8.0);
    // Beam 0 is the right-most: positive (starboard) bearing, from the real ARIS table.
    let b = c.beam_bearing_rad();
    assert!((b[0].to_degrees() - 15.0068).abs() < 1e-9);
    assert!((b[127].to_degrees() + 15.0156).abs() < 1e-9);
}

#[test]
fn bad_settings_name_the_field_and_the_allowed_range() {
    let deg = std::f64::consts::PI / 180.0;
    let cases: Vec<(FlsConfig, &str, &str)> = vec![
        (
            FlsConfig {
                mounting_orientation_rad: [0.0, 100.0 * deg, 0.0],
                ..FlsConfig::default()
            },
            "fls.mounting_orientation_rad[1] (tilt)",
            "0..=90 deg",
        ),
        (
            FlsConfig {
                mounting_orientation_rad: [0.0, -5.0 * deg, 0.0],
                ..FlsConfig::default()
            },
            "(tilt)",
            "0..=90 deg",
        ),
        (
            FlsConfig {
                range_start_m: 0.3,
                ..FlsConfig::default()
            },
            "fls.range_start_m = 0.3",
            "0.5..=20 m",
        ),
        (
            FlsConfig {
                range_end_m: 25.0,
                ..FlsConfig::default()
            },
            "fls.range_end_m = 25",
            "0.5..=20 m",
        ),
        (
            FlsConfig {
                range_start_m: 3.0,
                range_end_m: 2.0,
                ..FlsConfig::default()
            },
            "fls.range_end_m = 2",
            "greater than range_start_m = 3",
        ),
        (
            FlsConfig {
                num_samples: 5000,
                ..FlsConfig::default()
            },
            "fls.num_samples = 5000",
            "200..=4000",
        ),
        (
            FlsConfig {
                fps: 20.0,
                ..FlsConfig::default()
            },
            "fls.fps = 20",
            "1..=15",
        ),
        (
            FlsConfig {
                fps: f64::NAN,
                ..FlsConfig::default()
            },
            "fls.fps = NaN",
            "1..=15",
        ),
        (
            FlsConfig {
                elevation_aperture_rad: 0.0,
                ..FlsConfig::default()
            },
            "fls.elevation_aperture_rad = 0",
            "1..=30 deg",
        ),
    ];
    for (cfg, field, allowed) in cases {
        let msg = match cfg.validate() {
            Err(e) => e.to_string(),
            Ok(()) => panic!("{field}: accepted"),
        };
        assert!(msg.contains(field) && msg.contains(allowed), "{msg}");
        assert!(FlsRenderer::new(cfg).is_err());
    }
    // Several problems at once are all reported.
    let cfg = FlsConfig {
        num_samples: 10,
        fps: 0.0,
        ..FlsConfig::default()
    };
    let e = cfg.validate().err().map(|e| e.0.len());
    assert_eq!(e, Some(2));
}

#[test]
fn config_round_trips_through_yaml_and_rejects_unknown_fields() {
    let c = FlsConfig {
        beams: BeamTable::ArisTelephoto48,
        num_samples: 1000,
        ..FlsConfig::default()
    };
    let text = serde_yaml::to_string(&c).unwrap_or_default();
    assert!(text.contains("beams: aris_telephoto_48"), "{text}");
    let back: FlsConfig = serde_yaml::from_str(&text).unwrap_or_default();
    assert_eq!(back, c);
    let partial: Result<FlsConfig, _> =
        serde_yaml::from_str("num_samples: 800\nnoise: {speckle_looks: 3}\n");
    let partial = partial.unwrap_or_default();
    assert_eq!(partial.num_samples, 800);
    assert_eq!(partial.noise.speckle_looks, 3.0);
    assert_eq!(partial.range_end_m, 3.5);
    assert!(serde_yaml::from_str::<FlsConfig>("tilt: 15\n").is_err());
}

#[test]
fn positive_tilt_looks_down_and_yaw_turns_the_fan() {
    let cfg = FlsConfig::default();
    let vehicle = Isometry3::identity();
    let pose = cfg.sonar_pose_world(&vehicle);
    let boresight = pose.rotation * Vector3::x();
    assert!(
        boresight.z > 0.0,
        "15 deg tilt must look down (z down): {boresight:?}"
    );
    assert!((boresight.z - 15f64.to_radians().sin()).abs() < 1e-12);
    assert!((pose.translation.vector - Vector3::from(cfg.mounting_position_body_m)).norm() < 1e-12);
    // Vehicle heading east (yaw +90 deg): the boresight points east; starboard (+y sonar) points south.
    let east = Isometry3::from_parts(
        Translation3::identity(),
        UnitQuaternion::from_euler_angles(0.0, 0.0, std::f64::consts::FRAC_PI_2),
    );
    let pose = cfg.sonar_pose_world(&east);
    let b = pose.rotation * Vector3::x();
    assert!(b.y > 0.9, "{b:?}");
    let stbd = pose.rotation * Vector3::y();
    assert!(stbd.x < -0.9, "{stbd:?}");
}

/// A single link well above a deep seabed appears at its range and at the beam of its bearing.
#[test]
fn link_appears_at_its_range_and_beam_with_the_right_bearing_sign() {
    let cfg = FlsConfig {
        range_start_m: 1.0,
        range_end_m: 5.0,
        num_samples: 800,
        ..FlsConfig::default()
    };
    let r = renderer(cfg.clone());
    let pose = sonar_pose(cfg.tilt_rad(), 5.0);
    for (brg_deg, range) in [(8.0, 3.0), (-6.0, 2.5), (0.5, 4.0)] {
        let brg = f64::to_radians(brg_deg);
        let centre = point_at(&pose, range, brg, 0.0);
        // Flat link, long axis across the beam (east-west), far above a seabed 50 m down.
        let link = link_at(
            centre,
            Rotation3::from_euler_angles(0.0, 0.0, std::f64::consts::FRAC_PI_2),
            0.1,
        );
        let scene = Scene {
            seabed: seabed(55.0),
            links: vec![link],
            objects: vec![],
        };
        let img = r.render_noiseless(&scene, &pose, 0.0);
        // Brightest pixel.
        let (mut best, mut bb, mut bs) = (0u8, 0, 0);
        for s in 0..img.num_samples {
            for b in 0..img.num_beams {
                if img.at(b, s) > best {
                    (best, bb, bs) = (img.at(b, s), b, s);
                }
            }
        }
        let expect_beam = nearest_beam(&img.beam_bearing_rad, brg);
        assert!(best > 150, "link too faint: {best}");
        // The link spans ~0.6 m across the beam: the peak lies within its angular half-width.
        let half_width_beams = (0.3f64 / range).atan().to_degrees() / 0.23;
        assert!(
            (bb as f64 - expect_beam as f64).abs() <= half_width_beams,
            "bearing {brg_deg} deg: peak at beam {bb}, expected near {expect_beam}"
        );
        // Starboard targets land on low beam indices (beam 0 = right-most), port on high.
        if brg_deg > 2.0 {
            assert!(bb < 64, "starboard target at beam {bb}");
        }
        if brg_deg < -2.0 {
            assert!(bb > 64, "port target at beam {bb}");
        }
        // Range: the peak is the near face of the straight side facing the sonar, which lies
        // (W - d) / 2 + d / 2 = W / 2 nearer than the link centre (W = 3.35 d).
        let peak_r = img.sample_range_m(bs);
        let near_face = range - 3.35 * 0.1 / 2.0;
        assert!(
            (peak_r - near_face).abs() < 0.02,
            "range {range}: peak at {peak_r}, near face at {near_face}"
        );
        // Intensity-weighted centroid of the bright pixels is at the link's bearing.
        let (mut wsum, mut bsum) = (0.0, 0.0);
        for s in 0..img.num_samples {
            for b in 0..img.num_beams {
                let v = img.at(b, s) as f64;
                if v > 120.0 {
                    wsum += v;
                    bsum += v * img.beam_bearing_rad[b];
                }
            }
        }
        let c_brg = bsum / wsum;
        assert!(
            (c_brg - brg).abs() < 1.0f64.to_radians(),
            "centroid bearing {} vs {brg_deg}",
            c_brg.to_degrees()
        );
    }
}

/// Seabed only: the first seabed return is where the lowest ray of the aperture meets it.
#[test]
fn seabed_starts_at_the_grazing_range() {
    let cfg = FlsConfig::default();
    let r = renderer(cfg.clone());
    let altitude = 0.6;
    let pose = sonar_pose(cfg.tilt_rad(), 10.0 - altitude);
    let scene = Scene {
        seabed: seabed(10.0),
        links: vec![],
        objects: vec![],
    };
    let img = r.render_noiseless(&scene, &pose, 0.0);
    let row_mean = |range: f64| {
        let s = ((range - img.range_start_m) / (img.range_end_m - img.range_start_m)
            * img.num_samples as f64) as usize;
        (40..88).map(|b| img.at(b, s) as f64).sum::<f64>() / 48.0
    };
    // Lower edge of the aperture: 15 + 7 deg below horizontal -> r = 0.6 / sin 22 deg = 1.60 m.
    let near = row_mean(1.2);
    let far = row_mean(2.5);
    assert!(
        far > near + 40.0,
        "seabed at 2.5 m ({far}) vs water at 1.2 m ({near})"
    );
}

fn mean_db(img: &FlsImage, beams: std::ops::Range<usize>, r0: f64, r1: f64) -> f64 {
    let mut sum = 0.0;
    let mut n = 0;
    for s in 0..img.num_samples {
        let r = img.sample_range_m(s);
        if r >= r0 && r <= r1 {
            for b in beams.clone() {
                sum += img.at(b, s) as f64;
                n += 1;
            }
        }
    }
    sum / n.max(1) as f64
}

/// Objects on the seabed cast acoustic shadows: behind them the image is darker than at the
/// same range beside them. A box (rock) and a flat link lying across the beams.
#[test]
fn objects_cast_shadows() {
    let cfg = FlsConfig::default();
    let r = renderer(cfg.clone());
    let altitude = 0.8;
    let pose = sonar_pose(cfg.tilt_rad(), 10.0 - altitude);
    // A 0.3 m high, 0.5 m wide box standing on the seabed 2.2 m ahead (slant ~2.3 m).
    let rock = Object {
        kind: ObjectKind::Rock,
        shape: Shape::Box {
            center_ned_m: Vector3::new(2.2, 0.0, 10.0 - 0.15),
            half_extents_m: Vector3::new(0.15, 0.25, 0.15),
            rotation: Rotation3::identity(),
        },
        reflectivity: 0.8,
        roughness: 0.5,
        velocity_ned_m_s: Vector3::zeros(),
        visible_s: None,
    };
    let with_rock = Scene {
        seabed: seabed(10.0),
        links: vec![],
        objects: vec![rock],
    };
    // Rays over the box top (z = 9.7, 0.5 m below the sonar at 2.05 m) reach the seabed at
    // 0.8 / 0.5 * 2.05 = 3.3 m horizontal: the seabed from the box to ~3.4 m slant is hidden.
    // The box spans bearings +-atan(0.25 / 2.05) = +-7 deg: beams ~34..94.
    for (name, img) in [
        ("noiseless", r.render_noiseless(&with_rock, &pose, 0.0)),
        (
            "noisy",
            r.render(&with_rock, &pose, 0.0, &mut ChaCha8Rng::seed_from_u64(4)),
        ),
    ] {
        let behind = mean_db(&img, 54..74, 2.6, 3.2);
        let beside = mean_db(&img, 0..12, 2.6, 3.2);
        assert!(
            behind + 25.0 < beside,
            "{name}: shadow {behind} vs beside {beside}"
        );
        let face = mean_db(&img, 54..74, 2.15, 2.3);
        let seabed_there = mean_db(&img, 0..12, 2.15, 2.3);
        assert!(
            face > seabed_there + 10.0,
            "{name}: rock face {face} vs seabed {seabed_there}"
        );
    }
    // A flat link across the beams (long axis east-west) 2.6 m ahead: its bars hide a strip
    // of seabed behind each of them.
    let d = 0.13;
    let link = link_at(
        Vector3::new(2.6, 0.0, 10.0 - d / 2.0),
        Rotation3::from_euler_angles(0.0, 0.0, std::f64::consts::FRAC_PI_2),
        d,
    );
    let with_link = Scene {
        seabed: seabed(10.0),
        links: vec![link],
        objects: vec![],
    };
    let img = r.render_noiseless(&with_link, &pose, 0.0);
    let empty = r.render_noiseless(
        &Scene {
            seabed: seabed(10.0),
            links: vec![],
            objects: vec![],
        },
        &pose,
        0.0,
    );
    // Far straight side at y = +0.225 - 0.065 (link frame) -> 2.6 + 0.16 m north; behind it
    // (bar height 0.13 m, grazing ~17 deg) the seabed is hidden for ~0.4 m.
    let behind = mean_db(&img, 56..72, 2.95, 3.1);
    let clear = mean_db(&empty, 56..72, 2.95, 3.1);
    assert!(
        behind + 25.0 < clear,
        "link shadow {behind} vs no link {clear}"
    );
    // Without anything, the same region is as bright as beside it.
    let behind = mean_db(&empty, 54..74, 2.6, 3.2);
    let beside = mean_db(&empty, 0..12, 2.6, 3.2);
    assert!(
        (behind - beside).abs() < 15.0,
        "empty: {behind} vs {beside}"
    );
}

fn chain_scene(n: usize) -> Scene {
    let d = 0.13;
    let links = (0..n)
        .map(|i| {
            let roll = if i % 2 == 0 {
                0.0
            } else {
                std::f64::consts::FRAC_PI_2
            };
            let lift = if i % 2 == 0 { 0.5 * d } else { 0.5 * 3.35 * d };
            let mut l = link_at(
                Vector3::new(1.0 + i as f64 * 4.0 * d, 0.0, 10.0 - lift),
                Rotation3::from_euler_angles(roll, 0.0, 0.0),
                d,
            );
            l.id = i;
            l
        })
        .collect();
    Scene {
        seabed: seabed(10.0),
        links,
        objects: vec![],
    }
}

#[test]
fn same_seed_same_bytes_other_seed_other_bytes() {
    let cfg = FlsConfig::default();
    let r = renderer(cfg.clone());
    let scene = chain_scene(8);
    let pose = sonar_pose(cfg.tilt_rad(), 9.0);
    let a = r.render(&scene, &pose, 1.0, &mut ChaCha8Rng::seed_from_u64(42));
    let b = r.render(&scene, &pose, 1.0, &mut ChaCha8Rng::seed_from_u64(42));
    let c = r.render(&scene, &pose, 1.0, &mut ChaCha8Rng::seed_from_u64(43));
    assert_eq!(a.samples, b.samples);
    assert_ne!(a.samples, c.samples);
    // A second renderer built from the same configuration gives the same bytes too.
    let r2 = renderer(cfg.clone());
    let d = r2.render(&scene, &pose, 1.0, &mut ChaCha8Rng::seed_from_u64(42));
    assert_eq!(a.samples, d.samples);
    assert_eq!(a.samples.len(), 128 * 500);
    // Consecutive frames from one stream differ (independent speckle).
    let mut rng = ChaCha8Rng::seed_from_u64(42);
    let f1 = r.render(&scene, &pose, 1.0, &mut rng);
    let f2 = r.render(&scene, &pose, 1.125, &mut rng);
    assert_ne!(f1.samples, f2.samples);
    // The noiseless image needs no RNG and is reproducible too.
    assert_eq!(
        r.render_noiseless(&scene, &pose, 0.0),
        r.render_noiseless(&scene, &pose, 0.0)
    );
}

#[test]
fn footprint_truth() {
    let cfg = FlsConfig::default();
    let pose = sonar_pose(cfg.tilt_rad(), 9.0);
    let mut scene = chain_scene(0);
    for (i, (r, brg, el)) in [
        (2.0, 0.0, 0.0),
        (3.0, 0.2, 0.05),
        (3.0, 0.3, 0.0),
        (0.8, 0.0, 0.0),
        (2.0, 0.0, 0.15),
    ]
    .into_iter()
    .enumerate()
    {
        let mut l = link_at(point_at(&pose, r, brg, el), Rotation3::identity(), 0.1);
        l.id = i;
        scene.links.push(l);
    }
    // 0: centre; 1: inside (11.5 deg, 2.9 deg el); 2: beyond the 15 deg edge; 3: too near; 4: above the aperture.
    assert_eq!(links_in_footprint(&scene, &pose, &cfg), vec![0, 1]);
    let r = renderer(cfg);
    assert_eq!(r.links_in_footprint(&scene, &pose), vec![0, 1]);
}

#[test]
fn header_carries_the_geometry_and_validates() {
    let r = renderer(FlsConfig::default());
    let scene = chain_scene(3);
    let img = r.render(
        &scene,
        &sonar_pose(0.26, 9.0),
        0.0,
        &mut ChaCha8Rng::seed_from_u64(1),
    );
    let h = img.header();
    assert_eq!(h.num_beams, 128);
    assert_eq!(h.num_samples, 500);
    assert_eq!(h.payload_len(), img.samples.len());
    assert!(h.validate_with_payload(img.samples.len()).is_ok());
    assert!(h.beam_bearing_rad[0] > 0.2 && h.beam_bearing_rad[127] < -0.2);
    assert_eq!(h.range_start_m, 1.0);
    assert_eq!(h.range_end_m, 3.5);
}

#[test]
fn moving_object_is_where_it_is_at_the_ping_time() {
    let cfg = FlsConfig::default();
    let r = renderer(cfg.clone());
    let pose = sonar_pose(0.0, 5.0);
    // A fish crossing from port to starboard at 2.5 m range, 1 m/s east.
    let fish = Object {
        kind: ObjectKind::Fish,
        shape: Shape::Sphere {
            center_ned_m: Vector3::new(2.5, -0.5, 5.0),
            radius_m: 0.05,
        },
        reflectivity: 0.6,
        roughness: 0.6,
        velocity_ned_m_s: Vector3::new(0.0, 1.0, 0.0),
        visible_s: None,
    };
    let scene = Scene {
        seabed: seabed(60.0),
        links: vec![],
        objects: vec![fish],
    };
    let peak_beam = |t: f64| {
        let img = r.render_noiseless(&scene, &pose, t);
        let mut best = (0u8, 0usize);
        for s in 0..img.num_samples {
            for b in 0..img.num_beams {
                if img.at(b, s) > best.0 {
                    best = (img.at(b, s), b);
                }
            }
        }
        best.1
    };
    let b0 = peak_beam(0.0);
    let b1 = peak_beam(0.5);
    let bearings = cfg.beam_bearing_rad();
    let centre = nearest_beam(&bearings, 0.0);
    assert!(
        b1.abs_diff(centre) <= 2,
        "fish at bearing 0 at t = 0.5 s: peak beam {b1}, expected {centre}"
    );
    assert!(b0 > 100, "port (y = -0.5) is on high beam indices: {b0}");
}

/// Speckle: on a homogeneous seabed the pixel spread in the u8 (log) domain is that of the
/// configured speckle (several dB), and it averages down over independent frames.
#[test]
fn speckle_spread_and_averaging() {
    let cfg = FlsConfig {
        range_start_m: 2.0,
        range_end_m: 3.5,
        ..FlsConfig::default()
    };
    let r = renderer(cfg.clone());
    let mut sb = seabed(10.0);
    sb.texture_amplitude = 0.0;
    let scene = Scene {
        seabed: sb,
        links: vec![],
        objects: vec![],
    };
    let pose = sonar_pose(cfg.tilt_rad(), 9.3);
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let frames: Vec<FlsImage> = (0..8)
        .map(|_| r.render(&scene, &pose, 0.0, &mut rng))
        .collect();
    let clean = r.render_noiseless(&scene, &pose, 0.0);
    // Residual (noisy - clean) over the central beams, in counts.
    let resid = |img: &FlsImage| -> Vec<f64> {
        let mut v = Vec::new();
        for s in 100..400 {
            for b in 30..98 {
                v.push(img.at(b, s) as f64 - clean.at(b, s) as f64);
            }
        }
        v
    };
    let std = |v: &[f64]| {
        let m = v.iter().sum::<f64>() / v.len() as f64;
        (v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / v.len() as f64).sqrt()
    };
    let s1 = std(&resid(&frames[0]));
    assert!(
        (8.0..20.0).contains(&s1),
        "single-frame speckle std {s1} counts"
    );
    // Average of 8 frames in the linear domain: the spread shrinks clearly.
    let avg: Vec<f64> = (0..frames[0].samples.len())
        .map(|i| {
            let lin: f64 = frames
                .iter()
                .map(|f| 10f64.powf(f.samples[i] as f64 * 80.0 / 255.0 / 10.0))
                .sum::<f64>()
                / 8.0;
            10.0 * lin.log10() * 255.0 / 80.0
        })
        .collect();
    let mut v = Vec::new();
    for s in 100..400 {
        for b in 30..98 {
            v.push(avg[s * 128 + b] - clean.at(b, s) as f64);
        }
    }
    let s8 = std(&v);
    assert!(s8 < 0.6 * s1, "8-frame average std {s8} vs single {s1}");
}

#[test]
fn any_thread_count_gives_the_same_bytes() {
    let cfg = FlsConfig::default();
    let mut scene = chain_scene(8);
    // A rock beside the chain: objects, links and open seabed in one frame.
    scene.objects.push(Object {
        kind: ObjectKind::Rock,
        shape: Shape::Box {
            center_ned_m: Vector3::new(2.5, 0.4, 9.85),
            half_extents_m: Vector3::new(0.15, 0.25, 0.15),
            rotation: Rotation3::from_euler_angles(0.0, 0.0, 0.3),
        },
        reflectivity: 0.8,
        roughness: 0.5,
        velocity_ned_m_s: Vector3::zeros(),
        visible_s: None,
    });
    let pose = sonar_pose(cfg.tilt_rad(), 9.0);
    let one = renderer(cfg.clone()).with_threads(1);
    let want = one.render(&scene, &pose, 1.0, &mut ChaCha8Rng::seed_from_u64(7));
    let want_clean = one.render_noiseless(&scene, &pose, 1.0);
    for threads in [2, 3, 5, 64] {
        let r = renderer(cfg.clone()).with_threads(threads);
        let got = r.render(&scene, &pose, 1.0, &mut ChaCha8Rng::seed_from_u64(7));
        assert_eq!(got.samples, want.samples, "{threads} threads");
        assert_eq!(r.render_noiseless(&scene, &pose, 1.0), want_clean);
    }
}
