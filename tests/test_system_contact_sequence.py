"""ContactSequence system: FixValue / Eval of the plan, early touch-down in a simulation."""

import numpy as np
import pytest
import yaml
from pydrake.systems.analysis import Simulator

from mcc_drake.control.motion import load_motion, parse_motion, plan_at
from mcc_drake.errors import ConfigError
from mcc_drake.systems.contact_sequence import ContactSequence

# Double support; the left foot unloads at 0.75 s and steps 0.2 m forward over [1.0, 2.0].
STEP_MOTION = """
duration: 4.0
com: {targets: [{time: 0.0, position: [0.0, -0.05, 0.8]}]}
limbs:
  right_foot: {initial_contact: {position: [0.0, -0.1, 0.0], rpy: [3.14159265, 0, 0]}}
  left_foot:
    initial_contact: {position: [0.0, 0.1, 0.0], rpy: [3.14159265, 0, 0]}
    commands:
      - {action: remove, start: 0.75, end: 1.0}
      - {action: add, start: 1.0, end: 2.0,
         contact: {position: [0.2, 0.1, 0.0], rpy: [3.14159265, 0, 0]}}
"""


def _step_motion():
    return parse_motion(yaml.safe_load(STEP_MOTION), "step")


def _plan(system, context, t):
    context.SetTime(t)
    return system.contact_plan_output.Eval(context)


def test_plan_matches_plan_at_at_several_times():
    motion = load_motion("knee_contact")
    system = ContactSequence(motion, horizon=40, horizon_dt=0.05, period=0.005)
    context = system.CreateDefaultContext()
    for t in (0.0, 1.0, 3.05, 4.0, 5.05, 8.0):
        plan = _plan(system, context, t)
        expected = plan_at(motion, t, 40, 0.05)
        assert plan.t == t and len(plan.horizon_contacts) == 40 and plan.x_ref.shape == (41, 12)
        assert [(c.limb, c.weight) for c in plan.contacts] == [
            (c.limb, c.weight) for c in expected.contacts
        ]
        np.testing.assert_allclose(plan.x_ref, expected.x_ref)
        np.testing.assert_allclose(plan.anchor_W, expected.anchor_W)
    assert {c.limb for c in _plan(system, context, 8.0).contacts} == {"right_foot", "left_knee"}


def test_start_time_offsets_the_motion_clock():
    motion = _step_motion()
    system = ContactSequence(motion, horizon=40, horizon_dt=0.05, period=0.005,
                             start_time=2.0)
    context = system.CreateDefaultContext()
    assert _plan(system, context, 1.0).t == 0.0
    assert _plan(system, context, 3.5).t == 1.5
    left = _plan(system, context, 3.5).limb_targets["left_foot"]
    assert not left.in_contact  # swinging at motion time 1.5


def _simulate(forces: dict[str, np.ndarray] | None, t_end: float):
    system = ContactSequence(_step_motion(), horizon=4, horizon_dt=0.05, period=0.005)
    simulator = Simulator(system)
    context = simulator.get_mutable_context()
    if forces is not None:
        system.measured_contact_wrenches_input.FixValue(context, forces)
    simulator.AdvanceTo(t_end)
    return system, context


def _wrench_C(normal_force: float) -> np.ndarray:
    return np.array([0.0, 0.0, 0.0, 0.0, 0.0, -normal_force])  # pressing: f_z < 0 in C


def test_early_touch_down_is_detected_and_kept_in_the_context():
    system, context = _simulate({"left_foot": _wrench_C(80.0)}, 1.9)
    (touchdown,) = system.sequence_state(context).touchdowns
    # The swing ends at 2.0 s: detection from 1.8 s (0.2 s left), at the first 5 ms tick.
    assert touchdown.limb == "left_foot" and abs(touchdown.time - 1.8) < 1e-9
    plan = system.contact_plan_output.Eval(context)
    left = [c for c in plan.contacts if c.limb == "left_foot"][0]
    assert left.weight == pytest.approx(1.0)  # ramped in over [1.8, 1.9]
    assert plan.limb_targets["left_foot"].in_contact


def test_no_touch_down_without_force_or_input():
    for forces in (None, {"left_foot": _wrench_C(30.0)}, {"left_foot": _wrench_C(np.nan)}):
        system, context = _simulate(forces, 1.95)
        assert system.sequence_state(context).touchdowns == ()
        plan = system.contact_plan_output.Eval(context)
        assert "left_foot" not in {c.limb for c in plan.contacts}


def test_bad_settings_fail():
    with pytest.raises(ConfigError, match="horizon_dt"):
        ContactSequence(_step_motion(), horizon=4, horizon_dt=0.0, period=0.005)


def test_late_touch_down_waits_in_the_context_then_starts_on_contact():
    data = yaml.safe_load(STEP_MOTION)
    data["touch_down"] = {"late": "all"}
    system = ContactSequence(parse_motion(data, "late"), horizon=4, horizon_dt=0.05, period=0.005)
    simulator = Simulator(system)
    context = simulator.get_mutable_context()
    system.measured_contact_wrenches_input.FixValue(context, {"left_foot": _wrench_C(0.0)})
    simulator.AdvanceTo(2.3)
    assert system.sequence_state(context).pending == (("left_foot", 1),)
    plan = system.contact_plan_output.Eval(context)
    assert "left_foot" not in {c.limb for c in plan.contacts}
    assert plan.limb_targets["left_foot"].X_WL[2, 3] < -0.002  # approaching along -z
    system.measured_contact_wrenches_input.FixValue(context, {"left_foot": _wrench_C(30.0)})
    simulator.AdvanceTo(2.5)
    (touchdown,) = system.sequence_state(context).touchdowns
    assert system.sequence_state(context).pending == ()
    assert abs(touchdown.time - 2.3) < 1e-9  # the update at 2.3 s read the new force
    plan = system.contact_plan_output.Eval(context)
    left = [c for c in plan.contacts if c.limb == "left_foot"][0]
    assert left.weight == pytest.approx(1.0)
