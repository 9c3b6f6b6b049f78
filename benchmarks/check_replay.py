"""Replay a recorded knee run through the controller and state the largest command difference.

    python -m benchmarks.check_replay record FILE.npz   # closed loop to END_TIME: the robot
                                                        # outputs the controller read + commands
    python -m benchmarks.check_replay check FILE.npz    # this code's controller on those inputs

`record` runs the knee-contact closed loop (bench_controller.record_closed_loop: the inputs
after Initialize and after every 5 ms tick, and the command at the same instants) and saves
them. `check` rebuilds the controller of the code on the path, replays it on the recorded
inputs (bench_controller.replay) and prints the largest |command difference| [rad] against
the recorded commands, overall and from the knee touch-down on. Record with one version of the
code and check with another to show that a change leaves the commands unchanged (to rounding).
"""

from __future__ import annotations

import sys

import numpy as np

from benchmarks.bench_controller import END_TIME, SCENARIO, record_closed_loop, replay
from mcc_drake.scenario import load_scenario


def record(path: str) -> None:
    scenario = load_scenario(SCENARIO)
    inputs, commands, period = record_closed_loop(scenario, END_TIME)
    arrays = {f"in:{name}": np.stack([tick[name] for tick in inputs]) for name in inputs[0]}
    np.savez_compressed(path, commands=commands, period=period, **arrays)
    print(f"recorded {len(inputs)} ticks of {SCENARIO} to {path}")


def check(path: str) -> float:
    data = np.load(path)
    names = [key[3:] for key in data.files if key.startswith("in:")]
    ticks = data["commands"].shape[0]
    inputs = [{name: data[f"in:{name}"][k] for name in names} for k in range(ticks)]
    _, commands = replay(load_scenario(SCENARIO), inputs, float(data["period"]))
    diff = np.abs(np.array(commands) - data["commands"])
    worst = float(diff.max())
    k = int(np.unravel_index(np.argmax(diff), diff.shape)[0])
    print(f"{ticks} ticks replayed: largest |command difference| {worst:.3e} rad "
          f"(tick {k}, t = {k * float(data['period']):.3f} s); "
          f"identical ticks {int((diff.max(axis=1) == 0.0).sum())}/{ticks}")
    return worst


if __name__ == "__main__":
    if len(sys.argv) != 3 or sys.argv[1] not in ("record", "check"):
        raise SystemExit("usage: python -m benchmarks.check_replay record|check FILE.npz")
    record(sys.argv[2]) if sys.argv[1] == "record" else check(sys.argv[2])
