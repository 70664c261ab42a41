# The whole 13 s, 5-repetition OpenCap expert1 `squats1` trial on Unitree G1, at half speed.
# N_B scales with duration (about 30 per 4 s, as in the reference).
name: g1_squats1_full
description: expert1 squats1, all 5 repetitions, on G1 (real data)
robot: g1
input:
  file: mocap:opencap_lab_expert1/squats1.mot
  joint_map: g1_opensim
  slowdown: 2.0
dt: 0.01
n_basis: 200
tolerances: {foot_height_m: 0.001, foot_tilt_deg: 0.1, foot_slip_m: 0.001, foot_yaw_deg: 0.5,
             com_margin_m: 0.02}
solver: {name: ipopt, options: {linear_solver: mumps}}
