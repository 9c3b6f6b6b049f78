"""Issue 14: cell faults (dead, stuck, noisy, biased), the sheet's balance check, the settled
region's confidence and rate limit, the bounded compliance and the sim fault options."""

import numpy as np
import pytest

from mcc_drake.control import sheet_health as H
from mcc_drake.control import tactile as T
from mcc_drake.control.damping import DampingConfig, bound_offset
from mcc_drake.errors import ConfigError
from mcc_drake.models.tactile_layout import TACTILE_SHEETS

CAL = T.TactileCalibration()
KNEE = TACTILE_SHEETS["left_knee"]


def _monitor(seq, cfg, dt=0.005):
    p = KNEE.cell_positions_L()
    nb = T.neighbour_table(p, 1.5 * KNEE.pitch)
    state = T.initial_monitor_state(seq.shape[1])
    for raw in seq:
        out, health = T.masked_cell_forces(raw, state, CAL, cfg, nb)
        state = T.update_fault_monitor(state, raw, T.calibrate(raw, CAL), nb, cfg, dt, p)
    return out, health


def _patch_forces():
    """10 N on every knee cell within 2.5 pitches of the sheet's centre (an interior load)."""
    p = KNEE.cell_positions_L()
    d = np.linalg.norm(p - p.mean(axis=0), axis=1)
    return np.where(d < 2.5 * KNEE.pitch, 10.0, 0.0)


def test_a_cluster_of_dead_cells_under_the_load_is_found_and_filled():
    f = _patch_forces()
    loaded = np.flatnonzero(f > 0)
    centre = np.argsort(np.linalg.norm(KNEE.cell_positions_L() - KNEE.cell_positions_L().mean(0),
                                       axis=1))[:3]  # three adjacent cells in the middle
    assert set(centre) <= set(loaded)
    model = T.TactileSensorModel(noise_std=0.0, dead_cells=list(centre))
    raw = T.simulate_raw_intensities(f, CAL, model, np.random.default_rng(0))
    cfg = T.TactileFaultConfig(dead_time=0.1)
    out, health = _monitor(np.tile(raw, (40, 1)), cfg)
    assert health[1] == 3  # all three, although each has dead neighbours
    # Filled from their valid neighbours: the sheet's total is restored.
    np.testing.assert_allclose(out[centre], 10.0)
    assert out.sum() == pytest.approx(f.sum())
    # Without the fill the total misses the three cells' share.
    out0, _ = _monitor(np.tile(raw, (40, 1)), T.TactileFaultConfig(dead_time=0.1,
                                                                     interpolate_masked=False))
    assert out0.sum() == pytest.approx(f.sum() - 30.0)


def test_a_noisy_cell_is_masked_and_a_uniformly_noisy_sheet_is_not():
    f = _patch_forces()
    rng = np.random.default_rng(2)
    cfg = T.TactileFaultConfig()
    p = KNEE.cell_positions_L()
    bad = int(np.argmin(np.linalg.norm(p - p.mean(axis=0), axis=1)))  # inside the load
    # Out of contact (noise floor 0.05 N) one channel fluctuates by 5 N: flagged, and the flag
    # is kept once the sheet is loaded.
    rest = np.array([T.inverse_calibrate(np.abs(rng.normal(0.0, 0.05, f.size)), CAL)
                     for _ in range(300)])
    rest[:, bad] = T.inverse_calibrate(np.abs(rng.normal(0.0, 5.0, 300)), CAL)
    loaded = np.tile(T.inverse_calibrate(f, CAL), (100, 1))
    out, health = _monitor(np.vstack([rest, loaded]), cfg)
    assert health[3] == 1 and out[bad] == pytest.approx(10.0)  # filled from its neighbours
    uniform = np.array([T.inverse_calibrate(np.abs(rng.normal(0.0, 5.0, f.size)), CAL)
                        for _ in range(300)])
    _, health = _monitor(uniform, cfg)
    assert health[3] == 0
    # A load that rocks on one cell (a point contact) is not noise.
    point = np.zeros((300, f.size))
    point[:, bad] = 150.0 + 40.0 * rng.standard_normal(300)
    _, health = _monitor(T.inverse_calibrate(point, CAL), cfg)
    assert health[3] == 0


