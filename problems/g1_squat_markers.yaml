# One repetition of OpenCap expert1 `squats1` on Unitree G1 from the optical markers only
# (no OpenSim joint angles, no joint map): markers -> keypoints (marker set recognised
# automatically) -> scaled per-frame keypoint IK (robot YAML `keypoints`) -> smoothing.
# Same trial and repetition as g1_squat_opencap.yaml (which uses the expert IK .mot).
name: g1_squat_markers
description: expert1 squats1 markers, repetition 1, on G1 through keypoint IK (real data)
robot: g1
input:
  file: mocap:opencap_lab_expert1/squats1.trc
  keypoints: auto
  repetition: 1
  slowdown: 2.0
dt: 0.01
n_basis: 30
tolerances: {foot_height_m: 0.001, foot_tilt_deg: 0.1, foot_slip_m: 0.001, foot_yaw_deg: 0.5,
             com_margin_m: 0.02}
solver: {name: ipopt, options: {linear_solver: mumps}}
