"""Bounded-variable least squares in numpy: the reference the compiled solver is tested against.

`bounded_least_squares` here is the algorithm of `mcc_drake.control.bvls.bvls_kernel` (which
`mcc_drake.control.distribution.bounded_least_squares` calls) written with numpy arrays; the
tests check that both give the same solution, convergence flag and pivot count.
"""

import numpy as np


def _free_set_solution(A: np.ndarray, r: np.ndarray, reg: float, free: np.ndarray) -> np.ndarray:
    """argmin_z ||A_F z - r||^2 + reg ||z||^2 = A_F^T (A_F A_F^T + reg I)^-1 r, scattered into
    an (n,) vector that is 0 off the free set F (A has 6 rows, so this is a 6 x 6 solve)."""
    A_F = A * free
    M = A_F @ A.T
    # A floor keeps the 6 x 6 system solvable when reg = 0 and A_F is rank deficient.
    M.flat[:: M.shape[0] + 1] += max(reg, 1e-13 * (1.0 + M.trace()))
    return np.linalg.solve(M, r) @ A_F


def bounded_least_squares(
    A: np.ndarray,
    b: np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
    reg: float,
    x0: np.ndarray | None = None,
    max_iterations: int = 500,
    block_pivoting_steps: int = 4,
) -> tuple[np.ndarray, bool, int]:
    """Exact min ||A x - b||^2 + reg ||x||^2 s.t. lo <= x <= hi (A (m, n) with few rows m).

    A few primal-dual active-set steps (block pivoting: fast, but they may cycle) from the
    warm start x0 (or from all variables free); if they do not settle, Lawson-Hanson pivoting
    from the warm start (or the lower bounds), which keeps x feasible, never increases the
    objective and stops at the KKT point. Returns (x, converged, iterations).
    """
    movable = hi > lo
    tol = 1e-10 * (1.0 + np.abs(A.T @ b).max(initial=0.0))
    if x0 is None:
        x, free = lo.copy(), movable.copy()
    else:
        x = np.clip(np.asarray(x0, dtype=float), lo, hi)
        free = movable & (x > lo) & (x < hi)
    x_pdas, converged, iterations = _block_pivoting(A, b, lo, hi, reg, x, free, movable, tol,
                                                    block_pivoting_steps)
    if converged:
        return x_pdas, True, iterations
    # Restart from the feasible warm start (or the lower bounds): its free set is small, so
    # the pivots below are few; PDAS's last iterate may have most variables free.
    free = movable & (x > lo) & (x < hi)
    # Anti-cycling: a variable freed for a KKT violation of rounding size goes straight back
    # to its bound with x unchanged, and would be freed again forever (seen under noisy
    # inputs: 500 pivots, ~50 ms). Such a variable is set aside until x moves.
    stalled = np.zeros_like(movable)
    x_before = x.copy()
    j = -1  # the variable freed by the last pivot
    for pivots in range(max_iterations):
        _minimize_on_free_set(A, b, lo, hi, reg, x, free)
        if pivots > 0:
            if np.abs(x - x_before).max(initial=0.0) <= 1e-12 * (1.0 + np.abs(x).max()):
                stalled[j] = True
            else:
                stalled[:] = False
        x_before[:] = x
        grad = A.T @ (A @ x - b) + reg * x
        candidate = movable & ~free & ~stalled
        violation = np.where(candidate & (x <= lo), -grad, 0.0)
        violation = np.where(candidate & (x >= hi), grad, violation)
        j = int(np.argmax(violation)) if x.size else 0
        if x.size == 0 or violation[j] <= tol:
            return x, True, iterations + pivots
        free[j] = True
    return x, False, iterations + max_iterations


def _block_pivoting(A, b, lo, hi, reg, x, free, movable, tol, max_steps):
    """Primal-dual active set: solve on the free set, then swap every KKT violator at once."""
    at_hi = ~free & (x >= hi) & movable
    for step in range(max_steps):
        x_bound = np.where(free, 0.0, np.where(at_hi, hi, lo))
        x = x_bound + _free_set_solution(A, b - A @ x_bound, reg, free)
        grad = A.T @ (A @ x - b) + reg * x
        below, above = free & (x < lo), free & (x > hi)
        release = movable & ~free & np.where(at_hi, grad > tol, grad < -tol)
        if not (below.any() or above.any() or release.any()):
            return x, True, step + 1
        free = (free & ~below & ~above) | release
        at_hi = (at_hi & ~release) | above
    return np.clip(x, lo, hi), False, max_steps


def _minimize_on_free_set(A, b, lo, hi, reg, x, free) -> None:
    """Move x (in place) to the optimum over the free variables, dropping those that hit a bound.

    Every step goes from the feasible x toward the free-set optimum z until the first bound
    (the objective is convex, so it never increases); the blocking variables leave the free set.
    """
    while free.any():
        F = np.flatnonzero(free)
        x_bound = np.where(free, 0.0, x)
        z = _free_set_solution(A, b - A @ x_bound, reg, free)[F]
        lo_F, hi_F, x_F = lo[F], hi[F], x[F]
        if ((z > lo_F) & (z < hi_F)).all():
            x[F] = z
            return
        d = z - x_F
        with np.errstate(divide="ignore", invalid="ignore"):
            step = np.where(z <= lo_F, (lo_F - x_F) / d, np.where(z >= hi_F, (hi_F - x_F) / d, 1.0))
        step = np.where(np.isfinite(step), np.clip(step, 0.0, 1.0), 0.0)
        k = int(np.argmin(step))
        x[F] = np.clip(x_F + step[k] * d, lo_F, hi_F)
        x[F[k]] = lo_F[k] if z[k] <= lo_F[k] else hi_F[k]
        at_bound = (x[F] <= lo_F) | (x[F] >= hi_F)
        free[F[at_bound]] = False
