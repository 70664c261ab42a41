# One repetition of OpenCap expert1 `squats1` (real optical mocap + OpenSim IK) on Unitree G1,
# at half speed (as the reference, because of joint speed limits).
name: g1_squat_opencap
description: expert1 squats1, repetition 1, on G1 (real data)
robot: g1
input:
  file: mocap:opencap_lab_expert1/squats1.mot
  joint_map: g1_opensim
  repetition: 1
  slowdown: 2.0
dt: 0.01
n_basis: 30
# The whole robot at rest at the ends (issue #16): the base rows of RestAtEnds on (off by
# default), its speed 5 mm/s, 0.01 rad/s at the first / last sample and its acceleration
# 0.1 m/s^2, 0.2 rad/s^2 over the first / last 0.1 s. Without them the base moves at
# 37 mm/s at t0 with every joint within 0.05 rad/s (the soles inside their tolerances).
# Interior point, inverse-dynamics feed-forward, off -> on: iterations 32 -> 33, CoP
# prediction 5.0 -> 4.0 mm, min CoP margin 19.6 -> 30.9 mm, tracking 0.0723 rad both, torque
# ratio 0.84 both, planned CoP x at samples 0-4 -26 -27 -27 -28 -28 -> -34 -34 -33 -34 -35 mm
# (python tools/bench_cop_gap.py --problems problems/g1_squat_opencap.yaml --variant shipped
# --variant "base off: end_base_speed_m_s=-1 end_base_rate_rad_s=-1 end_base_acceleration_m_s2=-1
# end_base_angular_acceleration_rad_s2=-1" --solver interior-point: results/bench/cop_gap_base_at_rest.md).
tolerances: {foot_height_m: 0.001, foot_tilt_deg: 0.1, foot_slip_m: 0.001, foot_yaw_deg: 0.5,
             com_margin_m: 0.02, end_base_speed_m_s: 0.005, end_base_rate_rad_s: 0.01,
             end_base_acceleration_m_s2: 0.1, end_base_angular_acceleration_rad_s2: 0.2}
solver: {name: ipopt, options: {linear_solver: mumps}}
