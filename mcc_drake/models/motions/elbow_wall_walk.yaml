# (A) Elbow-wall walk (METHOD.md §10): walk forward with the right elbow on a 45-degree wall.
#
# Elbow pad (jvrc1.py): on the POSTERIOR-LATERAL side of the forearm, normal (-0.707, -0.707, 0)
#   in R_ELBOW_P_S. A purely lateral pad cannot be used on this wall: the upper arm direction in
#   R_ELBOW_P_S is (sin e, 0, cos e) for every elbow angle e, perpendicular to a lateral normal,
#   so with the pad on the wall the upper arm lies along the wall and its capsule touches it
#   (closed loop: "unplanned contact of R_SHOULDER_Y_S" at touch-down), and the reach needed
#   the arm raised straight forward (R_ELBOW_P at its 0 limit), a big waist roll and a deep
#   crouch. With the posterior-lateral pad, the upper arm hangs, the elbow is flexed, the
#   forearm points forward and the pad faces down-outward (0, -0.707, -0.707) into the wall,
#   while the shoulder stays ~0.25 m from the wall plane.
# Scene assumed (scenario elbow-wall.yaml): the wall surface is the plane y + z = 0.515 (it
#   passes through y = -0.65 at z = 1.165, scene elbow_height); its normal into the robot is
#   (0, 0.7071, 0.7071). The planned elbow contacts are at (x, -0.451, 0.960), on y + z = 0.509:
#   4 mm INSIDE the wall, so the touch-down is not late. The robot starts from
#   jvrc1.initial_configuration() (feet at y = +-0.096, sole centres at x = 0) with the right
#   arm changed as below.
# Reachability (pinocchio, L-BFGS-B within the joint limits minus 0.1 rad, both soles fixed,
#   CoM at (0, y, 0.86), shoulder/torso/head kept >= 0.15 m from the wall plane): the pad
#   reaches (0.22, -0.451, 0.960) in the contact orientation for CoM y = -0.09 and -0.15, with
#   R_ELBOW_P -0.67..-1.37, R_SHOULDER_P -0.5..-0.9, no arm joint near a limit, and the
#   shoulder 0.19..0.27 m from the plane (also found for y + z = 0.566; walls as low as the
#   paper's, y + z ~ 0.35, were not tried). Closed loop, the pad touches down ~3 cm behind the
#   planned x (the CoM lags) and slides 2-5 cm along the wall while stepping (friction 0.5).
# Elbow frame: rpy (3 pi/4, 0, 0): x along the forearm (forward), z = (0, -0.707, -0.707) into
#   the wall. Sequence: the elbow swings to the wall with the CoM at y = -0.05 (both feet
#   loaded), then the CoM shifts to y = -0.15 onto the elbow; three cycles of {right step 0.2 m
#   (left foot and elbow support), CoM forward over the right sole (x of the foot: the
#   support of the left step is the right foot and the elbow), left step 0.2 m, CoM back over
#   the feet (y = -0.08), elbow re-placed 0.2 m forward, CoM back toward the wall}; finally
#   release the elbow and stand. Transitions are slow and the crouch small (3 cm): a 9 cm
#   crouch in 0.5 s made the feet bounce and slide, and a CoM held between the feet (x 0.1 m
#   behind the right foot) during the left step fell backward (the CoM lags its target by
#   ~4 cm in x in closed loop).
name: elbow_wall_walk
description: Walk forward 0.6 m in 0.2 m steps with the right elbow on a 45-degree wall.
duration: 33.0
# Touch-down (METHOD.md §9): early when <= 0.2 s of a swing remain, the swing pose is within
# 5 cm of its target and the measured normal force is >= 50 N (feet: F/T sensors; the elbow:
# its sheet, when the controller uses tactile data). Late touch-down for the elbow only (its
# sheet): an elbow reading < 5 N at its swing end (not touching: the sheet's noise floor is
# 1-2 N) keeps approaching the wall along its normal at 2 cm/s, at most 5 cm, carrying no
# planned force, until it touches. Not for the feet: a foot lands carrying no planned force
# yet, so its F/T reading at the swing end is small even on time; with late: all (20 N) the
# first right step waited 0.43 s pushing into the floor and the robot fell at 10.3 s.
touch_down:
  remaining_time: 0.2
  position_error: 0.05
  normal_force: 50.0
  late: tactile
  late_normal_force: 5.0
  approach_speed: 0.02
  max_approach: 0.05
# The robot starts standing with the right upper arm hanging, the elbow flexed and the forearm
# forward (arm-only least squares towards the first contact pose, standing body): the pad starts
# 0.15 m from the wall plane, 0.22 rad from the contact orientation, so the elbow swing is short.
# The wrist is bent away from the wall (R_WRIST_R 0.8, R_WRIST_Y -1.0; the posture task holds
# it): straight, the hand box is only 9 mm behind the pad face and a small forearm tilt puts it
# on the wall (closed loop: unplanned R_WRIST_Y_S contact); bent, 33 mm.
initial_configuration:
  joints: {R_SHOULDER_P: -0.514, R_SHOULDER_R: -0.215, R_SHOULDER_Y: -0.031, R_ELBOW_P: -1.006,
           R_WRIST_R: 0.8, R_WRIST_Y: -1.0}
scene:
  wall_point: [0.0, -0.65, 1.165]      # [m] a point of the wall surface
  wall_normal: [0.0, 0.70710678, 0.70710678]  # unit normal into the robot
  wall_x_range: [-0.3, 1.3]            # [m]
  step_length: [0.2]                   # [m]
