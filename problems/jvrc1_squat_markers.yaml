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
# The pre-#16 contact settings on purpose: with the sole tilt 0.1 deg and the ends at rest
# (the defaults now) the MuJoCo check falls with the gravity feed-forward and, with the inverse
# dynamics one, tips the trunk 21 deg and lifts a foot 26 mm (measured at 0f6ed95:
# tools/bench_cop_gap.py --problems problems/jvrc1_squat_markers.yaml
#   --variant "new: foot_tilt_deg=0.1 end_velocity_rad_s=0.05");
# with these it stands (min CoP margin 0 mm, foot lift 1.7 mm: marginal either way).
tolerances: {foot_height_m: 0.001, foot_tilt_deg: 0.5, foot_slip_m: 0.001, foot_yaw_deg: 0.5,
             com_margin_m: 0.02, end_velocity_rad_s: -1, end_acceleration_rad_s2: -1}
solver: {name: interior-point}
simulation: {feedforward: inverse_dynamics}
