"""Wrench distribution (eq. 7-8): exactness against scipy, bounds, weights, bad input."""

import numpy as np
import pytest
from scipy.optimize import lsq_linear, nnls

from mcc_drake.control.contact import ContactConstraint, resultant_wrench_matrix
from mcc_drake.control.distribution import (
    WrenchDistributor,
    WrenchDistributorConfig,
    bounded_least_squares,
    ridge_force_bounds,
    wrench_in_contact_frame,
)
from mcc_drake.control.so3 import rpy_to_matrix
from mcc_drake.errors import ConfigError, SensorError

MG = 62.4 * 9.81
WRENCH_TOL = 1e-3  # [N m / N] against the exact solution


def _X(p, rpy=(0.0, 0.0, 0.0)) -> np.ndarray:
    X = np.eye(4)
    X[:3, :3] = rpy_to_matrix(np.asarray(rpy, dtype=float))
    X[:3, 3] = p
    return X


def _feet_and_elbow() -> tuple[list[ContactConstraint], list[np.ndarray]]:
    poses = [_X([0, 0.1, 0]), _X([0, -0.1, 0]), _X([0.1, -0.6, 1.0], (np.pi / 4, 0, 0))]
    sizes = [(0.1, 0.04), (0.1, 0.04), (0.05, 0.03)]
    names = ["left_foot", "right_foot", "right_elbow"]
    contacts = [ContactConstraint.rectangle(n, X, hx, hy, 0.5)
                for n, X, (hx, hy) in zip(names, poses, sizes, strict=True)]
    return contacts, poses


def _exact(contacts, w, c, lo, hi, reg=1e-8) -> np.ndarray:
    G = resultant_wrench_matrix(contacts, c)
    n = G.shape[1]
    A = np.vstack([G, np.sqrt(reg) * np.eye(n)])
    b = np.concatenate([w, np.zeros(n)])
    return lsq_linear(A, b, bounds=(lo, hi), method="bvls", tol=1e-15).x


def _random_problem(rng):
    contacts, _ = _feet_and_elbow()
    c = np.array([0.05, -0.15, 0.8]) + rng.normal(0.0, 0.03, 3)
    w = np.concatenate([rng.normal(0, 15, 3), rng.normal(0, 60, 3) + [0, 0, MG]])
    return contacts, w, c


@pytest.mark.parametrize("seed", range(12))
def test_matches_exact_bounded_least_squares(seed):
    rng = np.random.default_rng(seed)
    contacts, w, c = _random_problem(rng)
    distributor = WrenchDistributor()
    result = distributor.solve(contacts, w, c)
    lo, hi = ridge_force_bounds(contacts, [1.0] * 3, distributor.config)
    exact = _exact(contacts, w, c, lo, hi)
    G = resultant_wrench_matrix(contacts, c)
    assert result.success
    assert result.lambda_.shape == (48,)
    assert np.all(result.lambda_ >= lo - 1e-9) and np.all(result.lambda_ <= hi + 1e-9)
    np.testing.assert_allclose(result.wrench_W, G @ exact, atol=WRENCH_TOL)
    np.testing.assert_allclose(sum(result.wrenches_W), result.wrench_W, atol=1e-9)


def test_zero_lower_bound_matches_nnls():
    rng = np.random.default_rng(7)
    contacts, w, c = _random_problem(rng)
    config = WrenchDistributorConfig(min_ridge_force=0.0, max_ridge_force=1e9)
    result = WrenchDistributor(config).solve(contacts, w, c)
    G = resultant_wrench_matrix(contacts, c)
    A = np.vstack([G, 1e-4 * np.eye(48)])
    exact, _ = nnls(A, np.concatenate([w, np.zeros(48)]), maxiter=2000)
    assert np.all(result.lambda_ >= -1e-9)
    np.testing.assert_allclose(result.wrench_W, G @ exact, atol=WRENCH_TOL)


def test_warm_start_gives_the_same_optimum_along_a_trajectory():
    contacts, _ = _feet_and_elbow()
    distributor = WrenchDistributor()
    lambda_prev = None
    for k in range(40):
        c = np.array([0.05, -0.15, 0.8]) + 0.02 * np.sin(0.1 * k + np.arange(3))
        w = np.concatenate([5 * np.sin(0.1 * k + np.arange(3)), [0, 0, MG] + 20 * np.cos(
            0.1 * k + np.arange(3))])
        warm = distributor.solve(contacts, w, c, warm_start=lambda_prev)
        cold = distributor.solve(contacts, w, c)
        np.testing.assert_allclose(warm.wrench_W, cold.wrench_W, atol=1e-6)
        lambda_prev = warm.lambda_


