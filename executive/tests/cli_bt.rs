//! `catena validate | show | nodes | test` as a user runs them, and `catena run` refusing bad
//! node parameters.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

fn catena(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_catena"))
        .args(args)
        .current_dir(root())
        .env("RUST_LOG", "warn")
        .output()
        .expect("run catena")
}

fn text(b: &[u8]) -> String {
    String::from_utf8_lossy(b).into_owned()
}

#[test]
fn validate_reports_three_located_errors_and_fails() {
    let o = catena(&[
        "validate",
        "executive/engine/tests/fixtures/three_mistakes.yaml",
    ]);
    assert_eq!(o.status.code(), Some(1));
    let err = text(&o.stderr);
    let lines: Vec<&str> = err.lines().filter(|l| l.contains(": error: ")).collect();
    assert_eq!(lines.len(), 3, "{err}");
    for (l, at) in lines.iter().zip([
        "three_mistakes.yaml:7:9:",
        "three_mistakes.yaml:8:9:",
        "three_mistakes.yaml:11:22:",
    ]) {
        assert!(
            l.starts_with("executive/engine/tests/fixtures/") && l.contains(at),
            "{l}"
        );
    }
    assert!(text(&o.stdout).contains("3 errors"));
}

#[test]
fn validate_passes_on_the_shipped_trees() {
    let o = catena(&["validate", "trees"]);
    assert_eq!(
        o.status.code(),
        Some(0),
        "{}{}",
        text(&o.stdout),
        text(&o.stderr)
    );
    assert!(text(&o.stdout).contains("ok trees/demo.yaml"));
}

