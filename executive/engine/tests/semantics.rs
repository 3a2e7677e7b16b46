//! One test per rule of ../shared/notes/behaviour-trees.md ("Semantics worth pinning").

mod common;
use catena_engine::{Halt, NodeState};
use common::*;

// --- Sequence ------------------------------------------------------------------------

#[test]
fn sequence_running_resumes_at_the_same_child() {
    let mut f = Fixture::new(
        "main: { Sequence: [A, B] }",
        &[("A", m(&[S])), ("B", m(&[R, R, S]))],
    );
    assert_eq!(f.run(3), [R, R, S]);
    assert_eq!(
        f.ticks("A"),
        1,
        "earlier children are not re-ticked while B runs"
    );
    assert_eq!(f.ticks("B"), 3);
}

#[test]
fn sequence_failure_resets_and_restarts_at_child_zero() {
    let mut f = Fixture::new(
        "main: { Sequence: [A, B] }",
        &[("A", m(&[S])), ("B", m(&[F, S]))],
    );
    assert_eq!(f.tick(), F);
    assert_eq!(
        f.node("Sequence/A").state,
        NodeState::Idle,
        "children reset after failure"
    );
    assert_eq!(f.tick(), S);
    assert_eq!(f.ticks("A"), 2, "restarted at child 0");
}

#[test]
fn sequence_halt_resets_the_index() {
    let mut f = Fixture::new(
        "main: { Sequence: [A, B] }",
        &[("A", m(&[S])), ("B", m(&[R]))],
    );
    assert_eq!(f.tick(), R);
    assert_eq!(f.tree.halt(0.1), Halt::Done);
    assert_eq!(f.halts("B"), 1);
    assert_eq!(f.tick(), R);
    assert_eq!(f.ticks("A"), 2, "after a halt the sequence starts over");
}

#[test]
fn sequence_with_memory_keeps_the_index_on_failure() {
    let mut f = Fixture::new(
        "main: { Fallback: [ { SequenceWithMemory: [A, B] }, C ] }",
        &[("A", m(&[S])), ("B", m(&[F, S])), ("C", m(&[F]))],
    );
    // Tick 1: B fails, the Fallback tries C which fails too.
    assert_eq!(f.tick(), F);
    // Tick 2: the memory sequence resumes at B (A not re-run).
    assert_eq!(f.tick(), S);
    assert_eq!(f.ticks("A"), 1);
    assert_eq!(f.ticks("B"), 2);
}

#[test]
fn sequence_with_memory_halt_does_not_reset_the_index() {
    let mut f = Fixture::new(
        "main: { SequenceWithMemory: [A, B] }",
        &[("A", m(&[S])), ("B", m(&[R, R, S]))],
    );
    assert_eq!(f.tick(), R);
    assert_eq!(f.tree.halt(0.1), Halt::Done);
    assert_eq!(
        f.node("SequenceWithMemory/A").state,
        NodeState::Idle,
        "halt resets every child"
    );
    assert_eq!(f.run(2), [R, S]);
    assert_eq!(f.ticks("A"), 1, "A is not run again after the halt");
    let b = &f.mock("B").instances()[0];
    assert!(b.ticks[1].started, "B restarts (start) after being halted");
}

// --- ReactiveSequence / ReactiveFallback ---------------------------------------------

#[test]
fn reactive_sequence_reticks_from_child_zero_every_tick() {
    let mut f = Fixture::new(
        "main: { ReactiveSequence: [A, B] }",
        &[("A", m(&[S])), ("B", m(&[R, R, S]))],
    );
    assert_eq!(f.run(3), [R, R, S]);
    assert_eq!(f.ticks("A"), 3);
}

#[test]
fn reactive_sequence_failure_halts_the_running_child() {
    let mut f = Fixture::new(
        "main: { ReactiveSequence: [A, B] }",
        &[("A", m(&[S, F])), ("B", m(&[R]))],
    );
    assert_eq!(f.run(2), [R, F]);
    assert_eq!(f.halts("B"), 1, "the later running child is halted");
    assert_eq!(f.tree.state(), NodeState::Idle);
}

