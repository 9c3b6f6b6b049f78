"""DampingController system: FixValue inputs, advance discrete updates, check the offsets."""

from types import SimpleNamespace

import numpy as np
import pytest
from pydrake.common.value import AbstractValue
from pydrake.systems.analysis import Simulator

from mcc_drake.control import damping as D
from mcc_drake.errors import ConfigError
from mcc_drake.systems.damping_controller import DampingController

LIMBS = ["left_foot", "right_elbow"]


def make_plan(in_contact: dict[str, float], X_WL=None):
    X = np.eye(4) if X_WL is None else X_WL
    targets = {
        limb: SimpleNamespace(X_WL=X, V_WL=np.zeros(6), A_WL=np.zeros(6), in_contact=w > 0)
        for limb, w in in_contact.items()
    }
    contacts = [SimpleNamespace(limb=limb, weight=w) for limb, w in in_contact.items() if w > 0]
    return SimpleNamespace(t=0.0, contacts=contacts, limb_targets=targets)


def setup(config=None, plan=None, w_des=None, w_meas=None):
    system = DampingController(LIMBS, config, period=0.005)
    sim = Simulator(system)
    ctx = sim.get_mutable_context()
    plan = plan or make_plan({limb: 1.0 for limb in LIMBS})
    system.contact_plan_input.FixValue(ctx, AbstractValue.Make(plan))
    system.desired_wrenches_input.FixValue(ctx, AbstractValue.Make(w_des or {}))
    for limb, w in (w_meas or {}).items():
        system.measured_wrench_inputs[limb].FixValue(ctx, w)
    return system, sim, ctx


def offsets(system, ctx):
    return system.compliance_offsets_output.Eval(ctx).reshape(len(LIMBS), 6)


def test_ports_and_zero_drift_without_error():
    w = np.r_[0, 0, 0, 0, 0, 300.0]
    system, sim, ctx = setup(w_des={"left_foot": w}, w_meas={"left_foot": w})
    sim.AdvanceTo(1.0)
    np.testing.assert_allclose(offsets(system, ctx), 0.0, atol=1e-12)
    poses = system.compliance_poses_output.Eval(ctx)
    assert set(poses) == set(LIMBS)
    np.testing.assert_allclose(poses["left_foot"], np.eye(4), atol=1e-12)


def test_offset_converges_to_kf_error_over_ks_on_spring_axes():
    """Elbow contact gains: moment x, y integrate, normal force integrates; the spring axes
    (m_z, f_x, f_y) have K_f = 0 and stay at zero; in non-contact with full K_f we check the
    K_f e / K_s rest point."""
    gains = D.LimbDampingGains(
        contact=D.DampingGains(
            kd_linear=[300, 300, 300],
            kd_angular=[40, 40, 40],
            ks_linear=[2250, 2250, 2250],
            ks_angular=[400, 400, 400],
            kf_linear=[1, 1, 1],
            kf_angular=[1, 1, 1],
        ),
    )
    cfg = D.DampingConfig(D.DampingGainTable(foot=gains), wrench_filter_time_constant=0.0)
    err = np.array([4.0, -8.0, 2.0, 45.0, -22.5, 90.0])
    system, sim, ctx = setup(cfg, w_des={"left_foot": np.zeros(6)}, w_meas={"left_foot": err})
    sim.AdvanceTo(2.0)
    expected = err / np.array([400, 400, 400, 2250, 2250, 2250])
    np.testing.assert_allclose(offsets(system, ctx)[0], expected, rtol=1e-5)
    X = system.compliance_poses_output.Eval(ctx)["left_foot"]
    np.testing.assert_allclose(X[:3, 3], expected[3:], rtol=1e-5)


def test_flat_sheet_axes_ignore_error_and_unconnected_port_disables_feedback():
    err = np.array([5.0, -5.0, 5.0, 20.0, 20.0, -30.0])
    system, sim, ctx = setup(w_des={"right_elbow": np.zeros(6)}, w_meas={"right_elbow": err})
    sim.AdvanceTo(0.5)
    dr = offsets(system, ctx)
    np.testing.assert_allclose(dr[1, [3, 4]], 0.0, atol=1e-15)
    assert abs(dr[1, 2]) < 1e-9
    assert dr[1, 5] < 0.0 and dr[1, 0] > 0.0  # yields along the excess wrench
    np.testing.assert_array_equal(dr[0], 0.0)  # left_foot: measured port left unconnected


