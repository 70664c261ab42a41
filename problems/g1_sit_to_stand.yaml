# One cycle of OpenCap expert1 `STS1` (sit-to-stand) on G1, at half speed. The human sits on
# a chair the robot model does not have: see the note in the README.
name: g1_sit_to_stand
description: expert1 STS1 sit-to-stand, repetition 1, on G1 (real data, no chair)
robot: g1
input:
  file: mocap:opencap_lab_expert1/STS1.mot
  joint_map: g1_opensim
  repetition: 1
  slowdown: 2.0
dt: 0.01
n_basis: 30
tolerances: {foot_height_m: 0.001, foot_tilt_deg: 0.1, foot_slip_m: 0.001, foot_yaw_deg: 0.5,
             com_margin_m: 0.02,
             end_velocity_rad_s: 0.05, end_acceleration_rad_s2: 0.15}
solver: {name: interior-point}
