# As demo_timeout, but stopping the approach takes 3 more ticks (halt_ticks): the Timeout
# stays running until the halt is done and fails on tick 124; nothing after it starts.
tree: ../demo.yaml
ticks: 500
mocks:
  Approach: { statuses: [running], halt_ticks: 3 }
expect:
  status: failure
  reason: timeout
  ticks: 124
  halted: { Approach: 1 }
  ticked: { Log: 0 }
  blackboard: { phase: approach }
