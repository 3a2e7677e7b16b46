//! `catena eval mission` end to end: a batch of real runs (trees/goto-square.yaml, the vehicle
//! loop only, a few seconds each), two at a time, against the same seed run alone.

use std::path::{Path, PathBuf};
use std::process::Command;

use serde_json::Value;

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

fn catena() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_catena"));
    c.current_dir(repo()).env("RUST_LOG", "warn");
    c
}

/// `catena eval mission trees/goto-square.yaml --seeds SEEDS` and `extra`.
fn eval_goto_square(seeds: &str, extra: &[&str]) -> Command {
    let mut c = catena();
    c.args([
        "eval",
        "mission",
        "trees/goto-square.yaml",
        "--seeds",
        seeds,
    ])
    .args(extra);
    c
}

fn read_json(path: &Path) -> Value {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// A report without its wall-clock figures.
fn without_wall_time(mut v: Value) -> Value {
    if let Some(o) = v.as_object_mut() {
        o.remove("wall_time_s");
        o.remove("speedup");
    }
    v
}

#[test]
fn a_batch_runs_every_seed_and_a_seed_gives_the_report_it_gives_alone() {
    let tmp = std::env::temp_dir().join(format!("catena-eval-mission-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&tmp);
    let batch = tmp.join("batch");
    let output = eval_goto_square(
        "1-2",
        &["--jobs", "2", "--nodes", "sim,navigator,controller"],
    )
    .arg("--out")
    .arg(&batch)
    .output()
    .expect("start catena");
    let stdout = String::from_utf8_lossy(&output.stdout);
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(output.status.success(), "{stdout}\n{stderr}");
    assert!(
        stdout.contains("2 runs: 2 success, 0 without a report"),
        "{stdout}"
    );

    let summary = read_json(&batch.join("summary.json"));
    let runs = summary["runs"].as_array().expect("runs");
    assert_eq!(runs.len(), 2, "{summary}");
    for (k, r) in runs.iter().enumerate() {
        assert_eq!(r["seed"], k as u64 + 1);
        assert_eq!(r["outcome"], "success", "{r}");
        assert!(r["sim_time_s"].as_f64().is_some_and(|t| t > 100.0), "{r}");
    }
    assert!(
        !batch.join("harbor-horizontal-s1/log.mcap").exists(),
        "a batch records no log unless --record"
    );

    // Seed 2 alone, one run at a time: the same report.
    let alone = tmp.join("alone");
    let output = catena()
        .args([
            "run",
            "trees/goto-square.yaml",
            "--seed",
            "2",
            "--no-record",
        ])
        .args(["--nodes", "sim,navigator,controller"])
        .arg("--out")
        .arg(&alone)
        .output()
        .expect("start catena");
    assert!(
        output.status.success(),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
    assert_eq!(
        without_wall_time(read_json(&batch.join("harbor-horizontal-s2/report.json"))),
        without_wall_time(read_json(&alone.join("report.json"))),
    );
    let _ = std::fs::remove_dir_all(&tmp);
}

#[test]
fn a_run_that_gives_no_report_stops_the_batch_with_its_error_and_exit_1() {
    let tmp = std::env::temp_dir().join(format!("catena-eval-bad-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&tmp);
    // A second clock owner among the processes: every check before the start passes, and
    // the run ends without a report once the processes are up.
    let output = eval_goto_square("1-3", &["--nodes", "sim,navigator,controller,clock"])
        .arg("--out")
        .arg(&tmp)
        .output()
        .expect("start catena");
    let stdout = String::from_utf8_lossy(&output.stdout);
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert_eq!(output.status.code(), Some(1), "{stdout}\n{stderr}");
    // The run's own error, and no further run.
    assert!(stdout.contains("process_lost:clock"), "{stdout}");
    assert!(stderr.contains("2 did not run"), "{stderr}");
    let summary = read_json(&tmp.join("summary.json"));
    assert_eq!(summary["runs"].as_array().map(Vec::len), Some(1));
    assert_eq!(summary["runs"][0]["outcome"], "no report");
    // The batch folder now holds a summary: a second batch into it is refused.
    let output = eval_goto_square("4", &[])
        .arg("--out")
        .arg(&tmp)
        .output()
        .expect("start catena");
    assert_eq!(output.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&output.stderr).contains("summary.json exists"));
    // What every run would refuse (here a --set no blackboard key takes) is refused before
    // the first, located, and nothing is written.
    let fresh = tmp.join("never");
    let output = eval_goto_square("1-3", &["--set", "no_such_key=1"])
        .arg("--out")
        .arg(&fresh)
        .output()
        .expect("start catena");
    assert_eq!(output.status.code(), Some(1));
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(stderr.contains("no_such_key"), "{stderr}");
    assert!(!fresh.exists(), "{} was created", fresh.display());
    // Bad arguments are refused before any run, with what is wrong.
    let output = eval_goto_square("3-1", &[]).output().expect("start catena");
    assert_eq!(output.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&output.stderr).contains("runs backwards"));
    let _ = std::fs::remove_dir_all(&tmp);
}