def _switch_run(ramp_time):
    """Offset z of the left foot over 1 s across a contact -> non-contact switch at 0.5 s."""
    cfg = D.DampingConfig(gain_ramp_time=ramp_time)
    err = np.r_[0, 0, 0, 0, 0, 50.0]
    system, sim, ctx = setup(
        cfg,
        plan=make_plan({"left_foot": 1.0, "right_elbow": 0.0}),
        w_des={"left_foot": np.zeros(6)},
        w_meas={"left_foot": err},
    )
    zs = []
    for k in range(1, 201):
        if k == 100:
            plan = make_plan({"left_foot": 0.0, "right_elbow": 0.0})
            system.contact_plan_input.FixValue(ctx, AbstractValue.Make(plan))
        sim.AdvanceTo(k * 0.005)
        zs.append(offsets(system, ctx)[0, 5])
    return np.array(zs)


def test_phase_switch_is_smooth():
    zs = _switch_run(0.1)
    rate_in_contact = 0.005 * 50.0 / 1e4  # K_f e / K_d per tick
    assert zs[98] == pytest.approx(99 * rate_in_contact, rel=0.05)
    assert np.max(np.abs(np.diff(zs))) < 5 * rate_in_contact  # the offset never jumps
    # Its rate changes gradually too (the abrupt switch has a 1-tick kink 10x larger).
    assert np.max(np.abs(np.diff(zs, 2))) < 2e-5
    assert np.max(np.abs(np.diff(_switch_run(0.005), 2))) > 1e-4
    assert abs(zs[-1]) < 0.05 * zs.max()  # springs pull it back to zero


def test_nan_measurement_is_ignored():
    w = np.full(6, np.nan)
    system, sim, ctx = setup(w_des={"left_foot": np.zeros(6)}, w_meas={"left_foot": w})
    sim.AdvanceTo(0.1)
    assert np.all(np.isfinite(offsets(system, ctx)))


def test_pose_offset_in_the_desired_frame():
    X_WL = np.eye(4)
    X_WL[:3, :3] = np.diag([1.0, -1.0, -1.0])  # a limb frame with z pointing down
    X_WL[:3, 3] = [0.3, 0.1, 0.0]
    cfg = D.DampingConfig(wrench_filter_time_constant=0.0)
    system, sim, ctx = setup(
        cfg,
        plan=make_plan({"left_foot": 1.0, "right_elbow": 1.0}, X_WL),
        w_des={"left_foot": np.zeros(6)},
        w_meas={"left_foot": np.r_[0, 0, 0, 0, 0, -100.0]},
    )
    sim.AdvanceTo(0.1)
    dr = offsets(system, ctx)[0]
    X = system.compliance_poses_output.Eval(ctx)["left_foot"]
    # The force along -z_L (world +z) moves the foot up in world.
    assert X[2, 3] > 0.0 and dr[5] < 0.0
    np.testing.assert_allclose(X[:3, 3], X_WL[:3, 3] + X_WL[:3, :3] @ dr[3:])


def test_bad_limbs_rejected():
    with pytest.raises(ConfigError):
        DampingController(["left_foot", "left_foot"], period=0.005)
    with pytest.raises(ConfigError):
        DampingController(["tail"], period=0.005)


