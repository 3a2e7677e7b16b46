# The paper's harbour trial, horizontal scenario (sec. 4.3.1): the mock-up chain on a ~15 m
# deep sandy/muddy bottom of Sant Feliu de Guixols harbour, searched with a lawnmower.
# Survey area (documented in the README): x (north) 0..20 m, y (east) 0..12 m, the vehicle
# starting at its corner (0, 0). The chain lies inside it, oblique to north-south transects,
# so that any transect spacing below ~6 m crosses it.
name: harbor-horizontal
description: 15 m deep harbour bottom with rocks and a rope, 13-link chain inside a 20 x 12 m survey area
seed: 21
water:
  depth_m: 15.0
  current_ned_m_s: [0.03, -0.04, 0.0]
seabed:
  reflectivity: 0.3
  roughness: 0.95
  texture_amplitude: 0.35
  texture_scale_m: 0.12
  slope: [0.004, -0.002]
  rocks:
    count: 60
    area_min_ned_m: [-5.0, -5.0]
    area_max_ned_m: [25.0, 17.0]
    radius_m: [0.04, 0.25]
    reflectivity: 0.55
    keep_clear_of_chain_m: 0.5
chain:
  nominal_diameter_m: 0.13
  links: 13
  reflectivity: 0.85
  roughness: 0.45
  marine_growth_m: 0.006
  tilt_std_deg: 5
  twist_std_deg: 4
  seabed:
    path: {type: straight, start_ned_m: [12.0, 3.0], heading_deg: 70}
objects:
  # an old mooring rope lying on the bottom near the chain
  - {type: rope, from_ned_m: [9.0, 1.5, 15.02], to_ned_m: [11.5, 0.6, 15.03], diameter_m: 0.03}
vehicle:
  position_ned_m: [0.0, 0.0, 14.0]
  yaw_deg: 0
sensors:
  fls: {tilt_deg: 15, aperture_deg: 14, range_start_m: 1.0, range_end_m: 3.5, samples: 500, fps: 8}
  multibeam: {enabled: true, max_range_m: 20}
survey_area:
  min_ned_m: [0.0, 0.0]
  max_ned_m: [20.0, 12.0]
