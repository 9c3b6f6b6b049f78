"""The MPC prefetch (control/mpc_prefetch.py): the next tick's DDP computed ahead in a worker
thread is taken only when the update's inputs are the ones it used, so every tick's plan is
the in-line plan bit for bit."""

from dataclasses import replace

import numpy as np
import pytest
from conftest import MpcStandInPlan, mpc_elbow, mpc_feet
from pydrake.systems.analysis import Simulator

from mcc_drake.control.centroidal_mpc import CentroidalMpcConfig
from mcc_drake.control.mpc_prefetch import MpcPrefetch, PrefetchKey
from mcc_drake.control.mpc_step import mpc_state_layout
from mcc_drake.diagrams.controller import _prefetch
from mcc_drake.errors import ConfigError
from mcc_drake.scenario import load_scenario
from mcc_drake.systems.centroidal_mpc import CentroidalMpcSystem

N = 10
PERIOD = 0.005




def _plan(y: float = -0.2) -> MpcStandInPlan:
    x_ref = np.zeros((N + 1, 12))
    x_ref[:, 1], x_ref[:, 2] = y, 0.8
    return MpcStandInPlan([mpc_feet() + [mpc_elbow()]] * N, x_ref)


def _pair(schedule_input=False):
    """The same planner without and with prefetch, in contexts on the same plan."""
    config = CentroidalMpcConfig(horizon_steps=N)
    systems = [CentroidalMpcSystem(config, period=PERIOD, schedule_input=schedule_input,
                                   prefetch=p) for p in (False, True)]
    plan, x_est = _plan(), np.zeros(12)
    x_est[1], x_est[2] = -0.18, 0.8
    contexts = []
    for system in systems:
        context = system.CreateDefaultContext()
        system.contact_plan_input.FixValue(context, plan)
        system.estimated_state_input.FixValue(context, x_est)
        if schedule_input:
            system.schedule_lag_input.FixValue(context, [0.0])
        contexts.append(context)
    return systems, contexts


def _tick(system, context, k):
    """Update k at t = k period, the time advanced to the next tick as a Simulator does."""
    context.SetTime(k * PERIOD)
    context.SetDiscreteState(system.EvalUniquePeriodicDiscreteUpdate(context))


def _without_timing(system, context) -> np.ndarray:
    """The planner state without its wall-clock field (solve_time_s)."""
    layout = mpc_state_layout(N, system._mpc.n_max)
    x = np.array(context.get_discrete_state(0).get_value())
    x[layout.slice("solve_time_s")] = 0.0
    return x


def test_prefetched_ticks_are_the_in_line_ticks_bit_for_bit():
    (plain, fetched), (c_plain, c_fetched) = _pair()
    for k in range(25):
        if k == 12:  # the contact plan changes (a new object, another reference)
            plan = _plan(y=-0.1)
            for system, context in ((plain, c_plain), (fetched, c_fetched)):
                system.contact_plan_input.FixValue(context, plan)
        c_fetched.SetTime(k * PERIOD)
        fetched.prefetch(c_fetched)  # what the run loop does after each AdvanceTo
        _tick(plain, c_plain, k)
        _tick(fetched, c_fetched, k)
        np.testing.assert_array_equal(_without_timing(fetched, c_fetched),
                                      _without_timing(plain, c_plain))
    # Tick 0 starts from the estimate (nothing to prefetch); every warm tick took its
    # prefetched plan, also the first on the new plan (fixed before the prefetch).
    assert fetched.prefetch_counts == {"hits": 24, "misses": 0}
    assert plain.prefetch_counts is None
    fetched.close_prefetch()


@pytest.mark.parametrize("change", ["plan", "time", "state"])
def test_an_input_changed_after_the_prefetch_is_solved_in_line(change):
    (plain, fetched), (c_plain, c_fetched) = _pair()
    for k in range(3):
        _tick(plain, c_plain, k)
        _tick(fetched, c_fetched, k)
    c_fetched.SetTime(3 * PERIOD)
    fetched.prefetch(c_fetched)
    k = 3
    if change == "plan":
        plan = _plan(y=-0.25)
        for system, context in ((plain, c_plain), (fetched, c_fetched)):
            system.contact_plan_input.FixValue(context, plan)
    elif change == "time":
        k = 4
    else:
        for context in (c_plain, c_fetched):
            x = np.array(context.get_discrete_state(0).get_value())
            x[mpc_state_layout(N, plain._mpc.n_max).slice("x_des")][1] += 0.01
            context.SetDiscreteState(x)
    _tick(plain, c_plain, k)
    _tick(fetched, c_fetched, k)
    assert fetched.prefetch_counts == {"hits": 0, "misses": 1}
    np.testing.assert_array_equal(_without_timing(fetched, c_fetched),
                                  _without_timing(plain, c_plain))
    fetched.close_prefetch()