def test_robot_clock_steps_integrate_over_the_robot_time():
    """With measurement_time, an update integrates over the robot time since the last
    measurement used: two ticks whose samples are 10 ms apart move the offset as far as two
    plain 5 ms updates; a repeated sample integrates nothing; a stall counts at most
    MAX_STEP_PERIODS periods."""
    from mcc_drake.systems.robot_clock import MAX_STEP_PERIODS

    w_des, w_meas = np.r_[0, 0, 0, 0, 0, 300.0], np.r_[0, 0, 0, 0, 0, 330.0]
    plain, psim, pctx = setup(w_des={"left_foot": w_des}, w_meas={"left_foot": w_meas})
    psim.AdvanceTo(0.0101)  # updates at 0, 5, 10 ms
    system = DampingController(LIMBS, period=0.005, measurement_time_input=True)
    sim = Simulator(system)
    ctx = sim.get_mutable_context()
    system.contact_plan_input.FixValue(ctx, AbstractValue.Make(make_plan({"left_foot": 1.0,
                                                                         "right_elbow": 1.0})))
    system.desired_wrenches_input.FixValue(ctx, AbstractValue.Make({"left_foot": w_des}))
    system.measured_wrench_inputs["left_foot"].FixValue(ctx, w_meas)
    clock = system.measurement_time_input
    clock.FixValue(ctx, [100.0])
    sim.Initialize()
    sim.AdvanceTo(0.0001)  # update at 0: the first sample, one period
    clock.FixValue(ctx, [100.010])
    sim.AdvanceTo(0.0051)  # update at 5 ms over 10 ms of robot time
    np.testing.assert_allclose(offsets(system, ctx), offsets(plain, pctx), rtol=1e-9, atol=1e-15)
    moved = offsets(system, ctx).copy()
    assert np.abs(moved[0]).max() > 0.0
    sim.AdvanceTo(0.0101)  # the same sample again: nothing new to integrate
    np.testing.assert_allclose(offsets(system, ctx), moved, rtol=0, atol=0)
    # a 1 s stall integrates MAX_STEP_PERIODS periods, as that many plain updates would
    clock.FixValue(ctx, [101.010])
    sim.AdvanceTo(0.0151)
    psim.AdvanceTo(0.0101 + MAX_STEP_PERIODS * 0.005)
    np.testing.assert_allclose(offsets(system, ctx), offsets(plain, pctx), rtol=1e-6)


def test_delay_gain_scale():
    assert D.delay_gain_scale(0.024, 0.008) == pytest.approx(1.0 / 3.0)
    assert D.delay_gain_scale(0.005, 0.008) == 1.0  # a quick link: the gains as tuned
    assert D.delay_gain_scale(float("nan"), 0.008) == 1.0  # not measured yet
    assert D.delay_gain_scale(0.05, 0.0) == 1.0  # off
    assert D.DampingConfig().reference_loop_delay == 0.0  # off by default (the comment)
    with pytest.raises(ConfigError, match="reference_loop_delay"):
        D.DampingConfig(reference_loop_delay=-0.001)


@pytest.mark.parametrize("loop_delay", [0.004, 0.024, float("nan")])
def test_a_slow_link_scales_the_force_feedback_down(loop_delay):
    """With the loop_delay input and reference_loop_delay 0.008 (the default is 0: off), a 100 N normal-force error on the elbow integrates its
    offset at K_f / K_d scaled by reference / loop_delay (a third at 24 ms), and as tuned on
    a link at or below the reference, or before the delay is known."""
    err = np.r_[0, 0, 0, 0, 0, 100.0]
    offsets_after = []
    for with_input in (False, True):
        system = DampingController(LIMBS, D.DampingConfig(reference_loop_delay=0.008),
                                   period=0.005, loop_delay_input=with_input)
        sim = Simulator(system)
        ctx = sim.get_mutable_context()
        system.contact_plan_input.FixValue(
            ctx, AbstractValue.Make(make_plan({limb: 1.0 for limb in LIMBS})))
        system.desired_wrenches_input.FixValue(
            ctx, AbstractValue.Make({"right_elbow": np.zeros(6)}))
        system.measured_wrench_inputs["right_elbow"].FixValue(ctx, err)
        if with_input:
            system.loop_delay_input.FixValue(ctx, [loop_delay])
        sim.AdvanceTo(0.2)
        offsets_after.append(offsets(system, ctx)[1, 5])
    expected = D.delay_gain_scale(loop_delay, 0.008)
    assert offsets_after[0] > 0.0
    assert offsets_after[1] == pytest.approx(expected * offsets_after[0], rel=1e-9)
    if loop_delay == 0.024:
        assert expected == pytest.approx(1.0 / 3.0)
