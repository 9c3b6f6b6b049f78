"""Scenes of METHOD.md §10, one description each, built into MuJoCo (mujoco_model.py) and Drake
(drake_model.py).

A scene is a dataclass with every parameter (positions [m], sizes [m], friction, errors [m])
validated on construction, and two methods that reduce it to engine-neutral primitives:
`boxes()` (boxes welded to the world) and `hinged_boards()` (a board on a revolute hinge with a
spring-damper). The ground is the plane z = 0 in every scene. Positions are relative to the
robot's initial stance (jvrc1.initial_configuration(): sole centres at y = +-0.096, x = 0,
facing +x).

Friction: a scene's coefficient is the coefficient of the robot-scene contact. MuJoCo uses the
scene geom's value (higher geom priority); Drake combines 2 m1 m2 / (m1 + m2), so
drake_model.py sets the scene's Drake coefficient so that the combination with the robot's
skin equals the scene's value (needs mu < 2 ROBOT_FRICTION).
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields

import numpy as np

from mcc_drake.errors import ConfigError
from mcc_drake.models.urdf_tree import make_pose, rpy_to_matrix

#: Largest contact friction coefficient a scene may ask for (see the module docstring).
MAX_FRICTION = 1.99


@dataclass(frozen=True)
class SceneBox:
    """A box welded to the world: half extents (3,) [m], X_WG (4,4), friction, rgba."""

    name: str
    half_size: np.ndarray
    X_WG: np.ndarray
    friction: float
    rgba: tuple[float, float, float, float] = (0.6, 0.6, 0.65, 1.0)


@dataclass(frozen=True)
class HingedBoard:
    """A box on a revolute hinge to the world.

    X_WH: hinge frame (axis = its y axis); X_HG: board box centre in the hinge frame.
    stiffness [N m/rad], damping [N m s/rad] about the hinge, nominal angle 0, limits [rad].
    """

    name: str
    half_size: np.ndarray
    X_WH: np.ndarray
    X_HG: np.ndarray
    mass: float
    stiffness: float
    damping: float
    lower: float
    upper: float
    friction: float
    rgba: tuple[float, float, float, float] = (0.8, 0.6, 0.4, 1.0)
    # [kg m^2] extra rotational inertia about the hinge axis (MuJoCo's joint armature).
    armature: float = 0.0

    def inertia_about_com(self) -> np.ndarray:
        """Solid-box rotational inertia (3,3) [kg m^2] about its centre, box axes."""
        a, b, c = 2.0 * np.asarray(self.half_size)
        return self.mass / 12.0 * np.diag([b * b + c * c, a * a + c * c, a * a + b * b])


def _check_range(obj, name: str, lo: float, hi: float, *, lo_open: bool = False) -> None:
    value = getattr(obj, name)
    values = np.atleast_1d(np.asarray(value, dtype=float))
    ok = np.all(values > lo) if lo_open else np.all(values >= lo)
    if not (ok and np.all(values <= hi) and np.all(np.isfinite(values))):
        bracket = "(" if lo_open else "["
        raise ConfigError(
            f"{type(obj).__name__}.{name} = {value}: allowed range is {bracket}{lo}, {hi}]"
        )


def _check_vector(obj, name: str, n: int) -> None:
    value = getattr(obj, name)
    if np.asarray(value, dtype=float).shape != (n,):
        raise ConfigError(f"{type(obj).__name__}.{name} = {value}: must be a list of {n} numbers")


@dataclass
class FlatScene:
    """Flat ground only."""

    # Robot-ground friction coefficient.
    ground_friction: float = 1.0

    name = "flat"

    def __post_init__(self) -> None:
        _check_range(self, "ground_friction", 0.0, MAX_FRICTION, lo_open=True)

    def boxes(self) -> list[SceneBox]:
        return []

    def hinged_boards(self) -> list[HingedBoard]:
        return []


@dataclass
class ElbowWallScene(FlatScene):
    """(A) A wall inclined by `inclination` to the robot's right; the elbow leans on it.

    The wall's top surface is a plane through (x, wall_y, elbow_height + wall_height_error)
    whose normal (pointing to the robot and up) is (0, sin(inclination), cos(inclination)).
    """

    # y [m] of the line where the wall surface is at the nominal elbow height.
    wall_y: float = -0.65
    # Nominal height [m] of the elbow contact on the wall.
    elbow_height: float = 1.0
    # Height error [m] of the real wall w.r.t. the nominal one (+ = higher).
    wall_height_error: float = 0.0
    # Inclination of the wall surface w.r.t. the horizontal [deg].
    inclination_deg: float = 45.0
    # Wall extent along x [m] (start, end), width along its slope [m], thickness [m].
    wall_x_range: list[float] = field(default_factory=lambda: [-0.5, 2.5])
    wall_slope_width: float = 0.6
    wall_thickness: float = 0.05
    # Robot-wall friction coefficient.
    wall_friction: float = 0.5

    name = "elbow-wall"

    def __post_init__(self) -> None:
        super().__post_init__()
        _check_range(self, "wall_y", -5.0, -0.2)
        _check_range(self, "elbow_height", 0.3, 2.0)
        _check_range(self, "wall_height_error", -0.3, 0.3)
        _check_range(self, "inclination_deg", 0.0, 90.0)
        _check_vector(self, "wall_x_range", 2)
        if not self.wall_x_range[1] > self.wall_x_range[0]:
            raise ConfigError(
                f"ElbowWallScene.wall_x_range = {self.wall_x_range}: need start < end"
            )
        _check_range(self, "wall_slope_width", 0.0, 5.0, lo_open=True)
        _check_range(self, "wall_thickness", 0.0, 1.0, lo_open=True)
        _check_range(self, "wall_friction", 0.0, MAX_FRICTION, lo_open=True)

    def boxes(self) -> list[SceneBox]:
        theta = np.deg2rad(self.inclination_deg)
        R_WG = rpy_to_matrix(np.array([-theta, 0.0, 0.0]))  # box z -> (0, sin, cos)
        x0, x1 = self.wall_x_range
        p_surface = np.array(
            [0.5 * (x0 + x1), self.wall_y, self.elbow_height + self.wall_height_error]
        )
        p_WG = p_surface - R_WG[:, 2] * 0.5 * self.wall_thickness
        half = np.array([0.5 * (x1 - x0), 0.5 * self.wall_slope_width, 0.5 * self.wall_thickness])
        return [SceneBox("wall", half, make_pose(R_WG, p_WG), self.wall_friction)]


@dataclass
class KneeContactScene(FlatScene):
    """(B) A block in front of the robot for the left knee, and a bar for the right hand."""

    # Block top centre (x, y) [m] and nominal top height [m].
    block_xy: list[float] = field(default_factory=lambda: [0.25, 0.096])
    block_height: float = 0.35
    # Height error [m] of the real block w.r.t. the nominal one (+ = higher).
    block_height_error: float = 0.0
    # Block footprint (x, y) [m].
    block_size: list[float] = field(default_factory=lambda: [0.10, 0.10])
    block_friction: float = 1.0
    # Horizontal bar along y for the right hand: centre (x, y, z) [m], length [m] (0: no bar),
    # radius [m].
    bar_center: list[float] = field(default_factory=lambda: [0.40, -0.35, 1.0])
    bar_length: float = 0.4
    bar_radius: float = 0.02
    bar_friction: float = 1.0

    name = "knee-contact"

    def __post_init__(self) -> None:
        super().__post_init__()
        _check_vector(self, "block_xy", 2)
        _check_range(self, "block_height", 0.0, 1.5, lo_open=True)
        _check_range(self, "block_height_error", -0.2, 0.2)
        if not self.block_height + self.block_height_error > 0.0:
            raise ConfigError("KneeContactScene.block_height + block_height_error must be > 0 [m]")
        _check_vector(self, "block_size", 2)
        _check_range(self, "block_size", 0.0, 2.0, lo_open=True)
        _check_vector(self, "bar_center", 3)
        _check_range(self, "bar_length", 0.0, 5.0)
        _check_range(self, "bar_radius", 0.0, 0.2, lo_open=True)
        _check_range(self, "block_friction", 0.0, MAX_FRICTION, lo_open=True)
        _check_range(self, "bar_friction", 0.0, MAX_FRICTION, lo_open=True)

    def boxes(self) -> list[SceneBox]:
        h = self.block_height + self.block_height_error
        block = SceneBox(
            "knee_block",
            np.array([0.5 * self.block_size[0], 0.5 * self.block_size[1], 0.5 * h]),
            make_pose(np.eye(3), np.array([*self.block_xy, 0.5 * h])),
            self.block_friction,
        )
        if self.bar_length == 0.0:
            return [block]
        # The bar is a square-section box (flat faces make a well-defined grasp contact).
        r = self.bar_radius
        bar = SceneBox(
            "hand_bar",
            np.array([r, 0.5 * self.bar_length, r]),
            make_pose(np.eye(3), np.array(self.bar_center, dtype=float)),
            self.bar_friction,
            (0.3, 0.3, 0.35, 1.0),
        )
        return [block, bar]


@dataclass
class SittingScene(FlatScene):
    """(C) A seat board on a pitch hinge with a spring-damper, on a narrow support block.

    Defaults: the reference's seat (METHOD.md §10 C): a 0.10 m deep, 0.50 m wide, 0.02 m thick,
    10 kg board centred at x = 0.2, hinged in pitch through its centre (100 N m/rad,
    200 N m s/rad, armature 100 kg m^2, +-0.5 rad), top face at z = seat_height. The hinge is
    at (hinge_xy, seat_height - thickness / 2), the board's centre when board_offset_x = 0.
    The seat is high enough that the feet of a seated JVRC1 hang free at every hinge angle
    (see motions/sitting.yaml).
    """

    # Hinge position (x, y) [m]; the board's top surface is at seat_height at angle 0.
    hinge_xy: list[float] = field(default_factory=lambda: [0.2, 0.0])
    seat_height: float = 0.735
    # Board size (depth along x, width along y, thickness) [m], mass [kg].
    board_size: list[float] = field(default_factory=lambda: [0.10, 0.50, 0.02])
    board_mass: float = 10.0
    # Board centre offset along x from the hinge [m] (0: hinge under the middle).
    board_offset_x: float = 0.0
    # Hinge spring stiffness [N m/rad], damping [N m s/rad], angle range +-[rad], armature
    # (rotational inertia added about the hinge axis, as the reference scene's) [kg m^2].
    hinge_stiffness: float = 100.0
    hinge_damping: float = 200.0
    hinge_range: float = 0.5
    hinge_armature: float = 100.0
    # Support block footprint (x, y) [m] under the hinge (its top is just below the board).
    support_size: list[float] = field(default_factory=lambda: [0.04, 0.30])
    seat_friction: float = 1.0

    name = "sitting"

    def __post_init__(self) -> None:
        super().__post_init__()
        _check_vector(self, "hinge_xy", 2)
        _check_range(self, "seat_height", 0.1, 1.5)
        _check_vector(self, "board_size", 3)
        _check_range(self, "board_size", 0.0, 3.0, lo_open=True)
        _check_range(self, "board_mass", 0.0, 100.0, lo_open=True)
        _check_range(self, "board_offset_x", -1.0, 1.0)
        _check_range(self, "hinge_stiffness", 0.0, 1e6)
        _check_range(self, "hinge_damping", 0.0, 1e6)
        _check_range(self, "hinge_range", 0.0, np.pi / 2, lo_open=True)
        _check_range(self, "hinge_armature", 0.0, 1e4)
        _check_vector(self, "support_size", 2)
        _check_range(self, "support_size", 0.0, 3.0, lo_open=True)
        _check_range(self, "seat_friction", 0.0, MAX_FRICTION, lo_open=True)
        if not self._support_top() > 0.0:
            raise ConfigError("SittingScene.seat_height is too low for the board and its "
                              "support block (need seat_height > board_size[2] + 0.03 m)")

    def _hinge_z(self) -> float:
        return self.seat_height - 0.5 * self.board_size[2]

    def _support_top(self) -> float:
        """[m] top of the support block: below the lowest point the board's underside reaches
        over the support's footprint at the hinge limits, with 5 mm to spare."""
        x = 0.5 * self.support_size[0] + abs(self.board_offset_x)
        a = self.hinge_range
        drop = 0.5 * self.board_size[2] * np.cos(a) + x * np.sin(a)
        return self._hinge_z() - drop - 0.005

    def boxes(self) -> list[SceneBox]:
        h = self._support_top()
        half = np.array([0.5 * self.support_size[0], 0.5 * self.support_size[1], 0.5 * h])
        p = np.array([*self.hinge_xy, 0.5 * h])
        return [SceneBox("seat_support", half, make_pose(np.eye(3), p), self.seat_friction)]

    def hinged_boards(self) -> list[HingedBoard]:
        half = 0.5 * np.asarray(self.board_size, dtype=float)
        X_WH = make_pose(np.eye(3), np.array([*self.hinge_xy, self._hinge_z()]))
        X_HG = make_pose(np.eye(3), np.array([self.board_offset_x, 0.0, 0.0]))
        return [
            HingedBoard(
                "seat_board",
                half,
                X_WH,
                X_HG,
                self.board_mass,
                self.hinge_stiffness,
                self.hinge_damping,
                -self.hinge_range,
                self.hinge_range,
                self.seat_friction,
                armature=self.hinge_armature,
            )
        ]


