"""Centroidal MPC (eq. 2-4) solved by control-limited DDP (Tassa et al., ICRA 2014).

x = [c [m], alpha (rpy) [rad], v [m/s], omega (world) [rad/s]] (12,), input lambda >= 0
(ridge forces [N], stacked per knot as in mcc_drake.control.contact). The hot loop lives in
mcc_drake.control.ddp (numba); this module packs the horizon into padded arrays, warm-starts
(shifted in time) and validates; control/mpc_step.py holds the planner's state between ticks,
the tick itself (`mpc_step`) and the offline `solve`.
"""

import itertools
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import nnls

from mcc_drake.control import centroidal_kernels, ddp, ddp_warm_start
from mcc_drake.control.centroidal_model import GRAVITY_W, CentroidalModel
from mcc_drake.control.contact import ContactConstraint
from mcc_drake.control.preview_control import PreviewControlConfig
from mcc_drake.errors import ConfigError

# Fixed projection vectors of the per-knot layout signature (detects contact-set changes).
_SIG_A = np.array([0.1370, 0.7310, 0.4190])
_SIG_B = np.array([0.5830, 0.2710, 0.9110])
PLANNERS = ("ddp", "preview")
# [rad] largest accepted |pitch| of x0 (the rpy rates are singular at pi/2).
_MAX_PITCH = 1.4


def _check_vector(name: str, value: list[float], size: int, positive: bool = False) -> None:
    arr = np.asarray(value, dtype=float)
    if arr.shape != (size,) or not np.isfinite(arr).all() or (arr < 0).any():
        raise ConfigError(f"{name} must be {size} finite values >= 0, got {value}")
    if positive and (arr <= 0).any():
        raise ConfigError(f"{name} must be {size} values in (0, inf), got {value}")


@dataclass
class CentroidalMpcConfig:
    """Centroidal planner settings; defaults are Table I and a JVRC1-like robot."""

    # "ddp" (eq. 4 by DDP) or "preview" (METHOD.md §2 preview control).
    planner: str = "ddp"
    # [kg] total mass m.
    mass: float = 62.4
    # [kg m^2] diagonal of the centroidal inertia I (constant, world axes).
    inertia_diag: list[float] = field(default_factory=lambda: [10.0, 10.0, 3.0])
    # Number of horizon knots N_h (Table I).
    horizon_steps: int = 40
    # [s] knot period (Table I).
    dt: float = 0.05
    # State weights (eq. 4) on c [1/m^2], alpha [1/rad^2], v [s^2/m^2], omega [s^2/rad^2].
    # The paper writes unit weights; with w_lambda = 5e-6 they make the CoM lag a step of the
    # reference by seconds. The defaults follow the reference implementation's figures:
    # position 10, linear momentum 1e-6 (= m^2 1e-6 ~ 0.004 on v), angular momentum 1e-3
    # (~ 0.1 on omega with I ~ 10 kg m^2); orientation like position.
    weight_c: list[float] = field(default_factory=lambda: [10.0, 10.0, 10.0])
    weight_alpha: list[float] = field(default_factory=lambda: [10.0, 10.0, 10.0])
    weight_v: list[float] = field(default_factory=lambda: [0.004, 0.004, 0.004])
    weight_omega: list[float] = field(default_factory=lambda: [0.1, 0.1, 0.1])
    # Multiplier of the state weights at the terminal knot N.
    terminal_weight_scale: float = 1.0
    # [1/N^2] input weight w_lambda (Table I).
    w_lambda: float = 5e-6
    # DDP iterations per call (the reference runs 1 per control tick).
    iterations_per_call: int = 1
    # Iteration cap of solve-to-convergence mode (solve(..., iterations=None) on a cold start).
    max_iterations: int = 100
    # Convergence: relative cost decrease below tol_cost or max |k|/(|u|+1) below tol_grad.
    tol_cost: float = 1e-10
    tol_grad: float = 1e-6
    # Padded input capacity per knot (e.g. 64 = four 4-vertex, 4-ridge contacts).
    max_inputs: int = 64
    # Initial Levenberg-Marquardt regularization of V'_xx.
    regularization_init: float = 1e-6
    # Preview-control planner settings (used when planner == "preview").
    preview: PreviewControlConfig = field(default_factory=PreviewControlConfig)

    def __post_init__(self) -> None:
        if self.planner not in PLANNERS:
            raise ConfigError(f"planner must be one of {PLANNERS}, got {self.planner!r}")
        if not (np.isfinite(self.mass) and self.mass > 0):
            raise ConfigError(f"mass must be in (0, inf) kg, got {self.mass}")
        _check_vector("inertia_diag", self.inertia_diag, 3, positive=True)
        for name in ["weight_c", "weight_alpha", "weight_v", "weight_omega"]:
            _check_vector(name, getattr(self, name), 3)
        if int(self.horizon_steps) != self.horizon_steps or self.horizon_steps < 1:
            raise ConfigError(f"horizon_steps must be an int >= 1, got {self.horizon_steps}")
        if not (np.isfinite(self.dt) and self.dt > 0):
            raise ConfigError(f"dt must be in (0, inf) s, got {self.dt}")
        for name in ["terminal_weight_scale", "tol_cost", "tol_grad", "regularization_init"]:
            value = getattr(self, name)
            if not (np.isfinite(value) and value >= 0):
                raise ConfigError(f"{name} must be in [0, inf), got {value}")
        if not (np.isfinite(self.w_lambda) and self.w_lambda > 0):
            raise ConfigError(f"w_lambda must be in (0, inf), got {self.w_lambda}")
        for name in ["iterations_per_call", "max_iterations", "max_inputs"]:
            value = getattr(self, name)
            if int(value) != value or value < 1:
                raise ConfigError(f"{name} must be an int >= 1, got {value}")

    def state_weights(self) -> np.ndarray:
        """diag of the running state weight (12,)."""
        return np.concatenate([self.weight_c, self.weight_alpha, self.weight_v, self.weight_omega])

    def model(self) -> CentroidalModel:
        return CentroidalModel(self.mass, np.diag(self.inertia_diag), self.dt)


