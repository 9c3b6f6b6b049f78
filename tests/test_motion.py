"""Motion files and the contact plan (METHOD.md §9, docs/INTERFACES.md "The contact plan")."""

import copy
import time

import numpy as np
import pytest
import yaml

from mcc_drake.control.contact_plan import ContactPlan, SequenceState
from mcc_drake.control.motion import load_motion, parse_motion, plan_at
from mcc_drake.control.touch_down import contact_normal_force, detect_touch_down
from mcc_drake.errors import ConfigError

SOLE = [np.pi, 0.0, 0.0]  # rpy of a sole contact frame on the floor (z out of the sole, down)


def _step_motion() -> dict:
    """Double support, the left foot steps 0.2 m forward over [1.0, 2.0] after unloading."""
    return {
        "duration": 4.0,
        "com": {
            "targets": [
                {"time": 0.0, "position": [0.0, 0.0, 0.8]},
                {"time": 0.5, "position": [0.0, -0.08, 0.8], "rpy": [0.0, 0.0, 0.1]},
            ]
        },
        "limbs": {
            "right_foot": {"initial_contact": {"position": [0.0, -0.1, 0.0], "rpy": SOLE}},
            "left_foot": {
                "initial_contact": {"position": [0.0, 0.1, 0.0], "rpy": SOLE},
                "commands": [
                    {"action": "remove", "start": 0.75, "end": 1.0},
                    {
                        "action": "add",
                        "start": 1.0,
                        "end": 2.0,
                        "contact": {"position": [0.2, 0.1, 0.0], "rpy": SOLE},
                    },
                ],
            },
        },
    }


@pytest.mark.parametrize("name, initial", [
    ("knee_contact", {"left_foot", "right_foot"}),
    ("elbow_wall_walk", {"left_foot", "right_foot"}),
    ("sitting", {"left_thigh", "right_thigh"}),  # thighs only: the feet hang free
])
def test_scenario_files_load(name, initial):
    motion = load_motion(name)
    plan = plan_at(motion, 0.0, 40, 0.05)
    assert {c.limb for c in plan.contacts} == initial
    for t in np.arange(0.0, motion.spec.duration, 0.05):
        plan = plan_at(motion, float(t), 40, 0.05)
        assert plan.contacts and all(0.0 <= c.weight <= 1.0 for c in plan.contacts)
        assert np.all(np.isfinite(plan.x_ref)) and np.all(np.isfinite(plan.anchor_W))


def test_knee_scene_values_match_the_knee_contact():
    motion = load_motion("knee_contact")
    top = np.array(motion.spec.scene["knee_block_top_center"])
    knee = plan_at(motion, 6.0, 1, 0.05).limb_targets["left_knee"]
    assert knee.in_contact
    np.testing.assert_allclose(knee.X_WL[:3, 3], top)
    np.testing.assert_allclose(knee.X_WL[:3, 2], [0.0, 0.0, -1.0], atol=1e-8)  # into the block


def _error(data: dict, tmp_path) -> str:
    path = tmp_path / "bad_motion.yaml"
    path.write_text(yaml.safe_dump(data))
    with pytest.raises(ConfigError) as info:
        load_motion(path)
    message = str(info.value)
    assert "bad_motion.yaml" in message
    return message


def _with(change) -> dict:
    data = copy.deepcopy(_step_motion())
    change(data)
    return data


def _left(data):
    return data["limbs"]["left_foot"]["commands"]


@pytest.mark.parametrize(
    "change, key, problem",
    [
        (lambda d: d["limbs"].update(tail={}), "limbs.tail", "unknown limb"),
        (lambda d: _left(d)[1].update(start=0.9), "limbs.left_foot.commands[1].start", "overlaps"),
        (lambda d: _left(d)[1].update(end=0.5), "limbs.left_foot.commands[1].end", "out of order"),
        (lambda d: d["com"]["targets"][1].update(time=0.0), "com.targets[1].time", "out of order"),
        (
            lambda d: _left(d)[1]["contact"].update(vertices=[]),
            "limbs.left_foot.commands[1].contact.vertices",
            "at least one vertex",
        ),
        (lambda d: _left(d)[0].update(start="soon"), "limbs.left_foot.commands[0].start",
         "='soon': not a number"),
        (lambda d: d.update(duration=[1.0]), "duration", "=[1.0]: not a number"),
        (lambda d: d.update(duration=float("nan")), "duration", "not a finite number"),
        (lambda d: d["touch_down"].update(enabled="yes") if "touch_down" in d
         else d.update(touch_down={"enabled": "yes"}), "touch_down.enabled", "not true or false"),
        (lambda d: d.update(limbs=[]), "limbs", "not a mapping"),
        (lambda d: _left(d)[0].update(speed=1.0), "limbs.left_foot.commands[0]", "unknown key"),
        (lambda d: _left(d)[1].pop("contact"), "limbs.left_foot.commands[1].contact", "needs a"),
        (lambda d: _left(d)[0].update(action="jump"), "commands[0].action", "unknown action"),
        (lambda d: _left(d).reverse(), "limbs.left_foot.commands[1].start", "overlaps"),
        (lambda d: _left(d).pop(0), "limbs.left_foot.commands[0]", "remove it first"),
        (lambda d: d["com"].pop("targets"), "com.targets", "missing required key"),
        (
            lambda d: _left(d)[1]["contact"].update(position=[0.2, 0.1]),
            "commands[1].contact.position",
            "expected 3 numbers",
        ),
    ],
)
def test_validation_errors_name_file_key_and_problem(tmp_path, change, key, problem):
    message = _error(_with(change), tmp_path)
    assert key in message and problem in message, message


