"""Plausibility of a robot state the controller has authenticated and found new (pure).

An authentic packet can still carry values no robot can have: a broken encoder, a sensor
driver's garbage, an IMU filter that lost its normalization. Fed to the estimator they would
move the controller's whole picture of the robot, so `check_state` rejects them by reason:

- `joint_range`: a joint position outside its limits widened by `joint_margin` (encoders read
  a little past the limits under load; far past them is a fault);
- `quaternion`: the IMU orientation's norm off 1 by more than `quaternion_tolerance` (an IMU
  filter keeps it at 1 to ~1e-6; zero or 2 is garbage);
- `robot_time`: the robot's clock not after the newest accepted state's (of the same robot
  session): a clock that stands still or runs back makes every age and rate wrong;
- `velocity`: a joint velocity beyond `max_joint_velocity` or a gyro rate beyond `max_gyro`.

The link (link.py) keeps the last good state while states are implausible; they do not make
the state fresh, so the controller holds after stale_timeout, and after `implausible_timeout`
of nothing but implausible states it latches a safety stop (HOLD; see link.py).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mcc_drake.hardware.protocol import PacketError, RobotState

#: Reason codes of check_state.
IMPLAUSIBLE_REASONS = ("joint_range", "quaternion", "robot_time", "velocity")


@dataclass(frozen=True)
class PlausibilityLimits:
    """Bounds of a plausible state. Arrays (nj,) [rad]."""

    q_lower: np.ndarray
    q_upper: np.ndarray
    # Joint positions up to this far outside the limits are plausible [rad].
    joint_margin: float = 0.1
    # |‖quat‖ - 1| allowed.
    quaternion_tolerance: float = 0.01
    # Largest plausible joint speed [rad/s]: several times any humanoid servo's no-load speed.
    max_joint_velocity: float = 50.0
    # Largest plausible body rate [rad/s]: 2000 deg/s, the top range of MEMS gyros.
    max_gyro: float = 35.0


def check_state(limits: PlausibilityLimits, s: RobotState, newest: RobotState | None,
                joint_names: tuple[str, ...]) -> PacketError | None:
    """The first implausibility of state `s` (newest: the newest accepted state of the same
    robot session, or None), as a PacketError with its reason; None when plausible."""
    q = s.joint_positions
    outside = np.flatnonzero((q < limits.q_lower - limits.joint_margin)
                             | (q > limits.q_upper + limits.joint_margin))
    if outside.size:
        i = int(outside[0])
        return PacketError("joint_range", f"state seq {s.seq}: joint {joint_names[i]} at "
                           f"{q[i]:.4g} rad, outside its limits [{limits.q_lower[i]:.3f}, "
                           f"{limits.q_upper[i]:.3f}] + {limits.joint_margin} rad")
    norm = float(np.linalg.norm(s.imu[:4]))
    if abs(norm - 1.0) > limits.quaternion_tolerance:
        return PacketError("quaternion", f"state seq {s.seq}: IMU quaternion of norm "
                           f"{norm:.4g} (not a unit quaternion)")
    if newest is not None and not s.t_robot > newest.t_robot:
        return PacketError("robot_time", f"state seq {s.seq}: robot time {s.t_robot:.6f} s "
                           f"not after the previous state's {newest.t_robot:.6f} s")
    v = np.abs(s.joint_velocities)
    if v.max() > limits.max_joint_velocity:
        i = int(np.argmax(v))
        return PacketError("velocity", f"state seq {s.seq}: joint {joint_names[i]} velocity "
                           f"{s.joint_velocities[i]:.4g} rad/s (> {limits.max_joint_velocity})")
    gyro = float(np.linalg.norm(s.imu[4:7]))
    if gyro > limits.max_gyro:
        return PacketError("velocity", f"state seq {s.seq}: IMU rate {gyro:.4g} rad/s "
                           f"(> {limits.max_gyro})")
    return None
