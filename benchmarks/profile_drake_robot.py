"""Where the Drake robot's time goes per 5 ms control period, controller excluded.

`python -m benchmarks.profile_drake_robot record PATH [--duration S]`: one knee-contact closed
loop on Drake; after every tick it stores the robot's state (time, plant state, CommandHold's
held command, the IMU's samples) in PATH (.npz). ~0.3x real time.

`python -m benchmarks.profile_drake_robot replay PATH [--window K0:K1 ...] [--reads]`: for
each window of ticks, a standalone DrakeRobot (same scenario) is set to the recorded state of
tick K0 and stepped alone with the recorded commands (the controller's decisions replayed:
the trajectory is the closed loop's, deterministic). Per period it times

- `advance`: Simulator.AdvanceTo(t + 5 ms) of the robot, no output read (the plant's five
  discrete updates + the small per-period events, PlantPushes at each step);
- `reads`: every robot output evaluated once (as the controller does): joint encoders, IMU,
  foot F/T, tactile sheets (pressure-field cells), ground truth;
- `geometry`: SceneGraph's hydroelastic contact surfaces at the period's state alone
  (QueryObject.ComputeContactSurfacesWithFallback, the geometry part of one plant step);
- `plant_step`: the plant alone (no DrakeRobot systems around it: a diagram of the plant and
  scene graph with the desired state fixed) stepped 1 ms from the period's state.

and prints medians [ms] per window, with the contact configuration (which links touch).
The replay's final plant state is checked against the recording (the replay is exact).

`python -m benchmarks.profile_drake_robot floor PATH`: the bare plant's 1 ms step by contact
configuration (standing, one foot, knee + foot, lifted clear of any contact).
Times are CPU time of this process (MCC_BENCH_CLOCK=wall: wall time).
"""

from __future__ import annotations

import argparse
import functools
import os
import time

import numpy as np
from pydrake.geometry import HydroelasticContactRepresentation
from pydrake.systems.analysis import Simulator

from mcc_drake.control.motion import load_motion
from mcc_drake.diagrams.simulation import MakeDrakeSimDiagram, drake_robot_config
from mcc_drake.scenario import load_scenario
from mcc_drake.sim.drake_robot import DrakeRobot

# CPU time of this process by default (the machine is shared: wall time counts the waits);
# MCC_BENCH_CLOCK=wall for wall time.
_clock = time.perf_counter if os.environ.get("MCC_BENCH_CLOCK") == "wall" else time.process_time


def _scenario(duration: float | None = None, overrides=()):
    args = ["sim.backend=drake", *overrides]
    if duration is not None:
        args.append(f"duration={duration}")
    return load_scenario("knee-contact", args)


def _robot_parts(robot: DrakeRobot):
    hold = robot.GetSubsystemByName("command_hold")
    imu = robot.GetSubsystemByName("imu")
    return hold, imu


def record(path: str, duration: float) -> None:
    scenario = _scenario(duration)
    diagram = MakeDrakeSimDiagram(scenario)
    robot = diagram.robot
    hold, imu = _robot_parts(robot)
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    simulator.Initialize()
    period = scenario.controller.control_period
    steps = int(round(duration / period))
    rows = {"t": [], "x": [], "held": [], "imu": []}
    wall = time.perf_counter()
    for k in range(steps):
        simulator.AdvanceTo((k + 1) * period)
        pc = robot.plant.GetMyContextFromRoot(context)
        rows["t"].append(context.get_time())
        rows["x"].append(robot.plant.GetPositionsAndVelocities(pc).copy())
        rows["held"].append(hold.GetMyContextFromRoot(context).get_discrete_state(0)
                            .value().copy())
        rows["imu"].append(imu.GetMyContextFromRoot(context).get_discrete_state(0)
                           .value().copy())
    wall = time.perf_counter() - wall
    np.savez(path, **{k: np.asarray(v) for k, v in rows.items()}, duration=duration)
    print(f"recorded {steps} ticks ({duration} s) in {wall:.1f} s: rtf {duration / wall:.3f}")


def _contact_config(robot: DrakeRobot, context) -> str:
    summary = robot.GetSubsystemByName("readout").summary(
        robot.GetSubsystemByName("readout").GetMyContextFromRoot(context))
    return "+".join(summary["true_contact_bodies"]) or "none"


