"""Preview control planner, the fast alternative to the centroidal MPC (METHOD.md §2).

Six decoupled 1-D jerk-input models s = [p, p', p''] (CoM x, y, z [m] and base roll, pitch,
yaw [rad]), s+ = A s + b u with u the jerk, discretized at the period T. Infinite-horizon LQ
tracking of y = p with a finite preview of the reference (Katayama et al. 1985; Kajita et al.
2003, without the ZMP output): cost sum Q (p - p_ref)^2 + R u^2, and
    u_k = -K s_k + sum_{j=1..n_p} f_j p_ref(k + j),
    K = (R + b^T P b)^-1 b^T P A,  f_j = (R + b^T P b)^-1 b^T (A - b K)^T^(j-1) c^T Q,
with P from the discrete algebraic Riccati equation; all gains are computed once. The preview
gains are folded onto the reference knots (linear interpolation of x_ref), so a tick costs
O(N) instead of O(n_p).

The planned total wrench about the CoM, [I omega' + omega x I omega; m (c'' - g_W)], is
projected onto the contact constraints by non-negative least squares on G(c) (eq. 7 without
the stabilizer), so that lambda >= 0 and the wrench is one the contacts can exert.
"""

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy.linalg import solve_discrete_are

from mcc_drake.control import box_qp
from mcc_drake.control.centroidal_model import GRAVITY_W, rpy_rates
from mcc_drake.control.contact import ContactConstraint
from mcc_drake.errors import ConfigError, SolverError


@dataclass
class PreviewControlConfig:
    """Preview-control settings (METHOD.md §2: horizon 2 s at 5 ms); the model period T is
    the control period, given to PreviewPlanner."""

    # [s] preview horizon.
    horizon: float = 2.0
    # Tracking weight Q on the CoM position error [1/m^2].
    weight_linear: float = 1.0
    # Tracking weight Q on the base angle error [1/rad^2].
    weight_angular: float = 1.0
    # Jerk weights R [s^6/m^2] and [s^6/rad^2].
    weight_jerk_linear: float = 1e-6
    weight_jerk_angular: float = 1e-6
    # Regularization of the NNLS wrench projection [1/N^2] (picks a unique lambda).
    projection_regularization: float = 1e-6

    def __post_init__(self) -> None:
        for name in [
            "horizon",
            "weight_linear",
            "weight_angular",
            "weight_jerk_linear",
            "weight_jerk_angular",
        ]:
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0):
                raise ConfigError(f"preview.{name} must be in (0, inf), got {value}")
        # (horizon >= the control period: checked by PreviewPlanner, which knows the period)
        r = self.projection_regularization
        if not (np.isfinite(r) and r >= 0):
            raise ConfigError(f"preview.projection_regularization must be in [0, inf), got {r}")


def jerk_model(T: float) -> tuple[np.ndarray, np.ndarray]:
    """A (3, 3), b (3,) of the exact discretization of p''' = u over T [s]."""
    A = np.array([[1.0, T, T * T / 2], [0.0, 1.0, T], [0.0, 0.0, 1.0]])
    b = np.array([T**3 / 6, T * T / 2, T])
    return A, b


def preview_gains(T: float, Q: float, R: float, num_preview: int):
    """State gain K (3,) and preview gains f (num_preview,) of the LQ preview controller."""
    A, b = jerk_model(T)
    c = np.array([1.0, 0.0, 0.0])
    P = solve_discrete_are(A, b[:, None], Q * np.outer(c, c), np.array([[R]]))
    denom = R + b @ P @ b
    K = (b @ P @ A) / denom
    Ac_T = (A - np.outer(b, K)).T
    f = np.empty(num_preview)
    g = Q * c
    for j in range(num_preview):
        f[j] = b @ g / denom
        g = Ac_T @ g
    return K, f


def interpolation_matrix(sample_times: np.ndarray, knot_times: np.ndarray) -> np.ndarray:
    """W (n_s, n_k) with W @ y_knots = linear interpolation at sample_times (held at the ends)."""
    eye = np.eye(len(knot_times))
    return np.column_stack(
        [np.interp(sample_times, knot_times, eye[k]) for k in range(len(knot_times))]
    )


