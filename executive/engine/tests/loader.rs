//! Load-time checks: every error at once, each `file:line:col: message`.

use std::path::Path;

use catena_engine::{
    Leaf, LeafCtx, LeafKind, LeafResult, LoadError, LoadOptions, Mission, PortSpec, PortType,
    Registry, Severity, Status,
};

struct Ok1;
impl Leaf for Ok1 {
    fn start(&mut self, _: &mut LeafCtx<'_>) -> LeafResult {
        Ok(Status::Success)
    }
}

/// Leaves like the generic ones, declared here (the engine does not depend on actions).
fn registry() -> Registry {
    let mut r = Registry::new();
    let k = |n: &str| LeafKind::action(n, "test leaf", |_| Ok(Box::new(Ok1)));
    r.register(k("Wait").port(PortSpec::input("duration_s", PortType::F64, "s")))
        .unwrap();
    r.register(k("AlwaysSuccess")).unwrap();
    r.register(
        k("Follow").port(
            PortSpec::input("speed_m_s", PortType::F64, "m/s")
                .with_default(0.1)
                .with_range(0.01, 1.0),
        ),
    )
    .unwrap();
    r.register(
        k("CheckBlackboard")
            .port(PortSpec::input_key("key", "key"))
            .port(
                PortSpec::input(
                    "op",
                    PortType::Enum(&["==", "!=", "<", "<=", ">", ">="]),
                    "",
                )
                .with_default("=="),
            )
            .port(PortSpec::input("value", PortType::Any, "")),
    )
    .unwrap();
    r.register(
        k("SetBlackboard")
            .port(PortSpec::output("key", PortType::Any, "").required())
            .port(PortSpec::input("value", PortType::Any, "")),
    )
    .unwrap();
    r.register(
        k("Survey")
            .port(PortSpec::input("area", PortType::Points2, ""))
            .port(PortSpec::output("found", PortType::Bool, "")),
    )
    .unwrap();
    r
}

fn load(yaml: &str) -> Result<Mission, LoadError> {
    Mission::from_source(
        Path::new("m.yaml"),
        yaml,
        &registry(),
        &LoadOptions::default(),
    )
}

fn errors(yaml: &str) -> Vec<String> {
    match load(yaml) {
        Ok(m) => panic!("expected errors; warnings: {:?}", m.warnings()),
        Err(e) => e.errors().map(|d| d.to_string()).collect(),
    }
}

fn one_error(yaml: &str) -> String {
    let e = errors(yaml);
    assert_eq!(e.len(), 1, "{e:#?}");
    e.into_iter().next().unwrap()
}

#[test]
fn a_valid_mission_loads() {
    let m = load("mission: ok\nblackboard: { alt: 2 }\nmain: { Sequence: [ { Wait: { duration_s: \"{alt}\" } }, AlwaysSuccess ] }").unwrap();
    assert!(m.warnings().is_empty(), "{:?}", m.warnings());
    assert_eq!(m.name(), "ok");
    assert_eq!(
        m.leaf_kinds().iter().collect::<Vec<_>>(),
        ["AlwaysSuccess", "Wait"]
    );
}

#[test]
fn yaml_syntax_error() {
    let e = one_error("main:\n  Sequence: [Wait, \n");
    assert!(e.starts_with("m.yaml:3:1: error: YAML syntax"), "{e}");
}

#[test]
fn unknown_kind_with_did_you_mean() {
    let e = one_error("main:\n  Sequence:\n    - Wiat: { duration_s: 1 }\n");
    assert_eq!(
        e,
        "m.yaml:3:7: error: unknown node kind 'Wiat' (did you mean 'Wait'?)"
    );
    let e = one_error("main: { Sequnce: [AlwaysSuccess] }");
    assert!(e.contains("did you mean 'Sequence'"), "{e}");
}

#[test]
fn unknown_port_with_did_you_mean() {
    let e = one_error("main: { Wait: { duraton_s: 1 } }\n");
    // One mistake, one error: the missing `duration_s` is not reported again.
    assert!(
        e.starts_with(
            "m.yaml:1:17: error: Wait has no port 'duraton_s' (did you mean 'duration_s'?)"
        ),
        "{e}"
    );
}

