# Back where the following began, the look about the heading the vehicle arrived on finds
# nothing; it had arrived facing away from the start, so it turns to face it (face-the-start
# says it turned) and looks again (look-again), which finds new links: following resumes there.
# Each look at the start goes the same way (the mocked look-again always finds links), so the
# tree goes back to the start the three times it allows and the mission ends with success.
# Scripts are per node instance: the Repeat's LookAtTheStart runs twice and continues its
# scripts, so its look-again, face-the-start and FollowLinkWaypoints take 2 ticks, then 1.
tree: ../horizontal.yaml
tick_s: 0.1
ticks: 300
mocks:
  WaitForNavigation: [success]
  LawnmowerSearch: [success]
  DetectLinks: [running]
  ComputeWaypoints: [running]
  CenterLastLinkInView: [running]
  FollowLinkWaypoints: [running, success]
  LinksInView: [failure]
  TurnAround: { statuses: [running, success], outputs: { new_links: false } }
  AtLastWaypoint: [success]
  GoToChainStart: [running, success]
  face-the-start: { statuses: [running, success], outputs: { turned: true } }
  look-again: { statuses: [running, success], outputs: { new_links: true } }
  Hold: [success]
expect:
  status: success
  ticked: { look-again: 5, face-the-start: 5, FollowLinkWaypoints: 7 }
  blackboard: { phase: done, look_again: true, start_turned: true }
