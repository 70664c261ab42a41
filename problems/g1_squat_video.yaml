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
tolerances: {foot_height_m: 0.001, foot_tilt_deg: 0.1, foot_slip_m: 0.001, foot_yaw_deg: 0.5,
             com_margin_m: 0.02,
             end_velocity_rad_s: 0.05, end_acceleration_rad_s2: 0.15}
solver: {name: interior-point}