def test_a_stuck_cell_under_a_varying_load_is_masked():
    f = _patch_forces()
    k = int(np.flatnonzero(f > 0)[2])
    seq = np.array([T.inverse_calibrate(f * (1 + 0.2 * np.sin(i / 10)), CAL) for i in range(200)])
    seq[:, k] = T.inverse_calibrate(12.0, CAL)
    _, health = _monitor(seq, T.TactileFaultConfig(stuck_time=0.3))
    assert health[2] == 1


def test_bias_is_tared_out_of_contact_and_kept_in_contact():
    cfg = H.SheetHealthConfig()
    bias = np.zeros(4)
    reading = np.array([0.0, 6.0, 0.0, 0.0])  # cell 1 drifted by +6 N, no contact
    for _ in range(400):
        bias = H.tare_step(bias, reading, weight=0.0, dt=0.005, config=cfg)
    np.testing.assert_allclose(bias, [0, 6, 0, 0], atol=0.15)
    # In contact nothing is learned (the load is not a bias).
    assert np.array_equal(H.tare_step(bias, reading + 50.0, 1.0, 0.005, cfg), bias)
    # A real touch out of plan (large total) is not learned either.
    assert np.array_equal(H.tare_step(bias, np.full(4, 30.0), 0.0, 0.005, cfg), bias)


def test_sim_bias_and_gain_error_change_the_reading():
    f = np.full(5, 10.0)
    model = T.TactileSensorModel(noise_std=0.0, quantization=0.0, cell_gain=[1.2, 0.8, 1, 1, 1],
                                 bias_cells=[2], bias_force=3.0)
    raw = T.simulate_raw_intensities(f, CAL, model, np.random.default_rng(0))
    np.testing.assert_allclose(T.calibrate(raw, CAL), [12, 8, 13, 10, 10])
    with pytest.raises(ConfigError, match="cell_gain"):
        T.simulate_raw_intensities(np.ones(3), CAL, model, np.random.default_rng(0))
    with pytest.raises(ConfigError, match="cell_gain"):
        T.TactileSensorModel(cell_gain=[1.0, -1.0])


def _run_health(measured, expected, seconds, weight=1.0, faulty=0.0, cfg=None):
    cfg = cfg or H.SheetHealthConfig()
    x = H.initial_limb_state()
    for k in range(int(seconds / 0.005)):
        x = H.health_step(x, t=k * 0.005, dt=0.005, weight=weight, measured=measured,
                          expected=expected, faulty_fraction=faulty, config=cfg)
    return x


def test_sheet_missing_its_load_is_degraded_and_blends_out():
    x = _run_health(measured=5.0, expected=280.0, seconds=0.7)
    assert x[2] == 0.0 and x[0] == 1.0  # not yet: settling (0.5 s), then a 0.3 s transient
    x = _run_health(measured=5.0, expected=280.0, seconds=1.0)
    assert x[2] == 1.0 and x[4] == 1 and 0.0 < x[0] < 1.0  # degraded, trust ramping
    x = _run_health(measured=5.0, expected=280.0, seconds=2.5)
    assert x[0] == 0.0
    assert _run_health(measured=500.0, expected=280.0, seconds=1.0)[4] == 2
    assert _run_health(measured=80.0, expected=280.0, seconds=1.0)[4] == 0  # 29 %: coverage
    assert _run_health(measured=280.0, expected=280.0, seconds=1.0, faulty=0.6)[4] == 3
    # A new contact phase starts trusted.
    x = H.health_step(x, t=5.0, dt=0.005, weight=0.0, measured=0, expected=0,
                      faulty_fraction=0, config=H.SheetHealthConfig())
    assert x[0] == 1.0 and x[2] == 0.0


