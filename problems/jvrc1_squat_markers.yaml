# One repetition of OpenCap expert1 `squats1` on JVRC-1 (robots/jvrc1.yaml, written by
# `casretarget robot init` and reviewed by hand) from the optical markers only
# (no OpenSim joint angles, no joint map): markers -> keypoints (marker set recognised
# automatically) -> scaled per-frame keypoint IK (robot YAML `keypoints`) -> smoothing.
# Same trial and repetition as g1_squat_markers.yaml.
name: jvrc1_squat_markers
description: expert1 squats1 markers, repetition 1, on JVRC-1 through keypoint IK (real data)
robot: jvrc1
input:
  file: mocap:opencap_lab_expert1/squats1.trc
  keypoints: auto
  repetition: 1
  slowdown: 2.0
dt: 0.01
n_basis: 30
# The defaults (sole tilt 0.1 deg, ends at rest) with the sole height held to 0.3 mm: JVRC-1
# stands in the check only marginally, and this is the best of the settings measured
# (python tools/bench_cop_gap.py --problems problems/jvrc1_squat_markers.yaml --variant ...,
# inverse-dynamics feed-forward, at 1ca2058: results/bench/cop_gap_jvrc1.md): CoP prediction
# 20.5 mm, min CoP margin 3.5 mm, foot lift 0.7 mm, torque ratio 0.81, 30 iterations; the
# previous pre-#16 settings (tilt 0.5, free ends) 24.3 / 0.0 / 1.7 / 0.90; the defaults alone
# tip the trunk 13 deg and lift a foot 17 mm. With the gravity feed-forward it falls in all.
tolerances: {foot_height_m: 0.0003, foot_tilt_deg: 0.1, foot_slip_m: 0.001, foot_yaw_deg: 0.5,
             com_margin_m: 0.02, end_velocity_rad_s: 0.05, end_acceleration_rad_s2: 0.15}
solver: {name: interior-point}
simulation: {feedforward: inverse_dynamics}