#[test]
fn reactive_sequence_earlier_child_running_halts_the_later_running_child() {
    let mut f = Fixture::new(
        "main: { ReactiveSequence: [A, B] }",
        &[("A", m(&[S, R, S])), ("B", m(&[R]))],
    );
    assert_eq!(f.run(2), [R, R]);
    assert_eq!(
        f.halts("B"),
        1,
        "A turned from success to running: B is halted"
    );
    assert_eq!(f.ticks("B"), 1, "B not ticked while A runs");
    assert_eq!(f.tick(), R);
    let b = &f.mock("B").instances()[0];
    assert!(b.ticks[1].started, "B starts afresh");
}

#[test]
fn reactive_fallback_success_halts_the_running_child() {
    let mut f = Fixture::new(
        "main: { ReactiveFallback: [A, B] }",
        &[("A", m(&[F, S])), ("B", m(&[R]))],
    );
    assert_eq!(f.run(2), [R, S]);
    assert_eq!(f.halts("B"), 1);
}

#[test]
fn reactive_fallback_higher_child_running_preempts_a_lower_one() {
    let mut f = Fixture::new(
        "main: { ReactiveFallback: [A, B] }",
        &[("A", m(&[F, R])), ("B", m(&[R]))],
    );
    assert_eq!(f.run(2), [R, R]);
    assert_eq!(f.halts("B"), 1);
    assert_eq!(f.ticks("B"), 1);
}

#[test]
fn reactive_fallback_all_failed_is_failure() {
    let mut f = Fixture::new(
        "main: { ReactiveFallback: [A, B] }",
        &[("A", m(&[F])), ("B", m(&[F]))],
    );
    assert_eq!(f.tick(), F);
}

// --- Fallback ------------------------------------------------------------------------

#[test]
fn fallback_mirrors_sequence() {
    // Failure moves on, running resumes at the same child, success ends it.
    let mut f = Fixture::new(
        "main: { Fallback: [A, B, C] }",
        &[("A", m(&[F])), ("B", m(&[R, S])), ("C", m(&[S]))],
    );
    assert_eq!(f.run(2), [R, S]);
    assert_eq!(f.ticks("A"), 1, "A is not re-ticked while B runs");
    assert_eq!(f.ticks("C"), 0, "success of B ends the fallback");
    // Next run starts again at A.
    f.tick();
    assert_eq!(f.ticks("A"), 2);
}

#[test]
fn fallback_halt_resets_the_index() {
    let mut f = Fixture::new(
        "main: { Fallback: [A, B] }",
        &[("A", m(&[F])), ("B", m(&[R]))],
    );
    assert_eq!(f.tick(), R);
    f.tree.halt(0.1);
    f.tick();
    assert_eq!(f.ticks("A"), 2);
}

// --- Parallel ------------------------------------------------------------------------

#[test]
fn parallel_does_not_retick_finished_children_and_defaults_to_all_success() {
    let mut f = Fixture::new(
        "main: { Parallel: [A, B] }",
        &[("A", m(&[S])), ("B", m(&[R, R, S]))],
    );
    assert_eq!(f.run(3), [R, R, S]);
    assert_eq!(f.ticks("A"), 1);
}

#[test]
fn parallel_default_failure_count_is_one_and_halts_running_children() {
    let mut f = Fixture::new(
        "main: { Parallel: [A, B] }",
        &[("A", m(&[R])), ("B", m(&[R, F]))],
    );
    assert_eq!(f.run(2), [R, F]);
    assert_eq!(
        f.halts("A"),
        1,
        "still-running children are halted when the result is decided"
    );
}

#[test]
fn parallel_checks_thresholds_after_each_child() {
    let mut f = Fixture::new(
        "main: { Parallel: { success_count: 1, children: [A, B] } }",
        &[("A", m(&[S])), ("B", m(&[R]))],
    );
    assert_eq!(f.tick(), S);
    assert_eq!(f.ticks("B"), 0, "decided after A: B never ticked");
}

