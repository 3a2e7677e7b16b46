# The example mission of the executive's issue, runnable with the generic leaves only (no
# vehicle): wait, check the altitude (retrying), approach (a subtree with a typed port) under a
# timeout, log, and publish the mission phase on the blackboard key `phase`.
mission: demo
description: >
  Wait 2 s, check the altitude (3 attempts), approach with a 2 m stand-off within 10 s,
  then log and finish. The phase goes start -> waiting -> approach -> done.
blackboard: { altitude_m: 1.5, area: [[0, 0], [20, 10]], phase: start }
main:
  Sequence:
    name: search-then-wait
    children:
      - SetPhase: { to: waiting }
      - Wait: { duration_s: 2.0 }
      - RetryUntilSuccessful:
          num_attempts: 3
          child:
            CheckBlackboard: { key: "{altitude_m}", op: ">", value: 1.0 }
      - SetPhase: { to: approach }
      - Timeout:
          timeout_s: 10.0
          child:
            Approach: { standoff_m: 2.0 }
      - Log: { message: "approach done at {altitude_m} m altitude" }
      - SetPhase: { to: done }
subtrees:
  Approach:
    ports: { standoff_m: { type: f64, default: 1.5, doc: "distance to keep from the target, m" } }
    main: { Wait: { duration_s: "{standoff_m}" } }
include: [common.yaml]
