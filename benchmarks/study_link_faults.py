"""Knee-contact through a lossy, jittery link emulated in simulation time (no real time).

`python -m benchmarks.study_link_faults [--seeds 1-10] [--loss 0.1] [--jitter 0.02]
[--set KEY=VALUE ...]`: per seed one knee-contact run (6.5 s: through the knee touch-down and
the CoM shift onto the knee) on MuJoCo with every sensor port and the joint command passing
through `LinkEmulator`: one packet per control period and direction, dropped with probability
`loss`, else delivered after a uniform 0..`jitter` delay (packets reorder when the jitter
exceeds the period); the receiver keeps the newest packet that arrived (as the hardware
interface keeps the newest sequence number). Prints per seed whether the robot fell (base
below 0.5 m or tilted over 30 deg) and the count.

What it is for: the hardware test of the same faults (tests/test_fault_closed_loop.py) runs
the real link in real time on a shared machine; this one isolates the controller's response
to the faults from the machine's speed and is deterministic per seed. It emulates only loss,
jitter and reordering (not the robot clock, holds on stale state or damaged packets).
Measured (2026-12-18, loss 0.1, jitter 20 ms): with the stabilizer's
orientation_reference planned, 4 falls in seeds 1-20 at 8 ms (6.15-6.5 s, after the knee's
touch-down) and 2 in 1-10 at 5 ms; with commanded (the default), 0 in 1-30 at 8 ms and 0 in
1-10 at 5 ms.
"""

from __future__ import annotations

import argparse

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder, LeafSystem

from mcc_drake.control.motion import load_motion
from mcc_drake.diagrams.controller import MakeControllerDiagram
from mcc_drake.diagrams.simulation import mujoco_robot_for
from mcc_drake.scenario import load_scenario

RECEIVE_STEP = 0.001  # [s] how often the receiving side looks for arrived packets


class LinkEmulator(LeafSystem):
    """One direction of the link for a vector signal (n,): every `period` [s] (at `offset`)
    a packet of the input is sent, lost with probability `loss` or delivered after
    U(0, jitter) [s]; the output is the newest (highest sequence) packet arrived so far.
    Abstract state: (next sequence number, newest delivered sequence, in-flight packets
    [(arrival time, sequence, value)]); discrete state: the delivered value."""

    def __init__(self, n: int, *, period: float, loss: float, jitter: float, seed: int,
                 offset: float = RECEIVE_STEP) -> None:
        super().__init__()
        self._period, self._loss, self._jitter, self._offset = period, loss, jitter, offset
        self._rng = np.random.default_rng(seed)
        self.signal_input = self.DeclareVectorInputPort("signal", n)
        self._value = self.DeclareDiscreteState(n)
        self._link = self.DeclareAbstractState(AbstractValue.Make((0, -1, ())))
        self.DeclarePeriodicUnrestrictedUpdateEvent(RECEIVE_STEP, 0.0, self._update)
        self.delivered_output = self.DeclareVectorOutputPort(
            "delivered", n, lambda c, o: o.SetFromVector(c.get_discrete_state(self._value)
                                                         .get_value()),
            prerequisites_of_calc={self.discrete_state_ticket(self._value)})

    def hold(self, context, value) -> None:
        """Start delivering `value` (the sender's initial output)."""
        context.SetDiscreteState(self._value, np.asarray(value, float))

    def _update(self, context, state) -> None:
        t = context.get_time()
        sequence, newest, flying = context.get_abstract_state(self._link).get_value()
        flying = list(flying)
        k = round((t - self._offset) / self._period)
        if abs(t - self._offset - k * self._period) < 1e-7:
            u_loss, u_delay = self._rng.random(2)
            if u_loss >= self._loss:
                flying.append((t + self._jitter * u_delay, sequence,
                               np.array(self.signal_input.Eval(context))))
            sequence += 1
        value = None
        for packet in [p for p in flying if p[0] <= t + 1e-9]:
            if packet[1] > newest:
                newest, value = packet[1], packet[2]
        flying = tuple(p for p in flying if p[0] > t + 1e-9)
        state.get_mutable_abstract_state(self._link).set_value((sequence, newest, flying))
        if value is not None:
            state.get_mutable_discrete_state(self._value).SetFromVector(value)


def one_run(seed: int, loss: float, jitter: float, overrides: list[str]) -> float | None:
    """Fall time [s] of one run, None when it stands."""
    scenario = load_scenario("knee-contact", ["duration=6.5", *overrides])
    period = scenario.controller.control_period
    motion = load_motion(scenario.motion_path())
    builder = DiagramBuilder()
    robot = builder.AddSystem(mujoco_robot_for(scenario, motion.initial_configuration()))
    controller = builder.AddSystem(MakeControllerDiagram(scenario, motion=motion))
    links = []
    for i in range(controller.num_input_ports()):
        port = controller.get_input_port(i)
        source = robot.GetOutputPort(port.get_name())
        # One loss/delay draw per state packet: every sensor port uses the same stream.
        link = builder.AddSystem(LinkEmulator(source.size(), period=period, loss=loss,
                                              jitter=jitter, seed=1000 * seed + 1))
        builder.Connect(source, link.signal_input)
        builder.Connect(link.delivered_output, port)
        links.append(link)
    command = builder.AddSystem(LinkEmulator(controller.GetOutputPort(
        "joint_position_command").size(), period=period, loss=loss, jitter=jitter,
        seed=1000 * seed + 2))
    builder.Connect(controller.GetOutputPort("joint_position_command"), command.signal_input)
    builder.Connect(command.delivered_output, robot.GetInputPort("joint_position_command"))
    links.append(command)
    diagram = builder.Build()
    simulator = Simulator(diagram)
    root = simulator.get_mutable_context()
    for link in links:
        context = link.GetMyMutableContextFromRoot(root)
        link.hold(context, link.signal_input.Eval(context))
    simulator.Initialize()
    robot_context = robot.GetMyContextFromRoot(root)
    t = 0.0
    while t < scenario.duration - 1e-9:
        t += 0.05
        simulator.AdvanceTo(t)
        pose = robot.GetOutputPort("true_base_pose").Eval(robot_context)  # [p, wxyz]
        x, y = pose[4], pose[5]
        tilt = np.degrees(np.arccos(np.clip(1.0 - 2.0 * (x * x + y * y), -1.0, 1.0)))
        if pose[2] < 0.5 or tilt > 30.0:
            return round(t, 2)
    return None


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", default="1-10", help="FIRST-LAST")
    parser.add_argument("--loss", type=float, default=0.1)
    parser.add_argument("--jitter", type=float, default=0.02)
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    args = parser.parse_args()
    first, last = (int(v) for v in args.seeds.split("-"))
    falls = 0
    for seed in range(first, last + 1):
        fell = one_run(seed, args.loss, args.jitter, args.set)
        falls += fell is not None
        print(f"seed {seed}: " + ("stands" if fell is None else f"fell at {fell} s"),
              flush=True)
    print(f"{falls} falls in {last - first + 1} runs ({' '.join(args.set) or 'defaults'})")


if __name__ == "__main__":
    main()
