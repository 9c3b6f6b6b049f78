"""Motion files and the contact plan (METHOD.md §9, docs/INTERFACES.md "The contact plan").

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
MPC horizon at every knot where its weight is > 0. The plan is pure: `plan_at`.
"""

import bisect
import dataclasses
import types
import typing
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import yaml
from scipy.optimize import nnls

from mcc_drake import yaml_io
from mcc_drake.control.contact import ContactConstraint
from mcc_drake.control.so3 import cross, rpy_to_matrix
from mcc_drake.control.swing import (
    LimbTrajectory,
    SwingParams,
    make_approach,
    make_straight,
    make_swing,
    pose,
)
from mcc_drake.errors import ConfigError
from mcc_drake.models.jvrc1 import FEET, SOLE_HALF_SIZE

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
# R_LC: the constraint frame C (z into the robot) is L turned by pi about x.
_R_LC = np.diag([1.0, -1.0, -1.0])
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


# ------------------------------------------------------------------------ strict conversion
class _FieldError(Exception):
    def __init__(self, key: str, problem: str) -> None:
        super().__init__(key, problem)
        self.key, self.problem = key, problem


def _convert(value: object, tp: object, key: str) -> object:
    """value (plain YAML data) -> tp, failing on unknown keys, missing keys and wrong types."""
    origin, args = typing.get_origin(tp), typing.get_args(tp)
    if origin in (typing.Union, types.UnionType):
        if value is None and type(None) in args:
            return None
        (inner,) = [a for a in args if a is not type(None)]
        return _convert(value, inner, key)
    if dataclasses.is_dataclass(tp):
        return _convert_dataclass(value, tp, key)
    if origin is list:
        if not isinstance(value, list):
            raise _FieldError(key, f"expected a list, got {value!r}")
        return [_convert(v, args[0], f"{key}[{i}]") for i, v in enumerate(value)]
    if origin is dict:
        if not isinstance(value, dict):
            raise _FieldError(key, f"expected a mapping, got {value!r}")
        return {str(k): _convert(v, args[1], f"{key}.{k}") for k, v in value.items()}
    if tp is float and isinstance(value, int | float) and not isinstance(value, bool):
        return float(value)
    if tp in (bool, str) and isinstance(value, tp):
        return value
    raise _FieldError(key, f"expected {getattr(tp, '__name__', tp)}, got {value!r}")


def _convert_dataclass(value: object, cls: type, key: str) -> object:
    if not isinstance(value, dict):
        raise _FieldError(key, f"expected a mapping ({cls.__name__}), got {value!r}")
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls)}
    unknown = sorted(set(map(str, value)) - set(fields))
    if unknown:
        raise _FieldError(key, f"unknown key(s) {unknown}; allowed: {sorted(fields)}")
    kwargs = {}
    for name, f in fields.items():
        sub = f"{key}.{name}" if key else name
        if name in value:
            kwargs[name] = _convert(value[name], hints[name], sub)
        elif f.metadata.get("required"):
            raise _FieldError(sub, "missing required key")
    try:
        return cls(**kwargs)
    except ConfigError as e:
        raise _FieldError(key, str(e)) from None


# ------------------------------------------------------------------------------ validation
def _vec(values: list[float], n: int, key: str) -> np.ndarray:
    if len(values) != n:
        raise _FieldError(key, f"expected {n} numbers, got {len(values)}")
    v = np.array(values, dtype=float)
    if not np.isfinite(v).all():
        raise _FieldError(key, "values must be finite")
    return v


def _pose_of(spec: PoseSpec | ContactSpec, key: str) -> np.ndarray:
    p = _vec(spec.position, 3, f"{key}.position")
    return pose(rpy_to_matrix(_vec(spec.rpy, 3, f"{key}.rpy")), p)


def _vertices_L(limb: str, spec: ContactSpec, key: str) -> np.ndarray:
    if spec.vertices is None:
        hx, hy = DEFAULT_HALF_SIZES[_kind(limb)]
        return np.array([[hx, hy, 0.0], [-hx, hy, 0.0], [-hx, -hy, 0.0], [hx, -hy, 0.0]])
    if len(spec.vertices) == 0:
        raise _FieldError(f"{key}.vertices", "a contact needs at least one vertex")
    rows = []
    for i, v in enumerate(spec.vertices):
        if len(v) not in (2, 3):
            raise _FieldError(f"{key}.vertices[{i}]", f"expected (x, y) or (x, y, z), got {v}")
        rows.append(list(v) + [0.0] * (3 - len(v)))
    return _vec(sum(rows, []), 3 * len(rows), f"{key}.vertices").reshape(-1, 3)


