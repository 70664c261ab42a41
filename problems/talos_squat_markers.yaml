# One repetition of OpenCap expert1 squats1 on TALOS (as talos_squat_opencap.yaml, from the
# .trc).
# Markers only (no OpenSim joint angles, no joint map): markers -> keypoints (marker set
# recognised automatically) -> scaled per-frame keypoint IK (robot YAML `keypoints`) ->
# constrained smoothing. See tools/bench_keypoints.py / results/bench/keypoints.md.
name: talos_squat_markers
description: expert1 squats1 markers (OpenCap lab set), repetition 1, on TALOS through keypoint IK (real data)
robot: talos
input:
  file: mocap:opencap_lab_expert1/squats1.trc
  keypoints: auto
  repetition: 1
  slowdown: 2.0
dt: 0.01
n_basis: 30
tolerances: {foot_height_m: 0.001, foot_tilt_deg: 0.1, foot_slip_m: 0.001, foot_yaw_deg: 0.5,
             com_margin_m: 0.05}
solver: {name: ipopt, options: {linear_solver: mumps}}
