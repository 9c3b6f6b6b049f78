"""Spatial-vector helpers on 4x4 homogeneous transforms (wrenches are [moment; force])."""

import numpy as np

from mcc_drake.control.so3 import cross


def transform_wrench(X_AB: np.ndarray, w_B: np.ndarray) -> np.ndarray:
    """A wrench (6,) expressed in B about B's origin, re-expressed in A about A's origin.

    f_A = R_AB f_B, tau_A = R_AB tau_B + p_AB x f_A (the moment arm from A's origin to B's).
    """
    R_AB, p_AB = X_AB[:3, :3], X_AB[:3, 3]
    f_A = R_AB @ w_B[3:]
    return np.concatenate([R_AB @ w_B[:3] + cross(p_AB, f_A), f_A])


def inverse(X_AB: np.ndarray) -> np.ndarray:
    """X_BA of a rigid transform X_AB (4x4)."""
    X_BA = np.eye(4)
    X_BA[:3, :3] = X_AB[:3, :3].T
    X_BA[:3, 3] = -X_AB[:3, :3].T @ X_AB[:3, 3]
    return X_BA
