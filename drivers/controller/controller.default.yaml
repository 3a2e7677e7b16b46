# catena-controller: the default configuration (= ControllerConfig::default(); a test keeps
# this file and the code identical). Copy it, change what you need (any subset of fields may
# be given; unknown fields are an error) and run `catena node controller --param config=FILE`.
# Single fields can also be set on the command line: `--param safety.max_depth_m=20`.
#
# DOF order everywhere: surge (x, u, X), sway (y, v, Y), heave (z, w, Z; + down), yaw (psi, r, N;
# + clockwise seen from above). Frames: world NED, body x forward / y starboard / z down. SI units.
# Figures marked (notes) come from ../shared/notes/vehicle-and-sensors.md (COLA2 / Girona 500).

# Pose PID: pose error (m, rad; x/y rotated into the body frame, yaw wrapped) -> twist request
# (m/s, rad/s). Ideal form u = kp (e + 1/ti int(e) - td d(measurement)/dt); ti_s = 0 disables
# the integral, the derivative uses the measured velocity. kp (notes): 0.15, 0.2, 0.5, 1.5.
# Proportional only: the twist loop's integral removes steady errors.
pose_pid:
  surge: {kp: 0.15, ti_s: 0.0, td_s: 0.0, integral_limit: 0.0, tracking_time_s: 0.0, derivative_filter_n: 10.0}
  sway: {kp: 0.2, ti_s: 0.0, td_s: 0.0, integral_limit: 0.0, tracking_time_s: 0.0, derivative_filter_n: 10.0}
  heave: {kp: 0.5, ti_s: 0.0, td_s: 0.0, integral_limit: 0.0, tracking_time_s: 0.0, derivative_filter_n: 10.0}
  yaw: {kp: 1.5, ti_s: 0.0, td_s: 0.0, integral_limit: 0.0, tracking_time_s: 0.0, derivative_filter_n: 10.0}

# Twist PID: velocity error -> normalised wrench in [-1, 1] (times limits.max_wrench), with the
# open-loop model and the trim added before the saturation (so the back-calculation anti-windup,
# time constant tracking_time_s, 0 = ti_s, sees the total). integral_limit is normalised.
# kp (notes): 5.0, 0.2, 0.5, 1.5 — heave and sway raised to 2.0 (see the README: with 0.5
# depth oscillates; with 0.2 a cross current pushes the vehicle off its line for ~10 s).
# Integral times are not in the notes: chosen slow against each loop.
twist_pid:
  surge: {kp: 5.0, ti_s: 5.0, td_s: 0.0, integral_limit: 0.5, tracking_time_s: 0.0, derivative_filter_n: 10.0}
  sway: {kp: 2.0, ti_s: 5.0, td_s: 0.0, integral_limit: 0.5, tracking_time_s: 0.0, derivative_filter_n: 10.0}
  heave: {kp: 2.0, ti_s: 5.0, td_s: 0.0, integral_limit: 0.5, tracking_time_s: 0.0, derivative_filter_n: 10.0}
  yaw: {kp: 1.5, ti_s: 5.0, td_s: 0.0, integral_limit: 0.5, tracking_time_s: 0.0, derivative_filter_n: 10.0}

# Open-loop model sign(v) (a + b|v| + c v^2), N (N m for yaw), v the requested velocity:
# the damping of the COLA2 / UWSim Girona 500 dynamics (notes), linear b, quadratic c.
open_loop:
  surge: {a: 0.0, b: 0.0, c: 148.0}
  sway: {a: 0.0, b: 65.0, c: 148.0}
  heave: {a: 0.0, b: 0.0, c: 148.0}
  yaw: {a: 0.0, b: 130.0, c: 180.0}

# Constant wrench on every active DOF for known static loads, N / N m. Heave: the net buoyancy
# of buoyancy 100 kg vs weight 98 kg (notes) = 2 kg x 9.81 = 19.62 N up, offset by thrusting down.
trim: {surge: 0.0, sway: 0.0, heave: 19.62, yaw: 0.0}

