# The first turn-around finds no new link: the chain ends there and the mission succeeds.
# While following, the concurrent actions are halted when the last waypoint is reached.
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
  Hold: [success]
expect:
  status: success
  ticked: { TurnAround: 3, AtLastWaypoint: 1, FollowLinkWaypoints: 4 }
  halted: { DetectLinks: 1, ComputeWaypoints: 1, CenterLastLinkInView: 1 }
  blackboard: { phase: done }