def _make_constraint(limb: str, spec: ContactSpec, X_WL: np.ndarray, key: str):
    mu = DEFAULT_MU[_kind(limb)] if spec.mu is None else spec.mu
    if not mu > 0.0:
        raise _FieldError(f"{key}.mu", f"must be > 0, got {mu}")
    R_WC = X_WL[:3, :3] @ _R_LC
    if spec.grasp:
        return ContactConstraint.grasp(limb, X_WL[:3, 3], R_WC, mu=mu)
    vertices_W = _vertices_L(limb, spec, key) @ X_WL[:3, :3].T + X_WL[:3, 3]
    return ContactConstraint(limb, vertices_W, R_WC, mu)


def _initial_q(spec: InitialConfigurationSpec) -> np.ndarray:
    """Pinocchio q (39,) [p_WB, quat_WB xyzw, joints] of an initial_configuration section."""
    from mcc_drake import conventions
    from mcc_drake.models import jvrc1

    key = "initial_configuration"
    q = jvrc1.initial_configuration()
    unknown = sorted(set(spec.joints) - set(jvrc1.JOINT_NAMES))
    if unknown:
        raise _FieldError(f"{key}.joints", f"unknown joint(s) {unknown}")
    for name, angle in spec.joints.items():
        if not np.isfinite(angle):
            raise _FieldError(f"{key}.joints.{name}", "must be finite")
        q[7 + jvrc1.JOINT_NAMES.index(name)] = angle
    if spec.base_position is not None:
        q[:3] = _vec(spec.base_position, 3, f"{key}.base_position")
    if spec.base_rpy is not None:
        R = rpy_to_matrix(_vec(spec.base_rpy, 3, f"{key}.base_rpy"))
        q[3:7] = conventions.matrix_to_quat_xyzw(R)
    return q


def _check_touch_down(td: TouchDownSpec) -> None:
    if td.late not in ("none", "tactile", "all"):
        raise _FieldError("touch_down.late", f"allowed values are none, tactile, all; got "
                          f"{td.late!r}")  # fmt: skip
    for name in ("remaining_time", "position_error", "normal_force", "late_normal_force",
                 "approach_speed", "max_approach"):
        value = getattr(td, name)
        if not (np.isfinite(value) and value > 0.0):
            raise _FieldError(f"touch_down.{name}", f"must be > 0, got {value}")


def _check_times(spec: MotionSpec) -> None:
    _check_touch_down(spec.touch_down)
    if not spec.duration > 0.0:
        raise _FieldError("duration", f"must be > 0, got {spec.duration}")
    if not 0.0 < spec.ramp_duration <= 1.0:
        raise _FieldError("ramp_duration", f"must be in (0, 1] s, got {spec.ramp_duration}")
    if not spec.com.targets:
        raise _FieldError("com.targets", "needs at least one target")
    times = [c.time for c in spec.com.targets]
    for i in range(1, len(times)):
        if not times[i] > times[i - 1]:
            raise _FieldError(f"com.targets[{i}].time", f"times out of order: {times[i]} "
                              f"after {times[i - 1]}")  # fmt: skip
    for limb, ls in spec.limbs.items():
        if limb not in LIMB_NAMES:
            raise _FieldError(f"limbs.{limb}", f"unknown limb; expected one of {LIMB_NAMES}")
        previous_end = -np.inf
        for i, cmd in enumerate(ls.commands):
            key = f"limbs.{limb}.commands[{i}]"
            if not (np.isfinite(cmd.start) and np.isfinite(cmd.end) and cmd.start >= 0.0):
                raise _FieldError(key, "start and end must be finite and >= 0")
            if not cmd.end > cmd.start:
                raise _FieldError(f"{key}.end", f"times out of order: end {cmd.end} <= start "
                                  f"{cmd.start}")  # fmt: skip
            if cmd.start < previous_end:
                raise _FieldError(f"{key}.start", f"overlaps the previous command of {limb} "
                                  f"(start {cmd.start} < previous end {previous_end})")  # fmt: skip
            previous_end = cmd.end


