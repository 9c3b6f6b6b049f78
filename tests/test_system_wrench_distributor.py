"""WrenchDistributorSystem: build, FixValue, Eval against the pure function; warm-start state."""

import dataclasses
from dataclasses import dataclass, field

import numpy as np
from pydrake.common.value import AbstractValue

from mcc_drake.control.contact import ContactConstraint, wrench_about
from mcc_drake.control.distribution import WrenchDistributor, wrench_in_contact_frame
from mcc_drake.control.distribution_state import DISTRIBUTION_INFO, DistributorState, remember
from mcc_drake.control.so3 import rpy_to_matrix
from mcc_drake.systems.wrench_distributor import WrenchDistributorSystem

MG = 62.4 * 9.81
R_X_PI = rpy_to_matrix(np.array([np.pi, 0.0, 0.0]))


@dataclass
class _PlannedContact:  # stand-in for mcc_drake.control.motion.PlannedContact
    limb: str
    constraint: ContactConstraint
    weight: float
    X_WC: np.ndarray
    tactile: bool = False


@dataclass
class _Plan:  # stand-in for ContactPlan: only .contacts is read
    contacts: list = field(default_factory=list)
    t: float = 0.0


def _limb(limb, p, rpy, half_x, half_y, weight=1.0) -> _PlannedContact:
    """Limb frame L (z = outward skin normal); the constraint frame is L Rx(pi)."""
    X_WL = np.eye(4)
    X_WL[:3, :3] = rpy_to_matrix(np.asarray(rpy, dtype=float))
    X_WL[:3, 3] = p
    X_WC = X_WL.copy()
    X_WC[:3, :3] = X_WL[:3, :3] @ R_X_PI
    return _PlannedContact(limb, ContactConstraint.rectangle(limb, X_WC, half_x, half_y, 0.5),
                           weight, X_WL)


def _plan() -> _Plan:
    return _Plan([
        _limb("left_foot", [0, 0.1, 0], [np.pi, 0, 0], 0.1, 0.04),
        _limb("right_foot", [0, -0.1, 0], [np.pi, 0, 0], 0.1, 0.04),
        _limb("right_elbow", [0.1, -0.6, 1.0], [-3 * np.pi / 4, 0, 0], 0.05, 0.03, 0.6),
    ])


X_DES = np.r_[0.05, -0.15, 0.8, np.zeros(9)]
W_DES = np.r_[3.0, -8.0, 1.0, 10.0, -40.0, MG]


def _fixed(system, plan):
    context = system.CreateDefaultContext()
    system.contact_plan_input.FixValue(context, AbstractValue.Make(plan))
    system.desired_wrench_input.FixValue(context, W_DES)
    system.desired_state_input.FixValue(context, X_DES)
    return context


def test_outputs_match_the_pure_function():
    system = WrenchDistributorSystem(period=0.005)
    plan = _plan()
    context = _fixed(system, plan)
    expected = WrenchDistributor().solve([p.constraint for p in plan.contacts], W_DES, X_DES[:3],
                                         weights=[p.weight for p in plan.contacts])
    local = system.desired_contact_wrenches_output.Eval(context)
    world = system.desired_contact_wrenches_world_output.Eval(context)
    assert set(local) == {"left_foot", "right_foot", "right_elbow"}
    for p, w_W in zip(plan.contacts, expected.wrenches_W, strict=True):
        np.testing.assert_allclose(local[p.limb], wrench_in_contact_frame(w_W, X_DES[:3], p.X_WC),
                                   atol=1e-9)
        np.testing.assert_allclose(world[p.limb], wrench_about(w_W, X_DES[:3], p.X_WC[:3, 3]),
                                   atol=1e-9)
        # Limb frame z is the outward skin normal: the normal force on the robot is along -z.
        assert local[p.limb][5] < -40.0
    info = DISTRIBUTION_INFO.unpack(system.distribution_info_output.Eval(context))
    np.testing.assert_allclose(info["wrench_W"], expected.wrench_W, atol=1e-9)
    np.testing.assert_allclose(info["wrench_W"], W_DES, atol=1e-3)
    assert info["success"] == 1.0 and info["no_contact"] == 0.0 and info["failures"] == 0.0


def test_update_stores_the_warm_start():
    system = WrenchDistributorSystem(period=0.005)
    context = _fixed(system, _plan())
    info = system.distribution_info_output.Eval(context)
    state = system.EvalUniquePeriodicDiscreteUpdate(context).get_vector().get_value()
    context.SetDiscreteState(state)
    stored = system.state(context)
    assert stored.lambda_.size == 48 and stored.failures == 0
    # the stored solution is the pure solve's, the warm start of the next tick
    plan = _plan()
    expected = WrenchDistributor().solve([p.constraint for p in plan.contacts], W_DES, X_DES[:3],
                                         weights=[p.weight for p in plan.contacts])
    np.testing.assert_allclose(stored.lambda_, expected.lambda_, atol=1e-9)
    info_warm = system.distribution_info_output.Eval(context)
    np.testing.assert_allclose(info_warm[:6], info[:6], atol=1e-6)


def test_no_contact_gives_empty_wrenches_and_a_flag():
    system = WrenchDistributorSystem(period=0.005)
    context = _fixed(system, _Plan([]))
    assert system.desired_contact_wrenches_output.Eval(context) == {}
    info = DISTRIBUTION_INFO.unpack(system.distribution_info_output.Eval(context))
    np.testing.assert_array_equal(info["wrench_W"], 0.0)
    assert info["no_contact"] == 1.0


def test_remember_keeps_the_last_good_solution_and_counts_failures():
    plan = _plan()
    good = WrenchDistributor().solve([p.constraint for p in plan.contacts], W_DES, X_DES[:3],
                                     weights=[p.weight for p in plan.contacts])
    state = remember(DistributorState(np.zeros(0)), good, max_variables=64)
    assert state.failures == 0 and state.warm_start is not None
    failed = dataclasses.replace(good, lambda_=np.zeros(3), success=False)
    after = remember(state, failed, max_variables=64)
    np.testing.assert_array_equal(after.lambda_, good.lambda_)
    assert after.failures == 1
    too_big = remember(state, dataclasses.replace(good, lambda_=np.ones(65)), max_variables=64)
    np.testing.assert_array_equal(too_big.lambda_, good.lambda_)