def test_a_saturated_sheet_is_degraded_after_the_transient_window():
    cfg = H.SheetHealthConfig()

    def run(seconds, saturated, config=cfg):
        x = H.initial_limb_state()
        for k in range(int(seconds / 0.005)):
            x = H.health_step(x, t=k * 0.005, dt=0.005, weight=1.0, measured=190.0,
                              expected=300.0, faulty_fraction=0.0, config=config,
                              saturated=saturated)
        return x

    assert run(0.25, True)[2] == 0.0  # an impact's spike: shorter than degrade_time
    x = run(0.5, True)
    assert x[2] == 1.0 and x[4] == 4 and "lower bound" in H.REASONS[4]
    assert run(1.0, False)[2] == 0.0  # the same reading, unsaturated: within the coverage
    assert run(1.0, True, H.SheetHealthConfig(saturation_check=False))[2] == 0.0


def test_sheet_health_system_sees_a_cell_at_its_saturation_force():
    from pydrake.common.value import AbstractValue
    from pydrake.systems.analysis import Simulator

    system, ctx = _health_system(sheet_force=270.0, foot_force=62.4 * 9.81 - 280.0,
                                 seconds=0.0)
    raw = np.zeros(KNEE.num_cells)
    raw[0] = CAL.saturation_force  # one corner cell pinned, the rest unloaded
    from mcc_drake.systems.sheet_health import SheetHealth

    sat = SheetHealth({"left_knee": KNEE.num_cells}, ["right_foot"], mass=62.4, period=0.005,
                      saturation_force=CAL.saturation_force)
    c = sat.CreateDefaultContext()
    for port in ("contact_plan_input", "desired_wrenches_input"):
        getattr(sat, port).FixValue(c, AbstractValue.Make(
            getattr(system, port).Eval(ctx)))
    sat.centroidal_state_input.FixValue(c, np.zeros(12))
    sat.measured_inputs["right_foot"].FixValue(c, system.measured_inputs["right_foot"].Eval(ctx))
    sat.raw_inputs["left_knee"].FixValue(c, raw)
    sat.health_inputs["left_knee"].FixValue(c, [0, 0, 0, 0, KNEE.num_cells])
    sim = Simulator(sat, c)
    sim.AdvanceTo(0.5)
    status = sat.status_output.Eval(sim.get_context())
    assert status[1] == 1.0 and status[3] == 4


def test_healthy_or_gain_error_sheet_stays_trusted():
    # +-20 % on the total, a sheet that covers half of its link's contact, or a lightly
    # loaded contact, is within the tolerance.
    for measured in (224.0, 336.0, 140.0):
        x = _run_health(measured=measured, expected=280.0, seconds=3.0)
        assert x[2] == 0.0 and x[0] == 1.0
    assert _run_health(measured=0.0, expected=20.0, seconds=3.0)[2] == 0.0
    # Ramping in (weight < 1): no check.
    assert _run_health(measured=0.0, expected=280.0, seconds=3.0, weight=0.5)[2] == 0.0


def test_expected_normal_force_from_the_balance():
    # 62.4 kg standing still, the foot carrying 333 N: the knee (normal z up out of the
    # skin is -z for a knee pressing down) gets the rest.
    f_foot = np.array([0.0, 0.0, 333.0])
    f = H.expected_normal_force(62.4, np.zeros(3), np.array([0, 0, -1.0]), [f_foot])
    assert f == pytest.approx(62.4 * 9.81 - 333.0)


def _knee_region(x0, x1, y0, y1, force=200.0, n=6):
    corners = np.array([[x0, y0, 0], [x1, y0, 0], [x1, y1, 0], [x0, y1, 0]], dtype=float)
    return T.ContactRegion(corners, n, corners.mean(0), force)


