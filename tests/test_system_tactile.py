"""TactileArray and ContactEstimator systems on the real sheet layouts (FixValue / Eval)."""

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder

from mcc_drake.control import tactile as T
from mcc_drake.errors import ConfigError
from mcc_drake.models.jvrc1 import LIMB_FRAMES
from mcc_drake.models.tactile_layout import TACTILE_SHEETS
from mcc_drake.systems.contact_estimator import ContactEstimator
from mcc_drake.systems.tactile_array import TactileArray, TactileArrayConfig

CAL = T.TactileCalibration()


def build(limb, array_config=None):
    sheet = TACTILE_SHEETS[limb]
    builder = DiagramBuilder()
    array = builder.AddSystem(TactileArray(sheet, array_config, period=0.005))
    estimator = builder.AddSystem(ContactEstimator(sheet, LIMB_FRAMES[limb][1], period=0.005))
    builder.Connect(array.cell_forces_output, estimator.cell_forces_input)
    builder.ExportInput(array.raw_input, "raw")
    diagram = builder.Build()
    return sheet, array, estimator, diagram


@pytest.mark.parametrize("limb", sorted(TACTILE_SHEETS))
def test_uniform_pressure_on_every_sheet(limb):
    sheet, array, estimator, diagram = build(limb)
    ctx = diagram.CreateDefaultContext()
    f = np.full(sheet.num_cells, 4.0)
    diagram.get_input_port(0).FixValue(ctx, T.inverse_calibrate(f, CAL))
    est_ctx = estimator.GetMyContextFromRoot(ctx)
    w = estimator.measured_wrench_output.Eval(est_ctx)
    # X_LS == X_LC for these sheets: force on the robot along -z_C, sum of the cells.
    np.testing.assert_allclose(w[3:], [0, 0, -f.sum()], atol=1e-9)
    region = estimator.contact_region_output.Eval(est_ctx)
    assert region.num_cells == sheet.num_cells
    p_C = estimator.cell_positions_C
    np.testing.assert_allclose(region.cop_C, p_C.mean(axis=0), atol=1e-12)
    # CoP from the moments (cells on the plane z = 0 of C).
    np.testing.assert_allclose([-w[1] / w[5], w[0] / w[5]], region.cop_C[:2], atol=1e-12)
    half = 0.5 * sheet.pitch
    lo, hi = p_C[:, :2].min(0) - half, p_C[:, :2].max(0) + half
    np.testing.assert_allclose(region.corners_C[0, :2], lo, atol=1e-12)
    np.testing.assert_allclose(region.corners_C[2, :2], hi, atol=1e-12)
    health = array.cell_health_output.Eval(array.GetMyContextFromRoot(ctx))
    np.testing.assert_array_equal(health, [0, 0, 0, 0, sheet.num_cells])


def test_patch_on_knee_gives_rectangle_and_cop():
    sheet, _, estimator, diagram = build("left_knee")
    ctx = diagram.CreateDefaultContext()
    p_C = estimator.cell_positions_C
    patch = (p_C[:, 0] > 0.0) & (p_C[:, 1] > 0.0)
    f = np.where(patch, 10.0, 1.0)  # 1 N cells are below the 3 N contact threshold
    diagram.get_input_port(0).FixValue(ctx, T.inverse_calibrate(f, CAL))
    est_ctx = estimator.GetMyContextFromRoot(ctx)
    region = estimator.contact_region_output.Eval(est_ctx)
    assert region.num_cells == patch.sum()
    np.testing.assert_allclose(region.corners_C[0, :2], p_C[patch, :2].min(0) - sheet.pitch / 2)
    np.testing.assert_allclose(region.cop_C, (f @ p_C) / f.sum(), atol=1e-12)
    w = estimator.measured_wrench_output.Eval(est_ctx)
    np.testing.assert_allclose(w[:3], np.cross(p_C, -f[:, None] * [0, 0, 1.0]).sum(0), atol=1e-12)


def test_faulty_cells_are_masked_counted_and_never_nan():
    cfg = TactileArrayConfig(faults=T.TactileFaultConfig(dead_cells=[0], stuck_time=0.05))
    sheet, array, estimator, diagram = build("right_elbow", cfg)
    sim = Simulator(diagram)
    ctx = sim.get_mutable_context()
    rng = np.random.default_rng(4)
    model = T.TactileSensorModel(noise_std=3.0, nan_cells=[1], stuck_cells=[2])
    port = diagram.get_input_port(0)
    for k in range(30):  # 0.15 s of noisy readings with a stuck cell
        raw = T.simulate_raw_intensities(np.full(sheet.num_cells, 6.0), CAL, model, rng)
        port.FixValue(ctx, raw)
        sim.AdvanceTo((k + 1) * 0.005)
    arr_ctx = array.GetMyContextFromRoot(ctx)
    forces = array.cell_forces_output.Eval(arr_ctx)
    health = array.cell_health_output.Eval(arr_ctx)
    assert np.all(np.isfinite(forces))
    # Masked cells with at least two loaded valid neighbours read their mean (6 N +- noise);
    # the corner cell 0 has only one (cells 1, 2 are faulty) and reads 0.
    np.testing.assert_allclose(forces[1:3], 6.0, atol=0.5)
    assert forces[0] == 0.0
    np.testing.assert_array_equal(health, [1, 1, 1, 0, sheet.num_cells - 3])
    w = estimator.measured_wrench_output.Eval(estimator.GetMyContextFromRoot(ctx))
    assert np.all(np.isfinite(w)) and w[5] == pytest.approx(-forces.sum())


