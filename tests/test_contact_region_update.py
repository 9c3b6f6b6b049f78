import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.analysis import Simulator

from mcc_drake.control.contact import ContactConstraint
from mcc_drake.control.contact_plan import ContactPlan, PlannedContact
from mcc_drake.control.tactile import R_FLIP_NORMAL, ContactRegion, RegionUpdateConfig
from mcc_drake.systems.contact_region_update import ContactRegionUpdate


def _plan(t: float, weight: float) -> ContactPlan:
    X_WC = np.eye(4)
    X_WC[:3, :3] = R_FLIP_NORMAL  # knee surface facing down, z out of the skin
    X_WC[:3, 3] = [0.3, 0.1, 0.35]
    corners_C = np.array([[0.03, 0.03, 0], [-0.03, 0.03, 0], [-0.03, -0.03, 0],
                          [0.03, -0.03, 0.0]])
    V_W = corners_C @ X_WC[:3, :3].T + X_WC[:3, 3]
    knee = ContactConstraint("left_knee", V_W, X_WC[:3, :3] @ R_FLIP_NORMAL, 0.5)
    contacts = [PlannedContact("left_knee", knee, weight, X_WC, True)]
    return ContactPlan(t, contacts, [[knee]] * 3, np.zeros((4, 12)), {}, X_WC[:3, 3])


def _region(offset_x: float) -> ContactRegion:
    corners = np.array([[0.01, 0.01, 0], [-0.01, 0.01, 0], [-0.01, -0.01, 0],
                        [0.01, -0.01, 0.0]])
    corners[:, 0] += offset_x
    return ContactRegion(corners, 5, np.array([offset_x, 0, 0]), 100.0)


def _run(system, plan, region, t_end):
    ctx = system.CreateDefaultContext()
    system.contact_plan_input.FixValue(ctx, AbstractValue.Make(plan))
    system.region_inputs["left_knee"].FixValue(ctx, AbstractValue.Make(region))
    sim = Simulator(system, ctx)
    sim.AdvanceTo(t_end)
    return sim.get_context()


def test_small_real_region_replaces_planned_polygon_in_plan_and_horizon():
    system = ContactRegionUpdate(["left_knee"], RegionUpdateConfig(
        mode="once", start_time=0.0, settle_time=0.0, min_width_pitches=1.0), period=0.005)
    ctx = _run(system, _plan(0.0, 1.0), _region(0.01), 0.02)
    plan = system.contact_plan_output.Eval(ctx)
    V = plan.contacts[0].constraint.vertices_W
    # The 2 x 2 cm region centred 1 cm along C's x axis, placed at the planned pose.
    assert abs(np.ptp(V[:, 0]) - 0.02) < 1e-12
    np.testing.assert_allclose(V.mean(axis=0), [0.31, 0.1, 0.35], atol=1e-12)
    assert all(k[0].vertices_W is plan.contacts[0].constraint.vertices_W
               for k in plan.horizon_contacts)
    used = system.regions_used_output.Eval(ctx).reshape(4, 2)
    np.testing.assert_allclose(used[:, 0].mean(), 0.01, atol=1e-12)


def test_no_replacement_when_off_or_not_in_contact():
    off = ContactRegionUpdate(["left_knee"], RegionUpdateConfig(mode="off"), period=0.005)
    ctx = _run(off, _plan(0.0, 1.0), _region(0.01), 0.02)
    V = off.contact_plan_output.Eval(ctx).contacts[0].constraint.vertices_W
    assert abs(np.ptp(V[:, 0]) - 0.06) < 1e-12
    ramping = ContactRegionUpdate(["left_knee"], RegionUpdateConfig(
        mode="once", start_time=0.0, settle_time=0.0), period=0.005)
    ctx = _run(ramping, _plan(0.0, 0.5), _region(0.01), 0.02)
    V = ramping.contact_plan_output.Eval(ctx).contacts[0].constraint.vertices_W
    assert abs(np.ptp(V[:, 0]) - 0.06) < 1e-12


def test_start_time_is_on_the_scenario_clock_not_the_motion_clock():
    """The decision waits for the system's Context time (the scenario / simulation clock)
    to reach start_time, whatever the plan's motion time (which starts at controller_start)."""
    config = RegionUpdateConfig(mode="once", start_time=0.05, settle_time=0.0,
                                min_width_pitches=1.0)
    for motion_t in (0.0, 10.0):  # motion clock behind or ahead of the scenario clock
        system = ContactRegionUpdate(["left_knee"], config, period=0.005)
        before = _run(system, _plan(motion_t, 1.0), _region(0.01), 0.045)
        V = system.contact_plan_output.Eval(before).contacts[0].constraint.vertices_W
        assert abs(np.ptp(V[:, 0]) - 0.06) < 1e-12, motion_t  # still the planned polygon
        after = _run(system, _plan(motion_t, 1.0), _region(0.01), 0.06)
        V = system.contact_plan_output.Eval(after).contacts[0].constraint.vertices_W
        assert abs(np.ptp(V[:, 0]) - 0.02) < 1e-12, motion_t  # the tactile rectangle


def test_outputs_follow_the_named_layouts_the_run_log_reads():
    """regions_used and region_status are written in the named slices of
    control/region_layout.py (what analysis/run_log.py reads): with two limbs and only the
    second one in the plan, the first one's blocks stay zero."""
    from mcc_drake.control.region_layout import region_status_layout, regions_used_layout

    limbs = ["right_knee", "left_knee"]
    system = ContactRegionUpdate(limbs, RegionUpdateConfig(
        mode="once", start_time=0.0, settle_time=0.0, min_width_pitches=1.0), period=0.005)
    ctx = system.CreateDefaultContext()
    system.contact_plan_input.FixValue(ctx, AbstractValue.Make(_plan(0.0, 1.0)))
    for limb in limbs:
        system.region_inputs[limb].FixValue(ctx, AbstractValue.Make(_region(0.01)))
    sim = Simulator(system, ctx)
    sim.AdvanceTo(0.02)
    ctx = sim.get_context()
    used_layout, status_layout = regions_used_layout(limbs), region_status_layout(limbs)
    used = system.regions_used_output.Eval(ctx)
    status = system.region_status_output.Eval(ctx)
    assert used.shape == (used_layout.size,) and status.shape == (status_layout.size,)
    corners = used_layout.get(used, "left_knee")
    np.testing.assert_allclose(corners[:, 0].mean(), 0.01, atol=1e-12)
    assert abs(np.ptp(corners[:, 0]) - 0.02) < 1e-12
    np.testing.assert_array_equal(used_layout.get(used, "right_knee"), np.zeros((4, 2)))
    assert status_layout.get(status, "replaced_left_knee") == 1.0
    assert status_layout.get(status, "replaced_right_knee") == 0.0
    assert status_layout.get(status, "confidence_left_knee") > 0.0
