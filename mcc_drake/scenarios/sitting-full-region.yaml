# (C) sitting, second variant (paper Fig. 8): tactile feedback, the full sheet kept as the
# contact region. Scene, motion and the tipping argument: see sitting.yaml.
description: Seated on the hinged seat board, tactile feedback, full sheet as region (paper Fig. 8 ablation)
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
