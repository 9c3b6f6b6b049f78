"""Rotations and rigid transforms, the one hand-written frames module: SO(3) skew, exp/log
maps, roll-pitch-yaw; 4x4 transforms (inverse), wrench re-expression ([moment; force]) and
the contact-frame flip R_FLIP_NORMAL (all numpy, no engine types).

Quaternions never appear here: mcc_drake/conventions.py owns every quaternion ordering.
"""

from __future__ import annotations

import numpy as np

_I3 = np.eye(3)  # the identity, read-only
_I3.flags.writeable = False

# A limb's contact frame L has z = the outward skin normal; the contact constraint frame C
# (control/contact.py) has z into the robot: R_LC = R_FLIP_NORMAL, a turn by pi about x.
R_FLIP_NORMAL = np.diag([1.0, -1.0, -1.0])
R_FLIP_NORMAL.flags.writeable = False


def skew(w: np.ndarray) -> np.ndarray:
    """Cross-product matrix [w]x such that skew(w) @ u == np.cross(w, u)."""
    return np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])


def cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a x b over the last axis of (..., 3) arrays (broadcast), bit-identical to np.cross.

    np.cross spends ~15 us in axis bookkeeping per call, more than the arithmetic on the
    3-vectors and (k, 3) stacks of the control loop; this is the same component formula.
    """
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    if a.ndim == 1 and b.ndim == 1:
        a0, a1, a2 = a.tolist()
        b0, b1, b2 = b.tolist()
        return np.array([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0])
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    out = np.empty(np.broadcast_shapes(a.shape, b.shape))
    np.subtract(a1 * b2, a2 * b1, out=out[..., 0])
    np.subtract(a2 * b0, a0 * b2, out=out[..., 1])
    np.subtract(a0 * b1, a1 * b0, out=out[..., 2])
    return out


def exp_so3(w: np.ndarray) -> np.ndarray:
    """Rotation matrix exp([w]x) of a rotation vector w [rad] (Rodrigues)."""
    theta = float(np.linalg.norm(w))
    K = skew(w)
    if theta < 1e-9:
        return _I3 + K + 0.5 * K @ K
    return _I3 + np.sin(theta) / theta * K + (1.0 - np.cos(theta)) / theta**2 * K @ K


def log_so3(R: np.ndarray) -> np.ndarray:
    """Rotation vector w with exp_so3(w) == R, |w| <= pi."""
    cos_theta = 0.5 * (np.trace(R) - 1.0)
    v = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    sin_theta = 0.5 * float(np.linalg.norm(v))
    theta = float(np.arctan2(sin_theta, cos_theta))
    if theta < 1e-6:
        return 0.5 * v
    if sin_theta > 1e-4 or cos_theta > 0.0:
        return theta / (2.0 * sin_theta) * v
    # Near pi the antisymmetric part vanishes: M = (R + R^T)/2 - cos I = (1 - cos) a a^T.
    M = 0.5 * (R + R.T) - cos_theta * _I3
    i = int(np.argmax(np.diag(M)))
    axis = M[i] / np.linalg.norm(M[i])
    if v @ axis < 0:
        axis = -axis
    return theta * axis


def rpy_to_matrix(rpy: np.ndarray) -> np.ndarray:
    """R = Rz(yaw) Ry(pitch) Rx(roll), the URDF/Drake RollPitchYaw convention."""
    r, p, y = rpy
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    return np.array(
        [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
    )


def matrix_to_rpy(R: np.ndarray) -> np.ndarray:
    """Inverse of rpy_to_matrix, pitch in [-pi/2, pi/2]."""
    pitch = np.arcsin(min(max(-R[2, 0], -1.0), 1.0))
    roll = np.arctan2(R[2, 1], R[2, 2])
    yaw = np.arctan2(R[1, 0], R[0, 0])
    return np.array([roll, pitch, yaw])


def inverse_transform(X_AB: np.ndarray) -> np.ndarray:
    """X_BA of a rigid transform X_AB (4x4)."""
    X_BA = np.eye(4)
    X_BA[:3, :3] = X_AB[:3, :3].T
    X_BA[:3, 3] = -X_AB[:3, :3].T @ X_AB[:3, 3]
    return X_BA


def transform_wrench(X_AB: np.ndarray, w_B: np.ndarray) -> np.ndarray:
    """A wrench (6,) expressed in B about B's origin, re-expressed in A about A's origin.

    f_A = R_AB f_B, tau_A = R_AB tau_B + p_AB x f_A (the moment arm from A's origin to B's).
    """
    R_AB, p_AB = X_AB[:3, :3], X_AB[:3, 3]
    f_A = R_AB @ w_B[3:]
    return np.concatenate([R_AB @ w_B[:3] + cross(p_AB, f_A), f_A])
