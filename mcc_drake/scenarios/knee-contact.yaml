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
  region_update: start
  region_update_time: 2.0
