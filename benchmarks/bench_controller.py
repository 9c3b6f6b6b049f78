"""One controller tick of the knee-contact scenario, whole and per stage, with closed-loop inputs.

Method: the closed loop (MakeMujocoSimDiagram, knee-contact) runs to END_TIME and the robot
outputs the controller reads are recorded after every 5 ms tick. At t_k Drake applies the
robot's unrestricted update (physics to t_k + period) before it computes the controller's
discrete updates, so those read the recording taken after tick k. The controller diagram
(MakeControllerDiagram) is then rebuilt alone and replayed on the recordings (initialized
on recording 0): at tick k its inputs are FixValue'd to recording k + 1, and
`Simulator.AdvanceTo(t_k + period)` runs every stage's periodic update at t_k, followed by
one Eval of `joint_position_command` (what the robot reads). The replay is the closed loop's
controller exactly (checked: its commands must equal the closed loop's), so each tick sees
the inputs and state it sees in the closed loop: standing, the CoM shift, the foot lift, the
knee touch-down and the balance on the knee.

`controller_tick`: the time of AdvanceTo + Eval (FixValue excluded) over the ticks from
controller_start to END_TIME (N = 40, one warm DDP iteration per tick).

`stage_<name>`: a second replay with every LeafSystem callback (periodic update handlers and
output calcs, wrapped when the systems declare them) timed exclusively (time spent in the
callbacks of other stages that a callback evaluates through its inputs is attributed to
those stages), summed per stage and per tick. The stage times omit the framework's event
dispatch and cache bookkeeping between callbacks; `controller_tick` includes them.
"""

from __future__ import annotations

import contextlib
import time
from collections import defaultdict

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import LeafSystem

from benchmarks.harness import clock
from mcc_drake.diagrams.controller import MakeControllerDiagram
from mcc_drake.diagrams.simulation import MakeMujocoSimDiagram
from mcc_drake.scenario import load_scenario

SCENARIO = "knee-contact"
# [s] end of the recorded closed loop: past the knee touch-down (~6.3 s), into the balance.
END_TIME = 7.5

# Stage name of each controller LeafSystem class (TactileArray, SheetHealth, ContactEstimator
# and TactileCalibrator are the tactile pipeline of every sheet: a sheet without a contact
# estimator has only its calibrator; the F/T converter and the collector of the measured
# wrenches for the touch-down detection are reported on their own).
STAGES = {
    "ContactSequence": "contact_sequence",
    "ContactRegionUpdate": "region_update",
    "StateEstimator": "estimator",
    "CentroidalMpcSystem": "mpc",
    "CentroidalStabilizerSystem": "stabilizer",
    "WrenchDistributorSystem": "distributor",
    "DampingController": "damping",
    "TactileArray": "tactile",
    "ContactEstimator": "tactile",
    "TactileCalibrator": "tactile",
    "SheetHealth": "tactile",
    "ContactWrenchCollector": "contact_wrench_collector",
    "WholeBodyIK": "ik",
    "FootWrenchConverter": "foot_wrench_converter",
    "DisturbanceObserver": "disturbance_observer",
}


def record_closed_loop(scenario, end_time: float) -> tuple[list[dict], np.ndarray, float]:
    """Robot outputs the controller reads, after Initialize and after each tick (k period),
    and the closed loop's command at the same instants."""
    diagram = MakeMujocoSimDiagram(scenario)
    controller = diagram.controller
    names = [controller.get_input_port(i).get_name() for i in range(controller.num_input_ports())]
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    robot_context = diagram.robot.GetMyContextFromRoot(context)
    period = scenario.controller.control_period
    command_port = diagram.GetOutputPort("joint_position_command")
    inputs, commands = [], []
    simulator.Initialize()
    for k in range(int(round(end_time / period)) + 1):
        if k > 0:
            simulator.AdvanceTo(k * period)
        inputs.append({n: np.array(diagram.robot.GetOutputPort(n).Eval(robot_context))
                       for n in names})
        commands.append(np.array(command_port.Eval(context)))
    return inputs, np.array(commands), period


