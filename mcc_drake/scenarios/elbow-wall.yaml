# (A) of the paper (METHOD.md §10): lean on a 45-degree wall on the right with the right
# elbow (tactile sheet), shift the CoM 0.15 m toward the wall and walk forward in 0.2 m steps,
# re-placing the elbow between steps; then release the elbow and stand.
description: Walk forward in 0.2 m steps with the right elbow on a 45-degree wall (paper Fig. 5 A, 6)
motion: elbow_wall_walk.yaml
scene: elbow-wall
scene_params:
  # Wall surface y + z = 0.515 (through y = -0.65, as in the paper, at z = 1.165): the planned
  # elbow contacts (motion file) are on y + z = 0.509, 4 mm inside it, where the elbow pad (on
  # the posterior-lateral side of the forearm, jvrc1.py) reaches with the upper arm hanging,
  # the elbow flexed and the shoulder ~0.25 m from the wall, for CoM y = -0.09..-0.15
  # (pinocchio, see the motion header). A height error is added with
  # scene_params.wall_height_error.
  wall_y: -0.65
  elbow_height: 1.165
  # The plate reaches 0.38 m down the slope from y = -0.65, to (y, z) = (-0.38, 0.90): 7 cm
  # past the pad's lower edge, and clear of the pelvis, thighs and torso with the CoM shifted.
  wall_slope_width: 0.76
duration: 34.0
controller_start: 1.0
balance_phase_start: 32.0
controller:
  tactile_feedback: true
  # The region is decided once per contact phase from 3.0 s on (scenario clock):
  # 2.0 s after controller_start (1.0 s), as before the clock fix of issue 13.
  region:
    mode: once
    start_time: 3.0
  # Same JVRC1 gains as knee-contact.yaml (README "Tuning"): with Table I's P_L = 750 the ZMP
  # feedback gain P_L h / (m g) is 1.05 and the CoM creeps for seconds after every shift.
  stabilizer:
    position_gain: [1500.0, 1500.0, 10000.0]
    velocity_gain: [300.0, 300.0, 150.0]
  # Position weight 100: otherwise the force penalty holds the CoM between the supports.
  mpc:
    weight_c: [100.0, 100.0, 100.0]
