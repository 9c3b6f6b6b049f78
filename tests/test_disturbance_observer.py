"""The external-force estimate (control/disturbance_observer.py) and its LeafSystem: a known
push recovered from synthetic contact wrenches (feet, and a flat sheet whose friction is not
measured), the compensated part, the holds and decays, bad settings."""

from types import SimpleNamespace

import numpy as np
import pytest
from pydrake.common.value import AbstractValue
from pydrake.systems.analysis import Simulator

from mcc_drake.control.disturbance_observer import (
    DisturbanceObserverConfig,
    MeasuredContact,
    compensated_force,
    external_force,
    observable,
)
from mcc_drake.errors import ConfigError
from mcc_drake.systems.disturbance_observer import DisturbanceObserver

MASS = 62.4
G = np.array([0.0, 0.0, -9.81])
COM = np.array([0.1, -0.02, 0.84])
# Frames D: a foot on the floor (z down, out of the sole) and a knee pad on a block (z down).
R_DOWN = np.diag([1.0, -1.0, -1.0])
FOOT_P, KNEE_P = np.array([0.0, -0.096, 0.0]), np.array([0.25, 0.096, 0.35])


def _wrench_D(R, p, f_W, p_apply_W):
    """[moment about p; force] in D of a force f_W applied at p_apply_W."""
    tau_W = np.cross(p_apply_W - p, f_W)
    return np.r_[R.T @ tau_W, R.T @ f_W]


_ZERO3, _ZERO2 = np.zeros(3), np.zeros(2)


def _balanced_forces(push_W, accel=_ZERO3, knee_friction=_ZERO2, knee_at=KNEE_P):
    """Foot and knee forces (W) that hold the robot under push_W at the CoM while it
    accelerates at accel: the knee takes a vertical share and a friction force at knee_at,
    the foot the rest, with the moments about the CoM balanced by the foot's CoP."""
    total = MASS * (accel - G) - push_W
    f_knee = np.r_[knee_friction, 0.4 * total[2]]
    f_foot = total - f_knee
    # Moment balance about the CoM: the foot's force acts at a CoP p on the floor.
    m_knee = np.cross(knee_at - COM, f_knee)
    # (p - c) x f_foot = -m_knee for p = (px, py, 0): solve the two tilt rows.
    fx, fy, fz = f_foot
    r_z = -COM[2]
    # [ry fz - rz fy; rz fx - rx fz] = -m_knee[:2] with r = p - c
    ry = (-m_knee[0] + r_z * fy) / fz
    rx = (r_z * fx + m_knee[1]) / fz
    cop = COM + np.array([rx, ry, r_z])
    yaw = -(np.cross(cop - COM, f_foot) + m_knee)[2]  # the foot's free moment about z
    return f_foot, cop, f_knee, yaw


@pytest.mark.parametrize("push", [[120.0, 0.0, 0.0], [0.0, -40.0, 0.0], [-60.0, 30.0, 20.0]])
def test_push_through_the_com_is_recovered_with_the_knees_friction_unmeasured(push):
    push = np.array(push)
    knee_cop = KNEE_P + [0.01, -0.005, 0.0]  # the pad's load off its frame's origin
    f_foot, cop, f_knee, yaw = _balanced_forces(push, knee_friction=np.array([-70.0, 15.0]),
                                                knee_at=knee_cop)
    foot = _wrench_D(R_DOWN, FOOT_P, f_foot, cop) + np.r_[R_DOWN.T @ [0, 0, yaw], np.zeros(3)]
    knee = _wrench_D(R_DOWN, KNEE_P, f_knee, knee_cop)
    contacts = [MeasuredContact(foot, R_DOWN, FOOT_P, sheet=False),
                MeasuredContact(knee, R_DOWN, KNEE_P, sheet=True)]
    F = external_force(contacts, COM, MASS, np.zeros(3), ridge=0.0)
    np.testing.assert_allclose(F, push, atol=1e-6)
    # The sheet's own tangential reading is never used: garbage there changes nothing.
    knee_garbage = knee.copy()
    knee_garbage[3:5] = [500.0, -300.0]
    knee_garbage[2] = 77.0
    contacts[1] = MeasuredContact(knee_garbage, R_DOWN, KNEE_P, sheet=True)
    np.testing.assert_allclose(external_force(contacts, COM, MASS, np.zeros(3), 0.0), push,
                               atol=1e-6)