def test_contact_weights_ramp_continuously():
    motion = parse_motion(_step_motion())
    times = np.arange(0.0, 3.0, 0.001)
    weights = []
    for t in times:
        plan = plan_at(motion, float(t), 1, 0.05)
        weights.append(next((c.weight for c in plan.contacts if c.limb == "left_foot"), 0.0))
    weights = np.array(weights)
    assert np.max(np.abs(np.diff(weights))) <= 0.001 / 0.1 + 1e-9  # ramp 0.1 s, no jumps
    np.testing.assert_allclose(weights[times < 0.75], 1.0)
    np.testing.assert_allclose(weights[(times > 0.851) & (times < 2.0)], 0.0)
    np.testing.assert_allclose(weights[times > 2.101], 1.0)
    assert abs(weights[np.searchsorted(times, 2.05)] - 0.5) < 0.02


def test_horizon_contacts_change_at_the_right_knots():
    motion = parse_motion(_step_motion())
    plan = plan_at(motion, 0.5, 8, 0.125)  # knots at 0.5, 0.625, ..., 1.375
    names = [{c.name for c in knot} for knot in plan.horizon_contacts]
    # The left foot is in the plan until its unloading ramp ends at 0.85 s.
    assert names[:3] == [{"left_foot", "right_foot"}] * 3
    assert names[3:] == [{"right_foot"}] * 5
    plan = plan_at(motion, 1.75, 4, 0.125)  # knots 1.75, 1.875, 2.0, 2.125: touch-down at 2.0
    assert [len(knot) for knot in plan.horizon_contacts] == [1, 1, 2, 2]
    # The re-placed foot's polygon is at the new pose.
    left = [c for c in plan.horizon_contacts[-1] if c.name == "left_foot"][0]
    np.testing.assert_allclose(left.vertices_W.mean(0), [0.2, 0.1, 0.0], atol=1e-12)
    np.testing.assert_allclose(left.R_WC[:, 2], [0.0, 0.0, 1.0], atol=1e-8)  # into the robot


def test_x_ref_is_piecewise_constant():
    motion = parse_motion(_step_motion())
    plan = plan_at(motion, 0.25, 4, 0.125)  # knots 0.25, 0.375, 0.5, 0.625, 0.75
    assert plan.x_ref.shape == (5, 12)
    np.testing.assert_allclose(plan.x_ref[:2, :3], [[0.0, 0.0, 0.8]] * 2)
    np.testing.assert_allclose(plan.x_ref[2:, :3], [[0.0, -0.08, 0.8]] * 3)
    np.testing.assert_allclose(plan.x_ref[2:, 5], 0.1)
    assert np.all(plan.x_ref[:, 6:] == 0.0)


def test_com_relative_to_feet():
    data = _step_motion()
    targets = [{"time": t, "position": [0.0, 0.0, 0.8]} for t in (0.0, 1.5)]
    data["com"] = {"relative_to_feet": True, "targets": targets}
    plan = plan_at(parse_motion(data), 0.0, 40, 0.05)
    np.testing.assert_allclose(plan.x_ref[0, :3], [0.0, 0.0, 0.8], atol=1e-12)
    # At 1.5 s the left foot is swinging to x = 0.2: the feet average is planned at x = 0.1.
    np.testing.assert_allclose(plan.x_ref[-1, :3], [0.1, 0.0, 0.8], atol=1e-12)


def test_limb_targets_swing_then_hold():
    motion = parse_motion(_step_motion())
    target = plan_at(motion, 0.8, 1, 0.05).limb_targets["left_foot"]
    assert target.in_contact  # still unloading
    np.testing.assert_allclose(target.X_WL[:3, 3], [0.0, 0.1, 0.0])
    target = plan_at(motion, 1.5, 1, 0.05).limb_targets["left_foot"]
    assert not target.in_contact
    assert target.X_WL[2, 3] > 0.1 and target.V_WL[3] > 0.0  # mid-swing, moving forward
    target = plan_at(motion, 2.5, 1, 0.05).limb_targets["left_foot"]
    assert target.in_contact and np.all(target.V_WL == 0.0)
    np.testing.assert_allclose(target.X_WL[:3, 3], [0.2, 0.1, 0.0])


