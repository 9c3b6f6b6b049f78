"""The motion-file schema (METHOD.md §9): typed sections, their strict reading and the
checks of a file's times, and the geometry built from its poses and contacts.

A motion file (YAML, `mcc_drake/models/motions/*.yaml`) gives by hand the timing, location and
area of every contact, plus piecewise-constant nominal CoM / base-orientation targets:

    duration: 6.0                      # [s]
    com:
      targets:                         # [time s, CoM position m, base rpy rad], held until next
        - {time: 0.0, position: [0.0, 0.0, 0.78], rpy: [0, 0, 0]}
    limbs:
      left_foot:
        initial_contact: {position: [0.0, 0.1, 0.0], rpy: [3.14159265, 0, 0]}
        commands:
          - {action: remove, start: 1.0, end: 1.3}            # unload 0.1 s, then withdraw
          - action: add                                        # swing [start, end], touch down
            start: 1.3
            end: 2.3
            contact: {position: [0.2, 0.1, 0.0], rpy: [3.14159265, 0, 0], mu: 0.5}
            swing: {mid_offset: 0.08}

Poses are those of the limb's contact frame L in world (LIMB_FRAMES of models/jvrc1.py): its
z axis is the OUTWARD skin normal, so a sole on the floor has rpy = (pi, 0, 0) and "away from
the surface" is -z_L. Contact vertices are (x, y[, z]) in L [m]; the ContactConstraint built
from them has R_WC = R_WL Rx(pi) (z into the robot), as contact.py requires.

Timing: an `add` swings the limb over [start, end] and touches down at `end` (or earlier, on
early touch-down detection); its weight ramps 0 -> 1 over `ramp_duration`. A `remove` ramps the
weight 1 -> 0 over [start, start + ramp_duration] with the limb held, then moves the limb
until `end` by `withdraw_offset` along -z_L (or to the free `pose` given). A contact is in the
MPC horizon at every knot where its weight is > 0. The plan is built by control/motion.py.
"""

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from mcc_drake.control.contact import ContactConstraint
from mcc_drake.control.so3 import R_FLIP_NORMAL, rpy_to_matrix
from mcc_drake.control.swing import SwingParams, pose
from mcc_drake.models.jvrc1 import SOLE_HALF_SIZE
from mcc_drake.typed_yaml import FieldError

MOTIONS_DIR = Path(__file__).resolve().parents[1] / "models" / "motions"

LIMB_NAMES = (
    "left_foot", "right_foot", "left_knee", "right_knee", "left_thigh", "right_thigh",
    "right_elbow", "left_elbow", "right_hand", "left_hand",
)  # fmt: skip
# Default contact rectangles, half sizes (x, y) [m] in the contact frame (METHOD.md §1).
DEFAULT_HALF_SIZES = {
    "foot": SOLE_HALF_SIZE, "knee": (0.03, 0.03), "thigh": (0.05, 0.03), "elbow": (0.05, 0.03),
    "hand": (0.02, 0.02),
}  # fmt: skip
# Default friction coefficients (METHOD.md §1: 0.5, 1.0 for thighs and hand grasps).
DEFAULT_MU = {"foot": 0.5, "knee": 0.5, "thigh": 1.0, "elbow": 0.5, "hand": 1.0}
_REQUIRED = {"required": True}


def _kind(limb: str) -> str:
    return limb.split("_", 1)[1]


# ----------------------------------------------------------------------------- file schema
@dataclass
class PoseSpec:
    """A free pose of a limb's contact frame in world."""

    # [m] position of the contact frame origin in W.
    position: list[float] = field(default_factory=list, metadata=_REQUIRED)
    # [rad] roll, pitch, yaw of the contact frame in W (R = Rz Ry Rx).
    rpy: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])


@dataclass
class ContactSpec:
    """A contact: pose of the limb's contact frame in world, polygon, friction."""

    # [m] position of the contact frame origin in W.
    position: list[float] = field(default_factory=list, metadata=_REQUIRED)
    # [rad] roll, pitch, yaw of the contact frame in W (z = outward skin normal).
    rpy: list[float] = field(default_factory=list, metadata=_REQUIRED)
    # [m] polygon vertices (k, 2) or (k, 3) in the contact frame; None = the limb's default.
    vertices: list[list[float]] | None = None
    # [-] friction coefficient; None = the limb's default (DEFAULT_MU).
    mu: float | None = None
    # Whether this contact's wrench is measured by the limb's tactile sheet.
    tactile: bool = False
    # Hand grasping a bar along the contact frame x axis (ContactConstraint.grasp).
    grasp: bool = False


