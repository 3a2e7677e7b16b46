# Test variant of harbor-horizontal: a 17-link chain with a sharp (70 deg) bend, inside the
# standard survey area (x 0..20, y 0..12 m). The follower must turn with the chain.
name: harbor-horizontal-bend
description: harbour bottom, 17-link chain with a sharp 70 deg bend inside the 20 x 12 m survey area
seed: 22
water:
  depth_m: 15.0
  current_ned_m_s: [0.03, -0.04, 0.0]
seabed:
  reflectivity: 0.3
  roughness: 0.95
  texture_amplitude: 0.35
  texture_scale_m: 0.12
  rocks:
    count: 40
    area_min_ned_m: [-5.0, -5.0]
    area_max_ned_m: [25.0, 17.0]
    radius_m: [0.04, 0.2]
chain:
  nominal_diameter_m: 0.13
  links: 17                  # 16 x 0.52 + 0.78 = 9.1 m
  reflectivity: 0.85
  roughness: 0.45
  marine_growth_m: 0.006
  tilt_std_deg: 5
  twist_std_deg: 4
  seabed:
    path: {type: bend, start_ned_m: [8.0, 2.5], heading_deg: 80, bend_after_m: 4.5, bend_deg: -70, radius_m: 0.3}
vehicle:
  position_ned_m: [0.0, 0.0, 14.0]
  yaw_deg: 0
sensors:
  fls: {tilt_deg: 15, range_start_m: 1.0, range_end_m: 3.5}
survey_area:
  min_ned_m: [0.0, 0.0]
  max_ned_m: [20.0, 12.0]
