"""Per-tick cost of the limb stages: tactile processing (eq. 11) and damping control (eq. 9-10).

`tactile_pure_5_sheets`: every sheet of TACTILE_SHEETS through calibration + fault masking,
monitor update, wrench and contact rectangle (the pure functions the TactileArray and
ContactEstimator systems call). `damping_pure_4_limbs`: one DampingController update for four
limbs (two feet, the right elbow, the left knee) plus their compliance poses.
`tactile_systems_5_sheets` and `damping_system_4_limbs` time the same work through the Drake
systems alone (FixValue inputs, a Simulator advanced by one 5 ms period, which runs the
periodic updates, then one Eval of each output; Simulator overhead included). (The
`stage_tactile` and `stage_damping` of bench_controller are the stages inside the replayed
knee controller, a different measurement: these names must not collide with them.)
"""

from types import SimpleNamespace

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder

from benchmarks.harness import time_call
from mcc_drake.control import tactile as T
from mcc_drake.control.damping import DampingConfig, compliance_pose
from mcc_drake.models.jvrc1 import LIMB_FRAMES
from mcc_drake.models.tactile_layout import TACTILE_SHEETS
from mcc_drake.systems.contact_estimator import ContactEstimator
from mcc_drake.systems.damping_controller import DampingController, contact_weight, limb_update
from mcc_drake.systems.tactile_array import TactileArray

DAMPING_LIMBS = ("left_foot", "right_foot", "right_elbow", "left_knee")


def _tactile_pure():
    cal, faults = T.TactileCalibration(), T.TactileFaultConfig()
    rng = np.random.default_rng(0)
    sheets = []
    for limb, sheet in TACTILE_SHEETS.items():
        X_LC = LIMB_FRAMES[limb][1]
        p_L, n_L = sheet.cell_positions_L(), sheet.cell_normals_L()
        p_C, n_C = T.cells_in_frame(X_LC, p_L, n_L)
        p_S = T.transform_points(T.inverse_transform(sheet.X_LS), p_L)
        X_CS = T.inverse_transform(X_LC) @ sheet.X_LS
        nb = T.neighbour_table(p_L, 1.5 * sheet.pitch)
        raw = T.inverse_calibrate(rng.uniform(0, 8, sheet.num_cells), cal)
        state = T.initial_monitor_state(sheet.num_cells)
        A = T.wrench_matrix(p_C, n_C)
        sheets.append((raw, state, nb, A, p_S, X_CS, 0.5 * sheet.pitch))

    def tick():
        for raw, state, nb, A, p_S, X_CS, margin in sheets:
            forces, _ = T.masked_cell_forces(raw, state, cal, faults)
            T.update_fault_monitor(state, raw, T.calibrate(raw, cal), nb, faults, 0.005)
            A @ forces  # eq. 11 (tactile_wrench as a constant matrix)
            T.contact_rectangle(forces, p_S, X_CS, 3.0, margin)

    return tick


def _plan(limbs):
    targets = {
        limb: SimpleNamespace(X_WL=np.eye(4), V_WL=np.zeros(6), A_WL=np.zeros(6), in_contact=True)
        for limb in limbs
    }
    contacts = [SimpleNamespace(limb=limb, weight=1.0) for limb in limbs]
    return SimpleNamespace(t=0.0, contacts=contacts, limb_targets=targets)


def _damping_pure():
    config = DampingConfig()
    gains = {limb: config.limb_gains(limb).phase_arrays() for limb in DAMPING_LIMBS}
    plan = _plan(DAMPING_LIMBS)
    x = np.r_[np.full(6, 1e-3), 1.0, np.ones(6)]
    w_meas, w_des = np.r_[1.0, -2.0, 0.5, 3.0, -1.0, 200.0], np.r_[0, 0, 0, 0, 0, 190.0]

    def tick():
        for limb in DAMPING_LIMBS:
            x_new = limb_update(x, contact_weight(plan, limb), w_meas, w_des, gains[limb],
                                config, 0.005)
            compliance_pose(plan.limb_targets[limb].X_WL, x_new[:6])

    return tick


def _stepper(simulator, period=0.005):
    """Callable advancing a Simulator by one control period (runs the periodic updates)."""
    clock = [simulator.get_context().get_time()]

    def step():
        clock[0] += period
        simulator.AdvanceTo(clock[0])

    return step


def _tactile_system():
    builder = DiagramBuilder()
    pairs = []
    for limb, sheet in TACTILE_SHEETS.items():
        array = builder.AddSystem(TactileArray(sheet, period=0.005))
        estimator = builder.AddSystem(ContactEstimator(sheet, LIMB_FRAMES[limb][1], period=0.005))
        builder.Connect(array.cell_forces_output, estimator.cell_forces_input)
        builder.ExportInput(array.raw_input, f"raw_{limb}")
        pairs.append((array, estimator, sheet.num_cells))
    simulator = Simulator(builder.Build())
    root = simulator.get_mutable_context()
    diagram = simulator.get_system()
    cal = T.TactileCalibration()
    for k, (_, _, n) in enumerate(pairs):
        diagram.get_input_port(k).FixValue(root, T.inverse_calibrate(np.full(n, 5.0), cal))
    contexts = [
        (a, a.GetMyContextFromRoot(root), e, e.GetMyContextFromRoot(root)) for a, e, _ in pairs
    ]
    step = _stepper(simulator)

    def tick():
        step()
        for array, a_ctx, estimator, e_ctx in contexts:
            array.cell_health_output.Eval(a_ctx)
            estimator.measured_wrench_output.Eval(e_ctx)
            estimator.contact_region_output.Eval(e_ctx)

    return tick


def _damping_system():
    system = DampingController(DAMPING_LIMBS, period=0.005)
    simulator = Simulator(system)
    ctx = simulator.get_mutable_context()
    system.contact_plan_input.FixValue(ctx, AbstractValue.Make(_plan(DAMPING_LIMBS)))
    w = {limb: np.r_[0, 0, 0, 0, 0, 190.0] for limb in DAMPING_LIMBS}
    system.desired_wrenches_input.FixValue(ctx, AbstractValue.Make(w))
    for limb in DAMPING_LIMBS:
        system.measured_wrench_inputs[limb].FixValue(ctx, np.r_[0, 0, 0, 0, 0, 200.0])
    simulator.Initialize()
    step = _stepper(simulator)

    def tick():
        step()
        system.compliance_poses_output.Eval(ctx)
        system.compliance_offsets_output.Eval(ctx)

    return tick


def run() -> dict[str, dict]:
    return {
        "tactile_pure_5_sheets": time_call(_tactile_pure(), runs=1000),
        "damping_pure_4_limbs": time_call(_damping_pure(), runs=1000),
        "tactile_systems_5_sheets": time_call(_tactile_system(), runs=1000),
        "damping_system_4_limbs": time_call(_damping_system(), runs=1000),
    }


if __name__ == "__main__":
    from benchmarks.harness import print_table

    print_table(run())
