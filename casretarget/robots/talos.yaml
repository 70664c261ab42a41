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