#[test]
fn parallel_fails_when_success_becomes_impossible() {
    let mut f = Fixture::new(
        "main: { Parallel: { success_count: 2, failure_count: 3, children: [A, B, C] } }",
        &[("A", m(&[F])), ("B", m(&[F])), ("C", m(&[R]))],
    );
    assert_eq!(f.tick(), F, "2 of 3 failed: 2 successes are impossible");
    assert_eq!(f.ticks("C"), 0);
}

#[test]
fn parallel_all_waits_for_every_child_and_counts_failures() {
    let mut f = Fixture::new(
        "main: { ParallelAll: { max_failures: 2, children: [A, B, C] } }",
        &[("A", m(&[F])), ("B", m(&[R, S])), ("C", m(&[R, R, F]))],
    );
    assert_eq!(f.run(3), [R, R, F]);
    assert_eq!(f.ticks("A"), 1);
    let mut g = Fixture::new(
        "main: { ParallelAll: { max_failures: 2, children: [A, B] } }",
        &[("A", m(&[F])), ("B", m(&[R, S]))],
    );
    assert_eq!(g.run(2), [R, S], "one failure is below max_failures");
}

// --- IfThenElse / WhileDoElse --------------------------------------------------------

#[test]
fn if_then_else_evaluates_the_condition_once_per_run() {
    let mut f = Fixture::new(
        "main: { IfThenElse: [C, T, E] }",
        &[("C", m(&[S, F])), ("T", m(&[R, R, S])), ("E", m(&[S]))],
    );
    assert_eq!(f.run(3), [R, R, S]);
    assert_eq!(f.ticks("C"), 1, "not reactive");
    assert_eq!(f.ticks("E"), 0);
    assert_eq!(f.tick(), S, "next run: condition false -> else");
    assert_eq!(f.ticks("E"), 1);
}

#[test]
fn if_then_else_with_two_children_and_false_condition_fails() {
    let mut f = Fixture::new(
        "main: { IfThenElse: [C, T] }",
        &[
            ("C", m(&[F]).reason("no_fix", "no position fix")),
            ("T", m(&[S])),
        ],
    );
    let r = f.tree.tick(0.0);
    assert_eq!(r.status, F);
    assert_eq!(r.failure.map(|x| x.code.to_string()), Some("no_fix".into()));
}

#[test]
fn while_do_else_reevaluates_and_halts_the_other_branch_on_a_flip() {
    let mut f = Fixture::new(
        "main: { WhileDoElse: [C, D, E] }",
        &[("C", m(&[S, S, F, F])), ("D", m(&[R])), ("E", m(&[R, S]))],
    );
    assert_eq!(f.run(2), [R, R]);
    assert_eq!(f.ticks("C"), 2, "condition every tick");
    assert_eq!(f.tick(), R);
    assert_eq!(f.halts("D"), 1, "flip halts the do-branch");
    assert_eq!(f.ticks("E"), 1);
    assert_eq!(f.tick(), S);
}

#[test]
fn while_do_else_with_two_children_fails_when_false() {
    let mut f = Fixture::new(
        "main: { WhileDoElse: [C, D] }",
        &[("C", m(&[S, F])), ("D", m(&[R]))],
    );
    assert_eq!(f.run(2), [R, F]);
    assert_eq!(f.halts("D"), 1);
}

// --- Switch --------------------------------------------------------------------------

#[test]
fn switch_evaluates_every_tick_halts_the_previous_case_and_defaults_to_the_last_child() {
    let yaml = "blackboard: { mode: search }\nmain: { Switch: { variable: \"{mode}\", cases: [search, follow], children: [A, B, D] } }";
    let mut f = Fixture::new(yaml, &[("A", m(&[R])), ("B", m(&[R])), ("D", m(&[S]))]);
    assert_eq!(f.tick(), R);
    f.tree.blackboard_mut().set("mode", "follow");
    assert_eq!(f.tick(), R);
    assert_eq!(f.halts("A"), 1, "the case changed: A halted");
    assert_eq!(f.ticks("B"), 1);
    f.tree.blackboard_mut().set("mode", "surface");
    assert_eq!(f.tick(), S, "no case matches: default child");
    assert_eq!(f.halts("B"), 1);
}

