# The paper's water-tank setup for the horizontal scenario (Hurtos et al. 2017, sec. 4.2.1):
# CIRS tank (16 x 8 x 5 m), the 13-link studless mock-up (~7 m, links ~0.44 m wide) lying
# straight on the bottom, the vehicle left near one end of the chain, facing along it.
name: tank-horizontal
description: CIRS water tank, 13 studless links lying straight on the bottom, tank walls
seed: 11
water:
  depth_m: 5.0
  current_ned_m_s: [0.0, 0.0, 0.0]
seabed:
  reflectivity: 0.35      # painted concrete floor
  roughness: 0.8
  texture_amplitude: 0.15
  texture_scale_m: 0.3
tank:
  min_ned_m: [-2.0, -4.0]
  max_ned_m: [14.0, 4.0]
  wall_reflectivity: 0.9
chain:
  nominal_diameter_m: 0.13   # 6d = 0.78 m long, 3.35d = 0.44 m wide, pitch 4d = 0.52 m
  links: 13                  # 12 x 0.52 + 0.78 = 7.0 m
  reflectivity: 0.9
  roughness: 0.35
  marine_growth_m: 0.0
  tilt_std_deg: 4
  twist_std_deg: 3
  seabed:
    path: {type: straight, start_ned_m: [1.5, 0.0], heading_deg: 0}
vehicle:
  position_ned_m: [0.0, 0.0, 4.0]   # 1.0 m altitude (the recommended one, see the README)
  yaw_deg: 0
sensors:
  fls: {tilt_deg: 15, aperture_deg: 14, range_start_m: 1.0, range_end_m: 3.5, samples: 500, fps: 8}
  multibeam: {enabled: true, max_range_m: 10}
survey_area:
  min_ned_m: [-1.0, -3.0]
  max_ned_m: [12.0, 3.0]
