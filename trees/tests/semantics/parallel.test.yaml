# Parallel(success_count 1): the first child to succeed decides; the other is halted.
main:
  Parallel:
    success_count: 1
    children: [FindByMultibeam, FindBySonar]
mocks:
  FindByMultibeam: [running]
  FindBySonar: [running, running, success]
expect:
  status: success
  ticks: 3
  halted: { FindByMultibeam: 1, FindBySonar: 0 }
