"""Compiled pieces of the whole-body IK's task assembly (`mcc_drake.control.ik`).

A 6-D limb task costs ~15 numpy calls on 3- and 6-vectors in Python (pose error with its
log map, feed-forward, the [v; omega] row swap, the weights); here it is one compiled call
that writes its weighted rows straight into the task matrix, with no temporary arrays.
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True, error_model="numpy")
def log3(R):
    """Rotation vector w (3,) [rad] with exp([w]x) = R, |w| <= pi (as so3.log_so3)."""
    cos_t = 0.5 * (R[0, 0] + R[1, 1] + R[2, 2] - 1.0)
    v = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    sin_t = 0.5 * np.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])
    theta = np.arctan2(sin_t, cos_t)
    if theta < 1e-6:
        return 0.5 * v
    if sin_t > 1e-4 or cos_t > 0.0:
        return theta / (2.0 * sin_t) * v
    # Near pi the antisymmetric part vanishes: M = (R + R^T)/2 - cos I = (1 - cos) a a^T.
    M = 0.5 * (R + R.T)
    for i in range(3):
        M[i, i] -= cos_t
    i = 0
    for k in range(1, 3):
        if M[k, k] > M[i, i]:
            i = k
    axis = M[i].copy()
    axis /= np.sqrt(axis[0] ** 2 + axis[1] ** 2 + axis[2] ** 2)
    if v[0] * axis[0] + v[1] * axis[1] + v[2] * axis[2] < 0.0:
        axis = -axis
    return theta * axis


@njit(cache=True, error_model="numpy")
def pose_error(X_target, X):
    """[log(R_t R^T); p_t - p] (6,) in world axes [rad; m] of two poses (4, 4)."""
    R = np.empty((3, 3))
    for i in range(3):
        for j in range(3):
            R[i, j] = (X_target[i, 0] * X[j, 0] + X_target[i, 1] * X[j, 1]
                       + X_target[i, 2] * X[j, 2])
    e = np.empty(6)
    e[:3] = log3(R)
    for i in range(3):
        e[3 + i] = X_target[i, 3] - X[i, 3]
    return e


@njit(cache=True, error_model="numpy")
def limb_task_rows(X_target, X, J, gain_over_dt, V_ff, w_rot, w_pos, A_rows, b_rows):
    """Weighted rows of one limb's 6-D pose task; returns its error (6,) [rad; m].

    J (6, nv) Pinocchio-ordered [v; omega] frame Jacobian; target velocity
    gain/dt * error + V_ff ([omega; v], world axes), swapped into [v; omega] row order;
    A_rows (6, nv), b_rows (6,) receive sqrt(w) times the rows and the target.
    """
    e = pose_error(X_target, X)
    s_pos, s_rot = np.sqrt(w_pos), np.sqrt(w_rot)
    for i in range(3):
        b_rows[i] = s_pos * (gain_over_dt * e[3 + i] + V_ff[3 + i])
        b_rows[3 + i] = s_rot * (gain_over_dt * e[i] + V_ff[i])
    for k in range(J.shape[1]):
        for i in range(3):
            A_rows[i, k] = J[i, k] * s_pos
            A_rows[3 + i, k] = J[3 + i, k] * s_rot
    return e


def warm_up() -> None:
    """Compile (or load from numba's cache) the kernels with the argument types of
    `mcc_drake.control.ik` (writeable C float64 arrays, floats; the task rows are slices of
    the task matrix), so that no compile happens at the first tick of a real-time run."""
    X = np.eye(4)
    pose_error(X, X.copy())
    log3(np.eye(3))
    A, b = np.zeros((6, 8)), np.zeros(6)
    limb_task_rows(X, X.copy(), np.zeros((6, 8)), 1.0, np.zeros(6), 1.0, 1.0, A[0:6], b[0:6])
