"""Motions (METHOD.md §9, docs/INTERFACES.md "The contact plan"): a validated motion file
(control/motion_file.py) with its precomputed timelines (control/motion_timeline.py), and the
contact plan at a time (`plan_at`, pure) under a touch-down state (control/touch_down.py).

A contact is in the MPC horizon at every knot where its weight is > 0.
"""

import bisect
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from mcc_drake import typed_yaml
from mcc_drake.control.contact_plan import ContactPlan, PlannedContact, SequenceState, TouchDown
from mcc_drake.control.motion_file import (
    MOTIONS_DIR,
    MotionSpec,
    check_times,
    initial_q,
)
from mcc_drake.control.motion_timeline import Timeline
from mcc_drake.errors import ConfigError
from mcc_drake.typed_yaml import FieldError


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
                               else initial_q(spec.initial_configuration))
        except FieldError as e:
            raise ConfigError(typed_yaml.message(lambda key: source, e)) from None
        self._timelines: dict[tuple, Timeline] = {((), ()): self.nominal}

    @property
    def limbs(self) -> tuple[str, ...]:
        return tuple(self.spec.limbs)

    def initial_configuration(self) -> np.ndarray | None:
        """Pinocchio q (39,) the motion starts from, or None for jvrc1.initial_configuration()."""
        return None if self._q_initial is None else self._q_initial.copy()

    def _build(self, touchdowns: Mapping[tuple[str, int], TouchDown],
               pending: frozenset = frozenset()) -> Timeline:
        try:
            return Timeline(self.spec, touchdowns, self._initial_poses, pending)
        except FieldError as e:
            raise ConfigError(typed_yaml.message(lambda key: self.source, e)) from None

    def timeline(self, state: SequenceState | None) -> Timeline:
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
    spec = typed_yaml.read_typed(data, MotionSpec, lambda key: source)
    try:
        check_times(spec)
    except FieldError as e:
        raise ConfigError(typed_yaml.message(lambda key: source, e)) from None
    return Motion(spec, source, initial_poses)


def load_motion(path: str | Path, initial_poses: Mapping[str, np.ndarray] | None = None) -> Motion:
    """Load a motion file: a path, or a name in mcc_drake/models/motions ("knee_contact")."""
    path = Path(path)
    if not path.exists() and not path.is_absolute():
        path = MOTIONS_DIR / (path.name if path.suffix else f"{path.name}.yaml")
    return parse_motion(typed_yaml.read_text(path, "motion file"), str(path), initial_poses)


def plan_at(
    motion: Motion, t: float, horizon: int, dt: float, state: SequenceState | None = None
) -> ContactPlan:
    """The contact plan at time t [s] for an MPC of `horizon` knots spaced dt [s]."""
    tl = motion.timeline(state)
    k = bisect.bisect_right(tl.events, t)
    phases = tl.segment_phases[k]
    weights = tuple(p.weight(t, tl.ramp) for p in phases)
    ramping = tuple(t < p.t_on + tl.ramp for p in phases)
    knot_times = t + dt * np.arange(horizon + 1)
    segments = np.searchsorted(tl.events, knot_times[:horizon], side="right")
    horizon_contacts = tl.horizon_contacts(segments)
    com_index = np.maximum(np.searchsorted(tl.com_times, knot_times, side="right") - 1, 0)
    x_ref = tl.com_rows[com_index]
    contacts, anchor_W = _contacts(tl, k, weights, ramping, x_ref[0, :3])
    limb_targets = {limb: line.target(t) for limb, line in tl.limbs.items()}
    return ContactPlan(
        t=t,
        contacts=contacts,
        horizon_contacts=horizon_contacts,
        x_ref=x_ref,
        limb_targets={limb: target for limb, target in limb_targets.items() if target},
        anchor_W=anchor_W,
    )


def _contacts(tl: Timeline, k: int, weights: tuple, ramping: tuple,
              c_ref: np.ndarray) -> tuple[list[PlannedContact], np.ndarray]:
    """The planned contacts of segment k with these weights and ramp flags, and the anchor;
    memoized per timeline (the same contact list while the segment's weights stay, i.e. on
    every tick outside the weight ramps; a plan's contacts are read only)."""
    key = (k, weights, ramping)
    hit = tl.plan_memo.get(key)
    if hit is not None:
        return hit
    phases = tl.segment_phases[k]
    contacts = [
        PlannedContact(p.limb, p.constraint, float(w), p.X_WL, p.tactile, ramping_in=r)
        for p, w, r in zip(phases, weights, ramping, strict=True)
    ]
    anchor_W = _anchor(tl, k, np.array(weights, dtype=float), c_ref)
    if len(tl.segment_centers[k]):  # else the anchor is c_ref, which moves with the time
        if len(tl.plan_memo) >= 256:  # ramps give a new key per tick: keep the memo bounded
            tl.plan_memo.clear()
        tl.plan_memo[key] = (contacts, anchor_W)
    return contacts, anchor_W


def _anchor(tl: Timeline, k: int, weights: np.ndarray, c_ref: np.ndarray) -> np.ndarray:
    centers = tl.segment_centers[k]
    wf = weights * tl.segment_forces[k]
    total = float(wf.sum())
    if total > 1e-9:
        return wf @ centers / total
    if len(centers):
        return centers.mean(0)
    return c_ref.copy()