SCENES: dict[str, type[FlatScene]] = {
    cls.name: cls for cls in (FlatScene, ElbowWallScene, KneeContactScene, SittingScene)
}


def make_scene(name: str, params: dict | None = None) -> FlatScene:
    """The scene called `name` ("flat", "elbow-wall", "knee-contact", "sitting") with its
    parameters overridden by `params`. Raises ConfigError for an unknown name or field."""
    if name not in SCENES:
        raise ConfigError(f"scene = {name!r}: allowed values are {sorted(SCENES)}")
    cls = SCENES[name]
    allowed = {f.name for f in fields(cls)}
    unknown = sorted(set(params or {}) - allowed)
    if unknown:
        raise ConfigError(
            f"scene {name!r}: unknown parameter(s) {unknown}; allowed: {sorted(allowed)}"
        )
    return cls(**(params or {}))


def resolve_scene(scene: str | FlatScene | None, params: dict | None = None) -> FlatScene:
    """A scene object from a name (with optional overrides), an object, or None (flat)."""
    if scene is None:
        scene = "flat"
    if isinstance(scene, FlatScene):
        if params:
            raise ConfigError("scene parameters are given twice (scene object and params)")
        return scene
    if isinstance(scene, str):
        return make_scene(scene, params)
    raise ConfigError(f"scene = {scene!r}: must be a scene name or a scene dataclass")
