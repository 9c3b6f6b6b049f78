"""Drake model of JVRC1 and of the scenes: MultibodyPlant from jvrc1.urdf_path().

The robot: floating base PELVIS_S (Drake q = [quat wxyz, p, joints], joints in JOINT_NAMES order:
Drake numbers mobilizers depth first, and `robot_index` checks it), collision primitives with
compliant-hydroelastic proximity properties from the URDF, the collision filters of
jvrc1.collision_exclusions(), and one JointActuator per joint with PD gains (SERVO_GAINS):
the discrete (SAP) plant applies tau = kp (q_d - q) + kd (v_d - v) implicitly, with
x_d = [q_d (32), v_d (32)] on `plant.get_desired_state_input_port(robot)` in JOINT_NAMES
order. With v_d = 0 this is the servo law of METHOD.md §10.

Scenes: a rigid-hydroelastic floor (top face z = 0), boxes welded to the world and hinged boards
(revolute joint, RevoluteSpring, joint damping, position limits), in a model instance "scene".
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.geometry import (
    AddContactMaterial,
    AddRigidHydroelasticProperties,
    Box,
    CollisionFilterDeclaration,
    GeometrySet,
    ProximityProperties,
    SceneGraph,
)
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import (
    AddMultibodyPlant,
    CoulombFriction,
    MultibodyPlant,
    MultibodyPlantConfig,
)
from pydrake.multibody.tree import (
    FixedOffsetFrame,
    ModelInstanceIndex,
    PdControllerGains,
    RevoluteJoint,
    RevoluteSpring,
    RotationalInertia,
    SpatialInertia,
)
from pydrake.systems.framework import DiagramBuilder

from mcc_drake.errors import ConfigError, ModelError
from mcc_drake.models import jvrc1, scenes


@dataclass
class DrakeOptions:
    """MultibodyPlant settings."""

    # Discrete time step [s].
    time_step: float = 0.001
    # "hydroelastic_with_fallback", "hydroelastic" or "point".
    contact_model: str = "hydroelastic_with_fallback"
    # "sap", "lagged", "similar" or "tamsi".
    discrete_contact_approximation: str = "sap"

    def __post_init__(self) -> None:
        if not 0.0 < self.time_step <= 0.01:
            raise ConfigError(
                f"DrakeOptions.time_step = {self.time_step}: allowed range (0, 0.01] s"
            )
        allowed = ("hydroelastic_with_fallback", "hydroelastic", "point")
        if self.contact_model not in allowed:
            raise ConfigError(
                f"DrakeOptions.contact_model = {self.contact_model!r}: allowed {allowed}"
            )
        allowed = ("sap", "lagged", "similar", "tamsi")
        if self.discrete_contact_approximation not in allowed:
            raise ConfigError(
                f"DrakeOptions.discrete_contact_approximation = "
                f"{self.discrete_contact_approximation!r}: allowed {allowed}"
            )


def _X(X: np.ndarray) -> RigidTransform:
    return RigidTransform(RotationMatrix(np.asarray(X)[:3, :3]), np.asarray(X)[:3, 3])


def add_jvrc1(
    plant: MultibodyPlant, scene_graph: SceneGraph | None = None, parser: Parser | None = None
) -> ModelInstanceIndex:
    """Parse JVRC1 into `plant` (not finalized), add PD servo actuators and collision filters.

    scene_graph: needed for the collision filters (omit only for a plant without geometry).
    Returns the robot's model instance.
    """
    parser = parser or Parser(plant)
    (robot,) = parser.AddModels(str(jvrc1.urdf_path()))
    for name in jvrc1.JOINT_NAMES:
        actuator = plant.AddJointActuator(name, plant.GetJointByName(name, robot))
        kp, kd = jvrc1.SERVO_GAINS[name]
        actuator.set_controller_gains(PdControllerGains(p=kp, d=kd))
    if scene_graph is not None:
        _filter_adjacent(plant, scene_graph, robot)
    return robot


def _filter_adjacent(
    plant: MultibodyPlant, scene_graph: SceneGraph, robot: ModelInstanceIndex
) -> None:
    manager = scene_graph.collision_filter_manager()
    for a, b in jvrc1.collision_exclusions():
        ga = plant.GetCollisionGeometriesForBody(plant.GetBodyByName(a, robot))
        gb = plant.GetCollisionGeometriesForBody(plant.GetBodyByName(b, robot))
        manager.Apply(CollisionFilterDeclaration().ExcludeBetween(GeometrySet(ga), GeometrySet(gb)))


def drake_friction(mu: float) -> float:
    """Scene-side Drake coefficient so that 2 m1 m2 / (m1 + m2) with the robot's skin is `mu`."""
    b = jvrc1.ROBOT_FRICTION
    if not 0.0 < mu < 2.0 * b:
        raise ConfigError(f"friction = {mu}: allowed range (0, {2.0 * b}) with the robot's skin")
    return mu * b / (2.0 * b - mu)


def _rigid_props(mu: float) -> ProximityProperties:
    props = ProximityProperties()
    AddRigidHydroelasticProperties(props)
    m = drake_friction(mu)
    AddContactMaterial(
        dissipation=5.0, point_stiffness=1e6, friction=CoulombFriction(m, m), properties=props
    )
    return props


def _register_box(
    plant, body, X_BG: RigidTransform, half: np.ndarray, name: str, mu: float, rgba
) -> None:
    shape = Box(*(2.0 * np.asarray(half)))
    plant.RegisterCollisionGeometry(body, X_BG, shape, name, _rigid_props(mu))
    plant.RegisterVisualGeometry(body, X_BG, shape, name + "_visual", np.asarray(rgba))