com:
  targets:
    - {time: 0.0, position: [0.004, 0.002, 0.90]}  # initial_configuration's CoM
    - {time: 2.0, position: [0.000, -0.050, 0.87]}  # both feet loaded during the elbow swing
    - {time: 4.5, position: [0.000, -0.150, 0.87]}  # elbow loaded
    - {time: 6.7, position: [0.050, -0.150, 0.87]}  # right foot landed
    - {time: 7.7, position: [0.200, -0.150, 0.87]}  # over the right sole
    - {time: 9.1, position: [0.200, -0.150, 0.87]}  # left foot landed
    - {time: 9.9, position: [0.200, -0.080, 0.88]}  # back over the feet
    - {time: 11.3, position: [0.200, -0.080, 0.88]}  # elbow re-placed
    - {time: 12.3, position: [0.200, -0.150, 0.87]}  # toward the wall
    - {time: 14.5, position: [0.250, -0.150, 0.87]}  # right foot landed
    - {time: 15.5, position: [0.400, -0.150, 0.87]}  # over the right sole
    - {time: 16.9, position: [0.400, -0.150, 0.87]}  # left foot landed
    - {time: 17.7, position: [0.400, -0.080, 0.88]}  # back over the feet
    - {time: 19.1, position: [0.400, -0.080, 0.88]}  # elbow re-placed
    - {time: 20.1, position: [0.400, -0.150, 0.87]}  # toward the wall
    - {time: 22.3, position: [0.450, -0.150, 0.87]}  # right foot landed
    - {time: 23.3, position: [0.600, -0.150, 0.87]}  # over the right sole
    - {time: 24.7, position: [0.600, -0.150, 0.87]}  # left foot landed
    - {time: 25.5, position: [0.600, -0.080, 0.88]}  # back over the feet
    - {time: 26.9, position: [0.600, -0.080, 0.88]}  # elbow re-placed
    - {time: 27.9, position: [0.600, -0.150, 0.87]}  # toward the wall
    - {time: 28.9, position: [0.600, -0.080, 0.88]}  # back over the feet
    - {time: 29.1, position: [0.600, -0.080, 0.88]}
    - {time: 30.6, position: [0.604, 0.002, 0.90]}  # stand
limbs:
  right_foot:
    initial_contact: {position: [0.0, -0.096, 0.0], rpy: [3.14159265, 0.0, 0.0]}
    commands:
      - {action: remove, start: 5.5, end: 5.7}
      - {action: add, start: 5.7, end: 6.7, contact: {position: [0.20, -0.096, 0.0], rpy: [3.14159265, 0.0, 0.0]}}
      - {action: remove, start: 13.3, end: 13.5}
      - {action: add, start: 13.5, end: 14.5, contact: {position: [0.40, -0.096, 0.0], rpy: [3.14159265, 0.0, 0.0]}}
      - {action: remove, start: 21.1, end: 21.3}
      - {action: add, start: 21.3, end: 22.3, contact: {position: [0.60, -0.096, 0.0], rpy: [3.14159265, 0.0, 0.0]}}
  left_foot:
    initial_contact: {position: [0.0, 0.096, 0.0], rpy: [3.14159265, 0.0, 0.0]}
    commands:
      - {action: remove, start: 7.9, end: 8.1}
      - {action: add, start: 8.1, end: 9.1, contact: {position: [0.20, 0.096, 0.0], rpy: [3.14159265, 0.0, 0.0]}}
      - {action: remove, start: 15.7, end: 15.9}
      - {action: add, start: 15.9, end: 16.9, contact: {position: [0.40, 0.096, 0.0], rpy: [3.14159265, 0.0, 0.0]}}
      - {action: remove, start: 23.5, end: 23.7}
      - {action: add, start: 23.7, end: 24.7, contact: {position: [0.60, 0.096, 0.0], rpy: [3.14159265, 0.0, 0.0]}}
  right_elbow:
    # Elbow-pad frame in the initial configuration (FK; the arm is held until the swing).
    initial_pose: {position: [0.158, -0.354, 1.070], rpy: [2.1851, 0.0362, -0.1402]}
    commands:
      - action: add
        start: 2.0
        end: 4.0
        contact: {position: [0.22, -0.451, 0.960], rpy: [2.35619449, 0.0, 0.0], tactile: true}
        swing: {withdraw_ratio: 0.05, withdraw_offset: 0.0, mid_offset: 0.05}
      - {action: remove, start: 10.1, end: 10.3}
      - action: add
        start: 10.3
        end: 11.3
        contact: {position: [0.42, -0.451, 0.960], rpy: [2.35619449, 0.0, 0.0], tactile: true}
        swing: {mid_offset: 0.05}
      - {action: remove, start: 17.9, end: 18.1}
      - action: add
        start: 18.1
        end: 19.1
        contact: {position: [0.62, -0.451, 0.960], rpy: [2.35619449, 0.0, 0.0], tactile: true}
        swing: {mid_offset: 0.05}
      - {action: remove, start: 25.7, end: 25.9}
      - action: add
        start: 25.9
        end: 26.9
        contact: {position: [0.82, -0.451, 0.960], rpy: [2.35619449, 0.0, 0.0], tactile: true}
        swing: {mid_offset: 0.05}
      # Release the elbow and bring the arm back beside the body (the initial arm pose, 0.6 m on).
      - action: remove
        start: 29.1
        end: 30.6
        pose: {position: [0.758, -0.354, 1.070], rpy: [2.1851, 0.0362, -0.1402]}