def test_anchor_is_the_planned_force_weighted_contact_point():
    motion = parse_motion(_step_motion())
    # CoM ref over the right foot (y = -0.08 of -0.1 .. 0.1): most of the load on the right.
    anchor = plan_at(motion, 0.6, 1, 0.05).anchor_W
    assert -0.1 < anchor[1] < -0.05 and abs(anchor[2]) < 1e-12
    np.testing.assert_allclose(plan_at(motion, 1.5, 1, 0.05).anchor_W, [0.0, -0.1, 0.0])


def test_early_touch_down_starts_the_contact_at_detection():
    motion = parse_motion(_step_motion())
    state = SequenceState()
    assert detect_touch_down(motion, state, 1.7, {"left_foot": 500.0}) is state  # too early
    assert detect_touch_down(motion, state, 1.9, {"left_foot": 20.0}) is state  # too light
    state = detect_touch_down(motion, state, 1.9, {"left_foot": 80.0})
    assert len(state.touchdowns) == 1 and state.touchdowns[0].time == 1.9
    plan = plan_at(motion, 1.95, 3, 0.05, state)
    left = [c for c in plan.contacts if c.limb == "left_foot"][0]
    assert abs(left.weight - 0.5) < 1e-9
    assert all(len(knot) == 2 for knot in plan.horizon_contacts)
    held = plan.limb_targets["left_foot"]
    assert held.in_contact and np.all(held.V_WL == 0.0)
    np.testing.assert_allclose(held.X_WL, np.array(state.touchdowns[0].X_WL))
    assert np.linalg.norm(held.X_WL[:3, 3] - [0.2, 0.1, 0.0]) <= 0.05
    # A detection is never repeated.
    assert detect_touch_down(motion, state, 1.95, {"left_foot": 80.0}) is state


def _late_motion(late: str = "all") -> dict:
    data = _step_motion()
    data["touch_down"] = {"late": late, "late_normal_force": 20.0, "approach_speed": 0.02,
                          "max_approach": 0.05}
    return data


def test_late_touch_down_waits_then_starts_the_contact_where_it_touches():
    motion = parse_motion(_late_motion())
    state = SequenceState()
    # No reading at the swing end: the contact waits (no weight, no planned force).
    state = detect_touch_down(motion, state, 2.0, {"left_foot": 5.0})
    assert state.pending == (("left_foot", 1),) and state.touchdowns == ()
    plan = plan_at(motion, 2.5, 3, 0.05, state)
    assert "left_foot" not in {c.limb for c in plan.contacts}
    assert all(len(knot) == 1 for knot in plan.horizon_contacts)  # right foot only
    target = plan.limb_targets["left_foot"]
    assert not target.in_contact
    # ... and the sole keeps going down its normal (z of the sole frame is -z of W)
    z_2 = plan_at(motion, 2.0, 3, 0.05, state).limb_targets["left_foot"].X_WL[2, 3]
    z_25 = target.X_WL[2, 3]
    z_end = plan_at(motion, 9.0, 3, 0.05, state).limb_targets["left_foot"].X_WL[2, 3]
    assert z_2 == pytest.approx(0.0, abs=1e-9) and -0.02 < z_25 < -0.002
    assert z_end == pytest.approx(-0.05, abs=1e-9)  # at most max_approach
    assert detect_touch_down(motion, state, 2.3, {"left_foot": 10.0}) is state  # still light
    # It touches at 2.5 s: the contact starts there, at the approach pose, weight ramping.
    state = detect_touch_down(motion, state, 2.5, {"left_foot": 30.0})
    assert state.pending == () and len(state.touchdowns) == 1
    (td,) = state.touchdowns
    assert td.time == 2.5 and np.array(td.X_WL)[2, 3] == pytest.approx(z_25)
    plan = plan_at(motion, 2.55, 3, 0.05, state)
    left = [c for c in plan.contacts if c.limb == "left_foot"][0]
    assert left.weight == pytest.approx(0.5)
    assert plan.limb_targets["left_foot"].in_contact
    np.testing.assert_allclose(left.constraint.vertices_W[:, 2], z_25)


def test_late_touch_down_on_time_keeps_the_nominal_plan():
    motion = parse_motion(_late_motion())
    state = detect_touch_down(motion, SequenceState(), 2.0, {"left_foot": 40.0})
    assert state.pending == () and state.touchdowns[0].time == 2.0
    for t in (2.02, 2.5):
        got, nominal = plan_at(motion, t, 3, 0.05, state), plan_at(motion, t, 3, 0.05)
        assert [(c.limb, c.weight) for c in got.contacts] == [
            (c.limb, c.weight) for c in nominal.contacts]
        np.testing.assert_allclose(got.limb_targets["left_foot"].X_WL,
                                   nominal.limb_targets["left_foot"].X_WL)
    # decided once: a later dip of the force does not make it wait
    assert detect_touch_down(motion, state, 2.1, {"left_foot": 0.0}) is state


