"""SampleClock: the run logger's hook runs inside the controller's update, once per period,
and reading ports there reuses the values the controller computes."""

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator

from mcc_drake.diagrams.simulation import MakeMujocoSimDiagram
from mcc_drake.errors import ConfigError
from mcc_drake.scenario import load_scenario
from mcc_drake.systems import wrench_distributor
from mcc_drake.systems.sample_clock import SampleClock


def test_hook_is_called_once_per_period_with_the_update_time():
    clock = SampleClock(0.005)
    simulator = Simulator(clock)
    times = []
    clock.set_hook(times.append)
    simulator.AdvanceTo(0.02)
    # AdvanceTo(t) stops before the updates at t: they run in the next call.
    np.testing.assert_allclose(times, [0.0, 0.005, 0.01, 0.015])
    simulator.AdvanceTo(0.02)
    np.testing.assert_allclose(times[-1], 0.02)
    clock.set_hook(None)
    simulator.AdvanceTo(0.03)
    assert len(times) == 5


def test_bad_period_fails():
    with pytest.raises(ConfigError, match="period"):
        SampleClock(0.0)


def test_logging_in_the_hook_does_not_recompute_the_distribution(monkeypatch):
    calls = []
    original = wrench_distributor.WrenchDistributorSystem._calc_solution

    def counted(self, context, value):
        calls.append(context.get_time())
        original(self, context, value)

    monkeypatch.setattr(wrench_distributor.WrenchDistributorSystem, "_calc_solution", counted)
    diagram = MakeMujocoSimDiagram(load_scenario("knee-contact"))
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    port = diagram.GetOutputPort("controller_desired_contact_wrenches")
    logged = []
    diagram.sample_clock.set_hook(lambda t: logged.append(port.Eval(context)))
    simulator.Initialize()
    calls.clear()
    simulator.AdvanceTo(0.1)
    # updates at 0, 5, ..., 95 ms; one QP per control period although the hook read it
    assert len(logged) == 20 and all("right_foot" in w for w in logged)
    assert len(calls) == 20
    # reading the port after AdvanceTo (the old way) would solve it again
    port.Eval(context)
    simulator.AdvanceTo(0.105)
    assert len(calls) == 22
