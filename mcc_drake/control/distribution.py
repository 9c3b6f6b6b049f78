"""Wrench distribution (Murooka et al., RA-L 2024, eq. 7-8).

    min_lambda || G(c^d) lambda - w^d ||_W^2 + reg ||lambda||^2
    s.t.       lambda_lo <= lambda <= lambda_hi                       (eq. 7)

G (6, n) is the resultant-wrench matrix of the planned contacts about c^d ([moment; force],
mcc_drake.control.contact), W a diagonal weight on the 6 wrench components and reg a small
Tikhonov term that makes the minimizer unique (it spreads the force over the ridges).

Ridge-force bounds (METHOD.md §5: [3, 1000] N in the reference) are scaled by each contact's
plan weight s in [0, 1]: lambda_lo = s * min_ridge_force, lambda_hi = s * min(max_ridge_force,
contact.max_ridge_force). A contact that is ramping in or out can thus carry at most s times its
full capacity and is not forced to push 3 N per ridge; at s = 0 its ridges are fixed to 0.
(An unscaled 3 N floor on a 4 x 4 contact is a ~43 N normal force, which a contact being
released cannot be asked for.)

Two solvers give the same optimum:
- "active_set" (default): an exact bounded-variable least-squares active-set method
  (Lawson-Hanson / Stark-Parker BVLS). Its free-set subproblem has the closed form
  lambda_F = A_F^T (A_F A_F^T + reg I)^-1 r (6 x 6 solve, A = W^1/2 G has only 6 rows), so an
  iteration costs microseconds and the answer is exact to rounding.
- "osqp": the same QP as a Drake MathematicalProgram solved by OSQP. It is built once for
  `max_variables` ridge forces plus 6 residual variables r = G lambda - w^d (the "slack" form
  keeps the Hessian diagonal; the direct form's Hessian G^T W G has rank 6). Each tick only
  the equality coefficients [G, -I] and the bounds are updated (unused slots are fixed to 0 by
  their bounds) and the previous solution is the initial guess. Measured on the two-feet +
  elbow problem (48 variables, bounds [3, 1000] N, reg 1e-8): with eps 1e-4..1e-6, polishing
  and adaptive rho, the median wrench error is ~1e-8 (polishing finds the exact active set)
  but ADMM needs 300-700 iterations (median 0.6-1.0 ms, Drake re-runs the OSQP setup on every
  Solve), hits max_iter on ~2-5 % of ticks, and then leaves up to ~2 N of wrench error. Initial
  rho in 0.01..10 does not change that: with most ridges at their 3 N floor and a Hessian of
  condition ~1e8, ADMM converges slowly. Hence the exact active-set method is the default and
  OSQP is kept as an option (a failed OSQP solve falls back like any failure).
"""

import time
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from mcc_drake.control.contact import (
    ContactConstraint,
    resultant_wrench_matrix,
)
from mcc_drake.control.so3 import cross
from mcc_drake.errors import ConfigError, SensorError

SOLVERS = ("active_set", "osqp")


@dataclass
class WrenchDistributorConfig:
    """Weights, bounds and solver settings of eq. 7."""

    # Diagonal weight W of the wrench error, [moment x3 (1/(N m)^2); force x3 (1/N^2)].
    wrench_weight: list[float] = field(default_factory=lambda: [1.0] * 6)
    # reg, Tikhonov weight on the ridge forces [1/N^2] (reference 1e-8).
    regularization: float = 1e-8
    # Lower bound of every ridge force of a contact of plan weight 1 [N] (reference 3).
    min_ridge_force: float = 3.0
    # Upper bound of every ridge force of a contact of plan weight 1 [N] (reference 1000).
    max_ridge_force: float = 1000.0
    # "active_set" (exact, default) or "osqp" (Drake MathematicalProgram + OSQP).
    solver: str = "active_set"
    # Ridge forces the OSQP program is built for (it is rebuilt larger if ever exceeded).
    max_variables: int = 64
    # Active set: maximum number of pivots per solve.
    active_set_max_iterations: int = 500
    # OSQP absolute / relative tolerances (polishing then makes the answer exact).
    osqp_eps_abs: float = 1e-6
    osqp_eps_rel: float = 1e-6
    # OSQP iteration cap per solve.
    osqp_max_iter: int = 4000
    # OSQP solution polishing (active-set refinement after ADMM).
    osqp_polishing: bool = True
    # OSQP adaptive step size rho.
    osqp_adaptive_rho: bool = True

    def __post_init__(self) -> None:
        W = np.asarray(self.wrench_weight, dtype=float)
        if W.shape != (6,) or not np.isfinite(W).all() or (W <= 0.0).any():
            raise ConfigError("WrenchDistributorConfig.wrench_weight must be 6 finite values > 0")
        checks = [
            ("regularization", self.regularization, 0.0, False),
            ("min_ridge_force", self.min_ridge_force, 0.0, False),
            ("max_ridge_force", self.max_ridge_force, 0.0, True),
            ("osqp_eps_abs", self.osqp_eps_abs, 0.0, True),
            ("osqp_eps_rel", self.osqp_eps_rel, 0.0, False),
        ]
        for name, value, low, strict in checks:
            if not np.isfinite(value) or value < low or (strict and value == low):
                bound = "> 0" if strict else ">= 0"
                raise ConfigError(
                    f"WrenchDistributorConfig.{name} must be finite and {bound}, got {value!r}"
                )
        if self.min_ridge_force > self.max_ridge_force:
            raise ConfigError(
                "WrenchDistributorConfig.min_ridge_force must be <= max_ridge_force, got "
                f"{self.min_ridge_force} > {self.max_ridge_force}"
            )
        if self.solver not in SOLVERS:
            raise ConfigError(f"WrenchDistributorConfig.solver must be one of {SOLVERS}")
        for name in ("max_variables", "active_set_max_iterations", "osqp_max_iter"):
            if int(getattr(self, name)) < 1:
                raise ConfigError(f"WrenchDistributorConfig.{name} must be an int >= 1")


