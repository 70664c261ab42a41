# OpenSim (LaiUhlrich2022 / Rajagopal2016 coordinates) -> PAL TALOS (reduced).
# q = offset + sign * scale * source [rad]. Signs verified with Pinocchio forward kinematics
# in tests/test_joint_map.py. Legs: 1 = hip yaw (z), 2 = hip roll (x), 3 = hip pitch (y),
# 4 = knee (y), 5 = ankle pitch (y), 6 = ankle roll (x).
# Shoulder: TALOS arm_1 (z) sits 0.136 m medial of the shoulder, so turning it swings the
# whole arm about the torso: shoulder flexion of a hanging arm has no linear map and is not
# mapped (arm_flex_* unused). arm_1 is fixed at 0 so that arm_2 (x) is pure abduction.
# Not mapped (hold the standing value): leg_*_6 (ankle roll), arm_*_5..7 (wrist), grippers,
# head; no torso roll exists (lumbar_bending unused).
robot: talos
description: OpenSim human coordinates to TALOS joints
held_weight: 0.1
joints:
  leg_left_1_joint: {source: hip_rotation_l, sign: -1}
  leg_left_2_joint: {source: hip_adduction_l, sign: -1}
  leg_left_3_joint: {source: hip_flexion_l, sign: -1}
  leg_left_4_joint: {source: knee_angle_l, sign: 1}
  leg_left_5_joint: {source: ankle_angle_l, sign: -1}
  leg_right_1_joint: {source: hip_rotation_r, sign: 1}
  leg_right_2_joint: {source: hip_adduction_r, sign: 1}
  leg_right_3_joint: {source: hip_flexion_r, sign: -1}
  leg_right_4_joint: {source: knee_angle_r, sign: 1}
  leg_right_5_joint: {source: ankle_angle_r, sign: -1}
  torso_1_joint: {source: lumbar_rotation, sign: 1}
  torso_2_joint: {source: lumbar_extension, sign: -1}
  arm_left_1_joint: {value: 0.0}
  arm_left_2_joint: {source: arm_add_l, sign: -1}
  arm_left_3_joint: {source: arm_rot_l, sign: -1}
  arm_left_4_joint: {source: elbow_flex_l, sign: -1}
  arm_right_1_joint: {value: 0.0}
  arm_right_2_joint: {source: arm_add_r, sign: 1}
  arm_right_3_joint: {source: arm_rot_r, sign: 1}
  arm_right_4_joint: {source: elbow_flex_r, sign: -1}
