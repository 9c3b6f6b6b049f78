"""MuJoCo robot costs: one 1 ms physics step of the standing JVRC1, and one 5 ms controller
period of the MujocoRobot system (5 steps + one mj_forward + sensors, F/T, tactile sheets).

`tactile_rays_knee_sheet`: the footprint rays of the left-knee sheet pressed on the knee
block of the knee-contact scene (`ray_overlaps` against the block and the floor, every cell
of the sheet, the sheet 1 mm into the block top): the part of a tick that the standing
robot (no sheet in contact) does not show. The tick itself casts them inside the compiled
read-out (`sim/tactile_sim_kernels.all_sheet_forces`); `ray_overlaps` is the numpy path of
its specification. The read-out at recorded knee-run states, interleaved with the DDP
iteration: `python -m benchmarks.interleaved_sim LABEL TICKS RECORDING`."""

from __future__ import annotations

import mujoco
import numpy as np
from pydrake.systems.analysis import Simulator

from benchmarks.harness import time_call
from mcc_drake.models import mujoco_model
from mcc_drake.models.tactile_layout import TACTILE_SHEETS
from mcc_drake.sim.mujoco_robot import MujocoRobot, MujocoRobotConfig, _build_model
from mcc_drake.sim.mujoco_tactile import ray_overlaps


def _knee_rays() -> dict:
    m = mujoco_model.build_model("knee-contact")
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    block = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "knee_block")
    floor = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "floor")
    sheet = TACTILE_SHEETS["left_knee"]
    p_L = sheet.cell_positions_L()
    top = d.geom_xpos[block] + [0.0, 0.0, m.geom_size[block][2] - 0.001]
    p_W = top + (p_L - p_L.mean(axis=0)) * [1.0, 1.0, 0.0]  # the sheet flat on the block top
    n_W = np.tile([0.0, 0.0, -1.0], (len(p_L), 1))  # the skin normal points into the block
    geoms = np.array([block, floor])
    return time_call(lambda: ray_overlaps(m, d, geoms, p_W, n_W, 0.02), runs=1000)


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
    return {"mujoco_step_standing": step_fig, "mujoco_robot_tick": tick_fig,
            "tactile_rays_knee_sheet": _knee_rays()}
