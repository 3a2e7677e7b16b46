# The approach (a subtree, mocked by name) never finishes: the 10 s Timeout started on tick 21
# (t = 2.0 s) halts it on tick 121 (t = 12.0 s) and the mission fails with reason timeout.
tree: ../demo.yaml
ticks: 500
mocks:
  Approach: [running]
expect:
  status: failure
  reason: { code: timeout, node: Timeout }
  ticks: 121
  ticked: { Approach: 100 }
  halted: { Approach: 1 }
  blackboard: { phase: approach }