def test_region_decided_after_settling_with_confidence_and_minimum_width():
    cfg = T.RegionUpdateConfig(mode="once", start_time=0.0, settle_time=0.5)
    planned = _knee_region(-0.03, 0.03, -0.03, 0.03).corners_C
    wide = _knee_region(0.0, 0.04, -0.03, 0.03)
    strip = _knee_region(0.030, 0.040, -0.044, 0.044)  # a 1 cm line contact
    state = T.RegionUpdateState()
    for _ in range(50):  # 0.25 s at full weight: not settled yet
        state, poly = T.region_update(state, wide, planned, 1.0, cfg, min_width=0.024)
    assert poly is planned and not state.decided
    for _ in range(60):
        state, poly = T.region_update(state, wide, planned, 1.0, cfg, min_width=0.024)
    assert state.decided and state.replacing and state.confidence == pytest.approx(1.0)
    np.testing.assert_allclose(poly, wide.corners_C)
    # A line contact thinner than the minimum width is widened to it about its centre: the
    # distributor plans the moments of a 2.4 cm band there, not of the planned 6 cm pad.
    s = T.RegionUpdateState(full_weight_time=1.0)
    s, poly = T.region_update(s, strip, planned, 1.0, cfg, min_width=0.024)
    assert s.replacing
    np.testing.assert_allclose(sorted(T.region_sides(poly)), [0.024, 0.088])
    np.testing.assert_allclose(poly[:, 0].mean(), 0.035)
    # Too few loaded cells (a point contact): no confidence, the plan is kept.
    s, poly = T.region_update(T.RegionUpdateState(full_weight_time=1.0),
                              _knee_region(0.0, 0.016, 0.0, 0.016, n=1), planned, 1.0, cfg)
    assert poly is planned and s.decided and s.confidence == 0.0
    # An unsteady load (impact: now 2x the settled total) lowers the confidence.
    assert T.region_confidence(wide, cfg, instantaneous_force=400.0) == 0.0
    assert T.region_confidence(wide, cfg, instantaneous_force=240.0) == pytest.approx(0.6)
    # A degraded sheet: back to the planned polygon, even after a replacement, with the
    # corners moving at max_corner_speed (the widest move here is 3 cm: 0.6 s at 5 cm/s).
    s = T.RegionUpdateState(True, True, wide.corners_C.copy(), 1.0, 2.0)
    s, poly = T.region_update(s, wide, planned, 3.0, cfg, trust=0.5)
    step = cfg.max_corner_speed * 0.005
    assert s.replacing and s.confidence == 0.0
    assert np.linalg.norm(poly - wide.corners_C, axis=1).max() == pytest.approx(step)
    for k in range(200):  # noqa: B007 (k, the step it returned, is read below)
        s, poly = T.region_update(s, wide, planned, 3.0, cfg, trust=0.0)
        if poly is planned:
            break
    assert poly is planned and not s.replacing and s.decided
    assert 0.55 < (k + 2) * 0.005 < 0.65
    s, poly = T.region_update(s, wide, planned, 3.0, cfg, trust=1.0)  # stays decided
    assert poly is planned


def test_continuous_region_is_rate_limited():
    cfg = T.RegionUpdateConfig(mode="continuous", settle_time=0.0, max_corner_speed=0.05)
    planned = _knee_region(-0.03, 0.03, -0.03, 0.03).corners_C
    target = _knee_region(0.0, 0.04, -0.03, 0.03)
    state, steps = T.RegionUpdateState(), []
    for _ in range(200):
        prev = state.corners_C if state.corners_C is not None else planned
        state, poly = T.region_update(state, target, planned, 1.0, cfg, dt=0.005)
        steps.append(np.linalg.norm(poly - prev, axis=1).max())
    assert max(steps) <= 0.05 * 0.005 + 1e-12
    np.testing.assert_allclose(poly, target.corners_C, atol=1e-9)  # 3 cm at 5 cm/s < 1 s


def test_tactile_limb_offsets_are_bounded_and_feet_are_not():
    cfg = DampingConfig()
    b = cfg.offset_bounds("left_knee")
    dr = bound_offset(np.array([0.5, -0.5, 0.3, 0.2, 0.2, -0.2]), b)
    np.testing.assert_allclose(dr, [0.1, -0.1, 0.3, 0.2, 0.2, -0.06])
    assert cfg.offset_bounds("right_foot") is None
    with pytest.raises(ConfigError, match="tactile_max_tilt_offset"):
        DampingConfig(tactile_max_tilt_offset=0.0)