@dataclass(frozen=True, eq=False)
class HorizonLayout:
    """Padded per-knot input data: nu (N,), Rho and PxR = p x rho (N, n_max, 3), umax
    (N, n_max) [N], sig (N,) layout signatures."""

    nu: np.ndarray
    Rho: np.ndarray
    PxR: np.ndarray
    umax: np.ndarray
    sig: np.ndarray


def _knot_arrays(contacts: Sequence[ContactConstraint], n_max: int):
    n = sum(c.num_inputs for c in contacts)
    if n > n_max:
        raise ConfigError(f"a knot has {n} inputs, more than max_inputs = {n_max}")
    Rho = np.zeros((n_max, 3))
    PxR = np.zeros((n_max, 3))
    umax = np.zeros(n_max)
    start = 0
    for c in contacts:
        end = start + c.num_inputs
        Rho[start:end] = c.ridges_per_input
        PxR[start:end] = c.moments_per_input
        umax[start:end] = c.max_ridge_force
        start = end
    sig = float(np.sum(np.arange(1, n_max + 1) @ (Rho @ _SIG_A + PxR @ _SIG_B)))
    return n, Rho, PxR, umax, sig


def static_balance_inputs(Rho, PxR, umax, c, weight, regularization=1e-3):
    """lambda >= 0 (n,) [N] closest to holding the weight [N] still about c [m]:
    min ||G(c) lambda - [0; 0, 0, weight]||^2 + regularization ||lambda||^2 (NNLS)."""
    n = Rho.shape[0]
    G = np.vstack([(PxR - np.cross(c, Rho)).T, Rho.T, np.sqrt(regularization) * np.eye(n)])
    target = np.zeros(6 + n)
    target[5] = weight
    lam, _ = nnls(G, target)
    return np.minimum(lam, umax)


def pack_horizon(contacts_per_knot: Sequence[Sequence[ContactConstraint]], n_max: int):
    """HorizonLayout of a contact plan; knots sharing the same contact objects share rows."""
    keys = [tuple(map(id, knot)) for knot in contacts_per_knot]
    patterns: dict[tuple, int] = {}
    rows = []
    index = np.empty(len(keys), dtype=np.int64)
    for l, key in enumerate(keys):
        if key not in patterns:
            patterns[key] = len(rows)
            rows.append(_knot_arrays(contacts_per_knot[l], n_max))
        index[l] = patterns[key]
    nu, Rho, PxR, umax, sig = (np.array(v) for v in zip(*rows, strict=True))
    return HorizonLayout(
        nu[index].astype(np.int64), Rho[index], PxR[index], umax[index], sig[index]
    )


