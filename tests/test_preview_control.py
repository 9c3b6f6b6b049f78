"""Preview-control planner (METHOD.md §2): LQ gains, tracking, wrench and its projection."""

import numpy as np
import pytest
from scipy.optimize import nnls

from mcc_drake.control.contact import ContactConstraint, resultant_wrench_matrix
from mcc_drake.control.preview_control import (
    PreviewControlConfig,
    PreviewPlanner,
    jerk_model,
    preview_gains,
    project_wrench,
)
from mcc_drake.errors import ConfigError


def _feet():
    feet = []
    for y in (0.1, -0.1):
        X = np.eye(4)
        X[:3, 3] = [0.0, y, 0.0]
        feet.append(ContactConstraint.rectangle(f"foot{y}", X, 0.1, 0.04, 0.5))
    return feet


def test_gains_stabilize_and_have_unit_dc_gain():
    T, Q, R = 0.005, 1.0, 1e-6
    K, f = preview_gains(T, Q, R, 400)
    A, b = jerk_model(T)
    assert np.abs(np.linalg.eigvals(A - np.outer(b, K))).max() < 1.0
    # A constant reference is a fixed point: u = 0 at s = [r, 0, 0] needs K[0] == sum f.
    np.testing.assert_allclose(K[0], f.sum(), rtol=1e-3)  # preview truncated at 2 s


def test_step_reference_is_previewed_and_tracked():
    planner = PreviewPlanner(PreviewControlConfig(), dt=0.005, mass=62.4)
    x_ref = np.zeros((41, 12))
    x_ref[:, 2] = 0.8
    s = planner.initial_state(x_ref[0])
    ys = []
    for i in range(600):
        t = i * 0.005
        x_ref[:, 1] = np.where(t + 0.05 * np.arange(41) >= 1.0, -0.1, 0.0)
        s, out = planner.step(s, x_ref, _feet())
        ys.append(out.x_next[1])
    ys = np.array(ys)
    assert ys[195] < -0.005  # moves before the step at 1.0 s (preview)
    np.testing.assert_allclose(ys[-1], -0.1, atol=2e-3)
    assert ys.min() > -0.13  # bounded overshoot


def test_planned_wrench_and_projection():
    planner = PreviewPlanner(PreviewControlConfig(), dt=0.005, mass=62.4)
    x = np.zeros(12)
    x[2], x[6] = 0.8, 0.1
    s = planner.initial_state(x)
    s[0:3, 2] = [0.5, -0.2, 0.3]
    w = planner.planned_wrench(s)
    np.testing.assert_allclose(w[3:], 62.4 * (np.array([0.5, -0.2, 0.3]) + [0, 0, 9.81]))
    contacts = _feet()
    c = np.array([0.0, 0.0, 0.8])
    lam, w_proj = project_wrench(contacts, c, w, 1e-8)
    G = resultant_wrench_matrix(contacts, c)
    np.testing.assert_allclose(w_proj, G @ lam, atol=1e-9)
    assert np.all(lam >= 0)
    # Feasible wrench: reproduced; compare with scipy's NNLS on the same problem.
    lam_ref, _ = nnls(np.vstack([G, 1e-4 * np.eye(32)]), np.concatenate([w, np.zeros(32)]))
    np.testing.assert_allclose(w_proj, G @ lam_ref, atol=1e-2)
    np.testing.assert_allclose(w_proj, w, atol=1e-2)
    # Infeasible wrench (pulling the robot down): the projection cannot pull.
    _, w_pull = project_wrench(contacts, c, np.array([0, 0, 0, 0, 0, -100.0]))
    assert w_pull[5] >= -1e-9


def test_bad_config():
    with pytest.raises(ConfigError):
        PreviewControlConfig(horizon=0.0)
    with pytest.raises(ConfigError):
        PreviewControlConfig(weight_jerk_linear=-1.0)
