"""Swing trajectories (METHOD.md §9): end poses, rest-to-rest, mid offset, phases on the normals."""

import numpy as np
import pytest

from mcc_drake.control.so3 import log_so3, rpy_to_matrix
from mcc_drake.control.swing import SwingParams, make_straight, make_swing, pose
from mcc_drake.errors import ConfigError

SOLE_DOWN = rpy_to_matrix(np.array([np.pi, 0.0, 0.0]))  # a sole on the floor: z_L points down
T0, T1 = 1.0, 2.0


def _foot_step():
    X0 = pose(SOLE_DOWN, np.array([0.0, 0.1, 0.0]))
    X1 = pose(SOLE_DOWN, np.array([0.2, 0.1, 0.0]))
    return X0, X1, make_swing(T0, T1, X0, X1)


def test_starts_and_ends_at_the_poses_at_rest():
    X0, X1, swing = _foot_step()
    for t, X in [(T0, X0), (T1, X1), (T0 - 1.0, X0), (T1 + 1.0, X1)]:
        X_t, V, A = swing.evaluate(t)
        np.testing.assert_allclose(X_t, X, atol=1e-12)
        np.testing.assert_allclose(V, 0.0, atol=1e-12)
    for t in (T0 + 1e-6, T1 - 1e-6):
        np.testing.assert_allclose(swing.evaluate(t)[1], 0.0, atol=1e-4)


def test_passes_the_mid_offset_and_the_phase_waypoints():
    X0, X1, swing = _foot_step()
    p = SwingParams()
    mid = swing.pose(0.5 * (T0 + T1))[:3, 3]
    np.testing.assert_allclose(mid, [0.1, 0.1, p.mid_offset], atol=1e-12)
    np.testing.assert_allclose(swing.pose(T0 + 0.2)[:3, 3], [0.0, 0.1, p.withdraw_offset])
    np.testing.assert_allclose(swing.pose(T1 - 0.2)[:3, 3], [0.2, 0.1, p.approach_offset])


def test_withdraw_and_approach_run_along_the_normals():
    # A tilted target (an elbow on a 45-degree wall): z_L of the target points into the wall.
    X0 = pose(SOLE_DOWN, np.zeros(3))
    X1 = pose(rpy_to_matrix(np.array([0.75 * np.pi, 0.0, 0.0])), np.array([0.3, -0.6, 1.0]))
    swing = make_swing(T0, T1, X0, X1)
    z1 = X1[:3, 2]
    for t in np.linspace(T1 - 0.2, T1, 9):
        d = swing.pose(t)[:3, 3] - X1[:3, 3]
        assert np.linalg.norm(np.cross(d, z1)) < 1e-12 and d @ z1 <= 1e-12
        np.testing.assert_allclose(swing.pose(t)[:3, :3], X1[:3, :3], atol=1e-12)
    for t in np.linspace(T0, T0 + 0.2, 9):
        d = swing.pose(t)[:3, 3] - X0[:3, 3]
        assert np.linalg.norm(np.cross(d, [0.0, 0.0, 1.0])) < 1e-12 and d[2] >= -1e-12


def test_velocity_and_acceleration_are_the_derivatives():
    X0 = pose(SOLE_DOWN, np.zeros(3))
    X1 = pose(rpy_to_matrix(np.array([0.75 * np.pi, 0.0, 0.3])), np.array([0.3, -0.6, 1.0]))
    swing = make_swing(T0, T1, X0, X1)
    # 1e-5: so3.log_so3 is less accurate for angles in [1e-6, 1e-4] (its near-pi branch).
    h = 1e-5
    for t in np.linspace(T0 + 0.03, T1 - 0.03, 12):  # avoids the breaks (accel jumps)
        Xm, Xp = swing.pose(t - h), swing.pose(t + h)
        X, V, A = swing.evaluate(t)
        np.testing.assert_allclose(V[3:], (Xp[:3, 3] - Xm[:3, 3]) / (2 * h), atol=1e-6)
        np.testing.assert_allclose(V[:3], log_so3(Xp[:3, :3] @ Xm[:3, :3].T) / (2 * h), atol=1e-6)
        Vm, Vp = swing.evaluate(t - h)[1], swing.evaluate(t + h)[1]
        np.testing.assert_allclose(A, (Vp - Vm) / (2 * h), atol=1e-4)


def test_straight_move_is_rest_to_rest():
    X0 = pose(SOLE_DOWN, np.zeros(3))
    X1 = pose(SOLE_DOWN, np.array([0.0, 0.0, 0.03]))
    move = make_straight(0.0, 0.2, X0, X1)
    np.testing.assert_allclose(move.pose(0.2), X1, atol=1e-12)
    np.testing.assert_allclose(move.evaluate(0.1)[0][:3, 3], [0.0, 0.0, 0.015], atol=1e-12)
    assert np.all(move.evaluate(0.0)[1] == 0.0)


@pytest.mark.parametrize(
    "kwargs", [{"withdraw_ratio": 0.0}, {"approach_ratio": 0.6}, {"mid_offset": -0.1}]
)
def test_bad_params_fail(kwargs):
    with pytest.raises(ConfigError, match=next(iter(kwargs))):
        SwingParams(**kwargs)


def test_approach_moves_along_z_at_the_given_speed():
    from mcc_drake.control.swing import make_approach

    X0 = np.eye(4)
    X0[:3, :3] = np.array([[1.0, 0, 0], [0, -1.0, 0], [0, 0, -1.0]])  # z down
    X0[:3, 3] = [0.1, 0.2, 0.3]
    traj = make_approach(1.0, X0, 0.02, 0.05)
    X, V, _ = traj.evaluate(1.5)
    np.testing.assert_allclose(V[3:], [0.0, 0.0, -0.02], atol=1e-12)  # cruising
    np.testing.assert_allclose(X[:3, :3], X0[:3, :3])
    np.testing.assert_allclose(traj.pose(10.0)[:3, 3], [0.1, 0.2, 0.25], atol=1e-12)
    with pytest.raises(ConfigError, match="approach"):
        make_approach(0.0, X0, 0.0, 0.05)
