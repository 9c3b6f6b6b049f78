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

from mcc_drake.control import distribution_kernels
from mcc_drake.control.bvls import bvls_kernel
from mcc_drake.control.contact import ContactConstraint
from mcc_drake.control.so3 import cross
from mcc_drake.errors import ConfigError, SensorError

SOLVERS = ("active_set", "osqp")
_NO_WARM_START = np.zeros(0)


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


class ContactGeometryCache:
    """Stacked per-input vertices P (n, 3) [m] and ridges Rho (n, 3), input counts and contact
    upper bounds of a contact set, kept per set identity (the plan hands the same
    ContactConstraint objects tick after tick; each entry holds its contacts, so an id is never
    reused while cached). Only the CoM-dependent moment rows of G are computed per tick."""

    def __init__(self, size: int = 16) -> None:
        self._size = int(size)
        self._entries: dict[tuple, tuple] = {}

    def get(self, contacts: Sequence[ContactConstraint]) -> tuple:
        key = tuple(map(id, contacts))
        entry = self._entries.get(key)
        if entry is None:
            if len(self._entries) >= self._size:
                self._entries.pop(next(iter(self._entries)))
            P = np.concatenate([c.points_per_input for c in contacts])
            Rho = np.concatenate([c.ridges_per_input for c in contacts])
            counts = [c.num_inputs for c in contacts]
            contact_max = np.array([c.max_ridge_force for c in contacts])
            entry = (tuple(contacts), P, Rho, np.ascontiguousarray(Rho.T), counts, contact_max,
                     np.array(counts, dtype=np.int64))
            self._entries[key] = entry
        return entry[1:6]

    def compiled(self, contacts: Sequence[ContactConstraint]) -> tuple:
        """(P (n, 3), Rho (n, 3), counts (k,) int64, contact_max (k,)) of a contact set, the
        arguments of distribution_kernels.distribute."""
        self.get(contacts)
        entry = self._entries[tuple(map(id, contacts))]
        return entry[1], entry[2], entry[6], entry[5]


