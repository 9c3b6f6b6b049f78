"""The numba DDP kernel against the numpy reference and finite differences."""

import numpy as np
import pytest
from scipy.optimize import minimize

from mcc_drake.control import box_qp, centroidal_kernels, ddp, ddp_reference
from mcc_drake.control import centroidal_model as cm
from mcc_drake.control.centroidal_mpc import CentroidalMpc, CentroidalMpcConfig
from mcc_drake.control.contact import ContactConstraint, stack_inputs, upper_bounds
from mcc_drake.control.so3 import rpy_to_matrix

MODEL = cm.CentroidalModel(62.4, np.diag([10.0, 10.0, 3.0]), 0.05)


def _contacts():
    feet = []
    for y in (0.1, -0.1):
        X = np.eye(4)
        X[:3, 3] = [0.0, y, 0.0]
        feet.append(ContactConstraint.rectangle(f"foot{y}", X, 0.1, 0.04, 0.5))
    X = np.eye(4)
    X[:3, :3] = rpy_to_matrix([-np.pi / 4, 0.0, 0.0])
    X[:3, 3] = [0.1, -0.65, 1.0]
    return feet + [ContactConstraint.rectangle("right_elbow", X, 0.05, 0.03, 0.5)]


def _random_state(rng):
    x = rng.normal(scale=0.3, size=12)
    x[2] += 0.8
    return x


def test_step_derivatives_match_finite_differences():
    rng = np.random.default_rng(0)
    P, Rho = stack_inputs(_contacts())
    for _ in range(3):
        x, lam = _random_state(rng), rng.uniform(0, 20, P.shape[0])
        A, B = cm.step_derivatives(MODEL, x, P, Rho, lam)
        eps = 1e-6
        A_fd = np.column_stack(
            [
                (cm.step(MODEL, x + e, P, Rho, lam) - cm.step(MODEL, x - e, P, Rho, lam))
                / (2 * eps)
                for e in eps * np.eye(12)
            ]
        )
        B_fd = np.column_stack(
            [
                (cm.step(MODEL, x, P, Rho, lam + e) - cm.step(MODEL, x, P, Rho, lam - e))
                / (2 * eps)
                for e in eps * np.eye(P.shape[0])
            ]
        )
        np.testing.assert_allclose(A, A_fd, atol=1e-7)
        np.testing.assert_allclose(B, B_fd, atol=1e-7)
        assert np.all(B[:6] == 0.0)


def test_numba_step_and_linearization_match_numpy():
    rng = np.random.default_rng(1)
    contacts = _contacts()
    P, Rho = stack_inputs(contacts)
    n = P.shape[0]
    PxR = np.cross(P, Rho)
    I_W = MODEL.inertia
    for _ in range(3):
        x, lam = _random_state(rng), rng.uniform(0, 20, n)
        out = np.empty(12)
        centroidal_kernels.step_into(
            x, n, Rho, PxR, lam, MODEL.mass, I_W, np.linalg.inv(I_W), cm.GRAVITY_W, MODEL.dt, out
        )
        np.testing.assert_allclose(out, cm.step(MODEL, x, P, Rho, lam), atol=1e-12)
        A, Bs = np.empty((12, 12)), np.empty((6, n))
        centroidal_kernels._linearize(x, n, Rho, PxR, lam, MODEL.mass, I_W, np.linalg.inv(I_W),
                                      MODEL.dt, A, Bs)
        A_ref, B_ref = cm.step_derivatives(MODEL, x, P, Rho, lam)
        np.testing.assert_allclose(A, A_ref, atol=1e-12)
        np.testing.assert_allclose(Bs, B_ref[6:], atol=1e-12)