def _add_board(
    plant: MultibodyPlant, instance: ModelInstanceIndex, board: scenes.HingedBoard
) -> None:
    I = board.inertia_about_com()
    # The hinge's armature (MuJoCo: a rotor inertia on the joint) as extra inertia of the
    # board about its y axis, parallel to the hinge axis: for a body whose only freedom is that
    # hinge the joint-space inertia grows by exactly the armature, as in MuJoCo. Half of it is
    # also added about x and z (a thin disc's inertia, so the triangle inequality of a
    # physical rigid body holds); the hinge locks those axes, so they change nothing.
    a = board.armature
    M_GGo_G = SpatialInertia.MakeFromCentralInertia(
        board.mass, np.zeros(3),
        RotationalInertia(I[0, 0] + 0.5 * a, I[1, 1] + a, I[2, 2] + 0.5 * a))
    body = plant.AddRigidBody(board.name, instance, M_GGo_G)
    _register_box(
        plant, body, RigidTransform(), board.half_size, board.name, board.friction, board.rgba
    )
    frame_W = plant.AddFrame(
        FixedOffsetFrame(f"{board.name}_hinge_W", plant.world_frame(), _X(board.X_WH))
    )
    frame_G = plant.AddFrame(
        FixedOffsetFrame(f"{board.name}_hinge_G", body.body_frame(), _X(np.linalg.inv(board.X_HG)))
    )
    joint = plant.AddJoint(
        RevoluteJoint(f"{board.name}_hinge", frame_W, frame_G, [0.0, 1.0, 0.0], board.damping)
    )
    joint.set_position_limits([board.lower], [board.upper])
    plant.AddForceElement(RevoluteSpring(joint, 0.0, board.stiffness))


_FLOOR_SIZE = (100.0, 100.0, 1.0)  # [m], top face at z = 0


def add_scene(
    plant: MultibodyPlant,
    scene: str | scenes.FlatScene | None = "flat",
    *,
    scene_params: dict | None = None,
) -> ModelInstanceIndex:
    """Add the ground and the scene's objects to `plant` (not finalized).

    Returns the model instance "scene" (it holds the hinged boards)."""
    scene = scenes.resolve_scene(scene, scene_params)
    instance = plant.AddModelInstance("scene")
    world = plant.world_body()
    # A large thin box rather than a HalfSpace: same contact, and no deformable-contact warning.
    X_WF = RigidTransform([0.0, 0.0, -0.5 * _FLOOR_SIZE[2]])
    plant.RegisterCollisionGeometry(
        world, X_WF, Box(*_FLOOR_SIZE), "floor", _rigid_props(scene.ground_friction)
    )
    plant.RegisterVisualGeometry(
        world, X_WF, Box(*_FLOOR_SIZE), "floor_visual", np.array([0.35, 0.4, 0.45, 1.0])
    )
    for box in scene.boxes():
        _register_box(plant, world, _X(box.X_WG), box.half_size, box.name, box.friction, box.rgba)
    for board in scene.hinged_boards():
        _add_board(plant, instance, board)
    return instance


@dataclass
class DrakeModel:
    """A finalized plant with the robot in a scene (inside `builder`, not yet built)."""

    builder: DiagramBuilder
    plant: MultibodyPlant
    scene_graph: SceneGraph
    robot: ModelInstanceIndex
    scene: ModelInstanceIndex


def build_plant(
    scene: str | scenes.FlatScene | None = "flat",
    *,
    scene_params: dict | None = None,
    options: DrakeOptions | None = None,
    builder: DiagramBuilder | None = None,
) -> DrakeModel:
    """JVRC1 in a scene in a finalized discrete MultibodyPlant (default positions: the robot at
    jvrc1.initial_configuration())."""
    options = options or DrakeOptions()
    builder = builder or DiagramBuilder()
    config = MultibodyPlantConfig(
        time_step=options.time_step,
        contact_model=options.contact_model,
        discrete_contact_approximation=options.discrete_contact_approximation,
    )
    plant, scene_graph = AddMultibodyPlant(config, builder)
    robot = add_jvrc1(plant, scene_graph)
    scene_instance = add_scene(plant, scene, scene_params=scene_params)
    plant.Finalize()
    check_joint_order(plant, robot)
    from mcc_drake import conventions

    plant.SetDefaultPositions(robot, conventions.pin_to_drake_q(jvrc1.initial_configuration()))
    return DrakeModel(builder, plant, scene_graph, robot, scene_instance)


def check_joint_order(plant: MultibodyPlant, robot: ModelInstanceIndex) -> None:
    """Raise ModelError unless the robot's q is [quat, p, JOINT_NAMES order] in the instance."""
    start = plant.GetBodyByName(jvrc1.BASE_LINK, robot).floating_positions_start()
    offsets = [
        plant.GetJointByName(n, robot).position_start() - start - 7 for n in jvrc1.JOINT_NAMES
    ]
    if offsets != list(range(jvrc1.NUM_JOINTS)):
        raise ModelError(f"Drake joint order differs from JOINT_NAMES (offsets {offsets})")


def desired_state(q_joints: np.ndarray) -> np.ndarray:
    """The PD desired state x_d (64,) = [q_d, v_d = 0] for joint positions (32,) [rad]."""
    return np.concatenate([np.asarray(q_joints, float), np.zeros(jvrc1.NUM_JOINTS)])