def test_box_solver_kkt_with_upper_bounds_active():
    rng = np.random.default_rng(11)
    A = rng.normal(size=(6, 30))
    b = 50.0 * rng.normal(size=6)
    lo, hi = np.full(30, 0.5), np.full(30, 2.0)
    x, converged, _ = bounded_least_squares(A, b, lo, hi, 1e-6)
    assert converged
    exact = lsq_linear(np.vstack([A, 1e-3 * np.eye(30)]), np.r_[b, np.zeros(30)],
                       bounds=(lo, hi), method="bvls", tol=1e-15).x
    np.testing.assert_allclose(A @ x, A @ exact, atol=1e-6)
    assert np.any(x >= hi) and np.any(x <= lo)


def test_weights_scale_the_bounds_and_zero_weight_removes_a_contact():
    contacts, _ = _feet_and_elbow()
    config = WrenchDistributorConfig()
    lo, hi = ridge_force_bounds(contacts, [1.0, 0.5, 0.0], config)
    np.testing.assert_allclose(lo[:16], 3.0)
    np.testing.assert_allclose(hi[16:32], 500.0)
    np.testing.assert_allclose(lo[16:32], 1.5)
    np.testing.assert_allclose(np.r_[lo[32:], hi[32:]], 0.0)
    w = np.r_[0, 0, 0, 0, 0, MG]
    result = WrenchDistributor(config).solve(contacts, w, np.array([0, 0, 0.8]),
                                             weights=[1.0, 1.0, 0.0])
    np.testing.assert_allclose(result.wrenches_W[2], 0.0, atol=1e-12)
    np.testing.assert_allclose(result.wrench_W, w, atol=WRENCH_TOL)


def test_infeasible_pull_gives_the_lower_bounds_not_nan():
    contacts, _ = _feet_and_elbow()
    result = WrenchDistributor().solve(contacts, np.r_[0, 0, 0, 0, 0, -500.0],
                                       np.array([0, 0, 0.8]))
    assert result.success and np.all(np.isfinite(result.lambda_))
    np.testing.assert_allclose(result.lambda_, 3.0, atol=1e-9)


def test_contact_frame_wrench_of_a_foot():
    contacts, poses = _feet_and_elbow()
    c = np.array([0.02, 0.0, 0.8])
    result = WrenchDistributor().solve(contacts[:2], np.r_[0, 0, 0, 0, 0, MG], c)
    F_Co_C = wrench_in_contact_frame(result.wrenches_W[0], c, poses[0])
    assert F_Co_C[5] > 0.4 * MG  # normal force along +z of C (into the robot)
    # Rebuild the moment about Co from the ridge forces directly.
    P, f = contacts[0].points_per_input, contacts[0].ridges_per_input * result.lambda_[:16, None]
    np.testing.assert_allclose(F_Co_C[:3], np.cross(P - poses[0][:3, 3], f).sum(0), atol=1e-9)
    # The contact-frame expression of the elbow uses its tilted axes.
    F_elbow_C = wrench_in_contact_frame(result.wrenches_W[0], c, poses[2])
    np.testing.assert_allclose(np.linalg.norm(F_elbow_C[3:]), np.linalg.norm(F_Co_C[3:]))


def test_no_contact_and_bad_input():
    distributor = WrenchDistributor()
    result = distributor.solve([], np.r_[0, 0, 0, 0, 0, MG], np.zeros(3))
    assert result.no_contact and result.lambda_.shape == (0,)
    np.testing.assert_array_equal(result.wrench_W, 0.0)
    contacts, _ = _feet_and_elbow()
    with pytest.raises(SensorError):
        distributor.solve(contacts, np.r_[0, 0, np.nan, 0, 0, MG], np.zeros(3))
    with pytest.raises(SensorError):
        distributor.solve(contacts, np.zeros(6), np.array([0, np.inf, 0]))


