//! The features beyond BehaviorTree.CPP: injected clock, multi-tick halting, failure reasons,
//! status-transition events.

mod common;
use std::cell::RefCell;
use std::rc::Rc;

use catena_engine::{Clock, Halt, ManualClock, NodeState};
use common::*;

// --- Injected clock ------------------------------------------------------------------

#[test]
fn timing_nodes_follow_the_given_clock_not_the_wall_clock() {
    // An hour-long delay and timeout run in a few microseconds of wall time.
    let mut f = Fixture::new(
        "main: { Timeout: { timeout_s: 7200.0, child: { Delay: { delay_s: 3600.0, child: A } } } }",
        &[("A", m(&[S]))],
    );
    let clock = ManualClock::new(100.0);
    let wall = std::time::Instant::now();
    assert_eq!(f.tree.tick_with(&clock).status, R);
    clock.advance(3599.0);
    assert_eq!(f.tree.tick_with(&clock).status, R);
    clock.advance(1.0);
    assert_eq!(f.tree.tick_with(&clock).status, S);
    assert!(wall.elapsed().as_secs_f64() < 1.0);
}

#[test]
fn the_same_clock_gives_the_same_run() {
    let run = || {
        let mut f = Fixture::new(
            "main: { Sequence: [ { Delay: { delay_s: 0.25, child: A } }, { Timeout: { timeout_s: 0.5, child: B } } ] }",
            &[("A", m(&[S])), ("B", m(&[R]))],
        );
        (0..20)
            .map(|k| f.tree.tick(k as f64 * 0.05).status)
            .collect::<Vec<_>>()
    };
    let a = run();
    assert_eq!(a, run());
    // Delay ends at t = 0.25 (tick 6), the timeout started then ends at t = 0.75 (tick 16).
    assert_eq!(a.iter().position(|s| *s == F), Some(15));
}

#[test]
fn a_closure_is_a_clock() {
    let t = RefCell::new(0.0);
    let clock = || *t.borrow();
    let mut f = Fixture::new(
        "main: { Delay: { delay_s: 1.0, child: A } }",
        &[("A", m(&[S]))],
    );
    assert_eq!(f.tree.tick_with(&clock).status, R);
    *t.borrow_mut() = 1.0;
    assert_eq!(clock.now_s(), 1.0);
    assert_eq!(f.tree.tick_with(&clock).status, S);
}

#[test]
fn a_non_finite_time_is_refused() {
    let mut f = Fixture::new("main: A", &[("A", m(&[R]))]);
    let r = f.tree.tick(f64::NAN);
    assert_eq!(r.status, F);
    assert_eq!(r.failure.unwrap().code, "bad_clock");
    assert_eq!(f.ticks("A"), 0);
}

// --- Halting that takes several ticks ------------------------------------------------

#[test]
fn a_parent_waits_for_a_slow_halt_before_starting_the_next_branch() {
    // ReactiveFallback: when the high-priority condition starts running, the lower branch is
    // halted; it needs 3 ticks to stop, and the parent returns Running without re-ticking.
    let mut f = Fixture::new(
        "main: { Fallback: [ { ReactiveSequence: [Ok, Survey] }, Surface ] }",
        &[
            ("Ok", m(&[S, F])),
            ("Survey", m(&[R]).halt_ticks(3)),
            ("Surface", m(&[S])),
        ],
    );
    assert_eq!(f.run(4), [R, R, R, R]);
    assert_eq!(
        f.ticks("Surface"),
        0,
        "not started while Survey is stopping"
    );
    assert_eq!(
        f.node("Fallback/ReactiveSequence/Survey").state,
        NodeState::Halting
    );
    assert_eq!(f.tick(), S, "Survey stopped on tick 5: Surface runs");
    assert_eq!(f.ticks("Surface"), 1);
    assert_eq!(f.halts("Survey"), 1);
    assert_eq!(f.mock("Survey").instances()[0].halt_calls, 4);
}

#[test]
fn a_failure_decided_during_a_slow_halt_keeps_its_reason() {
    let mut f = Fixture::new(
        "main: { ReactiveSequence: [Ok, Survey] }",
        &[
            ("Ok", m(&[S, F]).reason("too_deep", "depth limit")),
            ("Survey", m(&[R]).halt_ticks(2)),
        ],
    );
    assert_eq!(f.run(3), [R, R, R]);
    let r = f.tree.tick(0.3);
    assert_eq!(r.status, F);
    let fail = r.failure.unwrap();
    assert_eq!(
        (&*fail.code, &*fail.node_path),
        ("too_deep", "ReactiveSequence/Ok")
    );
}

#[test]
fn tree_halt_reports_halting_until_the_leaf_is_safe() {
    let mut f = Fixture::new(
        "main: { Sequence: [A, B] }",
        &[("A", m(&[S])), ("B", m(&[R]).halt_ticks(2))],
    );
    assert_eq!(f.tick(), R);
    assert_eq!(f.tree.halt(0.1), Halt::Halting);
    assert_eq!(f.tree.state(), NodeState::Halting);
    assert_eq!(f.tree.halt(0.2), Halt::Halting);
    assert_eq!(f.tree.halt(0.3), Halt::Done);
    assert_eq!(f.tree.state(), NodeState::Idle);
    assert_eq!(f.halts("B"), 1);
}

#[test]
fn ticking_during_a_tree_halt_only_continues_the_halt() {
    let mut f = Fixture::new(
        "main: { Sequence: [A, B] }",
        &[("A", m(&[S])), ("B", m(&[R]).halt_ticks(1))],
    );
    f.tick();
    assert_eq!(f.tree.halt(0.1), Halt::Halting);
    assert_eq!(f.tick(), R);
    assert_eq!(f.ticks("B"), 1, "B is not ticked while halting");
    assert_eq!(f.tree.state(), NodeState::Idle);
}

