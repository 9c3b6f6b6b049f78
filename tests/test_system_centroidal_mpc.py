"""CentroidalMpcSystem: FixValue the inputs, run its update, compare with the pure planner."""


import numpy as np
import pytest
from conftest import MpcStandInPlan, mpc_elbow, mpc_feet
from pydrake.systems.analysis import Simulator

from mcc_drake.control.centroidal_mpc import CentroidalMpc, CentroidalMpcConfig
from mcc_drake.control.contact import resultant_wrench_matrix
from mcc_drake.control.mpc_step import solve
from mcc_drake.control.preview_control import PreviewPlanner
from mcc_drake.systems.centroidal_mpc import CentroidalMpcSystem

N = 10






def _plan(with_elbow: bool) -> MpcStandInPlan:
    contacts = mpc_feet() + ([mpc_elbow()] if with_elbow else [])
    x_ref = np.zeros((N + 1, 12))
    # With the elbow, the reference CoM lies outside the feet (y < -0.14): only the wall
    # contact can hold it there.
    x_ref[:, 1], x_ref[:, 2] = (-0.2 if with_elbow else 0.0), 0.8
    return MpcStandInPlan([contacts] * N, x_ref)


def _context(system, plan, x_est):
    context = system.CreateDefaultContext()
    system.contact_plan_input.FixValue(context, plan)
    system.estimated_state_input.FixValue(context, x_est)
    return context


def _tick(system, context):
    context.SetDiscreteState(system.EvalUniquePeriodicDiscreteUpdate(context))


@pytest.mark.parametrize("with_elbow", [False, True])
def test_first_tick_matches_pure_planner(with_elbow):
    config = CentroidalMpcConfig(horizon_steps=N)
    system = CentroidalMpcSystem(config, period=0.005)
    plan = _plan(with_elbow)
    x_est = plan.x_ref[0].copy()
    x_est[1] = -0.02
    context = _context(system, plan, x_est)
    _tick(system, context)
    mpc = CentroidalMpc(config)
    sol = solve(mpc, x_est, plan.horizon_contacts, plan.x_ref)
    layout = mpc.pack(plan.horizon_contacts)
    x_next = mpc.next_state(x_est, layout, sol.us[0], 0.005)
    x_d = system.desired_state_output.Eval(context)
    np.testing.assert_allclose(x_d, x_next, atol=1e-9)
    lam = system.mpc_lambda_output.Eval(context)
    np.testing.assert_allclose(lam, sol.lambdas[0], atol=1e-8)
    G = resultant_wrench_matrix(plan.horizon_contacts[0], x_d[:3])
    np.testing.assert_allclose(system.mpc_wrench_output.Eval(context), G @ lam, atol=1e-8)
    info = system.mpc_info_output.Eval(context)
    np.testing.assert_allclose(info[0], sol.cost, rtol=1e-9)
    assert info[1] == sol.iterations and info[4] == 0
    if with_elbow:  # the elbow carries load once the plan brings the CoM toward the wall
        assert sol.lambdas[-1][32:].sum() > 1.0


def test_warm_ticks_follow_the_pure_receding_horizon():
    config = CentroidalMpcConfig(horizon_steps=N)
    system = CentroidalMpcSystem(config, period=0.005)
    plan = _plan(True)
    x_est = plan.x_ref[0].copy()
    context = _context(system, plan, x_est)
    mpc = CentroidalMpc(config)
    layout = mpc.pack(plan.horizon_contacts)
    sol = solve(mpc, x_est, plan.horizon_contacts, plan.x_ref)
    x = mpc.next_state(x_est, layout, sol.us[0], 0.005)
    _tick(system, context)
    for k in range(1, 4):
        context.SetTime(0.005 * k)
        _tick(system, context)
        sol = solve(mpc, x, plan.horizon_contacts, plan.x_ref, sol, time_shift_s=0.005)
        x = mpc.next_state(x, layout, sol.us[0], 0.005)
        np.testing.assert_allclose(system.desired_state_output.Eval(context), x, atol=1e-9)
    assert system.mpc_info_output.Eval(context)[1] == 1


def test_simulator_runs_and_outputs_are_finite():
    system = CentroidalMpcSystem(CentroidalMpcConfig(horizon_steps=N), period=0.005)
    plan = _plan(True)
    context = _context(system, plan, plan.x_ref[0])
    simulator = Simulator(system, context)
    simulator.AdvanceTo(0.05)
    x_d = system.desired_state_output.Eval(context)
    assert np.all(np.isfinite(x_d)) and abs(x_d[2] - 0.8) < 0.01
    assert system.mpc_info_output.Eval(context)[4] == 0


def test_nan_estimate_holds_and_counts_failure():
    system = CentroidalMpcSystem(CentroidalMpcConfig(horizon_steps=N), period=0.005)
    plan = _plan(False)
    context = _context(system, plan, np.full(12, np.nan))
    _tick(system, context)
    assert np.all(np.isfinite(system.desired_state_output.Eval(context)))
    np.testing.assert_allclose(system.mpc_wrench_output.Eval(context)[5], 62.4 * 9.81)
    assert system.mpc_info_output.Eval(context)[4] == 1


