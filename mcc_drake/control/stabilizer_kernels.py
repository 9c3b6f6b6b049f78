"""Compiled eq. 5-6 of the centroidal stabilizer (`stabilizer.stabilizing_wrench`).

The numpy formulation is ~25 calls on 3-vectors (two rpy matrices, the SO(3) log, four
gain products); here it is one compiled call with the same formulas (`stabilizer.py` stays
the specification; tests/test_stabilizer.py runs both side by side).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from mcc_drake.control.ik_kernels import log3, rpy_matrix


@njit(cache=True, error_model="numpy")
def stabilizing_wrench(x_des, x_act, w_mpc, gains, out) -> bool:
    """w^d = w_mpc + dw (eq. 5-6) into out (6,) [moment; force]; gains (4, 3) rows P_L, D_L,
    P_A, D_A. Returns False (out unset) if any input is not finite."""
    for i in range(12):
        if not (np.isfinite(x_des[i]) and np.isfinite(x_act[i])):
            return False
    for i in range(6):
        if not np.isfinite(w_mpc[i]):
            return False
    R_d, R_a, E = np.empty((3, 3)), np.empty((3, 3)), np.empty((3, 3))
    rpy_matrix(x_des[3:6], R_d)
    rpy_matrix(x_act[3:6], R_a)
    for i in range(3):
        for j in range(3):
            E[i, j] = R_d[i, 0] * R_a[j, 0] + R_d[i, 1] * R_a[j, 1] + R_d[i, 2] * R_a[j, 2]
    e = log3(E)
    for i in range(3):
        out[i] = w_mpc[i] + (gains[2, i] * e[i] + gains[3, i] * (x_des[9 + i] - x_act[9 + i]))
        out[3 + i] = w_mpc[3 + i] + (gains[0, i] * (x_des[i] - x_act[i])
                                     + gains[1, i] * (x_des[6 + i] - x_act[6 + i]))
    return True


@njit(cache=True, error_model="numpy")
def stabilizer_step(x_des, x_act, w_mpc, base, use_base, F, has_F, state, a, gains, out,
                    new_state) -> bool:
    """One tick of the CentroidalStabilizerSystem (its specification: control/stabilizer.py
    `filter_update` and `desired_wrench`, tests/test_stabilizer.py compares them).

    state (0,) (no filter), (7,) [v, omega, initialized] or (11,) (also the commanded
    omega and its flag) into new_state: a first-order step y += a (u - y) of each finite
    input (an uninitialized filter takes the sample). out (6,) = w_mpc + dw (eq. 5-6) about
    the filtered measured rate, with the commanded base's orientation and filtered rate as
    the angular reference when use_base (base (6,) [rpy, omega_W]), minus [0; F] when has_F
    and F (3,) is finite. Returns False (out unset) when an input of the wrench is not
    finite (the numpy functions then raise the SensorError naming it)."""
    n = state.shape[0]
    for i in range(n):
        new_state[i] = state[i]
    xa = x_act.copy()
    xd = x_des.copy()
    if n >= 7:
        finite = True
        for i in range(6):
            if not np.isfinite(x_act[6 + i]):
                finite = False
        if finite:
            for i in range(6):
                u = x_act[6 + i]
                y = u if state[6] < 0.5 else state[i] + a * (u - state[i])
                new_state[i] = y
                xa[6 + i] = y
            new_state[6] = 1.0
    if use_base:
        omega = base[3:6].copy()
        if n >= 11 and np.isfinite(omega[0]) and np.isfinite(omega[1]) and np.isfinite(omega[2]):
            for i in range(3):
                u = base[3 + i]
                y = u if state[10] < 0.5 else state[7 + i] + a * (u - state[7 + i])
                new_state[7 + i] = y
                omega[i] = y
            new_state[10] = 1.0
        for i in range(3):
            if not (np.isfinite(base[i]) and np.isfinite(omega[i])):
                return False
            xd[3 + i] = base[i]
            xd[9 + i] = omega[i]
    if not stabilizing_wrench(xd, xa, w_mpc, gains, out):
        return False
    if has_F and np.isfinite(F[0]) and np.isfinite(F[1]) and np.isfinite(F[2]):
        for i in range(3):
            out[3 + i] -= F[i]
    return True


def warm_up() -> None:
    """Compile (or load from numba's cache) with the argument types of
    CentroidalStabilizerSystem (writeable C float64 arrays)."""
    stabilizing_wrench(np.zeros(12), np.zeros(12), np.zeros(6), np.ones((4, 3)), np.empty(6))
    for n in (0, 7, 11):
        stabilizer_step(np.zeros(12), np.zeros(12), np.zeros(6), np.zeros(6), True, np.zeros(3),
                        True, np.zeros(n), 0.5, np.ones((4, 3)), np.empty(6), np.empty(n))
