"""CentroidalStabilizerSystem: build, FixValue, Eval against the pure function; filter state."""

import numpy as np
import pytest

from mcc_drake.control.stabilizer import (
    StabilizerConfig,
    angular_reference,
    filter_velocity,
    stabilizing_wrench,
)
from mcc_drake.errors import SensorError
from mcc_drake.systems.centroidal_stabilizer import CentroidalStabilizerSystem

RNG = np.random.default_rng(5)
X_DES = np.concatenate([[0.0, -0.1, 0.8], [0.0, 0.05, 0.1], [0.1, 0.0, 0.0], [0.0, 0.0, 0.2]])
X_ACT = X_DES + RNG.normal(0.0, 0.02, 12)
W_MPC = np.array([1.0, -2.0, 0.5, 3.0, -4.0, 612.0])
BASE = np.array([0.02, 0.04, 0.12, 0.05, -0.1, 0.2])  # commanded base [rpy, omega_W]
PLANNED = "planned"  # eq. 5 as written: the MPC's orientation is the reference


def _fixed(system, base=BASE):
    context = system.CreateDefaultContext()
    system.desired_state_input.FixValue(context, X_DES)
    system.estimated_state_input.FixValue(context, X_ACT)
    system.mpc_wrench_input.FixValue(context, W_MPC)
    if system.commanded_base_state_input is not None:
        system.commanded_base_state_input.FixValue(context, base)
    return context


def _input_names(system):
    return [system.get_input_port(i).get_name() for i in range(system.num_input_ports())]


def test_commanded_base_port_only_with_the_commanded_reference():
    names = _input_names
    assert "commanded_base_state" in names(CentroidalStabilizerSystem(period=0.005))
    planned = CentroidalStabilizerSystem(StabilizerConfig(orientation_reference=PLANNED),
                                         period=0.005)
    assert "commanded_base_state" not in names(planned)


def test_commanded_reference_output_is_the_pure_function_on_the_commanded_base():
    config = StabilizerConfig(filter_velocity=False)
    system = CentroidalStabilizerSystem(config, period=0.005)
    context = _fixed(system)
    expected = stabilizing_wrench(config, angular_reference(X_DES, BASE), X_ACT, W_MPC)
    np.testing.assert_allclose(system.desired_wrench_output.Eval(context), expected, atol=1e-12)
    # The commanded base moves only the moment; the force keeps the plan's CoM feedback.
    other = BASE + 0.05
    system.commanded_base_state_input.FixValue(context, other)
    moved = system.desired_wrench_output.Eval(context)
    np.testing.assert_allclose(moved[3:], expected[3:], atol=1e-12)
    assert np.abs(moved[:3] - expected[:3]).max() > 1.0


def test_commanded_rate_is_filtered_like_the_measured_one():
    """A step of the commanded base rate reaches the D term through the same low-pass as the
    measured rate (a rate both make at once asks no moment after the filters)."""
    config = StabilizerConfig()
    system = CentroidalStabilizerSystem(config, period=0.005)
    context = _fixed(system)
    for _ in range(2):  # initialize both filters on the first samples
        context.SetDiscreteState(system.EvalUniquePeriodicDiscreteUpdate(context))
    step = BASE.copy()
    step[3:] += 0.5
    x_step = X_ACT.copy()
    x_step[9:12] += 0.5
    system.commanded_base_state_input.FixValue(context, step)
    system.estimated_state_input.FixValue(context, x_step)
    x_ref = angular_reference(X_DES, np.r_[BASE[:3], filter_velocity(BASE[3:], step[3:],
                                                                      0.005, 0.1)])
    x_filt = np.r_[x_step[:6], filter_velocity(X_ACT[6:], x_step[6:], 0.005, 0.1)]
    expected = stabilizing_wrench(config, x_ref, x_filt, W_MPC)
    np.testing.assert_allclose(system.desired_wrench_output.Eval(context), expected, atol=1e-9)
    unfiltered = stabilizing_wrench(config, angular_reference(X_DES, step), x_filt, W_MPC)
    assert np.abs(unfiltered[:3] - expected[:3]).max() > 10.0  # D_A 150 x ~0.48 rad/s


def test_unfiltered_output_equals_the_pure_function():
    config = StabilizerConfig(filter_velocity=False, orientation_reference=PLANNED)
    system = CentroidalStabilizerSystem(config, period=0.005)
    context = _fixed(system)
    assert context.num_discrete_state_groups() == 0
    w = system.desired_wrench_output.Eval(context)
    np.testing.assert_allclose(w, stabilizing_wrench(config, X_DES, X_ACT, W_MPC), atol=1e-12)


def test_filter_initializes_on_the_first_sample_then_low_passes():
    config = StabilizerConfig(orientation_reference=PLANNED)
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
    system.commanded_base_state_input.FixValue(context, np.r_[BASE[:5], np.nan])
    with pytest.raises(SensorError, match="commanded base"):
        system.desired_wrench_output.Eval(context)
    system.commanded_base_state_input.FixValue(context, BASE)
    bad = X_ACT.copy()
    bad[0] = np.nan
    system.estimated_state_input.FixValue(context, bad)
    with pytest.raises(SensorError):
        system.desired_wrench_output.Eval(context)