class PreviewPlanner:
    """Six 1-D preview controllers; state s (6, 3) = [p, p', p''] per axis (x, y, z, r, p, y).

    `step(s, x_ref, contacts)` advances one period dt [s] (the control period) and returns
    (s_next, PreviewOutput). The reference x_ref (N+1, 12) is sampled on knots of period
    knot_dt [s].
    """

    def __init__(
        self,
        config: PreviewControlConfig,
        *,
        dt: float,
        mass: float,
        inertia: np.ndarray | None = None,
        knot_dt: float = 0.05,
        num_knots: int = 41,
    ) -> None:
        if not (np.isfinite(dt) and 0.0 < dt <= config.horizon):
            raise ConfigError(f"preview period dt = {dt!r}: must be in (0, preview.horizon] s")
        self.config = config
        self.dt = float(dt)
        self.mass = float(mass)
        self.inertia = np.diag([10.0, 10.0, 3.0]) if inertia is None else np.asarray(inertia)
        self.num_preview = int(round(config.horizon / dt))
        self.A, self.b = jerk_model(dt)
        # Compile (or load from numba's cache) the wrench projection now, not at the first
        # tick of a real-time run: the same argument types as every step's call.
        project_wrench([ContactConstraint.rectangle("warm_up", np.eye(4), 0.1, 0.05, 0.5)],
                       np.zeros(3), np.array([0.0, 0.0, 0.0, 0.0, 0.0, mass * 9.81]))
        K_lin, f_lin = preview_gains(
            dt, config.weight_linear, config.weight_jerk_linear, self.num_preview
        )
        K_ang, f_ang = preview_gains(
            dt, config.weight_angular, config.weight_jerk_angular, self.num_preview
        )
        self.K = np.array([K_lin] * 3 + [K_ang] * 3)  # (6, 3)
        times = dt * np.arange(1, self.num_preview + 1)
        W = interpolation_matrix(times, knot_dt * np.arange(num_knots))
        self.F = np.vstack([f_lin @ W] * 3 + [f_ang @ W] * 3)  # (6, num_knots)
        self.num_knots = num_knots

    def initial_state(self, x: np.ndarray) -> np.ndarray:
        """s (6, 3) at rest acceleration from a centroidal state x (12,)."""
        s = np.zeros((6, 3))
        s[0:3, 0], s[3:6, 0] = x[0:3], x[3:6]
        s[0:3, 1], s[3:6, 1] = x[6:9], rpy_rates(x[3:6], x[9:12])
        return s

    def step(self, s: np.ndarray, x_ref: np.ndarray, contacts: Sequence[ContactConstraint]):
        """One tick: s_next (6, 3) and PreviewOutput (next state, wrench, lambda)."""
        if x_ref.shape != (self.num_knots, 12):
            raise ConfigError(f"x_ref must be ({self.num_knots}, 12), got {x_ref.shape}")
        ref = x_ref[:, 0:6]  # (num_knots, 6) positions and angles
        u = -np.einsum("ij,ij->i", self.K, s) + np.einsum("ij,ji->i", self.F, ref)
        s_next = s @ self.A.T + np.outer(u, self.b)
        x_next = self.centroidal_state(s_next)
        w_plan = self.planned_wrench(s_next)
        lambda_, w_proj = project_wrench(
            contacts, x_next[0:3], w_plan, self.config.projection_regularization
        )
        return s_next, PreviewOutput(x_next, w_plan, w_proj, lambda_)

    def centroidal_state(self, s: np.ndarray) -> np.ndarray:
        """x (12,) = [c, alpha, v, omega_W] of a preview state."""
        alpha, alpha_dot = s[3:6, 0], s[3:6, 1]
        return np.concatenate([s[0:3, 0], alpha, s[0:3, 1], omega_from_rates(alpha, alpha_dot)])

    def planned_wrench(self, s: np.ndarray) -> np.ndarray:
        """[I omega' + omega x I omega; m (c'' - g_W)] (6,) about the CoM (eq. 2)."""
        alpha, alpha_dot, alpha_ddot = s[3:6, 0], s[3:6, 1], s[3:6, 2]
        omega = omega_from_rates(alpha, alpha_dot)
        # omega' ~ E(alpha) alpha'' (the E' alpha' term is second order in the rates).
        omega_dot = omega_from_rates(alpha, alpha_ddot)
        I = self.inertia
        moment = I @ omega_dot + _cross(omega, I @ omega)
        return np.concatenate([moment, self.mass * (s[0:3, 2] - GRAVITY_W)])


@dataclass
class PreviewOutput:
    """x_next (12,) planned state after one period; w_plan (6,) planned wrench about the CoM
    [N m, N]; w_projected (6,) = G(c) lambda_; lambda_ (n,) [N] >= 0 ridge forces."""

    x_next: np.ndarray
    w_plan: np.ndarray
    w_projected: np.ndarray
    lambda_: np.ndarray


def omega_from_rates(alpha: np.ndarray, alpha_dot: np.ndarray) -> np.ndarray:
    """World angular velocity (3,) of rpy rates (R = Rz Ry Rx): omega = E(alpha) alpha'."""
    _, p, y = alpha
    cp, sp, cy, sy = np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    E = np.array([[cy * cp, -sy, 0.0], [sy * cp, cy, 0.0], [-sp, 0.0, 1.0]])
    return E @ alpha_dot


def project_wrench(
    contacts: Sequence[ContactConstraint],
    c: np.ndarray,
    w: np.ndarray,
    regularization: float = 1e-6,
) -> tuple[np.ndarray, np.ndarray]:
    """lambda >= 0 minimizing ||G(c) lambda - w||^2 + regularization ||lambda||^2 (a
    non-negative least squares, solved exactly by the DDP's box QP) and G(c) lambda (6,)."""
    if not contacts:
        return np.zeros(0), np.zeros(6)
    Rho = np.concatenate([k.ridges_per_input for k in contacts])
    PxR = np.concatenate([k.moments_per_input for k in contacts])
    umax = np.concatenate([np.full(k.num_inputs, k.max_ridge_force) for k in contacts])
    c = np.ascontiguousarray(c, dtype=float)
    lambda_ = np.zeros(Rho.shape[0])
    if not box_qp.project_wrench_kernel(
        Rho, PxR, umax, c, np.ascontiguousarray(w, dtype=float), max(regularization, 1e-12), lambda_
    ):
        raise SolverError("wrench projection failed (singular contact matrix)")
    f = Rho.T @ lambda_
    moment = PxR.T @ lambda_ - _cross(c, f)
    return lambda_, np.concatenate([moment, f])


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a x b for 3-vectors (np.cross is slow on tiny arrays)."""
    return np.array(
        [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
    )
