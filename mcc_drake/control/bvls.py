"""Bounded-variable least squares with few rows, compiled with numba (the solver of eq. 7).

    min_x ||A x - b||^2 + reg ||x||^2   s.t.  lo <= x <= hi          A (m, n), m small (6)

The algorithm of `mcc_drake.control.distribution.bounded_least_squares` (documented there),
step for step: a few primal-dual active-set (block pivoting) steps from the warm start, then,
if they do not settle, Lawson-Hanson / Stark-Parker pivoting from the feasible warm start with
the anti-cycling rule. The free-set subproblem is solved in closed form,
x_F = A_F^T (A_F A_F^T + reg I)^-1 r, by a Cholesky factorization of the m x m matrix (it is
symmetric positive definite thanks to the reg floor). No fastmath: the comparisons with the
bounds and the tolerance decide the active set and must be IEEE-exact.
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True, error_model="numpy")
def _free_set_solution(A, r, reg, free, out) -> None:
    """out (n,) = A_F^T (A_F A_F^T + max(reg, floor) I)^-1 r, 0 off the free set."""
    m, n = A.shape
    M = np.zeros((m, m))
    for i in range(m):
        for j in range(i + 1):
            s = 0.0
            for k in range(n):
                if free[k]:
                    s += A[i, k] * A[j, k]
            M[i, j] = s
            M[j, i] = s
    trace = 0.0
    for i in range(m):
        trace += M[i, i]
    shift = max(reg, 1e-13 * (1.0 + trace))
    for i in range(m):
        M[i, i] += shift
    # Cholesky M = L L^T (in the lower triangle of M), then two triangular solves.
    for j in range(m):
        s = M[j, j]
        for k in range(j):
            s -= M[j, k] * M[j, k]
        M[j, j] = np.sqrt(s)
        for i in range(j + 1, m):
            s = M[i, j]
            for k in range(j):
                s -= M[i, k] * M[j, k]
            M[i, j] = s / M[j, j]
    y = r.copy()
    for i in range(m):
        s = y[i]
        for k in range(i):
            s -= M[i, k] * y[k]
        y[i] = s / M[i, i]
    for i in range(m - 1, -1, -1):
        s = y[i]
        for k in range(i + 1, m):
            s -= M[k, i] * y[k]
        y[i] = s / M[i, i]
    for k in range(n):
        if free[k]:
            s = 0.0
            for i in range(m):
                s += y[i] * A[i, k]
            out[k] = s
        else:
            out[k] = 0.0


@njit(cache=True, error_model="numpy")
def _gradient(A, b, reg, x, grad) -> None:
    """grad (n,) = A^T (A x - b) + reg x."""
    m, n = A.shape
    res = -b.copy()
    for i in range(m):
        for k in range(n):
            res[i] += A[i, k] * x[k]
    for k in range(n):
        s = reg * x[k]
        for i in range(m):
            s += A[i, k] * res[i]
        grad[k] = s


@njit(cache=True, error_model="numpy")
def _rhs(A, b, x_bound, out) -> None:
    """out (m,) = b - A x_bound."""
    m, n = A.shape
    for i in range(m):
        s = b[i]
        for k in range(n):
            s -= A[i, k] * x_bound[k]
        out[i] = s


@njit(cache=True, error_model="numpy")
def _block_pivoting(A, b, lo, hi, reg, x0, free, movable, tol, max_steps, x):
    """Primal-dual active set from (x0, free); x (n,) receives the result. Returns
    (converged, steps); free is modified."""
    n = x0.size
    at_hi = np.empty(n, dtype=np.bool_)
    for k in range(n):
        at_hi[k] = (not free[k]) and x0[k] >= hi[k] and movable[k]
    x_bound = np.empty(n)
    z = np.empty(n)
    grad = np.empty(n)
    r = np.empty(b.size)
    for step in range(max_steps):
        for k in range(n):
            x_bound[k] = 0.0 if free[k] else (hi[k] if at_hi[k] else lo[k])
        _rhs(A, b, x_bound, r)
        _free_set_solution(A, r, reg, free, z)
        for k in range(n):
            x[k] = x_bound[k] + z[k]
        _gradient(A, b, reg, x, grad)
        changed = False
        for k in range(n):
            below = free[k] and x[k] < lo[k]
            above = free[k] and x[k] > hi[k]
            release = movable[k] and not free[k] and (
                grad[k] > tol if at_hi[k] else grad[k] < -tol)
            if below or above or release:
                changed = True
            free[k] = (free[k] and not below and not above) or release
            at_hi[k] = (at_hi[k] and not release) or above
        if not changed:
            return True, step + 1
    for k in range(n):
        x[k] = min(max(x[k], lo[k]), hi[k])
    return False, max_steps


@njit(cache=True, error_model="numpy")
def _minimize_on_free_set(A, b, lo, hi, reg, x, free) -> None:
    """Move x (in place) toward the free-set optimum until the first bound; the blocking
    variables leave the free set; repeat until the optimum is inside the bounds."""
    n = x.size
    x_bound = np.empty(n)
    z = np.empty(n)
    r = np.empty(b.size)
    while free.any():
        for k in range(n):
            x_bound[k] = 0.0 if free[k] else x[k]
        _rhs(A, b, x_bound, r)
        _free_set_solution(A, r, reg, free, z)
        inside = True
        for k in range(n):
            if free[k] and not (lo[k] < z[k] < hi[k]):
                inside = False
                break
        if inside:
            for k in range(n):
                if free[k]:
                    x[k] = z[k]
            return
        best, k_best = np.inf, -1
        for k in range(n):
            if not free[k]:
                continue
            d = z[k] - x[k]
            if z[k] <= lo[k]:
                step = (lo[k] - x[k]) / d
            elif z[k] >= hi[k]:
                step = (hi[k] - x[k]) / d
            else:
                step = 1.0
            step = min(max(step, 0.0), 1.0) if np.isfinite(step) else 0.0
            if step < best:
                best, k_best = step, k
        for k in range(n):
            if free[k]:
                x[k] = min(max(x[k] + best * (z[k] - x[k]), lo[k]), hi[k])
        x[k_best] = lo[k_best] if z[k_best] <= lo[k_best] else hi[k_best]
        for k in range(n):
            if free[k] and (x[k] <= lo[k] or x[k] >= hi[k]):
                free[k] = False


@njit(cache=True, error_model="numpy")
def bvls_kernel(A, b, lo, hi, reg, x0, has_x0, max_iterations, block_pivoting_steps):
    """(x (n,), converged, iterations) of min ||A x - b||^2 + reg ||x||^2, lo <= x <= hi."""
    m, n = A.shape
    movable = hi > lo
    atb_max = 0.0
    for k in range(n):
        s = 0.0
        for i in range(m):
            s += A[i, k] * b[i]
        atb_max = max(atb_max, abs(s))
    tol = 1e-10 * (1.0 + atb_max)
    x = np.empty(n)
    free = np.empty(n, dtype=np.bool_)
    for k in range(n):
        x[k] = min(max(x0[k], lo[k]), hi[k]) if has_x0 else lo[k]
        free[k] = movable[k] and ((x[k] > lo[k] and x[k] < hi[k]) or not has_x0)
    x_pdas = np.empty(n)
    converged, iterations = _block_pivoting(A, b, lo, hi, reg, x, free, movable, tol,
                                            block_pivoting_steps, x_pdas)
    if converged:
        return x_pdas, True, iterations
    # Restart from the feasible warm start (or the lower bounds): its free set is small.
    for k in range(n):
        free[k] = movable[k] and x[k] > lo[k] and x[k] < hi[k]
    # Anti-cycling: a variable freed for a KKT violation of rounding size that goes straight
    # back to its bound with x unchanged is set aside until x moves.
    stalled = np.zeros(n, dtype=np.bool_)
    x_before = x.copy()
    grad = np.empty(n)
    j = -1
    for pivots in range(max_iterations):
        _minimize_on_free_set(A, b, lo, hi, reg, x, free)
        if pivots > 0:
            moved, x_abs = 0.0, 0.0
            for k in range(n):
                moved = max(moved, abs(x[k] - x_before[k]))
                x_abs = max(x_abs, abs(x[k]))
            if moved <= 1e-12 * (1.0 + x_abs):
                stalled[j] = True
            else:
                stalled[:] = False
        x_before[:] = x
        _gradient(A, b, reg, x, grad)
        best, j = -np.inf, 0
        for k in range(n):
            v = 0.0
            if movable[k] and not free[k] and not stalled[k]:
                if x[k] >= hi[k]:
                    v = grad[k]
                elif x[k] <= lo[k]:
                    v = -grad[k]
            if v > best:
                best, j = v, k
        if n == 0 or best <= tol:
            return x, True, iterations + pivots
        free[j] = True
    return x, False, iterations + max_iterations


def warm_up() -> None:
    """Compile (or load from numba's cache) bvls_kernel with the argument types of
    `distribution.bounded_least_squares` (C float64 arrays, float, bool, ints), so that no
    compile happens at the first tick of a real-time run."""
    A = np.ones((6, 2))
    lo, hi = np.zeros(2), np.ones(2)
    bvls_kernel(A, np.ones(6), lo, hi, 1e-6, lo.copy(), True, 50, 4)
