"""The knee-contact closed loop on MuJoCo without visualization: real-time factor and memory.

`closed_loop_rtf_mujoco`: the closed loop itself (MakeMujocoSimDiagram of knee-contact, all
stages, no visualization) simulated by one Simulator.AdvanceTo over the whole scenario:
median over RUNS runs, each in a fresh interpreter (build excluded).
`closed_loop_rtf_mujoco_with_log`: median over RUNS runs of the summary's real_time_factor of
`run_scenario(load_scenario("knee-contact"), None, record_html=False, plots=False)`, i.e.
through `mcc-drake run`, whose per-tick logging re-evaluates every logged signal after each
step (about 1.5 ms per tick).
`closed_loop_peak_rss_mb`: the largest peak RSS of those runs, each in its own subprocess
(resource.getrusage(RUSAGE_CHILDREN).ru_maxrss, KiB on Linux, / 1024).
"""

from __future__ import annotations

import json
import resource
import subprocess
import sys

import numpy as np

RUNS = 3

_CHILD = """
import json
from mcc_drake.run import run_scenario
from mcc_drake.scenario import load_scenario
result = run_scenario(load_scenario("knee-contact"), None, record_html=False, plots=False)
print(json.dumps({"rtf": result.summary["real_time_factor"], "fell": result.summary["fell"]}))
"""

_CHILD_NO_LOG = """
import json, time
from pydrake.systems.analysis import Simulator
from mcc_drake.diagrams.simulation import MakeMujocoSimDiagram
from mcc_drake.scenario import load_scenario
scenario = load_scenario("knee-contact")
simulator = Simulator(MakeMujocoSimDiagram(scenario))
simulator.Initialize()
t0 = time.perf_counter()
simulator.AdvanceTo(scenario.duration)
print(json.dumps({"rtf": scenario.duration / (time.perf_counter() - t0)}))
"""


def _one_run() -> tuple[float, float]:
    """(real-time factor, peak RSS [MB]) of one run in a fresh interpreter."""
    done = subprocess.run([sys.executable, "-c", _CHILD], capture_output=True, text=True,
                          check=True)
    # The largest child so far: the runs are alike, so this is this run's peak or a sibling's.
    peak = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
    out = json.loads(done.stdout.strip().splitlines()[-1])
    if out["fell"]:
        raise RuntimeError("the knee-contact closed loop fell: its timing is not representative")
    return float(out["rtf"]), peak / 1024.0


def run() -> dict[str, dict]:
    rtfs, rss = [], []
    for _ in range(RUNS):
        rtf, peak_mb = _one_run()
        rtfs.append(rtf)
        rss.append(peak_mb)
    no_log = []
    for _ in range(RUNS):
        done = subprocess.run([sys.executable, "-c", _CHILD_NO_LOG], capture_output=True,
                              text=True, check=True)
        no_log.append(json.loads(done.stdout.strip().splitlines()[-1])["rtf"])
    return {
        "closed_loop_rtf_mujoco": {"value": float(np.median(no_log))},
        "closed_loop_rtf_mujoco_with_log": {"value": float(np.median(rtfs))},
        "closed_loop_peak_rss_mb": {"value": float(max(rss))},
    }