class HorizonLayoutCache:
    """pack_horizon results kept per contact-plan identity: the key is the ids of every knot's
    ContactConstraint objects (the motion plan hands the same objects tick after tick, so a
    plan repacks only when its horizon changes). Each entry holds its contacts, so no id is
    reused while cached. Callers must not modify a returned layout (nothing does: the kernels
    read it)."""

    def __init__(self, size: int = 8) -> None:
        self._size = int(size)
        self._entries: dict[tuple, tuple] = {}

    def get(self, mpc: "CentroidalMpc", contacts_per_knot) -> HorizonLayout:
        # The knots' sizes and their contacts' ids in order name the plan (two C-level
        # passes; a tuple per knot cost ~10 us per tick for the 40 knots).
        key = (tuple(map(len, contacts_per_knot)),
               tuple(map(id, itertools.chain.from_iterable(contacts_per_knot))))
        entry = self._entries.get(key)
        if entry is None:
            if len(self._entries) >= self._size:
                self._entries.pop(next(iter(self._entries)))
            entry = (mpc.pack(contacts_per_knot), [tuple(knot) for knot in contacts_per_knot])
            self._entries[key] = entry
        return entry[0]


def _read_only(a: np.ndarray) -> np.ndarray:
    """A read-only view of a. The previous solution reaches the kernels read-only or not
    depending on who kept it, and numba compiles a kernel again for each combination (0.5 s
    at the second control tick when the kernels are not cached: on a robot, long enough for a
    safety stop); passing every previous-solution array as a read-only view gives one type."""
    view = a.view()
    view.flags.writeable = False
    return view