def test_sim_fault_options_reach_the_sensor_model_and_bad_indices_fail():
    from mcc_drake.diagrams.simulation import tactile_sim_config
    from mcc_drake.scenario import load_scenario

    sc = load_scenario("knee-contact", ["sim.dead_cells=[left_knee:3, left_knee:4]",
                                        "sim.stuck_cells=[right_elbow:0]",
                                        "sim.biased_cells=[left_knee:5]", "sim.tactile_bias=4",
                                        "sim.tactile_gain_error=0.2", "sim.tactile_noise=3"])
    cfg = tactile_sim_config(sc)
    knee = cfg.sheet_sensors["left_knee"]
    assert knee.dead_cells == [3, 4] and knee.bias_cells == [5] and knee.bias_force == 4.0
    g = np.asarray(knee.cell_gain)
    assert g.size == KNEE.num_cells and g.min() >= 0.8 and g.max() <= 1.2 and g.std() > 0.05
    assert cfg.sheet_sensors["right_elbow"].stuck_cells == [0]
    assert knee.noise_std == pytest.approx(3.0 / CAL.gain)
    for bad, match in (("sim.dead_cells=[left_knee:36]", "cells 0..35"),
                       ("sim.dead_cells=[nose:1]", "unknown sheet"),
                       ("sim.tactile_gain_error=1.5", "tactile_gain_error")):
        with pytest.raises(ConfigError, match=match):
            load_scenario("knee-contact", [bad])


def _knee_cells_C():
    """The knee cells' positions and normals in its limb contact frame C (as the estimator)."""
    from mcc_drake.models import jvrc1

    _, X_LC = jvrc1.LIMB_FRAMES["left_knee"]
    return T.cells_in_frame(np.asarray(X_LC), KNEE.cell_positions_L(), KNEE.cell_normals_L())


def _health_system(sheet_force: float, foot_force: float, seconds: float, cells=None,
                   config=None):
    """SheetHealth on a knee (normal -z in W, pressing down) and a right foot F/T, fixed
    inputs for `seconds`; returns (system, context). cells (n,) [N]: the sheet's cell
    forces (default: sheet_force spread evenly), whose eq. 11 wrench is the sheet wrench."""
    from pydrake.common.value import AbstractValue
    from pydrake.systems.analysis import Simulator

    from mcc_drake.control.contact import ContactConstraint
    from mcc_drake.control.contact_plan import ContactPlan, LimbTarget, PlannedContact
    from mcc_drake.systems.sheet_health import SheetHealth

    X_knee = np.eye(4)
    X_knee[:3, :3] = T.R_FLIP_NORMAL  # z out of the skin points down
    X_foot = X_knee.copy()
    V = np.array([[0.03, 0.03, 0], [-0.03, 0.03, 0], [-0.03, -0.03, 0], [0.03, -0.03, 0.0]])
    knee = ContactConstraint("left_knee", V, np.eye(3), 0.5)
    foot = ContactConstraint("right_foot", V, np.eye(3), 1.0)
    targets = {limb: LimbTarget(X, np.zeros(6), np.zeros(6), True)
               for limb, X in (("left_knee", X_knee), ("right_foot", X_foot))}
    plan = ContactPlan(0.0, [PlannedContact("left_knee", knee, 1.0, X_knee, True),
                             PlannedContact("right_foot", foot, 1.0, X_foot, True)],
                       [], np.zeros((1, 12)), targets, np.zeros(3))
    n = KNEE.num_cells
    system = SheetHealth({"left_knee": n}, ["right_foot"], mass=62.4, config=config,
                         period=0.005)
    ctx = system.CreateDefaultContext()
    system.contact_plan_input.FixValue(ctx, AbstractValue.Make(plan))
    system.desired_wrenches_input.FixValue(ctx, AbstractValue.Make({}))
    system.centroidal_state_input.FixValue(ctx, np.zeros(12))
    # The foot's F/T in its z-out frame: force on the robot up in W is -z in C.
    system.measured_inputs["right_foot"].FixValue(ctx, [0, 0, 0, 0, 0, -foot_force])
    cells = np.full(n, sheet_force / n) if cells is None else np.asarray(cells, dtype=float)
    system.raw_inputs["left_knee"].FixValue(ctx, cells)
    # Knee and foot frames coincide with the CoM's vertical: the balance CoP is C's origin.
    p_C, n_C = _knee_cells_C()
    system.wrench_inputs["left_knee"].FixValue(ctx, T.tactile_wrench(cells, p_C, n_C))
    system.health_inputs["left_knee"].FixValue(ctx, [0, 0, 0, 0, n])
    sim = Simulator(system, ctx)
    sim.AdvanceTo(seconds)
    return system, sim.get_context()


