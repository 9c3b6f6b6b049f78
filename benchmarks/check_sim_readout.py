"""Record, then check, the simulated robot's read-out at the states of a closed-loop knee run.

    python -m benchmarks.check_sim_readout record FILE [DURATION]
    python -m benchmarks.check_sim_readout check FILE [DURATION]

`record` runs the knee-contact closed loop (2 N tactile noise) and stores, at every 4th tick
and at every tick with a contact other than the feet, the MuJoCo state before
`MujocoRobot._measure` and everything it returned. `check` rebuilds the robot with the
current code, puts it in each recorded state, measures again and prints the largest
differences of the output vector and of the true contact wrenches and cell forces: the
regression check for changes to the read-out (mcc_drake/sim/), as `check_replay` is for the
controller. The set of touching bodies must be the same at every state.
"""

from __future__ import annotations

import pickle
import sys

import mujoco
import numpy as np

from mcc_drake.run import run_loop
from mcc_drake.run_backends import SimulationBackend
from mcc_drake.scenario import load_scenario
from mcc_drake.sim import mujoco_robot

_SPEC = mujoco.mjtState.mjSTATE_INTEGRATION
_FEET = ("left_foot", "right_foot")


def _scenario(duration: float):
    return load_scenario("knee-contact", [f"duration={duration}", "sim.tactile_noise=2.0"])


def record(path: str, duration: float) -> None:
    records = []
    measure = mujoco_robot.MujocoRobot._measure

    def recording(self, t_tick, imu_sum=None, imu_samples=0):
        state = np.empty(mujoco.mj_stateSize(self._model, _SPEC))
        mujoco.mj_getState(self._model, self._data, state, _SPEC)
        out, contacts = measure(self, t_tick, imu_sum, imu_samples)
        if t_tick % 4 == 0 or set(contacts["true_contact_wrenches"]) - set(_FEET):
            records.append((state, t_tick, None if imu_sum is None else imu_sum.copy(),
                            imu_samples, out.copy(), dict(contacts)))
        return out, contacts

    mujoco_robot.MujocoRobot._measure = recording
    try:
        scenario = _scenario(duration)
        run_loop(scenario, SimulationBackend(scenario), None, record_html=False, plots=False)
    finally:
        mujoco_robot.MujocoRobot._measure = measure
    with open(path, "wb") as f:
        pickle.dump(records, f)
    print(f"recorded {len(records)} states to {path}")


def check(path: str, duration: float) -> int:
    with open(path, "rb") as f:
        records = pickle.load(f)
    robot = SimulationBackend(_scenario(duration)).build().robot
    worst_out = worst_truth = 0.0
    for state, t_tick, imu_sum, samples, out, contacts in records:
        mujoco.mj_setState(robot._model, robot._data, state, _SPEC)
        new_out, new = robot._measure(t_tick, imu_sum, samples)
        worst_out = max(worst_out, float(np.max(np.abs(new_out - out))))
        if tuple(new["true_contact_bodies"]) != tuple(contacts["true_contact_bodies"]):
            print(f"tick {t_tick}: touching bodies {new['true_contact_bodies']} != "
                  f"{contacts['true_contact_bodies']}")
            return 1
        for key in ("true_contact_wrenches", "true_tactile_forces"):
            for name, value in contacts[key].items():
                worst_truth = max(worst_truth, float(np.max(np.abs(new[key][name] - value))))
    print(f"{len(records)} states: largest output difference {worst_out:.3g}, "
          f"true wrenches / cell forces {worst_truth:.3g}")
    return 0


def main() -> int:
    if len(sys.argv) < 3 or sys.argv[1] not in ("record", "check"):
        print(__doc__)
        return 2
    duration = float(sys.argv[3]) if len(sys.argv) > 3 else 8.0
    if sys.argv[1] == "record":
        record(sys.argv[2], duration)
        return 0
    return check(sys.argv[2], duration)


if __name__ == "__main__":
    sys.exit(main())
