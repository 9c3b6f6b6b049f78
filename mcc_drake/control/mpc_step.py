"""One tick of the centroidal planner as a pure function, and its typed state.

`MpcState` is everything the planner keeps from one control tick to the next (the previous
plan for the warm start, the regularization, the outputs of the tick, counters);
`mpc_state_layout` is its one flat-vector layout (the CentroidalMpcSystem's discrete state).
`mpc_step` is the tick the system runs (warm start, the skip of a late tick, failures);
`solve` is the same DDP call for offline use (an explicit x0 and time shift).
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass, field, replace

import numpy as np

from mcc_drake.control.centroidal_model import GRAVITY_W
from mcc_drake.control.centroidal_mpc import CentroidalMpc, HorizonLayout, HorizonLayoutCache
from mcc_drake.control.contact import ContactConstraint
from mcc_drake.control.vector_layout import VectorLayout
from mcc_drake.errors import MccError, SolverError

# The `mpc_info` port: cost of eq. 4, DDP iterations, solve time [s], converged (0/1),
# failures so far (count), solver status (mcc_drake.control.ddp.STATUS_*).
MPC_INFO = VectorLayout([("cost", 1), ("iterations", 1), ("solve_time_s", 1),
                         ("converged", 1), ("failures", 1), ("status", 1)])


@dataclass
class MpcState:
    """The planner's memory between ticks (and the result of `solve`).

    xs (N+1, 12) planned states [c m, rpy rad, v m/s, omega_W rad/s]; us (N, n_max) padded
    inputs [N]; nu (N,) inputs per knot; sig (N,) layout signatures; reg (2,) DDP
    regularization [mu, delta]; t_plan [s] the time of the stored plan (the warm start's shift
    reference); s_preview (6, 3) the preview planner's state; x_des (12,), wrench (6,) [N m; N]
    about x_des[:3] in W, lambda0 (n_0,) [N]: the tick's outputs; skipped: the last tick ran
    no DDP iteration (late). cost, iterations, converged, status: the last good solve;
    solve_time_s [s]: the last call; failures: failed calls so far.
    """

    xs: np.ndarray
    us: np.ndarray
    nu: np.ndarray
    sig: np.ndarray
    reg: np.ndarray
    cost: float = 0.0
    iterations: int = 0
    converged: bool = False
    status: int = 0
    solve_time_s: float = 0.0
    failures: int = 0
    initialized: bool = False
    t_plan: float = 0.0
    skipped: bool = False
    s_preview: np.ndarray = field(default_factory=lambda: np.zeros((6, 3)))
    x_des: np.ndarray = field(default_factory=lambda: np.zeros(12))
    wrench: np.ndarray = field(default_factory=lambda: np.zeros(6))
    lambda0: np.ndarray = field(default_factory=lambda: np.zeros(0))

    @property
    def lambdas(self) -> list[np.ndarray]:
        """Planned inputs per knot (n_l,) [N], in the stacked order of each knot's contacts."""
        return [self.us[l, : int(self.nu[l])].copy() for l in range(len(self.nu))]

    def info(self) -> np.ndarray:
        """The `mpc_info` vector (MPC_INFO)."""
        return MPC_INFO.pack(cost=self.cost, iterations=self.iterations,
                             solve_time_s=self.solve_time_s, converged=float(self.converged),
                             failures=self.failures, status=self.status)


def mpc_state_layout(N: int, n_max: int) -> VectorLayout:
    """The flat layout of an MpcState with N knots and n_max inputs per knot."""
    return VectorLayout([
        ("initialized", 1), ("t_plan", 1), ("reg", 2), ("cost", 1), ("iterations", 1),
        ("converged", 1), ("status", 1), ("solve_time_s", 1), ("failures", 1), ("skipped", 1),
        ("us", (N, n_max)), ("xs", (N + 1, 12)), ("nu", N), ("sig", N), ("s_preview", (6, 3)),
        ("x_des", 12), ("wrench", 6), ("n_lambda", 1), ("lambda0", n_max),
    ])


def initial_state(N: int, n_max: int) -> MpcState:
    """The state before the first tick (no plan)."""
    return MpcState(np.zeros((N + 1, 12)), np.zeros((N, n_max)), np.zeros(N, np.int64),
                    np.zeros(N), np.zeros(2))


