# The first turn-around finds no new link: the chain ends there. Back where the following began
# (each TurnAround node runs its own script: 3 ticks each),
# the look the other way finds nothing either, and the mission succeeds. (The mocked
# GoToChainStart does not say it turned to face the start, so there is no second look there.) While following, the
# concurrent actions are halted when the last waypoint is reached.
tree: ../horizontal.yaml
tick_s: 0.1
ticks: 200
mocks:
  WaitForNavigation: [success]
  LawnmowerSearch: [success]
  DetectLinks: [running]
  ComputeWaypoints: [running]
  CenterLastLinkInView: [running]
  FollowLinkWaypoints: [running, running, running, success]
  LinksInView: [failure]
  TurnAround: [running, running, success]
  AtLastWaypoint: [success]
  GoToChainStart: [running, running, success]
  Hold: [success]
expect:
  status: success
  ticked: { TurnAround: 6, AtLastWaypoint: 1, FollowLinkWaypoints: 4, GoToChainStart: 6, look-again: 0 }
  halted: { DetectLinks: 1, ComputeWaypoints: 1, CenterLastLinkInView: 1 }
  blackboard: { phase: done }
