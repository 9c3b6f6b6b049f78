"""Every numba kernel of a closed loop is compiled when the diagram is built, not at a tick.

A kernel compiled (or loaded from numba's cache) at its first call stalls the first tick of a
real-time run by up to seconds on a fresh clone. The check runs in a fresh interpreter, so
that no kernel was compiled by another test before the diagram is built: it builds the
knee-contact closed loop, lists the compiled signatures of every dispatcher of mcc_drake,
runs the knee motion through its touch-down and the swing foot's lift-off (6.5 s: a
read-only twist of the motion timeline once compiled a second IK signature at 6.0 s, a 0.8 s
stall that made the robot hold on the fault-relay run), a step of the preview planner (the
other centroidal planner), and lists them again. A signature added by a tick is a compile during
the run (a kernel not warmed, or warmed with other argument types than the tick passes).
"""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

_SCRIPT = r"""
import json, sys
import numpy as np
from numba.core.registry import CPUDispatcher
from pydrake.systems.analysis import Simulator

from mcc_drake.diagrams.simulation import MakeMujocoSimDiagram
from mcc_drake.scenario import load_scenario


def signatures():
    out = {}
    for name, module in list(sys.modules.items()):
        if name.startswith("mcc_drake"):
            for f in vars(module).values():
                if isinstance(f, CPUDispatcher) and f.__module__.startswith("mcc_drake"):
                    out[f"{f.__module__}.{f.__name__}"] = [str(s) for s in f.signatures]
    return out


from mcc_drake.control.contact import ContactConstraint
from mcc_drake.control.preview_control import PreviewControlConfig, PreviewPlanner

diagram = MakeMujocoSimDiagram(load_scenario("knee-contact"))
# The other centroidal planner (planner: preview) warms its own kernel.
preview = PreviewPlanner(PreviewControlConfig(), dt=0.005, mass=62.4)
built = signatures()
simulator = Simulator(diagram)
simulator.Initialize()
simulator.AdvanceTo(6.5)
feet = [ContactConstraint.rectangle(f"foot{y}", np.eye(4), 0.1, 0.04, 0.5) for y in (0, 1)]
x_ref = np.zeros((41, 12))
x_ref[:, 2] = 0.8
preview.step(preview.initial_state(x_ref[0]), x_ref, feet)
ticked = signatures()

# The tactile sheets touch nothing in the first ticks: cast their rays against every geom of
# the closed loop's MuJoCo model, from an MjData at its state, as a sheet in contact does.
import mujoco
from mcc_drake.sim.mujoco_tactile import ray_overlaps
model = diagram.robot.mj_model
data = mujoco.MjData(model)
mujoco.mj_forward(model, data)
p_W = np.zeros((4, 3)) + [0.0, 0.0, 0.01]
n_W = np.tile([0.0, 0.0, -1.0], (4, 1))
ray_overlaps(model, data, np.arange(model.ngeom), p_W, n_W, 0.02)
cast = signatures()
print(json.dumps({"built": built, "ticked": ticked, "cast": cast}))
"""

# Kernels each stage calls at every tick (or sheet in contact): all must be warm at build.
_USED = (
    "mcc_drake.control.bvls.bvls_kernel",
    "mcc_drake.control.ekf_kernels.predict",
    "mcc_drake.control.ekf_kernels.update",
    "mcc_drake.control.ik_kernels.pose_error",
    "mcc_drake.control.ik_kernels.log3",
    "mcc_drake.control.ik_kernels.limb_task_rows",
    "mcc_drake.control.ddp.solve_kernel",
    "mcc_drake.control.box_qp.project_wrench_kernel",
    "mcc_drake.control.ddp_warm_start.shift_warm_start",
    "mcc_drake.control.tactile_kernels.masked_forces",
    "mcc_drake.control.tactile_kernels.monitor_update",
    "mcc_drake.control.tactile_kernels.masked_into",
    "mcc_drake.control.tactile_kernels.monitor_update_into",
    "mcc_drake.control.tactile_kernels.clipped_wrench_into",
    "mcc_drake.control.tactile_kernels.tared_into",
    "mcc_drake.control.tactile_kernels.low_pass_into",
    "mcc_drake.control.sheet_health_kernels.limb_step_into",
    "mcc_drake.sim.mujoco_rays.ray_distances",
    "mcc_drake.sim.mujoco_robot_index.link_wrenches",
    "mcc_drake.sim.readout_kernels.contact_wrenches_W",
    "mcc_drake.sim.measure_kernel.measure_kernel",
    "mcc_drake.sim.sensor_kernels.raw_kernel",
)


@pytest.mark.slow
def test_building_the_closed_loop_compiles_every_kernel_the_ticks_call():
    proc = subprocess.run([sys.executable, "-c", _SCRIPT], capture_output=True, text=True,
                          timeout=900)
    assert proc.returncode == 0, proc.stderr[-3000:]
    result = json.loads(proc.stdout.strip().splitlines()[-1])
    built, ticked, cast = result["built"], result["ticked"], result["cast"]
    cold = [name for name in _USED if not built.get(name)]
    assert not cold, f"kernels not compiled when the diagram is built: {cold}"
    for after, what in ((ticked, "6.5 s of the knee motion and a preview step"),
                        (cast, "a tactile ray cast")):
        added = {name: sorted(set(sigs) - set(built.get(name, [])))
                 for name, sigs in after.items() if set(sigs) - set(built.get(name, []))}
        assert not added, f"{what} compiled new signatures: {added}"