@pytest.mark.parametrize("r", [1.0, 1e-2])
def test_box_qp_is_optimal(r):
    rng = np.random.default_rng(2)
    n = 30
    Bs = rng.normal(size=(6, n))
    L = rng.normal(size=(6, 6))
    S = L @ L.T + 0.1 * np.eye(6)
    g = rng.normal(size=n) * 10
    lo, hi = -rng.uniform(0, 1, n), np.full(n, np.inf)
    hi[:5] = 0.05
    x = np.zeros(n)
    free = np.zeros(n, dtype=np.bool_)
    T, C, piv = np.empty((6, 6)), np.empty((6, 6)), np.empty(6, np.int64)
    assert box_qp.box_qp(n, r, S, Bs, g, lo, hi, x, free, T, piv, C)
    H = r * np.eye(n) + Bs.T @ S @ Bs

    def f(z):
        return 0.5 * z @ H @ z + g @ z

    res = minimize(
        f,
        np.zeros(n),
        jac=lambda z: H @ z + g,
        method="L-BFGS-B",
        bounds=list(zip(lo, hi, strict=True)),
        options=dict(ftol=1e-15, gtol=1e-12, maxiter=5000),
    )
    assert f(x) <= res.fun + 1e-9 * abs(res.fun)
    if r == 1.0:  # well conditioned: the quasi-Newton solution is accurate
        np.testing.assert_allclose(x, res.x, atol=1e-5)
    # KKT: zero gradient on the free set, gradient pushing outward on the clamped set.
    grad = H @ x + g
    np.testing.assert_allclose(grad[free], 0.0, atol=1e-8)
    at_lo = ~free & (x <= lo)
    assert np.all(grad[at_lo] >= -1e-9) and np.all(grad[~free & ~at_lo] <= 1e-9)
    assert np.all(x >= lo) and np.all(x <= hi)
    x_dense, free_dense = ddp_reference.box_qp_dense(H, g, lo, hi, np.zeros(n))
    np.testing.assert_allclose(x, x_dense, atol=1e-8)
    assert np.array_equal(free, free_dense)


@pytest.mark.parametrize("mu", [0.0, 1e-3])
def test_backward_and_forward_pass_match_dense_reference(mu):
    cfg = CentroidalMpcConfig(horizon_steps=8)
    mpc = CentroidalMpc(cfg)
    contacts = _contacts()
    # Time-varying contact set with a flight knot.
    knots = [contacts] * 3 + [contacts[:2]] * 2 + [[]] + [contacts[1:]] * 2
    layout = mpc.pack(knots)
    x_ref = np.zeros((9, 12))
    x_ref[:, 2], x_ref[:, 1] = 0.8, -0.05
    x0 = x_ref[0].copy()
    us = mpc.initial_inputs(layout, x_ref)
    xs = np.empty((9, 12))
    wx, wxN, wl = mpc._wx, mpc._wxN, cfg.w_lambda
    args = (layout.nu, layout.Rho, layout.PxR)
    centroidal_kernels.rollout_cost(
        x0,
        us,
        *args,
        MODEL.mass,
        mpc._I_W,
        mpc._I_inv,
        cm.GRAVITY_W,
        MODEL.dt,
        x_ref,
        wx,
        wxN,
        wl,
        xs,
    )
    N, n_max = us.shape
    k, free = np.zeros((N, n_max)), np.zeros((N, n_max), np.bool_)
    Z, Bs, dV = np.zeros((N, 6, 12)), np.zeros((N, 6, n_max)), np.zeros(2)
    ddp.backward_pass(
        xs,
        us,
        *args,
        layout.umax,
        MODEL.mass,
        mpc._I_W,
        mpc._I_inv,
        MODEL.dt,
        x_ref,
        wx,
        wxN,
        wl,
        mu,
        k,
        free,
        Z,
        Bs,
        dV,
    )
    layouts = [stack_inputs(kn) for kn in knots]
    lambdas = [us[l, : layout.nu[l]].copy() for l in range(N)]
    umaxs = [upper_bounds(kn) for kn in knots]
    ks, Ks, dV_ref = ddp_reference.backward_pass_dense(
        MODEL, xs, lambdas, layouts, umaxs, x_ref, wx, wxN, wl, mu
    )
    np.testing.assert_allclose(dV, dV_ref, rtol=1e-8)
    for l in range(N):
        n = layout.nu[l]
        np.testing.assert_allclose(k[l, :n], ks[l], atol=1e-8)
        K = -(free[l, :n, None] * (Bs[l][:, :n].T @ Z[l]))
        np.testing.assert_allclose(K, Ks[l], atol=1e-7 * (1 + np.abs(Ks[l]).sum()))
    xs_new, us_new = np.empty_like(xs), np.empty_like(us)
    x0_pert = x0 + 0.01
    cost = ddp.forward_pass(
        x0_pert,
        xs,
        us,
        *args,
        layout.umax,
        k,
        free,
        Z,
        Bs,
        0.5,
        MODEL.mass,
        mpc._I_W,
        mpc._I_inv,
        cm.GRAVITY_W,
        MODEL.dt,
        x_ref,
        wx,
        wxN,
        wl,
        xs_new,
        us_new,
    )
    xs_ref, lam_ref = ddp_reference.forward_pass_dense(
        MODEL, x0_pert, xs, lambdas, layouts, umaxs, ks, Ks, 0.5
    )
    np.testing.assert_allclose(xs_new, xs_ref, atol=1e-9)
    np.testing.assert_allclose(
        cost, cm.horizon_cost(xs_ref, lam_ref, x_ref, wx, wxN, wl), rtol=1e-10
    )
