# (C) Sitting (METHOD.md §10 C, paper Fig. 5 C / Fig. 8): seated on both thighs only, on a seat
# board that rotates in pitch on a spring-damper hinge; the feet hang free (they are no
# contacts of the motion).
#
# Scene (models/scenes.py SittingScene defaults, the reference's seat): board 0.10 m deep
#   (x in [0.15, 0.25]), 0.50 m wide, 0.02 m thick, 10 kg, top face at z = 0.735, hinged in
#   pitch through its centre (0.2, 0, 0.725): 100 N m/rad, 200 N m s/rad, armature 100 kg m^2,
#   +-0.5 rad.
# Seated configuration (Pinocchio/URDF conventions): base (PELVIS_S) at (0, 0, 0.8), level;
#   hips -1.5708 (thighs horizontal), knees 1.0 (shins 0.57 rad forward of vertical), ankles 0,
#   WAIST_P 0.3 (torso leaning slightly forward), shoulders pitched -0.5 (arms forward, hands
#   outside the board at y = +-0.38), the other joints as in INITIAL_JOINT_POSITIONS. Then:
#   - the thigh sheets' centres (contact frames) are at (0.2, +-0.096, 0.735), over the board
#     centre as in the reference: each sheet's cells (and its pad, models/jvrc1.py) span
#     x in [0.119, 0.281] (+-0.081 m), the board supports only its middle x in [0.15, 0.25]
#     (sheet frame x in [-0.05, 0.05], 62 %, both board edges inside the cell area, so the
#     sheet measures the whole support): the full-sheet polygon planned below (the reference's
#     full-sheet size, +-0.09 x +-0.03) overestimates the real contact at both ends, the
#     paper's partial thigh contact (the reference plans the board-sized +-0.05 x +-0.03);
#   - the CoM is at (0.1994, 0, 0.9292), over the hinge (the reference's target: (0.2, 0, 1.0)),
#     h = 0.204 m above it: the weight's tipping stiffness m g h = 62.4 * 9.81 * 0.204 =
#     125 N m/rad exceeds the spring's 100 N m/rad, so the seat is unstable unless the thigh
#     CoP is controlled (the reference: 0.27 m, ~165 N m/rad; this JVRC1 model seated has its
#     CoM lower). With the damping and armature the unstable mode is slow: time constant
#     ~ 200 / (125 - 100) = 8 s for the board alone;
#   - the lowest point of the feet is 0.36 m above the floor, and still 0.21 m at +-0.5 rad of
#     board tilt (the robot rotated rigidly about the hinge): the feet never touch it;
#   - the pelvis box (x in [-0.1, 0.1]) is behind the board and 1 cm above its top.
# The simulation starts seated; the controller starts at the scenario's controller_start
#   (the motion clock starts there). The motion holds this posture.
name: sitting
description: Stay seated and balanced on both thighs on a rotatable seat board, feet hanging.
duration: 10.0
scene:
  seat_board_top_center: [0.2, 0.0, 0.735]    # [m] in W
  seat_board_size: [0.10, 0.50, 0.02]         # [m] depth x, width y, thickness z
  seat_hinge_stiffness: [100.0]               # [N m/rad]
  seat_hinge_damping: [200.0]                 # [N m s/rad]
  seat_hinge_range: [-0.5, 0.5]               # [rad]
# The simulated robot and the controller both start here.
initial_configuration:
  base_position: [0.0, 0.0, 0.8]
  base_rpy: [0.0, 0.0, 0.0]
  joints: {R_HIP_P: -1.5708, R_KNEE: 1.0, R_ANKLE_P: 0.0, L_HIP_P: -1.5708, L_KNEE: 1.0,
           L_ANKLE_P: 0.0, WAIST_P: 0.3, R_SHOULDER_P: -0.5, L_SHOULDER_P: -0.5}
com:
  targets:
    - {time: 0.0, position: [0.2, 0.0, 0.929], rpy: [0.0, 0.0, 0.0]}
limbs:
  right_thigh:
    # rpy (pi, 0, 0): frame x along the thigh towards the knee, z down out of the back of the thigh.
    initial_contact:
      position: [0.2, -0.096, 0.735]
      rpy: [3.14159265, 0.0, 0.0]
      vertices: [[0.09, 0.03], [-0.09, 0.03], [-0.09, -0.03], [0.09, -0.03]]  # the full sheet
      mu: 1.0
      tactile: true
  left_thigh:
    initial_contact:
      position: [0.2, 0.096, 0.735]
      rpy: [3.14159265, 0.0, 0.0]
      vertices: [[0.09, 0.03], [-0.09, 0.03], [-0.09, -0.03], [0.09, -0.03]]
      mu: 1.0
      tactile: true