def test_acceleration_is_not_taken_for_a_push():
    accel = np.array([0.5, -0.3, 0.2])
    f_foot, cop, f_knee, yaw = _balanced_forces(np.zeros(3), accel=accel)
    foot = _wrench_D(R_DOWN, FOOT_P, f_foot, cop) + np.r_[R_DOWN.T @ [0, 0, yaw], np.zeros(3)]
    knee = _wrench_D(R_DOWN, KNEE_P, f_knee, KNEE_P)
    contacts = [MeasuredContact(foot, R_DOWN, FOOT_P, False),
                MeasuredContact(knee, R_DOWN, KNEE_P, True)]
    np.testing.assert_allclose(external_force(contacts, COM, MASS, accel, 0.0), 0.0, atol=1e-6)
    # Taken as static, the same contact forces say m a was pushed.
    np.testing.assert_allclose(external_force(contacts, COM, MASS, np.zeros(3), 0.0),
                               -MASS * accel, atol=1e-6)


def test_feet_only_is_the_force_balance():
    f = MASS * -G - np.array([30.0, 0.0, 0.0])
    foot = _wrench_D(R_DOWN, FOOT_P, f, FOOT_P)
    F = external_force([MeasuredContact(foot, R_DOWN, FOOT_P, False)], COM, MASS, np.zeros(3))
    np.testing.assert_allclose(F, [30.0, 0.0, 0.0], atol=1e-9)


def test_compensated_force_dead_band_clip_and_axes():
    c = DisturbanceObserverConfig(dead_band=20.0, max_force=100.0, axes=[1.0, 1.0, 0.0])
    np.testing.assert_allclose(compensated_force(np.array([15.0, -50.0, 80.0]), c),
                               [0.0, -30.0, 0.0])
    np.testing.assert_allclose(compensated_force(np.array([400.0, -400.0, 0.0]), c),
                               [100.0, -100.0, 0.0])


@pytest.mark.parametrize("kwargs, name", [
    ({"time_constant": 0.0}, "time_constant"), ({"dead_band": -1.0}, "dead_band"),
    ({"axes": [1.0, 1.5, 0.0]}, "axes"), ({"axes": [1.0, 1.0]}, "axes"),
    ({"invalid_decay_time": float("nan")}, "invalid_decay_time")])
def test_bad_settings_name_the_field(kwargs, name):
    with pytest.raises(ConfigError, match=name):
        DisturbanceObserverConfig(**kwargs)


# ---- the LeafSystem ----------------------------------------------------------------------
def _plan(weights: dict[str, float]):
    targets = {"right_foot": SimpleNamespace(X_WL=_X(FOOT_P)),
               "left_knee": SimpleNamespace(X_WL=_X(KNEE_P))}
    return SimpleNamespace(contacts=[SimpleNamespace(limb=k, weight=w)
                                     for k, w in weights.items()], limb_targets=targets)


def _X(p):
    X = np.eye(4)
    X[:3, :3], X[:3, 3] = R_DOWN, p
    return X


ON = DisturbanceObserverConfig(enabled=True)


