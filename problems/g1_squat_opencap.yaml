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
# The whole robot at rest at the ends (issue #16): RestAtEnds' base rows (off by default) are
# NOT switched on here, although they help in MuJoCo: with end_base_speed_m_s: 0.005,
# end_base_rate_rad_s: 0.01, end_base_acceleration_m_s2: 0.1,
# end_base_angular_acceleration_rad_s2: 0.2 (inverse-dynamics feed-forward, off -> on) the
# base's 37 mm/s at t0 becomes 5 mm/s, the planned CoP x at samples 0-4 -26 -27 -27 -28 -28
# -> -34 -34 -33 -34 -35 mm, CoP prediction 5.0 -> 4.0 mm and min CoP margin 19.6 -> 30.9 mm
# (tracking 0.0723 rad and torque ratio 0.84 both) with the interior point, 32 -> 33
# iterations; but Ipopt, this file's solver, then takes 45 -> 177 iterations (25 -> 84 s;
# CoP 5.1 -> 4.1, margin 19.6 -> 30.9). (python tools/bench_cop_gap.py --problems
# problems/g1_squat_opencap.yaml --variant "base off" --variant "base on: end_base_speed_m_s=0.005
# end_base_rate_rad_s=0.01 end_base_acceleration_m_s2=0.1 end_base_angular_acceleration_rad_s2=0.2"
# --solver interior-point | ipopt: results/bench/cop_gap_base_at_rest.md, cop_gap_base_at_rest_ipopt.md)
tolerances: {foot_height_m: 0.001, foot_tilt_deg: 0.1, foot_slip_m: 0.001, foot_yaw_deg: 0.5,
             com_margin_m: 0.02}
solver: {name: ipopt, options: {linear_solver: mumps}}
