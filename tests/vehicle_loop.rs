//! The vehicle loop end to end: `catena run trees/goto-square.yaml` with the real simulator,
//! navigator and controller processes in lockstep (no chain work: perception and planner are
//! not started), judged against the simulator's ground truth (`truth.json`) and the run's
//! `report.json`.
//!
//! The mission: wait for navigation, fly a 6 m square at 0.9 m altitude (legs at 0.3, 0.3,
//! 0.1 and 0.3 m/s), look 45 deg left and right on the spot at the far corner, hold. A wrong
//! sign or frame between the simulator's sensors and thrusters, the navigator and the
//! controller, a navigator that gates the DVL out, or a badly tuned loop fails it.

mod common;

use std::path::{Path, PathBuf};
use std::process::Command;

use serde_json::Value;

/// Corners of the square, NED north/east m, in the order they are flown (the start is 0, 0).
const CORNERS: [[f64; 2]; 4] = [[6.0, 0.0], [6.0, 6.0], [0.0, 6.0], [0.0, 0.0]];
/// Requested speed of the leg ending at each corner, m/s (trees/goto-square.yaml).
const LEG_SPEED_M_S: [f64; 4] = [0.3, 0.3, 0.1, 0.3];
const ALTITUDE_M: f64 = 0.9;

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

#[derive(Debug, Clone, Copy)]
struct Sample {
    t_s: f64,
    p: [f64; 3],
    yaw_rad: f64,
    v: [f64; 3],
    altitude_m: f64,
}

fn num(v: &Value, what: &str) -> f64 {
    v.as_f64()
        .unwrap_or_else(|| panic!("truth.json: {what} is not a number: {v}"))
}

fn vec3(v: &Value, what: &str) -> [f64; 3] {
    let a = v
        .as_array()
        .unwrap_or_else(|| panic!("truth.json: {what} is not an array: {v}"));
    assert_eq!(a.len(), 3, "truth.json: {what}");
    [num(&a[0], what), num(&a[1], what), num(&a[2], what)]
}

fn trajectory(truth: &Value) -> Vec<Sample> {
    truth["trajectory"]
        .as_array()
        .expect("truth.json has a trajectory")
        .iter()
        .map(|s| Sample {
            t_s: num(&s["time_s"], "time_s"),
            p: vec3(&s["position_ned_m"], "position_ned_m"),
            yaw_rad: vec3(&s["orientation_rad"], "orientation_rad")[2],
            v: vec3(&s["velocity_body_m_s"], "velocity_body_m_s"),
            altitude_m: num(&s["altitude_m"], "altitude_m"),
        })
        .collect()
}

fn dist_xy(p: &[f64; 3], c: &[f64; 2]) -> f64 {
    (p[0] - c[0]).hypot(p[1] - c[1])
}

fn rms(x: impl Iterator<Item = f64>) -> f64 {
    let (s, n) = x.fold((0.0, 0usize), |(s, n), v| (s + v * v, n + 1));
    (s / n.max(1) as f64).sqrt()
}

fn unwrap_deg(samples: &[Sample]) -> Vec<f64> {
    let mut out: Vec<f64> = Vec::with_capacity(samples.len());
    for s in samples {
        let mut y = s.yaw_rad.to_degrees();
        if let Some(prev) = out.last() {
            while y - prev > 180.0 {
                y -= 360.0;
            }
            while y - prev < -180.0 {
                y += 360.0;
            }
        }
        out.push(y);
    }
    out
}

