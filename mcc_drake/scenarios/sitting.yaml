# (C) of the paper (METHOD.md §10 C, Fig. 5 C, Fig. 8): seated on both thighs only (the feet
# hang free) on a seat board that rotates in pitch on a spring-damper hinge (100 N m/rad,
# 200 N m s/rad, armature 100 kg m^2, +-0.5 rad), the reference's seat (models/scenes.py
# SittingScene defaults; geometry in motions/sitting.yaml). The board (0.10 m deep) supports
# only the middle 62 % of each thigh sheet, so the planned full-sheet polygon overestimates
# the real contact. The seated CoM is h = 0.204 m over the hinge: m g h = 62.4 * 9.81 * 0.204 =
# 125 N m/rad > k = 100 N m/rad, so the board tips unless the thigh CoP is actively controlled.
# The robot starts seated (the motion's initial_configuration); the controller starts at
# controller_start. This file is the paper's third variant: tactile feedback with the contact
# region updated from the sheets when the controller starts (sitting-no-tactile.yaml and
# sitting-full-region.yaml are the other two; `mcc-drake compare sitting` runs all three).
description: Seated on thighs only on a hinged spring-damper board, tactile feedback + region update (paper Fig. 8)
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
  # The default settling window (region.settle_time 0.5 s at full plan weight) applies: the
  # robot starts seated and the servos hold it still meanwhile, so the region is decided at
  # 0.5 s from the resting load, before the motion clock starts at controller_start.
  region:
    mode: once
    start_time: 0.0
  # Same JVRC1 gains as knee-contact.yaml (README "Tuning"): P_L = 750 gives a ZMP feedback
  # gain of ~1 for the light JVRC1.
  stabilizer:
    position_gain: [1500.0, 1500.0, 10000.0]
    velocity_gain: [300.0, 300.0, 150.0]
  mpc:
    weight_c: [100.0, 100.0, 100.0]
