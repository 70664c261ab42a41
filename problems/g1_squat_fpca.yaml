# FPCA of symmetric vs asymmetric squats (OpenCap expert1 + subject4, real optical mocap +
# OpenSim IK) retargeted on Unitree G1 at half speed; synthesis between the class means.
# Run: casretarget fpca problems/g1_squat_fpca.yaml
name: g1_squat_fpca
description: symmetric vs asymmetric squats (expert1 + subject4) on G1
robot: g1
joint_map: g1_opensim
dt: 0.01
slowdown: 2.0
n_basis: 30
tolerances: {foot_height_m: 0.001, foot_tilt_deg: 0.5, foot_slip_m: 0.001, foot_yaw_deg: 0.5,
             com_margin_m: 0.02}
alignment: {method: landmark}   # or linear
classes:
  symmetric: [mocap:opencap_lab_expert1/squats1.mot, mocap:opencap_lab_subject4/squats1_ik.mot]
  asymmetric: [mocap:opencap_lab_expert1/squatsAsym1.mot,
               mocap:opencap_lab_subject4/squatsAsym1_ik.mot]
synthesis: {pair: [symmetric, asymmetric], u: [0.3, 0.5, 0.7], variance: 0.99}