# ---------------------------------------------------------------------------------- runtime
@dataclass(frozen=True, eq=False)
class ContactPhase:
    """One contact of one limb: active on [t_on, t_off + ramp) with weight ramps."""

    limb: str
    # [s] touch-down (-inf for an initial contact).
    t_on: float
    # [s] start of the unloading ramp (inf if never removed).
    t_off: float
    X_WL: np.ndarray
    constraint: ContactConstraint
    tactile: bool

    def __post_init__(self) -> None:
        self.X_WL.flags.writeable = False  # shared by every plan that lists this contact

    def weight(self, t: float, ramp: float) -> float:
        """Weight in [0, 1]: ramps up over [t_on, t_on + ramp], down over [t_off, t_off + ramp]."""
        up = (t - self.t_on) / ramp
        down = (self.t_off + ramp - t) / ramp
        return float(min(max(min(up, down), 0.0), 1.0))


@dataclass(frozen=True)
class TouchDown:
    """An early touch-down: the `command`-th command of `limb` touched down at `time`."""

    limb: str
    command: int
    # [s] detection time.
    time: float
    # (4, 4) swing pose at detection, the contact pose from then on.
    X_WL: tuple[tuple[float, ...], ...]


@dataclass(frozen=True)
class SequenceState:
    """The touch-down state of a ContactSequence (kept in its Context): the detected
    touch-downs (early, on time or late), and the contacts still waiting for a late one,
    as (limb, command) pairs."""

    touchdowns: tuple[TouchDown, ...] = ()
    pending: tuple[tuple[str, int], ...] = ()

    def __deepcopy__(self, memo) -> "SequenceState":
        # Frozen and made of tuples of frozen records: a copy is the object itself. Drake
        # clones abstract state (copy.deepcopy) twice per period for the unrestricted update.
        return self


@dataclass
class PlannedContact:
    limb: str
    # Planned polygon at the planned pose, world frame.
    constraint: ContactConstraint
    # [0, 1], ramps over ramp_duration at contact start / end.
    weight: float
    # (4, 4) planned pose of the limb's contact frame in W.
    X_WC: np.ndarray
    tactile: bool


@dataclass
class LimbTarget:
    # (4, 4) target pose of the limb's contact frame in W.
    X_WL: np.ndarray
    # (6,) [omega; v] in W [rad/s, m/s].
    V_WL: np.ndarray
    # (6,) [omega_dot; a] in W [rad/s^2, m/s^2].
    A_WL: np.ndarray
    in_contact: bool
    # False: only the orientation of the limb is a target (LimbCommand.orientation_only).
    track_position: bool = True


@dataclass
class ContactPlan:
    """The output of ContactSequence (docs/INTERFACES.md). Treat every array as read-only."""

    # [s] the time the plan is for.
    t: float
    contacts: list[PlannedContact]
    # One list per MPC knot l = 0..N-1 at t + l dt (empty = flight).
    horizon_contacts: list[list[ContactConstraint]]
    # (N+1, 12) [c, rpy, v, omega] per knot; the velocities are zero (piecewise-constant ref).
    x_ref: np.ndarray
    limb_targets: dict[str, LimbTarget]
    # (3,) [m] planned-force-weighted average of the planned contact points.
    anchor_W: np.ndarray


def _frozen(a: np.ndarray) -> np.ndarray:
    a.flags.writeable = False
    return a


_ZERO6 = _frozen(np.zeros(6))


def _hold(X_WL: np.ndarray, in_contact: bool) -> LimbTarget:
    return LimbTarget(_frozen(X_WL.copy()), _ZERO6, _ZERO6, in_contact)


@dataclass(frozen=True, eq=False)
class _Swing:
    """A nominal add-swing, for early and late touch-down detection."""

    limb: str
    command: int
    start: float
    end: float
    trajectory: LimbTrajectory
    X_target: np.ndarray
    tactile: bool = False


@dataclass(frozen=True, eq=False)
class _OrientationOnly:
    """A timeline piece whose position is not tracked (see LimbCommand.orientation_only)."""

    piece: object


