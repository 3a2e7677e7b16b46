# The survey ends without a link: the mission fails with chain_not_found and never follows.
tree: ../horizontal.yaml
tick_s: 0.1
ticks: 100
mocks:
  WaitForNavigation: [success]
  LawnmowerSearch: { statuses: [running, running, running, failure], reason: chain_not_found }
expect:
  status: failure
  reason: chain_not_found
  ticks: 4
  ticked: { LawnmowerSearch: 4, FollowLinkWaypoints: 0, TurnAround: 0 }
  blackboard: { phase: survey }
