# Nominal run of trees/demo.yaml on the test clock (0.1 s per tick, tick k at (k-1)*0.1 s):
# Wait 2 s ends on tick 21 (t = 2.0), the check passes at once, the approach (Wait 2 s) ends
# on tick 41 (t = 4.0) and the mission finishes there. The two Waits are ticked 21 times each.
tree: ../demo.yaml
tick_s: 0.1
ticks: 100
expect:
  status: success
  ticks: 41
  ticked: { CheckBlackboard: 1, Wait: 42, Approach: 21, Log: 1 }
  halted: { Wait: 0 }
  blackboard: { phase: done, altitude_m: 1.5 }