@dataclass
class DistributionResult:
    """Solution of eq. 7 and the per-contact wrenches of eq. 8."""

    # (n,) [N] ridge forces lambda^dist, stacked contact-major, clipped to their bounds.
    lambda_: np.ndarray
    # Per contact (6,) [moment about c^d (N m); force (N)] in W (eq. 8).
    wrenches_W: list[np.ndarray]
    # (6,) achieved resultant G lambda, [moment about c^d; force] in W.
    wrench_W: np.ndarray
    # True when the solver converged; False means lambda_ is the fallback (previous solution
    # projected onto the current bounds, or the lower bounds).
    success: bool
    # Pivots (active set) or ADMM iterations (OSQP).
    iterations: int
    # Wall time of the solve, coefficient update included [s].
    solve_time_s: float
    # True when there was no contact: every output is zero.
    no_contact: bool = False


def ridge_force_bounds(
    contacts: Sequence[ContactConstraint], weights: Sequence[float], config: WrenchDistributorConfig
) -> tuple[np.ndarray, np.ndarray]:
    """Per-ridge bounds (lo, hi) (n,) [N], scaled by each contact's plan weight in [0, 1]."""
    s = np.clip(np.asarray(weights, dtype=float), 0.0, 1.0)
    if s.shape != (len(contacts),):
        raise ConfigError(f"one weight per contact expected, got {s.shape} for {len(contacts)}")
    contact_max = np.array([contact.max_ridge_force for contact in contacts])
    upper = s * np.minimum(config.max_ridge_force, contact_max)
    lower = np.minimum(s * config.min_ridge_force, upper)
    counts = [contact.num_inputs for contact in contacts]
    return np.repeat(lower, counts), np.repeat(upper, counts)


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


class _OsqpProgram:
    """Solver workspace: eq. 7 in slack form, built once for `size` ridge forces.

    Variables [lambda (size); r (6)], cost reg ||lambda||^2 + r^T W r, constraint
    G lambda - r = w^d, bounds on lambda. solve() re-sets every coefficient it depends on
    (equality matrix and vector, bounds, initial guess), so nothing of one call leaks into the
    next except through the initial guess the caller passes.
    """

    def __init__(self, size: int, config: WrenchDistributorConfig) -> None:
        from pydrake.solvers import MathematicalProgram, OsqpSolver, SolverOptions

        self.size = size
        self._prog = MathematicalProgram()
        self._lambda = self._prog.NewContinuousVariables(size, "lambda")
        r = self._prog.NewContinuousVariables(6, "r")
        self._vars = np.concatenate([self._lambda, r])
        hessian = 2.0 * np.diag(np.r_[np.full(size, config.regularization), config.wrench_weight])
        self._prog.AddQuadraticCost(hessian, np.zeros(size + 6), self._vars, is_convex=True)
        self._A_eq = np.hstack([np.zeros((6, size)), -np.eye(6)])
        self._equality = self._prog.AddLinearEqualityConstraint(
            self._A_eq, np.zeros(6), self._vars
        ).evaluator()
        self._bounds = self._prog.AddBoundingBoxConstraint(
            np.zeros(size), np.zeros(size), self._lambda
        ).evaluator()
        self._solver = OsqpSolver()
        self._options = SolverOptions()
        solver_id = OsqpSolver.id()
        for name, value in [
            ("eps_abs", config.osqp_eps_abs),
            ("eps_rel", config.osqp_eps_rel),
            ("max_iter", int(config.osqp_max_iter)),
            ("polishing", int(config.osqp_polishing)),
            ("adaptive_rho", int(config.osqp_adaptive_rho)),
            ("verbose", 0),
        ]:
            self._options.SetOption(solver_id, name, value)
        self._lo = np.zeros(size)
        self._hi = np.zeros(size)
        self._guess = np.zeros(size + 6)

    def solve(self, G, w, lo, hi, x0) -> tuple[np.ndarray, bool, int]:
        n = G.shape[1]
        self._A_eq[:, :n] = G
        self._A_eq[:, n : self.size] = 0.0
        self._equality.UpdateCoefficients(self._A_eq, w)
        self._lo[:n], self._hi[:n] = lo, hi
        self._lo[n:] = self._hi[n:] = 0.0  # unused slots fixed to 0
        self._bounds.set_bounds(self._lo, self._hi)
        self._guess[:] = 0.0
        if x0 is not None:
            self._guess[:n] = x0
            self._guess[self.size :] = G @ x0 - w
        result = self._solver.Solve(self._prog, self._guess, self._options)
        x = result.GetSolution(self._lambda)[:n]
        ok = bool(result.is_success()) and bool(np.isfinite(x).all())
        return x, ok, int(result.get_solver_details().iter)


