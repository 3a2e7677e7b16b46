# The paper's harbour trial, vertical scenario (sec. 4.3.2): the mock-up hung from a floating
# container at the surface, ~15 m deep, the links ending ~2 m above the seabed; harbour quay
# walls, mooring ropes and fish around; the multibeam at 20 m range.
name: harbor-vertical
description: 15 m deep harbour, chain hanging from a floating container, quay walls, ropes, fish
seed: 41
water:
  depth_m: 15.0
  current_ned_m_s: [0.03, -0.04, 0.0]
seabed:
  reflectivity: 0.3
  roughness: 0.95
  texture_amplitude: 0.35
  texture_scale_m: 0.12
chain:
  nominal_diameter_m: 0.13
  reflectivity: 0.85
  roughness: 0.45
  marine_growth_m: 0.004
  tilt_std_deg: 3
  twist_std_deg: 6
  hanging:
    top_ned_m: [10.0, 6.0, 5.98]
    bottom_depth_m: 13.0         # 13 links of 0.52 m pitch: 5.98 + 7.02
    heading_deg: 30
    float_radius_m: 0.6          # the floating container
    rope_diameter_m: 0.03
    swing_amplitude_m: 0.15
    swing_period_s: 20
    swing_heading_deg: 45
objects:
  # quay wall 18 m east of the chain and a breakwater to the north
  - {type: wall, center_ned_m: [10.0, 24.0, 7.5], size_m: [60.0, 1.0, 16.0], yaw_deg: 0}
  - {type: wall, center_ned_m: [32.0, 6.0, 7.5], size_m: [1.0, 40.0, 16.0], yaw_deg: 0}
  # mooring ropes of nearby boats
  - {type: rope, from_ned_m: [16.0, 12.0, 0.0], to_ned_m: [17.0, 13.0, 15.0], diameter_m: 0.03}
  - {type: rope, from_ned_m: [4.0, 14.0, 0.0], to_ned_m: [3.0, 15.5, 15.0], diameter_m: 0.03}
fish_school:
  count: 30
  area_min_ned_m: [-5.0, -5.0, 2.0]
  area_max_ned_m: [25.0, 20.0, 13.0]
  radius_m: [0.04, 0.12]
  max_speed_m_s: 0.6
  lifetime_s: [2.0, 12.0]
  appear_within_s: 900
vehicle:
  position_ned_m: [0.0, 0.0, 6.0]
  yaw_deg: 30
sensors:
  fls: {roll_deg: 90, tilt_deg: 15, range_start_m: 1.0, range_end_m: 3.5}
  multibeam: {enabled: true, max_range_m: 20}
survey_area:
  min_ned_m: [0.0, 0.0]
  max_ned_m: [20.0, 12.0]
