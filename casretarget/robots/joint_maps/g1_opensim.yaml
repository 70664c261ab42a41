# OpenSim (LaiUhlrich2022 / Rajagopal2016 coordinates) -> Unitree G1 29-DoF.
# q = offset + sign * scale * source [rad]. Signs and offsets verified with Pinocchio forward
# kinematics in tests/test_joint_map.py (G1: y left, z up; pitch joints about +y, so a positive
# hip/shoulder pitch swings the limb backwards and a positive ankle pitch points the toes down).
# Not mapped (hold the standing value, weight held_weight): ankle_roll (subtalar axis is
# oblique; flat feet are a contact constraint), wrists (pro_sup has no G1 counterpart).
# OpenSim joint orders differ from G1's (hip flexion-adduction-rotation vs pitch-roll-yaw):
# the map is exact for single-axis motions, approximate for combined large angles.
robot: g1
description: OpenSim human coordinates to Unitree G1 joints
held_weight: 0.1
joints:
  left_hip_pitch_joint: {source: hip_flexion_l, sign: -1}
  left_hip_roll_joint: {source: hip_adduction_l, sign: -1}
  left_hip_yaw_joint: {source: hip_rotation_l, sign: -1}
  left_knee_joint: {source: knee_angle_l, sign: 1}
  left_ankle_pitch_joint: {source: ankle_angle_l, sign: -1}
  right_hip_pitch_joint: {source: hip_flexion_r, sign: -1}
  right_hip_roll_joint: {source: hip_adduction_r, sign: 1}
  right_hip_yaw_joint: {source: hip_rotation_r, sign: 1}
  right_knee_joint: {source: knee_angle_r, sign: 1}
  right_ankle_pitch_joint: {source: ankle_angle_r, sign: -1}
  waist_yaw_joint: {source: lumbar_rotation, sign: 1}
  waist_roll_joint: {source: lumbar_bending, sign: 1}
  waist_pitch_joint: {source: lumbar_extension, sign: -1}
  left_shoulder_pitch_joint: {source: arm_flex_l, sign: -1}
  left_shoulder_roll_joint: {source: arm_add_l, sign: -1}
  left_shoulder_yaw_joint: {source: arm_rot_l, sign: -1}
  # G1 elbow = 0 is a right angle; positive extends: q = pi/2 - elbow_flex.
  left_elbow_joint: {source: elbow_flex_l, sign: -1, offset: 1.5707963267948966}
  right_shoulder_pitch_joint: {source: arm_flex_r, sign: -1}
  right_shoulder_roll_joint: {source: arm_add_r, sign: 1}
  right_shoulder_yaw_joint: {source: arm_rot_r, sign: 1}
  right_elbow_joint: {source: elbow_flex_r, sign: -1, offset: 1.5707963267948966}
