# OpenSim (LaiUhlrich2022 / Rajagopal2016 coordinates) -> JVRC-1.
# q = offset + sign * scale * source [rad]. JVRC-1 follows REP 103 (x forward, y left, z up)
# with pitch joints about +y, roll about +x, yaw about +z, like G1: a positive hip/shoulder
# pitch swings the limb backwards, a positive knee flexes, a positive ankle pitch points the
# toes down, JVRC-1's elbow is straight at 0 and flexes negatively. Directions are checked with
# Pinocchio forward kinematics in tests/test_joint_map.py.
# Not mapped (hold the standing value, weight held_weight): ankle roll (subtalar axis is
# oblique; flat feet are a contact constraint), forearm yaw and wrists, neck, fingers.
robot: jvrc1
description: OpenSim human coordinates to JVRC-1 joints
held_weight: 0.1
joints:
  L_HIP_P: {source: hip_flexion_l, sign: -1}
  L_HIP_R: {source: hip_adduction_l, sign: -1}
  L_HIP_Y: {source: hip_rotation_l, sign: -1}
  L_KNEE: {source: knee_angle_l, sign: 1}
  L_ANKLE_P: {source: ankle_angle_l, sign: -1}
  R_HIP_P: {source: hip_flexion_r, sign: -1}
  R_HIP_R: {source: hip_adduction_r, sign: 1}
  R_HIP_Y: {source: hip_rotation_r, sign: 1}
  R_KNEE: {source: knee_angle_r, sign: 1}
  R_ANKLE_P: {source: ankle_angle_r, sign: -1}
  WAIST_Y: {source: lumbar_rotation, sign: 1}
  WAIST_R: {source: lumbar_bending, sign: 1}
  WAIST_P: {source: lumbar_extension, sign: -1}
  L_SHOULDER_P: {source: arm_flex_l, sign: -1}
  L_SHOULDER_R: {source: arm_add_l, sign: -1}
  L_SHOULDER_Y: {source: arm_rot_l, sign: -1}
  L_ELBOW_P: {source: elbow_flex_l, sign: -1}
  R_SHOULDER_P: {source: arm_flex_r, sign: -1}
  R_SHOULDER_R: {source: arm_add_r, sign: 1}
  R_SHOULDER_Y: {source: arm_rot_r, sign: 1}
  R_ELBOW_P: {source: elbow_flex_r, sign: -1}
