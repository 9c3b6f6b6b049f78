# (A) Elbow-wall walk (METHOD.md §10): walk forward with the right elbow on a 45-degree wall.
#
# Scene assumed (`scene` values below): a wall on the robot's right, inclined 45 degrees, whose
#   surface is the plane y + z = 0.40 (it passes through y = -0.65 at z = 1.05, and through the
#   elbow contacts at (x, -0.62, 1.02)); its normal into the robot is (0, 0.7071, 0.7071). It
#   spans x in [-0.2, 1.4]. The robot starts from jvrc1.initial_configuration() (feet at
#   y = +-0.096, sole centres at x = 0).
# Reachability (pinocchio damped least-squares IK on JVRC1, both soles fixed, CoM at y = -0.15):
#   the elbow pad reaches the plane near (0.25..0.29, -0.61..-0.63, 1.00..1.02) with the arm
#   raised forward (R_SHOULDER_P ~ -1.35, R_ELBOW_P ~ 0), WAIST_R ~ 0.85 and knees ~ 1.0 rad.
#   JVRC1's arm is short for this wall: lower walls run out of reach first.
# Revised (closed loop): with joint limits, the plane y + z = 0.40 is out of reach while the
#   CoM is still over the right foot (y >= -0.12; the pad stays 3 cm short), so the contacts
#   are on y + z = 0.44, at (x, -0.57, 1.01), and the scenario raises the wall to match
#   (elbow_height 1.09); the CoM goes to y = -0.09 (over the right sole's edge) for the reach.
# Elbow frame: rpy (3 pi/4, 0, 0): x along the forearm (forward), z = (0, -0.707, -0.707) into
#   the wall. Sequence: place the elbow, shift the CoM 0.15 m toward the wall, then three cycles
#   of {right step 0.2 m, left step 0.2 m, CoM back over the feet, elbow re-placed 0.2 m
#   forward, CoM back toward the wall}; finally release the elbow and stand.
name: elbow_wall_walk
description: Walk forward 0.6 m in 0.2 m steps with the right elbow on a 45-degree wall.
duration: 24.0
# The robot starts standing with the right arm already raised forward, the forearm's outer
# side facing the wall in the contact orientation (pinocchio least squares on the arm joints,
# standing body): with the arm hanging, the elbow swing turns the forearm while it nears the
# wall and the hand hits the wall's lower edge (closed loop: unplanned R_WRIST_Y_S contact).
initial_configuration:
  joints: {R_SHOULDER_P: -1.369, R_SHOULDER_R: 0.175, R_SHOULDER_Y: -0.766, R_ELBOW_P: -0.265}
scene:
  wall_point: [0.0, -0.65, 1.05]       # [m] a point of the wall surface
  wall_normal: [0.0, 0.70710678, 0.70710678]  # unit normal into the robot
  wall_x_range: [-0.2, 1.4]            # [m]
  step_length: [0.2]                   # [m]
com:
  targets:
    - {time: 0.0, position: [0.017, 0.015, 0.92]}   # initial_configuration's CoM (arm raised)
    - {time: 1.0, position: [0.000, -0.09, 0.83]}
    - {time: 3.5, position: [0.000, -0.15, 0.84]}
    - {time: 6.4, position: [0.100, -0.15, 0.84]}
    - {time: 8.0, position: [0.200, -0.08, 0.85]}
    - {time: 9.7, position: [0.200, -0.15, 0.84]}
    - {time: 11.4, position: [0.300, -0.15, 0.84]}
    - {time: 13.0, position: [0.400, -0.08, 0.85]}
    - {time: 14.7, position: [0.400, -0.15, 0.84]}
    - {time: 16.4, position: [0.500, -0.15, 0.84]}
    - {time: 18.0, position: [0.600, -0.08, 0.85]}
    - {time: 19.7, position: [0.600, -0.15, 0.84]}
    - {time: 20.0, position: [0.600, -0.08, 0.85]}
    - {time: 21.5, position: [0.586, 0.00, 0.88]}
limbs:
  right_foot:
    initial_contact: {position: [0.0, -0.096, 0.0], rpy: [3.14159265, 0.0, 0.0]}
    commands:
      - {action: remove, start: 5.0, end: 5.2}
      - {action: add, start: 5.2, end: 6.2, contact: {position: [0.20, -0.096, 0.0], rpy: [3.14159265, 0.0, 0.0]}}
      - {action: remove, start: 10.0, end: 10.2}
      - {action: add, start: 10.2, end: 11.2, contact: {position: [0.40, -0.096, 0.0], rpy: [3.14159265, 0.0, 0.0]}}
      - {action: remove, start: 15.0, end: 15.2}
      - {action: add, start: 15.2, end: 16.2, contact: {position: [0.60, -0.096, 0.0], rpy: [3.14159265, 0.0, 0.0]}}
  left_foot:
    initial_contact: {position: [0.0, 0.096, 0.0], rpy: [3.14159265, 0.0, 0.0]}
    commands:
      - {action: remove, start: 6.6, end: 6.8}
      - {action: add, start: 6.8, end: 7.8, contact: {position: [0.20, 0.096, 0.0], rpy: [3.14159265, 0.0, 0.0]}}
      - {action: remove, start: 11.6, end: 11.8}
      - {action: add, start: 11.8, end: 12.8, contact: {position: [0.40, 0.096, 0.0], rpy: [3.14159265, 0.0, 0.0]}}
      - {action: remove, start: 16.6, end: 16.8}
      - {action: add, start: 16.8, end: 17.8, contact: {position: [0.60, 0.096, 0.0], rpy: [3.14159265, 0.0, 0.0]}}
  right_elbow:
    # Elbow-pad frame in the initial configuration (FK; the arm is held until the swing).
    initial_pose: {position: [0.311, -0.212, 1.270], rpy: [2.3524, 0.0119, -0.0108]}
    commands:
      - action: add
        start: 1.0
        end: 3.0
        contact: {position: [0.25, -0.57, 1.01], rpy: [2.35619449, 0.0, 0.0], tactile: true}
        swing: {withdraw_ratio: 0.05, withdraw_offset: 0.0, mid_offset: 0.05}
      - {action: remove, start: 8.4, end: 8.6}
      - action: add
        start: 8.6
        end: 9.6
        contact: {position: [0.45, -0.57, 1.01], rpy: [2.35619449, 0.0, 0.0], tactile: true}
        swing: {mid_offset: 0.05}
      - {action: remove, start: 13.4, end: 13.6}
      - action: add
        start: 13.6
        end: 14.6
        contact: {position: [0.65, -0.57, 1.01], rpy: [2.35619449, 0.0, 0.0], tactile: true}
        swing: {mid_offset: 0.05}
      - {action: remove, start: 18.4, end: 18.6}
      - action: add
        start: 18.6
        end: 19.6
        contact: {position: [0.85, -0.57, 1.01], rpy: [2.35619449, 0.0, 0.0], tactile: true}
        swing: {mid_offset: 0.05}
      # Release the elbow and bring the arm back beside the body.
      - action: remove
        start: 20.5
        end: 22.0
        pose: {position: [0.605, -0.376, 1.024], rpy: [1.1498, 0.9243, -0.3687]}
