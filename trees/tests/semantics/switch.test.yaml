# Switch: the variable is read every tick; changing it halts the running case. `set` writes
# the blackboard before a tick.
blackboard: { mode: search }
main:
  Switch:
    variable: "{mode}"
    cases: [search, follow]
    children: [Search, Follow, Surface]
mocks:
  Search: [running]
  Follow: [running]
  Surface: [success]
set:
  3: { mode: follow }
  5: { mode: abort }
expect:
  status: success
  ticks: 5
  trace: [running, running, running, running, success]
  ticked: { Search: 2, Follow: 2, Surface: 1 }
  halted: { Search: 1, Follow: 1 }