class _LimbTimeline:
    """Piecewise limb target: pieces[i] (a held LimbTarget or a trajectory) from breaks[i]."""

    def __init__(self) -> None:
        self.breaks: list[float] = [-np.inf]
        self.pieces: list[LimbTarget | LimbTrajectory | None] = [None]
        # (4, 4) pose at t = 0, None if unknown.
        self.initial: np.ndarray | None = None

    def append(self, t: float, piece: LimbTarget | LimbTrajectory,
               orientation_only: bool = False) -> None:
        self.breaks.append(t)
        if orientation_only:
            piece = _OrientationOnly(piece)
        self.pieces.append(piece)

    def target(self, t: float) -> LimbTarget | None:
        piece = self.pieces[bisect.bisect_right(self.breaks, t) - 1]
        if isinstance(piece, _OrientationOnly):
            inner = piece.piece
            target = (LimbTarget(*inner.evaluate(t), in_contact=False)
                      if isinstance(inner, LimbTrajectory) else inner)
            return dataclasses.replace(target, track_position=False)
        if isinstance(piece, LimbTrajectory):
            return LimbTarget(*piece.evaluate(t), in_contact=False)
        return piece

    def planned_position(self, t: float) -> np.ndarray:
        """Where the limb is going at time t [m]: its held pose or its swing's end."""
        piece = self.pieces[bisect.bisect_right(self.breaks, t) - 1]
        if isinstance(piece, _OrientationOnly):
            piece = piece.piece
        if isinstance(piece, LimbTrajectory):
            return piece.pose(piece.t_end)[:3, 3]
        if piece is None:
            if self.initial is None:
                raise _FieldError("com.relative_to_feet", "a foot has no known pose")
            return self.initial[:3, 3]
        return piece.X_WL[:3, 3]


