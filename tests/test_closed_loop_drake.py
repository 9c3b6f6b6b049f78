"""Closed loop of the controller on the Drake backend (DrakeRobot + MakeControllerDiagram).

Physical claims: the unchanged controller keeps JVRC1 standing through the first 2 s of the
knee scenario (settling, controller start, the start of the CoM shift to the right foot);
the whole knee scenario completes on Drake with the robot on its right foot and left knee
(slow).
"""

import numpy as np
import pytest

from mcc_drake.diagrams.simulation import MakeDrakeSimDiagram
from mcc_drake.run import run_scenario
from mcc_drake.scenario import load_scenario

WEIGHT = 62.4 * 9.81


def _run(*overrides):
    scenario = load_scenario("knee-contact", ["sim.backend=drake", *overrides])
    return run_scenario(scenario, None, record_html=False, plots=False)


def test_drake_sim_diagram_has_the_closed_loop_ports():
    diagram = MakeDrakeSimDiagram(load_scenario("knee-contact", ["sim.backend=drake"]))
    for name in ("true_base_pose", "true_contact_wrenches", "joint_position_command",
                 "controller_measured_wrench_left_knee", "controller_cell_forces_left_knee"):
        assert diagram.HasOutputPort(name), name
    assert diagram.robot.get_name() == "drake_robot"


def test_the_knee_scenario_weight_shift_on_drake_does_not_fall():
    result = _run("duration=2.5")
    s, log = result.summary, result.log
    assert not s["fell"], s["fall_reason"]
    assert s["completed"] and s["backend"] == "drake"
    assert np.all(np.abs(log["base_rpy"][:, :2]) < 0.05)
    # standing (after the start transient, before the weight shift) the feet carry the
    # robot; the F/T samples are single 1 ms steps, so during the shift they swing by
    # +-100 N at the command rate (on MuJoCo as well); from 1 s to 2 s the weight moves to the
    # right foot
    fz = log["foot_wrenches"][:, [5, 11]]
    standing = (log["t"] >= 0.25) & (log["t"] <= 1.5)
    assert abs(fz[standing].sum(axis=1).mean() - WEIGHT) < 0.01 * WEIGHT
    assert fz.sum(axis=1).min() > 0.4 * WEIGHT
    assert fz[-1, 1] > fz[-1, 0] + 100.0
    assert np.max(np.abs(log["com_true"][:, :2] - log["com_desired"][:, :2])) < 0.03


@pytest.mark.slow
def test_knee_scenario_completes_on_drake_on_right_foot_and_left_knee():
    result = _run()
    s, log = result.summary, result.log
    assert not s["fell"], s["fall_reason"]
    assert s["completed"]
    end = log["t"] >= log["t"][-1] - 1.0
    knee_force = -log["wrench_measured_left_knee"][end, 5]
    foot_force = -log["wrench_measured_right_foot"][end, 5]
    assert knee_force.min() > 50.0 and foot_force.min() > 150.0
    assert abs(np.mean(knee_force + foot_force) - WEIGHT) < 60.0
    assert not log["active_left_foot"][end].any()
    assert np.all(np.abs(log["base_rpy"][end, :2]) < 0.1)


@pytest.mark.slow
def test_knee_sheet_cells_sum_to_the_knee_link_normal_force_on_drake():
    """With the knee on the block, the pressure-field sheet carries the knee link's whole
    hydroelastic normal force (within 2 %) and the controller's measured wrench agrees."""
    from pydrake.systems.analysis import Simulator

    from mcc_drake.models import jvrc1

    diagram = MakeDrakeSimDiagram(load_scenario("knee-contact", ["sim.backend=drake"]))
    simulator = Simulator(diagram)
    context = simulator.get_context()
    plant = diagram.robot.plant
    for t in (7.0, 8.0, 9.0):
        simulator.AdvanceTo(t)
        cells = diagram.GetOutputPort("true_tactile_forces").Eval(context)["left_knee"]
        wrench = diagram.GetOutputPort("true_contact_wrenches").Eval(context)["left_knee"]
        X_WL = plant.EvalBodyPoseInWorld(plant.GetMyContextFromRoot(context),
                                         plant.GetBodyByName("L_KNEE_S"))
        n_W = X_WL.rotation().matrix() @ jvrc1.LIMB_FRAMES["left_knee"][1][:3, 2]
        f_normal = -wrench[3:] @ n_W
        assert f_normal > 100.0
        assert abs(cells.sum() - f_normal) < 0.02 * f_normal
        assert np.count_nonzero(cells > 0.5) >= 9  # a distributed reading, not a few cells
        measured = diagram.GetOutputPort("controller_measured_wrench_left_knee").Eval(context)
        assert abs(-measured[5] - f_normal) < 0.03 * f_normal