@dataclass
class LimbCommand:
    """One timed command of a limb: `add` (swing, then contact) or `remove` (withdraw)."""

    # "add" or "remove".
    action: str = field(default="", metadata=_REQUIRED)
    # [s] start time of the command.
    start: float = field(default=0.0, metadata=_REQUIRED)
    # [s] end time (add: touch-down; remove: end of the withdraw motion).
    end: float = field(default=0.0, metadata=_REQUIRED)
    # add only: the contact to make at `end`.
    contact: ContactSpec | None = None
    # add only: swing shape.
    swing: SwingParams = field(default_factory=SwingParams)
    # remove only: [m] distance to withdraw along -z_L when `pose` is not given.
    withdraw_offset: float = 0.03
    # remove only: free pose to move to after lift-off (instead of the withdraw offset).
    pose: PoseSpec | None = None
    # remove only: after lift-off only the limb's orientation is tracked, e.g. a foot lifted
    # so that its knee can be placed: two position targets on one leg would pull against
    # each other during the knee's swing.
    orientation_only: bool = False


@dataclass
class LimbSpec:
    """Initial state and commands of one limb."""

    # The limb is in this contact at t = 0 (exclusive with initial_pose).
    initial_contact: ContactSpec | None = None
    # The limb is free at this pose at t = 0 (needed before a free limb's first add).
    initial_pose: PoseSpec | None = None
    # Chronological, non-overlapping commands.
    commands: list[LimbCommand] = field(default_factory=list)


@dataclass
class ComTarget:
    """A nominal CoM / base-orientation target, held from `time` until the next one."""

    # [s] time the target becomes active.
    time: float = field(default=0.0, metadata=_REQUIRED)
    # [m] CoM position in W (or offset from the feet average if com.relative_to_feet).
    position: list[float] = field(default_factory=list, metadata=_REQUIRED)
    # [rad] base roll, pitch, yaw in W.
    rpy: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])


@dataclass
class ComSpec:
    # Positions are offsets from the average of the two feet's planned positions (world axes).
    relative_to_feet: bool = False
    # Piecewise-constant targets in time order (the MPC preview smooths the steps).
    targets: list[ComTarget] = field(default_factory=list, metadata=_REQUIRED)


@dataclass
class TouchDownSpec:
    """Early touch-down detection (METHOD.md §9), and late touch-down handling.

    Late touch-down (`late`): when an add-swing of a limb with a force measurement ends and
    the limb reads less than `late_normal_force`, its contact does not start: the limb keeps
    moving along its contact normal (z of the contact frame, into the surface) at
    `approach_speed` for at most `max_approach`, carrying no planned force (weight 0; the
    MPC, the stabilizer and the distribution plan without it), until it reads the force;
    the contact then starts there, its weight ramping in from that moment, as for an early
    touch-down. It makes a surface that is farther than planned (a lower wall) safe: without
    it the distribution asks the missing contact for force and the robot leans into the
    void. Limbs without a measurement (e.g. tactile feedback off) keep the nominal timing.
    """

    enabled: bool = True
    # [s] detection allowed when at most this much swing time remains.
    remaining_time: float = 0.2
    # [m] maximum distance of the swing pose from the target.
    position_error: float = 0.05
    # [N] minimum measured normal force.
    normal_force: float = 50.0
    # Late touch-down handling for: "none", "tactile" (contacts marked tactile), "all".
    late: str = "none"
    # [N] normal force that counts as contact at and after the swing end.
    late_normal_force: float = 20.0
    # [m/s] approach speed along the contact normal while waiting, > 0.
    approach_speed: float = 0.02
    # [m] farthest approach beyond the planned contact pose, > 0.
    max_approach: float = 0.05


@dataclass
class InitialConfigurationSpec:
    """The robot configuration the motion starts from (simulated robot and controller alike),
    when it is not the standing posture of jvrc1.initial_configuration(), e.g. seated."""

    # [m] pelvis (base) position in W; None = the standing posture's (valid when the leg
    # joints keep their standing values).
    base_position: list[float] | None = None
    # [rad] pelvis roll, pitch, yaw in W; None = the standing posture's (level).
    base_rpy: list[float] | None = None
    # [rad] joint angles by name (JOINT_NAMES); the others keep INITIAL_JOINT_POSITIONS.
    joints: dict[str, float] = field(default_factory=dict)


@dataclass
class MotionSpec:
    """A whole motion file."""

    name: str = ""
    description: str = ""
    # [s] nominal length of the motion (the plan holds its last state afterwards).
    duration: float = field(default=0.0, metadata=_REQUIRED)
    # [s] contact weight ramp at contact start / end.
    ramp_duration: float = 0.1
    touch_down: TouchDownSpec = field(default_factory=TouchDownSpec)
    # Named scene values this motion assumes [m] (documentation the scene builder can read).
    scene: dict[str, list[float]] = field(default_factory=dict)
    com: ComSpec = field(default_factory=ComSpec, metadata=_REQUIRED)
    limbs: dict[str, LimbSpec] = field(default_factory=dict, metadata=_REQUIRED)
    # Start configuration; None = jvrc1.initial_configuration() (standing).
    initial_configuration: InitialConfigurationSpec | None = None


# ------------------------------------------------------------------------------ validation
def vec(values: list[float], n: int, key: str) -> np.ndarray:
    if len(values) != n:
        raise FieldError(key, f"expected {n} numbers, got {len(values)}")
    v = np.array(values, dtype=float)
    if not np.isfinite(v).all():
        raise FieldError(key, "values must be finite")
    return v