def test_sheet_health_system_degrades_a_sheet_that_misses_the_balance():
    weight = 62.4 * 9.81
    system, ctx = _health_system(sheet_force=20.0, foot_force=weight - 280.0, seconds=1.5)
    status = system.status_output.Eval(ctx)
    assert status[1] == 1.0 and status[3] == 1  # degraded: below the balance estimate
    assert 0.5 < status[2] < 1.0  # when: after the 0.5 s settling and the 0.3 s window
    assert status[5] == pytest.approx(280.0, rel=0.02) and status[4] == pytest.approx(20.0)
    assert system.trust_outputs["left_knee"].Eval(ctx)[0] < 1.0
    system, ctx = _health_system(sheet_force=270.0, foot_force=weight - 280.0, seconds=1.5)
    assert system.status_output.Eval(ctx)[1] == 0.0
    assert system.trust_outputs["left_knee"].Eval(ctx)[0] == 1.0


def test_a_degraded_limb_stops_its_feedback_and_returns_to_the_no_tactile_pose():
    from mcc_drake.systems.damping_controller import limb_update

    cfg = DampingConfig()
    gains = cfg.limb_gains("left_knee").phase_arrays()
    x = np.r_[0.05, -0.05, 0.0, 0.0, 0.0, 0.02, 1.0, np.zeros(6)]  # tilted, pressed in
    w_meas = np.r_[0.0, 0.0, 0.0, 0.0, 0.0, -50.0]  # the sheet reads 50 N ...
    w_des = np.r_[3.0, 3.0, 0.0, 0.0, 0.0, -250.0]  # ... of the 250 N wanted
    trusted = limb_update(x, 1.0, w_meas, w_des, gains, cfg, 0.005, trust=1.0)
    assert trusted[5] > x[5]  # full trust: the force loop presses further (+z: outward)
    y = x.copy()
    for _ in range(600):  # 3 s at trust 0
        y = limb_update(y, 1.0, w_meas, w_des, gains, cfg, 0.005, trust=0.0,
                        bounds=cfg.offset_bounds("left_knee"))
    np.testing.assert_allclose(y[:6], 0.0, atol=1e-3)


def test_cop_of_the_residual_wrench_by_hand():
    """62.4 kg, CoM at (0, 0, 0.8) at rest, a foot at (0.1, 0, 0) carrying 300 N up with no
    moment: the rest, 612.1 - 300 = 312.1 N, must act at x with 300 * 0.1 + 312.1 x = 0."""
    m, g = 62.4, H.GRAVITY
    X_WC = np.eye(4)
    X_WC[:3, :3] = T.R_FLIP_NORMAL  # the contact's outward normal points down
    X_WC[:3, 3] = [-0.2, 0.05, 0.0]
    foot = (np.array([0.1, 0.0, 0.0]), np.zeros(3), np.array([0.0, 0.0, 300.0]))
    w = H.residual_wrench_C(m, [0.0, 0.0, 0.8], np.zeros(3), X_WC, [foot])
    rest = m * g - 300.0
    np.testing.assert_allclose(w[3:], [0.0, 0.0, -rest])  # pressing: -z in C
    x_W = -300.0 * 0.1 / rest
    # CoP in C: x along W x from -0.2, y of C = -y of W from 0.05.
    np.testing.assert_allclose(H.cop_of_wrench(w), [x_W + 0.2, 0.05], atol=1e-12)
    # A pure force at a point has that point as its CoP; no normal force has none.
    p, f = np.array([0.02, -0.03, 0.0]), np.array([5.0, -2.0, -80.0])
    np.testing.assert_allclose(H.cop_of_wrench(np.r_[np.cross(p, f), f]), p[:2])
    assert np.isnan(H.cop_of_wrench(np.r_[1.0, 0.0, 0.0, 3.0, 0.0, 0.0])).all()


