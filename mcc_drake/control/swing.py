"""Swing trajectories of a limb's contact frame between two poses (METHOD.md §9).

The swing of the reference controller is a cubic spline with a withdraw phase (the limb leaves
the start surface along its normal), a mid-swing offset and an approach phase (the limb
arrives along the target surface normal). Here the position is a cubic Hermite spline through
five waypoints (Drake `PiecewisePolynomial.CubicHermite`):

    t0             start p0,                        velocity 0
    t0 + r_w T     p0 + d_w n0   (n0: away from the start surface), velocity along n0
    middle         (p0 + p1)/2 + d_m n_mid,         chord velocity
    t1 - r_a T     p1 - d_a z1   (z1: skin normal of the target), velocity along z1
    t1             target p1,                       velocity 0

A Hermite segment whose two tangents are parallel to its chord stays on the chord, so the
withdraw and approach phases are straight lines along the normals. The orientation is held
during withdraw and approach and turns about a fixed axis in between,
R(t) = R0 exp(s(t) log(R0^T R1)), with s a cubic 0 -> 1 with zero end rates.

Frames: X_WL is the pose of the limb's contact frame L in world W; its z axis is the outward
skin normal, so in contact it points into the environment and "away from the surface" is -z_L.
Spatial velocity V_WL = [omega_WL_W; v_WL_W], acceleration A_WL likewise (world frame).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.trajectories import PiecewisePolynomial

from mcc_drake.control import so3_kernels
from mcc_drake.control.so3 import log_so3
from mcc_drake.errors import ConfigError

# Withdraw waypoint speed as a multiple of the phase's mean speed: below 3 the Hermite segment
# is monotone (no overshoot back into the surface), 1.5 gives a smooth start.
_PHASE_END_SPEED_RATIO = 1.5


@dataclass(frozen=True)
class SwingParams:
    """Shape of one swing (reference values of METHOD.md §9)."""

    # Fraction of the swing duration spent withdrawing from the start surface [-].
    withdraw_ratio: float = 0.2
    # Fraction of the swing duration spent approaching the target surface [-].
    approach_ratio: float = 0.2
    # Distance moved along the start surface normal during the withdraw phase [m].
    withdraw_offset: float = 0.03
    # Distance from the target along its normal where the approach phase starts [m].
    approach_offset: float = 0.03
    # Offset of the mid-swing waypoint from the chord midpoint, away from the surfaces [m].
    mid_offset: float = 0.10

    def __post_init__(self) -> None:
        for name in ("withdraw_ratio", "approach_ratio"):
            value = getattr(self, name)
            if not 0.0 < value < 0.5:
                raise ConfigError(f"SwingParams.{name} = {value}: must be in (0, 0.5)")
        for name in ("withdraw_offset", "approach_offset", "mid_offset"):
            value = getattr(self, name)
            if not 0.0 <= value <= 0.5:
                raise ConfigError(f"SwingParams.{name} = {value} m: must be in [0, 0.5]")


def pose(R: np.ndarray, p: np.ndarray) -> np.ndarray:
    """Homogeneous transform (4, 4) from a rotation (3, 3) and a position (3,)."""
    X = np.eye(4)
    X[:3, :3] = R
    X[:3, 3] = p
    return X


def _unit(v: np.ndarray, fallback: np.ndarray) -> np.ndarray:
    norm = float(np.linalg.norm(v))
    return v / norm if norm > 1e-9 else fallback


class LimbTrajectory:
    """Pose trajectory of a limb contact frame: cubic Hermite position, fixed-axis rotation.

    Built by `make_swing` or `make_straight`; outside [t_start, t_end] the end poses are held.
    """

    def __init__(
        self,
        position: PiecewisePolynomial,
        R_start: np.ndarray,
        rotation_vector_L: np.ndarray,
        progress: PiecewisePolynomial,
    ) -> None:
        self._p = position
        self._v = position.derivative(1)
        self._a = position.derivative(2)
        self._R0 = R_start
        self._w_L = rotation_vector_L
        self._w_W = R_start @ rotation_vector_L
        self._s = progress
        self._s_dot = progress.derivative(1)
        self._s_ddot = progress.derivative(2)
        self._s_start, self._s_end = progress.start_time(), progress.end_time()
        self.t_start = position.start_time()
        self.t_end = position.end_time()

    def pose(self, t: float) -> np.ndarray:
        """X_WL (4, 4) at time t [s]."""
        return self.evaluate(t)[0]

    def evaluate(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(X_WL (4, 4), V_WL (6,) [omega; v], A_WL (6,)) at time t [s], world frame."""
        # Drake clamps t to a polynomial's domain; the rates are zero outside it.
        s = self._s.value(t)[0, 0]
        # so3_kernels.exp_so3: so3.exp_so3 compiled, bitwise equal.
        X = pose(self._R0 @ so3_kernels.exp_so3(s * self._w_L), self._p.value(t)[:, 0])
        V = np.zeros(6)
        A = np.zeros(6)
        if self._s_start < t < self._s_end:
            V[:3] = self._s_dot.value(t)[0, 0] * self._w_W
            A[:3] = self._s_ddot.value(t)[0, 0] * self._w_W
        if self.t_start < t < self.t_end:
            V[3:] = self._v.value(t)[:, 0]
            A[3:] = self._a.value(t)[:, 0]
        return X, V, A


