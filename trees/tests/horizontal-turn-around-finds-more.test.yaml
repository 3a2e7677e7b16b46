# At the last waypoint with no link in view the vehicle turns around; the first look-around
# finds new links (a new waypoint appears), so following resumes; the second finds nothing
# and the mission ends with success.
tree: ../horizontal.yaml
tick_s: 0.1
ticks: 200
mocks:
  WaitForNavigation: [success]
  LawnmowerSearch: [running, running, success]
  DetectLinks: [running]
  ComputeWaypoints: [running]
  CenterLastLinkInView: [running]
  FollowLinkWaypoints: [running, running, success, running, running, success]
  LinksInView: [failure]
  TurnAround: { statuses: [running, success, running, success], outputs: { new_links: true } }
  AtLastWaypoint: [failure, success]
  Hold: [success]
expect:
  status: success
  ticked: { TurnAround: 4, AtLastWaypoint: 2, FollowLinkWaypoints: 6, LawnmowerSearch: 3 }
  halted: { LawnmowerSearch: 0 }
  blackboard: { phase: done }
