"""The replayed knee controller against the warm DDP iteration, interleaved tick by tick.

    MCC_BENCH_CLOCK=cpu python -m benchmarks.interleaved_controller FILE.npz LABEL

FILE.npz: a `python -m benchmarks.check_replay record` recording. Each replayed controller
tick (bench_controller.replay: AdvanceTo + the command's Eval) is followed by one warm DDP
iteration (bench_mpc's N = 40 tick) timed with the same clock, so that both see the same
phase of a machine whose speed swings by up to 2x within minutes (one bench_mpc figure taken
minutes before the replay can be 50 % off). A second replay times the stages as
bench_controller does, again with one DDP iteration after each tick. Prints one JSON line:
"ddp" / "ddp_stages" (median DDP iteration [ms] of the tick / stage replay), "tick" and per
stage [median, p99] [ms] over the ticks from the controller start; divide by the matching
DDP median for the ratios of issue 15. For before / after comparisons run it alternately
with the two versions of the code on the same recording.
"""

from __future__ import annotations

import json
import sys

import numpy as np

from benchmarks import bench_controller as bc
from benchmarks.bench_mpc import _warm_tick
from benchmarks.harness import clock
from mcc_drake.control.centroidal_mpc import CentroidalMpc, CentroidalMpcConfig
from mcc_drake.scenario import load_scenario


def _stat(samples_ms) -> list[float]:
    return [float(np.median(samples_ms)), float(np.percentile(samples_ms, 99))]


def run(path: str, label: str) -> dict:
    data = np.load(path)
    names = [key[3:] for key in data.files if key.startswith("in:")]
    inputs = [{n: data[f"in:{n}"][k] for n in names} for k in range(data["commands"].shape[0])]
    period = float(data["period"])
    scenario = load_scenario(bc.SCENARIO)
    first = int(round(scenario.controller_start / period))
    ddp_tick = _warm_tick(CentroidalMpc(CentroidalMpcConfig()))
    for _ in range(20):
        ddp_tick()
    ddp: list[float] = []

    def one_ddp(_k=None) -> None:
        t0 = clock()
        ddp_tick()
        ddp.append(clock() - t0)

    times, _ = bc.replay(scenario, inputs, period, on_tick=one_ddp)
    out = {"label": label, "ddp": _stat(np.array(ddp[first:]) * 1e3)[0],
           "tick": _stat(times[first:] * 1e3)}
    timer, per_tick = bc._StageTimer(), []
    ddp.clear()

    def stage_tick(k) -> None:
        per_tick.append(timer.take())
        one_ddp()

    with bc.timed_declarations(timer):
        bc.replay(scenario, inputs, period, on_tick=stage_tick)
    out["ddp_stages"] = _stat(np.array(ddp[first:]) * 1e3)[0]
    for stage in sorted(set(bc.STAGES.values())):
        out[stage] = _stat(np.array([t.get(stage, 0.0) for t in per_tick[first:]]) * 1e3)
    return out


if __name__ == "__main__":
    if len(sys.argv) != 3:
        raise SystemExit("usage: python -m benchmarks.interleaved_controller FILE.npz LABEL")
    print(json.dumps(run(sys.argv[1], sys.argv[2])))
