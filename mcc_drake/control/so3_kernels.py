"""Compiled SO(3) helpers, bitwise equal to their numpy / Pinocchio specifications.

`exp_so3`: so3.exp_so3 with the same numpy operations (numba's dot and matrix products call
the same BLAS routines as numpy's), ~1 us against ~10 us; `quaternion_xyzw`: the quaternion
of pinocchio.SE3ToXYZQUAT (Eigen's Quaternion(Matrix3), its trace summed in Eigen's order).
Bitwise, not only to rounding: a rounding difference in the controller's state can flip a
later discrete decision (tests compare them). No fastmath.
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True, error_model="numpy")
def exp_so3(w):
    """so3.exp_so3 (Rodrigues, second-order series below 1e-9 rad), with the same numpy
    operations (bitwise equal)."""
    theta = np.sqrt(np.dot(w, w))
    K = np.zeros((3, 3))
    K[0, 1], K[0, 2], K[1, 2] = -w[2], w[1], -w[0]
    K[1, 0], K[2, 0], K[2, 1] = w[2], -w[1], w[0]
    if theta < 1e-9:
        return np.eye(3) + K + (0.5 * K) @ K
    return np.eye(3) + np.sin(theta) / theta * K + ((1.0 - np.cos(theta)) / theta**2 * K) @ K


@njit(cache=True, error_model="numpy")
def quaternion_xyzw(R, out) -> None:
    """out (4,) = the unit quaternion [x, y, z, w] of the rotation R (3, 3), as Eigen's
    Quaternion(Matrix3) (what pinocchio.SE3ToXYZQUAT uses)."""
    t = R[0, 0] + (R[1, 1] + R[2, 2])  # Eigen's trace sums in this order (bitwise equal)
    if t > 0.0:
        t = np.sqrt(t + 1.0)
        out[3] = 0.5 * t
        t = 0.5 / t
        out[0] = (R[2, 1] - R[1, 2]) * t
        out[1] = (R[0, 2] - R[2, 0]) * t
        out[2] = (R[1, 0] - R[0, 1]) * t
    else:
        i = 0
        if R[1, 1] > R[0, 0]:
            i = 1
        if R[2, 2] > R[i, i]:
            i = 2
        j = (i + 1) % 3
        k = (j + 1) % 3
        t = np.sqrt(R[i, i] - R[j, j] - R[k, k] + 1.0)
        out[i] = 0.5 * t
        t = 0.5 / t
        out[3] = (R[k, j] - R[j, k]) * t
        out[j] = (R[j, i] + R[i, j]) * t
        out[k] = (R[k, i] + R[i, k]) * t


def warm_up() -> None:
    """Compile (or load from numba's cache) the kernels for C float64 arrays."""
    exp_so3(np.zeros(3))
    exp_so3(np.array([0.1, 0.2, 0.3]))
    quaternion_xyzw(np.eye(3), np.empty(4))
