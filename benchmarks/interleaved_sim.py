"""The simulated robot's tick against the warm DDP iteration, interleaved tick by tick.

    MCC_BENCH_CLOCK=cpu python -m benchmarks.interleaved_sim LABEL [TICKS [RECORDING]]

bench_sim's `mujoco_robot_tick` (the standing JVRC1 on the flat floor, one 5 ms period of
MujocoRobot through Simulator.AdvanceTo) and, with RECORDING (a `check_sim_readout record`
file), the read-out `MujocoRobot._measure` at its recorded knee-run states with a contact
other than the feet (the knee sheet on the block), each followed by one warm DDP iteration
(bench_mpc's N = 40 tick) timed with the same clock, so that both see the same phase of a
machine whose speed swings by up to 2x. Prints one JSON line: "ddp" (median DDP iteration
[ms]), "tick" / "knee_measure" [median, p99] [ms] and their ratios to the DDP median. For
before / after comparisons run it alternately with the two versions of the code
(PYTHONPATH).
"""

from __future__ import annotations

import json
import sys

import numpy as np
from pydrake.systems.analysis import Simulator

from benchmarks.bench_mpc import _warm_tick
from benchmarks.harness import clock
from mcc_drake.control.centroidal_mpc import CentroidalMpc, CentroidalMpcConfig
from mcc_drake.sim.mujoco_robot import MujocoRobot, MujocoRobotConfig, _build_model


def _stat(samples_ms) -> list[float]:
    return [float(np.median(samples_ms)), float(np.percentile(samples_ms, 99))]


def _knee_states(path: str) -> tuple[MujocoRobot, list]:
    """The robot of check_sim_readout's knee run and its recorded states with a contact
    other than the feet (the knee sheet on the block)."""
    import pickle

    from benchmarks.check_sim_readout import _FEET, _scenario
    from mcc_drake.run_backends import SimulationBackend

    with open(path, "rb") as f:
        records = pickle.load(f)
    robot = SimulationBackend(_scenario(8.0)).build().robot
    return robot, [r for r in records if set(r[5]["true_contact_wrenches"]) - set(_FEET)]


def _measures(robot: MujocoRobot, records: list, one_ddp) -> list:
    import mujoco

    times = []
    for state, t_tick, imu_sum, samples, _, _ in records:
        mujoco.mj_setState(robot._model, robot._data, state, mujoco.mjtState.mjSTATE_INTEGRATION)
        t0 = clock()
        robot._measure(t_tick, imu_sum, samples)
        times.append(clock() - t0)
        one_ddp()
    return times


def _ticks(simulator: Simulator, period: float, ticks: int, one_ddp, reset=None) -> list:
    times = []
    for _ in range(ticks):
        if reset is not None:
            reset()
        t0 = clock()
        simulator.AdvanceTo(simulator.get_context().get_time() + period)
        times.append(clock() - t0)
        one_ddp()
    return times


def run(label: str, ticks: int = 600, recording: str | None = None) -> dict:
    ddp_tick = _warm_tick(CentroidalMpc(CentroidalMpcConfig()))
    for _ in range(20):
        ddp_tick()
    ddp: list[float] = []

    def one_ddp() -> None:
        t0 = clock()
        ddp_tick()
        ddp.append(clock() - t0)

    robot = MujocoRobot(model=_build_model("flat", None, None), config=MujocoRobotConfig())
    simulator = Simulator(robot)
    simulator.AdvanceTo(0.5)  # settle on the feet, as bench_sim
    period = robot.config.control_period
    _ticks(simulator, period, 20, lambda: None)
    flat = np.array(_ticks(simulator, period, ticks, one_ddp)) * 1e3
    knee = None
    if recording is not None:
        knee_robot, records = _knee_states(recording)
        _measures(knee_robot, records[:20], lambda: None)
        knee = np.array(_measures(knee_robot, records, one_ddp)) * 1e3
    ddp_ms = float(np.median(ddp)) * 1e3
    out = {"label": label, "ddp": ddp_ms, "tick": _stat(flat)}
    out["ratio_tick"] = out["tick"][0] / ddp_ms
    if knee is not None:
        out["knee_measure"] = _stat(knee)
        out["ratio_knee_measure"] = out["knee_measure"][0] / ddp_ms
    return out


if __name__ == "__main__":
    if len(sys.argv) not in (2, 3, 4):
        raise SystemExit("usage: python -m benchmarks.interleaved_sim LABEL [TICKS [RECORDING]]")
    ticks = int(sys.argv[2]) if len(sys.argv) > 2 else 600
    print(json.dumps(run(sys.argv[1], ticks, sys.argv[3] if len(sys.argv) > 3 else None)))