#[test]
fn test_passes_on_the_shipped_tests_and_fails_on_a_wrong_expectation() {
    let o = catena(&["test", "trees/tests"]);
    let out = text(&o.stdout);
    assert_eq!(o.status.code(), Some(0), "{out}");
    assert!(
        out.lines()
            .last()
            .is_some_and(|l| l.ends_with("passed, 0 failed")),
        "{out}"
    );

    let dir = std::env::temp_dir().join(format!("catena-cli-bt-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    let f = dir.join("wrong.test.yaml");
    std::fs::write(&f, "main: { Sequence: [A, B] }\nmocks: { A: [success], B: [running, success] }\nexpect: { status: success, ticks: 1 }\n").expect("write");
    let o = catena(&["test", f.to_str().expect("utf-8 path")]);
    let out = text(&o.stdout);
    assert_eq!(o.status.code(), Some(1), "{out}");
    assert!(
        out.contains("ticks: expected 1, finished on tick 2"),
        "{out}"
    );
    assert!(out.contains("0 passed, 1 failed"), "{out}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn nodes_json_lists_every_kind_with_typed_ports() {
    let o = catena(&["nodes", "--json"]);
    assert_eq!(o.status.code(), Some(0));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).expect("json");
    let kinds = v.as_array().expect("array");
    let wait = kinds.iter().find(|k| k["name"] == "Wait").expect("Wait");
    assert_eq!(wait["ports"][0]["name"], "duration_s");
    assert_eq!(wait["ports"][0]["type"], "f64");
    for k in [
        "Sequence",
        "ReactiveFallback",
        "Timeout",
        "Precondition",
        "CheckBlackboard",
        "AlwaysFailure",
    ] {
        assert!(kinds.iter().any(|x| x["name"] == k), "{k}");
    }
}

#[test]
fn show_prints_the_tree_and_graphviz() {
    let o = catena(&["show", "trees/demo.yaml"]);
    let out = text(&o.stdout);
    assert_eq!(o.status.code(), Some(0));
    assert!(
        out.contains("Sequence \"search-then-wait\"")
            && out.contains("└── Wait  { duration_s: \"{standoff_m}\" }"),
        "{out}"
    );
    let o = catena(&["show", "--dot", "trees/demo.yaml"]);
    let out = text(&o.stdout);
    assert!(
        out.starts_with("digraph \"demo\" {") && out.trim_end().ends_with('}'),
        "{out}"
    );
}

#[test]
fn run_refuses_a_misspelt_node_parameter_before_starting_anything() {
    let out = std::env::temp_dir().join(format!("catena-typo-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    let out_s = out.display().to_string();
    let node = "error: node '";
    let mission = "trees/horizontal.yaml:";
    for (set, says, names) in [
        ("navigator.landmark_stdx=0.1", node, "'landmark_stdx'"),
        ("sim.fls_drop=2", node, "fls_drop"),
        ("perception.det.grouping.imags=2", node, "imags"),
        ("planner.bandwith_m=0.3", node, "'bandwith_m'"),
        // Mission values: a misspelt key, a wrong type, a number out of its port's range.
        ("follow_sped_m_s=0.3", mission, "does not use this key (did you mean 'follow_speed_m_s'?)"),
        ("follow_speed_m_s=fast", mission, "blackboard key 'follow_speed_m_s' starts as string fast, but port 'speed_m_s' expects f64"),
        ("follow_speed_m_s=3", mission, "blackboard key 'follow_speed_m_s' starts as 3, but port 'speed_m_s' takes 0.01..=1"),
    ] {
        let o = catena(&[
            "run",
            "trees/horizontal.yaml",
            "--set",
            set,
            "--out",
            &out_s,
        ]);
        assert_eq!(o.status.code(), Some(1), "{set}");
        let err = text(&o.stderr);
        assert!(err.contains(says) && err.contains(names), "{set}: {err}");
        // Located once, not `error: trees/...: error: ...`.
        assert!(!err.contains("error: trees/"), "{set}: {err}");
        assert!(!out.exists(), "{set}: nothing written");
    }
}

#[test]
fn run_refuses_what_it_cannot_run_before_starting_anything() {
    let tmp = std::env::temp_dir().join(format!("catena-refuse-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&tmp);
    std::fs::create_dir_all(tmp.join("earlier")).unwrap();
    std::fs::write(tmp.join("earlier/report.json"), "{}").unwrap();
    std::fs::write(tmp.join("library.yaml"), "mission: lib\n").unwrap();
    let fresh = tmp.join("fresh").display().to_string();
    let earlier = tmp.join("earlier").display().to_string();
    let library = tmp.join("library.yaml").display().to_string();
    let square = "trees/goto-square.yaml";
    for (args, says) in [
        (vec![square, "--out", &earlier], "not empty"),
        (
            vec![
                square,
                "--set",
                "sim.world=tank-horizontal",
                "--out",
                &fresh,
            ],
            "from --world",
        ),
        (
            vec![square, "--nodes", "sim,navigatr", "--out", &fresh],
            "unknown node 'navigatr'",
        ),
        (
            vec![&library, "--out", &fresh],
            "library.yaml:1:1: error: no main: tree to run",
        ),
    ] {
        let mut a = vec!["run"];
        a.extend(args.iter().copied());
        let o = catena(&a);
        assert_eq!(o.status.code(), Some(1), "{a:?}");
        let err = text(&o.stderr);
        assert!(err.contains(says), "{a:?}: {err}");
        assert!(!tmp.join("fresh").exists(), "{a:?}: nothing written");
    }
    assert_eq!(
        std::fs::read_to_string(tmp.join("earlier/report.json")).unwrap(),
        "{}"
    );
    let _ = std::fs::remove_dir_all(&tmp);
}

#[test]
fn output_that_cannot_be_written_is_an_error_not_a_panic() {
    // A full disk: the error, exit 1.
    let full = std::fs::OpenOptions::new()
        .write(true)
        .open("/dev/full")
        .unwrap();
    let o = Command::new(env!("CARGO_BIN_EXE_catena"))
        .arg("nodes")
        .stdout(full)
        .output()
        .expect("run catena");
    assert_eq!(o.status.code(), Some(1));
    let err = text(&o.stderr);
    assert!(
        err.contains("writing to standard output") && !err.contains("panicked"),
        "{err}"
    );
    // A reader that went away: quiet, 141 like a process stopped by SIGPIPE.
    let (reader, writer) = std::io::pipe().unwrap();
    drop(reader);
    let o = Command::new(env!("CARGO_BIN_EXE_catena"))
        .args(["nodes", "--json"])
        .stdout(writer)
        .output()
        .expect("run catena");
    assert_eq!(o.status.code(), Some(141), "{}", text(&o.stderr));
    assert!(o.stderr.is_empty(), "{}", text(&o.stderr));
}

#[test]
fn a_device_or_a_binary_file_is_refused_with_its_place() {
    let tmp = std::env::temp_dir().join(format!("catena-bytes-{}", std::process::id()));
    std::fs::create_dir_all(&tmp).unwrap();
    let bin = tmp.join("latin1.yaml");
    std::fs::write(&bin, b"mission: x\nmain: AlwaysSuccess\n# caf\xe9\n").unwrap();
    let o = catena(&["validate", "/dev/zero"]);
    assert_eq!(o.status.code(), Some(1));
    assert!(
        text(&o.stderr).contains("not a regular file"),
        "{}",
        text(&o.stderr)
    );
    let o = catena(&["validate", &bin.display().to_string()]);
    assert_eq!(o.status.code(), Some(1));
    assert!(
        text(&o.stderr).contains("latin1.yaml:3:6: error: not UTF-8"),
        "{}",
        text(&o.stderr)
    );
    let o = catena(&["sim", "validate", "/dev/zero"]);
    assert_eq!(o.status.code(), Some(1));
    assert!(
        text(&o.stderr).contains("not a regular file"),
        "{}",
        text(&o.stderr)
    );
    let _ = std::fs::remove_dir_all(&tmp);
}

/// `validate` of `path`: exit code, stdout and stderr with `path` written as `M`.
fn validate_as_m(args: &[&str], path: &Path) -> (Option<i32>, String, String) {
    let p = path.display().to_string();
    let mut a = args.to_vec();
    a.push(&p);
    let o = catena(&a);
    (
        o.status.code(),
        text(&o.stdout).replace(&p, "M"),
        text(&o.stderr).replace(&p, "M"),
    )
}

#[test]
fn a_utf8_bom_is_dropped_everywhere_a_text_file_is_read() {
    let tmp = std::env::temp_dir().join(format!("catena-bom-{}", std::process::id()));
    std::fs::create_dir_all(&tmp).unwrap();
    let bom = |name: &str, text: &[u8]| {
        let plain = tmp.join(format!("plain-{name}"));
        let marked = tmp.join(format!("bom-{name}"));
        std::fs::write(&plain, text).unwrap();
        let mut b = b"\xEF\xBB\xBF".to_vec();
        b.extend_from_slice(text);
        std::fs::write(&marked, b).unwrap();
        (plain, marked)
    };
    // A mission with mistakes: the same errors at the same places, the same exit code.
    let three =
        std::fs::read(root().join("executive/engine/tests/fixtures/three_mistakes.yaml")).unwrap();
    let (plain, marked) = bom("three.yaml", &three);
    let want = validate_as_m(&["validate"], &plain);
    assert_eq!(want.0, Some(1));
    assert!(
        want.2.contains("M:7:9: error: unknown node kind 'Wiat'"),
        "{}",
        want.2
    );
    assert_eq!(validate_as_m(&["validate"], &marked), want);
    // A good mission whose first key is on line 1.
    let (plain, marked) = bom("ok.yaml", b"mission: bom\nmain: AlwaysSuccess\n");
    let want = validate_as_m(&["validate"], &plain);
    assert_eq!(want.0, Some(0), "{want:?}");
    assert_eq!(validate_as_m(&["validate"], &marked), want);
    // A tree test and a world file.
    let test = format!(
        "tree: {}\nmocks: {{ AlwaysSuccess: [failure] }}\nexpect: {{ status: failure }}\n",
        tmp.join("plain-ok.yaml").display()
    );
    let (plain, marked) = bom("t.test.yaml", test.as_bytes());
    let want = validate_as_m(&["test"], &plain);
    assert_eq!(want.0, Some(0), "{want:?}");
    assert_eq!(validate_as_m(&["test"], &marked), want);
    let world = std::fs::read(root().join("drivers/sim/worlds/tank-horizontal.yaml")).unwrap();
    let (plain, marked) = bom("world.yaml", &world);
    let want = validate_as_m(&["sim", "validate"], &plain);
    assert_eq!(want.0, Some(0), "{want:?}");
    assert_eq!(validate_as_m(&["sim", "validate"], &marked), want);
    let _ = std::fs::remove_dir_all(&tmp);
}

#[test]
fn a_nul_byte_in_a_text_file_is_refused_at_its_place() {
    let tmp = std::env::temp_dir().join(format!("catena-nul-{}", std::process::id()));
    std::fs::create_dir_all(&tmp).unwrap();
    let m = tmp.join("nul.yaml");
    std::fs::write(&m, b"mission: x\nmain: Always\0Success\n").unwrap();
    let (code, _, err) = validate_as_m(&["validate"], &m);
    assert_eq!(code, Some(1));
    assert!(err.contains("M:2:13: error: not text: a NUL byte"), "{err}");
    let t = tmp.join("nul.test.yaml");
    std::fs::write(&t, b"main: AlwaysSuccess\nexpect: { status: success }\n\0").unwrap();
    let (code, out, err) = validate_as_m(&["test"], &t);
    assert_eq!(code, Some(1));
    assert!(
        format!("{out}{err}").contains("M:3:1: error: not text: a NUL byte"),
        "{out}{err}"
    );
    let mut world = std::fs::read(root().join("drivers/sim/worlds/tank-horizontal.yaml")).unwrap();
    world.push(0);
    let w = tmp.join("world.yaml");
    std::fs::write(&w, &world).unwrap();
    let lines = world.iter().filter(|&&b| b == b'\n').count() + 1;
    let (code, _, err) = validate_as_m(&["sim", "validate"], &w);
    assert_eq!(code, Some(1));
    assert!(
        err.contains(&format!("line {lines}, column 1: not text: a NUL byte")),
        "{err}"
    );
    let _ = std::fs::remove_dir_all(&tmp);
}

#[test]
fn eval_detector_config_errors_are_located() {
    let tmp = std::env::temp_dir().join(format!("catena-detcfg-{}", std::process::id()));
    std::fs::create_dir_all(&tmp).unwrap();
    let cfg = tmp.join("det.yaml");
    let cfg_s = cfg.display().to_string();
    for (yaml, says) in [
        (
            "grouping:\n  imags: 3\n",
            ":2:3: error: detector config: grouping: unknown field `imags`",
        ),
        (
            "# tuned\ngrouping:\n  images: 0\n",
            ":3:11: error: invalid detector config: grouping.images: 0 is outside 1..=64",
        ),
    ] {
        std::fs::write(&cfg, yaml).unwrap();
        let o = catena(&[
            "eval",
            "detector",
            "--world",
            "tank-horizontal",
            "--config",
            &cfg_s,
        ]);
        assert_eq!(o.status.code(), Some(1));
        let err = text(&o.stderr);
        assert!(err.starts_with(&format!("{cfg_s}{says}")), "{err}");
        assert!(
            !err.contains("error: detector config: /"),
            "located once: {err}"
        );
    }
    let _ = std::fs::remove_dir_all(&tmp);
}

#[test]
fn a_failed_run_prints_no_detector_config_dump() {
    let tmp = std::env::temp_dir().join(format!("catena-faildump-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&tmp);
    std::fs::create_dir_all(&tmp).unwrap();
    let mission = tmp.join("fail.yaml");
    std::fs::write(&mission, "mission: fail-fast\nmain: AlwaysFailure\n").unwrap();
    let o = Command::new(env!("CARGO_BIN_EXE_catena"))
        .args([
            "run",
            &mission.display().to_string(),
            "--no-record",
            "--out",
        ])
        .arg(tmp.join("out"))
        .current_dir(root())
        .env("RUST_LOG", "info")
        .output()
        .expect("run catena");
    assert_eq!(o.status.code(), Some(1), "{}", text(&o.stderr));
    let out = text(&o.stdout);
    let err = text(&o.stderr);
    assert!(out.contains("outcome:  failure: always_failure"), "{out}");
    // stdout is the run's summary only; on stderr, perception says its config in one log line.
    for l in out.lines() {
        assert!(
            ["run:", "outcome:", "steps:", "log:"]
                .iter()
                .any(|p| l.starts_with(p)),
            "not summary: {l:?}\n{out}"
        );
    }
    assert!(
        err.contains("perception: detector config: link bar diameter"),
        "{err}"
    );
    for l in out.lines().chain(err.lines()) {
        assert!(
            !l.starts_with("link:") && !l.trim_start().starts_with("bar_diameter_m:"),
            "a YAML dump line: {l:?}\n{err}"
        );
    }
    let _ = std::fs::remove_dir_all(&tmp);
}
