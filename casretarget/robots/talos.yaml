# PAL TALOS (reduced, box feet) from the example-robot-data wheel.
name: talos
urdf: example-robot-data://talos_data/robots/talos_reduced_box.urdf
srdf: example-robot-data://talos_data/srdf/talos.srdf
# Each foot's collision is a 0.21 x 0.13 x 0.02 m box: the sole is its bottom face.
feet:
  left: leg_left_6_link
  right: leg_right_6_link
torso: torso_2_link
# Standing posture: the SRDF group state of this name.
standing: half_sitting
gains:
  - {match: leg, kp: 2000.0, kd: 150.0}
  - {match: torso, kp: 2000.0, kd: 150.0}
  - {match: arm, kp: 300.0, kd: 6.0}
  - {match: head, kp: 100.0, kd: 2.0}
# Keypoint input (input.keypoints): robot frame per human keypoint, optional offset in that
# frame [m], weights of the squared position error (weight), of the unit direction of the
# segment ending at the keypoint (direction_weight) and of the pelvis rotation
# (orientation_weight); see casretarget/robots/keypoint_ik.py.
keypoints:
  # pelvis = mid hip centres (the trunk direction runs from it to the neck); TALOS's three
  # hip axes meet at the origin of leg_*_1_link.
  pelvis: {frame: base_link, offset: [-0.02, 0.0, -0.271], weight: 0.0, direction_weight: 0.0,
           orientation_weight: 0.3}
  neck: {frame: torso_2_link, offset: [0.0, 0.0, 0.25], weight: 0.0, direction_weight: 0.5}
  hip_l: {frame: leg_left_1_link}
  hip_r: {frame: leg_right_1_link}
  knee_l: {frame: leg_left_4_link}
  knee_r: {frame: leg_right_4_link}
  ankle_l: {frame: leg_left_5_link}
  ankle_r: {frame: leg_right_5_link}
  heel_l: {frame: left_sole, offset: [-0.09, 0.0, 0.0], weight: 0.3}
  heel_r: {frame: right_sole, offset: [-0.09, 0.0, 0.0], weight: 0.3}
  toe_l: {frame: left_sole, offset: [0.1, 0.0, 0.0], weight: 0.3, direction_weight: 0.5}
  toe_r: {frame: right_sole, offset: [0.1, 0.0, 0.0], weight: 0.3, direction_weight: 0.5}
  # Arms held (weight 0): following the human's arm directions swung TALOS's heavy arms by
  # up to 1.7 rad at the shoulder during the expert1 squat and it fell in MuJoCo at 3.5 s.
  shoulder_l: {frame: arm_left_2_link, weight: 0.0, direction_weight: 0.0}
  shoulder_r: {frame: arm_right_2_link, weight: 0.0, direction_weight: 0.0}
  elbow_l: {frame: arm_left_4_link, weight: 0.0, direction_weight: 0.0}
  elbow_r: {frame: arm_right_4_link, weight: 0.0, direction_weight: 0.0}
  wrist_l: {frame: arm_left_6_link, weight: 0.0, direction_weight: 0.0}
  wrist_r: {frame: arm_right_6_link, weight: 0.0, direction_weight: 0.0}