limits:
  # Twist request saturation, m/s and rad/s (notes; yaw 0.2, not 0.5: the surge pair holds
  # ~0.29 rad/s at most, and a turn at the limit leaves no thrust to hold the position).
  max_velocity: {surge: 0.3, sway: 0.2, heave: 0.2, yaw: 0.2}
  # Scale of the normalised twist output, N and N m (notes).
  max_wrench: {surge: 100.0, sway: 100.0, heave: 100.0, yaw: 100.0}

# Waypoint mode: along-track speed min(speed, approach_gain * remaining) (slows down
# speed / gain metres before the waypoint), plus cross_track_gain * offset towards the line
# from where the vehicle was when the target was set. The line is re-anchored when the target
# moves more than retarget_distance_m; below min_tangent_length_m the path-tangent yaw keeps
# the heading. default_speed_m_s is used when a goal gives max_speed_m_s = 0. With the
# path-tangent yaw the along-track speed fades out linearly between align_full_speed_rad and
# align_stop_rad of heading error: a new leg starts with a turn on the spot.
waypoint:
  default_speed_m_s: 0.1
  approach_gain_per_s: 0.5
  cross_track_gain_per_s: 0.5
  retarget_distance_m: 0.05
  min_tangent_length_m: 0.3
  align_full_speed_rad: 0.1
  align_stop_rad: 0.35

# The paper's yaw-rate controller (YawMode::LookAt): r = gain * y, y the look-at point's
# coordinate in the frame of the middle of the FLS view (mid_range_m along the sonar axis,
# on the horizontal plane). fls_mounting as in FlsFrameHeader.mounting (pitch + = down):
# the simulated vehicle's, 0.6 m ahead, 0.4 m down, 15 deg tilt. mid_range: window 1-3.5 m.
look_at:
  gain_rad_s_per_m: 0.5
  fls_mounting:
    position_body_m: [0.6, 0.0, 0.4]
    orientation_rad: [0.0, 0.2617993877991494, 0.0]
  mid_range_m: 2.25

# Enforced whatever the goal asks. max_depth_m is site-specific (default covers the paper's
# 15 m harbour). geofence: null, or {min_ned_m: [x, y, z], max_ned_m: [x, y, z]}. The vehicle
# approaches a limit at most limit_gain * distance (m/s) and is pushed back at that rate.
safety:
  max_depth_m: 30.0
  min_altitude_m: 0.5
  geofence: null
  limit_gain_per_s: 0.5
  goal_timeout_s: 1.0
  nav_timeout_s: 0.5

# ControllerStatus: reached = within the tolerance (goal's, or this default) and, for pose
# goals, the yaw tolerance; stopped = |(u, v, w)| and |r| below these.
status:
  default_tolerance_m: 0.3
  yaw_tolerance_rad: 0.1
  stopped_speed_m_s: 0.02
  stopped_yaw_rate_rad_s: 0.02

# Thrusters in ThrusterSetpoints order. Positions: Stonefish's Girona 500 model (notes);
# directions: where a positive setpoint pushes the vehicle; thrust = max_thrust_n * u * |u|
# (notes: max ~100-150 N; the lower end).
thrusters:
  - {name: surge_port, position_body_m: [-0.33, -0.26, -0.02], direction_body: [1.0, 0.0, 0.0], max_thrust_n: 100.0}
  - {name: surge_starboard, position_body_m: [-0.33, 0.26, -0.02], direction_body: [1.0, 0.0, 0.0], max_thrust_n: 100.0}
  - {name: heave_bow, position_body_m: [0.53, 0.0, -0.31], direction_body: [0.0, 0.0, 1.0], max_thrust_n: 100.0}
  - {name: heave_stern, position_body_m: [-0.58, 0.0, -0.31], direction_body: [0.0, 0.0, 1.0], max_thrust_n: 100.0}
  - {name: sway, position_body_m: [-0.06, 0.03, -0.02], direction_body: [0.0, 1.0, 0.0], max_thrust_n: 100.0}

# Order in which the allocator serves the DOFs when thrust runs short (COLA2).
allocation_priority: [yaw, surge, sway, heave]
