"""DrakeRobot: JVRC1 in a Drake MultibodyPlant behind the robot-side ports of docs/INTERFACES.md.

A Diagram: MultibodyPlant + SceneGraph (discrete, 1 ms, SAP, hydroelastic with fallback,
polygon contact surfaces) and four small systems (sim/drake_sensors.py, sim/drake_readout.py):

    joint_position_command -> CommandHold -> plant desired state (PD servo actuators, SAP)
    plant -> PeriodMeanImu -> imu
    plant -> RobotReadout  -> joint_positions, joint_velocities, foot_wrenches, tactile_<sheet>,
                              true_base_pose, true_base_velocity, true_com,
                              true_contact_wrenches, true_contact_bodies, true_tactile_forces
    PlantPushes (scheduled ExternalForce list) -> plant applied spatial forces

Servos: one JointActuator per joint with jvrc1.SERVO_GAINS as PD gains (drake_model.add_jvrc1);
SAP applies tau = kp (q_d - q) - kd v implicitly. The URDF's 100 N m effort limits are
lifted (MuJoCo's motors are unlimited, and a knee carrying the robot needs more).

Contact: the links carrying tactile sheets and the feet get a compliant hydroelastic skin
(`DrakeContactOptions` of the scenario: modulus from skin_modulus and skin_thickness,
Hunt-Crossley dissipation, optional friction override); the environment is rigid
hydroelastic; every other robot geometry keeps the URDF's compliant properties.

Timing, the same instants as MujocoRobot:
- with sampled output ports the plant's 1 ms step is an unrestricted update, and Drake runs
  unrestricted updates before discrete ones at the same instant: the controller's stages,
  updating at t_k, read the plant after its step t_k -> t_k + 1 ms and the contact results of
  that step (MujocoRobot's update at t_k likewise runs its whole period first). The outputs
  are plain functions of the plant state and its sampled contact results (no extra hold).
- CommandHold samples the command at t_k + period - time_step, so the plant steps from
  t_{k+1} to t_{k+1} + period - time_step use the command the controller decided at t_k, as
  MujocoRobot's update at t_{k+1} applies it to its 5 substeps.
- IMU: mean gyro and specific force of the period [t_k - T, t_k] from the IMU frame's
  rotation and velocity change over it (a delta-angle / delta-velocity IMU); MujocoRobot
  averages the five 1 ms samples of that period (see PeriodMeanImu).
- Contact read-outs (foot F/T, tactile, true contact wrenches) are those of one 1 ms step
  (`use_sampled_output_ports`), not a period mean: standing they read the weight within
  0.3 %, but while the weight shifts they swing by ~100 N at the 200 Hz command rate (the
  end-of-period sample of MujocoRobot does too). At t = 0, before the first step, they are
  those of the last settling step.
Before t = 0 the robot settles for `settle_time` with the servos holding the posture; the
settled positions become the plant's default positions (velocities restart at zero).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from pydrake.geometry import (
    Box,
    Capsule,
    Cylinder,
    Ellipsoid,
    MeshcatVisualizer,
    ProximityProperties,
    Role,
    RoleAssign,
    Sphere,
)
from pydrake.multibody.meshcat import ContactVisualizer
from pydrake.multibody.plant import AddMultibodyPlant, CoulombFriction, MultibodyPlantConfig
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import Diagram, DiagramBuilder

from mcc_drake import conventions
from mcc_drake.errors import ConfigError
from mcc_drake.models import jvrc1
from mcc_drake.models.drake_model import add_jvrc1, add_scene, check_joint_order
from mcc_drake.scenario import DrakeContactOptions
from mcc_drake.sim.drake_readout import RobotReadout
from mcc_drake.sim.drake_sensors import CommandHold, PeriodMeanImu, PlantPushes
from mcc_drake.sim.drake_tactile import DrakeTactile, DrakeTactileConfig
from mcc_drake.sim.robot_config import SimRobotConfig


@dataclass
class DrakeRobotConfig(SimRobotConfig):
    """Stepping, contact and sensor imperfections of the Drake robot (SimRobotConfig, as
    MujocoRobotConfig: time_step is the plant's discrete step)."""

    # Pressure-field tactile sheets and their sensor model.
    tactile: DrakeTactileConfig = field(default_factory=DrakeTactileConfig)
    # Hydroelastic skin, dissipation, friction.
    contact: DrakeContactOptions = field(default_factory=DrakeContactOptions)


def _medial_depth(shape) -> float:
    """Depth [m] at which Drake's compliant pressure field of `shape` reaches the modulus."""
    if isinstance(shape, Box):
        return 0.5 * float(min(shape.width(), shape.depth(), shape.height()))
    if isinstance(shape, (Capsule, Cylinder, Sphere)):
        return float(shape.radius())
    if isinstance(shape, Ellipsoid):
        return float(min(shape.a(), shape.b(), shape.c()))
    raise ConfigError(f"no hydroelastic skin for shape {type(shape).__name__}")


def _replace_proximity(scene_graph, source_id, geometry_id, update) -> None:
    inspector = scene_graph.model_inspector()
    props = ProximityProperties(inspector.GetProximityProperties(geometry_id))
    update(props)
    scene_graph.AssignRole(source_id, geometry_id, props, RoleAssign.kReplace)


def apply_contact_options(plant, scene_graph, robot, options: DrakeContactOptions,
                          skin_links: set[str]) -> None:
    """Soft skin on the robot's `skin_links` (or every link), friction override everywhere.
    Call before plant.Finalize()."""
    inspector = scene_graph.model_inspector()
    source = plant.get_source_id()
    mu = options.friction
    robot_bodies = set(plant.GetBodyIndices(robot))

    def set_friction(props):
        if mu > 0.0:
            props.UpdateProperty("material", "coulomb_friction", CoulombFriction(mu, mu))

    for b in plant.GetBodyIndices(robot):
        body = plant.get_body(b)
        skin = options.skin_everywhere or body.name() in skin_links
        for g in plant.GetCollisionGeometriesForBody(body):
            modulus = options.skin_modulus * _medial_depth(inspector.GetShape(g)) / (
                options.skin_thickness)

            def update(props, skin=skin, modulus=modulus):
                if skin:
                    props.UpdateProperty("hydroelastic", "hydroelastic_modulus", modulus)
                    props.UpdateProperty("material", "hunt_crossley_dissipation",
                                         options.dissipation)
                set_friction(props)

            _replace_proximity(scene_graph, source, g, update)
    if mu > 0.0:
        for g in inspector.GetAllGeometryIds(Role.kProximity):
            frame_body = plant.GetBodyFromFrameId(inspector.GetFrameId(g))
            if frame_body is None or frame_body.index() not in robot_bodies:
                _replace_proximity(scene_graph, source, g, set_friction)


def skin_links(sheets) -> set[str]:
    """Links that get the soft skin: the sheets' links and the feet."""
    return {s.link for s in sheets.values()} | set(jvrc1.FOOT_LINKS.values())


class DrakeRobot(Diagram):
    """JVRC1 in Drake with PD servos, period-mean IMU, foot F/T, pressure-field tactile
    sheets and ground truth; the ports of MujocoRobot (same names, shapes, units, order).

    Attributes: plant, scene_graph, robot (model instance), config, tactile (DrakeTactile).
    """

    def __init__(self, scene: str = "flat", *, scene_params=None,
                 config: DrakeRobotConfig | None = None, sheets=None, meshcat=None,
                 q_initial: np.ndarray | None = None):
        """q_initial: the Pinocchio configuration (nq,) the robot starts (and settles) in,
        with the servos holding its joint angles (None: jvrc1.initial_configuration(),
        standing); as MujocoRobot's initial_qpos."""
        super().__init__()
        self.config = cfg = config or DrakeRobotConfig()
        if sheets is None:
            from mcc_drake.models.tactile_layout import TACTILE_SHEETS

            sheets = TACTILE_SHEETS
        builder = DiagramBuilder()
        plant, scene_graph = AddMultibodyPlant(MultibodyPlantConfig(
            time_step=cfg.time_step, contact_model="hydroelastic_with_fallback",
            discrete_contact_approximation=cfg.contact.approximation,
            contact_surface_representation="polygon",
            use_sampled_output_ports=True), builder)
        robot = add_jvrc1(plant, scene_graph)
        for name in jvrc1.JOINT_NAMES:
            plant.GetJointActuatorByName(name, robot).set_effort_limit(np.inf)
        add_scene(plant, scene, scene_params=scene_params)
        apply_contact_options(plant, scene_graph, robot, cfg.contact, skin_links(sheets))
        plant.Finalize()
        check_joint_order(plant, robot)
        if q_initial is None:
            q_initial = jvrc1.initial_configuration()
        q0 = conventions.pin_to_drake_q(np.asarray(q_initial, float))
        plant.SetDefaultPositions(robot, q0)
        self.plant, self.scene_graph, self.robot = plant, scene_graph, robot
        self._add_systems(builder, sheets, q0[7:])
        if meshcat is not None:
            MeshcatVisualizer.AddToBuilder(builder, scene_graph, meshcat)
            ContactVisualizer.AddToBuilder(builder, plant, meshcat)
        builder.BuildInto(self)
        self.set_name("drake_robot")
        self._settle()

    def _add_systems(self, builder, sheets, q_hold) -> None:
        cfg, plant, robot = self.config, self.plant, self.robot
        hold = builder.AddNamedSystem("command_hold", CommandHold(
            q_hold, cfg.control_period, cfg.control_period - cfg.time_step))
        builder.Connect(hold.desired_state_output, plant.get_desired_state_input_port(robot))
        builder.ExportInput(hold.command_input, "joint_position_command")
        noise = cfg.sensors
        imu = builder.AddNamedSystem("imu", PeriodMeanImu(
            plant, robot, period=cfg.control_period, seed=cfg.seed,
            gyro_bias=noise.drawn_gyro_bias(cfg.seed), gyro_noise_std=noise.gyro_noise_std,
            accel_noise_std=noise.accel_noise_std))
        builder.Connect(plant.get_state_output_port(robot), imu.state_input)
        self.tactile = DrakeTactile(plant, sheets, robot_bodies=set(plant.GetBodyIndices(robot)),
                                    config=cfg.tactile)
        self._readout = readout = builder.AddNamedSystem("readout", RobotReadout(
            plant, self.scene_graph, robot, self.tactile, period=cfg.control_period,
            seed=cfg.seed, joint_position_noise_std=noise.joint_position_noise_std,
            joint_velocity_noise_std=noise.joint_velocity_noise_std))
        builder.Connect(plant.get_state_output_port(robot), readout.state_input)
        builder.Connect(plant.get_contact_results_output_port(), readout.contact_results_input)
        self._pushes = None
        if cfg.disturbances:
            self._pushes = builder.AddNamedSystem("pushes", PlantPushes(plant, cfg.disturbances))
            builder.Connect(plant.get_body_poses_output_port(), self._pushes.body_poses_input)
            builder.Connect(self._pushes.get_output_port(),
                            plant.get_applied_spatial_force_input_port())
        outputs = readout.outputs
        order = ["joint_positions", "joint_velocities", "imu", "foot_wrenches",
                 "true_base_pose", "true_base_velocity", "true_com"]
        order += [f"tactile_{n}" for n in self.tactile.sheet_names]
        order += ["true_contact_wrenches", "true_contact_bodies", "true_tactile_forces"]
        for name in order:
            port = imu.imu_output if name == "imu" else outputs[name]
            builder.ExportOutput(port, name)

    def _settle(self) -> None:
        """Hold the initial posture for settle_time (pushes off), then make the settled
        positions the default ones: a run starts from a physical equilibrium."""
        if self.config.settle_time <= 0.0:
            return
        context = self.CreateDefaultContext()
        if self._pushes is not None:
            self._pushes.set_enabled(self._pushes.GetMyMutableContextFromRoot(context), False)
        simulator = Simulator(self, context)
        simulator.AdvanceTo(self.config.settle_time)
        plant_context = self.plant.GetMyContextFromRoot(context)
        self.plant.SetDefaultPositions(self.plant.GetPositions(plant_context))
        self._readout.set_initial_contacts(
            self._readout.summary(self._readout.GetMyContextFromRoot(context)))