def encode(layout: VectorLayout, s: MpcState) -> np.ndarray:
    n = len(s.lambda0)
    lambda0 = np.zeros(layout.slice("lambda0").stop - layout.slice("lambda0").start)
    lambda0[:n] = s.lambda0
    return layout.pack(
        initialized=float(s.initialized), t_plan=s.t_plan, reg=s.reg, cost=s.cost,
        iterations=s.iterations, converged=float(s.converged), status=s.status,
        solve_time_s=s.solve_time_s, failures=s.failures, skipped=float(s.skipped), us=s.us,
        xs=s.xs, nu=s.nu, sig=s.sig, s_preview=s.s_preview, x_des=s.x_des, wrench=s.wrench,
        n_lambda=n, lambda0=lambda0)


def encode_into(layout: VectorLayout, s: MpcState, x: np.ndarray) -> None:
    """x[:] = encode(layout, s), field by field in place (no vector of the state's size is
    allocated; every field is written)."""
    n = len(s.lambda0)
    for name, value in (("initialized", float(s.initialized)), ("t_plan", s.t_plan),
                        ("cost", s.cost), ("iterations", s.iterations),
                        ("converged", float(s.converged)), ("status", s.status),
                        ("solve_time_s", s.solve_time_s), ("failures", s.failures),
                        ("skipped", float(s.skipped)), ("n_lambda", n)):
        x[layout.index(name)] = value
    for name, value in (("reg", s.reg), ("us", s.us), ("xs", s.xs), ("nu", s.nu),
                        ("sig", s.sig), ("s_preview", s.s_preview), ("x_des", s.x_des),
                        ("wrench", s.wrench)):
        x[layout.slice(name)] = np.ravel(value)
    lam = layout.slice("lambda0")
    x[lam.start:lam.start + n] = s.lambda0
    x[lam.start + n:lam.stop] = 0.0


def decode(layout: VectorLayout, x: np.ndarray) -> MpcState:
    """The MpcState of a flat vector (arrays are views of x: treat them as read-only)."""
    g = layout.get
    return MpcState(
        xs=g(x, "xs"), us=g(x, "us"), nu=g(x, "nu").astype(np.int64), sig=g(x, "sig"),
        reg=g(x, "reg"), cost=g(x, "cost"), iterations=int(g(x, "iterations")),
        converged=g(x, "converged") > 0.0, status=int(g(x, "status")),
        solve_time_s=g(x, "solve_time_s"), failures=int(g(x, "failures")),
        initialized=g(x, "initialized") > 0.0, t_plan=g(x, "t_plan"),
        skipped=g(x, "skipped") > 0.0, s_preview=g(x, "s_preview"), x_des=g(x, "x_des"),
        wrench=g(x, "wrench"), lambda0=g(x, "lambda0")[: int(g(x, "n_lambda"))])


def _ddp_plan(mpc: CentroidalMpc, x0, layout: HorizonLayout, x_ref, warm: MpcState | None,
              time_shift_s: float, iterations: int):
    """One DDP call from x0, warm-started from `warm` (None: cold); (xs, us, info, reg) or
    None when the result is not finite."""
    if warm is None:
        prev, reg = None, np.array([mpc.config.regularization_init, 1.0])
    else:
        prev, reg = (warm.us, warm.nu, warm.sig, warm.xs), np.array(warm.reg, dtype=float)
    xs, us, info = mpc.plan(x0, layout, x_ref, prev, reg, time_shift_s, iterations)
    if not (np.isfinite(info).all() and np.isfinite(xs).all() and np.isfinite(us).all()):
        return None
    return xs, us, info, reg


def _ddp_tick(mpc, s: MpcState, x_est, layout, x_ref, t, period, late) -> MpcState | None:
    warm = s.initialized
    x0, x_ref = mpc.validate(np.array(s.x_des) if warm else x_est, x_ref)
    iterations = mpc.config.iterations_per_call if warm else mpc.config.max_iterations
    # A late tick keeps the previous plan shifted in time (never two in a row).
    skip = warm and not s.skipped and late
    result = _ddp_plan(mpc, x0, layout, x_ref, s if warm else None,
                       t - s.t_plan if warm else 0.0, 0 if skip else iterations)
    if result is None:
        return None
    xs, us, info, reg = result
    x_next = mpc.next_state(x0, layout, us[0], period)
    return replace(
        s, xs=xs, us=us, nu=layout.nu, sig=layout.sig, reg=reg, cost=float(info[0]),
        iterations=int(info[1]), converged=bool(info[2]), status=int(info[3]),
        initialized=True, skipped=skip, x_des=x_next,
        wrench=mpc.first_knot_wrench(layout, us[0], x_next[:3]),
        lambda0=us[0, : layout.nu[0]].copy())