def _progress(t_begin: float, t_finish: float) -> PiecewisePolynomial:
    """Cubic s(t) from 0 to 1 with zero rates at both ends."""
    return PiecewisePolynomial.CubicHermite(
        [t_begin, t_finish], np.array([[0.0, 1.0]]), np.zeros((1, 2))
    )


def make_swing(
    t_start: float,
    t_end: float,
    X_W0: np.ndarray,
    X_W1: np.ndarray,
    params: SwingParams | None = None,
    *,
    from_contact: bool = True,
) -> LimbTrajectory:
    """Swing from X_W0 (leaving a surface, or free) to the contact pose X_W1 over [t_start, t_end].

    The withdraw direction is -z of X_W0, the approach direction +z of X_W1 (skin normals). The
    mid-swing offset points along the mean of the two away-from-surface directions, or only away
    from the target surface when the limb starts free (from_contact=False).
    """
    params = params or SwingParams()
    T = t_end - t_start
    if not T > 0.0:
        raise ConfigError(f"swing duration {T} s: must be > 0")
    p0, p1 = X_W0[:3, 3], X_W1[:3, 3]
    n0 = -X_W0[:3, 2]
    z1 = X_W1[:3, 2]
    n_mid = _unit((n0 if from_contact else 0.0) - z1, np.array([0.0, 0.0, 1.0]))
    h_w, h_a = params.withdraw_ratio * T, params.approach_ratio * T
    t_w, t_a = t_start + h_w, t_end - h_a
    p_w = p0 + params.withdraw_offset * n0
    p_a = p1 - params.approach_offset * z1
    p_m = 0.5 * (p0 + p1) + params.mid_offset * n_mid
    v_w = _PHASE_END_SPEED_RATIO * params.withdraw_offset / h_w * n0
    v_a = _PHASE_END_SPEED_RATIO * params.approach_offset / h_a * z1
    v_m = (p_a - p_w) / (t_a - t_w)
    breaks = [t_start, t_w, 0.5 * (t_w + t_a), t_a, t_end]
    samples = np.column_stack([p0, p_w, p_m, p_a, p1])
    samples_dot = np.column_stack([np.zeros(3), v_w, v_m, v_a, np.zeros(3)])
    position = PiecewisePolynomial.CubicHermite(breaks, samples, samples_dot)
    R0 = X_W0[:3, :3]
    w_L = log_so3(R0.T @ X_W1[:3, :3])
    return LimbTrajectory(position, R0, w_L, _progress(t_w, t_a))


def make_straight(
    t_start: float, t_end: float, X_W0: np.ndarray, X_W1: np.ndarray
) -> LimbTrajectory:
    """Rest-to-rest cubic move from X_W0 to X_W1 over [t_start, t_end] (withdraw after lift-off)."""
    if not t_end > t_start:
        raise ConfigError(f"move duration {t_end - t_start} s: must be > 0")
    position = PiecewisePolynomial.CubicHermite(
        [t_start, t_end], np.column_stack([X_W0[:3, 3], X_W1[:3, 3]]), np.zeros((3, 2))
    )
    R0 = X_W0[:3, :3]
    return LimbTrajectory(position, R0, log_so3(R0.T @ X_W1[:3, :3]), _progress(t_start, t_end))


def make_approach(t_start: float, X_W0: np.ndarray, speed: float, distance: float,
                  accel_time: float = 0.1) -> LimbTrajectory:
    """Move along X_W0's z axis from X_W0 at `speed` [m/s] for `distance` [m]: constant speed
    after a smooth start over `accel_time` [s], smooth stop at the end; orientation held
    (the approach of a late touch-down)."""
    if not (speed > 0.0 and distance > 0.0 and accel_time > 0.0):
        raise ConfigError(f"approach speed {speed} m/s, distance {distance} m, accel_time "
                          f"{accel_time} s: must all be > 0")
    z = X_W0[:3, 2]
    p0 = X_W0[:3, 3]
    cruise = max(distance / speed - accel_time, 0.0)
    ramp = 0.5 * speed * accel_time
    times = [t_start, t_start + accel_time, t_start + accel_time + cruise,
             t_start + 2 * accel_time + cruise]
    offsets = [0.0, ramp, ramp + speed * cruise, 2 * ramp + speed * cruise]
    if cruise == 0.0:
        times, offsets = [times[0], times[1], times[3]], [0.0, ramp, 2 * ramp]
    rates = [0.0] + [speed] * (len(times) - 2) + [0.0]
    position = PiecewisePolynomial.CubicHermite(
        times, np.column_stack([p0 + d * z for d in offsets]),
        np.column_stack([r * z for r in rates]))
    return LimbTrajectory(position, X_W0[:3, :3], np.zeros(3), _progress(times[0], times[-1]))