#[test]
fn switch_matches_numbers_by_value() {
    let yaml = "blackboard: { n: 2 }\nmain: { Switch: { variable: \"{n}\", cases: [1, 2.0], children: [A, B, D] } }";
    let mut f = Fixture::new(yaml, &[("A", m(&[S])), ("B", m(&[S])), ("D", m(&[S]))]);
    f.tick();
    assert_eq!((f.ticks("A"), f.ticks("B"), f.ticks("D")), (0, 1, 0));
}

// --- Retry / Repeat ------------------------------------------------------------------

#[test]
fn retry_tries_num_attempts_times_one_attempt_per_tick_for_instant_failures() {
    let mut f = Fixture::new(
        "main: { RetryUntilSuccessful: { num_attempts: 3, child: A } }",
        &[("A", m(&[F]).reason("chain_not_found", "nothing"))],
    );
    let statuses: Vec<_> = (0..3).map(|i| f.tree.tick(i as f64 * 0.1)).collect();
    assert_eq!(
        statuses.iter().map(|r| r.status).collect::<Vec<_>>(),
        [R, R, F]
    );
    assert_eq!(
        statuses[2].failure.as_ref().map(|x| &*x.code),
        Some("chain_not_found")
    );
    assert_eq!(f.ticks("A"), 3);
}

#[test]
fn retry_restarts_an_asynchronous_failure_in_the_same_tick() {
    let mut f = Fixture::new(
        "main: { RetryUntilSuccessful: { num_attempts: 3, child: A } }",
        &[("A", m(&[R, F, S]))],
    );
    assert_eq!(f.run(2), [R, S]);
    assert_eq!(f.ticks("A"), 3);
}

#[test]
fn retry_forever_never_gives_up_and_never_blocks_a_tick() {
    let mut f = Fixture::new(
        "main: { RetryUntilSuccessful: { num_attempts: -1, child: A } }",
        &[("A", m(&[F]))],
    );
    assert!(f.run(200).iter().all(|s| *s == R));
    assert_eq!(f.ticks("A"), 200);
}

#[test]
fn retry_halt_resets_the_counter() {
    let mut f = Fixture::new(
        "main: { RetryUntilSuccessful: { num_attempts: 3, child: A } }",
        &[("A", m(&[F, R, F, F, F]))],
    );
    assert_eq!(f.run(2), [R, R]); // attempt 1 failed, attempt 2 running
    f.tree.halt(0.2);
    // Three fresh attempts: F, F, F -> fails only on the third.
    assert_eq!(f.run(3), [R, R, F]);
}

#[test]
fn repeat_runs_num_cycles_and_forever_with_minus_one() {
    let mut f = Fixture::new(
        "main: { Repeat: { num_cycles: 3, child: A } }",
        &[("A", m(&[S]))],
    );
    assert_eq!(f.run(3), [R, R, S]);
    let mut g = Fixture::new(
        "main: { Repeat: { num_cycles: -1, child: A } }",
        &[("A", m(&[S]))],
    );
    assert!(g.run(50).iter().all(|s| *s == R));
    let mut h = Fixture::new(
        "main: { Repeat: { num_cycles: 3, child: A } }",
        &[("A", m(&[S, F]))],
    );
    assert_eq!(h.run(2), [R, F], "a failure ends the repeat");
}

#[test]
fn repeat_halt_resets_the_counter() {
    let mut f = Fixture::new(
        "main: { Repeat: { num_cycles: 2, child: A } }",
        &[("A", m(&[S, R, S, S]))],
    );
    assert_eq!(f.run(2), [R, R]); // cycle 1 done, cycle 2 running
    f.tree.halt(0.2);
    assert_eq!(f.run(2), [R, S], "two fresh cycles after the halt");
}

// --- Timeout / Delay -----------------------------------------------------------------