def _preview_tick(mpc, preview, s: MpcState, x_est, contacts0, x_ref) -> MpcState | None:
    x_ref = np.asarray(x_ref, dtype=float)
    if s.initialized:
        p = s.s_preview
    else:
        x0, x_ref = mpc.validate(x_est, x_ref)
        p = preview.initial_state(x0)
    p_next, out = preview.step(p, x_ref, contacts0)
    if not (np.isfinite(p_next).all() and np.isfinite(out.w_projected).all()):
        return None
    return replace(s, s_preview=p_next, x_des=out.x_next, wrench=out.w_projected,
                   lambda0=out.lambda_, initialized=True, cost=0.0, iterations=0,
                   converged=True, status=0)


def mpc_step(
    mpc: CentroidalMpc,
    s: MpcState,
    *,
    x_est: np.ndarray,
    horizon_contacts: Sequence[Sequence[ContactConstraint]],
    x_ref: np.ndarray,
    t: float,
    period: float,
    late: bool = False,
    layouts: HorizonLayoutCache | None = None,
    preview=None,
) -> MpcState:
    """One control tick at time t [s]: the new state (s is not modified).

    The first plan starts from the estimate x_est (12,) and solves to convergence; later ones
    start from the planned x_des and run config.iterations_per_call DDP iterations,
    warm-started from the previous plan shifted by the time since it. late: the tick started
    over a period behind schedule, so it keeps the previous plan (no iteration), not twice in
    a row. preview: a PreviewPlanner replaces the DDP. A failed tick keeps the last good plan
    and counts the failure; before any good plan it holds x_est (NaN -> 0) and the weight.
    """
    t0 = time.perf_counter()
    try:
        if preview is None:
            layout = (layouts or HorizonLayoutCache()).get(mpc, horizon_contacts)
            new = _ddp_tick(mpc, s, x_est, layout, x_ref, t, period, late)
        else:
            new = _preview_tick(mpc, preview, s, x_est, horizon_contacts[0], x_ref)
    except MccError:
        if len(horizon_contacts) != mpc.N:
            raise
        new = None
    if new is None:
        new = replace(s, failures=s.failures + 1)
        if not s.initialized:
            wrench = np.concatenate([np.zeros(3), -mpc.config.mass * GRAVITY_W])
            new = replace(new, x_des=np.nan_to_num(np.array(x_est, dtype=float)),
                          wrench=wrench, lambda0=np.zeros(0))
    else:
        new.t_plan = t
    new.solve_time_s = time.perf_counter() - t0
    return new


def solve(
    mpc: CentroidalMpc,
    x0: np.ndarray,
    contacts_per_knot: Sequence[Sequence[ContactConstraint]],
    x_ref: np.ndarray,
    warm_start: MpcState | None = None,
    *,
    time_shift_s: float = 0.0,
    iterations: int | None = None,
) -> MpcState:
    """Plan over the horizon (eq. 4) from x0 (12,), contacts per knot l = 0..N-1 and x_ref
    (N+1, 12); warm_start is the previous solution, time_shift_s [s] the time since it.
    iterations: None = config.iterations_per_call when warm-started, else
    config.max_iterations (solve to convergence). On a non-finite result the warm start
    is returned with failures + 1 (SolverError if there is none)."""
    x0, x_ref = mpc.validate(x0, x_ref)
    layout = mpc.pack(contacts_per_knot)
    cold = warm_start is None
    if iterations is None:
        iterations = mpc.config.max_iterations if cold else mpc.config.iterations_per_call
    t0 = time.perf_counter()
    result = _ddp_plan(mpc, x0, layout, x_ref, warm_start, time_shift_s, iterations)
    elapsed = time.perf_counter() - t0
    if result is None:
        if cold:
            raise SolverError("centroidal DDP produced non-finite values on a cold start")
        return replace(warm_start, iterations=0, solve_time_s=elapsed, converged=False,
                       failures=warm_start.failures + 1)
    xs, us, info, reg = result
    return MpcState(xs, us, layout.nu, layout.sig, reg, cost=float(info[0]),
                    iterations=int(info[1]), converged=bool(info[2]), status=int(info[3]),
                    solve_time_s=elapsed, failures=0 if cold else warm_start.failures,
                    initialized=True)