class _Timeline:
    """Everything plan_at needs, precomputed for one motion and one touch-down state."""

    def __init__(
        self,
        spec: MotionSpec,
        touchdowns: Mapping[tuple[str, int], TouchDown],
        initial_poses: Mapping[str, np.ndarray],
        pending: frozenset = frozenset(),
    ) -> None:
        self.ramp = spec.ramp_duration
        self._touch_down = spec.touch_down
        self._pending = pending
        self.phases: list[ContactPhase] = []
        self.swings: list[_Swing] = []
        self.limbs: dict[str, _LimbTimeline] = {}
        for limb, ls in spec.limbs.items():
            self.limbs[limb] = self._build_limb(limb, ls, touchdowns, initial_poses.get(limb))
        self._build_com(spec)
        self._build_segments()

    def _build_limb(self, limb, ls, touchdowns, X_init) -> _LimbTimeline:
        key = f"limbs.{limb}"
        if ls.initial_contact is not None and ls.initial_pose is not None:
            raise _FieldError(key, "give initial_contact or initial_pose, not both")
        line, contact, X = _LimbTimeline(), None, X_init
        if ls.initial_contact is not None:
            X = _pose_of(ls.initial_contact, f"{key}.initial_contact")
            c = _make_constraint(limb, ls.initial_contact, X, f"{key}.initial_contact")
            contact = (-np.inf, c, ls.initial_contact.tactile)
        elif ls.initial_pose is not None:
            X = _pose_of(ls.initial_pose, f"{key}.initial_pose")
        # A free limb has no target until its first command (the IK posture task holds it).
        line.initial = X
        if contact is not None:
            line.pieces[0] = _hold(X, True)
        elif X is None and (not ls.commands or ls.commands[0].action != "add"):
            raise _FieldError(key, "needs initial_contact or initial_pose")
        for i, cmd in enumerate(ls.commands):
            ckey = f"{key}.commands[{i}]"
            if cmd.action == "remove":
                if contact is None:
                    raise _FieldError(ckey, f"remove while {limb} is not in contact")
                self.phases.append(ContactPhase(limb, contact[0], cmd.start, X, *contact[1:]))
                X = self._add_withdraw(line, cmd, X, ckey)
                contact = None
            elif cmd.action == "add":
                if contact is not None:
                    raise _FieldError(ckey, f"add while {limb} is in contact (remove it first)")
                if cmd.contact is None:
                    raise _FieldError(f"{ckey}.contact", "an add needs a contact")
                if X is None:
                    raise _FieldError(key, "a free limb needs initial_pose before its first add")
                from_contact = i > 0 or ls.initial_contact is not None
                X, contact = self._add_swing(line, limb, i, cmd, X, from_contact, touchdowns)
            else:
                raise _FieldError(f"{ckey}.action", f"unknown action {cmd.action!r} (add|remove)")
        if contact is not None:
            self.phases.append(ContactPhase(limb, contact[0], np.inf, X, *contact[1:]))
        return line

    def _add_withdraw(self, line, cmd: LimbCommand, X: np.ndarray, key: str) -> np.ndarray:
        if cmd.contact is not None:
            raise _FieldError(f"{key}.contact", "a remove takes no contact")
        lift = cmd.start + self.ramp
        if cmd.end < lift - 1e-12:
            raise _FieldError(f"{key}.end", f"must be >= start + ramp_duration = {lift}")
        if cmd.pose is not None:
            X1 = _pose_of(cmd.pose, f"{key}.pose")
        else:
            X1 = X.copy()
            X1[:3, 3] -= cmd.withdraw_offset * X[:3, 2]
        if np.abs(X1 - X).max() > 1e-12:
            if not cmd.end > lift + 1e-9:
                raise _FieldError(f"{key}.end", f"no time left to withdraw after the {self.ramp}"
                                  " s unloading ramp")  # fmt: skip
            line.append(lift, make_straight(lift, cmd.end, X, X1), cmd.orientation_only)
            line.append(cmd.end, _hold(X1, False), cmd.orientation_only)
        else:
            line.append(lift, _hold(X1, False), cmd.orientation_only)
        return X1

    def _add_swing(self, line, limb, i, cmd: LimbCommand, X, from_contact, touchdowns):
        key = f"limbs.{limb}.commands[{i}].contact"
        X1 = _pose_of(cmd.contact, key)
        traj = make_swing(cmd.start, cmd.end, X, X1, cmd.swing, from_contact=from_contact)
        touchdown = touchdowns.get((limb, i))
        self.swings.append(_Swing(limb, i, cmd.start, cmd.end, traj, X1,
                                  cmd.contact.tactile))
        t_on = cmd.end
        line.append(cmd.start, traj)
        late = (touchdown is not None and touchdown.time > cmd.end) or (limb, i) in self._pending
        if late:  # waiting for a late touch-down: approach along the contact normal
            line.append(cmd.end, approach_trajectory(self._touch_down, cmd.end, X1))
        if touchdown is not None:
            t_on, X1 = touchdown.time, np.array(touchdown.X_WL)
        elif (limb, i) in self._pending:
            t_on = np.inf  # no contact (weight 0) until it touches
        constraint = _make_constraint(limb, cmd.contact, X1, key)
        if np.isfinite(t_on):
            line.append(t_on, _hold(X1, True))
        return X1, (t_on, constraint, cmd.contact.tactile)

    def _build_com(self, spec: MotionSpec) -> None:
        if spec.com.relative_to_feet and not all(f in self.limbs for f in FEET):
            raise _FieldError("com.relative_to_feet", "needs both feet in limbs")
        rows = []
        for i, target in enumerate(spec.com.targets):
            key = f"com.targets[{i}]"
            c = _vec(target.position, 3, f"{key}.position")
            if spec.com.relative_to_feet:
                c = c + np.mean([self.limbs[f].planned_position(target.time) for f in FEET], 0)
            rows.append(np.concatenate([c, _vec(target.rpy, 3, f"{key}.rpy"), np.zeros(6)]))
        self.com_times = np.array([target.time for target in spec.com.targets])
        self.com_rows = _frozen(np.array(rows))

    def com_at(self, t: float) -> np.ndarray:
        return self.com_rows[max(bisect.bisect_right(self.com_times, t) - 1, 0)]

    def _build_segments(self) -> None:
        """Active phases and their planned forces on each interval between contact events."""
        events = {p.t_on for p in self.phases} | {p.t_off + self.ramp for p in self.phases}
        events |= set(self.com_times.tolist())
        self.events = np.array(sorted(e for e in events if np.isfinite(e)))
        starts = np.concatenate([[self.events[0] - 1.0], self.events])
        self.segment_phases, self.segment_constraints, self.segment_forces = [], [], []
        self.segment_centers = []
        for t in starts:
            active = [p for p in self.phases if p.t_on <= t < p.t_off + self.ramp]
            self.segment_phases.append(active)
            self.segment_constraints.append([p.constraint for p in active])
            centers = np.array([p.constraint.vertices_W.mean(0) for p in active]).reshape(-1, 3)
            self.segment_centers.append(_frozen(centers))
            self.segment_forces.append(_planned_forces(active, centers, self.com_at(t)[:3]))


# Ridge regularization of the planned-force NNLS: spreads the load over redundant contacts.
_FORCE_REGULARIZATION = 1e-2


