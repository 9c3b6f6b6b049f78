"""Centroidal MPC (eq. 2-4): optimality, time-varying contacts, warm start, bad input."""

import numpy as np
import pytest
from conftest import mpc_elbow, mpc_feet
from scipy.optimize import minimize

from mcc_drake.control import centroidal_model as cm
from mcc_drake.control import ddp
from mcc_drake.control.centroidal_mpc import CentroidalMpc, CentroidalMpcConfig
from mcc_drake.control.contact import ContactConstraint, resultant_wrench_matrix, stack_inputs
from mcc_drake.control.mpc_step import solve
from mcc_drake.errors import ConfigError, SolverError


def _reference(n, y=-0.05):
    x_ref = np.zeros((n + 1, 12))
    x_ref[:, 1], x_ref[:, 2] = y, 0.8
    return x_ref


@pytest.fixture(scope="module")
def small():
    return CentroidalMpc(CentroidalMpcConfig(horizon_steps=4, max_iterations=200))


def _cost_and_gradient(mpc, x0, knots, x_ref, z):
    """Single-shooting cost of eq. 4 and its gradient (adjoint) for stacked inputs z."""
    cfg, model = mpc.config, mpc.config.model()
    layouts = [stack_inputs(k) for k in knots]
    sizes = np.cumsum([0] + [p.shape[0] for p, _ in layouts])
    lams = [z[sizes[l] : sizes[l + 1]] for l in range(len(knots))]
    xs = cm.rollout(model, x0, layouts, lams)
    wx, wxN = mpc._wx, mpc._wxN
    cost = cm.horizon_cost(xs, lams, x_ref, wx, wxN, cfg.w_lambda)
    p = 2 * wxN * (xs[-1] - x_ref[-1])
    grad = np.zeros_like(z)
    for l in range(len(knots) - 1, -1, -1):
        A, B = cm.step_derivatives(model, xs[l], *layouts[l], lams[l])
        grad[sizes[l] : sizes[l + 1]] = 2 * cfg.w_lambda * lams[l] + B.T @ p
        p = 2 * wx * (xs[l] - x_ref[l]) + A.T @ p
    return cost, grad


def test_converged_ddp_matches_bounded_quasi_newton(small):
    knots = [mpc_feet() + [mpc_elbow()], mpc_feet() + [mpc_elbow()], mpc_feet(), mpc_feet()]
    x_ref = _reference(4, y=-0.08)
    x0 = x_ref[0].copy()
    x0[1], x0[7] = 0.0, 0.1
    sol = solve(small, x0, knots, x_ref)
    assert sol.converged
    z_ddp = np.concatenate(sol.lambdas)

    def fun(z):
        return _cost_and_gradient(small, x0, knots, x_ref, z)

    z0 = np.concatenate(
        [
            small.initial_inputs(small.pack(knots), x_ref)[l, :n]
            for l, n in enumerate(small.pack(knots).nu)
        ]
    )
    res = minimize(
        fun,
        z0,
        jac=True,
        method="L-BFGS-B",
        bounds=[(0, None)] * len(z0),
        options=dict(maxiter=20000, ftol=1e-16, gtol=1e-12),
    )
    print(f"DDP {sol.cost:.10g} ({sol.iterations} it), L-BFGS-B {res.fun:.10g} ({res.nit} it)")
    assert sol.cost <= res.fun * (1 + 1e-6)
    np.testing.assert_allclose(sol.cost, res.fun, rtol=1e-4)
    # First-order optimality of the DDP solution: projected gradient ~ 0.
    cost, grad = fun(z_ddp)
    np.testing.assert_allclose(cost, sol.cost, rtol=1e-10)
    scale = np.abs(grad).max() + 1e-12
    inner = z_ddp > 1e-9
    assert np.abs(grad[inner]).max() < 1e-4 * max(scale, 1.0)
    assert np.all(grad[~inner] > -1e-6)
    assert np.all(z_ddp >= 0.0)


def test_time_varying_contacts_with_flight_knot():
    mpc = CentroidalMpc(CentroidalMpcConfig(horizon_steps=10))
    feet, elbow = mpc_feet(), mpc_elbow()
    knots = [feet + [elbow]] * 3 + [feet] * 3 + [[]] + [feet[:1]] * 3
    x_ref = _reference(10)
    x0 = x_ref[0].copy()
    sol = solve(mpc, x0, knots, x_ref)
    assert [len(lam) for lam in sol.lambdas] == [48] * 3 + [32] * 3 + [0] + [16] * 3
    assert all(np.all(lam >= 0) for lam in sol.lambdas)
    xs = cm.rollout(mpc.config.model(), x0, [stack_inputs(k) for k in knots], sol.lambdas)
    np.testing.assert_allclose(sol.xs, xs, atol=1e-10)
    # The flight knot accelerates the CoM by gravity only.
    np.testing.assert_allclose(xs[7, 6:9] - xs[6, 6:9], 0.05 * cm.GRAVITY_W, atol=1e-12)


