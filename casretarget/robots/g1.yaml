# Unitree G1 (29 DoF, rev 1.0) from the example-robot-data wheel.
name: g1
urdf: example-robot-data://g1_description/urdf/g1_29dof_rev_1_0.urdf
# Each foot: the link that touches the ground. G1 touches with four 5 mm spheres per foot:
# the sole frame and rectangle are derived from them (see casretarget/robot.py).
feet:
  left: left_ankle_roll_link
  right: right_ankle_roll_link
# Link whose tilt decides "fell" in simulation.
torso: torso_link
# Standing posture [rad]; unnamed joints are 0. Knees slightly bent, as G1 stands.
standing:
  left_hip_pitch_joint: -0.1
  left_knee_joint: 0.3
  left_ankle_pitch_joint: -0.2
  right_hip_pitch_joint: -0.1
  right_knee_joint: 0.3
  right_ankle_pitch_joint: -0.2
  left_shoulder_roll_joint: 0.2
  right_shoulder_roll_joint: -0.2
  left_elbow_joint: 0.9
  right_elbow_joint: 0.9
# Position-servo gains for the MuJoCo check: kp [N m/rad], kd [N m s/rad], per joint-name
# substring (first match wins).
gains:
  - {match: hip, kp: 600.0, kd: 20.0}
  - {match: knee, kp: 800.0, kd: 25.0}
  - {match: ankle, kp: 500.0, kd: 20.0}
  - {match: waist, kp: 600.0, kd: 20.0}
  - {match: shoulder, kp: 100.0, kd: 3.0}
  - {match: elbow, kp: 80.0, kd: 2.0}
  - {match: wrist, kp: 30.0, kd: 1.0}
# Keypoint input (input.keypoints): robot frame per human keypoint, optional offset in that
# frame [m], weights of the squared position error (weight), of the unit direction of the
# segment ending at the keypoint (direction_weight) and of the pelvis rotation
# (orientation_weight); see casretarget/robots/keypoint_ik.py.
keypoints:
  # pelvis = mid hip centres (the trunk direction runs from it to the neck); hips on the
  # hip pitch axes (G1's three hip axes do not meet: the pitch axis carries the squat).
  pelvis: {frame: pelvis, offset: [0.0, 0.0, -0.103], weight: 0.0, direction_weight: 0.0,
           orientation_weight: 0.3}
  neck: {frame: torso_link, offset: [0.0, 0.0, 0.24], weight: 0.0, direction_weight: 0.5}
  hip_l: {frame: left_hip_pitch_link, offset: [0.0, 0.052, 0.0]}
  hip_r: {frame: right_hip_pitch_link, offset: [0.0, -0.052, 0.0]}
  knee_l: {frame: left_knee_link}
  knee_r: {frame: right_knee_link}
  ankle_l: {frame: left_ankle_pitch_link}
  ankle_r: {frame: right_ankle_pitch_link}
  heel_l: {frame: left_sole, offset: [-0.085, 0.0, 0.0], weight: 0.3}
  heel_r: {frame: right_sole, offset: [-0.085, 0.0, 0.0], weight: 0.3}
  toe_l: {frame: left_sole, offset: [0.085, 0.0, 0.0], weight: 0.3, direction_weight: 0.5}
  toe_r: {frame: right_sole, offset: [0.085, 0.0, 0.0], weight: 0.3, direction_weight: 0.5}
  shoulder_l: {frame: left_shoulder_roll_link, weight: 0.0}
  shoulder_r: {frame: right_shoulder_roll_link, weight: 0.0}
  elbow_l: {frame: left_elbow_link, weight: 0.0, direction_weight: 0.3}
  elbow_r: {frame: right_elbow_link, weight: 0.0, direction_weight: 0.3}
  wrist_l: {frame: left_wrist_roll_link, weight: 0.0, direction_weight: 0.3}
  wrist_r: {frame: right_wrist_roll_link, weight: 0.0, direction_weight: 0.3}
