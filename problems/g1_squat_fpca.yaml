# FPCA of symmetric vs asymmetric squats (OpenCap expert1 + subject4, real optical mocap +
# OpenSim IK) retargeted on Unitree G1 at half speed; synthesis between the class means.
# Run: casretarget fpca problems/g1_squat_fpca.yaml (reuses results/g1_squat_fpca/motions/ when
# the smoothing settings and inputs are unchanged; --no-cache smooths all 20 again: 44 s with
# the interior point below and 2 worker processes (--jobs, default the CPU count), measured on
# 2 cores at bb3f756 (65 s at d12d851), syntheses in the workers too, LOO 1.00, the 3 syntheses
# within tolerance and up in MuJoCo; ~13 min with Ipopt in one process).
name: g1_squat_fpca
description: symmetric vs asymmetric squats (expert1 + subject4) on G1
robot: g1
joint_map: g1_opensim
dt: 0.01
slowdown: 2.0
n_basis: 30
tolerances: {foot_height_m: 0.001, foot_tilt_deg: 0.1, foot_slip_m: 0.001, foot_yaw_deg: 0.5,
             com_margin_m: 0.02}
alignment: {method: landmark}   # or linear
# Within-subject, standardised FPCA: with grand centring FPC1 (76 %) separates the two subjects
# (elbow/shoulder carriage), not the classes (LOO nearest-centroid accuracy 0.55 / 0.40 with 2 / 3
# FPCs); subtracting each subject's mean motion and weighting every joint by 1/sd^2 gives 1.00.
# Subjects = the recording's folder (opencap_lab_expert1, opencap_lab_subject4).
centring: subject               # default grand
standardise: true               # default false; sd floor 0.1 x median (standardise_floor)
classes:
  symmetric: [mocap:opencap_lab_expert1/squats1.mot, mocap:opencap_lab_subject4/squats1_ik.mot]
  asymmetric: [mocap:opencap_lab_expert1/squatsAsym1.mot,
               mocap:opencap_lab_subject4/squatsAsym1_ik.mot]
synthesis: {pair: [symmetric, asymmetric], u: [0.3, 0.5, 0.7], variance: 0.99}
# casretarget's interior point: the same objective as Ipopt within 1e-6 relative, ~5x faster
# (results/bench/speed.md); LOO nearest-centroid accuracy 1.00 with 2 FPCs either way.
solver: {name: interior-point}
