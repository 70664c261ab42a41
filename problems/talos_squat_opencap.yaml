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
# The whole robot at rest at the ends (issue #16): RestAtEnds' base rows (off by default) are
# NOT switched on here: with the bounds of g1_squat_opencap.yaml's comment (inverse-dynamics
# feed-forward, off -> on) the base's 15 mm/s at its ends becomes 5 mm/s, CoP prediction
# 7.1 -> 5.9 mm, min CoP margin 25.6 -> 26.9 mm, tracking 0.0731 -> 0.0726 rad, torque ratio
# 0.70 -> 0.69 with the interior point, 29 -> 31 iterations; with the gravity feed-forward
# the margin is 8.4 -> 3.3 mm; and Ipopt, this file's solver, takes 76 -> 241 iterations
# (43 -> 134 s; CoP 7.3 -> 5.8, margin 25.3 -> 32.6) (results/bench/cop_gap_base_at_rest.md,
# cop_gap_base_at_rest_ipopt.md).
tolerances: {foot_height_m: 0.001, foot_tilt_deg: 0.1, foot_slip_m: 0.001, foot_yaw_deg: 0.5,
             com_margin_m: 0.05}
solver: {name: ipopt, options: {linear_solver: mumps}}
