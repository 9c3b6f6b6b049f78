"""MuJoCo model of JVRC1 in a scene, generated as MJCF from the same tree and primitives as the
URDF (jvrc1.py) and the same scene description (scenes.py).

Robot: a free joint on PELVIS_S; one hinge per JOINT_NAMES joint (same depth-first order, so the
robot's qpos is [p_WB, quat wxyz, joints in JOINT_NAMES order] from address 0; scene joints come
after it); joint limits from the URDF; inertias from the URDF (`inertiafromgeom="false"`).
Fixed-joint links with mass or meshes (fingers) are welded bodies; massless empty links (sensor
and virtual frames) are sites; every limb contact frame (LIMB_FRAMES) and every tactile cell
(`<sheet>_cell<i>`) is a site too.

Servos: one `general` actuator per joint (named like the joint) with gain kp and bias
[0, -kp, -kd], i.e. tau = kp (ctrl - q) - kd qdot with ctrl = the joint position command
[rad], METHOD.md §10 gains, no torque limit. The `implicitfast` integrator treats the
-kd qdot term implicitly, which keeps the stiff servos of the light wrist links stable at 1 ms.

Sensors (MuJoCo conventions, raw): `<F/T frame>_force` / `_torque` on the sites lfsensor,
rfsensor (in the foot body R/L_ANKLE_P_S): MuJoCo reports the wrench exerted BY the parent
(ankle roll link) ON the foot's subtree, in the site frame, about the site origin (measured:
standing still, force z = -291 N per foot). The environment's wrench on the foot is therefore
minus the reading plus the foot's own weight/inertia terms (1.5 kg); that conversion to the
`foot_wrenches` port is the robot system's job. IMU on PELVIS_S:
`imu_quat` (framequat of site gsensor, wxyz), `imu_gyro` (site gyrometer, [rad/s] in the site
frame), `imu_accel` (site gsensor, specific force [m/s^2], +9.81 z at rest).

Contacts: robot geoms collide with the scene and with each other except the pairs of
jvrc1.collision_exclusions(); scene geoms have priority 1 so their friction is the contact's.
"""

from __future__ import annotations

import functools
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from mcc_drake import conventions
from mcc_drake.errors import ConfigError
from mcc_drake.models import jvrc1, scenes
from mcc_drake.models.tactile_layout import TACTILE_SHEETS
from mcc_drake.models.urdf_tree import UrdfTree


@dataclass
class MujocoOptions:
    """Simulation options (METHOD.md §10 reference settings)."""

    # Time step [s].
    timestep: float = 0.001
    # Constraint solver: "Newton", "CG" or "PGS".
    solver: str = "Newton"
    # Friction cone: "pyramidal" or "elliptic".
    cone: str = "pyramidal"
    # Main solver iterations and no-slip iterations.
    iterations: int = 50
    noslip_iterations: int = 50
    # Integrator: "implicitfast" (default, see module docstring), "Euler", "implicit", "RK4".
    integrator: str = "implicitfast"
    # Contact softness of the robot's geoms (MuJoCo solref: time constant [s], damping ratio).
    solref: list[float] | None = None

    def __post_init__(self) -> None:
        if not 0.0 < self.timestep <= 0.01:
            raise ConfigError(
                f"MujocoOptions.timestep = {self.timestep}: allowed range (0, 0.01] s"
            )
        choices = {
            "solver": ("Newton", "CG", "PGS"),
            "cone": ("pyramidal", "elliptic"),
            "integrator": ("implicitfast", "Euler", "implicit", "RK4"),
        }
        for name, allowed in choices.items():
            if getattr(self, name) not in allowed:
                raise ConfigError(
                    f"MujocoOptions.{name} = {getattr(self, name)!r}: allowed {allowed}"
                )
        for name in ("iterations", "noslip_iterations"):
            if not 0 <= getattr(self, name) <= 10000:
                raise ConfigError(
                    f"MujocoOptions.{name} = {getattr(self, name)}: allowed [0, 10000]"
                )


def _fmt(values) -> str:
    return " ".join(repr(float(v)) for v in np.atleast_1d(values))


def _pose_attrs(X: np.ndarray) -> dict[str, str]:
    return {"pos": _fmt(X[:3, 3]), "quat": _fmt(conventions.matrix_to_quat_wxyz(X[:3, :3]))}


def _is_site_link(tree: UrdfTree, link: str) -> bool:
    lk = tree.links[link]
    massless = lk.inertial is None or lk.inertial.mass <= 0.0
    return massless and not lk.visuals and not tree.child_joints(link)