#[test]
fn timeout_with_a_slow_halt_fails_when_the_child_stopped() {
    let mut f = Fixture::new(
        "main: { Timeout: { timeout_s: 0.15, child: A } }",
        &[("A", m(&[R]).halt_ticks(2))],
    );
    assert_eq!(f.run(5), [R, R, R, R, F]);
}

#[test]
fn while_do_else_does_not_start_the_other_branch_while_one_is_stopping() {
    let mut f = Fixture::new(
        "main: { WhileDoElse: [C, D, E] }",
        &[
            ("C", m(&[S, F])),
            ("D", m(&[R]).halt_ticks(1)),
            ("E", m(&[S])),
        ],
    );
    assert_eq!(f.run(3), [R, R, S]);
    assert_eq!(f.ticks("E"), 1);
    assert_eq!(
        f.ticks("C"),
        3,
        "the condition is re-checked once the halt is done"
    );
}

// --- Failure reasons -----------------------------------------------------------------

#[test]
fn a_leaf_reason_reaches_the_root_through_every_control() {
    let mut f = Fixture::new(
        "main: { Sequence: { name: mission, children: [ A, { Fallback: [ { RetryUntilSuccessful: { num_attempts: 1, child: { Parallel: [B, Finder] } } }, { Inverter: { child: C } } ] } ] } }",
        &[("A", m(&[S])), ("B", m(&[R])), ("Finder", m(&[F]).reason("chain_not_found", "no link in 30 s")), ("C", m(&[F]).reason("other", "x"))],
    );
    let r = f.tree.tick(0.0);
    assert_eq!(r.status, S, "the inverter turns C's failure into success");
    let mut g = Fixture::new(
        "main: { Sequence: { name: mission, children: [ A, { RetryUntilSuccessful: { num_attempts: 1, child: { Parallel: [B, Finder] } } } ] } }",
        &[("A", m(&[S])), ("B", m(&[R])), ("Finder", m(&[F]).reason("chain_not_found", "no link in 30 s"))],
    );
    let r = g.tree.tick(0.0);
    assert_eq!(r.status, F);
    let fail = r.failure.unwrap();
    assert_eq!(&*fail.code, "chain_not_found");
    assert_eq!(&*fail.message, "no link in 30 s");
    assert_eq!(
        &*fail.node_path,
        "mission/RetryUntilSuccessful/Parallel/Finder"
    );
    drop(f);
}

#[test]
fn controls_that_create_a_failure_name_themselves() {
    let mut f = Fixture::new("main: { Inverter: { child: A } }", &[("A", m(&[S]))]);
    let r = f.tree.tick(0.0);
    assert_eq!(
        r.failure
            .map(|x| (x.code.to_string(), x.node_path.to_string())),
        Some(("inverted".into(), "Inverter".into()))
    );
    let mut g = Fixture::new("main: { ForceFailure: { child: A } }", &[("A", m(&[S]))]);
    assert_eq!(g.tree.tick(0.0).failure.unwrap().code, "forced_failure");
    let mut h = Fixture::new(
        "main: { Sequence: [ { Precondition: { if: false, child: A } } ] }",
        &[("A", m(&[S]))],
    );
    let fail = h.tree.tick(0.0).failure.unwrap();
    assert_eq!(
        (&*fail.code, &*fail.node_path),
        ("precondition_false", "Sequence/Precondition")
    );
}

#[test]
fn parallel_all_reports_the_first_failure() {
    let mut f = Fixture::new(
        "main: { ParallelAll: { max_failures: 1, children: [A, B] } }",
        &[
            ("A", m(&[R, F]).reason("late", "")),
            ("B", m(&[F]).reason("early", "")),
        ],
    );
    assert_eq!(f.tick(), R);
    assert_eq!(f.tree.tick(0.1).failure.unwrap().code, "early");
}

// --- Transition events ---------------------------------------------------------------

#[test]
fn status_transitions_are_reported_with_path_and_engine_time() {
    let mut f = Fixture::new(
        "main: { Sequence: { name: m, children: [A, B] } }",
        &[("A", m(&[S])), ("B", m(&[R, S]))],
    );
    let log: Rc<RefCell<Vec<String>>> = Rc::default();
    let l = log.clone();
    f.tree.set_observer(move |t| {
        l.borrow_mut()
            .push(format!("{} {}->{} @{}", t.path, t.from, t.to, t.now_s))
    });
    f.tree.tick(1.0);
    f.tree.tick(2.0);
    let log = log.borrow();
    assert_eq!(
        *log,
        [
            "m/A idle->success @1",
            "m/B idle->running @1",
            "m idle->running @1",
            "m/B running->success @2",
            "m/A success->idle @2",
            "m/B success->idle @2",
            "m running->success @2",
            "m success->idle @2",
        ]
    );
}

#[test]
fn halting_is_visible_to_observers() {
    let mut f = Fixture::new("main: { Sequence: [A] }", &[("A", m(&[R]).halt_ticks(1))]);
    let log: Rc<RefCell<Vec<String>>> = Rc::default();
    let l = log.clone();
    f.tick();
    f.tree.set_observer(move |t| {
        l.borrow_mut()
            .push(format!("{} {}->{}", t.path, t.from, t.to))
    });
    f.tree.halt(0.1);
    f.tree.halt(0.2);
    assert_eq!(
        *log.borrow(),
        [
            "Sequence/A running->halting",
            "Sequence running->halting",
            "Sequence/A halting->idle",
            "Sequence halting->idle"
        ]
    );
}
