# The wide-stance Plug-in-Gait squat of addbio_uploads_misc on G1.
# Markers only (no OpenSim joint angles, no joint map): markers -> keypoints (marker set
# recognised automatically) -> scaled per-frame keypoint IK (robot YAML `keypoints`) ->
# constrained smoothing. See tools/bench_keypoints.py / results/bench/keypoints.md.
name: g1_squat_markers_pig
description: markers_Squat2 (Plug-in-Gait, wide stance), on G1 through keypoint IK (real data)
robot: g1
input:
  file: mocap:addbio_uploads_misc/markers_Squat2.trc
  keypoints: auto
  repetition: 1
  slowdown: 2.0
dt: 0.01
n_basis: 30
tolerances: {foot_height_m: 0.001, foot_tilt_deg: 0.1, foot_slip_m: 0.001, foot_yaw_deg: 0.5,
             com_margin_m: 0.02}
solver: {name: ipopt, options: {linear_solver: mumps}}
