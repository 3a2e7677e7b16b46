# ReactiveSequence: the condition is re-checked every tick; when it fails, the running action
# is halted and the sequence fails with the condition's reason.
main:
  ReactiveSequence:
    - AltitudeOk
    - Survey
mocks:
  AltitudeOk: { statuses: [success, success, success, failure], reason: too_deep }
  Survey: [running]
expect:
  status: failure
  reason: too_deep
  ticks: 4
  trace: [running, running, running, failure]
  ticked: { AltitudeOk: 4, Survey: 3 }
  halted: { Survey: 1 }
