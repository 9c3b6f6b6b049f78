# (C) sitting, second variant (paper Fig. 8): tactile feedback, the full sheet kept as the
# contact region. Scene, motion and the tipping argument: see sitting.yaml.
description: Seated on the hinged seat board, tactile feedback, full sheet as region (paper Fig. 8 ablation)
motion: sitting.yaml
scene: sitting
# 35 s, one window for the three variants: long enough for the seat's unstable mode to reach
# the fall criterion. Without tactile data the board tips slowly (hinge damping and armature;
# m g h - k = 25 N m/rad against 200 N m s/rad: board-alone time constant ~8 s): base pitch
# -0.8 deg at 15 s, -3.9 at 24 s, -10.9 at 30 s, fall (tilt 30 deg) at 31.3 s (measured).
duration: 35.0
controller_start: 2.0
balance_phase_start: 2.0
controller:
  tactile_feedback: true
  # The sheet health check (controller.tactile.health) runs as in every scenario: since the
  # thigh pads are the sheets' cell area (models/jvrc1.py), the sheets carry the whole seated
  # weight (~300 N each against ~310 N planned) and a sheet reading far below the balance
  # estimate is a fault again (with the earlier pads, 0.10 x 0.20 m, wider than the sheets,
  # the thighs rested on edges no cell felt and the check had to be off).
  # The region may be decided from start_time 0 on (scenario clock): the robot starts seated
  # and still and every stage of this controller (estimator, MPC, damping, IK) runs from
  # t = 0 (controller_start only starts the motion clock), so this is the controller's
  # initiation, where the reference decides it.
  region:
    mode: off
    start_time: 0.0
  # Same JVRC1 gains as knee-contact.yaml (README "Tuning"): P_L = 750 gives a ZMP feedback
  # gain of ~1 for the light JVRC1.
  stabilizer:
    position_gain: [1500.0, 1500.0, 10000.0]
    velocity_gain: [300.0, 300.0, 150.0]
  mpc:
    weight_c: [100.0, 100.0, 100.0]