def test_warm_start_shift_by_one_knot_and_contact_change():
    mpc = CentroidalMpc(CentroidalMpcConfig(horizon_steps=6))
    feet, elbow = mpc_feet(), mpc_elbow()
    x_ref = _reference(6)
    sol = solve(mpc, x_ref[0], [feet] * 6, x_ref)
    knots = [feet] * 5 + [feet + [elbow]]
    layout = mpc.pack(knots)
    us = mpc.initial_inputs(layout, x_ref, (sol.us, sol.nu, sol.sig), mpc.config.dt)
    np.testing.assert_allclose(us[:4], sol.us[1:5])
    np.testing.assert_allclose(us[4], sol.us[5])  # past the end: held
    # The changed knot gets the static balance about x_ref's CoM.
    w = resultant_wrench_matrix(feet + [elbow], x_ref[5, :3]) @ us[5, :48]
    np.testing.assert_allclose(w[3:], [0, 0, 62.4 * 9.81], atol=1.0)
    half = mpc.initial_inputs(layout, x_ref, (sol.us, sol.nu, sol.sig), 0.5 * mpc.config.dt)
    np.testing.assert_allclose(half[1], 0.5 * (sol.us[1] + sol.us[2]))


def test_receding_horizon_is_stable_and_tracks():
    mpc = CentroidalMpc(CentroidalMpcConfig())
    contacts = [mpc_feet() + [mpc_elbow()]] * mpc.N
    x_ref = _reference(mpc.N)
    x = x_ref[0].copy()
    x[1] = 0.0
    sol = solve(mpc, x, contacts, x_ref)
    layout = mpc.pack(contacts)
    for i in range(300):
        x = mpc.next_state(x, layout, sol.us[0], 0.005)
        if i == 100:
            x[6] += 0.2  # push of the planned state
        sol = solve(mpc, x, contacts, x_ref, sol, time_shift_s=0.005)
        assert np.all(np.isfinite(sol.xs)) and sol.iterations == 1
    assert abs(x[1] + 0.05) < 0.03 and np.abs(x[3:6]).max() < 0.05 and sol.failures == 0


def test_failure_returns_last_good_solution(monkeypatch, small):
    knots = [mpc_feet()] * 4
    x_ref = _reference(4)
    sol = solve(small, x_ref[0], knots, x_ref)

    def broken(*args):
        args[-2][:] = np.nan

    monkeypatch.setattr(ddp, "solve_kernel", broken)
    failed = solve(small, x_ref[0], knots, x_ref, sol, time_shift_s=0.005)
    assert failed.failures == 1 and failed.xs is sol.xs and not failed.converged
    with pytest.raises(SolverError):
        solve(small, x_ref[0], knots, x_ref)


def test_grasp_upper_bound_is_respected(small):
    hand = ContactConstraint.grasp("right_hand", [0.3, -0.3, 1.0], np.eye(3), max_ridge_force=5.0)
    knots = [[mpc_feet()[0], hand]] * 4
    x_ref = _reference(4, y=-0.2)
    sol = solve(small, x_ref[0], knots, x_ref)
    assert all(np.all(lam[16:] <= 5.0 + 1e-12) for lam in sol.lambdas)
    assert max(lam[16:].max() for lam in sol.lambdas) > 1.0


@pytest.mark.parametrize(
    "kwargs",
    [
        dict(planner="qp"),
        dict(mass=-1.0),
        dict(inertia_diag=[1.0, 0.0, 1.0]),
        dict(weight_c=[1.0, np.nan, 1.0]),
        dict(horizon_steps=0),
        dict(dt=0.0),
        dict(w_lambda=0.0),
        dict(iterations_per_call=0),
    ],
)
def test_bad_config_raises(kwargs):
    with pytest.raises(ConfigError):
        CentroidalMpcConfig(**kwargs)


def test_bad_inputs_raise(small):
    x_ref = _reference(4)
    knots = [mpc_feet()] * 4
    with pytest.raises(ConfigError):
        solve(small, np.full(12, np.nan), knots, x_ref)
    with pytest.raises(ConfigError):
        solve(small, x_ref[0], knots[:3], x_ref)
    with pytest.raises(ConfigError):
        solve(small, x_ref[0], knots, x_ref[:3])
    with pytest.raises(ConfigError):
        solve(small, x_ref[0], [mpc_feet() * 3] * 4, x_ref)  # 96 inputs > max_inputs


def test_layout_cache_repacks_only_a_changed_horizon(small):
    from mcc_drake.control.centroidal_mpc import HorizonLayoutCache

    feet, elbow = mpc_feet(), mpc_elbow()
    cache = HorizonLayoutCache(size=2)
    plans = [[feet] * small.N, [feet + [elbow]] * small.N,
             [feet] * (small.N // 2) + [feet + [elbow]] * (small.N - small.N // 2)]
    for plan in plans + plans:  # revisits every plan through evictions of the 2-entry cache
        got, fresh = cache.get(small, plan), small.pack(plan)
        for name in ("nu", "Rho", "PxR", "umax", "sig"):
            np.testing.assert_array_equal(getattr(got, name), getattr(fresh, name))
    # the same contact objects in new lists: the cached layout itself (no repacking)
    assert cache.get(small, [list(k) for k in plans[2]]) is cache.get(small, plans[2])