def _observer(push, config=ON, weights=None):
    system = DisturbanceObserver(["right_foot"], ["left_knee"], mass=MASS, period=0.005,
                                 config=config)
    sim = Simulator(system)
    ctx = sim.get_mutable_context()
    f_foot, cop, f_knee, yaw = _balanced_forces(np.asarray(push), knee_friction=np.array(
        [-50.0, 0.0]))
    foot = _wrench_D(R_DOWN, FOOT_P, f_foot, cop) + np.r_[R_DOWN.T @ [0, 0, yaw], np.zeros(3)]
    system.measured_wrench_inputs["right_foot"].FixValue(ctx, foot)
    system.measured_wrench_inputs["left_knee"].FixValue(ctx, _wrench_D(R_DOWN, KNEE_P, f_knee,
                                                                       KNEE_P))
    system.contact_plan_input.FixValue(ctx, AbstractValue.Make(
        _plan(weights or {"right_foot": 1.0, "left_knee": 1.0})))
    system.centroidal_state_input.FixValue(ctx, np.r_[COM, np.zeros(9)])
    return system, sim, ctx


def test_system_converges_to_the_push_and_compensates_past_the_dead_band():
    system, sim, ctx = _observer([120.0, -30.0, 0.0])
    sim.AdvanceTo(0.3)  # 10 time constants
    np.testing.assert_allclose(system.estimate_output.Eval(ctx), [120.0, -30.0, 0.0],
                               atol=0.5)
    np.testing.assert_allclose(system.external_force_output.Eval(ctx), [100.0, -10.0, 0.0],
                               atol=0.5)
    disabled, sim2, ctx2 = _observer([120.0, 0.0, 0.0], DisturbanceObserverConfig(
        enabled=False))
    sim2.AdvanceTo(0.3)
    np.testing.assert_array_equal(disabled.external_force_output.Eval(ctx2), 0.0)


def test_system_holds_while_a_contact_ramps_and_decays_on_a_saturated_sheet():
    system, sim, ctx = _observer([100.0, 0.0, 0.0], weights={"right_foot": 1.0,
                                                             "left_knee": 0.5})
    sim.AdvanceTo(0.3)
    np.testing.assert_array_equal(system.estimate_output.Eval(ctx), 0.0)  # held at its start
    system, sim, ctx = _observer([100.0, 0.0, 0.0])
    sim.AdvanceTo(0.3)
    before = system.estimate_output.Eval(ctx)[0]
    system.saturation_inputs["left_knee"].FixValue(ctx, np.r_[0, 0, 0, 0, 0, -1.0])
    sim.AdvanceTo(0.3 + 0.5)  # one decay time constant
    after = system.estimate_output.Eval(ctx)[0]
    assert before > 95.0 and 0.3 * before < after < 0.45 * before
    system.saturation_inputs["left_knee"].FixValue(ctx, np.zeros(6))
    system.trust_inputs["left_knee"].FixValue(ctx, [0.5])  # a degraded sheet: the same
    sim.AdvanceTo(0.3 + 1.0)
    assert system.estimate_output.Eval(ctx)[0] < 0.7 * after


def test_two_loaded_sheets_make_no_estimate():
    """A push and two sheets' frictions (7 unknowns, 6 equations) cannot be told apart."""
    sheet = MeasuredContact(np.r_[0, 0, 0, 0, 0, -300.0], R_DOWN, KNEE_P, True)
    assert observable([sheet]) and not observable([sheet, sheet])
    system = DisturbanceObserver([], ["left_thigh", "right_thigh"], mass=MASS, period=0.005,
                                 config=ON)
    sim = Simulator(system)
    ctx = sim.get_mutable_context()
    plan = SimpleNamespace(contacts=[], limb_targets={
        "left_thigh": SimpleNamespace(X_WL=_X(KNEE_P)),
        "right_thigh": SimpleNamespace(X_WL=_X(KNEE_P - [0.0, 0.2, 0.0]))})
    system.contact_plan_input.FixValue(ctx, AbstractValue.Make(plan))
    system.centroidal_state_input.FixValue(ctx, np.r_[COM, np.zeros(9)])
    # One loaded sheet, carrying the weight off the CoM's vertical: observable, and its
    # moment about the CoM needs a friction, hence a horizontal "push" (no vertical residual).
    weight = np.r_[0, 0, 0, 0, 0, -MASS * 9.81]
    system.measured_wrench_inputs["left_thigh"].FixValue(ctx, weight)
    system.measured_wrench_inputs["right_thigh"].FixValue(ctx, np.zeros(6))
    sim.AdvanceTo(0.3)
    one = system.estimate_output.Eval(ctx)
    assert np.linalg.norm(one[:2]) > 100.0 and abs(one[2]) < 1.0
    # Both loaded: no estimate; the last one decays (one time constant in 0.5 s).
    half = weight / 2
    system.measured_wrench_inputs["left_thigh"].FixValue(ctx, half)
    system.measured_wrench_inputs["right_thigh"].FixValue(ctx, half)
    sim.AdvanceTo(0.8)
    ratio = np.linalg.norm(system.estimate_output.Eval(ctx)) / np.linalg.norm(one)
    assert 0.3 < ratio < 0.45


