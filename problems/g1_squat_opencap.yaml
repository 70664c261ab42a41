# One repetition of OpenCap expert1 `squats1` (real optical mocap + OpenSim IK) on Unitree G1,
# at half speed (as the reference, because of joint speed limits).
name: g1_squat_opencap
description: expert1 squats1, repetition 1, on G1 (real data)
robot: g1
input:
  file: mocap:opencap_lab_expert1/squats1.mot
  joint_map: g1_opensim
  repetition: 1
  slowdown: 2.0
dt: 0.01
n_basis: 30
tolerances: {foot_height_m: 0.001, foot_tilt_deg: 0.1, foot_slip_m: 0.001, foot_yaw_deg: 0.5,
             com_margin_m: 0.02}
solver: {name: ipopt, options: {linear_solver: mumps}}
