# (C) Sitting (METHOD.md §10): seated with both thighs on a seat board, feet on the ground.
#
# Scene assumed (`scene` values below): a seat board whose top face is centred at
#   (-0.28, 0, 0.42) in W, 0.12 m deep (x in [-0.34, -0.22]), 0.40 m wide, 0.02 m thick,
#   hinged in pitch about the y axis through its centre (reference: stiffness 100 N m/rad,
#   damping 200 N m s/rad, range +-0.5 rad), on a block. It supports only the rear ~2/3 of the
#   thigh sheets (sheet x in [-0.35, -0.17]), so the planned full-sheet polygon (+-0.09 x +-0.03)
#   overestimates the real contact: the paper's contact-region-update ablation.
# Seated configuration (seated_* values; Pinocchio/URDF conventions, JOINT_NAMES order):
#   base (PELVIS_S) at (-0.46, 0, 0.485), pitched forward 0.1 rad; hips -1.671, knees 1.571,
#   ankles 0 (thighs horizontal, shins vertical, soles flat at x = 0, y = +-0.096),
#   WAIST_P 1.0 (torso leaning forward), arms as in INITIAL_JOINT_POSITIONS. Then the CoM is at
#   (-0.278, 0, 0.544), over the supported part of the thighs; the pelvis box clears the board
#   (its lowest edge is at x = -0.366, z = 0.42, behind the board).
# The simulation starts seated; the controller starts at controller_start_time (the
#   diagram offsets the motion clock by it). The motion holds this posture.
name: sitting
description: Stay seated and balanced with both thighs on a (rotatable) seat board.
duration: 10.0
scene:
  seat_board_top_center: [-0.28, 0.0, 0.42]   # [m] in W
  seat_board_size: [0.12, 0.40, 0.02]         # [m] depth x, width y, thickness z
  seat_hinge_stiffness: [100.0]               # [N m/rad]
  seat_hinge_damping: [200.0]                 # [N m s/rad]
  seat_hinge_range: [-0.5, 0.5]               # [rad]
  controller_start_time: [2.0]                # [s]
  seated_base_position: [-0.46, 0.0, 0.485]   # [m]
  seated_base_rpy: [0.0, 0.1, 0.0]            # [rad]
  seated_joint_positions: [-1.6708, 0.0, 0.0, 1.5708, 0.0, 0.0, -1.6708, 0.0, 0.0, 1.5708, 0.0,
    0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, -0.1, -0.25, 0.0, -0.5, 0.0, 0.0, 0.0, -0.1, 0.25, 0.0,
    -0.5, 0.0, 0.0, 0.0]                      # [rad]
# The simulated robot and the controller both start here (the seated_* values above).
initial_configuration:
  base_position: [-0.46, 0.0, 0.485]
  base_rpy: [0.0, 0.1, 0.0]
  joints: {R_HIP_P: -1.6708, R_KNEE: 1.5708, R_ANKLE_P: 0.0, L_HIP_P: -1.6708, L_KNEE: 1.5708,
           L_ANKLE_P: 0.0, WAIST_P: 1.0}
com:
  targets:
    - {time: 0.0, position: [-0.278, 0.0, 0.544], rpy: [0.0, 0.1, 0.0]}
limbs:
  right_foot:
    initial_contact: {position: [0.0, -0.096, 0.0], rpy: [3.14159265, 0.0, 0.0]}
  left_foot:
    initial_contact: {position: [0.0, 0.096, 0.0], rpy: [3.14159265, 0.0, 0.0]}
  right_thigh:
    # rpy (pi, 0, 0): frame x along the thigh towards the knee, z down out of the back of the thigh.
    initial_contact:
      position: [-0.26, -0.096, 0.42]
      rpy: [3.14159265, 0.0, 0.0]
      vertices: [[0.09, 0.03], [-0.09, 0.03], [-0.09, -0.03], [0.09, -0.03]]  # the full sheet
      mu: 1.0
      tactile: true
  left_thigh:
    initial_contact:
      position: [-0.26, 0.096, 0.42]
      rpy: [3.14159265, 0.0, 0.0]
      vertices: [[0.09, 0.03], [-0.09, 0.03], [-0.09, -0.03], [0.09, -0.03]]
      mu: 1.0
      tactile: true
