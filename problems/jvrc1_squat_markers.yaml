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
# The defaults (sole tilt 0.1 deg, ends at rest) with the sole height held to 0.3 mm: the
# best of the settings measured with the guessed servo gains (python tools/bench_cop_gap.py
# --problems problems/jvrc1_squat_markers.yaml --variant ..., inverse-dynamics feed-forward,
# at 1ca2058: results/bench/cop_gap_jvrc1.md): CoP prediction 20.5 mm, min CoP margin 3.5 mm,
# foot lift 0.7 mm, torque ratio 0.81, 30 iterations; the previous pre-#16 settings (tilt
# 0.5, free ends) 24.3 / 0.0 / 1.7 / 0.90; the defaults alone tip the trunk 13 deg and lift a
# foot 17 mm. With the gravity feed-forward it fell in all.
# Issue #16's gap was mostly the servos (robots/jvrc1.yaml `gains:`): with JVRC-1's published
# kp and rotor inertias and damped leg / waist servos, the same plan (30 iterations) meets
# every check criterion (python tools/bench_cop_gap.py --problems
# problems/jvrc1_squat_markers.yaml --variant shipped: results/bench/cop_gap_jvrc1_servos.md):
# inverse-dynamics feed-forward CoP prediction 9.0 mm (model 0.9, execution 9.0), min CoP
# margin 6.3 mm, foot lift 0.12 mm, torque ratio 0.84, base orientation error 0.28 deg, up;
# gravity feed-forward up too: 11.8 / 6.1 / 0.48 / 0.84. What is left is at the ends: RMS
# over the first 0.5 s 17 mm, the last 0.74 s 15 mm, the first 0.46 s of the hold 13 mm,
# 3-8 mm in between. The plan
# starts and ends moving (CoM 41 mm/s at t0, 32 mm/s at the end) although every joint is
# within 0.05 rad/s there: the base moves with the soles inside their tilt, height and slip
# tolerances, which the end-speed rows do not bound (with 0.005 rad/s, tilt 0.03 deg and slip
# 0.2 mm: still 30 mm/s), while the check starts and ends at rest.
# Hence RestAtEnds' base rows on here (off by default): base speed at the ends 51 -> 5 mm/s,
# its acceleration over the first / last 0.1 s 275 -> 100 mm/s^2 (the speed rows alone swing
# the planned CoP x 43 -> -27 mm over samples 1-4). Interior point, inverse-dynamics
# feed-forward, off -> on: iterations 30 -> 37, CoP prediction 9.0 -> 6.8 mm, min CoP margin
# 6.3 -> 9.0 mm (gravity feed-forward 11.8 -> 11.4, 6.1 -> 6.9 mm), tracking 0.0658 rad and
# torque ratio 0.84 both; it leaves one 17 mm step of the planned CoP where the rows end
# (11 mm mid-motion without them)
# (python tools/bench_cop_gap.py --problems problems/jvrc1_squat_markers.yaml --variant shipped
# --variant "base off: end_base_speed_m_s=-1 end_base_rate_rad_s=-1 end_base_acceleration_m_s2=-1
# end_base_angular_acceleration_rad_s2=-1" --solver interior-point: results/bench/cop_gap_base_at_rest.md).
tolerances: {foot_height_m: 0.0003, foot_tilt_deg: 0.1, foot_slip_m: 0.001, foot_yaw_deg: 0.5,
             com_margin_m: 0.02, end_velocity_rad_s: 0.05, end_acceleration_rad_s2: 0.15,
             end_base_speed_m_s: 0.005, end_base_rate_rad_s: 0.01,
             end_base_acceleration_m_s2: 0.1, end_base_angular_acceleration_rad_s2: 0.2}
solver: {name: interior-point}
simulation: {feedforward: inverse_dynamics}