def test_dead_cell_index_out_of_range_is_rejected():
    cfg = TactileArrayConfig(faults=T.TactileFaultConfig(dead_cells=[99]))
    with pytest.raises(ConfigError, match="dead_cells"):
        TactileArray(TACTILE_SHEETS["right_elbow"], cfg, period=0.005)


def test_calibrator_matches_the_array_on_healthy_cells_and_zeroes_nan():
    from mcc_drake.models.tactile_layout import TACTILE_SHEETS
    from mcc_drake.systems.tactile_array import TactileArray
    from mcc_drake.systems.tactile_calibrator import TactileCalibrator

    sheet = TACTILE_SHEETS["right_thigh"]
    raw = np.linspace(50.0, 900.0, sheet.num_cells)
    raw[3] = np.nan
    cal, arr = TactileCalibrator(sheet), TactileArray(sheet, period=0.005)
    c_ctx, a_ctx = cal.CreateDefaultContext(), arr.CreateDefaultContext()
    cal.raw_input.FixValue(c_ctx, raw)
    arr.GetInputPort("raw").FixValue(a_ctx, raw)
    f_cal = cal.cell_forces_output.Eval(c_ctx)
    f_arr = arr.cell_forces_output.Eval(a_ctx)
    assert f_cal[3] == 0.0 and np.all(np.isfinite(f_cal))
    np.testing.assert_allclose(np.delete(f_cal, 3), np.delete(f_arr, 3))
    assert f_cal.max() > 10.0  # really calibrated, not zeros



def _rocking_pad_health(plan_weight, heavy=False):
    """Health counts after 1 s of a rigid pad resting on ONE corner cell of the elbow sheet and
    rocking to the opposite corner every 20 ms, the other cells unloaded, as the elbow pad on
    its edge in the closed loop: 10-19 N, or (heavy) 60-150 N with 5-19 N at the first tick of
    each hop (a partial transfer). plan_weight: the right elbow's contact weight in the plan
    fed to `contact_plan` (None: unconnected). Also returns the sheet's total minus the load."""
    from types import SimpleNamespace

    sheet = TACTILE_SHEETS["right_elbow"]
    array = TactileArray(sheet, period=0.005)
    sim = Simulator(array)
    ctx = sim.get_mutable_context()
    if plan_weight is not None:
        plan = SimpleNamespace(contacts=[SimpleNamespace(limb="right_elbow", weight=plan_weight)],
                               limb_targets={})
        array.contact_plan_input.FixValue(ctx, plan)
    rng = np.random.default_rng(7)
    error = 0.0
    for k in range(200):
        f = np.zeros(sheet.num_cells)
        load = rng.uniform(60.0, 150.0) if heavy and k % 4 else rng.uniform(10.0, 19.0)
        f[0 if (k // 4) % 2 == 0 else 3] = load  # cells 0.06 m apart, not neighbours
        array.raw_input.FixValue(ctx, T.inverse_calibrate(f, CAL))
        sim.AdvanceTo((k + 1) * 0.005)
        error = array.cell_forces_output.Eval(ctx).sum() - f.sum()
    return array.cell_health_output.Eval(ctx), error


def test_a_load_rocking_between_cells_is_not_learned_as_noise():
    # From the cells alone a light rocking load looks like two loose channels (the closed-loop
    # elbow: the only loaded cell masked, the sheet read 0 N of 120 N) ...
    health, _ = _rocking_pad_health(None)
    assert health[3] == 2
    health, _ = _rocking_pad_health(0.0)  # ... also with the limb planned out of contact;
    assert health[3] == 2
    # with the limb planned in contact the noise statistic is frozen: no cell is masked and
    # the sheet reads the load.
    health, error = _rocking_pad_health(1.0)
    np.testing.assert_array_equal(health, [0, 0, 0, 0, 24])
    assert error == pytest.approx(0.0, abs=1e-9)
    # A pad touching out of plan (a wall higher than planned): the sheet carries > 20 N, so
    # its 5-19 N hops are the contact's and are not learned either.
    health, error = _rocking_pad_health(0.0, heavy=True)
    np.testing.assert_array_equal(health, [0, 0, 0, 0, 24])
    assert error == pytest.approx(0.0, abs=1e-9)
    cfg = TactileArrayConfig(faults=T.TactileFaultConfig(noisy_load_hold=0.0))
    assert cfg.faults.noisy_load_hold == 0.0
