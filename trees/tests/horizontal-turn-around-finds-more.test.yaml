# At the last waypoint with no link in view the vehicle turns around; the first look-around
# finds new links (a new waypoint appears), so following resumes; the second finds nothing
# (the end of the chain). Back where the following began, the look the other way finds new
# links too: the chain went on beyond the first link found; following resumes there the same
# way, and the mission ends with success at that end. (Scripts are per node instance: the
# FollowToTheEnd subtree appears twice, so its leaves run their scripts twice.)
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
  GoToChainStart: [running, success]
  Hold: [success]
expect:
  status: success
  ticked: { TurnAround: 10, AtLastWaypoint: 4, FollowLinkWaypoints: 12, LawnmowerSearch: 3, GoToChainStart: 2 }
  halted: { LawnmowerSearch: 0 }
  blackboard: { phase: done }