def _add_inertial(body: ET.Element, tree: UrdfTree, link: str) -> None:
    inertial = tree.links[link].inertial
    if inertial is None or inertial.mass <= 0.0:
        return
    I = inertial.inertia_about_com_in_link()
    ET.SubElement(
        body,
        "inertial",
        pos=_fmt(inertial.X_LI[:3, 3]),
        mass=repr(inertial.mass),
        fullinertia=_fmt([I[0, 0], I[1, 1], I[2, 2], I[0, 1], I[0, 2], I[1, 2]]),
    )


def _add_geoms(body: ET.Element, tree: UrdfTree, link: str) -> None:
    for i, vis in enumerate(tree.links[link].visuals):
        ET.SubElement(
            body,
            "geom",
            name=f"{link}_visual{i}",
            type="mesh",
            mesh=Path(vis.mesh).stem,
            rgba=_fmt(vis.rgba),
            **{"class": "visual"},
            **_pose_attrs(vis.X_LV),
        )
    for prim in jvrc1.COLLISION_PRIMITIVES:
        if prim.link != link:
            continue
        attrs = {"name": prim.name, "type": prim.shape, **_pose_attrs(prim.X_LG())}
        if prim.shape == "capsule":
            attrs["size"] = _fmt([prim.size[0], 0.5 * prim.size[1]])
        else:
            attrs["size"] = _fmt(prim.size)
        ET.SubElement(body, "geom", **{"class": "collision"}, **attrs)


def _add_sites(body: ET.Element, link: str) -> None:
    for limb, (limb_link, X_LC) in jvrc1.LIMB_FRAMES.items():
        if limb_link == link:
            ET.SubElement(body, "site", name=limb, size="0.01", group="4", **_pose_attrs(X_LC))
    for sheet in TACTILE_SHEETS.values():
        if sheet.link != link:
            continue
        for i, p in enumerate(sheet.cell_positions_L()):
            ET.SubElement(
                body,
                "site",
                name=f"{sheet.name}_cell{i}",
                pos=_fmt(p),
                size="0.004",
                group="5",
                rgba="0 0.6 1 1",
            )


def _add_children(body: ET.Element, tree: UrdfTree, link: str) -> None:
    for joint in tree.child_joints(link):
        if joint.type == "fixed" and _is_site_link(tree, joint.child):
            ET.SubElement(
                body, "site", name=joint.child, size="0.005", group="4", **_pose_attrs(joint.X_PJ)
            )
            continue
        child = ET.SubElement(body, "body", name=joint.child, **_pose_attrs(joint.X_PJ))
        if joint.type != "fixed":
            ET.SubElement(
                child,
                "joint",
                name=joint.name,
                type="hinge",
                axis=_fmt(joint.axis),
                range=_fmt([joint.lower, joint.upper]),
                limited="true",
            )
        _fill_body(child, tree, joint.child)


def _fill_body(body: ET.Element, tree: UrdfTree, link: str) -> None:
    _add_inertial(body, tree, link)
    _add_geoms(body, tree, link)
    _add_sites(body, link)
    _add_children(body, tree, link)


def _robot_body(world: ET.Element, tree: UrdfTree) -> None:
    q0 = conventions.pin_to_mujoco_q(jvrc1.initial_configuration())
    base = ET.SubElement(world, "body", name=tree.root, pos=_fmt(q0[:3]), quat=_fmt(q0[3:7]))
    ET.SubElement(base, "freejoint", name="root")
    _fill_body(base, tree, tree.root)


def _defaults(root: ET.Element, options: MujocoOptions) -> None:
    default = ET.SubElement(root, "default")
    ET.SubElement(default, "joint", damping="0", armature="0")
    vis = ET.SubElement(default, "default", **{"class": "visual"})
    ET.SubElement(vis, "geom", contype="0", conaffinity="0", group="2")
    col = ET.SubElement(default, "default", **{"class": "collision"})
    geom = {
        "group": "3",
        "condim": "3",
        "friction": f"{jvrc1.ROBOT_FRICTION} 0.005 0.0001",
        "rgba": "0.2 0.8 0.2 0.4",
    }
    if options.solref is not None:
        geom["solref"] = _fmt(options.solref)
    ET.SubElement(col, "geom", **geom)


