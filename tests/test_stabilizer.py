"""Centroidal stabilizer (eq. 5-6): signs, gains, SO(3) orientation error, config validation."""

import numpy as np
import pytest

from mcc_drake.control.so3 import exp_so3, matrix_to_rpy, rpy_to_matrix
from mcc_drake.control.stabilizer import (
    StabilizerConfig,
    angular_reference,
    filter_velocity,
    stabilizing_wrench,
    stabilizing_wrench_delta,
)
from mcc_drake.errors import ConfigError, SensorError

RNG = np.random.default_rng(3)


def _state(c=(0, 0, 0.8), rpy=(0, 0, 0), v=(0, 0, 0), omega=(0, 0, 0)) -> np.ndarray:
    return np.concatenate([c, rpy, v, omega]).astype(float)


def test_zero_error_returns_mpc_wrench():
    x = np.concatenate([RNG.normal(size=3), RNG.uniform(-0.5, 0.5, 3), RNG.normal(size=6)])
    w_mpc = RNG.normal(size=6)
    np.testing.assert_allclose(stabilizing_wrench(StabilizerConfig(), x, x, w_mpc), w_mpc,
                               atol=1e-12)


@pytest.mark.parametrize("axis", range(3))
def test_each_linear_axis_sign_and_gain(axis):
    config = StabilizerConfig()
    x_des, x_act = _state(), _state()
    x_act[axis] -= 0.01  # actual CoM behind the desired one -> push toward desired (+)
    dw = stabilizing_wrench_delta(config, x_des, x_act)
    expected = np.zeros(6)
    expected[3 + axis] = config.position_gain[axis] * 0.01
    np.testing.assert_allclose(dw, expected, atol=1e-12)

    x_act = _state()
    x_act[6 + axis] = 0.2  # actual velocity too fast -> brake (-)
    dw = stabilizing_wrench_delta(config, x_des, x_act)
    expected = np.zeros(6)
    expected[3 + axis] = -config.velocity_gain[axis] * 0.2
    np.testing.assert_allclose(dw, expected, atol=1e-12)


@pytest.mark.parametrize("axis", range(3))
def test_each_angular_axis_sign_and_gain(axis):
    config = StabilizerConfig(orientation_gain=[100.0, 200.0, 300.0])
    x_des = _state()
    rpy_act = matrix_to_rpy(exp_so3(0.05 * np.eye(3)[axis]))
    x_act = _state(rpy=rpy_act)  # rotated +0.05 rad about the world axis -> restore (-)
    dw = stabilizing_wrench_delta(config, x_des, x_act)
    expected = np.zeros(6)
    expected[axis] = -config.orientation_gain[axis] * 0.05
    np.testing.assert_allclose(dw, expected, atol=1e-9)

    x_act = _state(omega=0.3 * np.eye(3)[axis])
    dw = stabilizing_wrench_delta(config, x_des, x_act)
    expected = np.zeros(6)
    expected[axis] = -config.angular_velocity_gain[axis] * 0.3
    np.testing.assert_allclose(dw, expected, atol=1e-12)


def test_orientation_error_is_the_log_map_for_large_rotations():
    config = StabilizerConfig(orientation_gain=[1.0, 1.0, 1.0])
    R_d = rpy_to_matrix(np.array([0.3, -0.4, 2.5]))
    error = np.array([0.9, -1.7, 1.2])  # |error| = 2.27 rad, rpy differences are wrong here
    R_a = exp_so3(-error) @ R_d  # R_d R_a^T = exp(error)
    dw = stabilizing_wrench_delta(config, _state(rpy=matrix_to_rpy(R_d)),
                                  _state(rpy=matrix_to_rpy(R_a)))
    np.testing.assert_allclose(dw[:3], error, atol=1e-9)
    np.testing.assert_allclose(dw[3:], 0.0, atol=1e-12)


def test_yaw_wrap_gives_the_short_way_round():
    config = StabilizerConfig(orientation_gain=[1.0, 1.0, 1.0])
    dw = stabilizing_wrench_delta(config, _state(rpy=(0, 0, np.pi - 0.1)),
                                  _state(rpy=(0, 0, -np.pi + 0.1)))
    np.testing.assert_allclose(dw[:3], [0, 0, -0.2], atol=1e-9)


def test_filter_converges_without_overshoot():
    y = np.zeros(6)
    u = np.ones(6)
    for _ in range(200):  # 1 s at 5 ms, 10 time constants
        y_next = filter_velocity(y, u, 0.005, 0.1)
        assert np.all(y_next >= y) and np.all(y_next <= u)
        y = y_next
    np.testing.assert_allclose(y, u, atol=1e-3)
    np.testing.assert_allclose(filter_velocity(y, 2 * u, 0.005, 0.0), 2 * u)


@pytest.mark.parametrize(
    "kwargs",
    [
        {"position_gain": [1.0, -1.0, 1.0]},
        {"velocity_gain": [1.0, np.nan, 1.0]},
        {"orientation_gain": [1.0, 1.0]},
        {"angular_velocity_gain": [np.inf, 0, 0]},
        {"velocity_filter_time_constant": 0.0},
        {"velocity_filter_time_constant": -1.0, "filter_velocity": False},
        {"orientation_reference": "mpc"},
    ],
)
def test_config_rejects_bad_values(kwargs):
    with pytest.raises(ConfigError):
        StabilizerConfig(**kwargs)


