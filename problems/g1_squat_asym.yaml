# One repetition of OpenCap expert1 `squatsAsym1` (left leg deliberately unloaded) on G1,
# at half speed.
name: g1_squat_asym
description: expert1 squatsAsym1, repetition 1, on G1 (real data)
robot: g1
input:
  file: mocap:opencap_lab_expert1/squatsAsym1.mot
  joint_map: g1_opensim
  repetition: 1
  slowdown: 2.0
dt: 0.01
n_basis: 30
# The whole-body dynamics rows on (torque_ratio, cop_margin_m): without them the plan asks
# the unloaded left sole for a centre of pressure 4.8 mm outside it (min-norm split of the
# inverse dynamics); with them 9.7 mm inside after one lagged round, the simulated CoP margin
# of the support 24.0 -> 48.8 mm, CoP prediction 8.6 -> 7.3 mm, solve 2.4 -> 7.5 s
# (results/bench/dynamics.md; before: its run at 8380569).
tolerances: {foot_height_m: 0.001, foot_tilt_deg: 0.1, foot_slip_m: 0.001, foot_yaw_deg: 0.5,
             com_margin_m: 0.02,
             end_velocity_rad_s: 0.05, end_acceleration_rad_s2: 0.15,
             torque_ratio: 0.9, cop_margin_m: 0.01}
solver: {name: interior-point}
