# One repetition of OpenCap expert1 `squats1` (real optical mocap + OpenSim IK) on TALOS,
# at half speed (as the reference, because of joint speed limits). TALOS needs a 5 cm CoM
# margin to stay up in MuJoCo (2 cm: it tips over the support edge at t = 1.5-1.9 s).
name: talos_squat_opencap
description: expert1 squats1, repetition 1, on TALOS (real data)
robot: talos
input:
  file: mocap:opencap_lab_expert1/squats1.mot
  joint_map: talos_opensim
  repetition: 1
  slowdown: 2.0
dt: 0.01
n_basis: 30
tolerances: {foot_height_m: 0.001, foot_tilt_deg: 0.1, foot_slip_m: 0.001, foot_yaw_deg: 0.5,
             com_margin_m: 0.05}
solver: {name: ipopt, options: {linear_solver: mumps}}
