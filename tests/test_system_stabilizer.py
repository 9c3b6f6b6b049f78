"""CentroidalStabilizerSystem: build, FixValue, Eval against the pure function; filter state."""

import numpy as np
import pytest

from mcc_drake.control.stabilizer import StabilizerConfig, filter_velocity, stabilizing_wrench
from mcc_drake.errors import SensorError
from mcc_drake.systems.centroidal_stabilizer import CentroidalStabilizerSystem

RNG = np.random.default_rng(5)
X_DES = np.concatenate([[0.0, -0.1, 0.8], [0.0, 0.05, 0.1], [0.1, 0.0, 0.0], [0.0, 0.0, 0.2]])
X_ACT = X_DES + RNG.normal(0.0, 0.02, 12)
W_MPC = np.array([1.0, -2.0, 0.5, 3.0, -4.0, 612.0])


def _fixed(system):
    context = system.CreateDefaultContext()
    system.desired_state_input.FixValue(context, X_DES)
    system.estimated_state_input.FixValue(context, X_ACT)
    system.mpc_wrench_input.FixValue(context, W_MPC)
    return context


def test_unfiltered_output_equals_the_pure_function():
    config = StabilizerConfig(filter_velocity=False)
    system = CentroidalStabilizerSystem(config, period=0.005)
    context = _fixed(system)
    assert context.num_discrete_state_groups() == 0
    w = system.desired_wrench_output.Eval(context)
    np.testing.assert_allclose(w, stabilizing_wrench(config, X_DES, X_ACT, W_MPC), atol=1e-12)


def test_filter_initializes_on_the_first_sample_then_low_passes():
    config = StabilizerConfig()
    system = CentroidalStabilizerSystem(config, period=0.005)
    context = _fixed(system)
    # Uninitialized: the measured velocity is used as is.
    np.testing.assert_allclose(system.desired_wrench_output.Eval(context),
                               stabilizing_wrench(config, X_DES, X_ACT, W_MPC), atol=1e-12)
    state = system.EvalUniquePeriodicDiscreteUpdate(context)
    context.SetDiscreteState(state.get_vector().get_value())
    np.testing.assert_allclose(context.get_discrete_state_vector().get_value()[:6], X_ACT[6:])
    # A velocity step is seen through the filter.
    x_step = X_ACT.copy()
    x_step[6:] += 1.0
    system.estimated_state_input.FixValue(context, x_step)
    filtered = filter_velocity(X_ACT[6:], x_step[6:], 0.005, 0.1)
    expected = stabilizing_wrench(config, X_DES, np.r_[x_step[:6], filtered], W_MPC)
    np.testing.assert_allclose(system.desired_wrench_output.Eval(context), expected, atol=1e-9)


def test_nan_estimate_raises():
    system = CentroidalStabilizerSystem(StabilizerConfig(filter_velocity=False), period=0.005)
    context = _fixed(system)
    bad = X_ACT.copy()
    bad[0] = np.nan
    system.estimated_state_input.FixValue(context, bad)
    with pytest.raises(SensorError):
        system.desired_wrench_output.Eval(context)
