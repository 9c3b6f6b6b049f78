"""Dense numpy reference of one control-limited DDP iteration (tests only; slow).

Same algorithm as mcc_drake.control.ddp (Tassa, Mansard, Todorov, ICRA 2014) written with
dense matrices and no structure exploitation, to check the compiled kernel against.
"""

from __future__ import annotations

import numpy as np

from mcc_drake.control import centroidal_model as cm


def box_qp_dense(H, g, lo, hi, x0, max_iter=50):
    """Projected-Newton box QP: min 0.5 x^T H x + g^T x, lo <= x <= hi. Returns x, free."""
    x = np.clip(x0, lo, hi)

    def value(z):
        return 0.5 * z @ H @ z + g @ z

    v = value(x)
    free = np.ones(len(x), dtype=bool)
    for _ in range(max_iter):
        grad = g + H @ x
        free = ~(((x <= lo) & (grad > 0)) | ((x >= hi) & (grad < 0)))
        if not free.any() or np.linalg.norm(grad[free]) < 1e-12:
            break
        x_clamped = np.where(free, 0.0, x)
        grad_c = g + H @ x_clamped
        search = np.zeros_like(x)
        search[free] = -np.linalg.solve(H[np.ix_(free, free)], grad_c[free]) - x[free]
        sdotg = search @ grad
        if sdotg >= 0:
            break
        step = 1.0
        while step >= 1e-20:
            xc = np.clip(x + step * search, lo, hi)
            vc = value(xc)
            if (vc - v) / (step * sdotg) > 0.1:
                break
            step *= 0.6
        if step < 1e-20:
            break
        improvement = v - vc
        x, v = xc, vc
        if improvement < 1e-10 * abs(v):
            break
    grad = g + H @ x
    free = ~(((x <= lo) & (grad > 0)) | ((x >= hi) & (grad < 0)))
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