def test_a_late_tick_keeps_the_previous_plan_and_the_next_takes_its_prefetch():
    (plain, fetched), (c_plain, c_fetched) = _pair(schedule_input=True)
    for k in range(6):
        late = k in (3, 4)  # the second late tick in a row iterates again (mpc_step)
        for system, context in ((plain, c_plain), (fetched, c_fetched)):
            system.schedule_lag_input.FixValue(context, [0.02 if late else 0.0])
        c_fetched.SetTime(k * PERIOD)
        fetched.prefetch(c_fetched)
        _tick(plain, c_plain, k)
        _tick(fetched, c_fetched, k)
        np.testing.assert_array_equal(_without_timing(fetched, c_fetched),
                                      _without_timing(plain, c_plain))
    assert plain.mpc_info_output.Eval(c_plain)[1] == 1
    # Tick 3 skips (no prefetch is started for it, being late); tick 4 iterates though late
    # and takes its prefetch like ticks 1, 2 and 5.
    assert fetched.prefetch_counts == {"hits": 4, "misses": 0}
    fetched.close_prefetch()


def test_the_worker_joins_and_reports_a_failed_solve():
    prefetch = MpcPrefetch()
    state = np.arange(3.0)
    plan = object()

    def fail():
        raise ValueError("prefetched solve failed")

    prefetch.submit(PrefetchKey(0.1, plan, state.copy()), fail)
    with pytest.raises(ValueError, match="prefetched solve failed"):
        prefetch.take(0.1, plan, state)
    prefetch.submit(PrefetchKey(0.1, plan, state.copy()), fail)
    prefetch.discard()  # its inputs were never used: nothing raised
    assert prefetch.take(0.1, plan, state) is None
    prefetch.submit(PrefetchKey(0.1, plan, state.copy()), lambda: "plan")
    assert prefetch.take(0.1, object(), state) is None  # another plan object
    assert (prefetch.hits, prefetch.misses) == (0, 1)
    prefetch.close()


def test_mpc_prefetch_option():
    assert load_scenario("knee-contact").controller.mpc_prefetch == "auto"
    options = load_scenario("knee-contact", ["controller.mpc_prefetch=off"]).controller
    assert not _prefetch(options, robot_clock=True)
    auto = load_scenario("knee-contact").controller
    assert _prefetch(auto, robot_clock=True) and not _prefetch(auto, robot_clock=False)
    assert _prefetch(replace(auto, mpc_prefetch="on"), robot_clock=False)
    with pytest.raises(ConfigError, match="controller.mpc_prefetch.*auto, on or off"):
        load_scenario("knee-contact", ["controller.mpc_prefetch=maybe"])


def test_closed_loop_with_prefetch_gives_the_same_commands():
    """The knee scenario's first 0.6 s in MuJoCo, prefetch off and on: the same commands;
    every warm tick took its prefetched plan (Drake kept the contact plan's cached value
    between the run loop's prefetch and the update)."""
    from mcc_drake.diagrams.simulation import MakeMujocoSimDiagram

    commands, counts = [], None
    for mode in ("off", "on"):
        scenario = load_scenario("knee-contact", [f"controller.mpc_prefetch={mode}"])
        diagram = MakeMujocoSimDiagram(scenario)
        simulator = Simulator(diagram)
        context = simulator.get_mutable_context()
        mpc = diagram.controller.parts.mpc
        mpc_context = mpc.GetMyContextFromRoot(context)
        port = diagram.GetOutputPort("joint_position_command")
        simulator.Initialize()
        run = []
        for k in range(120):
            simulator.AdvanceTo((k + 1) * scenario.controller.control_period)
            mpc.prefetch(mpc_context)
            run.append(port.Eval(context).copy())
        commands.append(np.array(run))
        counts = mpc.prefetch_counts
        mpc.close_prefetch()
    np.testing.assert_array_equal(commands[0], commands[1])
    assert counts["misses"] == 0 and counts["hits"] >= 119