def test_angular_reference_replaces_only_the_orientation_and_its_rate():
    """With the commanded base as reference, a base turn the IK commands (and the robot
    follows) asks no moment, while the CoM feedback still acts on the plan's CoM."""
    config = StabilizerConfig()
    x_des = _state(c=(0.0, -0.1, 0.86), v=(0.01, 0.0, 0.0))
    commanded = np.array([0.03, -0.02, 0.01, 0.1, 0.0, -0.05])  # rpy [rad], omega_W [rad/s]
    x_ref = angular_reference(x_des, commanded)
    np.testing.assert_array_equal(x_ref[3:6], commanded[:3])
    np.testing.assert_array_equal(x_ref[9:12], commanded[3:])
    np.testing.assert_array_equal(x_ref[[0, 1, 2, 6, 7, 8]], x_des[[0, 1, 2, 6, 7, 8]])
    x_act = x_des.copy()
    x_act[3:6], x_act[9:12] = commanded[:3], commanded[3:]
    x_act[1] += 0.01  # 1 cm CoM error
    dw = stabilizing_wrench_delta(config, x_ref, x_act)
    np.testing.assert_allclose(dw[:3], 0.0, atol=1e-12)
    assert dw[4] == pytest.approx(-config.position_gain[1] * 0.01)
    # Against the plan's level base the same state asks a moment.
    assert np.abs(stabilizing_wrench_delta(config, x_des, x_act)[:3]).max() > 10.0
    with pytest.raises(SensorError, match="commanded base"):
        angular_reference(x_des, np.r_[commanded[:5], np.nan])


def test_nan_state_is_rejected():
    x = _state()
    bad = x.copy()
    bad[4] = np.nan
    with pytest.raises(SensorError):
        stabilizing_wrench(StabilizerConfig(), x, bad, np.zeros(6))
    with pytest.raises(SensorError):
        stabilizing_wrench(StabilizerConfig(), x, x, np.full(6, np.nan))


def test_compiled_stabilizing_wrench_equals_the_numpy_formulation():
    """stabilizer_kernels.stabilizing_wrench (what CentroidalStabilizerSystem runs) against
    stabilizing_wrench: random states with large rotations (near pi too), random gains; a
    non-finite input is reported (False) instead of computed."""
    from mcc_drake.control import stabilizer_kernels

    rng = np.random.default_rng(2)
    for k in range(500):
        config = StabilizerConfig(**{name: list(rng.uniform(0.0, 2000.0, 3)) for name in (
            "position_gain", "velocity_gain", "orientation_gain", "angular_velocity_gain")})
        gains = np.array([config.position_gain, config.velocity_gain, config.orientation_gain,
                          config.angular_velocity_gain])
        x_des, x_act = rng.normal(size=12), rng.normal(size=12)
        x_des[3:6] *= [1.0, 0.5, 3.0][k % 3]
        if k % 7 == 0:  # the same attitude turned by ~pi about z
            x_act[3:6] = x_des[3:6] + [0.0, 0.0, np.pi - 1e-7]
        w_mpc = rng.normal(size=6) * 100.0
        out = np.empty(6)
        assert stabilizer_kernels.stabilizing_wrench(x_des, x_act, w_mpc, gains, out)
        ref = stabilizing_wrench(config, x_des, x_act, w_mpc)
        np.testing.assert_allclose(out, ref, rtol=1e-12, atol=1e-9)
    x_act[7] = np.nan
    assert not stabilizer_kernels.stabilizing_wrench(x_des, x_act, w_mpc, gains, out)


def test_compiled_stabilizer_step_equals_filter_update_and_desired_wrench():
    """stabilizer_kernels.stabilizer_step (what CentroidalStabilizerSystem runs) against the
    numpy filter_update + desired_wrench: filters off, measured only and with the commanded
    rate, uninitialized and running, with and without an external force, and non-finite
    inputs (the filter keeps its value; the wrench is refused)."""
    from mcc_drake.control import stabilizer_kernels
    from mcc_drake.control.stabilizer import desired_wrench, filter_update

    config = StabilizerConfig()
    gains = np.array([config.position_gain, config.velocity_gain, config.orientation_gain,
                      config.angular_velocity_gain])
    rng = np.random.default_rng(21)
    dt, tau = 0.005, config.velocity_filter_time_constant
    a = dt / (dt + tau)
    refused = 0
    for k in range(400):
        x_des, x_act = rng.normal(scale=0.3, size=12), rng.normal(scale=0.3, size=12)
        w_mpc, base, F = rng.normal(size=6) * 100, rng.normal(scale=0.2, size=6), rng.normal(size=3)
        n = (0, 7, 11)[k % 3]
        state = rng.normal(size=n)
        if n:
            state[6] = float(k % 2)
        if n == 11:
            state[10] = float((k // 2) % 2)
        use_base, has_F = k % 5 != 0 or n == 11, k % 4 != 0
        if k % 7 == 3:
            x_act[6 + k % 6] = np.nan
        if k % 11 == 5:
            base[k % 6] = np.inf
        if k % 13 == 6:
            F[1] = np.nan
        out, new_state = np.empty(6), np.empty(n)
        valid = stabilizer_kernels.stabilizer_step(x_des, x_act, w_mpc, base, use_base, F,
                                                   has_F, state, a, gains, out, new_state)
        if n:
            ref_state = filter_update(state, x_act[6:], base[3:] if use_base else None, dt, tau)
            np.testing.assert_allclose(new_state, ref_state, rtol=0, atol=1e-15)
        try:
            ref = desired_wrench(config, x_des, x_act, w_mpc, base if use_base else None,
                                 F if has_F else None, new_state if n else None)
        except SensorError:
            assert not valid
            refused += 1
            continue
        assert valid
        np.testing.assert_allclose(out, ref, rtol=1e-12, atol=1e-9)
    assert refused > 20