class CentroidalMpc:
    """Centroidal MPC of eq. 4 by control-limited DDP; holds only config and constants."""

    def __init__(self, config: CentroidalMpcConfig | None = None) -> None:
        self.config = config or CentroidalMpcConfig()
        cfg = self.config
        self.N = int(cfg.horizon_steps)
        self.n_max = int(cfg.max_inputs)
        self._I_W = np.diag(np.asarray(cfg.inertia_diag, dtype=float))
        self._I_inv = np.linalg.inv(self._I_W)
        self._wx = cfg.state_weights()
        self._wxN = cfg.terminal_weight_scale * self._wx
        self._weight = cfg.mass * float(-GRAVITY_W[2])
        self._warm_up()

    def _warm_up(self) -> None:
        """Compile (or load from the numba cache) every kernel on a 1-knot problem, so that
        the first control tick is not slow."""
        X = np.eye(4)
        contact = ContactConstraint.rectangle("warm_up", X, 0.1, 0.05, 0.5)
        mpc = _WarmUpView(self)
        layout = pack_horizon([[contact]] * mpc.N, self.n_max)
        x0 = np.zeros(12)
        x_ref = np.zeros((mpc.N + 1, 12))
        xs, us, _ = mpc.plan(x0, layout, x_ref, None, np.array([1e-6, 1.0]), 0.0, 2)
        mpc.plan(x0, layout, x_ref, (us, layout.nu, layout.sig, xs), np.array([1e-6, 1.0]), 0.01, 1)
        self.next_state(x0, layout, us[0], 0.005)

    def pack(self, contacts_per_knot: Sequence[Sequence[ContactConstraint]]) -> HorizonLayout:
        """Padded horizon data of a contact plan with N knots (ConfigError otherwise)."""
        if len(contacts_per_knot) != self.N:
            raise ConfigError(
                f"contacts_per_knot must have N = {self.N} knots, got {len(contacts_per_knot)}"
            )
        return pack_horizon(contacts_per_knot, self.n_max)

    def initial_inputs(
        self, layout: HorizonLayout, x_ref: np.ndarray, prev=None, time_shift_s: float = 0.0
    ) -> np.ndarray:
        """Warm start (N, n_max): the previous inputs prev = (us, nu, sig, ...) shifted by
        time_shift_s [s]; knots whose contact set changed (or all, without prev) get the
        static-balance inputs about x_ref's CoM (`static_balance_inputs`)."""
        us = np.zeros((self.N, self.n_max))
        if prev is None:
            prev = (us, np.zeros(0, np.int64), np.zeros(0))
        shift = max(float(time_shift_s), 0.0) / self.config.dt
        reinit = np.zeros(self.N, dtype=np.bool_)
        ddp_warm_start.shift_warm_start(
            _read_only(prev[0]),
            _read_only(prev[1]),
            _read_only(prev[2]),
            layout.nu,
            layout.sig,
            layout.Rho,
            layout.umax,
            shift,
            self._weight,
            us,
            reinit,
        )
        done: dict[float, int] = {}
        for l in np.flatnonzero(reinit):
            n = int(layout.nu[l])
            if layout.sig[l] in done:
                us[l] = us[done[layout.sig[l]]]
            elif n > 0:
                us[l, :n] = static_balance_inputs(
                    layout.Rho[l, :n],
                    layout.PxR[l, :n],
                    layout.umax[l, :n],
                    x_ref[l, :3],
                    self._weight,
                )
            done[layout.sig[l]] = l
        return us

    def plan(
        self, x0, layout: HorizonLayout, x_ref, prev, reg, time_shift_s: float, iterations: int
    ):
        """One MPC call on padded data: returns xs (N+1, 12), us (N, n_max), info (4,) =
        [cost, iterations, converged, status]; reg (2,) is updated in place.

        prev = (us, nu, sig, xs) of the previous plan or None (cold start). With prev, the
        first iteration linearizes about the previous plan shifted by time_shift_s [s].
        Inputs are not validated (see `validate`).
        """
        us = self.initial_inputs(layout, x_ref, prev, time_shift_s)
        xs = np.empty((self.N + 1, 12))
        if prev is not None:
            shift = max(float(time_shift_s), 0.0) / self.config.dt
            ddp_warm_start.shift_states(_read_only(prev[3]), shift, xs)
        info = np.empty(4)
        cfg = self.config
        ddp.solve_kernel(
            x0,
            us,
            layout.nu,
            layout.Rho,
            layout.PxR,
            layout.umax,
            cfg.mass,
            self._I_W,
            self._I_inv,
            GRAVITY_W,
            cfg.dt,
            x_ref,
            self._wx,
            self._wxN,
            cfg.w_lambda,
            int(iterations),
            cfg.tol_cost,
            cfg.tol_grad,
            reg,
            xs,
            info,
            prev is not None,
        )
        return xs, us, info

    def next_state(self, x0, layout: HorizonLayout, lambda0, period: float) -> np.ndarray:
        """State (12,) after `period` [s] from x0 under the first knot's inputs (Euler, eq. 3):
        the target of the next control tick (x[1] when period equals the knot period)."""
        out = np.empty(12)
        centroidal_kernels.step_into(
            x0,
            int(layout.nu[0]),
            layout.Rho[0],
            layout.PxR[0],
            lambda0,
            self.config.mass,
            self._I_W,
            self._I_inv,
            GRAVITY_W,
            float(period),
            out,
        )
        return out

    def first_knot_wrench(
        self, layout: HorizonLayout, lambda0: np.ndarray, c: np.ndarray
    ) -> np.ndarray:
        """Resultant wrench (6,) [moment about c [N m]; force [N]] in W of the first knot's
        inputs lambda0 (eq. 1)."""
        n = int(layout.nu[0])
        lam = lambda0[:n]
        f = layout.Rho[0, :n].T @ lam
        moment = layout.PxR[0, :n].T @ lam
        moment -= np.array(
            [c[1] * f[2] - c[2] * f[1], c[2] * f[0] - c[0] * f[2], c[0] * f[1] - c[1] * f[0]]
        )
        return np.concatenate([moment, f])

    def validate(self, x0: np.ndarray, x_ref: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Contiguous float copies of x0 (12,) and x_ref (N+1, 12); ConfigError if not finite."""
        x0 = np.ascontiguousarray(x0, dtype=float)
        x_ref = np.ascontiguousarray(x_ref, dtype=float)
        if x0.shape != (12,) or not np.isfinite(x0).all():
            raise ConfigError(f"x0 must be a finite (12,) state, got {x0}")
        if x_ref.shape != (self.N + 1, 12) or not np.isfinite(x_ref).all():
            raise ConfigError(f"x_ref must be a finite ({self.N + 1}, 12) array")
        if abs(x0[4]) > _MAX_PITCH:
            raise ConfigError(
                f"base pitch {x0[4]} rad outside [-{_MAX_PITCH}, {_MAX_PITCH}] (rpy singularity)"
            )
        return x0, x_ref


class _WarmUpView(CentroidalMpc):
    """The same solver on a 2-knot horizon (compiles the kernels with the real types)."""

    def __init__(self, mpc: CentroidalMpc) -> None:  # noqa: D107 - shares the constants
        self.__dict__.update(mpc.__dict__)
        self.N = 2
