# Sequence: a running child is resumed on the next tick, earlier children are not re-ticked.
main: { Sequence: [First, Second] }
mocks:
  First: [success]
  Second: [running, running, success]
expect:
  status: success
  ticks: 3
  trace: [running, running, success]
  ticked: { First: 1, Second: 3 }
