# (B) of the paper (METHOD.md §10): from double support, shift the CoM over the right foot,
# lift the left foot, place the left knee on a 0.35 m block, balance on the right foot and the
# left knee; a push without a time acts at balance_phase_start.
description: Stand on the right foot with the left knee on a 0.35 m block (paper Fig. 5 B, 7)
motion: knee_contact.yaml
scene: knee-contact
scene_params:
  block_height: 0.35
duration: 11.0
controller_start: 1.0
balance_phase_start: 8.0
controller:
  tactile_feedback: true
  # The region is decided once per contact phase from 3.0 s on (scenario clock):
  # 2.0 s after controller_start (1.0 s), as before the clock fix of issue 13.
  region:
    mode: once
    start_time: 3.0
  # JVRC1 is light (62 kg, CoM 0.86 m): with Table I's P_L = 750 the ZMP feedback gain
  # P_L h / (m g) is 1.05, barely above the neutral 1, and the CoM creeps for seconds.
  # 1500 (gain 2.1) with D_L = 300 settles it; see README "Tuning".
  stabilizer:
    position_gain: [1500.0, 1500.0, 10000.0]
    velocity_gain: [300.0, 300.0, 150.0]
  # Position weight 100: with w_lambda = 5e-6 the force penalty otherwise holds the CoM
  # between the feet (at 60 % of a shift over one foot with weight 10).
  mpc:
    weight_c: [100.0, 100.0, 100.0]