def test_controller_has_the_observer_only_where_every_contact_is_measured():
    from mcc_drake.diagrams.controller import MakeControllerDiagram
    from mcc_drake.scenario import load_scenario

    with_sheets = MakeControllerDiagram(load_scenario("knee-contact", []))
    assert with_sheets.HasOutputPort("external_force")
    # No tactile data: the knee's load is seen by nothing, it would be taken for a push.
    no_tactile = MakeControllerDiagram(load_scenario("knee-contact",
                                                     ["controller.use_tactile=false"]))
    assert not no_tactile.HasOutputPort("external_force")
    off = MakeControllerDiagram(load_scenario("knee-contact",
                                              ["controller.disturbance.enabled=false"]))
    assert not off.HasOutputPort("external_force")


def test_a_sheet_that_misreads_its_load_makes_no_estimate():
    """The knee sheet reading 100 N less than the knee carries (partial coverage): the
    vertical balance is off by 100 N > max_vertical_residual, so the horizontal solution,
    which rests on that reading, is not used."""
    system, sim, ctx = _observer([120.0, 0.0, 0.0])
    f_foot, cop, f_knee, yaw = _balanced_forces(np.array([120.0, 0.0, 0.0]))
    short = _wrench_D(R_DOWN, KNEE_P, f_knee - [0.0, 0.0, 100.0], KNEE_P)
    system.measured_wrench_inputs["left_knee"].FixValue(ctx, short)
    sim.AdvanceTo(0.3)
    np.testing.assert_array_equal(system.estimate_output.Eval(ctx), 0.0)
    np.testing.assert_array_equal(system.external_force_output.Eval(ctx), 0.0)


@pytest.mark.parametrize("with_sheet", [False, True])
def test_the_compiled_solution_equals_the_numpy_one(with_sheet):
    from mcc_drake.control.disturbance_observer import external_force_kernel

    rng = np.random.default_rng(3)
    for _ in range(20):
        contacts = []
        for sheet in ([False, True] if with_sheet else [False, False]):
            R = np.linalg.qr(rng.normal(size=(3, 3)))[0]
            w = rng.normal(scale=[5, 5, 2, 30, 30, 300])
            contacts.append(MeasuredContact(w, R, rng.normal(scale=0.3, size=3), sheet))
        com, accel = rng.normal(size=3), rng.normal(scale=0.5, size=3)
        out = np.zeros(3)
        external_force_kernel(np.array([k.wrench_D for k in contacts]),
                              np.array([k.R_WD for k in contacts]),
                              np.array([k.p_WD for k in contacts]),
                              np.array([k.sheet for k in contacts]), com, MASS, accel, 1e-3,
                              out)
        np.testing.assert_allclose(out, external_force(contacts, com, MASS, accel, 1e-3),
                                   rtol=1e-7, atol=1e-6)