def _assets(root: ET.Element, tree: UrdfTree) -> None:
    asset = ET.SubElement(root, "asset")
    for stem in sorted({Path(v.mesh).stem for lk in tree.links.values() for v in lk.visuals}):
        ET.SubElement(asset, "mesh", name=stem, file=f"{stem}.obj")
    ET.SubElement(
        asset,
        "texture",
        name="grid",
        type="2d",
        builtin="checker",
        width="512",
        height="512",
        rgb1="0.25 0.3 0.35",
        rgb2="0.35 0.4 0.45",
    )
    ET.SubElement(
        asset, "material", name="grid", texture="grid", texrepeat="8 8", reflectance="0.1"
    )


def _scene_geoms(world: ET.Element, scene: scenes.FlatScene) -> None:
    ET.SubElement(world, "light", pos="0 0 4", dir="0 0 -1", directional="true")
    ET.SubElement(
        world,
        "geom",
        name="floor",
        type="plane",
        size="0 0 0.05",
        material="grid",
        priority="1",
        friction=f"{scene.ground_friction} 0.005 0.0001",
    )
    for box in scene.boxes():
        ET.SubElement(
            world,
            "geom",
            name=box.name,
            type="box",
            size=_fmt(box.half_size),
            rgba=_fmt(box.rgba),
            priority="1",
            friction=f"{box.friction} 0.005 0.0001",
            **_pose_attrs(box.X_WG),
        )
    for board in scene.hinged_boards():
        body = ET.SubElement(world, "body", name=board.name, **_pose_attrs(board.X_WH))
        ET.SubElement(
            body,
            "joint",
            name=f"{board.name}_hinge",
            type="hinge",
            axis="0 1 0",
            stiffness=repr(board.stiffness),
            damping=repr(board.damping),
            springref="0",
            range=_fmt([board.lower, board.upper]),
            limited="true",
        )
        I = board.inertia_about_com()
        ET.SubElement(
            body,
            "inertial",
            pos=_fmt(board.X_HG[:3, 3]),
            mass=repr(board.mass),
            diaginertia=_fmt(np.diag(I)),
        )
        ET.SubElement(
            body,
            "geom",
            name=board.name,
            type="box",
            size=_fmt(board.half_size),
            rgba=_fmt(board.rgba),
            priority="1",
            friction=f"{board.friction} 0.005 0.0001",
            **_pose_attrs(board.X_HG),
        )


def _actuators_and_sensors(root: ET.Element) -> None:
    act = ET.SubElement(root, "actuator")
    for name in jvrc1.JOINT_NAMES:
        kp, kd = jvrc1.SERVO_GAINS[name]
        ET.SubElement(
            act,
            "general",
            name=name,
            joint=name,
            gaintype="fixed",
            biastype="affine",
            gainprm=_fmt([kp]),
            biasprm=_fmt([0.0, -kp, -kd]),
        )
    sensor = ET.SubElement(root, "sensor")
    for frame in (jvrc1.LEFT_FT_FRAME, jvrc1.RIGHT_FT_FRAME):
        ET.SubElement(sensor, "force", name=f"{frame}_force", site=frame)
        ET.SubElement(sensor, "torque", name=f"{frame}_torque", site=frame)
    ET.SubElement(
        sensor, "framequat", name="imu_quat", objtype="site", objname=jvrc1.IMU_ACCEL_FRAME
    )
    ET.SubElement(sensor, "gyro", name="imu_gyro", site=jvrc1.IMU_GYRO_FRAME)
    ET.SubElement(sensor, "accelerometer", name="imu_accel", site=jvrc1.IMU_ACCEL_FRAME)


def _keyframe(root: ET.Element, scene: scenes.FlatScene) -> None:
    """Keyframe "initial": the robot at jvrc1.initial_configuration(), scene joints at 0, the
    servos commanding the initial posture."""
    qpos = conventions.pin_to_mujoco_q(jvrc1.initial_configuration())
    qpos = np.concatenate([qpos, np.zeros(len(scene.hinged_boards()))])
    key = ET.SubElement(ET.SubElement(root, "keyframe"), "key", name="initial")
    key.set("qpos", _fmt(qpos))
    key.set("ctrl", _fmt(jvrc1.initial_joint_vector()))