def _planned_forces(phases: list[ContactPhase], centers: np.ndarray, c: np.ndarray):
    """Normal force shares f_i >= 0 (sum ~ 1) holding the weight, moments about c balanced."""
    if not phases:
        return np.zeros(0)
    n = np.array([p.constraint.R_WC[:, 2] for p in phases])
    A = np.vstack(
        [cross(centers - c, n).T, n.T, np.sqrt(_FORCE_REGULARIZATION) * np.eye(len(n))]
    )
    b = np.concatenate([np.zeros(3), [0.0, 0.0, 1.0], np.zeros(len(n))])
    return nnls(A, b)[0]


class Motion:
    """A validated motion file with its precomputed nominal plan."""

    def __init__(
        self,
        spec: MotionSpec,
        source: str = "<motion>",
        initial_poses: Mapping[str, np.ndarray] | None = None,
    ) -> None:
        """initial_poses: limb -> X_WL (4, 4) used for limbs the file gives no initial state."""
        self.spec = spec
        self.source = source
        self._initial_poses = dict(initial_poses or {})
        self.nominal = self._build({})
        try:
            self._q_initial = (None if spec.initial_configuration is None
                               else _initial_q(spec.initial_configuration))
        except _FieldError as e:
            raise ConfigError(f"{source}: {e.key}: {e.problem}") from None
        self._timelines: dict[tuple, _Timeline] = {((), ()): self.nominal}

    @property
    def limbs(self) -> tuple[str, ...]:
        return tuple(self.spec.limbs)

    def initial_configuration(self) -> np.ndarray | None:
        """Pinocchio q (39,) the motion starts from, or None for jvrc1.initial_configuration()."""
        return None if self._q_initial is None else self._q_initial.copy()

    def _build(self, touchdowns: Mapping[tuple[str, int], TouchDown],
               pending: frozenset = frozenset()) -> _Timeline:
        try:
            return _Timeline(self.spec, touchdowns, self._initial_poses, pending)
        except _FieldError as e:
            raise ConfigError(f"{self.source}: {e.key}: {e.problem}") from None

    def timeline(self, state: SequenceState | None) -> _Timeline:
        """The precomputed plan under a touch-down state (memoized: states are immutable)."""
        key = ((), ()) if state is None else (state.touchdowns, state.pending)
        if key not in self._timelines:
            self._timelines[key] = self._build({(d.limb, d.command): d for d in key[0]},
                                               frozenset(key[1]))
        return self._timelines[key]


def parse_motion(
    data: object, source: str = "<motion>", initial_poses: Mapping[str, np.ndarray] | None = None
) -> Motion:
    """Motion from plain YAML data; ConfigError names the source, the key and the problem."""
    try:
        spec = _convert(data, MotionSpec, "")
        _check_times(spec)
    except _FieldError as e:
        raise ConfigError(f"{source}: {e.key or '<root>'}: {e.problem}") from None
    return Motion(spec, source, initial_poses)


def load_motion(path: str | Path, initial_poses: Mapping[str, np.ndarray] | None = None) -> Motion:
    """Load a motion file: a path, or a name in mcc_drake/models/motions ("knee_contact")."""
    path = Path(path)
    if not path.exists() and not path.is_absolute():
        path = MOTIONS_DIR / (path.name if path.suffix else f"{path.name}.yaml")
    try:
        data = yaml_io.load(path.read_text())
    except (OSError, yaml.YAMLError) as e:
        raise ConfigError(f"{path}: cannot read motion file: {e}") from None
    return parse_motion(data, str(path), initial_poses)


def plan_at(
    motion: Motion, t: float, horizon: int, dt: float, state: SequenceState | None = None
) -> ContactPlan:
    """The contact plan at time t [s] for an MPC of `horizon` knots spaced dt [s]."""
    tl = motion.timeline(state)
    k = bisect.bisect_right(tl.events, t)
    weights = np.array([p.weight(t, tl.ramp) for p in tl.segment_phases[k]])
    contacts = [
        PlannedContact(p.limb, p.constraint, float(w), p.X_WL, p.tactile)
        for p, w in zip(tl.segment_phases[k], weights, strict=True)
    ]
    knot_times = t + dt * np.arange(horizon + 1)
    segments = np.searchsorted(tl.events, knot_times[:horizon], side="right")
    horizon_contacts = [list(tl.segment_constraints[s]) for s in segments.tolist()]
    com_index = np.maximum(np.searchsorted(tl.com_times, knot_times, side="right") - 1, 0)
    x_ref = tl.com_rows[com_index]
    limb_targets = {limb: line.target(t) for limb, line in tl.limbs.items()}
    return ContactPlan(
        t=t,
        contacts=contacts,
        horizon_contacts=horizon_contacts,
        x_ref=x_ref,
        limb_targets={limb: target for limb, target in limb_targets.items() if target},
        anchor_W=_anchor(tl, k, weights, x_ref[0, :3]),
    )


