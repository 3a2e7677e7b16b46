# Mocked leaves: every Wait succeeds at once; the altitude check fails twice, then passes.
# The Sequence resumes at the retry, so the first Wait is ticked once.
tree: ../demo.yaml
mocks:
  Wait: [success]
  CheckBlackboard: [failure, failure, success]
expect:
  status: success
  ticks: 3
  trace: [running, running, success]
  ticked: { CheckBlackboard: 3, Wait: 2, SetBlackboard: 3 }
  blackboard: { phase: done }
