mission: goto-square
description: >
  Fly a 6 m square at constant altitude: a check of the vehicle loop (sensors, navigator,
  controller, simulated vehicle) without the chain. Wait for the navigation estimate, go to the
  corners of the square in turn (the first two legs at the survey speed, the third at the
  paper's following speed), look left and right on the spot (45 deg turns) at the far corner,
  come back to the start and hold. `catena run trees/goto-square.yaml --world harbor-horizontal`;
  `tests/vehicle_loop.rs` checks the flight from truth.json.

blackboard:
  phase: start
  # Altitude above the seabed (the DVL's), m; survey and following speeds, m/s.
  altitude_m: 0.9
  fast_m_s: 0.3
  slow_m_s: 0.1
  tolerance_m: 0.1
  # Longest time for the whole square, s (`--set max_time_s=60` for a short look).
  max_time_s: 400.0
  new_links: false

main:
  # A vehicle that cannot fly the square ends the mission (failure `timeout`) instead of
  # trying forever: the whole square takes ~150 s of simulated time when the loop is healthy.
  Timeout:
    timeout_s: "{max_time_s}"
    child:
      Sequence:
        name: square
        children:
          - WaitForNavigation: { timeout_s: 30.0 }
          - SetBlackboard: { key: phase, value: leg-1 }
          # Corners [north, east, down] in the navigation frame; the depth is replaced by the
          # altitude, so only north and east matter (the start is (0, 0) in harbor-horizontal).
          - GoTo:
              target: [6.0, 0.0, 14.1]
              altitude_m: "{altitude_m}"
              speed_m_s: "{fast_m_s}"
              tolerance_m: "{tolerance_m}"
          - SetBlackboard: { key: phase, value: leg-2 }
          - GoTo:
              target: [6.0, 6.0, 14.1]
              altitude_m: "{altitude_m}"
              speed_m_s: "{fast_m_s}"
              tolerance_m: "{tolerance_m}"
          - SetBlackboard: { key: phase, value: turn }
          - TurnAround:
              angle_deg: 45.0
              altitude_m: "{altitude_m}"
              dwell_s: 2.0
              new_links: "{new_links}"
          - SetBlackboard: { key: phase, value: leg-3 }
          - GoTo:
              target: [0.0, 6.0, 14.1]
              altitude_m: "{altitude_m}"
              speed_m_s: "{slow_m_s}"
              tolerance_m: "{tolerance_m}"
          - SetBlackboard: { key: phase, value: leg-4 }
          - GoTo:
              target: [0.0, 0.0, 14.1]
              altitude_m: "{altitude_m}"
              speed_m_s: "{fast_m_s}"
              tolerance_m: "{tolerance_m}"
          - SetBlackboard: { key: phase, value: hold }
          - Hold: { duration_s: 5.0 }
