//! World files: every shipped world validates and has the documented geometry; bad files get
//! every problem located.

use catena_sim::world::{builtin_names, World, WorldError};

#[test]
fn every_builtin_world_loads() {
    for name in builtin_names() {
        let w = World::builtin(name).unwrap_or_else(|e| panic!("{name}:\n{e}"));
        assert_eq!(w.name, name, "the file's name matches its builtin name");
        assert_eq!(w.source, format!("builtin:{name}"));
        // The vehicle starts in the water, above the seabed.
        let [x, y, z] = w.vehicle_start.position_ned_m;
        assert!(z >= 0.0 && z < w.seabed_z(x, y) - 0.5, "{name}");
    }
}

#[test]
fn shipped_worlds_reproduce_the_paper_setups() {
    let t = World::builtin("tank-horizontal").unwrap();
    let c = t.chain.as_ref().unwrap();
    assert_eq!(c.links.len(), 13);
    assert!(
        (c.spec.length_m() - 7.0).abs() < 0.1,
        "~7 m: {}",
        c.spec.length_m()
    );
    assert!(
        (c.spec.outer_width_m() - 0.4355).abs() < 1e-9,
        "links ~40 cm wide"
    );
    assert!(t.tank.is_some());
    assert_eq!(
        t.scene
            .objects
            .iter()
            .filter(|o| o.kind == catena_sim::scene::ObjectKind::Wall)
            .count(),
        4
    );

    let h = World::builtin("harbor-horizontal").unwrap();
    assert_eq!(h.water_depth_m, 15.0);
    let area = h.survey_area.unwrap();
    assert!(area.contains(0.5, 0.5), "the survey starts near the origin");
    assert!((area.max_ned_m[0] - area.min_ned_m[0] - 20.0).abs() < 1e-9);
    assert!((area.max_ned_m[1] - area.min_ned_m[1] - 12.0).abs() < 1e-9);
    for l in &h.scene.links {
        assert!(
            area.contains(l.center_ned_m.x, l.center_ned_m.y),
            "chain inside the area"
        );
    }
    let out = World::builtin("harbor-horizontal-outside").unwrap();
    let area = out.survey_area.unwrap();
    for l in &out.scene.links {
        assert!(
            !area.contains(l.center_ned_m.x, l.center_ned_m.y),
            "chain outside the area"
        );
    }
    let bend = World::builtin("harbor-horizontal-bend").unwrap();
    let first = bend.scene.links[0].rotation * nalgebra::Vector3::x();
    let last = bend.scene.links.last().unwrap().rotation * nalgebra::Vector3::x();
    let turn = first.dot(&last).acos().to_degrees();
    assert!(turn > 50.0 && turn < 90.0, "sharp bend: {turn} deg");

    let v = World::builtin("harbor-vertical").unwrap();
    let c = v.chain.as_ref().unwrap();
    let bottom = c.links.last().unwrap().center_ned_m.z + c.spec.outer_length_m() / 2.0;
    assert!(
        (v.water_depth_m - bottom - 2.0).abs() < 0.1,
        "ends ~2 m above the seabed"
    );
    assert!(World::builtin("tank-vertical-empty")
        .unwrap()
        .chain
        .is_none());
    assert!(World::builtin("tank-vertical-buoy")
        .unwrap()
        .chain
        .is_none());
    let cb = World::builtin("tank-vertical-chain-buoy").unwrap();
    assert!(cb.chain.is_some());
    assert!(cb
        .scene
        .objects
        .iter()
        .any(|o| o.kind == catena_sim::scene::ObjectKind::Buoy));
}

