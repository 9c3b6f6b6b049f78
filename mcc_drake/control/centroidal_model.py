"""Centroidal dynamics of eq. 2-3 in numpy: the reference path the numba kernel is tested against.

State x = [c (3) [m], alpha (3) [rad] base roll-pitch-yaw (R = Rz Ry Rx), v (3) [m/s] CoM
velocity, omega (3) [rad/s] base angular velocity in W]; input lambda (n,) [N] ridge forces.
Continuous dynamics (eq. 2), with I a constant inertia about the CoM expressed in W:
    m (c'' - g_W) = sum lambda rho,       I omega' + omega x I omega = sum (p - c) x lambda rho,
    alpha' = E(alpha)^-1 omega  (world-frame angular velocity to rpy rates),
discretized by explicit Euler: x[l+1] = x[l] + dt f(x[l], lambda[l])  (eq. 3).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mcc_drake.control.so3 import skew

GRAVITY_W = np.array([0.0, 0.0, -9.81])


@dataclass(frozen=True, eq=False)
class CentroidalModel:
    """mass [kg], inertia (3, 3) [kg m^2] about the CoM in W, dt [s] the Euler step."""

    mass: float
    inertia: np.ndarray
    dt: float


def rpy_rates(alpha: np.ndarray, omega_W: np.ndarray) -> np.ndarray:
    """alpha' (3,) [rad/s] from the world angular velocity (singular at pitch = +-pi/2)."""
    _, p, y = alpha
    cp, sp, cy, sy = np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    a = cy * omega_W[0] + sy * omega_W[1]
    b = -sy * omega_W[0] + cy * omega_W[1]
    return np.array([a / cp, b, omega_W[2] + sp * a / cp])


def continuous_dynamics(
    model: CentroidalModel, x: np.ndarray, P: np.ndarray, Rho: np.ndarray, lambda_: np.ndarray
) -> np.ndarray:
    """f(x, lambda) (12,) of eq. 2; P, Rho (n, 3) the per-input vertex and ridge in W."""
    c, alpha, v, omega = x[0:3], x[3:6], x[6:9], x[9:12]
    f = Rho.T @ lambda_
    tau = np.cross(P - c, Rho).T @ lambda_
    I = model.inertia
    omega_dot = np.linalg.solve(I, tau - np.cross(omega, I @ omega))
    return np.concatenate([v, rpy_rates(alpha, omega), f / model.mass + GRAVITY_W, omega_dot])


def step(model: CentroidalModel, x, P, Rho, lambda_) -> np.ndarray:
    """x[l+1] (12,) by explicit Euler (eq. 3)."""
    return x + model.dt * continuous_dynamics(model, x, P, Rho, lambda_)


def step_derivatives(model: CentroidalModel, x, P, Rho, lambda_) -> tuple[np.ndarray, np.ndarray]:
    """A = d x[l+1]/dx (12, 12) and B = d x[l+1]/d lambda (12, n) of `step`."""
    c, alpha, omega = x[0:3], x[3:6], x[9:12]
    _, p, y = alpha
    cp, sp, cy, sy = np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    a = cy * omega[0] + sy * omega[1]
    b = -sy * omega[0] + cy * omega[1]
    I = model.inertia
    I_inv = np.linalg.inv(I)
    f = Rho.T @ lambda_
    J = np.zeros((12, 12))
    J[0:3, 6:9] = np.eye(3)
    J[3, 4], J[3, 5], J[3, 9:12] = a * sp / cp**2, b / cp, [cy / cp, sy / cp, 0.0]
    J[4, 5], J[4, 9:12] = -a, [-sy, cy, 0.0]
    J[5, 4], J[5, 5], J[5, 9:12] = a / cp**2, sp * b / cp, [sp * cy / cp, sp * sy / cp, 1.0]
    J[9:12, 0:3] = I_inv @ skew(f)
    J[9:12, 9:12] = -I_inv @ (skew(omega) @ I - skew(I @ omega))
    B = np.zeros((12, P.shape[0]))
    B[6:9] = Rho.T / model.mass
    B[9:12] = I_inv @ np.cross(P - c, Rho).T
    return np.eye(12) + model.dt * J, model.dt * B


def rollout(model: CentroidalModel, x0, layouts, lambdas) -> np.ndarray:
    """xs (N+1, 12) from x0 and per-knot (P, Rho) layouts and inputs."""
    xs = [np.asarray(x0, dtype=float)]
    for (P, Rho), lam in zip(layouts, lambdas, strict=True):
        xs.append(step(model, xs[-1], P, Rho, lam))
    return np.array(xs)


def horizon_cost(xs, lambdas, x_ref, w_x, w_x_terminal, w_lambda) -> float:
    """Eq. 4: sum_l ||x_l - x_ref_l||^2_W + w_lambda ||lambda_l||^2 (+ terminal state term)."""
    e = xs - x_ref
    running = np.sum(e[:-1] ** 2 * w_x) + w_lambda * sum(float(lam @ lam) for lam in lambdas)
    return float(running + np.sum(e[-1] ** 2 * w_x_terminal))