def mjcf_text(
    scene: str | scenes.FlatScene | None = None,
    *,
    scene_params: dict | None = None,
    options: MujocoOptions | None = None,
) -> str:
    """MJCF of JVRC1 (at its initial configuration) in `scene` (name or scene object)."""
    scene = scenes.resolve_scene(scene, scene_params)
    options = options or MujocoOptions()
    tree = jvrc1.model_tree()
    root = ET.Element("mujoco", model=f"jvrc1_{scene.name}")
    ET.SubElement(
        root,
        "compiler",
        angle="radian",
        inertiafromgeom="false",
        autolimits="true",
        meshdir=str(jvrc1.urdf_path().parent / "meshes"),
    )
    ET.SubElement(
        root,
        "option",
        timestep=repr(options.timestep),
        solver=options.solver,
        cone=options.cone,
        iterations=str(options.iterations),
        noslip_iterations=str(options.noslip_iterations),
        integrator=options.integrator,
    )
    ET.SubElement(root, "visual").append(ET.Element("global", offwidth="1280", offheight="720"))
    _defaults(root, options)
    _assets(root, tree)
    world = ET.SubElement(root, "worldbody")
    _robot_body(world, tree)
    _scene_geoms(world, scene)
    contact = ET.SubElement(root, "contact")
    for a, b in jvrc1.collision_exclusions():
        ET.SubElement(contact, "exclude", body1=a, body2=b)
    _actuators_and_sensors(root)
    _keyframe(root, scene)
    ET.indent(root, space="  ")
    return ET.tostring(root, encoding="unicode") + "\n"


def build_model(
    scene: str | scenes.FlatScene | None = "flat",
    *,
    scene_params: dict | None = None,
    robot_options: MujocoOptions | None = None,
) -> mujoco.MjModel:
    """Compiled MjModel of JVRC1 in a scene (name or scene object, see scenes.SCENES)."""
    return _compile(mjcf_text(scene, scene_params=scene_params, options=robot_options))


@functools.lru_cache(maxsize=8)
def _compiled(text: str) -> mujoco.MjModel:
    return mujoco.MjModel.from_xml_string(text)


def _compile(text: str) -> mujoco.MjModel:
    # Copy so that callers may change options (e.g. opt.timestep) without touching the cache.
    return _copy_model(_compiled(text))


def _copy_model(model: mujoco.MjModel) -> mujoco.MjModel:
    import copy

    return copy.copy(model)


def load_mujoco(scene: str | scenes.FlatScene | None = "flat", **kwargs):
    """(MjModel, MjData) at the keyframe "initial" (robot at jvrc1.initial_configuration(),
    servo commands = the initial posture), forward() done."""
    model = build_model(scene, **kwargs)
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key("initial").id)
    mujoco.mj_forward(model, data)
    return model, data


@dataclass(frozen=True)
class MujocoIndex:
    """Addresses of the robot in a compiled model (all arrays in JOINT_NAMES order)."""

    base_qpos: np.ndarray  # (7,) qpos addresses of the free joint
    base_dof: np.ndarray  # (6,) qvel addresses of the free joint
    joint_qpos: np.ndarray  # (32,)
    joint_dof: np.ndarray  # (32,)
    actuator: np.ndarray  # (32,)

    def get_pin_state(self, data: mujoco.MjData) -> tuple[np.ndarray, np.ndarray]:
        """Pinocchio (q (39,), v (38,)) of the robot from MjData."""
        qpos = np.concatenate([data.qpos[self.base_qpos], data.qpos[self.joint_qpos]])
        qvel = np.concatenate([data.qvel[self.base_dof], data.qvel[self.joint_dof]])
        q = conventions.mujoco_to_pin_q(qpos)
        return q, conventions.mujoco_to_pin_v(q, qvel)

    def set_pin_state(
        self, data: mujoco.MjData, q: np.ndarray, v: np.ndarray | None = None
    ) -> None:
        """Write Pinocchio q (39,) and v (38,) (default 0) into MjData."""
        v = np.zeros(len(q) - 1) if v is None else v
        qpos, qvel = conventions.pin_to_mujoco_q(q), conventions.pin_to_mujoco_v(q, v)
        data.qpos[self.base_qpos], data.qpos[self.joint_qpos] = qpos[:7], qpos[7:]
        data.qvel[self.base_dof], data.qvel[self.joint_dof] = qvel[:6], qvel[6:]


def robot_index(model: mujoco.MjModel) -> MujocoIndex:
    """Index maps of the robot's free joint, joints and actuators, found by name."""
    root = model.joint("root")
    joints = [model.joint(n) for n in jvrc1.JOINT_NAMES]
    return MujocoIndex(
        base_qpos=root.qposadr[0] + np.arange(7),
        base_dof=root.dofadr[0] + np.arange(6),
        joint_qpos=np.array([j.qposadr[0] for j in joints]),
        joint_dof=np.array([j.dofadr[0] for j in joints]),
        actuator=np.array([model.actuator(n).id for n in jvrc1.JOINT_NAMES]),
    )