def test_cop_disagreement_degrades_only_beyond_the_tolerance():
    def run(offset, cfg=None, measured=280.0):
        x = H.initial_limb_state()
        for k in range(200):  # 1 s at full weight
            x = H.health_step(x, t=k * 0.005, dt=0.005, weight=1.0, measured=measured,
                              expected=280.0, faulty_fraction=0.0,
                              config=cfg or H.SheetHealthConfig(cop_check=True),
                              cop_offset=offset)
        return x
    assert not H.SheetHealthConfig().cop_check  # off by default (the reason is in the config)
    tol = H.SheetHealthConfig().cop_tolerance
    x = run([1.5 * tol, 0.0])
    assert x[2] == 1.0 and x[4] == 5 and 0.75 <= x[3] < 0.85  # 0.5 s settle + 0.3 s
    assert "centre of pressure" in H.REASONS[5]
    assert H.cop_distance(x) == pytest.approx(1.5 * tol)
    assert run([0.6 * tol, 0.6 * tol])[2] == 0.0  # |d| = 0.85 tol: within
    assert run([1.5 * tol, 0.0], H.SheetHealthConfig(cop_check=False))[2] == 0.0
    # The sheet reads 80 N (no force fault) but below the minimum for a CoP: not compared.
    x = run([1.5 * tol, 0.0], H.SheetHealthConfig(cop_check=True, cop_min_sheet_force=100.0),
            measured=80.0)
    assert x[2] == 0.0 and np.isnan(H.cop_distance(x))
    assert run([np.nan, np.nan])[2] == 0.0  # no sheet wrench: no CoP check
    # A sheet reading half the balance may see its CoP shifted by the unseen half beside it.
    cfg = H.SheetHealthConfig()
    assert run([1.2 * tol, 0.0], measured=140.0)[2] == 0.0
    assert H.cop_tolerance(run([0.0, 0.0], measured=140.0), cfg) == pytest.approx(
        tol + 0.5 * cfg.cop_uncovered_distance, rel=1e-6)
    assert run([tol + 0.6 * cfg.cop_uncovered_distance, 0.0], measured=140.0)[4] == 5
    with pytest.raises(ConfigError, match="cop_tolerance"):
        H.SheetHealthConfig(cop_tolerance=-0.01)


def test_sheet_health_system_degrades_a_sheet_whose_cop_misses_the_balance():
    """The real load is at C's origin (the balance CoP); the sheet reads the full force but
    from a biased cluster at its +y edge. With a tolerance below that offset the sheet is
    degraded for its CoP; at the centre, or with the offset inside the tolerance, it is not."""
    weight = 62.4 * 9.81
    p, _ = _knee_cells_C()
    np.testing.assert_allclose(p.mean(axis=0), 0.0, atol=1e-9)  # C is at the sheet's centre
    edge = p[:, 1] > p[:, 1].max() - 0.5 * KNEE.pitch
    cells = np.where(edge, 280.0 / edge.sum(), 0.0)
    cop_edge = float(p[edge, 1].mean())
    assert cop_edge > 0.03  # the edge cluster's CoP, 4.4 cm from the centre
    cfg = H.SheetHealthConfig(cop_check=True, cop_tolerance=0.5 * cop_edge)
    system, ctx = _health_system(280.0, weight - 280.0, 1.5, cells=cells, config=cfg)
    status = system.status_output.Eval(ctx)
    assert status[1] == 1.0 and status[3] == 5
    assert status[6] == pytest.approx(cop_edge, rel=0.02)
    assert status[7] == pytest.approx(cfg.cop_tolerance, abs=2e-3)
    assert system.trust_outputs["left_knee"].Eval(ctx)[0] < 1.0
    wide = H.SheetHealthConfig(cop_check=True, cop_tolerance=1.5 * cop_edge)
    system, ctx = _health_system(280.0, weight - 280.0, 1.5, cells=cells, config=wide)
    assert system.status_output.Eval(ctx)[1] == 0.0
    centre = np.zeros(len(p))
    near = np.argsort(np.linalg.norm(p[:, :2], axis=1))[:4]  # the 4 central cells
    centre[near] = 70.0
    system, ctx = _health_system(280.0, weight - 280.0, 1.5, cells=centre, config=cfg)
    status = system.status_output.Eval(ctx)
    assert status[1] == 0.0 and status[6] < 0.01