class Replay:
    """A standalone DrakeRobot of the recorded scenario, set to recorded ticks."""

    def __init__(self, rec, overrides=()):
        scenario = _scenario(overrides=overrides)
        motion = load_motion(scenario.motion_path())
        self.rec = rec
        self.period = scenario.controller.control_period
        self.robot = DrakeRobot(scenario.scene, scene_params=scenario.scene_parameters(),
                                config=drake_robot_config(scenario),
                                q_initial=motion.initial_configuration())
        self.hold, self.imu = _robot_parts(self.robot)
        self.simulator = Simulator(self.robot)
        self.context = self.simulator.get_mutable_context()
        self.command = self.robot.get_input_port(0).FixValue(self.context, np.zeros(32))
        self.ports = [self.robot.get_output_port(i)
                      for i in range(self.robot.num_output_ports())]
        plant = self.robot.plant
        self.plant_context = plant.GetMyMutableContextFromRoot(self.context)

    def set_tick(self, k: int) -> None:
        rec, plant = self.rec, self.robot.plant
        self.context.SetTime(float(rec["t"][k]))
        plant.SetPositionsAndVelocities(self.plant_context, rec["x"][k])
        self.hold.GetMyMutableContextFromRoot(self.context).SetDiscreteState(0, rec["held"][k])
        self.imu.GetMyMutableContextFromRoot(self.context).SetDiscreteState(0, rec["imu"][k])
        self.simulator.Initialize()

    def run(self, k0: int, k1: int, reads: bool = True) -> dict:
        """Step ticks k0 .. k1 - 1 (set to tick k0 - 1's recorded state)."""
        self.set_tick(k0 - 1)
        advance, read = [], []
        for k in range(k0, k1):
            self.command.GetMutableData().get_mutable_value().SetFromVector(self.rec["held"][k])
            t0 = _clock()
            self.simulator.AdvanceTo(self.rec["t"][k])
            t1 = _clock()
            if reads:
                for port in self.ports:
                    port.Eval(self.context)
            t2 = _clock()
            advance.append(t1 - t0)
            read.append(t2 - t1)
        x_end = self.robot.plant.GetPositionsAndVelocities(self.plant_context)
        return {"advance": np.array(advance), "reads": np.array(read),
                "replay_error": float(np.max(np.abs(x_end - self.rec["x"][k1 - 1]))),
                "contacts": _contact_config(self.robot, self.context)}

    def geometry(self, k0: int, k1: int) -> np.ndarray:
        plant, out = self.robot.plant, []
        for k in range(k0, k1):
            plant.SetPositionsAndVelocities(self.plant_context, self.rec["x"][k])
            query = plant.get_geometry_query_input_port().Eval(self.plant_context)
            t0 = _clock()
            query.ComputeContactSurfacesWithFallback(HydroelasticContactRepresentation.kPolygon)
            out.append(_clock() - t0)
        return np.array(out)

    def surfaces(self, k: int) -> list[tuple[str, int]]:
        """(body pair, number of faces) of every hydroelastic surface at tick k."""
        plant = self.robot.plant
        plant.SetPositionsAndVelocities(self.plant_context, self.rec["x"][k])
        query = plant.get_geometry_query_input_port().Eval(self.plant_context)
        surfaces, _ = query.ComputeContactSurfacesWithFallback(
            HydroelasticContactRepresentation.kPolygon)
        inspector = query.inspector()
        out = []
        for s in surfaces:
            names = "/".join(inspector.GetName(g) for g in (s.id_M(), s.id_N()))
            out.append((names, s.num_faces()))
        return out


@functools.lru_cache(maxsize=4)
def _bare_plant(overrides=()):
    """(simulator, plant, plant context, desired-state FixedInputPortValue, time step) of the
    scenario's plant and scene graph alone (DrakeRobot's plant set-up, no other system)."""
    from pydrake.multibody.plant import AddMultibodyPlant, MultibodyPlantConfig
    from pydrake.systems.framework import DiagramBuilder

    from mcc_drake.models import jvrc1
    from mcc_drake.models.drake_model import add_jvrc1, add_scene
    from mcc_drake.models.tactile_layout import TACTILE_SHEETS
    from mcc_drake.sim.drake_robot import apply_contact_options, skin_links

    scenario = _scenario(overrides=overrides)
    cfg = drake_robot_config(scenario)
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlant(MultibodyPlantConfig(
        time_step=cfg.time_step, contact_model="hydroelastic_with_fallback",
        discrete_contact_approximation=cfg.contact.approximation,
        contact_surface_representation="polygon", use_sampled_output_ports=True), builder)
    robot = add_jvrc1(plant, scene_graph)
    for name in jvrc1.JOINT_NAMES:
        plant.GetJointActuatorByName(name, robot).set_effort_limit(np.inf)
    add_scene(plant, scenario.scene, scene_params=scenario.scene_parameters())
    apply_contact_options(plant, scene_graph, robot, cfg.contact, skin_links(TACTILE_SHEETS))
    plant.Finalize()
    diagram = builder.Build()
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    pc = plant.GetMyMutableContextFromRoot(context)
    desired = plant.get_desired_state_input_port(robot).FixValue(pc, np.zeros(64))
    return simulator, plant, pc, desired, cfg.time_step


