# A leaf that needs 2 more ticks to stop: the ReactiveFallback's fallback
# branch (Abort) starts only once Survey has stopped: tick 2 the battery check fails and the
# halt begins, ticks 3 and 4 Survey is still stopping, Abort runs on tick 4.
main:
  ReactiveFallback:
    - ReactiveSequence: [BatteryOk, Survey]
    - Abort
mocks:
  BatteryOk: [success, failure]
  Survey: { statuses: [running], halt_ticks: 2 }
  Abort: [success]
expect:
  status: success
  ticks: 4
  trace: [running, running, running, success]
  ticked: { Abort: 1 }
  halted: { Survey: 1 }