def test_a_saturated_reading_is_a_lower_bound_for_the_force_loop():
    """One corner cell pinned at its clip (190 N) while 300 N are desired (the knee under a
    120 N push): the extra load the cell may carry explains the shortfall, so the loop does not
    press; the moment error left is the one with that extra at the corner cell. A reading
    above the desired force is still unloaded; with no saturated cell the error is fed back
    as before."""
    from mcc_drake.control.damping import lower_bound_error
    from mcc_drake.systems.damping_controller import limb_update

    cfg = DampingConfig()
    gains = cfg.limb_gains("left_knee").phase_arrays()
    p = np.array([-0.035, -0.028, 0.0])
    a = np.r_[np.cross(p, [0.0, 0.0, -1.0]), 0.0, 0.0, -1.0]  # unit pressing force at p
    w_meas = np.r_[np.cross(p, [0.0, 0.0, -190.0]), 0.0, 0.0, -190.0]
    w_des = np.r_[np.cross(p + [0.005, 0.005, 0.0], [0.0, 0.0, -300.0]), 0.0, 0.0, -300.0]
    err = lower_bound_error(w_meas - w_des, a, gains.contact)
    assert err[5] == pytest.approx(0.0, abs=1e-9)  # the shortfall is closed at the cell
    # What is left: 300 N at p against 300 N at p + 5 mm (the CoP offset the sheet can see).
    np.testing.assert_allclose(err[:2], np.cross(-np.array([0.005, 0.005, 0.0]),
                                                 [0.0, 0.0, -300.0])[:2], atol=1e-9)
    over = w_des.copy()
    over[5] = -350.0  # reads more than desired: the truth is higher still, unload
    assert lower_bound_error(over - w_des, a, gains.contact)[5] == pytest.approx(-50.0)
    np.testing.assert_allclose(lower_bound_error(w_meas - w_des, np.zeros(6), gains.contact),
                               w_meas - w_des)
    x = np.r_[np.zeros(6), 1.0, np.full(6, np.nan)]
    free = limb_update(x, 1.0, w_meas, w_des, gains, cfg, 0.005)
    held = limb_update(x, 1.0, w_meas, w_des, gains, cfg, 0.005, saturation=a)
    assert free[5] > 1e-3 * 0.005  # unsaturated: the 110 N shortfall presses (+z)
    assert held[5] == pytest.approx(0.0, abs=1e-12)  # saturated: no press
    assert np.abs(held[:2]).max() < np.abs(free[:2]).max()


def test_contact_estimator_gives_the_wrench_of_its_saturated_cells():
    from mcc_drake.models import jvrc1
    from mcc_drake.systems.contact_estimator import ContactEstimator

    _, X_LC = jvrc1.LIMB_FRAMES["left_knee"]
    est = ContactEstimator(KNEE, X_LC, period=0.005)
    ctx = est.CreateDefaultContext()
    forces = np.zeros(KNEE.num_cells)
    forces[0] = CAL.saturation_force
    est.cell_forces_input.FixValue(ctx, forces)
    np.testing.assert_allclose(est.saturation_wrench_output.Eval(ctx), 0.0)  # unconnected
    mask = np.zeros(KNEE.num_cells)
    mask[0] = 1.0
    est.saturated_cells_input.FixValue(ctx, mask)
    a = est.saturation_wrench_output.Eval(ctx)
    np.testing.assert_allclose(a * CAL.saturation_force, est.measured_wrench_output.Eval(ctx),
                               atol=1e-9)  # the only loaded cell is the saturated one
    assert a[5] == pytest.approx(-1.0)  # a unit force into the skin (on the robot: -z)
