"""Compiled accumulation of the estimator's kinematic anchor (`estimation.kinematic_anchor`).

Per anchor point, ~10 numpy calls on 3-vectors and (3, nv) blocks in Python (the point's
lever arm, its Jacobian v_origin + omega x r through a skew matrix, the weighted sums); here
one compiled call adds the point's weighted position and Jacobian in place.
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True, error_model="numpy")
def add_anchor_point(X_WC, J, p_C, w, p_WA, J_A) -> None:
    """p_WA += w (p_WCo + R_WC p_C), J_A += w (J_v - [r_W]x J_omega), r_W = R_WC p_C.

    X_WC (4, 4) the limb's contact frame, J (6, nv) its [v; omega] Jacobian (world axes,
    Pinocchio order), p_C (3,) the point in C, w its normalized weight."""
    r = np.empty(3)
    for i in range(3):
        r[i] = X_WC[i, 0] * p_C[0] + X_WC[i, 1] * p_C[1] + X_WC[i, 2] * p_C[2]
        p_WA[i] += w * (X_WC[i, 3] + r[i])
    for k in range(J.shape[1]):
        # [r]x J_omega: rows (r1 Jz - r2 Jy, r2 Jx - r0 Jz, r0 Jy - r1 Jx)
        jx, jy, jz = J[3, k], J[4, k], J[5, k]
        J_A[0, k] += w * (J[0, k] - (r[1] * jz - r[2] * jy))
        J_A[1, k] += w * (J[1, k] - (r[2] * jx - r[0] * jz))
        J_A[2, k] += w * (J[2, k] - (r[0] * jy - r[1] * jx))


def warm_up() -> None:
    """Compile (or load from numba's cache) add_anchor_point with the argument types of
    `estimation.FloatingBaseEstimator` (writeable C float64 arrays, a float)."""
    add_anchor_point(np.eye(4), np.zeros((6, 8)), np.zeros(3), 1.0, np.zeros(3),
                     np.zeros((3, 8)))
