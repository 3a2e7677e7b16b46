# A leaf's failure reason travels unchanged through Fallback, Retry and Sequence to the root.
main:
  Sequence:
    name: mission
    children:
      - Fallback:
          - RetryUntilSuccessful:
              num_attempts: 2
              child: { FindChain: { name: find } }
          - AlwaysFailure: { code: chain_not_found, message: "no chain after the survey" }
mocks:
  find: [failure]
expect:
  status: failure
  reason: { code: chain_not_found, message: "no chain after the survey", node: mission/Fallback/AlwaysFailure }
  ticks: 2
  ticked: { find: 2 }
