# One repetition of the 200 Hz deep-squat trial `DLS01` (real mocap + OpenSim IK in radians,
# knees to 117 deg) on TALOS, resampled to 100 Hz, at half speed.
name: talos_deep_squat
description: DLS01 deep squat (200 Hz), repetition 1, on TALOS (real data)
robot: talos
input:
  file: mocap:addbio_uploads_misc/DLS01_ik.mot
  joint_map: talos_opensim
  repetition: 1
  slowdown: 2.0
dt: 0.01
n_basis: 30
tolerances: {foot_height_m: 0.001, foot_tilt_deg: 0.1, foot_slip_m: 0.001, foot_yaw_deg: 0.5,
             com_margin_m: 0.05,
             end_velocity_rad_s: 0.05, end_acceleration_rad_s2: 0.15}
solver: {name: interior-point}