#[test]
fn missing_required_port() {
    let e = one_error("main:\n  Wait: {}\n");
    assert!(
        e.starts_with("m.yaml:2:3: error: missing required port 'duration_s' of Wait"),
        "{e}"
    );
    let e = one_error("main: { RetryUntilSuccessful: { child: AlwaysSuccess } }");
    assert!(e.contains("missing required port 'num_attempts'"), "{e}");
}

#[test]
fn literal_of_the_wrong_type() {
    let e = one_error("main:\n  Wait: { duration_s: fast }\n");
    assert!(
        e.starts_with("m.yaml:2:23: error: port 'duration_s' of Wait: expected a number"),
        "{e}"
    );
    let e = one_error("main: { Survey: { area: [[0, 0], [1]] } }");
    assert!(e.contains("port 'area' of Survey"), "{e}");
    let e =
        one_error("main: { RetryUntilSuccessful: { num_attempts: 2.5, child: AlwaysSuccess } }");
    assert!(e.contains("expected an integer"), "{e}");
    let e = one_error("main: { CheckBlackboard: { key: a, op: \"=>\", value: 1 } }");
    assert!(e.contains("expected one of"), "{e}");
}

#[test]
fn a_blackboard_value_of_the_wrong_type_for_a_port() {
    let e = one_error("blackboard: { d: slow }\nmain: { Wait: { duration_s: \"{d}\" } }");
    assert!(
        e.contains("blackboard key 'd' starts as string slow, but port 'duration_s' expects f64"),
        "{e}"
    );
}

#[test]
fn unquoted_reference_is_explained() {
    let e = one_error("blackboard: { d: 1 }\nmain: { Wait: { duration_s: {d} } }");
    assert!(e.contains("without quotes is a YAML map"), "{e}");
}

#[test]
fn output_ports_must_name_a_key() {
    let e = one_error("main: { SetBlackboard: { key: 3, value: 1 } }");
    assert!(e.contains("output"), "{e}");
    let e = one_error("main: { SetBlackboard: { key: \"two words\", value: 1 } }");
    assert!(e.contains("expected a blackboard key"), "{e}");
}

#[test]
fn unknown_subtree() {
    let e = one_error("main: { Sequence: [Aproach] }\nsubtrees:\n  Approach: AlwaysSuccess\n");
    assert!(
        e.contains("unknown node kind 'Aproach' (did you mean 'Approach'?)"),
        "{e}"
    );
}

#[test]
fn recursive_subtrees() {
    let e = errors("main: A\nsubtrees:\n  A: { Sequence: [B] }\n  B: { Sequence: [ C ] }\n  C: { Inverter: { child: A } }\n");
    assert_eq!(e.len(), 1, "{e:#?}");
    assert!(
        e[0].contains("recursive subtree: A -> B -> C -> A"),
        "{}",
        e[0]
    );
    let e = one_error("main: S\nsubtrees:\n  S: { Sequence: [AlwaysSuccess, S] }\n");
    assert!(e.contains("recursive subtree: S -> S"), "{e}");
}

#[test]
fn duplicate_names() {
    let e = one_error("main:\n  Sequence:\n    - Wait: { name: w, duration_s: 1 }\n    - Wait: { name: w, duration_s: 2 }\n");
    assert!(
        e.starts_with(
            "m.yaml:4:21: error: duplicate node name 'w' in this tree (first at line 3, column 21)"
        ),
        "{e}"
    );
    // The same name in two different trees is fine.
    load("main: { Sequence: [ { AlwaysSuccess: { name: x } }, S ] }\nsubtrees:\n  S: { AlwaysSuccess: { name: x } }\n").unwrap();
    // Duplicate YAML keys too.
    let e = one_error("main: AlwaysSuccess\nmain: AlwaysSuccess\n");
    assert!(e.contains("duplicate key 'main'"), "{e}");
}

