# The detector goes silent while following: the stage fails with perception_silent and is
# retried; when it stays silent the mission ends with that reason after the retries.
tree: ../horizontal.yaml
tick_s: 0.1
ticks: 1000
mocks:
  WaitForNavigation: [success]
  LawnmowerSearch: [success]
  DetectLinks: { statuses: [running, failure], reason: perception_silent }
  ComputeWaypoints: [running]
  CenterLastLinkInView: [running]
  FollowLinkWaypoints: [running]
expect:
  status: failure
  reason: perception_silent
  ticked: { TurnAround: 0 }
