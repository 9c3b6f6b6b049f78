"""Closed-loop builders: the controller diagram connected to a robot-side system.

Every robot-side system (MujocoRobot, DrakeRobot, the hardware interface) has the ports of
docs/INTERFACES.md, so `ConnectRobotAndController` wires any of them by port name.
"""

import dataclasses

import numpy as np
from pydrake.systems.framework import Diagram, DiagramBuilder

from mcc_drake.control.motion import load_motion
from mcc_drake.diagrams.controller import ControllerDiagram, MakeControllerDiagram
from mcc_drake.errors import ConfigError
from mcc_drake.models import mujoco_model
from mcc_drake.models.tactile_layout import TACTILE_SHEETS
from mcc_drake.scenario import Scenario, tactile_cells
from mcc_drake.sim.disturbance import ExternalForce
from mcc_drake.sim.mujoco_robot import MujocoRobot, MujocoRobotConfig
from mcc_drake.sim.mujoco_robot_index import RobotIndex
from mcc_drake.sim.mujoco_tactile import TactileSimConfig
from mcc_drake.sim.robot_config import SensorNoiseConfig
from mcc_drake.systems.sample_clock import SampleClock


class ClosedLoopDiagram(Diagram):
    """Robot + controller; `robot` and `controller` are the two subsystems, `sample_clock`
    (SampleClock at the control period) is where a run logger hooks in."""

    robot: object
    controller: ControllerDiagram
    sample_clock: SampleClock


def disturbances_of(scenario: Scenario) -> list[ExternalForce]:
    """The scenario's pushes with their default start times resolved."""
    out = []
    for push, (start, end) in zip(scenario.pushes, scenario.push_times(), strict=True):
        out.append(ExternalForce(body=push.body, start=start, duration=end - start,
                                 force_W=list(push.force), point_B=list(push.point)))
    return out


def tactile_sim_config(scenario: Scenario) -> TactileSimConfig:
    """The simulated sheets' sensor model from sim.tactile_noise and the sim fault options
    (dead, stuck, biased cells, per-cell gain error), one model per faulty sheet."""
    sim = scenario.sim
    tactile = TactileSimConfig()
    tactile.sensor.noise_std = sim.tactile_noise / tactile.calibration.gain
    dead = tactile_cells("sim.dead_cells", sim.dead_cells)
    stuck = tactile_cells("sim.stuck_cells", sim.stuck_cells)
    biased = tactile_cells("sim.biased_cells", sim.biased_cells)
    # The gain errors are a property of the sheet, drawn once per run from its own stream.
    gain_rng = np.random.default_rng([sim.seed, 14])
    for name, sheet in TACTILE_SHEETS.items():
        gains = (gain_rng.uniform(1.0 - sim.tactile_gain_error, 1.0 + sim.tactile_gain_error,
                                  sheet.num_cells) if sim.tactile_gain_error > 0.0 else None)
        if name in dead or name in stuck or name in biased or gains is not None:
            tactile.sheet_sensors[name] = dataclasses.replace(
                tactile.sensor, dead_cells=dead.get(name, []), stuck_cells=stuck.get(name, []),
                bias_cells=biased.get(name, []), bias_force=sim.tactile_bias,
                cell_gain=[] if gains is None else gains.tolist())
    return tactile


def mujoco_robot_config(scenario: Scenario) -> MujocoRobotConfig:
    """MujocoRobot settings from the scenario's sim options."""
    sim = scenario.sim
    tactile = tactile_sim_config(scenario)
    sensors = SensorNoiseConfig(gyro_noise_std=sim.gyro_noise, gyro_bias=list(sim.gyro_bias),
                                accel_noise_std=sim.accel_noise)
    return MujocoRobotConfig(
        control_period=scenario.controller.control_period, time_step=sim.timestep,
        seed=sim.seed, sensors=sensors, tactile=tactile, disturbances=disturbances_of(scenario))


def ConnectRobotAndController(builder: DiagramBuilder, robot, controller) -> None:
    """Connect every controller input to the robot output of the same name, and the command
    back; export the robot's remaining outputs (ground truth) and the controller's logs."""
    for i in range(controller.num_input_ports()):
        port = controller.get_input_port(i)
        if not robot.HasOutputPort(port.get_name()):
            raise ConfigError(f"robot system {robot.get_name()!r} has no output port "
                              f"{port.get_name()!r} that the controller needs")
        builder.Connect(robot.GetOutputPort(port.get_name()), port)
    builder.Connect(controller.GetOutputPort("joint_position_command"),
                    robot.GetInputPort("joint_position_command"))
    for i in range(robot.num_output_ports()):
        port = robot.get_output_port(i)
        builder.ExportOutput(port, port.get_name())
    for i in range(controller.num_output_ports()):
        port = controller.get_output_port(i)
        if port.get_name() != "joint_position_command":
            builder.ExportOutput(port, f"controller_{port.get_name()}")
    builder.ExportOutput(controller.GetOutputPort("joint_position_command"),
                         "joint_position_command")


