"""Box-constrained QP with a scaled identity plus rank-six Hessian, compiled with numba: the
per-knot QP of the centroidal DDP (control/ddp.py) and the wrench projection of the preview
planner (`project_wrench_kernel`).

min 0.5 x^T (r I + Bs^T S Bs) x + g^T x  s.t.  lo <= x <= hi, with Bs (6, n), S (6, 6):
projected Newton on the free set (Bertsekas 1982; Tassa et al., ICRA 2014), every solve with
the free block through the 6x6 matrix T = r I + S Bs_F Bs_F^T (push-through identity), LU
factored with partial pivoting, so a solve costs O(n).
"""

from __future__ import annotations

import numpy as np
from numba import njit

# fastmath without 'nnan'/'ninf': non-finite values must stay detectable (failure handling).
FASTMATH = {"nsz", "arcp", "contract", "reassoc"}
# Active-set settings (iteration cap, gradient tolerance for releasing a bound).
_QP_MAX_ITER = 200
_QP_MIN_GRAD = 1e-12


@njit(cache=True, fastmath=FASTMATH, error_model="numpy")
def _lu_factor(T, piv):
    """In-place LU with partial pivoting of a small square matrix; False if singular."""
    m = T.shape[0]
    for k in range(m):
        p = k
        big = abs(T[k, k])
        for i in range(k + 1, m):
            if abs(T[i, k]) > big:
                big = abs(T[i, k])
                p = i
        if not big > 0.0:
            return False
        piv[k] = p
        if p != k:
            for j in range(m):
                T[k, j], T[p, j] = T[p, j], T[k, j]
        inv = 1.0 / T[k, k]
        for i in range(k + 1, m):
            T[i, k] *= inv
            f = T[i, k]
            for j in range(k + 1, m):
                T[i, j] -= f * T[k, j]
    return True


@njit(cache=True, fastmath=FASTMATH, error_model="numpy")
def lu_solve(T, piv, b):
    """Solve in place (LU, piv) x = b for a vector b (m,)."""
    m = T.shape[0]
    for k in range(m):
        p = piv[k]
        if p != k:
            b[k], b[p] = b[p], b[k]
    for i in range(m):
        for j in range(i):
            b[i] -= T[i, j] * b[j]
    for i in range(m - 1, -1, -1):
        for j in range(i + 1, m):
            b[i] -= T[i, j] * b[j]
        b[i] /= T[i, i]


@njit(cache=True, fastmath=FASTMATH, error_model="numpy")
def _factor_free(n, r, S, Bs, free, T, piv, C):
    """C = Bs_F Bs_F^T and the LU of T = r I + S C (6, 6)."""
    C[:, :] = 0.0
    for i in range(n):
        if free[i]:
            for a in range(6):
                ba = Bs[a, i]
                for b in range(a, 6):
                    C[a, b] += ba * Bs[b, i]
    for a in range(6):
        for b in range(a):
            C[a, b] = C[b, a]
    T[:, :] = S @ C
    for a in range(6):
        T[a, a] += r
    return _lu_factor(T, piv)


@njit(cache=True, fastmath=FASTMATH, error_model="numpy")
def _qp_value_grad(n, r, S, Bs, g, x, grad):
    """Value 0.5 x^T H x + g^T x and gradient H x + g of H = r I + Bs^T S Bs."""
    y = np.zeros(6)
    for i in range(n):
        for a in range(6):
            y[a] += Bs[a, i] * x[i]
    z = S @ y
    value = 0.5 * (y @ z)
    for i in range(n):
        value += x[i] * (g[i] + 0.5 * r * x[i])
        s = 0.0
        for a in range(6):
            s += Bs[a, i] * z[a]
        grad[i] = g[i] + r * x[i] + s
    return value


@njit(cache=True, fastmath=FASTMATH, error_model="numpy")
def _solve_free(n, r, S, Bs, free, T, piv, rhs, out):
    """out_F = H_FF^-1 rhs_F = (rhs - Bs_F^T T^-1 S Bs_F rhs) / r (Woodbury); out_C = 0."""
    y = np.zeros(6)
    for i in range(n):
        if free[i]:
            for a in range(6):
                y[a] += Bs[a, i] * rhs[i]
    w = S @ y
    lu_solve(T, piv, w)
    for i in range(n):
        if free[i]:
            s = 0.0
            for a in range(6):
                s += Bs[a, i] * w[a]
            out[i] = (rhs[i] - s) / r
        else:
            out[i] = 0.0


