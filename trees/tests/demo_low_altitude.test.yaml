# Too low: the altitude check fails on three attempts (one per tick, ticks 21-23) and the
# failure reason of CheckBlackboard reaches the root.
tree: ../demo.yaml
blackboard: { altitude_m: 0.5 }
expect:
  status: failure
  reason: { code: check_failed, message: "altitude_m = 0.5, expected > 1.0", node: CheckBlackboard }
  ticks: 23
  ticked: { CheckBlackboard: 3 }
  blackboard: { phase: waiting }
