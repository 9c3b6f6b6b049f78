"""Dense numpy reference of one control-limited DDP iteration (tests only; slow).

Same algorithm as mcc_drake.control.ddp (Tassa, Mansard, Todorov, ICRA 2014) written with
dense matrices and no structure exploitation, to check the compiled kernel against.
"""

from __future__ import annotations

import numpy as np

from mcc_drake.control import centroidal_model as cm


def box_qp_dense(H, g, lo, hi, x0, max_iter=200):
    """Primal active-set box QP: min 0.5 x^T H x + g^T x, lo <= x <= hi. Returns x, free."""
    x = np.clip(x0, lo, hi)
    if x.size == 0:
        return x, np.zeros(0, dtype=bool)
    grad = g + H @ x
    free = ~(((x <= lo) & (grad > 0)) | ((x >= hi) & (grad < 0)))
    for _ in range(max_iter):
        step = np.zeros_like(x)
        if free.any():
            x_held = np.where(free, 0.0, x)
            rhs = (g + H @ x_held)[free]
            step[free] = -np.linalg.solve(H[np.ix_(free, free)], rhs) - x[free]
        with np.errstate(divide="ignore", invalid="ignore"):
            t_bound = np.where(step < 0, (lo - x) / step, np.where(step > 0, (hi - x) / step, 1.0))
        t_bound = np.where(free, t_bound, np.inf)
        blocking = int(np.argmin(t_bound))
        t = min(1.0, t_bound[blocking])
        x = np.clip(x + t * step, lo, hi)
        if t < 1.0:
            free[blocking] = False
            continue
        grad = g + H @ x
        inward = np.where(x <= lo, -grad, grad)
        inward[free] = -np.inf
        release = int(np.argmax(inward))
        if inward[release] <= 1e-12 * (1.0 + np.abs(step).max()):
            break
        free[release] = True
    return x, free


def backward_pass_dense(model, xs, lambdas, layouts, umaxs, x_ref, wx, wxN, w_lambda, mu):
    """Gains k_l (n_l,), K_l (n_l, 12) and dV = [sum k^T Q_u, sum 0.5 k^T Q_uu k]."""
    N = len(lambdas)
    Vx = 2 * wxN * (xs[N] - x_ref[N])
    Vxx = np.diag(2 * wxN)
    ks, Ks, dV = [None] * N, [None] * N, np.zeros(2)
    for l in range(N - 1, -1, -1):
        P, Rho = layouts[l]
        u = lambdas[l]
        A, B = cm.step_derivatives(model, xs[l], P, Rho, u)
        n = len(u)
        Qx = 2 * wx * (xs[l] - x_ref[l]) + A.T @ Vx
        Qu = 2 * w_lambda * u + B.T @ Vx
        Qxx = np.diag(2 * wx) + A.T @ Vxx @ A
        Quu = 2 * w_lambda * np.eye(n) + B.T @ Vxx @ B
        Qux = B.T @ Vxx @ A
        Vreg = Vxx + mu * np.eye(12)
        Quu_r = 2 * w_lambda * np.eye(n) + B.T @ Vreg @ B
        Qux_r = B.T @ Vreg @ A
        k, free = box_qp_dense(Quu_r, Qu, -u, umaxs[l] - u, np.zeros(n))
        K = np.zeros((n, 12))
        if free.any():
            K[free] = -np.linalg.solve(Quu_r[np.ix_(free, free)], Qux_r[free])
        dV += [k @ Qu, 0.5 * k @ Quu @ k]
        Vx = Qx + K.T @ Quu @ k + K.T @ Qu + Qux.T @ k
        Vxx = Qxx + K.T @ Quu @ K + K.T @ Qux + Qux.T @ K
        Vxx = 0.5 * (Vxx + Vxx.T)
        ks[l], Ks[l] = k, K
    return ks, Ks, dV


def forward_pass_dense(model, x0, xs, lambdas, layouts, umaxs, ks, Ks, alpha):
    """New (xs, lambdas) of u = clamp(u + alpha k + K dx, 0, umax)."""
    x = np.asarray(x0, dtype=float)
    new_xs, new_lambdas = [x], []
    for l, (P, Rho) in enumerate(layouts):
        u = np.clip(lambdas[l] + alpha * ks[l] + Ks[l] @ (x - xs[l]), 0.0, umaxs[l])
        x = cm.step(model, x, P, Rho, u)
        new_xs.append(x)
        new_lambdas.append(u)
    return np.array(new_xs), new_lambdas
