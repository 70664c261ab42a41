# One repetition of OpenCap Subject4 `squats1` (real optical mocap + OpenSim IK in radians,
# another participant than expert1) on Unitree G1, at half speed.
name: g1_squat_subject4
description: subject4 squats1, repetition 1, on G1 (real data)
robot: g1
input:
  file: mocap:opencap_lab_subject4/squats1_ik.mot
  joint_map: g1_opensim
  repetition: 1
  slowdown: 2.0
dt: 0.01
n_basis: 30
tolerances: {foot_height_m: 0.001, foot_tilt_deg: 0.1, foot_slip_m: 0.001, foot_yaw_deg: 0.5,
             com_margin_m: 0.02,
             end_velocity_rad_s: 0.05, end_acceleration_rad_s2: 0.15}
solver: {name: interior-point}