def pose_of(spec: PoseSpec | ContactSpec, key: str) -> np.ndarray:
    p = vec(spec.position, 3, f"{key}.position")
    return pose(rpy_to_matrix(vec(spec.rpy, 3, f"{key}.rpy")), p)


def _vertices_L(limb: str, spec: ContactSpec, key: str) -> np.ndarray:
    if spec.vertices is None:
        hx, hy = DEFAULT_HALF_SIZES[_kind(limb)]
        return np.array([[hx, hy, 0.0], [-hx, hy, 0.0], [-hx, -hy, 0.0], [hx, -hy, 0.0]])
    if len(spec.vertices) == 0:
        raise FieldError(f"{key}.vertices", "a contact needs at least one vertex")
    rows = []
    for i, v in enumerate(spec.vertices):
        if len(v) not in (2, 3):
            raise FieldError(f"{key}.vertices[{i}]", f"expected (x, y) or (x, y, z), got {v}")
        rows.append(list(v) + [0.0] * (3 - len(v)))
    return vec(sum(rows, []), 3 * len(rows), f"{key}.vertices").reshape(-1, 3)


def make_constraint(limb: str, spec: ContactSpec, X_WL: np.ndarray, key: str):
    mu = DEFAULT_MU[_kind(limb)] if spec.mu is None else spec.mu
    if not mu > 0.0:
        raise FieldError(f"{key}.mu", f"must be > 0, got {mu}")
    R_WC = X_WL[:3, :3] @ R_FLIP_NORMAL  # C (z into the robot) is L turned by pi about x
    if spec.grasp:
        return ContactConstraint.grasp(limb, X_WL[:3, 3], R_WC, mu=mu)
    vertices_W = _vertices_L(limb, spec, key) @ X_WL[:3, :3].T + X_WL[:3, 3]
    return ContactConstraint(limb, vertices_W, R_WC, mu)


def initial_q(spec: InitialConfigurationSpec) -> np.ndarray:
    """Pinocchio q (39,) [p_WB, quat_WB xyzw, joints] of an initial_configuration section."""
    from mcc_drake import conventions
    from mcc_drake.models import jvrc1

    key = "initial_configuration"
    q = jvrc1.initial_configuration()
    unknown = sorted(set(spec.joints) - set(jvrc1.JOINT_NAMES))
    if unknown:
        raise FieldError(f"{key}.joints", f"unknown joint(s) {unknown}")
    for name, angle in spec.joints.items():
        if not np.isfinite(angle):
            raise FieldError(f"{key}.joints.{name}", "must be finite")
        q[7 + jvrc1.JOINT_NAMES.index(name)] = angle
    if spec.base_position is not None:
        q[:3] = vec(spec.base_position, 3, f"{key}.base_position")
    if spec.base_rpy is not None:
        R = rpy_to_matrix(vec(spec.base_rpy, 3, f"{key}.base_rpy"))
        q[3:7] = conventions.matrix_to_quat_xyzw(R)
    return q


def _check_touch_down(td: TouchDownSpec) -> None:
    if td.late not in ("none", "tactile", "all"):
        raise FieldError("touch_down.late", f"allowed values are none, tactile, all; got "
                          f"{td.late!r}")  # fmt: skip
    for name in ("remaining_time", "position_error", "normal_force", "late_normal_force",
                 "approach_speed", "max_approach"):
        value = getattr(td, name)
        if not (np.isfinite(value) and value > 0.0):
            raise FieldError(f"touch_down.{name}", f"must be > 0, got {value}")


def check_times(spec: MotionSpec) -> None:
    _check_touch_down(spec.touch_down)
    if not spec.duration > 0.0:
        raise FieldError("duration", f"must be > 0, got {spec.duration}")
    if not 0.0 < spec.ramp_duration <= 1.0:
        raise FieldError("ramp_duration", f"must be in (0, 1] s, got {spec.ramp_duration}")
    if not spec.com.targets:
        raise FieldError("com.targets", "needs at least one target")
    times = [c.time for c in spec.com.targets]
    for i in range(1, len(times)):
        if not times[i] > times[i - 1]:
            raise FieldError(f"com.targets[{i}].time", f"times out of order: {times[i]} "
                              f"after {times[i - 1]}")  # fmt: skip
    for limb, ls in spec.limbs.items():
        if limb not in LIMB_NAMES:
            raise FieldError(f"limbs.{limb}", f"unknown limb; expected one of {LIMB_NAMES}")
        previous_end = -np.inf
        for i, cmd in enumerate(ls.commands):
            key = f"limbs.{limb}.commands[{i}]"
            if not (np.isfinite(cmd.start) and np.isfinite(cmd.end) and cmd.start >= 0.0):
                raise FieldError(key, "start and end must be finite and >= 0")
            if not cmd.end > cmd.start:
                raise FieldError(f"{key}.end", f"times out of order: end {cmd.end} <= start "
                                  f"{cmd.start}")  # fmt: skip
            if cmd.start < previous_end:
                raise FieldError(f"{key}.start", f"overlaps the previous command of {limb} "
                                  f"(start {cmd.start} < previous end {previous_end})")  # fmt: skip
            previous_end = cmd.end


