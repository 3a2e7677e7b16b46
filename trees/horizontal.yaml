mission: horizontal
description: >
  Find a chain lying on the seabed and follow it link by link (Hurtós et al. 2017, Fig. 5).
  Survey a box with a lawnmower pattern at constant altitude while the FLS detector runs. On the
  first link, detect links, compute waypoints, centre the farthest link in the sonar view and
  follow the waypoints, all at once. At the last waypoint with no new link in view, back off
  along the chain and turn around (the paper's 45 deg left and right, here swept out to 90 deg);
  go on if that finds links. When it finds none, go back to where the
  following began and look the other way along the chain (when that look finds nothing and the
  vehicle arrived facing away from the start, it turns to face it and looks again); finish when
  that finds none either.

blackboard:
  phase: start
  # Survey box: two opposite corners [north, east] in the navigation frame, m.
  area: [[0.0, 0.0], [20.0, 12.0]]
  survey_spacing_m: 2.0
  survey_speed_m_s: 0.3
  # Off (0): a link sighted in the survey that gives no waypoint in `survey_look_delay_s` can
  # stop the survey for a look of at most `survey_look_s` (two viewpoints 2.5 m off it, 30 deg
  # to either side of the bearing it was seen on). Measured mixed on the bend world: seeds 4
  # and 5, 13 -> 15 and 5 -> 16 of 17 links visited; seeds 9 and 12, 17 -> 7 and 17 -> 9
  # (looks at sightings off the chain pulled the survey off its legs). 40 to try it.
  survey_look_s: 0.0
  survey_look_delay_s: 3.0
  # At 15 deg FLS tilt and a 1-3.5 m window the seabed fills most of the window at 0.9 m
  # altitude (`catena sim footprint --world harbor-horizontal`): ground 1.2-3.5 m ahead.
  altitude_m: 0.9
  follow_speed_m_s: 0.1
  arrival_tolerance_m: 0.3
  # The paper's turn-around looks 45 deg each way. Here each side is swept in 30 deg steps
  # out to 90 deg, which covers the paper's +-45 deg (the ARIS window is 30 deg wide) and finds
  # the chain after a sharp bend too. TurnAround also looks along the chain's direction when
  # the detected links agree on it (not back along the links already visited). Steps of 15 deg
  # see every bearing nearer the boresight but double the time spent turning, and the DVL
  # bias drifts the navigation all that time (measured in the issue 6 note).
  turn_angle_deg: 90.0
  turn_step_deg: 30.0
  # At the last waypoint, back off this far along the links already followed before sweeping:
  # from on top of the last link, the next ones (or those just past a bend) lie in the FLS near
  # blind zone (the seabed shows from ~1.8 to ~4 m ahead of the vehicle at 0.9 m altitude).
  # From 2 m back, a link just beyond the last one is 2.5 m ahead, mid-window.
  turn_backoff_m: 2.0
  # Back at the chain start, stop this far short of it (on the chain, facing it): the FLS shows
  # the seabed from ~1.8 m ahead of the vehicle, so a link just beyond the start is in view.
  start_standoff_m: 1.5
  # Off (180, 0): at the stop, turn to face the chain start when the vehicle arrives heading
  # farther than this off it; the look at the start then approaches links it saw that gave no
  # waypoint (seen from one standing viewpoint, the planner confirms none) to this distance,
  # facing them, and looks again. Measured with 90 and 2.5 on the README's 14 runs (issue 6
  # note): 181 links visited against 182. Bend seeds 4 and 5, 12 -> 14 and 5 -> 11 of 17;
  # bend seed 6, 17 -> 8 (turned away from the corner it had reached, and never looked at the
  # stretch beyond it again); bend seed 1, the links at the corner found again and followed
  # across it, cross-track RMS 0.14 -> 0.21 m. 90 and 2.5 to try it.
  start_face_within_deg: 180.0
  start_approach_m: 0.0
  # When that look (about the heading it arrived on) finds nothing and the vehicle arrived
  # farther than this off the chain start, it turns to face the start and looks again (180:
  # never). Bend seed 5: it reached the stop heading away from the start, 168 deg off it, and
  # the look about that heading never looked past the start.
  start_look_again_within_deg: 90.0
  # ... and approaches links that look saw that gave no waypoint (as start_approach_m).
  start_look_again_approach_m: 2.5
  # Written by that GoToChainStart: it turned to face the start.
  start_turned: false
  new_links: false
  # Written by the looks at the chain start (LookAtTheStart): they found links.
  look_again: false

main:
  Sequence:
    name: mission
    children:
      - WaitForNavigation: { timeout_s: 30.0 }
      - SetBlackboard: { key: phase, value: survey }
      - LawnmowerSearch:
          area: "{area}"
          spacing_m: "{survey_spacing_m}"
          altitude_m: "{altitude_m}"
          speed_m_s: "{survey_speed_m_s}"
          look_s: "{survey_look_s}"
          look_delay_s: "{survey_look_delay_s}"
      - SetBlackboard: { key: phase, value: follow }
      - FollowToTheEnd: {}
      # Beyond the paper: the survey may have crossed the chain anywhere along it, and the
      # following went one way from there. Go back to where it began and look the other way
      # (TurnAround does not look back along the links already visited); follow what that finds
      # to its end. The first following may have ended where it began (the crossing was near an
      # end, or the links beyond the first turn-around were confirmed only later): go back
      # again while the look at the start finds links, up to three looks in all.
      - LookAtTheStart: {}
      - Repeat:
          num_cycles: 2
          child:
            Precondition:
              if: "{look_again}"
              else: success
              child: { LookAtTheStart: {} }
      - SetBlackboard: { key: phase, value: done }
      - Hold: { duration_s: 2.0 }

subtrees:
  # Back where the following began, stopped short of it on the chain: look around, and follow
  # to its end whatever that finds. Writes look_again: it found links.
  LookAtTheStart:
    main:
      Sequence:
        children:
          - SetBlackboard: { key: phase, value: back-to-start }
          - GoToChainStart:
              altitude_m: "{altitude_m}"
              speed_m_s: "{survey_speed_m_s}"
              tolerance_m: "{arrival_tolerance_m}"
              standoff_m: "{start_standoff_m}"
              face_within_deg: "{start_face_within_deg}"
          - SetBlackboard: { key: phase, value: turn-around }
          - TurnAround:
              angle_deg: "{turn_angle_deg}"
              step_deg: "{turn_step_deg}"
              altitude_m: "{altitude_m}"
              approach_m: "{start_approach_m}"
              new_links: "{look_again}"
          # Nothing about the heading it arrived on. When that heading was more than
          # start_look_again_within_deg off the start (it came to the stop from the start's
          # side, facing away), turn there to face the start and look again.
          - Precondition:
              if: "!{look_again}"
              else: success
              child:
                Sequence:
                  children:
                    - GoToChainStart:
                        name: face-the-start
                        altitude_m: "{altitude_m}"
                        speed_m_s: "{survey_speed_m_s}"
                        tolerance_m: "{arrival_tolerance_m}"
                        standoff_m: "{start_standoff_m}"
                        face_within_deg: "{start_look_again_within_deg}"
                        turned: "{start_turned}"
                    - Precondition:
                        if: "{start_turned}"
                        else: success
                        child:
                          TurnAround:
                            name: look-again
                            angle_deg: "{turn_angle_deg}"
                            step_deg: "{turn_step_deg}"
                            altitude_m: "{altitude_m}"
                            approach_m: "{start_look_again_approach_m}"
                            new_links: "{look_again}"
          - Precondition:
              if: "{look_again}"
              else: success
              child:
                Sequence:
                  children:
                    - SetBlackboard: { key: phase, value: follow }
                    - FollowToTheEnd: {}

  # Follow the chain to its end: the four concurrent actions, then a turn-around at the last
  # waypoint with no link in view; again while turn-arounds find new links.
  FollowToTheEnd:
    main:
      RetryUntilSuccessful:
        name: follow-to-the-end
        num_attempts: 100
        child:
          Sequence:
            name: follow-stage
            children:
              - FollowChain: {}
              # Links still ahead: not the end yet (this failure only restarts the stage).
              - Inverter:
                  child: { LinksInView: { window_s: 3.0 } }
              - SetBlackboard: { key: phase, value: turn-around }
              - TurnAround:
                  angle_deg: "{turn_angle_deg}"
                  step_deg: "{turn_step_deg}"
                  backoff_m: "{turn_backoff_m}"
                  altitude_m: "{altitude_m}"
                  new_links: "{new_links}"
              - SetBlackboard: { key: phase, value: follow }
              # Nothing new after the look-around: the chain ends here. A new waypoint makes
              # this fail, which restarts the stage and follows it.
              - AtLastWaypoint

  # The four concurrent actions of Fig. 5; succeeds when the last waypoint is reached.
  FollowChain:
    ports:
      speed_m_s: { type: f64, default: "{follow_speed_m_s}" }
    main:
      Parallel:
        success_count: 1
        failure_count: 1
        children:
          - DetectLinks: { timeout_s: 5.0 }
          - ComputeWaypoints: { timeout_s: 5.0 }
          - CenterLastLinkInView
          - FollowLinkWaypoints:
              speed_m_s: "{speed_m_s}"
              altitude_m: "{altitude_m}"
              tolerance_m: "{arrival_tolerance_m}"