def test_late_touch_down_needs_a_measurement_and_the_option():
    state = SequenceState()
    # without a reading of that limb (no sensor, NaN filtered out) the nominal timing holds
    assert detect_touch_down(parse_motion(_late_motion()), state, 2.0, {}) is state
    # off by default, and "tactile" only concerns contacts marked tactile
    for late in ("none", "tactile"):
        motion = parse_motion(_late_motion(late))
        assert detect_touch_down(motion, state, 2.0, {"left_foot": 0.0}) is state


@pytest.mark.parametrize("field, value, message", [
    ("late", "sometimes", "allowed values are none, tactile, all"),
    ("approach_speed", 0.0, "approach_speed: must be > 0"),
    ("max_approach", -0.1, "max_approach: must be > 0"),
])
def test_bad_touch_down_settings_fail(field, value, message):
    data = _late_motion()
    data["touch_down"][field] = value
    with pytest.raises(ConfigError, match=message):
        parse_motion(data)


def test_normal_force_sign():
    X_WL = np.eye(4)
    X_WL[:3, :3] = np.diag([1.0, -1.0, -1.0])  # sole: z_L down
    assert contact_normal_force(np.array([0, 0, 0, 0, 0, 300.0]), X_WL) == 300.0


def test_plan_at_cost(capsys):
    """Benchmark (reported, not asserted): plan_at for N = 40 at every 5 ms tick."""
    motion = load_motion("elbow_wall_walk")
    times = np.arange(0.0, motion.spec.duration, 0.005)
    start = time.perf_counter()
    for t in times:
        plan = plan_at(motion, float(t), 40, 0.05)
    cost = (time.perf_counter() - start) / len(times)
    assert isinstance(plan, ContactPlan)
    with capsys.disabled():
        print(f"\nplan_at(N=40): {cost * 1e6:.0f} us per call over {len(times)} ticks")


def test_memoized_horizons_equal_the_timeline_segments():
    motion = load_motion("knee_contact")
    tl = motion.timeline(None)
    previous = None
    for t in np.arange(0.0, 9.0, 0.005):
        plan = plan_at(motion, float(t), 40, 0.05)
        knots = t + 0.05 * np.arange(40)
        segments = np.searchsorted(tl.events, knots, side="right")
        for knot, s in zip(plan.horizon_contacts, segments, strict=True):
            assert knot == list(tl.segment_constraints[s])
        if previous is not None and previous[1].tobytes() == segments.tobytes():
            assert plan.horizon_contacts is previous[0]  # shared, not rebuilt, between events
        previous = (plan.horizon_contacts, segments)


def test_only_a_contact_being_made_is_ramping_in():
    """PlannedContact.ramping_in (the IK blends the limb's task weights with it): during the
    re-added foot's ramp up only, not for initial contacts nor while a contact is removed."""
    motion = parse_motion(_step_motion())
    for t, expected in ((0.5, False), (0.8, False), (2.0, True), (2.05, True), (2.11, False)):
        plan = plan_at(motion, t, 1, 0.05)
        flags = {c.limb: c.ramping_in for c in plan.contacts}
        assert flags.get("left_foot", False) is expected, t
        assert flags["right_foot"] is False


def test_plan_memo_gives_the_plan_of_a_fresh_computation():
    """plan_at's memo of the contacts and anchor per segment and weights: the same values as
    without the memo at every tick of the knee motion, and the same contact list on the ticks
    between the weight ramps."""
    motion = load_motion("knee_contact")
    timeline = motion.timeline(None)
    times = np.arange(0.0, 8.0, 0.005)
    plans = [plan_at(motion, float(t), 4, 0.05) for t in times]  # through the memo
    shared = sum(a.contacts is b.contacts for a, b in zip(plans[:-1], plans[1:], strict=True))
    assert shared > 1000  # most of the 1600 ticks are outside the ramps
    for t, plan in zip(times, plans, strict=True):
        timeline.plan_memo.clear()
        fresh = plan_at(motion, float(t), 4, 0.05)
        assert [(c.limb, c.weight, c.ramping_in, c.tactile) for c in plan.contacts] == [
            (c.limb, c.weight, c.ramping_in, c.tactile) for c in fresh.contacts]
        for c, f in zip(plan.contacts, fresh.contacts, strict=True):
            assert c.constraint is f.constraint and c.X_WC is f.X_WC
        np.testing.assert_array_equal(plan.anchor_W, fresh.anchor_W)