def distribution_rows(
    contacts: Sequence[ContactConstraint],
    c: np.ndarray,
    weights: np.ndarray,
    config: WrenchDistributorConfig,
    cache: ContactGeometryCache | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The data of eq. 7 for one tick: G (6, n) [moment about c (N m); force (N)] per unit
    ridge force (eq. 1, as `resultant_wrench_matrix`) and the ridge bounds lo, hi (n,) [N]
    (as `ridge_force_bounds`). contacts non-empty, weights (len(contacts),) in [0, 1]."""
    P, Rho, Rho_T, counts, contact_max = (cache or ContactGeometryCache(1)).get(contacts)
    G = np.vstack([cross(P - c, Rho).T, Rho_T])
    s = np.minimum(np.maximum(weights, 0.0), 1.0)  # np.clip, without its call overhead
    if s.shape != (len(contacts),):
        raise ConfigError(f"one weight per contact expected, got {s.shape} for {len(contacts)}")
    upper = s * np.minimum(config.max_ridge_force, contact_max)
    lower = np.minimum(s * config.min_ridge_force, upper)
    return G, np.repeat(lower, counts), np.repeat(upper, counts)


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
    objective and stops at the KKT point. Returns (x, converged, iterations). Compiled
    (mcc_drake.control.bvls); the numpy reference is mcc_drake.control.bvls_reference.
    """
    A = np.ascontiguousarray(A, dtype=float)
    b = np.ascontiguousarray(b, dtype=float)
    lo = np.ascontiguousarray(lo, dtype=float)
    hi = np.ascontiguousarray(hi, dtype=float)
    has_x0 = x0 is not None
    x0 = np.ascontiguousarray(x0, dtype=float) if has_x0 else lo
    x, converged, iterations = bvls_kernel(A, b, lo, hi, float(reg), x0, has_x0,
                                           int(max_iterations), int(block_pivoting_steps))
    return x, bool(converged), int(iterations)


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

    Holds only a solver workspace (the OSQP program) and the contact-geometry cache (a pure
    function of the contact objects): every solve() sets all its coefficients, and the warm
    start / last good solution is passed in by the caller, so one distributor can serve any
    number of Drake Contexts.
    """

    def __init__(self, config: WrenchDistributorConfig | None = None) -> None:
        self.config = config or WrenchDistributorConfig()
        self._sqrt_W = np.sqrt(np.asarray(self.config.wrench_weight, dtype=float))
        self._geometry = ContactGeometryCache()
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
        G, lo, hi = distribution_rows(contacts, c, weights, self.config, self._geometry)
        n = G.shape[1]
        x0 = None
        if warm_start is not None and np.shape(warm_start) == (n,):
            x0 = np.asarray(warm_start, dtype=float)
            if not np.isfinite(x0).all():
                x0 = np.nan_to_num(x0)
            x0 = np.minimum(np.maximum(x0, lo), hi)  # np.clip, without its call overhead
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

    def solve_compiled(
        self,
        contacts: Sequence[ContactConstraint],
        w_des: np.ndarray,
        c: np.ndarray,
        *,
        weights: Sequence[float] | None = None,
        warm_start: np.ndarray | None = None,
    ) -> tuple[DistributionResult, np.ndarray]:
        """solve() (its specification) in one compiled call, distribution_kernels.distribute,
        for the active-set solver (the OSQP option runs solve()). Returns the result and its
        per-contact wrenches stacked (k, 6) (result.wrenches_W are its rows)."""
        if self._osqp is not None:
            result = self.solve(contacts, w_des, c, weights=weights, warm_start=warm_start)
            return result, np.array(result.wrenches_W).reshape(-1, 6)
        t0 = time.perf_counter()
        w_des, c = np.array(w_des, dtype=float), np.array(c, dtype=float)
        if w_des.shape != (6,) or not np.isfinite(w_des).all():
            raise SensorError(f"w_des must be a finite wrench (6,), got {w_des!r}")
        if c.shape != (3,) or not np.isfinite(c).all():
            raise SensorError(f"c must be a finite point (3,), got {c!r}")
        k = len(contacts)
        if k == 0:
            return DistributionResult(np.zeros(0), [], np.zeros(6), True, 0,
                                      time.perf_counter() - t0, no_contact=True), np.zeros((0, 6))
        weights = np.ones(k) if weights is None else np.array(weights, dtype=float)
        if weights.shape != (k,):
            raise ConfigError(f"one weight per contact expected, got {weights.shape} for {k}")
        P, Rho, counts, contact_max = self._geometry.compiled(contacts)
        n = P.shape[0]
        has_x0 = warm_start is not None and np.shape(warm_start) == (n,)
        x0 = np.array(warm_start, dtype=float) if has_x0 else _NO_WARM_START
        lam, wrenches, wrench = np.empty(n), np.empty((k, 6)), np.empty(6)
        cfg = self.config
        ok, iterations = distribution_kernels.distribute(
            P, Rho, counts, contact_max, weights, c, w_des, self._sqrt_W,
            float(cfg.regularization), float(cfg.min_ridge_force), float(cfg.max_ridge_force),
            x0, has_x0, int(cfg.active_set_max_iterations), 4, lam, wrenches, wrench)
        return DistributionResult(lam, list(wrenches), wrench, bool(ok), int(iterations),
                                  time.perf_counter() - t0), wrenches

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
    R_CW, p_WCo = X_WC[:3, :3].T, X_WC[:3, 3]
    w = np.asarray(w_W, dtype=float)
    m_Co_W = w[:3] + cross(np.asarray(c, dtype=float) - p_WCo, w[3:])
    out = np.empty(6)
    out[:3] = R_CW @ m_Co_W
    out[3:] = R_CW @ w[3:]
    return out