#[test]
fn timeout_halts_the_child_when_time_is_up_and_fails() {
    let mut f = Fixture::new(
        "main: { Timeout: { timeout_s: 1.0, child: A } }",
        &[("A", m(&[R]))],
    );
    assert_eq!(f.tree.tick(10.0).status, R);
    assert_eq!(f.tree.tick(10.5).status, R);
    let r = f.tree.tick(11.0);
    assert_eq!(r.status, F);
    let fail = r.failure.unwrap();
    assert_eq!((&*fail.code, &*fail.node_path), ("timeout", "Timeout"));
    assert_eq!(f.halts("A"), 1);
    assert_eq!(
        f.ticks("A"),
        2,
        "the deadline is checked before the child is ticked"
    );
}

#[test]
fn timeout_passes_the_child_result_through_in_time() {
    let mut f = Fixture::new(
        "main: { Timeout: { timeout_s: 1.0, child: A } }",
        &[("A", m(&[R, S]))],
    );
    assert_eq!(f.tree.tick(0.0).status, R);
    assert_eq!(f.tree.tick(0.9).status, S);
    // The timer restarts with the next run.
    assert_eq!(f.tree.tick(5.0).status, S);
}

#[test]
fn delay_is_running_until_the_delay_passed() {
    let mut f = Fixture::new(
        "main: { Delay: { delay_s: 1.0, child: A } }",
        &[("A", m(&[S]))],
    );
    assert_eq!(f.tree.tick(3.0).status, R);
    assert_eq!(f.tree.tick(3.5).status, R);
    assert_eq!(f.ticks("A"), 0);
    assert_eq!(f.tree.tick(4.0).status, S);
    assert_eq!(f.ticks("A"), 1, "the child runs in the tick the delay ends");
}

// --- RunOnce / ForceSuccess / ForceFailure / Inverter --------------------------------

#[test]
fn run_once_returns_skipped_for_good_after_the_child_finished() {
    let mut f = Fixture::new("main: { RunOnce: { child: A } }", &[("A", m(&[R, F]))]);
    assert_eq!(f.run(4), [R, F, K, K]);
    assert_eq!(f.ticks("A"), 2);
}

#[test]
fn run_once_can_replay_the_status_and_reason() {
    let mut f = Fixture::new(
        "main: { RunOnce: { then_skip: false, child: A } }",
        &[("A", m(&[F]).reason("no_chain", "x"))],
    );
    assert_eq!(f.tree.tick(0.0).status, F);
    let r = f.tree.tick(0.1);
    assert_eq!(r.status, F);
    assert_eq!(r.failure.unwrap().code, "no_chain");
    assert_eq!(f.ticks("A"), 1);
}

#[test]
fn force_and_inverter_pass_running_through() {
    for (kind, finished) in [
        ("ForceSuccess", [S, S]),
        ("ForceFailure", [F, F]),
        ("Inverter", [F, S]),
    ] {
        let mut a = Fixture::new(
            &format!("main: {{ {kind}: {{ child: A }} }}"),
            &[("A", m(&[R, S]))],
        );
        assert_eq!(a.run(2), [R, finished[0]], "{kind}");
        let mut b = Fixture::new(
            &format!("main: {{ {kind}: {{ child: A }} }}"),
            &[("A", m(&[R, F]))],
        );
        assert_eq!(b.run(2), [R, finished[1]], "{kind}");
    }
}

#[test]
fn keep_running_until_failure_restarts_after_success() {
    let mut f = Fixture::new(
        "main: { KeepRunningUntilFailure: { child: A } }",
        &[("A", m(&[S, S, F]))],
    );
    assert_eq!(f.run(3), [R, R, F]);
}

