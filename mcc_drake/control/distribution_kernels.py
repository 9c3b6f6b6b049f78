"""Compiled tick of the wrench distributor (eq. 7-8), `mcc_drake.control.distribution`.

The numpy formulation (distribution_rows: G from the cached contact geometry and the CoM,
the ridge bounds, the warm start's projection, bounded_least_squares, eq. 8 per contact, and
wrench_in_contact_frame / wrench_about for the outputs) costs ~40 numpy calls on arrays of
48 ridges and 2-4 contacts per tick; here it is two compiled calls with the same formulas
(`WrenchDistributor.solve` stays the specification; tests/test_distribution.py runs both).
Only the CoM-dependent moment rows of G change per tick: the stacked vertices and ridges
come from the distributor's ContactGeometryCache.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from mcc_drake.control.bvls import bvls_kernel


@njit(cache=True, error_model="numpy")
def distribute(P, Rho, counts, contact_max, weights, c, w_des, sqrt_W, reg, min_force,
               max_force, x0, has_x0, max_iterations, block_pivoting_steps, lam, wrenches,
               wrench):
    """Eq. 7-8 for the stacked contact geometry P, Rho (n, 3) [m, -] (counts (k,) inputs per
    contact, contact_max (k,) [N] their ridge-force caps), plan weights (k,), CoM c (3,) [m]
    and w_des (6,) [moment about c; force] in W: lam (n,) [N] the ridge forces (clipped to
    their bounds), wrenches (k, 6) per contact about c, wrench (6,) = G lam. x0 (n,) the
    warm start (used when has_x0; non-finite entries as np.nan_to_num, then projected on the
    bounds), also the fallback of a failed solve (else the lower bounds). Returns
    (converged, iterations)."""
    n, k = P.shape[0], counts.shape[0]
    G = np.empty((6, n))
    for j in range(n):
        d0, d1, d2 = P[j, 0] - c[0], P[j, 1] - c[1], P[j, 2] - c[2]
        r0, r1, r2 = Rho[j, 0], Rho[j, 1], Rho[j, 2]
        G[0, j] = d1 * r2 - d2 * r1
        G[1, j] = d2 * r0 - d0 * r2
        G[2, j] = d0 * r1 - d1 * r0
        G[3, j], G[4, j], G[5, j] = r0, r1, r2
    lo, hi = np.empty(n), np.empty(n)
    start = 0
    for i in range(k):
        s = min(max(weights[i], 0.0), 1.0)
        upper = s * min(max_force, contact_max[i])
        lower = min(s * min_force, upper)
        for j in range(start, start + counts[i]):
            lo[j], hi[j] = lower, upper
        start += counts[i]
    x_start = np.empty(n)
    for j in range(n):
        if has_x0:
            v = x0[j]
            if np.isnan(v):
                v = 0.0
            x_start[j] = min(max(v, lo[j]), hi[j])
        else:
            x_start[j] = lo[j]
    A = np.empty((6, n))
    b = np.empty(6)
    for i in range(6):
        b[i] = sqrt_W[i] * w_des[i]
        for j in range(n):
            A[i, j] = sqrt_W[i] * G[i, j]
    x, converged, iterations = bvls_kernel(A, b, lo, hi, reg, x_start, has_x0, max_iterations,
                                           block_pivoting_steps)
    if not converged:
        x = x_start  # the projected warm start, or the lower bounds
    for j in range(n):
        lam[j] = min(max(x[j], lo[j]), hi[j])
    wrench[:] = 0.0
    start = 0
    for i in range(k):
        for r in range(6):
            s = 0.0
            for j in range(start, start + counts[i]):
                s += G[r, j] * lam[j]
            wrenches[i, r] = s
        start += counts[i]
    for r in range(6):
        s = 0.0
        for j in range(n):
            s += G[r, j] * lam[j]
        wrench[r] = s
    return converged, iterations


@njit(cache=True, error_model="numpy")
def contact_wrenches(wrenches, c, X_WC, frame, world):
    """Per contact i: the wrench wrenches[i] (6,) [moment about c; force] in W re-expressed
    about the origin of its contact frame X_WC[i] (k, 4, 4), in that frame's axes into
    frame[i] (as distribution.wrench_in_contact_frame) and in W's axes into world[i] (as
    contact.wrench_about)."""
    for i in range(wrenches.shape[0]):
        w, X = wrenches[i], X_WC[i]
        d0, d1, d2 = c[0] - X[0, 3], c[1] - X[1, 3], c[2] - X[2, 3]
        m0 = w[0] + (d1 * w[5] - d2 * w[4])
        m1 = w[1] + (d2 * w[3] - d0 * w[5])
        m2 = w[2] + (d0 * w[4] - d1 * w[3])
        for r in range(3):
            frame[i, r] = X[0, r] * m0 + X[1, r] * m1 + X[2, r] * m2
            frame[i, 3 + r] = X[0, r] * w[3] + X[1, r] * w[4] + X[2, r] * w[5]
            world[i, 3 + r] = w[3 + r]
        world[i, 0], world[i, 1], world[i, 2] = m0, m1, m2


def warm_up() -> None:
    """Compile (or load from numba's cache) with the argument types of
    WrenchDistributor.solve_compiled and WrenchDistributorSystem (C float64 / int64 arrays,
    floats, bools, ints)."""
    P, Rho = np.zeros((2, 3)), np.tile([0.0, 0.0, 1.0], (2, 1))
    lam, wrenches, wrench = np.empty(2), np.empty((1, 6)), np.empty(6)
    for has_x0 in (True, False):
        distribute(P, Rho, np.array([2], np.int64), np.array([10.0]), np.ones(1), np.zeros(3),
                   np.ones(6), np.ones(6), 1e-8, 0.0, 10.0, np.zeros(2), has_x0, 50, 4, lam,
                   wrenches, wrench)
    contact_wrenches(wrenches, np.zeros(3), np.eye(4).reshape(1, 4, 4), np.empty((1, 6)),
                     np.empty((1, 6)))