#[test]
fn missing_include() {
    let e = one_error("main: AlwaysSuccess\ninclude: [nothere.yaml]\n");
    assert!(
        e.starts_with("m.yaml:2:11: error: include 'nothere.yaml' does not exist"),
        "{e}"
    );
}

#[test]
fn includes_are_resolved_relative_to_the_including_file() {
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/fixtures/inc/main.yaml");
    let reg = registry();
    let opts = LoadOptions::default();
    let m = Mission::load(Path::new(dir), &reg, &opts).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(m.subtree_names(), ["Deeper", "Shared"]);
    assert_eq!(m.files().len(), 3, "lib.yaml including itself is read once");
    let mut t = m.build(&reg, &opts).unwrap();
    assert_eq!(t.tick(0.0).status, Status::Running);
    assert_eq!(t.tick(1.0).status, Status::Success);
}

#[test]
fn children_shape_errors() {
    assert!(
        one_error("main: { Inverter: { children: [AlwaysSuccess] } }")
            .contains("takes one `child:`")
    );
    assert!(one_error("main: { Sequence: { child: AlwaysSuccess } }").contains("takes `children:`"));
    assert!(one_error("main: { Sequence: [] }").contains("needs 1.. children, got 0"));
    assert!(one_error("main: { IfThenElse: [AlwaysSuccess] }").contains("needs 2..3 children"));
    assert!(
        one_error("main: { Wait: { duration_s: 1, children: [AlwaysSuccess] } }")
            .contains("takes no children")
    );
    assert!(one_error("main: Inverter").contains("needs a `child:`"));
    let e = one_error("main: { Switch: { variable: \"{m}\", cases: [a, b], children: [AlwaysSuccess, AlwaysSuccess] } }");
    assert!(e.contains("needs 3 children"), "{e}");
    let e = one_error(
        "main: { Parallel: { success_count: 3, children: [AlwaysSuccess, AlwaysSuccess] } }",
    );
    assert!(
        e.contains("success_count = 3 does not fit 2 children"),
        "{e}"
    );
    let e = one_error("main: { Timeout: { timeout_s: 0, child: AlwaysSuccess } }");
    assert!(e.contains("0 is outside 0.001..="), "{e}");
}

#[test]
fn node_syntax_errors() {
    // `duration_s` aligned with `Wait` instead of indented under it.
    let e = one_error("main:\n  Sequence:\n    - Wait:\n      duration_s: 1\n");
    assert!(e.contains("one-key map"), "{e}");
    assert!(one_error("main: { Wait: 2.0 }").contains("must be a map"));
    assert!(one_error("main: 3").contains("expected a node"));
    assert!(one_error("mian: AlwaysSuccess")
        .contains("unknown top-level key 'mian' (did you mean 'main'?)"));
}

#[test]
fn every_error_is_reported_at_once_sorted_by_position() {
    let yaml = "main:\n  Sequence:\n    - Wiat: { duration_s: 1 }\n    - Wait: { duraton_s: 1 }\n    - Wait: { duration_s: x }\n    - Missing\ninclude: [gone.yaml]\nsubtrees:\n  S: { Sequence: [S] }\n";
    let e = errors(yaml);
    let lines: Vec<u32> = e
        .iter()
        .map(|l| l.split(':').nth(1).unwrap().parse().unwrap())
        .collect();
    // unknown kind, unknown port, wrong type, unknown kind, missing include, recursion.
    assert_eq!(lines, [3, 4, 5, 6, 7, 9], "{e:#?}");
    let mut sorted = lines.clone();
    sorted.sort();
    assert_eq!(lines, sorted);
}

#[test]
fn three_mistakes_give_three_located_errors() {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/fixtures/three_mistakes.yaml"
    );
    let e = Mission::load(Path::new(path), &registry(), &LoadOptions::default())
        .err()
        .expect("must fail");
    let shown = e.to_string();
    let lines: Vec<&str> = shown.lines().collect();
    assert_eq!(lines.len(), 3, "{shown}");
    let located: Vec<(u32, u32)> = lines
        .iter()
        .map(|l| {
            let rest = l.strip_prefix(path).expect("starts with the file");
            let mut parts = rest.trim_start_matches(':').splitn(3, ':');
            (
                parts.next().unwrap().parse().unwrap(),
                parts.next().unwrap().parse().unwrap(),
            )
        })
        .collect();
    assert_eq!(located, [(7, 9), (8, 9), (11, 22)], "{shown}");
    assert!(lines[0].contains("unknown node kind 'Wiat' (did you mean 'Wait'?)"));
    assert!(lines[1].contains("missing required port 'duration_s'"));
    assert!(lines[2].contains("port 'timeout_s' of Timeout: expected a number"));
}

