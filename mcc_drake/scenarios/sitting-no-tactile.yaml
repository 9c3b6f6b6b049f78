# (C) sitting, first variant: see sitting.yaml for the scene and the motion.
description: Seated on the hinged seat board without tactile feedback (paper Fig. 8 ablation)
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
  # The paper's first variant: no tactile feedback, the planned (full-sheet) region.
  tactile_feedback: false
  # Mode off: the planned (full-sheet) polygon is kept; start_time (scenario clock) as in
  # sitting.yaml.
  region:
    mode: off
    start_time: 4.0
  # Same JVRC1 gains as knee-contact.yaml (README "Tuning"): P_L = 750 gives a ZMP feedback
  # gain of ~1 for the light JVRC1.
  stabilizer:
    position_gain: [1500.0, 1500.0, 10000.0]
    velocity_gain: [300.0, 300.0, 150.0]
  mpc:
    weight_c: [100.0, 100.0, 100.0]