def replay(scenario, inputs: list[dict], period: float, on_tick=None, *,
           paced: bool = False) -> tuple[np.ndarray, list]:
    """The controller alone on recorded inputs; returns (tick wall times [s] (K,), commands
    after each tick). on_tick(k) is called after each timed tick.
    paced: as on a robot, each tick starts one period after the previous one (the loop sleeps
    the rest of the period), the MPC's prefetch is started after each tick (with
    controller.mpc_prefetch on) and the tick is timed by the wall clock (the prefetch's worker
    thread runs during the sleep and alongside the next tick)."""
    controller = MakeControllerDiagram(scenario)
    simulator = Simulator(controller)
    context = simulator.get_mutable_context()
    mpc = controller.parts.mpc
    mpc_context = mpc.GetMyContextFromRoot(context)
    tick_clock = time.perf_counter if paced else clock
    ports = [(controller.GetInputPort(n), n) for n in inputs[0]]
    command_port = controller.GetOutputPort("joint_position_command")
    for port, name in ports:
        port.FixValue(context, inputs[0][name])
    simulator.Initialize()
    times, commands = np.empty(len(inputs) - 1), [command_port.Eval(context).copy()]
    for k in range(len(inputs) - 1):
        for port, name in ports:  # the robot's update at t_k runs first (see the docstring)
            port.FixValue(context, inputs[k + 1][name])
        t0 = tick_clock()
        simulator.AdvanceTo((k + 1) * period)
        command = command_port.Eval(context)
        times[k] = tick_clock() - t0
        commands.append(command.copy())
        if paced:
            mpc.prefetch(mpc_context)
            time.sleep(max(t0 + period - time.perf_counter(), 0.0))
        if on_tick is not None:
            on_tick(k)
    mpc.close_prefetch()
    return times, commands


class _StageTimer:
    """Exclusive wall time per stage of every wrapped callback, accumulated until take()."""

    def __init__(self) -> None:
        self.totals: dict[str, float] = defaultdict(float)
        self._stack: list[list] = []  # [stage, start, time of nested callbacks]

    def wrap(self, stage: str, fn):
        def timed(*args, **kwargs):
            frame = [stage, clock(), 0.0]
            self._stack.append(frame)
            try:
                return fn(*args, **kwargs)
            finally:
                elapsed = clock() - frame[1]
                self._stack.pop()
                self.totals[stage] += elapsed - frame[2]
                if self._stack:
                    self._stack[-1][2] += elapsed

        return timed

    def take(self) -> dict[str, float]:
        out, self.totals = dict(self.totals), defaultdict(float)
        return out


# LeafSystem declaration methods and the position / keyword of their callback argument.
_DECLARATIONS = {
    "DeclareVectorOutputPort": (2, "calc"),
    "DeclareAbstractOutputPort": (2, "calc"),
    "DeclarePeriodicDiscreteUpdateEvent": (2, "update"),
    "DeclarePeriodicUnrestrictedUpdateEvent": (2, "update"),
}


@contextlib.contextmanager
def timed_declarations(timer: _StageTimer):
    """While active, the callbacks that STAGES' systems declare are wrapped by `timer`."""
    originals = {name: getattr(LeafSystem, name) for name in _DECLARATIONS}

    def patched(name, original):
        index, keyword = _DECLARATIONS[name]

        def declare(self, *args, **kwargs):
            stage = STAGES.get(type(self).__name__)
            if stage is not None:
                if keyword in kwargs:
                    kwargs[keyword] = timer.wrap(stage, kwargs[keyword])
                elif len(args) > index:
                    args = (*args[:index], timer.wrap(stage, args[index]), *args[index + 1:])
            return original(self, *args, **kwargs)

        return declare

    try:
        for name, original in originals.items():
            setattr(LeafSystem, name, patched(name, original))
        yield
    finally:
        for name, original in originals.items():
            setattr(LeafSystem, name, original)


def _figure(samples_s: np.ndarray) -> dict:
    ms = np.asarray(samples_s) * 1e3
    return {"median_ms": float(np.median(ms)), "p99_ms": float(np.percentile(ms, 99)),
            "n": int(len(ms))}


def run() -> dict[str, dict]:
    scenario = load_scenario(SCENARIO)
    inputs, closed_loop_commands, period = record_closed_loop(scenario, END_TIME)
    times, commands = replay(scenario, inputs, period)
    if not np.array_equal(np.array(commands), closed_loop_commands):
        raise RuntimeError("the controller replay does not reproduce the closed loop's commands")
    first = int(round(scenario.controller_start / period))  # ticks after the controller start
    figures = {"controller_tick": _figure(times[first:])}

    # The tick's critical path with the MPC prefetched in a worker thread, paced at the
    # control period as on a robot (wall clock): the same commands.
    prefetched = load_scenario(SCENARIO, ["controller.mpc_prefetch=on"])
    paced_times, paced_commands = replay(prefetched, inputs, period, paced=True)
    if not np.array_equal(np.array(paced_commands), closed_loop_commands):
        raise RuntimeError("the prefetched replay does not reproduce the closed loop's commands")
    figures["controller_tick_prefetched_paced"] = _figure(paced_times[first:])

    timer = _StageTimer()
    per_tick: list[dict[str, float]] = []
    with timed_declarations(timer):  # the replay builds its controller inside
        replay(scenario, inputs, period, on_tick=lambda k: per_tick.append(timer.take()))
    for stage in sorted(set(STAGES.values())):
        samples = np.array([tick.get(stage, 0.0) for tick in per_tick[first:]])
        figures[f"stage_{stage}"] = _figure(samples)
    return figures