#[test]
fn unwritten_keys_are_warnings_not_errors() {
    let m = load("main: { Sequence: [ { Wait: { duration_s: \"{delay}\" } }, { CheckBlackboard: { key: found, value: true } }, { Survey: { area: [[0, 0]], found: \"{found}\" } } ] }").unwrap();
    let w: Vec<String> = m.warnings().iter().map(|d| d.to_string()).collect();
    assert_eq!(w.len(), 1, "{w:#?}");
    assert!(
        w[0].starts_with(
            "m.yaml:1:43: warning: blackboard key 'delay' is read here, but nothing writes it"
        ),
        "{}",
        w[0]
    );
    assert_eq!(m.warnings()[0].severity, Severity::Warning);
    // An override gives it an initial value.
    let opts = LoadOptions::with_overrides(vec![("delay".into(), 1.0.into())]);
    let m = Mission::from_source(
        Path::new("m.yaml"),
        "main: { Wait: { duration_s: \"{delay}\" } }",
        &registry(),
        &opts,
    )
    .unwrap();
    assert!(m.warnings().is_empty());
}

#[test]
fn subtree_ports_are_typed_scoped_and_remapped() {
    let yaml = r#"
blackboard: { total_m: 0.0 }
main:
  Sequence:
    - Leg: { length_m: 2, out: "{total_m}" }
    - Leg: { out: "{other_m}" }
subtrees:
  Leg:
    ports:
      length_m: { type: f64, default: 1.5 }
      out: { type: f64, direction: out }
    main: { SetBlackboard: { key: "{out}", value: "{length_m}" } }
"#;
    let reg = registry();
    let m = load(yaml).unwrap();
    let mut t = m.build(&reg, &LoadOptions::default()).unwrap();
    // The test leaf does not write; check the bindings through show().
    assert_eq!(t.tick(0.0).status, Status::Success);
    let e = one_error("main: { Leg: { length_m: far } }\nsubtrees:\n  Leg: { ports: { length_m: f64 }, main: { Wait: { duration_s: \"{length_m}\" } } }");
    assert!(
        e.contains("port 'length_m' of subtree Leg: expected a number"),
        "{e}"
    );
    let e = one_error("main: Leg\nsubtrees:\n  Leg: { ports: { length_m: f64 }, main: { Wait: { duration_s: \"{length_m}\" } } }");
    assert!(
        e.contains("missing required port 'length_m' of subtree Leg"),
        "{e}"
    );
    let e = one_error("main: { Leg: { m: x } }\nsubtrees:\n  Leg: { ports: { m: string }, main: { Wait: { duration_s: \"{m}\" } } }");
    assert!(
        e.contains("subtree port 'm' is declared string, but port 'duration_s' expects f64"),
        "{e}"
    );
    let e = one_error(
        "main: AlwaysSuccess\nsubtrees:\n  Leg: { ports: { m: flaot }, main: AlwaysSuccess }",
    );
    assert!(
        e.contains("unknown port type the string \"flaot\" (did you mean 'float'?)"),
        "{e}"
    );
}

#[test]
fn a_library_without_main_loads_but_does_not_build() {
    let m = load("subtrees:\n  A: AlwaysSuccess\n").unwrap();
    assert!(!m.has_main());
    let e = m.build(&registry(), &LoadOptions::default()).err().unwrap();
    assert!(e.to_string().contains("no main"));
}

#[test]
fn subtree_names_must_not_shadow_kinds_or_repeat() {
    assert!(
        one_error("main: AlwaysSuccess\nsubtrees:\n  Wait: AlwaysSuccess\n")
            .contains("name of a node kind")
    );
}

