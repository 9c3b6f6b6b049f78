# (A) of the paper (METHOD.md §10): lean on a 45-degree wall on the right with the right
# elbow (tactile sheet), shift the CoM 0.15 m toward the wall and walk forward in 0.2 m steps,
# re-placing the elbow between steps; then release the elbow and stand.
description: Walk forward in 0.2 m steps with the right elbow on a 45-degree wall (paper Fig. 5 A, 6)
motion: elbow_wall_walk.yaml
scene: elbow-wall
scene_params:
  # The planned elbow contacts are on the plane y + z = 0.44 (through y = -0.65 at z = 1.09):
  # 4 cm higher than the motion header's first design (y + z = 0.40), which JVRC1 cannot reach
  # within its joint limits with the CoM still over the right foot (pinocchio least squares,
  # see the motion header). A height error is added with scene_params.wall_height_error.
  wall_y: -0.65
  elbow_height: 1.09
duration: 25.0
controller_start: 1.0
balance_phase_start: 23.0
controller:
  tactile_feedback: true
  region_update: start
  region_update_time: 2.0
  # Same JVRC1 gains as knee-contact.yaml (README "Tuning"): with Table I's P_L = 750 the ZMP
  # feedback gain P_L h / (m g) is 1.05 and the CoM creeps for seconds after every shift.
  stabilizer:
    position_gain: [1500.0, 1500.0, 10000.0]
    velocity_gain: [300.0, 300.0, 150.0]
  # Position weight 100: otherwise the force penalty holds the CoM between the supports.
  mpc:
    weight_c: [100.0, 100.0, 100.0]
