# (B) Knee contact (METHOD.md §10): stand on the right foot with the left knee on a block.
#
# Scene assumed (the `scene` values below are the single source; the contact pose reuses them):
#   knee block: 0.10 x 0.10 m, 0.35 m high, top face centred at (0.25, 0.096, 0.35) in W, i.e.
#   in front of the left foot (its back face at x = 0.20, clear of the left sole which spans
#   x in [-0.13, 0.13] at the start). The robot starts from jvrc1.initial_configuration():
#   feet at y = +-0.096, sole centres at x = 0.
# Reachability (pinocchio damped least-squares IK on the JVRC1 model): with the right sole fixed
#   at its initial pose and the left knee-pad frame at the block pose below, a solution exists
#   with R_HIP_P -0.33, R_KNEE 1.08, R_ANKLE_P -0.74, L_HIP_P -0.65, L_KNEE 2.22, L_ANKLE_P -0.23,
#   pelvis at z 0.77, CoM (0.10, -0.02, 0.84); the left foot then hangs at
#   (-0.145, 0.096, 0.355), sole facing backwards (the shin lies horizontal on the block).
#   A second solution with the CoM still over the right foot, (0.03, -0.075), also exists.
# Sequence: shift the CoM over the right foot, lift the left foot (it moves to where it hangs
#   once the knee is down), swing the left knee onto the block, then move the CoM above the
#   support (between the right foot and the knee). The optional bar grasp of the reference
#   motion is not used.
name: knee_contact
description: Stand on the right foot with the left knee on a 0.35 m block.
duration: 12.0
# Contacts are made and broken over 0.3 s: the left foot is unloaded before it lifts.
ramp_duration: 0.3
# Touch-down (METHOD.md §9): early when <= 0.2 s of the knee's swing remain, its pose is
# within 5 cm of the target and its sheet reads >= 50 N (the feet make no new contact here).
# Late touch-down handling is off: the knee ends its swing ~4 mm above the block reading
# 1-2 N (the sheet's noise floor), and waiting for 20 N while approaching at 2 cm/s delayed the
# contact 0.18 s, during which the robot, planned without the knee, pitched forward 1.2 deg;
# the knee then struck the block (190-290 N), bounced off and the robot fell at 6.6 s. With
# the contact starting on time the knee's damping control presses it onto the block as its
# force ramps in (late: none, measured closed loop: completes).
touch_down:
  remaining_time: 0.2
  position_error: 0.05
  normal_force: 50.0
  late: none
scene:
  knee_block_top_center: &knee_top [0.25, 0.096, 0.35]  # [m] top-face centre in W
  knee_block_size: [0.10, 0.10, 0.35]                    # [m] x, y, z
com:
  targets:
    - {time: 0.0, position: [-0.014, 0.0, 0.88]}
    # Over the right sole centre (y in [-0.136, -0.056]) in three steps, 1.0..2.0 s. In one
    # step the MPC moves the CoM at up to 0.15 m/s and stops it with the ZMP at the sole's
    # outer edge (v / omega = 4.4 cm past the centre), leaving the stabilizer no room: over a
    # link with 10 % loss and 20 ms jitter half of the runs overshot and fell sideways.
    - {time: 1.0, position: [0.0, -0.032, 0.873]}
    - {time: 1.5, position: [0.0, -0.064, 0.867]}
    - {time: 2.0, position: [0.0, -0.096, 0.86]}
    - {time: 5.2, position: [0.10, -0.02, 0.84]}   # above the foot + knee support
limbs:
  right_foot:
    initial_contact: {position: [0.0, -0.096, 0.0], rpy: [3.14159265, 0.0, 0.0]}
  left_foot:
    initial_contact: {position: [0.0, 0.096, 0.0], rpy: [3.14159265, 0.0, 0.0]}
    commands:
      # Unload, then turn the foot to how it hangs with the knee on the block (it ends about
      # (-0.145, 0.096, 0.355)); only its orientation is tracked: the knee's swing places
      # the leg.
      - action: remove
        start: 3.0
        end: 5.0
        pose: {position: [-0.145, 0.096, 0.355], rpy: [3.14159265, 1.342, 0.0]}
        orientation_only: true
  left_knee:
    # Knee-pad frame when its swing starts (CoM over the right foot, left foot unloaded),
    # read from a closed-loop run: a swing that starts away from the limb yanks the leg.
    initial_pose: {position: [0.137, 0.046, 0.354], rpy: [2.8, 1.14, 2.77]}
    commands:
      # Starts once the left foot is fully unloaded (remove at 3.0 + 0.3 s ramp): two limb
      # tasks on one leg must not pull against each other while the foot still carries load.
      - action: add
        start: 3.3
        end: 5.0
        # rpy (0, pi, 0): frame x along the shin towards the ankle (backwards), z down.
        contact: {position: *knee_top, rpy: [0.0, 3.14159265, 0.0], tactile: true}
        # Free start: no withdraw (a short pause phase), mid offset up, approach from above.
        swing: {withdraw_ratio: 0.05, withdraw_offset: 0.0, approach_offset: 0.03, mid_offset: 0.08}