def _anchor(tl: _Timeline, k: int, weights: np.ndarray, c_ref: np.ndarray) -> np.ndarray:
    centers = tl.segment_centers[k]
    wf = weights * tl.segment_forces[k]
    total = float(wf.sum())
    if total > 1e-9:
        return wf @ centers / total
    if len(centers):
        return centers.mean(0)
    return c_ref.copy()


def contact_normal_force(wrench_W: np.ndarray, X_WL: np.ndarray) -> float:
    """[N] normal force on the robot of a contact wrench [moment; force] in W at limb pose X_WL."""
    return float(-np.asarray(wrench_W)[3:] @ X_WL[:3, 2])


def approach_trajectory(cfg: TouchDownSpec, t_end: float, X_target: np.ndarray):
    """Waiting for a late touch-down: from the planned contact pose along its normal (z, into
    the surface) at cfg.approach_speed, up to cfg.max_approach, then held."""
    return make_approach(t_end, np.asarray(X_target, dtype=float), cfg.approach_speed,
                         cfg.max_approach)


def _late_applies(cfg: TouchDownSpec, swing: _Swing) -> bool:
    return cfg.late == "all" or (cfg.late == "tactile" and swing.tactile)


def detect_touch_down(
    motion: Motion, state: SequenceState, t: float, normal_forces: Mapping[str, float]
) -> SequenceState:
    """The state with any new touch-down decision at time t (METHOD.md §9).

    Early: a swinging limb touches down early when at most `remaining_time` of its swing
    remains, its swing pose is within `position_error` of the target and its measured normal
    force normal_forces[limb] [N] is at least `normal_force`.
    Late (TouchDownSpec.late): at the first call at or after the end of a swing whose limb has
    a measurement (a key of normal_forces), a limb reading at least `late_normal_force` is
    recorded as touched down on time; otherwise its contact waits (`pending`) and touches
    down at the first call where it reads that force, at its approach pose then, as long as
    the limb's next command has not started.
    """
    cfg = motion.spec.touch_down
    if not cfg.enabled:
        return state
    done = {(d.limb, d.command) for d in state.touchdowns}
    pending = set(state.pending)
    new = []
    window = cfg.max_approach / cfg.approach_speed + 0.2
    for swing in motion.nominal.swings:
        key = (swing.limb, swing.command)
        if key in done:
            continue
        force = normal_forces.get(swing.limb)
        if swing.start <= t < swing.end:
            if swing.end - t > cfg.remaining_time:
                continue
            X = swing.trajectory.pose(t)
            error = float(np.linalg.norm(X[:3, 3] - swing.X_target[:3, 3]))
            if error <= cfg.position_error and (force or 0.0) >= cfg.normal_force:
                new.append(TouchDown(swing.limb, swing.command, t, tuple(map(tuple, X))))
            continue
        if not (_late_applies(cfg, swing) and t >= swing.end and force is not None):
            continue
        commands = motion.spec.limbs[swing.limb].commands
        next_start = (commands[swing.command + 1].start
                      if swing.command + 1 < len(commands) else np.inf)
        if t >= next_start:
            continue
        if key not in pending:
            if t >= swing.end + window:
                continue  # never seen at its end (e.g. the sequence started later)
            if force >= cfg.late_normal_force:  # on time: the nominal contact
                new.append(TouchDown(swing.limb, swing.command, swing.end,
                                     tuple(map(tuple, swing.X_target))))
            else:
                pending.add(key)
        elif force >= cfg.late_normal_force:
            X = approach_trajectory(cfg, swing.end, swing.X_target).pose(t)
            new.append(TouchDown(swing.limb, swing.command, t, tuple(map(tuple, X))))
            pending.discard(key)
    if not new and pending == set(state.pending):
        return state
    ordered = tuple(k for k in ((s.limb, s.command) for s in motion.nominal.swings)
                    if k in pending)
    return SequenceState(state.touchdowns + tuple(new), ordered)
