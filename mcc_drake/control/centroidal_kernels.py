"""The centroidal model's discrete dynamics (eq. 3, explicit Euler), its linearization and
the cost of eq. 4 on padded inputs, compiled with numba (the kernels of control/ddp.py).

x = [c [m], alpha (rpy) [rad], v [m/s], omega (world) [rad/s]] (12,); inputs: ridge forces
u (n,) [N] with ridges Rho (n, 3) and PxR = p x rho (n, 3) (see control/ddp.py).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from mcc_drake.control.box_qp import FASTMATH


@njit(cache=True, fastmath=FASTMATH, error_model="numpy")
def step_into(x, n, Rho, PxR, u, mass, I_W, I_inv, grav, dt, out):
    """out = x + dt f(x, u) (eq. 3) for one knot; Rho, PxR (n_max, 3), u (n_max,)."""
    fx = fy = fz = tx = ty = tz = 0.0
    for i in range(n):
        ui = u[i]
        fx += ui * Rho[i, 0]
        fy += ui * Rho[i, 1]
        fz += ui * Rho[i, 2]
        tx += ui * PxR[i, 0]
        ty += ui * PxR[i, 1]
        tz += ui * PxR[i, 2]
    cx, cy_, cz = x[0], x[1], x[2]
    tx -= cy_ * fz - cz * fy
    ty -= cz * fx - cx * fz
    tz -= cx * fy - cy_ * fx
    wx, wy, wz = x[9], x[10], x[11]
    Iw0 = I_W[0, 0] * wx + I_W[0, 1] * wy + I_W[0, 2] * wz
    Iw1 = I_W[1, 0] * wx + I_W[1, 1] * wy + I_W[1, 2] * wz
    Iw2 = I_W[2, 0] * wx + I_W[2, 1] * wy + I_W[2, 2] * wz
    rx = tx - (wy * Iw2 - wz * Iw1)
    ry = ty - (wz * Iw0 - wx * Iw2)
    rz = tz - (wx * Iw1 - wy * Iw0)
    cp, sp = np.cos(x[4]), np.sin(x[4])
    cyaw, syaw = np.cos(x[5]), np.sin(x[5])
    a = cyaw * wx + syaw * wy
    b = -syaw * wx + cyaw * wy
    for j in range(3):
        out[j] = x[j] + dt * x[6 + j]
    out[3] = x[3] + dt * a / cp
    out[4] = x[4] + dt * b
    out[5] = x[5] + dt * (wz + sp * a / cp)
    out[6] = x[6] + dt * (fx / mass + grav[0])
    out[7] = x[7] + dt * (fy / mass + grav[1])
    out[8] = x[8] + dt * (fz / mass + grav[2])
    for j in range(3):
        out[9 + j] = x[9 + j] + dt * (I_inv[j, 0] * rx + I_inv[j, 1] * ry + I_inv[j, 2] * rz)


@njit(cache=True, fastmath=FASTMATH, error_model="numpy")
def _linearize(x, n, Rho, PxR, u, mass, I_W, I_inv, dt, A, Bs):
    """A (12, 12) = d x+/dx and Bs (6, n_max) = rows 6..11 of d x+/du at (x, u)."""
    fx = fy = fz = 0.0
    for i in range(n):
        fx += u[i] * Rho[i, 0]
        fy += u[i] * Rho[i, 1]
        fz += u[i] * Rho[i, 2]
    A[:, :] = 0.0
    for j in range(12):
        A[j, j] = 1.0
    for j in range(3):
        A[j, 6 + j] = dt
    wx, wy, wz = x[9], x[10], x[11]
    cp, sp = np.cos(x[4]), np.sin(x[4])
    cyaw, syaw = np.cos(x[5]), np.sin(x[5])
    a = cyaw * wx + syaw * wy
    b = -syaw * wx + cyaw * wy
    A[3, 4] += dt * a * sp / (cp * cp)
    A[3, 5] += dt * b / cp
    A[3, 9] += dt * cyaw / cp
    A[3, 10] += dt * syaw / cp
    A[4, 5] += -dt * a
    A[4, 9] += -dt * syaw
    A[4, 10] += dt * cyaw
    A[5, 4] += dt * a / (cp * cp)
    A[5, 5] += dt * sp * b / cp
    A[5, 9] += dt * sp * cyaw / cp
    A[5, 10] += dt * sp * syaw / cp
    A[5, 11] += dt
    # d omega'/dc = I^-1 [f]x ; d omega'/domega = -I^-1 ([w]x I - [I w]x).
    Iw = I_W @ x[9:12]
    Sf = np.array([[0.0, -fz, fy], [fz, 0.0, -fx], [-fy, fx, 0.0]])
    Sw = np.array([[0.0, -wz, wy], [wz, 0.0, -wx], [-wy, wx, 0.0]])
    SIw = np.array([[0.0, -Iw[2], Iw[1]], [Iw[2], 0.0, -Iw[0]], [-Iw[1], Iw[0], 0.0]])
    Jc = I_inv @ Sf
    Jw = -I_inv @ (Sw @ I_W - SIw)
    for r in range(3):
        for k in range(3):
            A[9 + r, k] += dt * Jc[r, k]
            A[9 + r, 9 + k] += dt * Jw[r, k]
    s = dt / mass
    cx, cy_, cz = x[0], x[1], x[2]
    for i in range(n):
        rx, ry, rz = Rho[i, 0], Rho[i, 1], Rho[i, 2]
        mx = PxR[i, 0] - (cy_ * rz - cz * ry)
        my = PxR[i, 1] - (cz * rx - cx * rz)
        mz = PxR[i, 2] - (cx * ry - cy_ * rx)
        Bs[0, i] = s * rx
        Bs[1, i] = s * ry
        Bs[2, i] = s * rz
        for r in range(3):
            Bs[3 + r, i] = dt * (I_inv[r, 0] * mx + I_inv[r, 1] * my + I_inv[r, 2] * mz)


@njit(cache=True, fastmath=FASTMATH, error_model="numpy")
def rollout_cost(x0, us, nu, Rho, PxR, mass, I_W, I_inv, grav, dt, x_ref, wx, wxN, w_lambda, xs):
    """Fill xs (N+1, 12) from x0 and us (N, n_max); return the cost of eq. 4."""
    xs[0, :] = x0
    for l in range(us.shape[0]):
        step_into(xs[l], nu[l], Rho[l], PxR[l], us[l], mass, I_W, I_inv, grav, dt, xs[l + 1])
    return trajectory_cost(xs, us, nu, x_ref, wx, wxN, w_lambda)


@njit(cache=True, fastmath=FASTMATH, error_model="numpy")
def trajectory_cost(xs, us, nu, x_ref, wx, wxN, w_lambda):
    """Cost of eq. 4 of a trajectory xs (N+1, 12), us (N, n_max)."""
    N = us.shape[0]
    cost = 0.0
    for l in range(N):
        for j in range(12):
            e = xs[l, j] - x_ref[l, j]
            cost += wx[j] * e * e
        for i in range(nu[l]):
            cost += w_lambda * us[l, i] * us[l, i]
    for j in range(12):
        e = xs[N, j] - x_ref[N, j]
        cost += wxN[j] * e * e
    return cost