@njit(cache=True, fastmath=FASTMATH, error_model="numpy")
def _update_free(n, x, grad, lo, hi, free):
    """Clamped set of Tassa 2014 Alg. 3: at a bound with the gradient pushing outward."""
    changed = False
    nfree = 0
    for i in range(n):
        clamped = (x[i] <= lo[i] and grad[i] > 0.0) or (x[i] >= hi[i] and grad[i] < 0.0)
        f = not clamped
        if f != free[i]:
            changed = True
        free[i] = f
        nfree += f
    return changed, nfree


@njit(cache=True, fastmath=FASTMATH, error_model="numpy")
def box_qp(n, r, S, Bs, g, lo, hi, x, free, T, piv, C):
    """Box QP min 0.5 x^T H x + g^T x s.t. lo <= x <= hi, H = r I + Bs^T S Bs (r > 0).

    The box QP of Tassa 2014 (control-limited DDP), solved exactly by a primal active-set
    method (projected Newton along the projection arc stalls when many bounds become active
    at once, e.g. on a cold start): Newton step on the free set with the clamped variables
    held, ratio test against the bounds, release of the clamped variable whose gradient
    points inward the most. Every step costs O(n) through the 6x6 matrix T = r I + S C_F.
    x (n_max,) holds the initial guess and receives the solution; free, T (LU), piv and C
    describe the final free set. Returns False if a factorization failed.
    """
    grad = np.empty(n)
    step = np.empty(n)
    rhs = np.empty(n)
    xc = np.empty(n)
    for i in range(n):
        x[i] = min(max(x[i], lo[i]), hi[i])
    _qp_value_grad(n, r, S, Bs, g, x, grad)
    _update_free(n, x, grad, lo, hi, free)
    for _ in range(_QP_MAX_ITER):
        if not _factor_free(n, r, S, Bs, free, T, piv, C):
            return False
        # Minimizer over the free set with the clamped variables held: x_F + step_F.
        for i in range(n):
            xc[i] = 0.0 if free[i] else x[i]
        _qp_value_grad(n, r, S, Bs, g, xc, rhs)
        _solve_free(n, r, S, Bs, free, T, piv, rhs, step)
        t, blocking, size = 1.0, -1, 0.0
        for i in range(n):
            if not free[i]:
                step[i] = 0.0
                continue
            step[i] = -step[i] - x[i]
            size = max(size, abs(step[i]))
            if step[i] < 0.0 and x[i] + t * step[i] < lo[i]:
                t, blocking = (lo[i] - x[i]) / step[i], i
            elif step[i] > 0.0 and x[i] + t * step[i] > hi[i]:
                t, blocking = (hi[i] - x[i]) / step[i], i
        for i in range(n):
            x[i] = min(max(x[i] + t * step[i], lo[i]), hi[i])
        if blocking >= 0:
            free[blocking] = False
            continue
        _qp_value_grad(n, r, S, Bs, g, x, grad)
        worst, release = _QP_MIN_GRAD * (1.0 + size), -1
        for i in range(n):
            if not free[i]:
                inward = -grad[i] if x[i] <= lo[i] else grad[i]
                if inward > worst:
                    worst, release = inward, i
        if release < 0:
            break
        free[release] = True
    return _factor_free(n, r, S, Bs, free, T, piv, C)



@njit(cache=True, fastmath=FASTMATH, error_model="numpy")
def project_wrench_kernel(Rho, PxR, umax, c, w, regularization, lam):
    """lambda (n,) in [0, umax] minimizing ||G(c) lambda - w||^2 + regularization |lambda|^2.

    G(c) = [p x rho - c x rho; rho] (6, n) (eq. 1, moment about c first). The problem is the
    box QP above (`box_qp`) with H = 2 regularization I + G^T (2 I) G. Returns False on failure.
    """
    n = Rho.shape[0]
    G = np.empty((6, n))
    for i in range(n):
        rx, ry, rz = Rho[i, 0], Rho[i, 1], Rho[i, 2]
        G[0, i] = PxR[i, 0] - (c[1] * rz - c[2] * ry)
        G[1, i] = PxR[i, 1] - (c[2] * rx - c[0] * rz)
        G[2, i] = PxR[i, 2] - (c[0] * ry - c[1] * rx)
        G[3, i], G[4, i], G[5, i] = rx, ry, rz
    g = -2.0 * (G.T @ w)
    S = 2.0 * np.eye(6)
    lo = np.zeros(n)
    free = np.zeros(n, dtype=np.bool_)
    T, C = np.empty((6, 6)), np.empty((6, 6))
    piv = np.empty(6, dtype=np.int64)
    lam[:] = 0.0
    return box_qp(n, 2.0 * regularization, S, G, g, lo, umax, lam, free, T, piv, C)
