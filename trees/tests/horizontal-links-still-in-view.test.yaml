# Links are still in view at the last waypoint: following goes on without a turn-around.
tree: ../horizontal.yaml
tick_s: 0.1
ticks: 200
mocks:
  WaitForNavigation: [success]
  LawnmowerSearch: [success]
  DetectLinks: [running]
  ComputeWaypoints: [running]
  CenterLastLinkInView: [running]
  FollowLinkWaypoints: [running, success, running, success]
  LinksInView: [success, failure]
  TurnAround: [success]
  AtLastWaypoint: [success]
  GoToChainStart: [success]
  Hold: [success]
expect:
  status: success
  # One turn-around at the end, one back where the following began.
  ticked: { LinksInView: 2, TurnAround: 2, FollowLinkWaypoints: 4, GoToChainStart: 2, look-again: 0 }
