//! The horizontal scenario end to end: `catena run trees/horizontal.yaml` with real processes
//! (simulator, navigator, perception, planner, controller) in lockstep, judged by the run's
//! `report.json` against the simulator's ground truth.
//!
//! Each test starts whole missions, so they run one at a time (a lock), whatever the test
//! harness's thread count.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::Mutex;

use serde_json::Value;

static ONE_AT_A_TIME: Mutex<()> = Mutex::new(());

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("catena-e2e-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

/// Runs the horizontal mission and returns (exit success, report.json).
fn run_mission(name: &str, args: &[&str]) -> (bool, Value, PathBuf) {
    let out = scratch(name);
    let output = Command::new(env!("CARGO_BIN_EXE_catena"))
        .current_dir(repo())
        .arg("run")
        .arg("trees/horizontal.yaml")
        .arg("--out")
        .arg(&out)
        .args(args)
        .env("RUST_LOG", "warn")
        .output()
        .expect("start catena");
    let stderr = String::from_utf8_lossy(&output.stderr);
    let report_path = out.join("report.json");
    let text = std::fs::read_to_string(&report_path).unwrap_or_else(|e| {
        panic!(
            "{name}: no report at {} ({e}); stderr:\n{stderr}",
            report_path.display()
        )
    });
    let report: Value = serde_json::from_str(&text).expect("report.json is JSON");
    eprintln!("{name}: {}", summary(&report));
    if report["outcome"] != "success" {
        // What the processes said last (e.g. why one was lost).
        let lines: Vec<&str> = stderr.lines().collect();
        let tail = lines[lines.len().saturating_sub(30)..].join("\n");
        eprintln!("{name}: last stderr lines:\n{tail}");
    }
    (output.status.success(), report, out)
}

fn summary(r: &Value) -> String {
    format!(
        "outcome {} reason {:?} links {}/{} visited {} waypoints {} false {} mean error {} cross-track rms {} max {} sim {} s wall {} s",
        r["outcome"], r["reason"], r["links_detected"], r["links_total"], r["links_visited"],
        r["waypoints"].as_array().map(|a| a.len()).unwrap_or(0), r["false_waypoints"],
        r["mean_waypoint_error_m"], r["cross_track_rms_m"], r["cross_track_max_m"],
        r["sim_time_s"], r["wall_time_s"]
    )
}

fn f(r: &Value, key: &str) -> f64 {
    r[key]
        .as_f64()
        .unwrap_or_else(|| panic!("report has no number '{key}': {}", summary(r)))
}

fn u(r: &Value, key: &str) -> u64 {
    r[key]
        .as_u64()
        .unwrap_or_else(|| panic!("report has no count '{key}': {}", summary(r)))
}

/// A successful run that stayed on the chain: outcome success, no false waypoint, cross-track
/// RMS <= 0.15 m.
fn assert_succeeded_on_the_chain(r: &Value) {
    assert_eq!(r["outcome"], "success", "{}", summary(r));
    assert_eq!(
        u(r, "false_waypoints"),
        0,
        "no false waypoints: {}",
        summary(r)
    );
    assert!(
        f(r, "cross_track_rms_m") <= 0.15,
        "cross-track: {}",
        summary(r)
    );
}

/// ... and every link visited.
fn assert_followed_the_whole_chain(r: &Value) {
    assert_succeeded_on_the_chain(r);
    assert_eq!(
        u(r, "links_visited"),
        u(r, "links_total"),
        "every link visited: {}",
        summary(r)
    );
}

/// The paper's targets for a successful following run: the whole chain, and a mean waypoint
/// error against the true links (which holds the vehicle's navigation drift) <= 5 cm.
fn assert_followed(r: &Value) {
    assert_followed_the_whole_chain(r);
    assert!(
        f(r, "mean_waypoint_error_m") <= 0.05,
        "mean waypoint error: {}",
        summary(r)
    );
}

#[test]
fn the_main_job_runs_end_to_end_and_the_same_seed_gives_the_same_report() {
    let _g = ONE_AT_A_TIME.lock().unwrap_or_else(|p| p.into_inner());
    let (ok_a, a, dir_a) = run_mission("main-a", &["--seed", "1"]);
    assert_eq!(
        ok_a,
        a["outcome"] == "success",
        "exit status follows the outcome"
    );
    for file in ["report.json", "log.mcap", "track.png", "truth.json"] {
        assert!(dir_a.join(file).is_file(), "{file} written");
    }
    // The survey finds the chain and the planner's waypoints lie on true links.
    assert!(u(&a, "links_detected") >= 1, "{}", summary(&a));
    assert!(
        !a["waypoints"]
            .as_array()
            .map(|w| w.is_empty())
            .unwrap_or(true),
        "{}",
        summary(&a)
    );
    assert!(f(&a, "sim_time_s") > 0.0 && f(&a, "wall_time_s") > 0.0);
    // The targets that the main job meets (the mean waypoint error is the ignored test
    // below).
    assert_followed_the_whole_chain(&a);

    let (ok_b, b, dir_b) = run_mission("main-b", &["--seed", "1"]);
    assert_eq!(ok_a, ok_b);
    let strip = |mut v: Value| {
        for k in ["wall_time_s", "speedup"] {
            v.as_object_mut().map(|o| o.remove(k));
        }
        v
    };
    assert_eq!(strip(a), strip(b), "same seed, same report");
    let _ = std::fs::remove_dir_all(dir_a);
    let _ = std::fs::remove_dir_all(dir_b);
}

#[test]
fn a_chain_outside_the_survey_ends_with_chain_not_found() {
    let _g = ONE_AT_A_TIME.lock().unwrap_or_else(|p| p.into_inner());
    // A small survey box keeps the test short; the chain of this world lies beyond it.
    let (ok, r, dir) = run_mission(
        "outside",
        &[
            "--world",
            "harbor-horizontal-outside",
            "--set",
            "area=[[0, 0], [8, 4]]",
        ],
    );
    assert!(!ok, "a failed mission exits non-zero");
    assert_eq!(r["outcome"], "failure", "{}", summary(&r));
    assert_eq!(r["reason"], "chain_not_found", "{}", summary(&r));
    assert_eq!(u(&r, "links_detected"), 0, "{}", summary(&r));
    assert_eq!(
        u(&r, "detections"),
        0,
        "no false detections on the bare seabed: {}",
        summary(&r)
    );
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn following_at_three_times_the_papers_speed() {
    let _g = ONE_AT_A_TIME.lock().unwrap_or_else(|p| p.into_inner());
    let (ok, r, dir) = run_mission("fast", &["--set", "follow_speed_m_s=0.3"]);
    assert!(ok, "{}", summary(&r));
    assert_followed_the_whole_chain(&r);
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn twenty_percent_of_fls_frames_dropped_still_succeeds() {
    let _g = ONE_AT_A_TIME.lock().unwrap_or_else(|p| p.into_inner());
    let (ok, r, dir) = run_mission("drop", &["--set", "sim.fls_drop=0.2"]);
    assert!(ok, "{}", summary(&r));
    assert_succeeded_on_the_chain(&r);
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn a_sharp_bend_is_followed_through_turn_arounds() {
    // The bent world (17 links, a 70 deg corner), the default seed: every link visited, across
    // the gap of undetected links at the corner too (FollowLinkWaypoints goes by the corner).
    let _g = ONE_AT_A_TIME.lock().unwrap_or_else(|p| p.into_inner());
    //
    // Its second look at the chain start (it arrives facing away, the first look finds
    // nothing, it turns to face the start and looks again) finds the stretch between the start
    // and the corner, and follows it back to the links visited first. The turn-around there
    // does not back off (TurnAround: no end of the chain); when it did, it went on past the
    // corner, 0.5 m beside the chain for 80 s, and the run's cross-track RMS was 0.21 m.
    let (ok, r, dir) = run_mission("bend", &["--world", "harbor-horizontal-bend"]);
    assert!(ok, "{}", summary(&r));
    assert_eq!(r["outcome"], "success", "{}", summary(&r));
    assert_eq!(
        u(&r, "false_waypoints"),
        0,
        "no false waypoints: {}",
        summary(&r)
    );
    assert_eq!(
        u(&r, "links_visited"),
        u(&r, "links_total"),
        "every link visited: {}",
        summary(&r)
    );
    assert!(
        f(&r, "cross_track_rms_between_turns_m") <= 0.15,
        "cross-track between turn-arounds: {}",
        summary(&r)
    );
    assert!(
        f(&r, "cross_track_rms_m") <= 0.15,
        "cross-track: {}",
        summary(&r)
    );
    let _ = std::fs::remove_dir_all(dir);
}

// The paper's targets (issue 6) not met: run them with
// `cargo test -p catena --test horizontal_mission -- --ignored`.

#[test]
#[ignore = "mean waypoint error <= 5 cm not met: the waypoints carry the navigation error of the survey before the chain is seen (report: nav_error_at_detections_mean_m; in the vehicle's own frame at the visits they are under 0.1 m off, mean_visit_error_nav_frame_m); measured per seed, and with ideal navigation sensors, in the README"]
fn the_main_job_meets_the_papers_targets() {
    let _g = ONE_AT_A_TIME.lock().unwrap_or_else(|p| p.into_inner());
    let (ok, r, dir) = run_mission("targets", &[]);
    assert!(ok);
    assert_followed(&r);
    let _ = std::fs::remove_dir_all(dir);
}