def BuildClosedLoop(builder: DiagramBuilder, robot, controller, name: str, *,
                    period: float) -> ClosedLoopDiagram:
    """Connect `robot` and `controller` (both already in `builder`), add a SampleClock at
    the control `period` [s] and build the diagram."""
    ConnectRobotAndController(builder, robot, controller)
    clock = builder.AddNamedSystem("sample_clock", SampleClock(period))
    diagram = ClosedLoopDiagram()
    builder.BuildInto(diagram)
    diagram.set_name(name)
    diagram.robot = robot
    diagram.controller = controller
    diagram.sample_clock = clock
    return diagram


def mujoco_robot_for(scenario: Scenario, q_initial: np.ndarray | None = None) -> MujocoRobot:
    """MujocoRobot in the scenario's scene, starting (and settling) at the Pinocchio
    configuration q_initial (None: jvrc1.initial_configuration(), standing)."""
    model = mujoco_model.build_model(scenario.scene, scene_params=scenario.scene_parameters())
    qpos = None if q_initial is None else RobotIndex(model).initial_qpos(model, q_initial)
    return MujocoRobot(model=model, config=mujoco_robot_config(scenario), initial_qpos=qpos)


def MakeMujocoSimDiagram(
    scenario: Scenario, *, meshcat=None, controller: ControllerDiagram | None = None
) -> ClosedLoopDiagram:
    """The scenario's closed loop on MuJoCo: MujocoRobot (1 ms physics, servos, sensors,
    simulated tactile sheets, the scenario's pushes) + MakeControllerDiagram. Robot and
    controller start from the motion file's initial configuration."""
    builder = DiagramBuilder()
    motion = load_motion(scenario.motion_path()) if scenario.motion else None
    q_initial = motion.initial_configuration() if motion is not None else None
    robot = builder.AddNamedSystem("mujoco_robot", mujoco_robot_for(scenario, q_initial))
    controller = builder.AddNamedSystem(
        "controller", controller or MakeControllerDiagram(scenario, meshcat=meshcat,
                                                          motion=motion))
    return BuildClosedLoop(builder, robot, controller, f"closed_loop_{scenario.name}",
                           period=scenario.controller.control_period)


def drake_robot_config(scenario: Scenario):
    """DrakeRobot settings from the scenario's sim options: the same sensor model as
    `mujoco_robot_config` (noise, calibration, dead cells, pushes), plus sim.drake."""
    from mcc_drake.sim.drake_robot import DrakeRobotConfig
    from mcc_drake.sim.drake_tactile import DrakeTactileConfig

    mj = mujoco_robot_config(scenario)
    tactile = DrakeTactileConfig(calibration=mj.tactile.calibration, sensor=mj.tactile.sensor,
                                 sheet_sensors=dict(mj.tactile.sheet_sensors))
    return DrakeRobotConfig(
        control_period=mj.control_period, time_step=mj.time_step, seed=mj.seed,
        sensors=mj.sensors, tactile=tactile, contact=scenario.sim.drake,
        settle_time=mj.settle_time, disturbances=mj.disturbances)


def MakeDrakeSimDiagram(
    scenario: Scenario, *, meshcat=None, controller: ControllerDiagram | None = None
) -> ClosedLoopDiagram:
    """The scenario's closed loop on Drake: DrakeRobot (MultibodyPlant, 1 ms SAP, hydroelastic
    skin, pressure-field tactile sheets, the scenario's pushes; Drake's MeshcatVisualizer and
    ContactVisualizer when `meshcat` is given) + MakeControllerDiagram. Robot and controller
    start from the motion file's initial configuration, as on MuJoCo."""
    from mcc_drake.sim.drake_robot import DrakeRobot

    builder = DiagramBuilder()
    motion = load_motion(scenario.motion_path()) if scenario.motion else None
    q_initial = motion.initial_configuration() if motion is not None else None
    robot = builder.AddNamedSystem("drake_robot", DrakeRobot(
        scenario.scene, scene_params=scenario.scene_parameters(),
        config=drake_robot_config(scenario), meshcat=meshcat, q_initial=q_initial))
    controller = builder.AddNamedSystem(
        "controller", controller or MakeControllerDiagram(scenario, meshcat=meshcat,
                                                          motion=motion))
    return BuildClosedLoop(builder, robot, controller, f"closed_loop_{scenario.name}",
                           period=scenario.controller.control_period)