def plant_step_alone(rec, ticks, overrides=()) -> np.ndarray:
    """Wall time [s] of one 1 ms step of the bare plant (plant + scene graph, desired state
    fixed to the held command), the mean of 5 steps from each recorded tick's state."""
    simulator, plant, pc, desired, h = _bare_plant(tuple(overrides))
    context = simulator.get_mutable_context()
    out = []
    for k in ticks:
        context.SetTime(float(rec["t"][k]))
        plant.SetPositionsAndVelocities(pc, rec["x"][k])
        desired.GetMutableData().get_mutable_value().SetFromVector(
            np.concatenate([rec["held"][k], np.zeros(32)]))
        simulator.Initialize()
        t0 = _clock()
        simulator.AdvanceTo(float(rec["t"][k]) + 5 * h)
        out.append((_clock() - t0) / 5)
    return np.array(out)


def plant_floor(path: str, overrides=()) -> None:
    """The bare plant's 1 ms step [ms CPU] by contact configuration: from the recorded
    states of three phases of the knee run, and from the standing states lifted 1 m (no
    contact: the step's cost without any contact constraint or contact surface)."""
    from pydrake.geometry import HydroelasticContactRepresentation as Rep

    rec = dict(np.load(path))
    simulator, plant, pc, desired, h = _bare_plant(tuple(overrides))
    context = simulator.get_mutable_context()
    robot = plant.GetModelInstanceByName("jvrc1")
    n = len(rec["t"])
    phases = [("standing", range(100, min(400, n), 3), 0.0),
              ("t 5.0-5.5 s", range(1000, min(1100, n)), 0.0),
              ("knee", range(1400, min(1700, n), 3), 0.0),
              ("lifted 1 m, no contact", range(100, min(400, n), 3), 1.0)]
    for name, ticks, lift in phases:
        steps, contacts = [], None
        for k in ticks:
            context.SetTime(float(rec["t"][k]))
            plant.SetPositionsAndVelocities(pc, rec["x"][k])
            if lift:
                q = plant.GetPositions(pc, robot).copy()
                q[6] += lift  # Drake floating base q = [quat wxyz, p_WB]
                plant.SetPositions(pc, robot, q)
            if contacts is None:
                query = plant.get_geometry_query_input_port().Eval(pc)
                surfaces, points = query.ComputeContactSurfacesWithFallback(Rep.kPolygon)
                contacts = ", ".join(f"{query.inspector().GetName(s.id_M())} {s.num_faces()}"
                                     " faces" for s in surfaces) or "none"
                contacts += f"; {len(points)} point pairs"
            desired.GetMutableData().get_mutable_value().SetFromVector(
                np.concatenate([rec["held"][k], np.zeros(32)]))
            simulator.Initialize()
            t0 = _clock()
            simulator.AdvanceTo(float(rec["t"][k]) + 5 * h)
            steps.append((_clock() - t0) / 5)
        s = 1e3 * np.array(steps)
        print(f"{name:24s} median {np.median(s):.3f}  p10 {np.percentile(s, 10):.3f}  min "
              f"{s.min():.3f} ms per 1 ms step (n={len(s)})  [{contacts}]")


def _ms(a: np.ndarray) -> str:
    return f"{1e3 * np.median(a):6.3f}"


def replay(path: str, windows: list[str], overrides=()) -> None:
    rec = dict(np.load(path))
    rep = Replay(rec, overrides)
    period = rep.period
    print(f"{'window':>13} {'contacts':>36} {'advance':>8} {'reads':>7} {'geom':>7} "
          f"{'plant1ms':>8} {'robot/T':>7} replay_err")
    for w in windows:
        k0, k1 = (int(s) for s in w.split(":"))
        r = rep.run(k0, k1)
        geom = rep.geometry(k0, k1)
        step = plant_step_alone(rec, range(k0, k1, max(1, (k1 - k0) // 20)), overrides)
        per = np.median(r["advance"] + r["reads"])
        print(f"{rec['t'][k0]:5.2f}-{rec['t'][k1 - 1]:5.2f} s {r['contacts']:>36} "
              f"{_ms(r['advance'])} {_ms(r['reads'])} {_ms(geom)} {_ms(step)} "
              f"{per / period:7.3f} {r['replay_error']:.1e}")
        for names, faces in rep.surfaces(k0):
            print(f"{'':>16} surface {names}: {faces} faces")


def main() -> int:
    parser = argparse.ArgumentParser()
    sub = parser.add_subparsers(dest="cmd", required=True)
    p = sub.add_parser("record")
    p.add_argument("path")
    p.add_argument("--duration", type=float, default=9.0)
    p = sub.add_parser("floor")
    p.add_argument("path")
    p.add_argument("--set", action="append", default=[], help="scenario override")
    p = sub.add_parser("replay")
    p.add_argument("path")
    p.add_argument("--window", action="append", default=None)
    p.add_argument("--set", action="append", default=[], help="scenario override")
    args = parser.parse_args()
    if args.cmd == "record":
        record(args.path, args.duration)
    elif args.cmd == "floor":
        plant_floor(args.path, args.set)
    else:
        windows = args.window or ["100:160", "700:760", "1400:1460", "1700:1760"]
        replay(args.path, windows, args.set)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