#[test]
fn the_vehicle_flies_a_square_in_the_real_loop() {
    let out = std::env::temp_dir().join(format!("catena-vehicle-loop-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    let output = Command::new(env!("CARGO_BIN_EXE_catena"))
        .current_dir(repo())
        .args([
            "run",
            "trees/goto-square.yaml",
            "--world",
            "harbor-horizontal",
        ])
        .arg("--out")
        .arg(&out)
        // The vehicle loop only: no FLS processing (keeps the test at a few seconds).
        .args(["--nodes", "sim,navigator,controller"])
        .env("RUST_LOG", "warn")
        .output()
        .expect("start catena");
    // A normal run prints nothing at WARN level (spurious navigator resets, controller
    // refusals, halts that do not stop the vehicle...).
    let stderr = common::assert_quiet_success(&output, "catena run");

    let read = |name: &str| -> Value {
        let path = out.join(name);
        let text = std::fs::read_to_string(&path)
            .unwrap_or_else(|e| panic!("{}: {e}\n{stderr}", path.display()));
        serde_json::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
    };
    let report = read("report.json");
    assert_eq!(report["outcome"], "success", "report: {report}");
    assert_eq!(report["world"], "harbor-horizontal");
    let truth = read("truth.json");
    let traj = trajectory(&truth);
    assert!(traj.len() > 100, "trajectory of {} samples", traj.len());

    // --- every corner reached, in order -------------------------------------------------------
    // The mission reaches each corner within 0.1 m of the navigation estimate; the estimate
    // drifts like dead reckoning (DVL bias, ~0.1-0.2 m over the run), hence the margin.
    let mut arrival = [0usize; 4];
    let mut from = 0usize;
    for (k, c) in CORNERS.iter().enumerate() {
        let i = (from..traj.len())
            .min_by(|&a, &b| {
                dist_xy(&traj[a].p, c)
                    .partial_cmp(&dist_xy(&traj[b].p, c))
                    .expect("finite")
            })
            .expect("samples left");
        // The first time it came that close (the vehicle may linger at a corner).
        let best = dist_xy(&traj[i].p, c);
        let first = (from..=i)
            .find(|&j| dist_xy(&traj[j].p, c) <= best + 0.02)
            .unwrap_or(i);
        eprintln!(
            "corner {k} {c:?}: closest {best:.3} m at t = {:.1} s",
            traj[first].t_s
        );
        assert!(best < 0.3, "corner {c:?} missed by {best:.3} m");
        arrival[k] = first;
        from = first;
    }

    // --- the legs: speed, straightness, altitude, no heave oscillation -----------------------
    let mut leg_heading_deg = [0.0; 4];
    for k in 0..4 {
        let start = if k == 0 { [0.0, 0.0] } else { CORNERS[k - 1] };
        let end = CORNERS[k];
        let first = if k == 0 { 0 } else { arrival[k - 1] };
        let leg = &traj[first..=arrival[k]];
        let len = (end[0] - start[0]).hypot(end[1] - start[1]);
        let t = [(end[0] - start[0]) / len, (end[1] - start[1]) / len];
        // Steady part: more than 1 m from both corners along the leg.
        let steady: Vec<&Sample> = leg
            .iter()
            .filter(|s| {
                let along = (s.p[0] - start[0]) * t[0] + (s.p[1] - start[1]) * t[1];
                along > 1.0 && along < len - 1.0
            })
            .collect();
        assert!(
            steady.len() > 20,
            "leg {k}: {} steady samples",
            steady.len()
        );
        let speed: Vec<f64> = steady.iter().map(|s| s.v[0].hypot(s.v[1])).collect();
        let mean_speed = speed.iter().sum::<f64>() / speed.len() as f64;
        // Straightness against the chord of the true steady track (the line itself is where
        // the navigation estimate puts it: it may sit a few cm off the nominal corners).
        let (a, b) = (steady[0].p, steady[steady.len() - 1].p);
        let chord = (b[0] - a[0]).hypot(b[1] - a[1]);
        let n = [-(b[1] - a[1]) / chord, (b[0] - a[0]) / chord];
        let cross: Vec<f64> = steady
            .iter()
            .map(|s| (s.p[0] - a[0]) * n[0] + (s.p[1] - a[1]) * n[1])
            .collect();
        let cross_max = cross.iter().fold(0.0f64, |m, c| m.max(c.abs()));
        let alt_min = steady.iter().map(|s| s.altitude_m).fold(f64::MAX, f64::min);
        let alt_max = steady.iter().map(|s| s.altitude_m).fold(f64::MIN, f64::max);
        let heave_rms = rms(steady.iter().map(|s| s.v[2]));
        let heave_max = steady.iter().fold(0.0f64, |m, s| m.max(s.v[2].abs()));
        leg_heading_deg[k] = (b[1] - a[1]).atan2(b[0] - a[0]).to_degrees();
        eprintln!(
            "leg {k} to {end:?}: speed {mean_speed:.3} m/s (asked {}), cross-track max \
             {cross_max:.3} m, altitude {alt_min:.3}..{alt_max:.3} m, heave rms {heave_rms:.4} \
             max {heave_max:.3} m/s",
            LEG_SPEED_M_S[k]
        );
        let asked = LEG_SPEED_M_S[k];
        assert!(
            (mean_speed - asked).abs() <= 0.05 * asked + 0.003,
            "leg {k}: mean speed {mean_speed:.3} m/s, asked {asked}"
        );
        assert!(cross_max < 0.05, "leg {k}: cross-track {cross_max:.3} m");
        // 0.9 m within 6 cm (the DVL altitude also sees the rocks the vehicle passes over).
        assert!(
            alt_min > ALTITUDE_M - 0.06 && alt_max < ALTITUDE_M + 0.06,
            "leg {k}: altitude {alt_min:.3}..{alt_max:.3} m"
        );
        assert!(
            heave_rms < 0.02 && heave_max < 0.06,
            "leg {k}: heave rms {heave_rms:.4} m/s, max {heave_max:.3} m/s (oscillation)"
        );
    }

    // --- the look-around at the far corner: 45 deg each way on the spot, no overshoot -------
    // At the corner the vehicle turns left, right, back, then (turn first) to the next leg.
    let c = CORNERS[1];
    let spot: Vec<Sample> = traj[arrival[1]..arrival[2]]
        .iter()
        .take_while(|s| dist_xy(&s.p, &c) < 0.5)
        .copied()
        .collect();
    assert!(spot.len() > 50, "only {} samples at the corner", spot.len());
    let yaw = unwrap_deg(&spot);
    // Heading when the turn began: the one of the leg just flown (within the 5 deg tolerance).
    let mut y0 = leg_heading_deg[1];
    while y0 - yaw[0] > 180.0 {
        y0 -= 360.0;
    }
    while y0 - yaw[0] < -180.0 {
        y0 += 360.0;
    }
    let rel: Vec<f64> = yaw.iter().map(|y| y - y0).collect();
    let i_lo = (0..rel.len())
        .min_by(|&a, &b| rel[a].partial_cmp(&rel[b]).expect("finite"))
        .expect("samples");
    let lo = rel[i_lo];
    // The right turn: from when it passes +30 deg after the left one until it is back
    // within 10 deg of the start heading (before the turn towards the next leg).
    let j = (i_lo..rel.len())
        .find(|&j| rel[j] > 30.0)
        .expect("a right turn after the left one");
    let k = (j..rel.len()).find(|&k| rel[k] < 10.0).unwrap_or(rel.len());
    let hi = rel[j..k].iter().copied().fold(f64::MIN, f64::max);
    // Position while looking around: from the start of the left turn until it is back.
    let i0 = (0..i_lo).find(|&i| rel[i] < -5.0).unwrap_or(i_lo);
    let drift = spot[i0..k].iter().fold(0.0f64, |m, s| {
        m.max((s.p[0] - spot[i0].p[0]).hypot(s.p[1] - spot[i0].p[1]))
    });
    eprintln!("turn: yaw {lo:+.1} .. {hi:+.1} deg around {y0:.1}, drift {drift:.3} m");
    assert!(
        lo < -38.0 && lo > -47.0,
        "left turn to {lo:.1} deg (asked -45, no overshoot)"
    );
    assert!(
        hi > 38.0 && hi < 47.0,
        "right turn to {hi:.1} deg (asked +45, no overshoot)"
    );
    assert!(drift < 0.1, "moved {drift:.3} m while turning on the spot");

    let _ = std::fs::remove_dir_all(&out);
}
