"""MakeControllerDiagram open loop: robot-side ports, one second against recorded sensor data
without NaN and within joint limits, NaN sensors never reach the joint command."""

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator

from mcc_drake.diagrams.controller import MakeControllerDiagram
from mcc_drake.models import jvrc1
from mcc_drake.models.tactile_layout import TACTILE_SHEETS
from mcc_drake.scenario import load_scenario
from mcc_drake.sim.mujoco_robot import MujocoRobot

ROBOT_INPUTS = {"joint_positions", "joint_velocities", "imu", "foot_wrenches"} | {
    f"tactile_{s}" for s in TACTILE_SHEETS}


@pytest.fixture(scope="module")
def scenario():
    return load_scenario("knee-contact")


@pytest.fixture(scope="module")
def recorded(scenario):
    """The robot-side outputs of the standing robot (MuJoCo, servos holding the posture)."""
    robot = MujocoRobot(scenario.scene, scene_params=scenario.scene_params)
    context = robot.CreateDefaultContext()
    Simulator(robot, context).AdvanceTo(0.1)
    return {name: robot.GetOutputPort(name).Eval(context).copy() for name in ROBOT_INPUTS}


def _controller_with(scenario, values):
    controller = MakeControllerDiagram(scenario)
    context = controller.CreateDefaultContext()
    for name, value in values.items():
        controller.GetInputPort(name).FixValue(context, value)
    return controller, context


def test_ports_are_the_robot_side_ports(scenario):
    controller = MakeControllerDiagram(scenario)
    inputs = {controller.get_input_port(i).get_name()
              for i in range(controller.num_input_ports())}
    assert inputs == ROBOT_INPUTS
    assert controller.GetOutputPort("joint_position_command").size() == jvrc1.NUM_JOINTS


def test_one_second_open_loop_is_finite_and_within_limits(scenario, recorded):
    controller, context = _controller_with(scenario, recorded)
    simulator = Simulator(controller, context)
    lo, hi = np.array([jvrc1.joint_limits()[n] for n in jvrc1.JOINT_NAMES]).T
    port = controller.GetOutputPort("joint_position_command")
    for t in np.arange(0.05, 1.0001, 0.05):
        simulator.AdvanceTo(t)
        q_cmd = port.Eval(context)
        assert np.all(np.isfinite(q_cmd))
        assert np.all(q_cmd >= lo - 1e-9) and np.all(q_cmd <= hi + 1e-9)
    # Open loop on frozen data the damping offsets integrate a constant force error, so the
    # command drifts a little, but it must not run away from the standing posture.
    assert np.max(np.abs(q_cmd - jvrc1.initial_joint_vector())) < 0.25


def test_nan_sensors_never_reach_the_command(scenario, recorded):
    controller, context = _controller_with(scenario, recorded)
    simulator = Simulator(controller, context)
    simulator.AdvanceTo(0.2)
    port = controller.GetOutputPort("joint_position_command")
    before = port.Eval(context).copy()
    bad = dict(recorded)
    bad["imu"] = np.full(10, np.nan)
    bad["joint_positions"] = recorded["joint_positions"].copy()
    bad["joint_positions"][3] = np.nan
    bad["tactile_left_knee"] = np.full_like(recorded["tactile_left_knee"], np.nan)
    for name, value in bad.items():
        controller.GetInputPort(name).FixValue(context, value)
    simulator.AdvanceTo(0.4)
    after = port.Eval(context)
    assert np.all(np.isfinite(after))
    assert np.max(np.abs(after - before)) < 0.05  # held, not driven by garbage
    status = controller.GetOutputPort("estimator_status").Eval(context)
    assert status[0] == 1.0 and status[1] > 0  # flagged: holding, samples rejected
