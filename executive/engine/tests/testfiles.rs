//! The `*.test.yaml` runner: format, expectations, and what a failure prints.

use std::path::Path;

use catena_engine::testfile::run_test_source;
use catena_engine::{Registry, Status};

fn run(text: &str) -> catena_engine::testfile::TestOutcome {
    run_test_source(Path::new("t.test.yaml"), text, &Registry::new())
}

#[test]
fn the_issue_format_passes() {
    let o = run(r#"
main:
  Sequence:
    - RetryUntilSuccessful:
        num_attempts: 3
        child: { CheckBlackboard: { key: "{altitude_m}", op: ">", value: 1.0 } }
    - Finder: { found: "{found}" }
blackboard: { altitude_m: 0.5 }
tick_s: 0.1
ticks: 50
mocks:
  CheckBlackboard: [running, running, success]
  Finder: { statuses: [running, success], outputs: { found: true } }
expect:
  status: success
  ticks: 4
  trace: [running, running, running, success]
  ticked: { CheckBlackboard: 3, Finder: 2 }
  halted: { Finder: 0 }
  blackboard: { found: true, altitude_m: 0.5 }
"#);
    assert!(o.passed(), "{}", o.report());
    assert!(
        o.report()
            .starts_with("PASS t.test.yaml (success on tick 4)"),
        "{}",
        o.report()
    );
}

#[test]
fn a_failed_expectation_says_what_differed() {
    let o = run(r#"
main: { Sequence: [A, B] }
mocks: { A: [success], B: { statuses: [running, failure], reason: chain_not_found } }
expect:
  status: success
  reason: timeout
  ticks: 3
  trace: [running, success]
  ticked: { A: 2, B: 2, Nobody: 1 }
  halted: { B: 1 }
  blackboard: { x: 1 }
"#);
    assert!(!o.passed());
    let r = o.report();
    for want in [
        "FAIL t.test.yaml (failure on tick 2)",
        "status: expected success, got failure (chain_not_found: mocked failure (at Sequence/B))",
        "reason: expected code timeout, got chain_not_found",
        "ticks: expected 3, finished on tick 2",
        "trace: expected [running, success] (2 ticks), got [running, failure] (2 ticks); first difference at tick 2",
        "ticked A: expected 2, got 1 (by kind)",
        "ticked Nobody: expected 1, but no node has this name or kind",
        "halted B: expected 1, got 0 (by kind)",
        "blackboard x: expected 1, but the key has no value",
    ] {
        assert!(r.contains(want), "missing {want:?} in\n{r}");
    }
    assert!(!r.contains("ticked B"), "B's count matched:\n{r}");
}

#[test]
fn status_at_the_tick_limit() {
    let o = run("main: A\nticks: 5\nmocks: { A: [running] }\nexpect: { status: running, ticks: 5, trace: [running, running, running, running, running] }\n");
    assert!(o.passed(), "{}", o.report());
    assert_eq!(o.finished_at, None);
    assert_eq!(o.status, Status::Running);
}

#[test]
fn the_script_continues_across_restarts() {
    // The root finishes on tick 1 and would restart, but the run stops there: use a Repeat.
    let o = run("main: { Repeat: { num_cycles: 3, child: A } }\nmocks: { A: [success, failure, success] }\nexpect: { status: failure, ticks: 2, ticked: { A: 2 } }\n");
    assert!(o.passed(), "{}", o.report());
}

#[test]
fn mocks_by_name_and_the_set_schedule() {
    let o = run(r#"
blackboard: { go: false }
main:
  Sequence:
    - WaitFor: { name: gate }
    - Precondition: { if: "{go}", else: running, child: Work }
set: { 3: { go: true } }
mocks:
  gate: [success]
  Work: [success]
expect: { status: success, ticks: 3, ticked: { gate: 1, Work: 1 } }
"#);
    assert!(o.passed(), "{}", o.report());
}

#[test]
fn reason_can_check_message_and_node() {
    let o = run("main: { Sequence: { name: m, children: [ { AlwaysNo: { name: no } } ] } }\nmocks: { no: { statuses: [failure], reason: { code: nope, message: \"it said no\" } } }\nexpect: { reason: { code: nope, message: \"said no\", node: m/no } }\n");
    assert!(o.passed(), "{}", o.report());
    let o = run("main: { Sequence: { name: m, children: [ { AlwaysNo: { name: no } } ] } }\nmocks: { no: { statuses: [failure], reason: nope } }\nexpect: { reason: { node: elsewhere } }\n");
    assert!(
        o.report()
            .contains("reason: expected node elsewhere, got m/no"),
        "{}",
        o.report()
    );
}

#[test]
fn errors_in_the_test_file_are_located_and_all_reported() {
    let o = run(r#"
main: { Sequence: [A] }
tick_s: -1
mocks:
  A: [runing]
  Ghost: [success]
expect:
  staus: success
  ticks: many
"#);
    let r = o.report();
    assert!(r.starts_with("FAIL t.test.yaml: could not run"), "{r}");
    for want in [
        "t.test.yaml:3:9: error: tick_s must be a positive number",
        "t.test.yaml:5:7: error: expected a status (running, success, failure, skipped), got the string \"runing\" (did you mean 'running'?)",
        "t.test.yaml:8:3: error: unknown expect key 'staus' (did you mean 'status'?)",
        "t.test.yaml:9:10: error: ticks must be a non-negative integer",
    ] {
        assert!(r.contains(want), "missing {want:?} in\n{r}");
    }
}

#[test]
fn a_mock_that_replaces_nothing_is_a_located_error() {
    // A mock for a node the tree does not have: refused at the mock, with a did-you-mean.
    let o = run("main: { Sequence: [A, { Finder: { name: find-it } }] }\nmocks: { A: [success], Ghost: [success], Findr: [success], find-itt: [success], find-it: [success] }\nexpect: { status: success, halted: { Ghost: 0 } }\n");
    assert!(!o.passed(), "{}", o.report());
    let r = o.report();
    assert!(r.starts_with("FAIL t.test.yaml: could not run"), "{r}");
    for want in [
        "t.test.yaml:2:24: error: mock 'Ghost' replaces nothing: no leaf or subtree use of the tree has this name or kind\n",
        "t.test.yaml:2:42: error: mock 'Findr' replaces nothing: no leaf or subtree use of the tree has this name or kind (did you mean 'Finder'?)",
        "t.test.yaml:2:60: error: mock 'find-itt' replaces nothing: no leaf or subtree use of the tree has this name or kind (did you mean 'find-it'?)",
    ] {
        assert!(r.contains(want), "missing {want:?} in\n{r}");
    }
    // A zero count for a node the tree does not have is still fine; a non-zero one is not.
    let o =
        run("main: { Sequence: [A] }\nmocks: { A: [success] }\nexpect: { halted: { Ghost: 0 } }\n");
    assert!(o.passed(), "{}", o.report());
    let o =
        run("main: { Sequence: [A] }\nmocks: { A: [success] }\nexpect: { ticked: { Ghost: 1 } }\n");
    assert!(
        o.report()
            .contains("ticked Ghost: expected 1, but no node has this name or kind"),
        "{}",
        o.report()
    );
}

#[test]
fn a_mock_output_must_be_a_port_of_the_node_or_a_key_the_tree_uses() {
    let mut reg = Registry::new();
    reg.register(
        catena_engine::LeafKind::action("Finder", "", |_| Err("not in tests".into()))
            .port(catena_engine::PortSpec::output(
                "found",
                catena_engine::PortType::Bool,
                "",
            ))
            .port(catena_engine::PortSpec::input(
                "range_m",
                catena_engine::PortType::F64,
                "",
            )),
    )
    .unwrap();
    let test = |outputs: &str| {
        run_test_source(
            Path::new("t.test.yaml"),
            &format!("main: {{ Sequence: [ {{ Finder: {{ found: \"{{chain}}\" }} }}, {{ CheckBlackboard: {{ key: seen, value: \"{{seen}}\" }} }} ] }}\nmocks:\n  CheckBlackboard: [success]\n  Finder: {{ outputs: {outputs} }}\nexpect: {{ status: success, blackboard: {{ chain: true }} }}\n"),
            &reg,
        )
    };
    // A declared port, a blackboard key the tree uses.
    let o = test("{ found: true, seen: true }");
    assert!(o.passed(), "{}", o.report());
    // A misspelt port: no port, no key: refused with its place and the closest name.
    let o = test("{ fuond: true, chian: true }");
    let r = o.report();
    assert!(r.starts_with("FAIL t.test.yaml: could not run"), "{r}");
    for want in [
        "t.test.yaml:4:24: error: mock 'Finder': output 'fuond' is no port of the node it replaces (its ports: found, range_m) and no blackboard key the tree uses (did you mean 'found'?)",
        "t.test.yaml:4:37: error: mock 'Finder': output 'chian' is no port of the node it replaces (its ports: found, range_m) and no blackboard key the tree uses (did you mean 'chain'?)",
    ] {
        assert!(r.contains(want), "missing {want:?} in\n{r}");
    }
    // An unregistered mocked kind: its given parameters are its ports.
    let o = run("main: { Finder: { found: \"{chain}\" } }\nmocks: { Finder: { outputs: { fond: true } } }\nexpect: { status: success }\n");
    assert!(
        o.report().contains("t.test.yaml:2:31: error: mock 'Finder': output 'fond' is no port of the node it replaces (its ports: found) and no blackboard key the tree uses (did you mean 'found'?)"),
        "{}",
        o.report()
    );
}

#[test]
fn tree_and_inline_main_are_exclusive_and_one_is_needed() {
    assert!(run("tree: x.yaml\nmain: A\n").report().contains("not both"));
    assert!(run("expect: { status: success }\n")
        .report()
        .contains("no tree"));
    let o = run("tree: does_not_exist.yaml\nexpect: { status: success }\n");
    assert!(
        o.report()
            .contains("does_not_exist.yaml:1:1: error: cannot read"),
        "{}",
        o.report()
    );
}

#[test]
fn controls_cannot_be_mocked_and_tree_errors_are_reported() {
    let o = run("main: { Sequence: [ { Wiat: {} } ] }\nmocks: { Wait: [success] }\nexpect: { status: success }\n");
    assert!(
        o.report()
            .contains("unknown node kind 'Wiat' (did you mean 'Wait'?)"),
        "{}",
        o.report()
    );
}

#[test]
fn shipped_test_files_pass_with_mocks_only_when_they_need_no_registry() {
    // The inline semantics tests under trees/tests/semantics use only mocks and builtins,
    // except AlwaysFailure/CheckBlackboard which come from the actions crate: run those
    // that need nothing else.
    let dir = Path::new(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../trees/tests/semantics"
    ));
    let mut ran = 0;
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        let text = std::fs::read_to_string(&p).unwrap();
        if text.contains("AlwaysFailure") || text.contains("CheckBlackboard") {
            continue;
        }
        let o = catena_engine::testfile::run_test_file(&p, &Registry::new());
        assert!(o.passed(), "{}", o.report());
        ran += 1;
    }
    assert!(ran >= 4);
}

#[test]
fn a_mocked_leaf_needs_no_inputs() {
    let mut reg = Registry::new();
    reg.register(
        catena_engine::LeafKind::action("Wait", "", |_| Err("not in tests".into())).port(
            catena_engine::PortSpec::input("duration_s", catena_engine::PortType::F64, ""),
        ),
    )
    .unwrap();
    let o = run_test_source(
        Path::new("t.test.yaml"),
        "main: { Sequence: [Wait, { Wait: { duration_s: 1 } }] }\nmocks: { Wait: [running, success] }\nexpect: { status: success, ticks: 3, ticked: { Wait: 4 } }\n",
        &reg,
    );
    assert!(o.passed(), "{}", o.report());
    let o = run_test_source(
        Path::new("t.test.yaml"),
        "main: { Wait: { duration_s: soon } }\nmocks: { Wait: [success] }\nexpect: { status: success }\n",
        &reg,
    );
    assert!(
        o.report().contains("expected a number"),
        "given ports are still checked: {}",
        o.report()
    );
}

#[test]
fn a_test_that_checks_nothing_is_refused() {
    let o = run("main: AlwaysSuccess\n");
    assert!(!o.passed());
    assert!(o.report().contains("nothing to check"), "{}", o.report());
    let o = run("main: AlwaysSuccess\nexpect: {}\n");
    assert!(o.report().contains("nothing to check"), "{}", o.report());
}
