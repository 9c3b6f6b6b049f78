# (C) sitting, first variant (paper Fig. 8): no tactile data at all (no tactile force
# feedback, no region update). Scene, motion and the tipping argument: see sitting.yaml.
description: Seated on the hinged seat board without tactile feedback (paper Fig. 8 ablation)
motion: sitting.yaml
scene: sitting
duration: 8.0
controller_start: 2.0
balance_phase_start: 2.0
controller:
  tactile_feedback: false
  region_update: "off"
  # The region is decided once, at controller start (the reference decides it when the
  # controller starts, 2.0 s).
  region_update_time: 2.0
  # Same JVRC1 gains as knee-contact.yaml (README "Tuning"): P_L = 750 gives a ZMP feedback
  # gain of ~1 for the light JVRC1.
  stabilizer:
    position_gain: [1500.0, 1500.0, 10000.0]
    velocity_gain: [300.0, 300.0, 150.0]
  mpc:
    weight_c: [100.0, 100.0, 100.0]
