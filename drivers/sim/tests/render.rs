//! `catena sim render` pictures: deterministic bytes, frames that differ, valid PNGs, and an
//! FLS view in which the links are where the ground truth says.

use catena_sim::viz;
use catena_sim::world::World;

#[test]
fn same_seed_same_bytes_other_seed_other_bytes() {
    let w = World::builtin("tank-horizontal").unwrap();
    let a = viz::render_files(&w, 2, 7).unwrap();
    let b = viz::render_files(&w, 2, 7).unwrap();
    assert_eq!(a, b);
    assert_eq!(a.len(), 9, "4 pictures per frame + frames.json");
    let c = viz::render_files(&w, 2, 8).unwrap();
    let fan = |v: &[(String, Vec<u8>)]| {
        v.iter()
            .find(|f| f.0 == "frame-000-fan.png")
            .unwrap()
            .1
            .clone()
    };
    assert_ne!(fan(&a), fan(&c), "the noise follows the seed");
    // the vehicle moves: the two frames differ
    let f1 = &a.iter().find(|f| f.0 == "frame-001-fan.png").unwrap().1;
    assert_ne!(&fan(&a), f1);
    for (name, bytes) in &a {
        if name.ends_with(".png") {
            assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n", "{name}");
        }
    }
}

#[test]
fn cartesian_fan_has_the_paper_size() {
    // 1-3.5 m window, ~30 deg: at 5 mm/px about 350 x 497 px (paper sec. 4.2.1)
    let w = World::builtin("tank-horizontal").unwrap();
    let mut sim = catena_sim::Simulator::new(w, Default::default()).unwrap();
    let (_, img) = sim.render_fls_now().unwrap();
    let fan = viz::fan_image(&img, 0.005);
    assert!((340..=380).contains(&fan.width), "{}", fan.width);
    assert!((490..=520).contains(&fan.height), "{}", fan.height);
    let polar = viz::polar_image(&img, 1);
    assert_eq!((polar.width, polar.height), (128, 500));
}

#[test]
fn render_poses_sweep_the_chain_at_constant_altitude() {
    let w = World::builtin("harbor-horizontal").unwrap();
    let poses = viz::render_poses(&w, 5);
    let alt = |p: &catena_sim::vehicle::VehicleState| {
        w.seabed_z(p.position_ned_m[0], p.position_ned_m[1]) - p.position_ned_m[2]
    };
    for p in &poses {
        assert!((alt(p) - alt(&poses[0])).abs() < 1e-9);
        assert!(
            (p.orientation_rad[2] - 70f64.to_radians()).abs() < 0.1,
            "facing along the chain"
        );
    }
    let d = |a: &[f64; 3], b: &[f64; 3]| ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt();
    assert!(d(&poses[0].position_ned_m, &poses[4].position_ned_m) > 6.0);
    // the vertical world: the vehicle goes down the chain
    let v = World::builtin("harbor-vertical").unwrap();
    let p = viz::render_poses(&v, 3);
    assert!(p[2].position_ned_m[2] > p[0].position_ned_m[2] + 3.0);
}

#[test]
fn a_world_without_fls_cannot_be_rendered() {
    let text = "name: x\nwater: {depth_m: 10}\nvehicle: {position_ned_m: [0, 0, 5]}\nsensors: {fls: {enabled: false}}\n";
    let w = World::from_yaml(text, "x.yaml").unwrap();
    assert!(viz::render_files(&w, 1, 1).is_err());
}
