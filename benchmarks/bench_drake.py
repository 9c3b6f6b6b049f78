"""Drake backend costs: one 5 ms controller period of the standing DrakeRobot (5 SAP steps with
hydroelastic feet, IMU samples, read-out of every port incl. the tactile sheets), and the
knee-contact closed loop on Drake.

`drake_robot_tick`: wall time of Simulator.AdvanceTo(t + 5 ms) of DrakeRobot("flat") with the
command unconnected, every output evaluated once per tick (as the controller does).
`drake_robot_advance`: the same AdvanceTo without reading any output: the plant's five 1 ms
SAP steps (standing, two hydroelastic foot contacts) and the once-per-period events; divided
by 5 it is the plant's step, the floor of the robot side (benchmarks/profile_drake_robot.py
splits it by contact configuration).
`closed_loop_rtf_drake`: median over RUNS runs of the summary's real_time_factor of
`run_scenario(load_scenario("knee-contact", ["sim.backend=drake"]), None, record_html=False,
plots=False)`, each in a fresh interpreter (build excluded, as closed_loop_rtf_mujoco).
"""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
from pydrake.systems.analysis import Simulator

from benchmarks.harness import time_call
from mcc_drake.sim.drake_robot import DrakeRobot

RUNS = 2

_CHILD = """
import json
from mcc_drake.run import run_scenario
from mcc_drake.scenario import load_scenario
result = run_scenario(load_scenario("knee-contact", ["sim.backend=drake"]), None,
                      record_html=False, plots=False)
print(json.dumps({"rtf": result.summary["real_time_factor"], "fell": result.summary["fell"]}))
"""


def _closed_loop_rtf() -> float:
    done = subprocess.run([sys.executable, "-c", _CHILD], capture_output=True, text=True,
                          check=True)
    out = json.loads(done.stdout.strip().splitlines()[-1])
    if out["fell"]:
        raise RuntimeError("the knee-contact closed loop fell on Drake: timing not representative")
    return float(out["rtf"])


def run() -> dict[str, dict]:
    robot = DrakeRobot("flat")
    simulator = Simulator(robot)
    simulator.Initialize()
    context = simulator.get_context()
    period = robot.config.control_period
    ports = [robot.get_output_port(i) for i in range(robot.num_output_ports())]

    def tick() -> None:
        simulator.AdvanceTo(context.get_time() + period)
        for port in ports:
            port.Eval(context)

    def advance() -> None:
        simulator.AdvanceTo(context.get_time() + period)

    figures = {"drake_robot_tick": time_call(tick, runs=200),
               "drake_robot_advance": time_call(advance, runs=200)}
    rtfs = [_closed_loop_rtf() for _ in range(RUNS)]
    figures["closed_loop_rtf_drake"] = {"value": float(np.median(rtfs))}
    return figures