class WrenchDistributor:
    """Distributes a desired resultant wrench over the contacts' ridge forces (eq. 7-8).

    Holds only a solver workspace (the OSQP program): every solve() sets all its coefficients,
    and the warm start / last good solution is passed in by the caller, so one distributor can
    serve any number of Drake Contexts.
    """

    def __init__(self, config: WrenchDistributorConfig | None = None) -> None:
        self.config = config or WrenchDistributorConfig()
        self._sqrt_W = np.sqrt(np.asarray(self.config.wrench_weight, dtype=float))
        self._osqp: _OsqpProgram | None = None
        if self.config.solver == "osqp":
            self._osqp = _OsqpProgram(int(self.config.max_variables), self.config)

    def solve(
        self,
        contacts: Sequence[ContactConstraint],
        w_des: np.ndarray,
        c: np.ndarray,
        *,
        weights: Sequence[float] | None = None,
        warm_start: np.ndarray | None = None,
    ) -> DistributionResult:
        """Solve eq. 7 for w_des (6,) [moment about c (N m); force (N)] in W, c (3,) [m].

        weights: plan weight in [0, 1] per contact (default 1). warm_start: the previous
        lambda (n,), used as initial guess and as the fallback when the solver fails; ignored if
        its size does not match. Raises SensorError on a non-finite w_des or c.
        """
        t0 = time.perf_counter()
        w_des, c = np.asarray(w_des, dtype=float), np.asarray(c, dtype=float)
        if w_des.shape != (6,) or not np.isfinite(w_des).all():
            raise SensorError(f"w_des must be a finite wrench (6,), got {w_des!r}")
        if c.shape != (3,) or not np.isfinite(c).all():
            raise SensorError(f"c must be a finite point (3,), got {c!r}")
        if len(contacts) == 0:
            return DistributionResult(np.zeros(0), [], np.zeros(6), True, 0,
                                      time.perf_counter() - t0, no_contact=True)
        weights = np.ones(len(contacts)) if weights is None else np.asarray(weights, float)
        G = resultant_wrench_matrix(contacts, c)
        lo, hi = ridge_force_bounds(contacts, weights, self.config)
        n = G.shape[1]
        x0 = None
        if warm_start is not None and np.shape(warm_start) == (n,):
            x0 = np.clip(np.nan_to_num(np.asarray(warm_start, dtype=float)), lo, hi)
        x, ok, iterations = self._solve_qp(G, w_des, lo, hi, x0)
        if not ok:
            x = x0 if x0 is not None else lo.copy()
        lambda_ = np.minimum(np.maximum(x, lo), hi)
        wrenches_W, start = [], 0
        for contact in contacts:  # eq. 8 from the columns of G already built
            end = start + contact.num_inputs
            wrenches_W.append(G[:, start:end] @ lambda_[start:end])
            start = end
        return DistributionResult(
            lambda_=lambda_,
            wrenches_W=wrenches_W,
            wrench_W=G @ lambda_,
            success=ok,
            iterations=iterations,
            solve_time_s=time.perf_counter() - t0,
        )

    def _solve_qp(self, G, w_des, lo, hi, x0) -> tuple[np.ndarray, bool, int]:
        if self._osqp is None:
            A = self._sqrt_W[:, None] * G
            return bounded_least_squares(A, self._sqrt_W * w_des, lo, hi,
                                         self.config.regularization, x0,
                                         int(self.config.active_set_max_iterations))
        if G.shape[1] > self._osqp.size:  # a bigger contact set than configured: grow once
            self._osqp = _OsqpProgram(G.shape[1], self.config)
        x, ok, iterations = self._osqp.solve(G, w_des, lo, hi, x0)
        return x, ok and bool(np.isfinite(x).all()), iterations


def wrench_in_contact_frame(w_W: np.ndarray, c: np.ndarray, X_WC: np.ndarray) -> np.ndarray:
    """F_Co_C (6,): a wrench [moment about c; force] in W re-expressed about the origin Co of
    the contact frame C and in C's axes, [moment (N m); force (N)] (input of eq. 9)."""
    X_WC = np.asarray(X_WC, dtype=float)
    R_WC, p_WCo = X_WC[:3, :3], X_WC[:3, 3]
    w = np.asarray(w_W, dtype=float)
    m_Co_W = w[:3] + cross(np.asarray(c, dtype=float) - p_WCo, w[3:])
    return np.concatenate([R_WC.T @ m_Co_W, R_WC.T @ w[3:]])

