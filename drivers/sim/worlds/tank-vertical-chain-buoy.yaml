# Paper sec. 4.2.2, configuration 'chain & buoy': a submerged buoy of link size adds a second blob.
name: tank-vertical-chain-buoy
description: CIRS tank, hanging chain and a submerged buoy of link size
seed: 32
water:
  depth_m: 5.0
seabed:
  reflectivity: 0.35
  roughness: 0.8
  texture_amplitude: 0.15
  texture_scale_m: 0.3
tank:
  min_ned_m: [-2.0, -4.0]
  max_ned_m: [14.0, 4.0]
  wall_reflectivity: 0.9
chain:
  nominal_diameter_m: 0.13
  links: 8                   # the part of the mock-up that hangs in the 5 m tank: 7 x 0.52 + 0.78 = 4.4 m
  reflectivity: 0.9
  roughness: 0.35
  tilt_std_deg: 3
  twist_std_deg: 5
  hanging:
    top_ned_m: [9.0, 1.5, 0.3]   # hung from the crane
    heading_deg: 0
    rope_diameter_m: 0.02
    swing_amplitude_m: 0.03
    swing_period_s: 6
objects:
  # a submerged buoy of about one link size, moored to the tank floor
  - {type: buoy, center_ned_m: [7.0, -1.5, 1.8], radius_m: 0.22, reflectivity: 0.7}
  - {type: rope, from_ned_m: [7.0, -1.5, 2.02], to_ned_m: [7.0, -1.5, 5.0], diameter_m: 0.012}
vehicle:
  position_ned_m: [4.5, -1.0, 2.0]
  yaw_deg: 20
sensors:
  # fan turned vertical (roll 90 deg) and tilted 15 deg down: the paper sets the FLS at a
  # small grazing angle w.r.t. the vertical plane for the vertical scenario (sec. 3)
  fls: {roll_deg: 90, tilt_deg: 15, range_start_m: 1.0, range_end_m: 3.5}
  multibeam: {enabled: true, max_range_m: 10}   # paper: 10 m in the tank, 480 beams, 10 Hz
survey_area:
  min_ned_m: [-1.0, -3.0]
  max_ned_m: [13.0, 3.0]
