"""Compiled steps of the floating-base estimator (`estimation.FloatingBaseEstimator`).

`add_anchor_point`: per anchor point, ~10 numpy calls on 3-vectors and (3, nv) blocks in Python
(the point's lever arm, its Jacobian v_origin + omega x r through a skew matrix, the weighted
sums); here one compiled call adds the point's weighted position and Jacobian in place.
`base_configuration` and `place_base`: the rest of one estimate (IMU orientation to base
orientation, the Pinocchio q and v, the anchor placement, its 3 x 3 solve for the base
velocity, the CoM and the centroidal state) as two compiled calls around the Pinocchio
kinematics update, instead of ~60 numpy calls on tiny arrays. Their specification is
`FloatingBaseEstimator.estimate` (numpy, tests compare them): the same operations in the same
order (numba's matrix products call the same BLAS routines as numpy's), so the results are
bitwise equal, not only to rounding (a rounding difference in the base estimate can flip a
later discrete decision of the controller). No fastmath.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from mcc_drake.control.so3_kernels import exp_so3, quaternion_xyzw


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


@njit(cache=True, error_model="numpy")
def base_configuration(R_WI, b_g, gyro, R_BI, joints, rates, horizon, q_index, v_index,
                       q, v, R_WB, omega_B) -> None:
    """The base orientation and the Pinocchio q, v with the base at the origin, in place.

    R_WI (3, 3), b_g (3,) the EKF's IMU orientation and gyro bias, gyro (3,) [rad/s] the IMU
    reading, R_BI the IMU mounting; joints, rates (n,) port order; horizon [s] >= 0: the IMU
    orientation and the joints are advanced by the bias-corrected gyro and the joint rates
    over it. Writes R_WB (3, 3), omega_B (3,) [rad/s, base frame], q (nq,) (position 0, XYZQUAT
    base, joints at q_index) and v (nv,) (linear 0, omega_B, rates at v_index)."""
    omega_I = gyro - b_g
    R = R_WI @ exp_so3(omega_I * horizon) if horizon > 0.0 else R_WI
    R_WB[:, :] = R @ R_BI.T
    omega_B[:] = R_BI @ omega_I
    quat = np.empty(4)
    quaternion_xyzw(R_WB, quat)
    for i in range(3):
        q[i] = 0.0
        v[i] = 0.0
        v[3 + i] = omega_B[i]
    for i in range(4):
        q[3 + i] = quat[i]
    for i in range(q_index.shape[0]):
        q[q_index[i]] = joints[i] + rates[i] * horizon if horizon > 0.0 else joints[i]
        v[v_index[i]] = rates[i]


@njit(cache=True, error_model="numpy")
def place_base(X, J, p_C, p_W, weights, p_WB_fallback, com0, Jcom, R_WB, omega_B, q, v,
               x) -> None:
    """The anchor placement of FloatingBaseEstimator.estimate after kin.update(q) at the
    base origin, in place: q[:3] = p_WB, v[:3] (the anchor holds still), x (12,) the
    centroidal state [c, rpy, v_c, omega_W].

    X (m, 4, 4), J (m, 6, nv) the anchor limbs' contact frames and [v; omega] Jacobians
    (world axes), p_C, p_W (m, 3) the anchor points in those frames and planned in W,
    weights (m,) > 0; with m = 0 the base keeps p_WB_fallback (3,) and v[:3] stays 0.
    com0 (3,), Jcom (3, nv): the CoM and its Jacobian at the base origin."""
    m, nv = X.shape[0], v.shape[0]
    p_WB = np.empty(3)
    if m > 0:
        total = 0.0
        for i in range(m):
            total += weights[i]
        p_WA = np.zeros(3)
        J_A = np.zeros((3, nv))
        planned = np.zeros(3)
        for i in range(m):
            add_anchor_point(X[i], J[i], p_C[i], weights[i] / total, p_WA, J_A)
            for k in range(3):
                planned[k] += weights[i] * p_W[i, k]
        for r in range(3):
            p_WB[r] = planned[r] / total - p_WA[r]
        v[:3] = np.linalg.solve(np.ascontiguousarray(J_A[:, :3]), (-J_A[:, 3:]) @ v[3:])
    else:
        p_WB[:] = p_WB_fallback
    v_c = Jcom @ v
    omega_W = R_WB @ omega_B
    for i in range(3):
        q[i] = p_WB[i]
        x[i] = com0[i] + p_WB[i]
        x[6 + i] = v_c[i]
        x[9 + i] = omega_W[i]
    x[3] = np.arctan2(R_WB[2, 1], R_WB[2, 2])
    x[4] = np.arcsin(min(max(-R_WB[2, 0], -1.0), 1.0))
    x[5] = np.arctan2(R_WB[1, 0], R_WB[0, 0])


@njit(cache=True)
def inputs_finite(joints, rates, imu) -> bool:
    """All of joints, rates and the IMU's gyro and specific force (imu[4:10]) finite."""
    for a in (joints, rates):
        for i in range(a.shape[0]):
            if not np.isfinite(a[i]):
                return False
    for i in range(4, 10):
        if not np.isfinite(imu[i]):
            return False
    return True


def warm_up() -> None:
    """Compile (or load from numba's cache) the kernels with the argument types of
    `estimation.FloatingBaseEstimator` (writeable C float64 arrays, int64 index arrays, floats;
    the CoM Jacobian in Pinocchio's column-major layout)."""
    add_anchor_point(np.eye(4), np.zeros((6, 8)), np.zeros(3), 1.0, np.zeros(3),
                     np.zeros((3, 8)))
    inputs_finite(np.zeros(2), np.zeros(2), np.zeros(10))
    nv = 8
    q, v, R_WB, omega_B = np.zeros(nv + 1), np.zeros(nv), np.eye(3), np.zeros(3)
    index = np.arange(2, dtype=np.int64)
    for horizon in (0.0, 0.01):
        base_configuration(np.eye(3), np.zeros(3), np.zeros(3), np.asfortranarray(np.eye(3)),
                           np.zeros(2), np.zeros(2), horizon, index + 7, index + 6, q, v, R_WB,
                           omega_B)
    for m in (0, 1):
        X = np.zeros((m, 4, 4))
        J = np.zeros((m, 6, nv))
        if m:
            X[0], J[0, :3, :3] = np.eye(4), np.eye(3)
        place_base(X, J, np.zeros((m, 3)), np.zeros((m, 3)), np.ones(m), np.zeros(3),
                   np.zeros(3), np.asfortranarray(np.zeros((3, nv))), R_WB, omega_B, q, v,
                   np.zeros(12))
