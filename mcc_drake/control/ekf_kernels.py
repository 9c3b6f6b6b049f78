"""Fixed-size compiled steps of the IMU orientation EKF (`estimation.ImuOrientationEkf`).

State R_WI (3, 3), gyro bias b_g (3,) [rad/s], covariance P (6, 6) of the error
[d_theta (IMU frame); d_b], updated in place. The math is that of ImuOrientationEkf's docstring
(error-state EKF on SO(3) x R^3, gravity-direction update in Joseph form), written with
explicit 3 x 3 / 6 x 6 loops so that one tick is one short compiled call (`step`, on the flat
state) instead of ~40 numpy calls on tiny arrays. No fastmath: the results equal the numpy
formulation to rounding.
"""

from __future__ import annotations

import numpy as np
from numba import njit

GRAVITY = 9.81


@njit(cache=True, error_model="numpy")
def exp3(w):
    """Rotation matrix exp([w]x) (Rodrigues; series below 1e-4 rad as Pinocchio's exp3)."""
    t2 = w[0] * w[0] + w[1] * w[1] + w[2] * w[2]
    t = np.sqrt(t2)
    if t < 1e-4:
        a = 1.0 - t2 / 6.0
        b = 0.5 - t2 / 24.0
    else:
        a = np.sin(t) / t
        b = (1.0 - np.cos(t)) / t2
    R = np.empty((3, 3))
    R[0, 0] = 1.0 - b * (w[1] * w[1] + w[2] * w[2])
    R[1, 1] = 1.0 - b * (w[0] * w[0] + w[2] * w[2])
    R[2, 2] = 1.0 - b * (w[0] * w[0] + w[1] * w[1])
    R[0, 1] = b * w[0] * w[1] - a * w[2]
    R[1, 0] = b * w[0] * w[1] + a * w[2]
    R[0, 2] = b * w[0] * w[2] + a * w[1]
    R[2, 0] = b * w[0] * w[2] - a * w[1]
    R[1, 2] = b * w[1] * w[2] - a * w[0]
    R[2, 1] = b * w[1] * w[2] + a * w[0]
    return R


@njit(cache=True, error_model="numpy")
def predict(R, b_g, P, gyro, dt, gyro_var, bias_var) -> None:
    """Propagate R and P over dt [s] with the gyro reading (3,) [rad/s]; gyro_var, bias_var:
    white-noise density^2 of the gyro and of the bias random walk (Q = diag(var dt))."""
    dR = exp3((gyro - b_g) * dt)
    R[:, :] = R @ dR
    # F = [[dR^T, -dt I], [0, I]]: P' = F P F^T + Q, by blocks.
    Paa, Pab, Pbb = P[:3, :3].copy(), P[:3, 3:].copy(), P[3:, 3:].copy()
    Ft = np.ascontiguousarray(dR.T)
    Pba = np.ascontiguousarray(Pab.T)
    A = Ft @ Pab - dt * Pbb  # top-right block of F P F^T
    P[:3, :3] = Ft @ Paa @ dR - dt * (Ft @ Pab + Pba @ dR) + dt * dt * Pbb
    P[:3, 3:] = A
    P[3:, :3] = np.ascontiguousarray(A.T)
    for i in range(3):
        P[i, i] += gyro_var * dt
        P[3 + i, 3 + i] += bias_var * dt


@njit(cache=True, error_model="numpy")
def update(R, b_g, P, accel, gate, sigma) -> bool:
    """Gravity-direction update with the specific force (3,) [m/s^2]; sigma = accel noise / g.
    Returns False (no change) when | |a| - g | > gate [m/s^2]."""
    norm = np.sqrt(accel[0] ** 2 + accel[1] ** 2 + accel[2] ** 2)
    if abs(norm - GRAVITY) > gate:
        return False
    z_meas = accel / norm
    z = R[2, :].copy()  # R^T e_z: world up in the IMU frame
    H = np.zeros((3, 6))
    H[0, 1], H[0, 2] = -z[2], z[1]
    H[1, 0], H[1, 2] = z[2], -z[0]
    H[2, 0], H[2, 1] = -z[1], z[0]
    HP = H @ P
    S = HP @ np.ascontiguousarray(H.T)
    for i in range(3):
        S[i, i] += sigma * sigma
    K = np.ascontiguousarray(np.linalg.solve(S, HP).T)  # (6, 3)
    dx = K @ (z_meas - z)
    R[:, :] = R @ exp3(dx[:3])
    for i in range(3):
        b_g[i] += dx[3 + i]
    I_KH = -K @ H
    for i in range(6):
        I_KH[i, i] += 1.0
    P[:, :] = (I_KH @ P @ np.ascontiguousarray(I_KH.T)
               + sigma * sigma * (K @ np.ascontiguousarray(K.T)))
    # One Newton step toward the nearest rotation: enough for the 1e-16 drift per tick.
    R[:, :] = 0.5 * R @ (3.0 * np.eye(3) - np.ascontiguousarray(R.T) @ R)
    return True


@njit(cache=True, error_model="numpy")
def step(x, gyro, accel, dt, gyro_var, bias_var, gate, sigma) -> None:
    """predict then update on the flat state x (48,) [R_WI row-major 9, b_g 3, P row-major
    36] (ImuOrientationEkf.to_vector), in place: one compiled call per tick."""
    R = np.empty((3, 3))
    P = np.empty((6, 6))
    b_g = x[9:12].copy()
    for i in range(3):
        for j in range(3):
            R[i, j] = x[3 * i + j]
    for i in range(6):
        for j in range(6):
            P[i, j] = x[12 + 6 * i + j]
    predict(R, b_g, P, gyro, dt, gyro_var, bias_var)
    update(R, b_g, P, accel, gate, sigma)
    for i in range(3):
        x[9 + i] = b_g[i]
        for j in range(3):
            x[3 * i + j] = R[i, j]
    for i in range(6):
        for j in range(6):
            x[12 + 6 * i + j] = P[i, j]


def warm_up() -> None:
    """Compile (or load from numba's cache) predict and update with the argument types of
    `estimation.ImuOrientationEkf` (writeable C float64 arrays, floats), so that no compile
    happens at the first tick of a real-time run."""
    R, b, P = np.eye(3), np.zeros(3), np.eye(6)
    predict(R, b, P, np.zeros(3), 0.005, 1e-6, 1e-8)
    update(R, b, P, np.array([0.0, 0.0, GRAVITY]), 1.0, 0.1)
    step(np.concatenate((np.eye(3).ravel(), np.zeros(3), np.eye(6).ravel())), np.zeros(3),
         np.array([0.0, 0.0, GRAVITY]), 0.005, 1e-6, 1e-8, 1.0, 0.1)
