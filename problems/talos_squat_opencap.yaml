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
# The whole robot at rest at the ends (issue #16): the base rows of RestAtEnds on (off by
# default; the values of g1_squat_opencap.yaml). Without them the base moves at 15 mm/s and
# 0.07 rad/s at its ends. Interior point, inverse-dynamics feed-forward, off -> on:
# iterations 29 -> 31, CoP prediction 7.1 -> 5.9 mm, min CoP margin 25.6 -> 26.9 mm,
# tracking 0.0731 -> 0.0726 rad, torque ratio 0.70 -> 0.69
# (python tools/bench_cop_gap.py --problems problems/talos_squat_opencap.yaml --variant shipped
# --variant "base off: end_base_speed_m_s=-1 end_base_rate_rad_s=-1 end_base_acceleration_m_s2=-1
# end_base_angular_acceleration_rad_s2=-1" --solver interior-point: results/bench/cop_gap_base_at_rest.md).
tolerances: {foot_height_m: 0.001, foot_tilt_deg: 0.1, foot_slip_m: 0.001, foot_yaw_deg: 0.5,
             com_margin_m: 0.05, end_base_speed_m_s: 0.005, end_base_rate_rad_s: 0.01,
             end_base_acceleration_m_s2: 0.1, end_base_angular_acceleration_rad_s2: 0.2}
solver: {name: ipopt, options: {linear_solver: mumps}}