def test_solver_failure_returns_the_previous_solution(monkeypatch):
    contacts, _ = _feet_and_elbow()
    distributor = WrenchDistributor()
    c, w = np.array([0, 0, 0.8]), np.r_[0, 0, 0, 0, 0, MG]
    good = distributor.solve(contacts, w, c)
    monkeypatch.setattr(distributor, "_solve_qp",
                        lambda *args: (np.full(48, np.nan), False, 0))
    failed = distributor.solve(contacts, w, c, warm_start=good.lambda_)
    assert not failed.success
    np.testing.assert_allclose(failed.lambda_, good.lambda_)
    cold_failed = distributor.solve(contacts, w, c)
    np.testing.assert_allclose(cold_failed.lambda_, 3.0)


def test_osqp_option_is_exact_on_a_standing_problem():
    contacts, _ = _feet_and_elbow()
    config = WrenchDistributorConfig(solver="osqp", max_variables=64)
    c, w = np.array([0.02, -0.1, 0.8]), np.r_[2.0, -5.0, 1.0, 10.0, -20.0, MG]
    result = WrenchDistributor(config).solve(contacts, w, c)
    exact = WrenchDistributor().solve(contacts, w, c)
    assert result.success
    assert np.all(result.lambda_ >= 3.0 - 1e-9)
    np.testing.assert_allclose(result.wrench_W, exact.wrench_W, atol=WRENCH_TOL)


@pytest.mark.parametrize(
    "kwargs",
    [
        {"wrench_weight": [1.0] * 5},
        {"regularization": -1.0},
        {"min_ridge_force": 10.0, "max_ridge_force": 5.0},
        {"max_ridge_force": np.nan},
        {"solver": "cvx"},
        {"max_variables": 0},
    ],
)
def test_config_rejects_bad_values(kwargs):
    with pytest.raises(ConfigError):
        WrenchDistributorConfig(**kwargs)


def test_lawson_hanson_does_not_cycle_on_a_rounding_size_kkt_violation():
    """A problem logged in a hardware run under 10 % loss and 20 ms jitter: the pivoting
    freed a variable whose KKT violation was of rounding size, it returned to its bound at
    once, and the solver cycled to its 500-pivot cap (~50 ms, stalling the controller)."""
    from pathlib import Path


    case = np.load(Path(__file__).parent / "data" / "bvls_cycling_case.npz")
    A, b, lo, hi, reg, x0 = (case[k] for k in ("A", "b", "lo", "hi", "reg", "x0"))
    x, converged, iterations = bounded_least_squares(A, b, lo, hi, float(reg), x0)
    assert converged and iterations < 50
    n = A.shape[1]
    ref = lsq_linear(np.vstack([A, np.sqrt(reg) * np.eye(n)]), np.concatenate([b, np.zeros(n)]),
                     bounds=(lo, hi), method="bvls", tol=1e-12)

    def objective(z):
        return np.sum((A @ z - b) ** 2) + reg * z @ z

    assert objective(x) <= objective(ref.x) * (1 + 1e-12)
    assert np.all(x >= lo) and np.all(x <= hi)


def _warm_and_cold_problems():
    """(A, b, lo, hi, reg, x0) of random distribution problems, cold and warm-started, with
    ramping contacts (zero-width bounds) among them, plus the logged cycling case."""
    from pathlib import Path

    rng = np.random.default_rng(7)
    config = WrenchDistributorConfig()
    problems = []
    for _ in range(40):
        contacts, w, c = _random_problem(rng)
        weights = rng.choice([0.0, 0.3, 1.0], size=3)
        lo, hi = ridge_force_bounds(contacts, weights, config)
        G = resultant_wrench_matrix(contacts, c)
        x0 = rng.uniform(lo, hi) if rng.random() < 0.5 else None
        problems.append((G, w, lo, hi, 1e-8, x0))
    case = np.load(Path(__file__).parent / "data" / "bvls_cycling_case.npz")
    problems.append(tuple(case[k] for k in ("A", "b", "lo", "hi")) + (float(case["reg"]),
                                                                     case["x0"]))
    return problems


