"""Compiled per-limb step of the damping control (`systems/damping_controller.limb_update`).

One limb's tick in Python is ~40 numpy calls on 6-vectors (gain blend, wrench filter, error,
trust decay, eq. 10 with its rotation composition, the offset bounds); here it is one compiled
call with the same operations in the same order (no fastmath), so its results equal
`limb_update` (the specification, tests/test_damping.py runs both side by side). The near-pi
branch of the rotation composition uses `ik_kernels.log3`.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from mcc_drake.control.ik_kernels import log3


@njit(cache=True, error_model="numpy")
def _exp_rows(x, y, z, R):
    """exp([w]x) into R (3, 3) (as damping._exp_rows)."""
    t2 = x * x + y * y + z * z
    if t2 < 1e-12:
        a, b = 1.0 - t2 / 6.0, 0.5 - t2 / 24.0
    else:
        t = math.sqrt(t2)
        a, b = math.sin(t) / t, (1.0 - math.cos(t)) / t2
    c = 1.0 - b * t2
    R[0, 0], R[0, 1], R[0, 2] = b * x * x + c, b * x * y - a * z, b * x * z + a * y
    R[1, 0], R[1, 1], R[1, 2] = b * x * y + a * z, b * y * y + c, b * y * z - a * x
    R[2, 0], R[2, 1], R[2, 2] = b * x * z - a * y, b * y * z + a * x, b * z * z + c


@njit(cache=True, error_model="numpy")
def _compose_rotvec(a0, a1, a2, b0, b1, b2, out):
    """log(exp(a) exp(b)) into out[:3] (as damping._compose_rotvec)."""
    A, B, R = np.empty((3, 3)), np.empty((3, 3)), np.empty((3, 3))
    _exp_rows(a0, a1, a2, A)
    _exp_rows(b0, b1, b2, B)
    for i in range(3):
        for j in range(3):
            R[i, j] = A[i, 0] * B[0, j] + A[i, 1] * B[1, j] + A[i, 2] * B[2, j]
    v0, v1, v2 = R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]
    sin_t = 0.5 * math.sqrt(v0 * v0 + v1 * v1 + v2 * v2)
    cos_t = 0.5 * (R[0, 0] + R[1, 1] + R[2, 2] - 1.0)
    theta = math.atan2(sin_t, cos_t)
    if sin_t < 1e-4 and cos_t < 0.0:
        w = log3(R)
        out[0], out[1], out[2] = w[0], w[1], w[2]
        return
    k = 0.5 * (1.0 + theta * theta / 6.0) if theta < 1e-6 else theta / (2.0 * sin_t)
    out[0], out[1], out[2] = k * v0, k * v1, k * v2


@njit(cache=True)
def _all_finite(v):
    for i in range(v.shape[0]):
        if not np.isfinite(v[i]):
            return False
    return True


@njit(cache=True, error_model="numpy")
def limb_step(x, weight, w_meas, has_meas, w_des, has_des, gains, ramp_time, tau,
              decay_time, dt, trust, bounds, has_bounds, saturation, has_saturation, out):
    """The next per-limb state (13,) into out; see damping_controller.limb_update.

    gains (6, 6): rows contact K_d, K_s, K_f, then non-contact K_d, K_s, K_f; the has_*
    flags say whether w_meas, w_des, bounds, saturation are given (else their values are
    unused)."""
    s = x[6]
    step = dt / ramp_time
    s = min(max(weight, s - step), s + step)
    w_filt = x[7:13].copy()
    have_meas = has_meas and _all_finite(w_meas)
    if have_meas:
        if not _all_finite(w_filt):
            w_filt[:] = w_meas
        if tau <= 0.0:
            w_filt[:] = w_meas
        else:
            alpha = dt / (tau + dt)
            for i in range(6):
                w_filt[i] = w_filt[i] + alpha * (w_meas[i] - w_filt[i])
    err = np.zeros(6)
    if have_meas and has_des and _all_finite(w_des):
        for i in range(6):
            err[i] = w_filt[i] - w_des[i]
    K_d, K_s, K_f = np.empty(6), np.empty(6), np.empty(6)
    if s <= 0.0:
        K_d[:], K_s[:], K_f[:] = gains[3], gains[4], gains[5]
    elif s >= 1.0:
        K_d[:], K_s[:], K_f[:] = gains[0], gains[1], gains[2]
    else:
        for i in range(6):
            cd, cs, cf = gains[0, i], gains[1, i], gains[2, i]
            nd, ns, nf = gains[3, i], gains[4, i], gains[5, i]
            kd = 1.0 / ((1.0 - s) / nd + s / cd)
            a = (1.0 - s) * ns / nd + s * cs / cd
            b = (1.0 - s) * nf / nd + s * cf / cd
            K_d[i], K_s[i], K_f[i] = kd, a * kd, b * kd
    if has_saturation and _all_finite(saturation):
        aa = 0.0
        for i in range(3, 6):
            if K_f[i] > 0.0:
                aa += saturation[i] * saturation[i]
        if np.isfinite(aa) and aa > 1e-12:
            ae = 0.0
            for i in range(3, 6):
                if K_f[i] > 0.0:
                    ae += saturation[i] * err[i]
            e = max(0.0, -ae / aa)
            for i in range(6):
                err[i] = err[i] + e * saturation[i]
    if trust < 1.0:
        trust = min(max(trust, 0.0), 1.0)
        for i in range(6):
            decay = (1.0 - trust) * K_d[i] / decay_time if K_f[i] > 0.0 else 0.0
            K_s[i] = K_s[i] + decay
            K_f[i] = K_f[i] * trust
    dr = x[:6]
    rate = np.empty(6)
    for i in range(6):
        rate[i] = (-K_s[i] * dr[i] + K_f[i] * (err[i] - 0.0)) / K_d[i]
    _compose_rotvec(dt * rate[0], dt * rate[1], dt * rate[2], dr[0], dr[1], dr[2], out)
    for i in range(3, 6):
        out[i] = dr[i] + dt * rate[i]
    if not _all_finite(out[:6]):
        out[:6] = dr
    if has_bounds:
        for i in range(6):
            out[i] = min(max(out[i], -bounds[i]), bounds[i])
    out[6] = s
    out[7:13] = w_filt


def warm_up() -> None:
    """Compile (or load from numba's cache) limb_step with the argument types of
    DampingController (writeable C float64 arrays, floats, booleans)."""
    x, v, out = np.zeros(13), np.zeros(6), np.empty(13)
    gains = np.ones((6, 6))
    limb_step(x, 1.0, v, True, v, True, gains, 0.1, 0.01, 1.0, 0.005, 0.5, np.ones(6), True,
              v, False, out)
