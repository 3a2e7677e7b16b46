# Test variant of harbor-horizontal: the chain lies OUTSIDE the standard survey area
# (x 0..20, y 0..12 m): a correct search finds nothing and must say so.
name: harbor-horizontal-outside
description: harbour bottom, the 13-link chain lies north of the 20 x 12 m survey area
seed: 23
water:
  depth_m: 15.0
  current_ned_m_s: [0.03, -0.04, 0.0]
seabed:
  reflectivity: 0.3
  roughness: 0.95
  texture_amplitude: 0.35
  texture_scale_m: 0.12
  rocks:
    count: 60
    area_min_ned_m: [-5.0, -5.0]
    area_max_ned_m: [30.0, 17.0]
    radius_m: [0.04, 0.25]
chain:
  nominal_diameter_m: 0.13
  links: 13
  reflectivity: 0.85
  roughness: 0.45
  tilt_std_deg: 5
  twist_std_deg: 4
  seabed:
    path: {type: straight, start_ned_m: [25.0, 3.0], heading_deg: 80}
vehicle:
  position_ned_m: [0.0, 0.0, 14.0]
  yaw_deg: 0
survey_area:
  min_ned_m: [0.0, 0.0]
  max_ned_m: [20.0, 12.0]
