"""Control-limited DDP for the centroidal model (eq. 2-4), compiled with numba.

Tassa, Mansard, Todorov, "Control-limited differential dynamic programming", ICRA 2014:
iLQR backward pass with a projected-Newton box QP per knot, forward rollout with a
backtracking line search on the expected reduction, Levenberg-Marquardt regularization of
V'_xx with the quadratic increase/decrease schedule of Tassa et al. (IROS 2012).

Structure exploited (why this is fast): B = d x[l+1] / d lambda is zero but for its last six
rows Bs (6, n) (v and omega), so Q_uu = r I + Bs^T S Bs (r = 2 w_lambda, S (6, 6) a block of
V'_xx) is a scaled identity plus rank six. Every solve with Q_uu restricted to the free set F
goes through the 6x6 matrix T = r I + S C_F, C_F = Bs_F Bs_F^T (push-through/Woodbury
identities), and the feedback gain is stored factored: K_F = -Bs_F^T Z, Z = T^-1 M (6, 12).
A knot costs O(n) instead of O(n^3).

Variable input size: inputs are padded to (N, n_max) arrays with per-knot counts nu (N,);
a flight knot has nu = 0. Per-input data: Rho (N, n_max, 3) ridges and PxR = p x rho
(N, n_max, 3), so that the moment about c is sum lambda (p x rho) - c x f.
Kernels: the model and cost (control/centroidal_kernels.py), the box QP per knot
(control/box_qp.py), the warm start (control/ddp_warm_start.py); this module is the DDP.
Cost (eq. 4): sum_{l<N} (x_l - xr_l)^T diag(wx) (x_l - xr_l) + w_lambda |lambda_l|^2
+ (x_N - xr_N)^T diag(wxN) (x_N - xr_N).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from mcc_drake.control.box_qp import FASTMATH as _FAST
from mcc_drake.control.box_qp import box_qp, lu_solve
from mcc_drake.control.centroidal_kernels import (
    _linearize,
    rollout_cost,
    step_into,
    trajectory_cost,
)

# Regularization schedule (Tassa 2012).
MU_MIN = 1e-8
MU_MAX = 1e10
DELTA0 = 1.6
# Line search step sizes 10^linspace(0, -3, 11) and minimum actual/expected reduction.
ALPHAS = 10.0 ** np.linspace(0.0, -3.0, 11)
_Z_MIN = 0.0

# Status codes returned by `solve_kernel`.
STATUS_OK = 0
STATUS_LINE_SEARCH_FAILED = 1
STATUS_BACKWARD_FAILED = 2
STATUS_NOT_FINITE = 3


@njit(cache=True, fastmath=_FAST, error_model="numpy")
def backward_pass(
    xs,
    us,
    nu,
    Rho,
    PxR,
    umax,
    mass,
    I_W,
    I_inv,
    dt,
    x_ref,
    wx,
    wxN,
    w_lambda,
    mu,
    k,
    free,
    Z,
    Bs,
    dV,
):
    """Fill k (N, n_max), free (N, n_max), Z (N, 6, 12), Bs (N, 6, n_max); dV = [k^T Q_u,
    0.5 k^T Q_uu k] summed. Returns the gradient measure max_l max_i |k|/(|u|+1), or -1 on a
    failed box QP."""
    N = us.shape[0]
    Vx = 2.0 * wxN * (xs[N] - x_ref[N])
    Vxx = np.diag(2.0 * wxN)
    A = np.empty((12, 12))
    T = np.empty((6, 6))
    C = np.empty((6, 6))
    piv = np.empty(6, dtype=np.int64)
    r = 2.0 * w_lambda
    dV[0] = 0.0
    dV[1] = 0.0
    gnorm = 0.0
    for l in range(N - 1, -1, -1):
        n = nu[l]
        B = Bs[l]
        _linearize(xs[l], n, Rho[l], PxR[l], us[l], mass, I_W, I_inv, dt, A, B)
        VA = Vxx @ A
        Qx = 2.0 * wx * (xs[l] - x_ref[l]) + A.T @ Vx
        Qxx = A.T @ VA
        for j in range(12):
            Qxx[j, j] += 2.0 * wx[j]
        S0 = Vxx[6:12, 6:12].copy()
        M0 = VA[6:12, :].copy()
        S = S0.copy()
        M = M0.copy()
        for a in range(6):
            S[a, a] += mu
            for j in range(12):
                M[a, j] += mu * A[6 + a, j]
        Qu = np.empty(n)
        lo = np.empty(n)
        hi = np.empty(n)
        for i in range(n):
            s = 0.0
            for a in range(6):
                s += B[a, i] * Vx[6 + a]
            Qu[i] = r * us[l, i] + s
            lo[i] = -us[l, i]
            hi[i] = umax[l, i] - us[l, i]
            k[l, i] = 0.0
        Zl = Z[l]
        if n == 0:
            Zl[:, :] = 0.0
            Vx = Qx
            Vxx = 0.5 * (Qxx + Qxx.T)
            continue
        if not box_qp(n, r, S, B, Qu, lo, hi, k[l], free[l], T, piv, C):
            return -1.0
        # Z = T^-1 M, K_F = -Bs_F^T Z.
        for j in range(12):
            col = M[:, j].copy()
            lu_solve(T, piv, col)
            Zl[:, j] = col
        Bk = np.zeros(6)
        Bk_free = np.zeros(6)
        BQu_free = np.zeros(6)
        kk = 0.0
        for i in range(n):
            ki = k[l, i]
            kk += ki * ki
            dV[0] += ki * Qu[i]
            for a in range(6):
                Bk[a] += B[a, i] * ki
            if free[l, i]:
                for a in range(6):
                    Bk_free[a] += B[a, i] * ki
                    BQu_free[a] += B[a, i] * Qu[i]
            g = abs(ki) / (abs(us[l, i]) + 1.0)
            if g > gnorm:
                gnorm = g
        dV[1] += 0.5 * (r * kk + Bk @ (S0 @ Bk))
        UK = -(C @ Zl)
        KtK = Zl.T @ (C @ Zl)
        Ktk = -(Zl.T @ Bk_free)
        S0UK = S0 @ UK
        Vx = Qx + r * Ktk + UK.T @ (S0 @ Bk) - Zl.T @ BQu_free + M0.T @ Bk
        KtQux = UK.T @ M0
        Vxx = Qxx + r * KtK + UK.T @ S0UK + KtQux + KtQux.T
        Vxx = 0.5 * (Vxx + Vxx.T)
    return gnorm


@njit(cache=True, fastmath=_FAST, error_model="numpy")
def forward_pass(
    x0,
    xs,
    us,
    nu,
    Rho,
    PxR,
    umax,
    k,
    free,
    Z,
    Bs,
    alpha,
    mass,
    I_W,
    I_inv,
    grav,
    dt,
    x_ref,
    wx,
    wxN,
    w_lambda,
    xs_new,
    us_new,
):
    """Rollout of u = clamp(u + alpha k + K (x_new - x), 0, umax); returns the new cost."""
    N = us.shape[0]
    xs_new[0, :] = x0
    dx = np.empty(12)
    for l in range(N):
        for j in range(12):
            dx[j] = xs_new[l, j] - xs[l, j]
        zd = Z[l] @ dx
        B = Bs[l]
        for i in range(nu[l]):
            u = us[l, i] + alpha * k[l, i]
            if free[l, i]:
                for a in range(6):
                    u -= B[a, i] * zd[a]
            us_new[l, i] = min(max(u, 0.0), umax[l, i])
        for i in range(nu[l], us.shape[1]):
            us_new[l, i] = 0.0
        step_into(
            xs_new[l], nu[l], Rho[l], PxR[l], us_new[l], mass, I_W, I_inv, grav, dt, xs_new[l + 1]
        )
    return trajectory_cost(xs_new, us_new, nu, x_ref, wx, wxN, w_lambda)


@njit(cache=True, error_model="numpy")
def _increase_mu(reg):
    reg[1] = max(DELTA0, reg[1] * DELTA0)
    reg[0] = max(MU_MIN, reg[0] * reg[1])


@njit(cache=True, error_model="numpy")
def _decrease_mu(reg):
    reg[1] = min(1.0 / DELTA0, reg[1] / DELTA0)
    reg[0] = reg[0] * reg[1] if reg[0] * reg[1] > MU_MIN else 0.0


# nogil: the MPC prefetch (control/mpc_prefetch.py) runs it in a worker thread while the
# control loop waits or runs the other stages.
@njit(cache=True, nogil=True, error_model="numpy")
def solve_kernel(
    x0,
    us,
    nu,
    Rho,
    PxR,
    umax,
    mass,
    I_W,
    I_inv,
    grav,
    dt,
    x_ref,
    wx,
    wxN,
    w_lambda,
    max_iter,
    tol_cost,
    tol_grad,
    reg,
    xs,
    out,
    use_nominal,
):
    """Run up to max_iter DDP iterations in place on us (N, n_max) and xs (N+1, 12).

    use_nominal: xs holds on entry a nominal trajectory (the previous plan shifted in time)
    to linearize the first iteration about, instead of the open-loop rollout of us from x0.
    The rollout of a warm start from a perturbed x0 over a 2 s horizon diverges (CoM errors
    drive the base rotation), while the first forward pass runs closed loop with the gains.
    reg = [mu, delta] is the regularization state (kept across calls). out receives
    [cost, iterations, converged, status].
    """
    N, n_max = us.shape
    k = np.zeros((N, n_max))
    free = np.zeros((N, n_max), dtype=np.bool_)
    Z = np.zeros((N, 6, 12))
    Bs = np.zeros((N, 6, n_max))
    xs_new = np.empty_like(xs)
    us_new = np.empty_like(us)
    xs_open = np.empty_like(xs)
    dV = np.zeros(2)
    args = (mass, I_W, I_inv, grav, dt, x_ref, wx, wxN, w_lambda)
    cost = rollout_cost(x0, us, nu, Rho, PxR, *args, xs_open)
    if not use_nominal:
        xs[:, :] = xs_open
    status = STATUS_OK if np.isfinite(cost) or use_nominal else STATUS_NOT_FINITE
    converged = False
    it = 0
    while it < max_iter and status != STATUS_NOT_FINITE:
        it += 1
        gnorm = backward_pass(
            xs,
            us,
            nu,
            Rho,
            PxR,
            umax,
            mass,
            I_W,
            I_inv,
            dt,
            x_ref,
            wx,
            wxN,
            w_lambda,
            reg[0],
            k,
            free,
            Z,
            Bs,
            dV,
        )
        if gnorm < 0.0 or not np.isfinite(dV[0] + dV[1]):
            status = STATUS_BACKWARD_FAILED
            if use_nominal:
                use_nominal = False
                xs[:, :] = xs_open
                continue
            _increase_mu(reg)
            if reg[0] > MU_MAX:
                break
            continue
        if not use_nominal and (gnorm < tol_grad or dV[0] + dV[1] >= 0.0):
            # Stationary: no descent direction left within the bounds.
            converged = True
            status = STATUS_OK
            break
        accepted = False
        new_cost = cost
        for alpha in ALPHAS:
            new_cost = forward_pass(
                x0,
                xs,
                us,
                nu,
                Rho,
                PxR,
                umax,
                k,
                free,
                Z,
                Bs,
                alpha,
                mass,
                I_W,
                I_inv,
                grav,
                dt,
                x_ref,
                wx,
                wxN,
                w_lambda,
                xs_new,
                us_new,
            )
            if not np.isfinite(new_cost):
                continue
            expected = -alpha * (dV[0] + alpha * dV[1])
            if use_nominal:
                accepted = new_cost < cost or not np.isfinite(cost)
            else:
                accepted = expected > 0.0 and (cost - new_cost) / expected > _Z_MIN
            if accepted:
                break
        if not accepted:
            status = STATUS_LINE_SEARCH_FAILED
            if use_nominal:
                use_nominal = False
                xs[:, :] = xs_open
                continue
            _increase_mu(reg)
            if reg[0] > MU_MAX:
                break
            continue
        status = STATUS_OK
        _decrease_mu(reg)
        xs[:, :] = xs_new
        us[:, :] = us_new
        dcost = cost - new_cost
        cost = new_cost
        if not use_nominal and dcost < tol_cost * abs(cost):
            converged = True
            break
        use_nominal = False
    if use_nominal:
        xs[:, :] = xs_open
    out[0] = cost
    out[1] = it
    out[2] = 1.0 if converged else 0.0
    out[3] = status