#[test]
fn resolve_takes_names_and_paths() {
    assert!(World::resolve("tank-horizontal").is_ok());
    let dir = std::env::temp_dir().join(format!("catena-sim-world-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let p = dir.join("mine.yaml");
    std::fs::write(
        &p,
        "name: mine\nwater: {depth_m: 8}\nvehicle: {position_ned_m: [0, 0, 6]}\n",
    )
    .unwrap();
    let w = World::resolve(p.to_str().unwrap()).unwrap();
    assert_eq!(w.name, "mine");
    assert!(w.chain.is_none());
    match World::resolve("no-such-world") {
        Err(WorldError::Unknown { name }) => assert_eq!(name, "no-such-world"),
        other => panic!("{other:?}"),
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

const BAD: &str = "\
name: bad
water:
  depth_m: -2
seabed:
  reflectivity: 1.5
chain:
  nominal_diameter_m: -0.1
  links: 13
  tilt_std_deg: 5
  colour: red
  seabed:
    path: {type: straight, start_ned_m: [0, 0], heading_deg: 0}
vehicle:
  position_ned_m: [0, 0]
sensors:
  fls: {tilt_deg: 95, range_start_m: 0.2, range_end_m: 25, samples: 5000, fps: 30}
";

#[test]
fn bad_world_reports_every_problem_located() {
    let err = World::from_yaml(BAD, "bad.yaml").unwrap_err();
    let lines = err.lines();
    let expect = [
        ("bad.yaml:3:", "0.5..11000 m"),
        ("bad.yaml:5:", "0..1"),
        ("bad.yaml:7:", "0.005..0.5 m"),
        ("bad.yaml:10:", "unknown key `colour`"),
        ("bad.yaml:14:", "list of 3 numbers"),
        ("bad.yaml:16:", "0..90 deg"),
        ("bad.yaml:16:", "0.5..20 m"),
        ("bad.yaml:16:", "200..4000"),
        ("bad.yaml:16:", "1..15"),
    ];
    for (loc, msg) in expect {
        assert!(
            lines.iter().any(|l| l.starts_with(loc) && l.contains(msg)),
            "missing {loc} .. {msg} in\n{}",
            lines.join("\n")
        );
    }
    // range_start 0.2 and range_end 25 are two separate problems
    assert!(lines.iter().filter(|l| l.contains("0.5..20 m")).count() >= 2);
    for l in &lines {
        let mut parts = l.splitn(4, ':');
        assert_eq!(parts.next(), Some("bad.yaml"));
        assert!(parts.next().unwrap().parse::<usize>().is_ok(), "{l}");
        assert!(parts.next().unwrap().parse::<usize>().is_ok(), "{l}");
    }
}

#[test]
fn syntax_errors_and_inconsistencies_are_located() {
    let e = World::from_yaml("name: x\nwater: [1, 2\n", "s.yaml").unwrap_err();
    assert!(e.lines()[0].starts_with("s.yaml:"), "{e}");
    assert!(e.to_string().contains("YAML syntax error"));

    let both = "name: x\nwater: {depth_m: 10}\nvehicle: {position_ned_m: [0, 0, 5]}\n\
                chain:\n  nominal_diameter_m: 0.1\n  links: 3\n  seabed: {path: {type: straight, start_ned_m: [0, 0], heading_deg: 0}}\n  hanging: {top_ned_m: [0, 0, 1]}\n";
    let e = World::from_yaml(both, "b.yaml").unwrap_err();
    assert!(
        e.to_string().contains("either `seabed` or `hanging`"),
        "{e}"
    );

    let deep = "name: x\nwater: {depth_m: 5}\nvehicle: {position_ned_m: [0, 0, 2]}\n\
                chain:\n  nominal_diameter_m: 0.13\n  links: 13\n  hanging: {top_ned_m: [3, 0, 1]}\n";
    let e = World::from_yaml(deep, "d.yaml").unwrap_err();
    assert!(e.to_string().contains("d.yaml:7:"), "{e}");
    assert!(
        e.to_string().contains("between the surface and the seabed"),
        "{e}"
    );

    let short = "name: x\nwater: {depth_m: 10}\nvehicle: {position_ned_m: [0, 0, 5]}\n\
                 chain:\n  nominal_diameter_m: 0.1\n  links: 30\n  seabed:\n    path: {type: polyline, points_ned_m: [[0, 0], [2, 0]]}\n";
    let e = World::from_yaml(short, "p.yaml").unwrap_err();
    assert!(e.to_string().contains("p.yaml:8:"), "{e}");
    assert!(e.to_string().contains("polyline is 2.00 m long"), "{e}");

    let window = "name: x\nwater: {depth_m: 10}\nvehicle: {position_ned_m: [0, 0, 5]}\n\
                  sensors:\n  fls: {range_start_m: 3, range_end_m: 2}\n";
    let e = World::from_yaml(window, "w.yaml").unwrap_err();
    assert!(
        e.to_string().contains("must be larger than range_start_m"),
        "{e}"
    );
    assert_eq!(
        e.to_string().matches("range_end_m").count(),
        1,
        "said once: {e}"
    );

    let e = World::from_yaml("", "e.yaml").unwrap_err();
    assert!(e.to_string().starts_with("e.yaml:1:1:"), "{e}");
}

#[test]
fn fls_noise_and_backscatter_sections_are_checked_and_located() {
    let base =
        "name: x\nwater: {depth_m: 10}\nvehicle: {position_ned_m: [0, 0, 5]}\nsensors:\n  fls:\n";
    let unknown = format!("{base}    noise:\n      speckle_looks: 2\n      bogus: 1\n");
    let e = World::from_yaml(&unknown, "n.yaml").unwrap_err();
    assert!(e.to_string().contains("n.yaml:8:"), "{e}");
    assert!(e.to_string().contains("bogus"), "{e}");
    let out_of_range = format!("{base}    noise:\n      speckle_looks: 1000\n");
    let e = World::from_yaml(&out_of_range, "r.yaml").unwrap_err();
    assert!(e.to_string().contains("r.yaml:7:"), "{e}");
    assert!(e.to_string().contains("speckle_looks"), "{e}");
    let ok = format!("{base}    noise:\n      speckle_looks: 4\n    beams: aris3000_64\n");
    let w = World::from_yaml(&ok, "ok.yaml").unwrap();
    assert_eq!(w.sensors.fls.noise.speckle_looks, 4.0);
    assert_eq!(w.sensors.fls.num_beams(), 64);
}

#[test]
fn navigation_sensor_models_are_settable_and_checked() {
    let base = "name: x\nwater: {depth_m: 10}\nvehicle: {position_ned_m: [0, 0, 5]}\nsensors:\n";
    let ok = format!(
        "{base}  dvl: {{velocity_noise_m_s: 0, bias_std_m_s: 0, min_altitude_m: 0.5, range_noise_m: 0}}\n  \
         ahrs: {{yaw_noise_rad: 0, yaw_drift_std_rad_s: 0, yaw_random_walk_rad_sqrt_s: 0, rate_noise_rad_s: 0.01}}\n"
    );
    let w = World::from_yaml(&ok, "ok.yaml").unwrap();
    assert_eq!(w.sensors.dvl.velocity_noise_m_s, 0.0);
    assert_eq!(w.sensors.dvl.min_altitude_m, 0.5);
    assert_eq!(w.sensors.dvl.range_noise_m, 0.0);
    assert_eq!(w.sensors.ahrs.yaw_random_walk_rad_sqrt_s, 0.0);
    assert_eq!(w.sensors.ahrs.rate_noise_rad_s, 0.01);
    let bad = format!("{base}  ahrs: {{yaw_random_walk_rad_sqrt_s: 1.0}}\n");
    let e = World::from_yaml(&bad, "a.yaml").unwrap_err().to_string();
    assert!(
        e.contains("a.yaml:5:") && e.contains("yaw_random_walk_rad_sqrt_s"),
        "{e}"
    );
}
