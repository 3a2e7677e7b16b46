# At the last waypoint with no link in view the vehicle turns around; the first look-around
# finds new links (a new waypoint appears), so following resumes; the second finds nothing
# (the end of the chain). Back where the following began, the look the other way finds new
# links too: the chain went on beyond the first link found; following resumes there the same
# way. The mocked look-arounds always report new links, so the tree goes back to the start
# the three times it allows (one LookAtTheStart, then the Repeat's twice) and the mission ends
# with success. (Scripts are per node instance: FollowToTheEnd appears three times, the
# Repeat's LookAtTheStart runs twice and continues its scripts: its GoToChainStart takes 2
# ticks, then 1.)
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
  ticked: { TurnAround: 19, AtLastWaypoint: 7, FollowLinkWaypoints: 19, LawnmowerSearch: 3, GoToChainStart: 5 }
  halted: { LawnmowerSearch: 0 }
  blackboard: { phase: done }