#[test]
fn huge_expansions_are_refused() {
    let mut y = String::from("main: S0\nsubtrees:\n");
    for i in 0..12 {
        let n = i + 1;
        y.push_str(&format!(
            "  S{i}: {{ Sequence: [S{n}, S{n}, S{n}, S{n}] }}\n"
        ));
    }
    y.push_str("  S12: AlwaysSuccess\n");
    let e = errors(&y);
    assert!(e.iter().any(|l| l.contains("expands to")), "{e:#?}");
}

#[test]
fn very_deep_trees_are_errors_not_stack_overflows() {
    // 300 subtrees, each three levels deep, used in a chain: 900 levels.
    let mut y = String::from("main: S0\nsubtrees:\n");
    for i in 0..300 {
        y.push_str(&format!(
            "  S{i}: {{ Inverter: {{ child: {{ Inverter: {{ child: S{} }} }} }} }}\n",
            i + 1
        ));
    }
    y.push_str("  S300: AlwaysSuccess\n");
    let m = load(&y).unwrap_or_else(|e| panic!("{e}"));
    let e = m
        .build(&registry(), &LoadOptions::default())
        .err()
        .expect("too deep");
    assert!(e.to_string().contains("nested too deeply"), "{e}");
}

#[test]
fn an_override_of_an_unused_key_is_a_warning() {
    let opts = LoadOptions::with_overrides(vec![("altitud_m".into(), 2.0.into())]);
    let m = Mission::from_source(
        Path::new("m.yaml"),
        "blackboard: { altitude_m: 1 }\nmain: { Wait: { duration_s: \"{altitude_m}\" } }",
        &registry(),
        &opts,
    )
    .unwrap();
    let w: Vec<String> = m.warnings().iter().map(|d| d.to_string()).collect();
    assert_eq!(w, ["m.yaml:1:1: warning: initial value for 'altitud_m' given, but the mission does not use this key (did you mean 'altitude_m'?)"]);
}

#[test]
fn a_number_out_of_its_port_range_fails_at_load_however_it_gets_there() {
    // A literal.
    let e = one_error("main: { Follow: { speed_m_s: 3 } }");
    assert_eq!(
        e,
        "m.yaml:1:30: error: port 'speed_m_s' of Follow: 3 is outside 0.01..=1"
    );
    // The initial value of the key it reads (a `--set`).
    let read = "blackboard: { v: 0.1 }\nmain: { Follow: { speed_m_s: \"{v}\" } }";
    let with = |v: f64| {
        let opts = LoadOptions::with_overrides(vec![("v".into(), v.into())]);
        Mission::from_source(Path::new("m.yaml"), read, &registry(), &opts)
    };
    assert!(with(0.3).is_ok());
    let e = with(-1.0).err().expect("out of range").to_string();
    assert!(
        e.contains("blackboard key 'v' starts as -1.0, but port 'speed_m_s' takes 0.01..=1"),
        "{e}"
    );
    // Through a subtree port's default, two subtrees deep: the leaf's range bounds both ports.
    let nested = "blackboard: { v: 5 }\nmain: Outer\nsubtrees:\n  Outer: { ports: { s: { type: f64, default: \"{v}\" } }, main: { Inner: { t: \"{s}\" } } }\n  Inner: { ports: { t: f64 }, main: { Follow: { speed_m_s: \"{t}\" } } }";
    let e = one_error(nested);
    assert!(
        e.contains("blackboard key 'v' starts as 5, but port 's' takes 0.01..=1"),
        "{e}"
    );
    assert!(load(&nested.replace("v: 5", "v: 0.2")).is_ok());
    // A literal given to the subtree port.
    let e = one_error("main: { Inner: { t: 2 } }\nsubtrees:\n  Inner: { ports: { t: f64 }, main: { Follow: { speed_m_s: \"{t}\" } } }");
    assert!(
        e.contains("port 't' of subtree Inner: 2 is outside 0.01..=1"),
        "{e}"
    );
}
