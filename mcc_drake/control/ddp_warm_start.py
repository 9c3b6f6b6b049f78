"""Warm start of the centroidal DDP (numba): the previous plan's states and inputs shifted
in time, knot by knot, keeping inputs only where the contact layout is unchanged."""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True, error_model="numpy")
def shift_states(prev_xs, shift_knots, xs):
    """xs (N+1, 12) = previous states linearly interpolated at knot times l + shift_knots."""
    Np = prev_xs.shape[0]
    j0 = int(np.floor(shift_knots))
    s = shift_knots - j0
    for l in range(xs.shape[0]):
        j = min(l + j0, Np - 1)
        j1 = min(j + 1, Np - 1)
        for m in range(12):
            xs[l, m] = (1.0 - s) * prev_xs[j, m] + s * prev_xs[j1, m]


@njit(cache=True, error_model="numpy")
def _same_layout(nu_a, sig_a, nu_b, sig_b):
    return nu_a == nu_b and abs(sig_a - sig_b) <= 1e-9 * (1.0 + abs(sig_b))


@njit(cache=True, error_model="numpy")
def gravity_share_into(n, Rho, umax, weight, u):
    """u_i = weight / sum_j max(rho_jz, 0) on upward ridges (equal share of m g), else 0."""
    total = 0.0
    for i in range(n):
        total += max(Rho[i, 2], 0.0)
    for i in range(u.shape[0]):
        u[i] = 0.0
    if total <= 0.0:
        return
    for i in range(n):
        if Rho[i, 2] > 0.0:
            u[i] = min(weight / total, umax[i])


@njit(cache=True, error_model="numpy")
def shift_warm_start(
    prev_us, prev_nu, prev_sig, nu, sig, Rho, umax, shift_knots, weight, us, reinit
):
    """Warm start us (N, n_max) from the previous inputs shifted by shift_knots (>= 0) knots.

    Knot l takes the linear interpolation of previous knots j = l + floor(shift) and j + 1
    (held at the last knot), using only those whose contact layout (count and signature)
    equals the new one; a knot with no matching neighbour gets the gravity share and is
    flagged in reinit (N,) so that the caller may replace it by a static-balance guess.
    """
    N = nu.shape[0]
    Np = prev_nu.shape[0]
    j0 = int(np.floor(shift_knots))
    s = shift_knots - j0
    for l in range(N):
        j = min(l + j0, Np - 1)
        j1 = min(j + 1, Np - 1)
        ok0 = Np > 0 and _same_layout(prev_nu[j], prev_sig[j], nu[l], sig[l])
        ok1 = Np > 0 and _same_layout(prev_nu[j1], prev_sig[j1], nu[l], sig[l])
        reinit[l] = not (ok0 or ok1)
        if ok0 and ok1:
            for i in range(us.shape[1]):
                us[l, i] = (1.0 - s) * prev_us[j, i] + s * prev_us[j1, i]
        elif ok0:
            us[l, :] = prev_us[j, :]
        elif ok1:
            us[l, :] = prev_us[j1, :]
        else:
            gravity_share_into(nu[l], Rho[l], umax[l], weight, us[l])