def test_preview_planner_system():
    config = CentroidalMpcConfig(horizon_steps=N, planner="preview")
    system = CentroidalMpcSystem(config, period=0.005)
    plan = _plan(True)
    x_est = plan.x_ref[0].copy()
    context = _context(system, plan, x_est)
    _tick(system, context)
    planner = PreviewPlanner(
        config.preview,
        dt=0.005,
        mass=config.mass,
        inertia=np.diag(config.inertia_diag),
        knot_dt=config.dt,
        num_knots=N + 1,
    )
    _, out = planner.step(planner.initial_state(x_est), plan.x_ref, plan.horizon_contacts[0])
    np.testing.assert_allclose(system.desired_state_output.Eval(context), out.x_next, atol=1e-12)
    np.testing.assert_allclose(system.mpc_wrench_output.Eval(context), out.w_projected, atol=1e-9)
    assert np.all(system.mpc_lambda_output.Eval(context) >= 0)


def test_ticks_compile_nothing_after_the_warm_up():
    """Every numba kernel the control ticks call was compiled by the constructor's warm-up
    for the very argument types the ticks pass (read-only previous solutions included): a
    kernel compiled at the second tick stalls a robot's controller for half a second."""
    from numba.core.registry import CPUDispatcher

    from mcc_drake.control import box_qp, centroidal_kernels, ddp, ddp_warm_start

    system = CentroidalMpcSystem(CentroidalMpcConfig(horizon_steps=N), period=0.005)
    modules = (ddp, box_qp, centroidal_kernels, ddp_warm_start)
    kernels = {f"{m.__name__}.{name}": f for m in modules for name, f in vars(m).items()
               if isinstance(f, CPUDispatcher)}
    before = {name: len(f.signatures) for name, f in kernels.items()}
    plan = _plan(True)
    context = _context(system, plan, plan.x_ref[0])
    Simulator(system, context).AdvanceTo(0.05)
    after = {name: len(f.signatures) for name, f in kernels.items()}
    assert after == before


def test_late_ticks_skip_every_other_ddp_iteration():
    """schedule_lag over one period: the DDP iterates on every other tick only; a skipped tick
    keeps the previous plan shifted in time (no iteration) and still moves x^d forward from
    the planned state. On time again: every tick iterates."""
    config = CentroidalMpcConfig(horizon_steps=N)
    plain = CentroidalMpcSystem(config, period=0.005)
    late = CentroidalMpcSystem(config, period=0.005, schedule_input=True)
    plan = _plan(True)
    x_est = plan.x_ref[0].copy()
    contexts = [_context(s, plan, x_est) for s in (plain, late)]
    late.schedule_lag_input.FixValue(contexts[1], [0.02])
    iterations, x_prev = [], None
    for k in range(5):
        for system, context in zip((plain, late), contexts, strict=True):
            context.SetTime(0.005 * k)
            _tick(system, context)
        iterations.append(late.mpc_info_output.Eval(contexts[1])[1])
        x_d = late.desired_state_output.Eval(contexts[1])
        assert np.all(np.isfinite(x_d))
        if x_prev is not None and iterations[-1] == 0:
            # a skipped tick: x^d = one period on from the last x^d under the shifted inputs
            assert not np.allclose(x_d, x_prev, atol=1e-12)
        x_prev = x_d.copy()
    assert iterations[0] > 1  # the cold start always solves
    assert iterations[1:] == [0.0, 1.0, 0.0, 1.0]
    assert plain.mpc_info_output.Eval(contexts[0])[1] == 1
    # the plans stay close: shedding every other iteration of a converged plan costs little
    np.testing.assert_allclose(late.desired_state_output.Eval(contexts[1]),
                               plain.desired_state_output.Eval(contexts[0]), atol=1e-3)
    late.schedule_lag_input.FixValue(contexts[1], [0.0])
    for k in range(5, 7):
        contexts[1].SetTime(0.005 * k)
        _tick(late, contexts[1])
        assert late.mpc_info_output.Eval(contexts[1])[1] == 1


def test_system_ticks_are_the_pure_step():
    """The system's update is `mpc_step` on the state decoded from its Context: the same
    ticks run as a plain loop over MpcState give the same outputs and state, late ticks and
    the encode/decode round trip included."""
    from mcc_drake.control.mpc_step import MPC_INFO, encode, initial_state, mpc_step

    config = CentroidalMpcConfig(horizon_steps=N)
    system = CentroidalMpcSystem(config, period=0.005, schedule_input=True)
    plan = _plan(True)
    x_est = plan.x_ref[0].copy()
    x_est[1] = -0.01
    context = _context(system, plan, x_est)
    mpc = CentroidalMpc(config)
    state = initial_state(mpc.N, mpc.n_max)
    iterations = []
    for k, lag in enumerate([0.0, 0.02, 0.02, 0.0]):
        system.schedule_lag_input.FixValue(context, [lag])
        context.SetTime(0.005 * k)
        _tick(system, context)
        state = mpc_step(mpc, state, x_est=x_est, horizon_contacts=plan.horizon_contacts,
                         x_ref=plan.x_ref, t=0.005 * k, period=0.005, late=lag > 0.005)
        np.testing.assert_array_equal(system.desired_state_output.Eval(context), state.x_des)
        np.testing.assert_array_equal(system.mpc_lambda_output.Eval(context), state.lambda0)
        info = system.mpc_info_output.Eval(context)
        assert info[MPC_INFO.index("iterations")] == state.iterations
        iterations.append(state.iterations)
        assert info[MPC_INFO.index("failures")] == 0
        ours = encode(system._layout, state)
        theirs = context.get_discrete_state(0).get_value()
        skip_time = system._layout.index("solve_time_s")
        np.testing.assert_array_equal(np.delete(theirs, skip_time), np.delete(ours, skip_time))
    assert iterations[0] > 1 and iterations[1:] == [0, 1, 1]
