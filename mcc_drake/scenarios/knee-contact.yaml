# (B) of the paper (METHOD.md §10): from double support, shift the CoM over the right foot,
# lift the left foot, place the left knee on a 0.35 m block, balance on the right foot and the
# left knee; a push without a time acts at balance_phase_start.
description: Stand on the right foot with the left knee on a 0.35 m block (paper Fig. 5 B, 7)
motion: knee_contact.yaml
scene: knee-contact
scene_params:
  block_height: 0.35
  # No hand bar: the reference motion holds a bar with the right hand during the transition
  # (released before the balancing phase); this motion makes no grasp, so the bar would only
  # be an obstacle: in the balancing posture the torso (WAIST_R_S) is 0.20 m behind it and
  # overlaps it sideways (bar y in [-0.55, -0.15], torso y >= -0.19), and every front push
  # of 120 N or more ended with the torso on the bar (docs/results.md before issue 13), so
  # the front limit measured the bar's place, not the controller.
  bar_length: 0.0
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
  # The disturbance observer (an addition to the paper, README "Tuning"): the knee pad's
  # normal is vertical, so a horizontal push is observable from the foot F/T and the knee
  # sheet (the sheet's misreading shows in the vertical residual, which gates it). Measured:
  # +120 N at 8.0 s is withstood with tactile feedback (it fell at 9.8 s without the
  # observer); without any push it compensates nothing in the balancing phase. Off by
  # default elsewhere: in the elbow-wall walk (stepping with the elbow sliding on the wall)
  # its residual without any push is 20-25 N rms with 60-80 N peaks.
  disturbance:
    enabled: true
  stabilizer:
    position_gain: [1500.0, 1500.0, 10000.0]
    velocity_gain: [300.0, 300.0, 150.0]
  # Position weight 100: with w_lambda = 5e-6 the force penalty otherwise holds the CoM
  # between the feet (at 60 % of a shift over one foot with weight 10).
  mpc:
    weight_c: [100.0, 100.0, 100.0]
