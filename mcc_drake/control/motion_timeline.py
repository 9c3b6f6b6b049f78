"""The precomputed timeline of a motion under one touch-down state: per limb its piecewise
targets (held poses, swings, withdraws, approaches), the contact phases with their weight
ramps, and the intervals between contact events with their active contacts and planned
forces. Everything `plan_at` (control/motion.py) reads at a tick.
"""

import bisect
import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
from scipy.optimize import nnls

from mcc_drake.control.contact import ContactConstraint
from mcc_drake.control.contact_plan import LimbTarget, TouchDown
from mcc_drake.control.motion_file import (
    LimbCommand,
    MotionSpec,
    make_constraint,
    pose_of,
    vec,
)
from mcc_drake.control.so3 import cross
from mcc_drake.control.swing import LimbTrajectory, make_straight, make_swing
from mcc_drake.control.touch_down import approach_trajectory
from mcc_drake.models.jvrc1 import FEET
from mcc_drake.typed_yaml import FieldError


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
                raise FieldError("com.relative_to_feet", "a foot has no known pose")
            return self.initial[:3, 3]
        return piece.X_WL[:3, 3]


class Timeline:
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
        self._horizons: dict[bytes, list[list[ContactConstraint]]] = {}
        # plan_at's memo of (contacts, anchor) per (segment, weights, ramp flags).
        self.plan_memo: dict[tuple, tuple] = {}

    def horizon_contacts(self, segments: np.ndarray) -> list[list[ContactConstraint]]:
        """The contacts of each knot of a horizon from its segment indices (N,), memoized per
        segment sequence: between contact events the plan shares one list of lists (read
        only), which keeps the MPC's layout cache keys cheap and the lists unallocated."""
        key = segments.tobytes()
        horizon = self._horizons.get(key)
        if horizon is None:
            if len(self._horizons) >= 256:  # a long motion: keep the memo bounded
                self._horizons.clear()
            horizon = [list(self.segment_constraints[s]) for s in segments.tolist()]
            self._horizons[key] = horizon
        return horizon

    def _build_limb(self, limb, ls, touchdowns, X_init) -> _LimbTimeline:
        key = f"limbs.{limb}"
        if ls.initial_contact is not None and ls.initial_pose is not None:
            raise FieldError(key, "give initial_contact or initial_pose, not both")
        line, contact, X = _LimbTimeline(), None, X_init
        if ls.initial_contact is not None:
            X = pose_of(ls.initial_contact, f"{key}.initial_contact")
            c = make_constraint(limb, ls.initial_contact, X, f"{key}.initial_contact")
            contact = (-np.inf, c, ls.initial_contact.tactile)
        elif ls.initial_pose is not None:
            X = pose_of(ls.initial_pose, f"{key}.initial_pose")
        # A free limb has no target until its first command (the IK posture task holds it).
        line.initial = X
        if contact is not None:
            line.pieces[0] = _hold(X, True)
        elif X is None and (not ls.commands or ls.commands[0].action != "add"):
            raise FieldError(key, "needs initial_contact or initial_pose")
        for i, cmd in enumerate(ls.commands):
            ckey = f"{key}.commands[{i}]"
            if cmd.action == "remove":
                if contact is None:
                    raise FieldError(ckey, f"remove while {limb} is not in contact")
                self.phases.append(ContactPhase(limb, contact[0], cmd.start, X, *contact[1:]))
                X = self._add_withdraw(line, cmd, X, ckey)
                contact = None
            elif cmd.action == "add":
                if contact is not None:
                    raise FieldError(ckey, f"add while {limb} is in contact (remove it first)")
                if cmd.contact is None:
                    raise FieldError(f"{ckey}.contact", "an add needs a contact")
                if X is None:
                    raise FieldError(key, "a free limb needs initial_pose before its first add")
                from_contact = i > 0 or ls.initial_contact is not None
                X, contact = self._add_swing(line, limb, i, cmd, X, from_contact, touchdowns)
            else:
                raise FieldError(f"{ckey}.action", f"unknown action {cmd.action!r} (add|remove)")
        if contact is not None:
            self.phases.append(ContactPhase(limb, contact[0], np.inf, X, *contact[1:]))
        return line

    def _add_withdraw(self, line, cmd: LimbCommand, X: np.ndarray, key: str) -> np.ndarray:
        if cmd.contact is not None:
            raise FieldError(f"{key}.contact", "a remove takes no contact")
        lift = cmd.start + self.ramp
        if cmd.end < lift - 1e-12:
            raise FieldError(f"{key}.end", f"must be >= start + ramp_duration = {lift}")
        if cmd.pose is not None:
            X1 = pose_of(cmd.pose, f"{key}.pose")
        else:
            X1 = X.copy()
            X1[:3, 3] -= cmd.withdraw_offset * X[:3, 2]
        if np.abs(X1 - X).max() > 1e-12:
            if not cmd.end > lift + 1e-9:
                raise FieldError(f"{key}.end", f"no time left to withdraw after the {self.ramp}"
                                  " s unloading ramp")  # fmt: skip
            line.append(lift, make_straight(lift, cmd.end, X, X1), cmd.orientation_only)
            line.append(cmd.end, _hold(X1, False), cmd.orientation_only)
        else:
            line.append(lift, _hold(X1, False), cmd.orientation_only)
        return X1

    def _add_swing(self, line, limb, i, cmd: LimbCommand, X, from_contact, touchdowns):
        key = f"limbs.{limb}.commands[{i}].contact"
        X1 = pose_of(cmd.contact, key)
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
        constraint = make_constraint(limb, cmd.contact, X1, key)
        if np.isfinite(t_on):
            line.append(t_on, _hold(X1, True))
        return X1, (t_on, constraint, cmd.contact.tactile)

    def _build_com(self, spec: MotionSpec) -> None:
        if spec.com.relative_to_feet and not all(f in self.limbs for f in FEET):
            raise FieldError("com.relative_to_feet", "needs both feet in limbs")
        rows = []
        for i, target in enumerate(spec.com.targets):
            key = f"com.targets[{i}]"
            c = vec(target.position, 3, f"{key}.position")
            if spec.com.relative_to_feet:
                c = c + np.mean([self.limbs[f].planned_position(target.time) for f in FEET], 0)
            rows.append(np.concatenate([c, vec(target.rpy, 3, f"{key}.rpy"), np.zeros(6)]))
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