#[test]
fn precondition_checks_before_starting_and_not_while_running() {
    let yaml = "blackboard: { ok: true }\nmain: { Precondition: { if: \"{ok}\", child: A } }";
    let mut f = Fixture::new(yaml, &[("A", m(&[R, R, S]))]);
    assert_eq!(f.tick(), R);
    f.tree.blackboard_mut().set("ok", false);
    assert_eq!(f.run(2), [R, S], "not re-checked while the child runs");
    let r = f.tree.tick(1.0);
    assert_eq!(r.status, F);
    assert_eq!(r.failure.unwrap().code, "precondition_false");
    let yaml2 = "blackboard: { alt: 0.5 }\nmain: { Precondition: { if: \"{alt} > 1.0\", else: skipped, child: A } }";
    let mut g = Fixture::new(yaml2, &[("A", m(&[S]))]);
    assert_eq!(g.tick(), K);
    g.tree.blackboard_mut().set("alt", 2.0);
    assert_eq!(g.tick(), S);
}

// --- Halting and reset ---------------------------------------------------------------

#[test]
fn only_running_children_are_halted_and_all_are_reset_to_idle() {
    let mut f = Fixture::new(
        "main: { Parallel: { success_count: 3, children: [A, B, C] } }",
        &[("A", m(&[S])), ("B", m(&[R])), ("C", m(&[R]))],
    );
    assert_eq!(f.tick(), R);
    assert_eq!(f.node("Parallel/A").state, NodeState::Success);
    assert_eq!(f.tree.halt(0.1), Halt::Done);
    assert_eq!(f.halts("A"), 0, "a finished child's halt is not called");
    assert_eq!((f.halts("B"), f.halts("C")), (1, 1));
    for n in f.tree.nodes() {
        assert_eq!(n.state, NodeState::Idle, "{} reset", n.path);
    }
}

#[test]
fn the_root_is_reset_to_idle_after_it_finishes() {
    let mut f = Fixture::new(
        "main: { Sequence: [A, B] }",
        &[("A", m(&[S])), ("B", m(&[S]))],
    );
    assert_eq!(f.tick(), S);
    assert_eq!(f.tree.state(), NodeState::Idle);
    assert!(f.tree.nodes().iter().all(|n| n.state == NodeState::Idle));
    assert_eq!(f.tick(), S, "ticking again runs it again");
    assert_eq!(f.ticks("A"), 2);
}

#[test]
fn halting_an_idle_or_finished_tree_calls_no_halt() {
    let mut f = Fixture::new("main: { Sequence: [A] }", &[("A", m(&[S]))]);
    assert_eq!(f.tree.halt(0.0), Halt::Done);
    f.tick();
    assert_eq!(f.tree.halt(0.1), Halt::Done);
    assert_eq!(f.halts("A"), 0);
}

// --- Skipped -------------------------------------------------------------------------

#[test]
fn a_parent_is_skipped_only_if_all_children_were_skipped() {
    for kind in [
        "Sequence",
        "SequenceWithMemory",
        "Fallback",
        "ReactiveSequence",
        "ReactiveFallback",
        "Parallel",
        "ParallelAll",
    ] {
        let mut all = Fixture::new(
            &format!("main: {{ {kind}: [A, B] }}"),
            &[("A", m(&[K])), ("B", m(&[K]))],
        );
        assert_eq!(all.tick(), K, "{kind} all skipped");
    }
    let mut f = Fixture::new(
        "main: { Sequence: [A, B] }",
        &[("A", m(&[K])), ("B", m(&[S]))],
    );
    assert_eq!(f.tick(), S);
    let mut g = Fixture::new(
        "main: { Fallback: [A, B] }",
        &[("A", m(&[K])), ("B", m(&[F]))],
    );
    assert_eq!(g.tick(), F);
    let mut p = Fixture::new(
        "main: { Parallel: [A, B] }",
        &[("A", m(&[K])), ("B", m(&[S]))],
    );
    assert_eq!(
        p.tick(),
        S,
        "skipped children count toward 'all' in Parallel"
    );
}

#[test]
fn a_skipped_node_stays_idle() {
    let mut f = Fixture::new(
        "main: { Sequence: [A, B] }",
        &[("A", m(&[K])), ("B", m(&[R]))],
    );
    assert_eq!(f.tick(), R);
    assert_eq!(f.node("Sequence/A").state, NodeState::Idle);
}
