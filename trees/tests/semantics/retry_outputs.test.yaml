# RetryUntilSuccessful with a mock that writes an output on success: each instant failure is
# retried on the next tick.
main:
  Sequence:
    - RetryUntilSuccessful:
        num_attempts: 5
        child: { Finder: { found: "{chain_found}" } }
    - CheckBlackboard: { key: chain_found, value: true }
mocks:
  Finder: { statuses: [failure, failure, success], outputs: { found: true } }
expect:
  status: success
  ticks: 3
  ticked: { Finder: 3, CheckBlackboard: 1 }
  blackboard: { chain_found: true }