def test_compiled_bvls_matches_the_numpy_reference():
    """The numba solver is the reference algorithm: it converges where the reference does, to
    the same objective and bounds; G^T W G + reg I has a condition of ~1e13 (reg 1e-8), so the
    two roundings may differ by a pivot and the ridge forces by ~1e-5 of their size (the
    objective is flat in those directions; the wrench is the same to ~1e-8)."""
    from mcc_drake.control import bvls_reference

    for A, b, lo, hi, reg, x0 in _warm_and_cold_problems():
        x, converged, iterations = bounded_least_squares(A, b, lo, hi, reg, x0)
        x_ref, converged_ref, iterations_ref = bvls_reference.bounded_least_squares(
            A, b, lo, hi, reg, x0)

        def objective(z, A=A, b=b, reg=reg):
            return np.sum((A @ z - b) ** 2) + reg * z @ z

        assert converged and converged_ref and abs(iterations - iterations_ref) <= 1
        assert np.all(x >= lo) and np.all(x <= hi)
        assert abs(objective(x) - objective(x_ref)) <= 1e-9 * (1.0 + objective(x_ref))
        np.testing.assert_allclose(A @ x, A @ x_ref, rtol=0.0, atol=1e-7 * (1.0 + np.abs(b).max()))
        np.testing.assert_allclose(x, x_ref, rtol=0.0, atol=1e-4 * (1.0 + np.abs(x_ref).max()))


def test_cached_distribution_rows_equal_the_contact_model():
    from mcc_drake.control.distribution import ContactGeometryCache, distribution_rows

    rng = np.random.default_rng(3)
    config, cache = WrenchDistributorConfig(), ContactGeometryCache(size=2)
    contacts, _ = _feet_and_elbow()
    sets = [contacts, contacts[:2], contacts[1:]]
    for k in range(9):  # revisits every set, through evictions of the 2-entry cache
        subset = sets[k % 3]
        c = rng.normal(0.0, 0.5, 3)
        weights = rng.uniform(0.0, 1.0, len(subset))
        G, lo, hi = distribution_rows(subset, c, weights, config, cache)
        np.testing.assert_array_equal(G, resultant_wrench_matrix(subset, c))
        lo_ref, hi_ref = ridge_force_bounds(subset, weights, config)
        np.testing.assert_array_equal(lo, lo_ref)
        np.testing.assert_array_equal(hi, hi_ref)


def test_compiled_solve_equals_the_numpy_solve():
    """WrenchDistributor.solve_compiled (distribution_kernels.distribute, what the system
    runs) against solve: cold and warm starts (also non-finite and out-of-bounds ones),
    weights ramping a contact in and out, contact subsets, an infeasible pull; and the
    compiled output re-expressions against wrench_in_contact_frame / wrench_about."""
    from mcc_drake.control import distribution_kernels
    from mcc_drake.control.contact import wrench_about

    rng = np.random.default_rng(17)
    contacts, poses = _feet_and_elbow()
    distributor = WrenchDistributor()
    warm = None
    for k in range(60):
        subset = [contacts, contacts[:2], contacts[1:]][k % 3]
        _, w, c = _random_problem(rng)
        if k % 10 == 9:
            w[5] = -MG  # a pull: infeasible, the lower bounds
        weights = rng.uniform(0.0, 1.0, len(subset)) if k % 2 else None
        if warm is not None and k % 7 == 3:
            warm = warm.copy()
            warm[0], warm[1] = np.nan, 5e3
        ref = distributor.solve(subset, w, c, weights=weights, warm_start=warm)
        got, wrenches = distributor.solve_compiled(subset, w, c, weights=weights,
                                                   warm_start=warm)
        assert got.success == ref.success and got.iterations == ref.iterations
        np.testing.assert_allclose(got.lambda_, ref.lambda_, rtol=0, atol=1e-9)
        np.testing.assert_allclose(got.wrench_W, ref.wrench_W, rtol=0, atol=1e-9)
        np.testing.assert_allclose(wrenches, np.array(ref.wrenches_W), rtol=0, atol=1e-9)
        X_WC = np.array([poses[contacts.index(s)] for s in subset])
        frame, world = np.empty((len(subset), 6)), np.empty((len(subset), 6))
        distribution_kernels.contact_wrenches(wrenches, c, X_WC, frame, world)
        for i in range(len(subset)):
            np.testing.assert_allclose(frame[i], wrench_in_contact_frame(wrenches[i], c, X_WC[i]),
                                       rtol=0, atol=1e-9)
            np.testing.assert_allclose(world[i], wrench_about(wrenches[i], c, X_WC[i][:3, 3]),
                                       rtol=0, atol=1e-9)
        warm = ref.lambda_ if len(ref.lambda_) == 48 else warm
    empty, stacked = distributor.solve_compiled([], np.zeros(6), np.zeros(3))
    assert empty.no_contact and stacked.shape == (0, 6)
    with pytest.raises(SensorError):
        distributor.solve_compiled(contacts, np.r_[0, 0, np.nan, 0, 0, MG], np.zeros(3))
