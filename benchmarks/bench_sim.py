"""MuJoCo robot costs: one 1 ms physics step of the standing JVRC1, and one 5 ms controller
period of the MujocoRobot system (5 steps + one mj_forward + sensors, F/T, tactile sheets)."""

from __future__ import annotations

import mujoco
from pydrake.systems.analysis import Simulator

from benchmarks.harness import time_call
from mcc_drake.sim.mujoco_robot import MujocoRobot, MujocoRobotConfig, _build_model


def run() -> dict[str, dict]:
    model = _build_model("flat", None, None)
    robot = MujocoRobot(model=model, config=MujocoRobotConfig())
    simulator = Simulator(robot)
    simulator.AdvanceTo(0.5)  # settle on the feet
    period = robot.config.control_period

    def tick() -> None:
        simulator.AdvanceTo(simulator.get_context().get_time() + period)

    tick_fig = time_call(tick, runs=400)
    m = robot.mj_model
    d = mujoco.MjData(m)
    robot._load_state(simulator.get_context())  # the settled state, into the scratch data
    mujoco.mj_copyData(d, m, robot._data)
    step_fig = time_call(lambda: mujoco.mj_step(m, d), runs=1000)
    return {"mujoco_step_standing": step_fig, "mujoco_robot_tick": tick_fig}
