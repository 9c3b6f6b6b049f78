# (C) of the paper (METHOD.md §10 C, Fig. 5 C, Fig. 8): seated on both thighs only (the feet
# hang free) on a seat board that rotates in pitch on a spring-damper hinge (100 N m/rad,
# 200 N m s/rad, armature 100 kg m^2, +-0.5 rad), the reference's seat (models/scenes.py
# SittingScene defaults; geometry in motions/sitting.yaml). The board (0.10 m deep) supports
# only the middle 56 % of each thigh sheet, so the planned full-sheet polygon overestimates
# the real contact. The seated CoM is h = 0.204 m over the hinge: m g h = 62.4 * 9.81 * 0.204 =
# 125 N m/rad > k = 100 N m/rad, so the board tips unless the thigh CoP is actively controlled.
# The robot starts seated (the motion's initial_configuration); the controller starts at
# controller_start. This file is the paper's third variant: tactile feedback with the contact
# region updated from the sheets when the controller starts (sitting-no-tactile.yaml and
# sitting-full-region.yaml are the other two; `mcc-drake compare sitting` runs all three).
description: Seated on thighs only on a hinged spring-damper board, tactile feedback + region update (paper Fig. 8)
motion: sitting.yaml
scene: sitting
# 15 s: without tactile data the board tips slowly (hinge damping, armature) and the robot
# falls backward at ~14 s.
duration: 15.0
controller_start: 2.0
balance_phase_start: 2.0
controller:
  tactile_feedback: true
  # The sheet health check (controller.tactile.health, issue 14) is off for the seat: its
  # premise, that a sheet sees most of its link's contact, does not hold here. The thigh
  # pads of this model are wider than their sheets (0.10 vs 0.08 m) and rock on the board's
  # edge, so the sheets legitimately read 1-60 % of the balance's 300-600 N per thigh (a
  # total-force check cannot tell that from a fault and degraded a healthy sheet at 3.2 s,
  # after which the seat tilted 2.5 deg). The paper's three variants are compared without it.
  tactile:
    health:
      enabled: false
  # The region is decided at the first tick with enough loaded cells from start_time 0 on
  # (scenario clock): the robot starts seated and still and every stage of this controller
  # (estimator, MPC, damping, IK) runs from t = 0 (controller_start only starts the motion
  # clock), so this is the controller's initiation, where the reference decides it. Deciding
  # at 2.0 s instead would run the full-sheet variant's first 2 s, in which the thigh
  # contacts are already lost (README "Sitting").
  # settle_time 0: the settling window after a touch-down (region.settle_time, 0.5 s by
  # default) waits out an impact; the seated robot has no touch-down, its thighs rest on the
  # board from t = 0, so the region is decided from that resting load at the first tick. (The
  # thigh sheets' reading then alternates between ~1 N and ~150 N while the rigid pads rock on
  # the board's edge: a load that never becomes steady enough for the settled-window
  # confidence, so with the default the region is never decided.)
  region:
    mode: once
    start_time: 0.0
    settle_time: 0.0
  # Same JVRC1 gains as knee-contact.yaml (README "Tuning"): P_L = 750 gives a ZMP feedback
  # gain of ~1 for the light JVRC1.
  stabilizer:
    position_gain: [1500.0, 1500.0, 10000.0]
    velocity_gain: [300.0, 300.0, 150.0]
  mpc:
    weight_c: [100.0, 100.0, 100.0]
