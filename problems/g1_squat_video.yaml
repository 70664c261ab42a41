# One repetition of the OpenCap video squat (`squats1_videoAndMocap`, ~1.1 s per squat) on G1,
# slowed down automatically: the smallest factor >= 1 at which the joint speed, torque and
# balance limits hold.
name: g1_squat_video
description: OpenCap video squat, repetition 1, on G1, automatic slow-down (real data)
robot: g1
input:
  file: mocap:opencap_video_squat/squats1_videoAndMocap.mot
  joint_map: g1_opensim
  repetition: 1
  slowdown: auto
dt: 0.01
n_basis: 30
# The whole-body dynamics rows on (torque_ratio, cop_margin_m), as in g1_squat_asym: on the
# default constraint samples the plan without them puts a sole's own CoP 5.7 mm outside its
# sole, and the simulated one on its edge (0.0 mm); with them (one lagged round, 29 + 17
# iterations, 1.6 -> 2.8 s): plan 9.9 mm inside, simulated 4.6 mm, support CoP margin 20.7 ->
# 23.9 mm, CoP prediction 8.1 -> 6.3 mm, tracking 0.0772 -> 0.0786 rad
# (python tools/bench_dynamics.py at ff103e8: results/bench/dynamics.md, the two
# g1_squat_video rows).
tolerances: {foot_height_m: 0.001, foot_tilt_deg: 0.1, foot_slip_m: 0.001, foot_yaw_deg: 0.5,
             com_margin_m: 0.02,
             end_velocity_rad_s: 0.05, end_acceleration_rad_s2: 0.15,
             torque_ratio: 0.9, cop_margin_m: 0.01}
solver: {name: interior-point}
