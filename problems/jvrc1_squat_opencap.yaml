# One repetition of OpenCap expert1 `squats1` (real optical mocap + OpenSim IK) on JVRC-1, the
# third shipped humanoid (HRP class, onboarded with `casretarget robot init`), at half speed.
name: jvrc1_squat_opencap
description: expert1 squats1, repetition 1, on JVRC-1 (real data)
robot: jvrc1
input:
  file: mocap:opencap_lab_expert1/squats1.mot
  joint_map: jvrc1_opensim
  repetition: 1
  slowdown: 2.0
dt: 0.01
n_basis: 30
tolerances: {foot_height_m: 0.001, foot_tilt_deg: 0.5, foot_slip_m: 0.001, foot_yaw_deg: 0.5,
             com_margin_m: 0.02}
solver: {name: ipopt, options: {linear_solver: mumps}}
