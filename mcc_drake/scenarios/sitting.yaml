# (C) of the paper (METHOD.md §10, Fig. 8): seated with both thighs on a 0.12 m deep seat board
# that rotates in pitch on a spring-damper hinge (100 N m/rad, 200 N m s/rad, +-0.5 rad), feet
# on the ground. The board carries only the rear 2/3 of each thigh sheet, so the planned
# full-sheet polygon overestimates the real contact. The robot starts seated (the motion's
# initial_configuration); the controller starts at controller_start. This file is the paper's
# third variant: tactile feedback with the contact region updated from the sheets at controller
# start (sitting-no-tactile.yaml and sitting-full-region.yaml are the other two).
description: Seated on a hinged spring-damper seat board, tactile feedback + region update (paper Fig. 8)
motion: sitting.yaml
scene: sitting
# The motion file's seat (its header): top face centred at (-0.28, 0, 0.42), 0.12 x 0.40 x
# 0.02 m, hinged under its centre.
scene_params:
  seat_height: 0.42
  board_offset_x: 0.0
  hinge_stiffness: 100.0
  hinge_damping: 200.0
  hinge_range: 0.5
scene_vectors:
  hinge_xy: [-0.28, 0.0]
  board_size: [0.12, 0.40, 0.02]
duration: 8.0
controller_start: 2.0
balance_phase_start: 4.0
controller:
  tactile_feedback: true
  # The region is decided once per contact phase from 4.0 s on (scenario clock):
  # 2.0 s after controller_start (2.0 s), as before the clock fix of issue 13.
  region:
    mode: once
    start_time: 4.0
  # Same JVRC1 gains as knee-contact.yaml (README "Tuning"): P_L = 750 gives a ZMP feedback
  # gain of ~1 for the light JVRC1.
  stabilizer:
    position_gain: [1500.0, 1500.0, 10000.0]
    velocity_gain: [300.0, 300.0, 150.0]
  mpc:
    weight_c: [100.0, 100.0, 100.0]
